"""Task base class: error, Jacobian, drift and the desired task acceleration.

A task maps the robot's state to a task coordinate x (k values). Its acceleration is affine in
qddot (paper eq. 12-13):

.. math:: \\ddot x = J \\ddot q + \\dot J \\dot q,

and from a reference (x_d, xdot_d, xddot_ff) the PD law of the paper's eq. 15 gives the desired
task acceleration

.. math:: \\ddot x_d = \\ddot x_{ff} + K_p (x_d - x) + K_d (\\dot x_d - \\dot x).

Both controllers consume the :class:`TaskEquation` ``J qddot = b`` with ``b = xddot_d - Jdot v``.
Every ``compute_*`` method expects ``data`` to hold the kinematics of (q, v) with zero
acceleration, as left by :func:`raven_wbc.core.dynamics.compute_terms`.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import ConfigError, StateError, UnknownNameError


class TaskReference(NamedTuple):
    """Reference of a task: position, velocity and feed-forward acceleration (task units)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


class TaskEquation(NamedTuple):
    """One task's row block at a state: the controller wants ``jacobian @ qddot = target``.

    Attributes:
        name: task name.
        jacobian: J (k, nv).
        drift: Jdot v (k,).
        desired_acceleration: xddot_d (k,).
        error: x - x_d (k,) (velocity error for velocity-level tasks).
        rate: xdot = J v (k,).
    """

    name: str
    jacobian: np.ndarray
    drift: np.ndarray
    desired_acceleration: np.ndarray
    error: np.ndarray
    rate: np.ndarray

    @property
    def target(self) -> np.ndarray:
        """The right-hand side b = xddot_d - Jdot v of J qddot = b."""
        return self.desired_acceleration - self.drift


MAX_GAINS = {"kp": 1e6, "kd": 2e3}
"""Largest task gains accepted (kp in 1/s^2, kd in 1/s): a PD of natural frequency
sqrt(kp) = 1000 rad/s, critically damped, already asks a controller sampled at 1 kHz to act
within one period per radian, and accelerations beyond any motor's; beyond, a typo (1e30
used to end the run in a QPError)."""


class Task(abc.ABC):
    """A task on the robot's state.

    Args:
        name: unique name, used in controller definitions and results.
        kp: proportional gain(s) (1/s^2), scalar or one per task dimension.
        kd: derivative gain(s) (1/s).
    """

    dim: int = 1
    velocity_level: bool = False
    """True for tasks defined on a velocity (momentum): no position error term."""

    def __init__(self, name: str, kp: float | np.ndarray = 100.0, kd: float | np.ndarray = 20.0):
        self.name = name
        self.kp = self._gain(kp, "kp")
        self.kd = self._gain(kd, "kd")

    def _gain(self, value: float | np.ndarray, label: str) -> np.ndarray:
        try:
            arr = np.broadcast_to(np.asarray(value, dtype=float), (self.dim,)).copy()
        except (TypeError, ValueError):
            raise ConfigError(
                f"task {self.name!r}: {label} must be a number or {self.dim} numbers, got {value!r}"
            ) from None
        if not np.all(np.isfinite(arr)) or np.any(arr < 0):
            raise ConfigError(f"task {self.name!r}: {label} must be finite and >= 0, got {value!r}")
        if np.any(arr > MAX_GAINS[label]):
            raise ConfigError(
                f"task {self.name!r}: {label} must be <= {MAX_GAINS[label]:g}, got {value!r}"
            )
        return arr

    @abc.abstractmethod
    def compute_value(self, robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """Task coordinate x (k,)."""

    @abc.abstractmethod
    def compute_jacobian(self, robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """Task Jacobian J = dx/dq (k, nv), in the velocity coordinates."""

    @abc.abstractmethod
    def compute_drift(
        self, robot: RobotModel, data: pin.Data, q: np.ndarray, v: np.ndarray
    ) -> np.ndarray:
        """Drift Jdot v (k,): the task acceleration when qddot = 0."""

    def compute_error(
        self,
        robot: RobotModel,
        data: pin.Data,
        q: np.ndarray,
        v: np.ndarray,
        reference: TaskReference,
    ) -> np.ndarray:
        """Task error x - x_d (or xdot - xdot_d for velocity-level tasks)."""
        if self.velocity_level:
            return self.compute_jacobian(robot, data, q) @ v - reference.velocity
        return self.position_error(self.compute_value(robot, data, q), reference.position)

    def position_error(self, value: np.ndarray, target: np.ndarray) -> np.ndarray:
        """X - x_d of a task value and its target (angles override this to wrap)."""
        return value - target

    def check_reference(self, reference: TaskReference) -> TaskReference:
        """Validate shapes and values of a reference for this task."""
        pos, vel, acc = reference
        dim = self.dim
        if (
            isinstance(pos, np.ndarray)
            and isinstance(vel, np.ndarray)
            and isinstance(acc, np.ndarray)
            and pos.shape == vel.shape == acc.shape == (dim,)
            and math.isfinite(pos.sum() + vel.sum() + acc.sum())
        ):
            return reference  # the common case, checked in a few operations
        parts = []
        for label, part in zip(("position", "velocity", "acceleration"), reference, strict=True):
            try:
                arr = np.asarray(part, dtype=float)
            except (TypeError, ValueError):
                raise StateError(
                    f"reference of task {self.name!r}", f"{label} is not numeric: {part!r}"
                ) from None
            if arr.shape != (dim,):
                if arr.size != 1:
                    raise StateError(
                        f"reference of task {self.name!r}",
                        f"{label} has shape {arr.shape}, expected ({dim},)",
                    )
                arr = np.full(dim, float(arr.reshape(-1)[0]))
            if not np.isfinite(arr).all():
                raise StateError(f"reference of task {self.name!r}", f"{label} is not finite")
            parts.append(arr)
        return TaskReference(*parts)

    def compute_kinematics(
        self, robot: RobotModel, data: pin.Data, q: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """What :meth:`compute_equation` needs at (q, v), in one call.

        Returns:
            (J (k, nv), the drift Jdot v (k,), the value x (k,), None for a velocity-level
            task). A task whose three share work (a frame's roll-pitch-yaw angles) overrides
            this to do it once.
        """
        jac = self.compute_jacobian(robot, data, q)
        drift = self.compute_drift(robot, data, q, v)
        value = None if self.velocity_level else self.compute_value(robot, data, q)
        return jac, drift, value

    def compute_equation(
        self,
        robot: RobotModel,
        data: pin.Data,
        q: np.ndarray,
        v: np.ndarray,
        reference: TaskReference,
        *,
        checked: bool = False,
    ) -> TaskEquation:
        """The task's row block J qddot = xddot_d - Jdot v at (q, v).

        ``checked=True`` skips the reference validation (done by :func:`check_references`).
        """
        ref = reference if checked else self.check_reference(reference)
        jac, drift, value = self.compute_kinematics(robot, data, q, v)
        rate = jac @ v
        if value is None:  # a velocity-level task
            error = rate - ref.velocity
            desired = ref.acceleration - self.kd * error
        else:
            error = self.position_error(value, ref.position)
            desired = ref.acceleration - self.kp * error - self.kd * (rate - ref.velocity)
        return TaskEquation(self.name, jac, drift, desired, error, rate)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, dim={self.dim})"


def check_references(
    tasks: Sequence[Task], references: dict[str, TaskReference]
) -> dict[str, TaskReference]:
    """Validate (and normalize) the references of several tasks at once.

    References already given as float arrays of the task's size are checked for finiteness in
    one operation; others go through :meth:`Task.check_reference` (scalars are broadcast).

    Returns:
        {task name: validated reference}.

    Raises:
        UnknownNameError: a task has no reference.
        StateError: a reference has the wrong shape or is not finite.
    """
    out: dict[str, TaskReference] = {}
    parts: list[np.ndarray] = []
    for task in tasks:
        ref = references.get(task.name)
        if ref is None:
            raise UnknownNameError("task reference", task.name, references)
        if all(isinstance(p, np.ndarray) and p.shape == (task.dim,) for p in ref):
            parts.extend(ref)
            out[task.name] = ref
        else:
            out[task.name] = task.check_reference(ref)
    if parts and not math.isfinite(float(np.concatenate(parts).sum())):
        for task in tasks:
            task.check_reference(out[task.name])  # raises, naming the task
    return out


def constant_reference(
    position: float | np.ndarray = 0.0,
    velocity: float | np.ndarray = 0.0,
    acceleration: float | np.ndarray = 0.0,
) -> TaskReference:
    """A reference with the given position, velocity and acceleration.

    Scalars are broadcast to the size of the largest part (e.g. a posture position with zero
    velocity and acceleration).
    """
    pos = np.array(position, dtype=float, ndmin=1)
    vel = np.array(velocity, dtype=float, ndmin=1)
    acc = np.array(acceleration, dtype=float, ndmin=1)
    size = max(pos.size, vel.size, acc.size)
    if pos.size != size and pos.size == 1:
        pos = np.full(size, pos[0])
    if vel.size != size and vel.size == 1:
        vel = np.full(size, vel[0])
    if acc.size != size and acc.size == 1:
        acc = np.full(size, acc[0])
    return TaskReference(pos, vel, acc)
