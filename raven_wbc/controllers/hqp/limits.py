"""The HQP's hard limits: each limit is a small object that owns a fixed block of rows.

A limit bounds linear functions of the decision vector ``x = (qddot, tau, f)``
(:class:`~raven_wbc.controllers.hqp.space.DecisionSpace`):

.. math:: l \\le A x \\le u .

Its rows ``A`` and the state-independent parts of ``l, u`` depend at most on the layout of the
contact rows (which feet touch, with which points), so the problem compiles them once per
layout (:meth:`HardLimit.rows`); the state-dependent bounds are written in place every tick
(:meth:`HardLimit.update_bounds`). Each limit keeps its row count whatever the contact
layout, so that every level's QP keeps its size. A new limit is a new class.

``physical`` tells the relaxation what may give way first: the joint position and speed
bounds are look-ahead heuristics and the torque rate a design bound (``physical = False``);
they are relaxed before the torque envelope, the contact forces or the friction cone.

A limit that depends on the controller's past (the torque rate) hears of every tick through
:meth:`HardLimit.start_tick` and :meth:`HardLimit.finish_tick`, and forgets it in
:meth:`HardLimit.reset`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from raven_wbc.controllers.base import RobotState
from raven_wbc.controllers.hqp.space import DecisionSpace
from raven_wbc.core.actuators import ActuatorModel
from raven_wbc.core.contact import ContactConstraints, max_support_rows
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import ConfigError

MAX_HORIZON_S = 1.0
"""Longest look-ahead accepted for the joint limits (s): a thousand 1 ms control periods.
Over a longer one the bounds read where the joint's present speed would carry it seconds
from now, a limit binding from anywhere (the shipped look-aheads are 20-50 ms and 1 ms)."""


@dataclass(frozen=True)
class Limits:
    """Which physical limits the hard level enforces, and how.

    Attributes:
        torque: the torque-speed envelope (at the tick's speed and, for motors with a speed
            droop, on the motor line at the end of the control period).
        unilateral: normal forces >= ``min_normal_force`` and stop torque >= 0.
        friction: friction pyramid with the robot's friction coefficient.
        joint_position: joint position limits as acceleration bounds over ``horizon``.
        joint_speed: joint speed limits as acceleration bounds over ``speed_horizon``.
        min_normal_force: floor of each normal force (N).
        horizon: look-ahead (s) turning position limits into acceleration bounds.
        speed_horizon: look-ahead (s) for speed limits (typically the control period).
        torque_scale: fraction of the stall torque the controller may use.
        torque_rate: the most the commanded torque may change per second (N m/s), the
            command of one tick within ``torque_rate * (t - t_last)`` of the last one's;
            None: unbounded. A design bound of the controller, not a motor's property
            (see :class:`TorqueRate`).
        friction_scale: fraction of the friction coefficient the controller plans with
            (< 1 keeps a margin: the torques are held over the control period while the
            state moves, so a plan exactly on the cone slips in the next integration step).
            It scales the friction pyramid and the friction of sliding feet alike.
    """

    torque: bool = True
    unilateral: bool = True
    friction: bool = True
    joint_position: bool = True
    joint_speed: bool = True
    min_normal_force: float = 0.0
    horizon: float = 0.05
    speed_horizon: float = 1e-3
    torque_scale: float = 1.0
    friction_scale: float = 1.0
    torque_rate: float | None = None

    def __post_init__(self) -> None:
        if self.torque_rate is not None:
            check_torque_rate(self.torque_rate)
        for name in ("torque_scale", "friction_scale"):
            value = getattr(self, name)
            if not 0.0 < value <= 1.0:
                raise ConfigError(f"limits {name} must be in (0, 1], got {value}")
        for name in ("horizon", "speed_horizon"):
            value = getattr(self, name)
            if not 0.0 < value <= MAX_HORIZON_S:
                raise ConfigError(f"limits {name} must be in (0, {MAX_HORIZON_S:g}] s, got {value}")


class LimitRows(NamedTuple):
    """A limit's rows for one contact layout.

    Attributes:
        matrix: A (k, n) on x.
        lower: state-independent lower bounds (k,), -inf where the tick sets them or none.
        upper: state-independent upper bounds (k,).
        names: one name per row (for reports of active and violated rows).
    """

    matrix: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    names: tuple[str, ...]


class AffineBounds(NamedTuple):
    """Bounds affine in the actuated joints' positions and speeds, z = (q_a, v_a).

    ``lower = max(L z + l0, floor)`` and ``upper = min(U z + u0, ceil)`` (per row), except
    where the floor or the ceiling empties the window: then the end of the affine window
    nearest to the cap, ``[L z + l0, L z + l0]`` above the ceiling or ``[U z + u0, U z + u0]``
    below the floor (a motor back-driven beyond twice its no-load speed: see
    :meth:`~raven_wbc.core.actuators.ActuatorModel.bounds`).

    Attributes:
        L, l0, floor: lower bound rows (k, 2 na), offsets and floors (k,).
        U, u0, ceil: upper bound rows, offsets and ceilings.
    """

    L: np.ndarray
    l0: np.ndarray
    floor: np.ndarray
    U: np.ndarray
    u0: np.ndarray
    ceil: np.ndarray

    def evaluate(self, z: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        """Write the bounds at z into ``lower`` and ``upper``."""
        low = self.L @ z + self.l0
        high = self.U @ z + self.u0
        np.minimum(np.maximum(low, self.floor), high, out=lower)
        np.maximum(np.minimum(high, self.ceil), low, out=upper)


def stack_affine(parts: list[AffineBounds]) -> AffineBounds:
    """One :class:`AffineBounds` for several limits' rows, in order."""
    return AffineBounds(
        *(np.concatenate([getattr(p, f) for p in parts]) for f in AffineBounds._fields)
    )


class HardLimit:
    """Base class of the hard limits.

    Attributes:
        name: the limit's name (the prefix of its rows' names).
        physical: False for look-ahead heuristics and design bounds (the joint position and
            speed look-aheads, the torque rate), relaxed first when the hard set is
            infeasible.
        layout_dependent: the rows change with the contact layout (else built once).
    """

    name = "limit"
    physical = True
    layout_dependent = False

    def row_count(self, space: DecisionSpace) -> int:
        """Number of rows, the same for every contact layout."""
        raise NotImplementedError

    def rows(self, space: DecisionSpace, constraints: ContactConstraints) -> LimitRows:
        """The rows and their state-independent bounds for the layout of ``constraints``."""
        raise NotImplementedError

    def affine_bounds(self, space: DecisionSpace) -> AffineBounds | None:
        """The tick's bounds as an affine function of (q_a, v_a), if they are one.

        The problem compiles the affine bounds of all its limits into one evaluation per tick;
        a limit whose bounds are not affine returns None and implements
        :meth:`update_bounds`.
        """
        return None

    def update_bounds(self, state: RobotState, lower: np.ndarray, upper: np.ndarray) -> None:
        """Write the tick's bounds into ``lower`` and ``upper`` (views of this limit's rows).

        The arrays hold the layout's state-independent bounds on entry (the default keeps
        them). Not called for a limit with :meth:`affine_bounds`.
        """

    def start_tick(self, t: float) -> None:
        """A control tick at ``t`` (s) begins: called before its problem is assembled.

        Only :meth:`HQPController.compute` calls the tick hooks; a problem built with
        ``assemble()`` keeps the bounds the last ``compute()`` left.
        """

    def finish_tick(self, t: float, tau: np.ndarray) -> None:
        """The tick at ``t`` (s) commanded ``tau`` (na,), N m."""

    def follow_plan(self) -> None:
        """This tick's contact is the reference's own plan, not the measured one.

        The plan is a decision: a bound on the command's change from the last tick lets it
        go for this tick (default: nothing to do).
        """

    def reset(self) -> None:
        """Forget the past ticks (a new run)."""


def _select(space: DecisionSpace, columns: np.ndarray) -> np.ndarray:
    """Rows picking the entries ``columns`` of x."""
    matrix = np.zeros((len(columns), space.n))
    matrix[np.arange(len(columns)), columns] = 1.0
    return matrix


def _unbounded(k: int) -> tuple[np.ndarray, np.ndarray]:
    return np.full(k, -np.inf), np.full(k, np.inf)


def _torque_rows(space: DecisionSpace, names: tuple[str, ...]) -> LimitRows:
    """Rows selecting the torques, with no state-independent bound (the tick sets them)."""
    lower, upper = _unbounded(space.na)
    matrix = _select(space, np.arange(space.nv, space.nv + space.na))
    return LimitRows(matrix, lower, upper, names)


class TorqueEnvelope(HardLimit):
    """``tau_min(v) <= tau <= tau_max(v)``: the torque-speed envelope at the tick's speed (N m).

    With a speed droop the bounds are ``max(-tau_s, -tau_s (1 + w / w0))`` and
    ``min(tau_s, tau_s (1 - w / w0))`` (beyond twice the no-load speed the one torque the
    motor delivers, as :meth:`~raven_wbc.core.actuators.ActuatorModel.bounds`); otherwise
    the box ``|tau| <= tau_s``.
    """

    name = "tau"

    def __init__(self, robot: RobotModel, actuator: ActuatorModel) -> None:
        self.names = tuple(f"tau_{a}" for a in robot.actuated_names)
        self.actuator = actuator
        self._stall = actuator.stall_torque.copy()
        self._slope = self._stall / actuator.speed_limit

    def row_count(self, space: DecisionSpace) -> int:
        """Rows of this limit."""
        return space.na

    def rows(self, space: DecisionSpace, constraints: ContactConstraints) -> LimitRows:
        """Rows and state-independent bounds for the layout of ``constraints``."""
        return _torque_rows(space, self.names)

    def affine_bounds(self, space: DecisionSpace) -> AffineBounds:
        """Rows in z = (q_a, v_a): the droop line through the stall torque, capped by it."""
        na, stall = space.na, self._stall
        slope = self._slope if self.actuator.speed_droop else np.zeros(na)
        line = np.hstack([np.zeros((na, na)), -np.diag(slope)])
        return AffineBounds(line, -stall, -stall, line, stall.copy(), stall.copy())


class EndOfPeriodEnvelope(HardLimit):
    """The motor line at the speed reached after one control period T (motors with droop).

    ``-tau_s - tau_s (v + T qddot) / w0 <= tau <= tau_s - tau_s (v + T qddot) / w0``, i.e.
    ``tau + (tau_s T / w0) qddot`` between ``-tau_s - tau_s v / w0`` and
    ``tau_s - tau_s v / w0``: the torque held over the period stays inside the envelope while
    the joint accelerates.
    """

    name = "tau_end"

    def __init__(self, robot: RobotModel, actuator: ActuatorModel, period: float) -> None:
        self.names = tuple(f"tau_end_{a}" for a in robot.actuated_names)
        self._stall = actuator.stall_torque.copy()
        self._slope = self._stall / actuator.speed_limit
        self._period = period

    def row_count(self, space: DecisionSpace) -> int:
        """Rows of this limit."""
        return space.na

    def rows(self, space: DecisionSpace, constraints: ContactConstraints) -> LimitRows:
        """Rows and state-independent bounds for the layout of ``constraints``."""
        matrix = _select(space, np.arange(space.nv, space.nv + space.na))
        matrix[np.arange(space.na), space.actuated_v] = self._slope * self._period
        lower, upper = _unbounded(space.na)
        return LimitRows(matrix, lower, upper, self.names)

    def affine_bounds(self, space: DecisionSpace) -> AffineBounds:
        """Rows in z = (q_a, v_a): -tau_s - tau_s v / w0 and tau_s - tau_s v / w0."""
        na, stall = space.na, self._stall
        line = np.hstack([np.zeros((na, na)), -np.diag(self._slope)])
        unbounded = np.full(na, np.inf)
        return AffineBounds(line, -stall, -unbounded, line, stall.copy(), unbounded)


class TorqueRate(HardLimit):
    """``|tau - tau_last| <= r (t - t_last)``: the command's slew from the last tick (N m).

    A design bound of the controller (``physical = False``: relaxed before any physical
    limit, together with the joint look-ahead rows), not a property of the motors. Its
    purpose is the plan's one-tick spikes at contact switches: when the toe reaches its stop
    the impact leaves the toe tip sliding for one integration step, and the plan of that one
    tick, with the slide's friction tied to its normal force, asked up to 95 % of the rated
    envelope for 1 ms, where the ticks around it asked 20-25 % (planar take-off, robustness
    study). A bound of r N m/s spreads such a change over ticks; the tasks give way
    meanwhile.

    No bound on a run's first tick, after :meth:`reset`, after time went back, or on a tick
    whose contact the reference plans (:meth:`follow_plan`: the take-off's release planning
    flight is a decision, and its command follows at once; bounded, the nominal take-off's
    ankle could not follow the end of the release's unloading, -3.2 N m in one tick, and its
    loaded toe tip slipped). A tick computed again at the same ``t`` keeps the bound of its
    first computation (around the command before it).

    Args:
        robot: the robot (its actuated joints name the rows).
        rate: r (N m/s), finite and > 0.

    Raises:
        ConfigError: ``rate`` is not a finite number > 0.
    """

    name = "tau_rate"
    physical = False

    def __init__(self, robot: RobotModel, rate: float) -> None:
        check_torque_rate(rate)
        self.names = tuple(f"tau_rate_{a}" for a in robot.actuated_names)
        self.rate = float(rate)
        self._last_t: float | None = None  # the last tick's time (s) and command (N m)
        self._last_tau = np.zeros(len(robot.actuated_names))
        self._tick_t: float | None = None  # this tick's time and its bound's centre
        self._base = np.zeros(len(robot.actuated_names))
        self._step = math.inf

    def row_count(self, space: DecisionSpace) -> int:
        """Rows of this limit."""
        return space.na

    def rows(self, space: DecisionSpace, constraints: ContactConstraints) -> LimitRows:
        """Rows (the torques) with no state-independent bound."""
        return _torque_rows(space, self.names)

    def start_tick(self, t: float) -> None:
        """The bound of the tick at ``t``: tau_last -/+ r (t - t_last) (N m)."""
        if self._tick_t is not None and t == self._tick_t:
            return  # the same tick again: the same bound
        last = self._last_t
        self._tick_t = t
        if last is None or not t > last:
            self._step = math.inf
            return
        self._base[...] = self._last_tau
        self._step = self.rate * (t - last)

    def finish_tick(self, t: float, tau: np.ndarray) -> None:
        """Remember the tick's command."""
        self._last_t = float(t)
        self._last_tau[...] = tau

    def follow_plan(self) -> None:
        """No bound this tick: the reference's contact plan is followed at once."""
        self._step = math.inf

    def reset(self) -> None:
        """No last command: the next tick is unbounded."""
        self._last_t = self._tick_t = None
        self._step = math.inf

    def update_bounds(self, state: RobotState, lower: np.ndarray, upper: np.ndarray) -> None:
        """The tick's bound around the command before it (unbounded: -inf, inf)."""
        if math.isinf(self._step):
            lower.fill(-math.inf)
            upper.fill(math.inf)
        else:
            np.subtract(self._base, self._step, out=lower)
            np.add(self._base, self._step, out=upper)


def check_torque_rate(rate: object) -> None:
    """Raise :class:`ConfigError` unless ``rate`` is a finite number > 0 (N m/s)."""
    ok = (
        isinstance(rate, int | float)
        and not isinstance(rate, bool)
        and math.isfinite(rate)
        and rate > 0.0
    )
    if not ok:
        raise ConfigError(
            f"limits torque_rate must be a finite number > 0 N m/s (leave it out for no "
            f"bound), got {rate!r}"
        )


class UnilateralContact(HardLimit):
    """Normal forces ``f_n >= f_min`` (N) and stop torques ``>= 0`` (N m), on the force slots.

    A sole on three or more points is bounded by :class:`SupportPolygon` instead: its support
    triangle's normal forces are free here (its load may sit anywhere in its polygon).
    """

    name = "f"
    layout_dependent = True

    def __init__(self, robot: RobotModel, min_normal_force: float) -> None:
        self.robot = robot
        self.min_normal_force = float(min_normal_force)

    def row_count(self, space: DecisionSpace) -> int:
        """Rows of this limit."""
        return space.m_max

    def rows(self, space: DecisionSpace, constraints: ContactConstraints) -> LimitRows:
        """Rows and state-independent bounds for the layout of ``constraints``."""
        f0 = space.force_offset
        matrix = _select(space, np.arange(f0, f0 + space.m_max))
        lower, upper = _unbounded(space.m_max)
        names = [f"f_slot{k}" for k in range(space.m_max)]
        for k, kind in enumerate(constraints.kinds):
            names[k] = f"f_{self.robot.feet[kind.foot].name}_{kind.element.value}_{kind.axis}"
        for k in constraints.normal_rows:
            lower[k] = self.min_normal_force if constraints.kinds[k].axis == "z" else 0.0
        return LimitRows(matrix, lower, upper, tuple(names))


class SupportPolygon(HardLimit):
    """``S f >= f_min``: every sole's load can be split among its active points, each pushing.

    ``S`` (:attr:`~raven_wbc.core.contact.ContactConstraints.support`, one row per hull
    edge of a sole's active points) keeps the centre of pressure inside the support polygon
    with a floor of ``f_min`` (N) per point; unused rows are unbounded.
    """

    name = "support"
    layout_dependent = True

    def __init__(self, robot: RobotModel, min_normal_force: float) -> None:
        self.robot = robot
        self.min_normal_force = float(min_normal_force)

    def row_count(self, space: DecisionSpace) -> int:
        """Rows of this limit."""
        return space.n_support

    def rows(self, space: DecisionSpace, constraints: ContactConstraints) -> LimitRows:
        """Rows and state-independent bounds for the layout of ``constraints``."""
        f0, m, k = space.force_offset, constraints.size, space.n_support
        matrix = np.zeros((k, space.n))
        lower, upper = _unbounded(k)
        names = [f"support_slot{i}" for i in range(k)]
        support = constraints.support
        if support is not None and support.shape[0]:
            rows = support.shape[0]
            matrix[:rows, f0 : f0 + m] = support
            lower[:rows] = self.min_normal_force
            for i, kind in enumerate(constraints.support_kinds):
                a, b = kind.edge
                names[i] = f"support_{self.robot.feet[kind.foot].name}_edge_{a}_{b}"
        return LimitRows(matrix, lower, upper, tuple(names))


class FrictionPyramid(HardLimit):
    """``F f <= 0``: the (inscribed) friction pyramid of the sticking feet's forces.

    ``F`` is built by :func:`~raven_wbc.core.contact.contact_constraints` with the friction
    coefficient the controller plans with; unused rows are unbounded.
    """

    name = "friction"
    layout_dependent = True

    def row_count(self, space: DecisionSpace) -> int:
        """Rows of this limit."""
        return space.n_friction

    def rows(self, space: DecisionSpace, constraints: ContactConstraints) -> LimitRows:
        """Rows and state-independent bounds for the layout of ``constraints``."""
        f0, m = space.force_offset, constraints.size
        k = space.n_friction
        matrix = np.zeros((k, space.n))
        lower, upper = _unbounded(k)
        fric = constraints.friction
        if m and fric.shape[0]:
            matrix[: fric.shape[0], f0 : f0 + m] = fric
            upper[: fric.shape[0]] = 0.0
        return LimitRows(matrix, lower, upper, tuple(f"friction_{i}" for i in range(k)))


class _JointAccelerationLimit(HardLimit):
    """Bounds on the actuated joints' accelerations (one row per actuated joint)."""

    physical = False
    names: tuple[str, ...] = ()

    def row_count(self, space: DecisionSpace) -> int:
        """Rows of this limit."""
        return space.na

    def rows(self, space: DecisionSpace, constraints: ContactConstraints) -> LimitRows:
        """Rows and state-independent bounds for the layout of ``constraints``."""
        lower, upper = _unbounded(space.na)
        return LimitRows(_select(space, space.actuated_v), lower, upper, self.names)


class JointPositionLimit(_JointAccelerationLimit):
    """Position limits of the actuated joints as acceleration bounds over a horizon h.

    Constant acceleration over h must not carry the joint past a limit:
    ``2 (q_min - q - h v) / h^2 <= qddot <= 2 (q_max - q - h v) / h^2`` (rad/s^2).
    """

    name = "qddot_position"

    def __init__(self, robot: RobotModel, horizon: float) -> None:
        self.names = tuple(f"qddot_{a}_position" for a in robot.actuated_names)
        q_index = np.asarray(robot.actuated_q, dtype=int)
        self._q_lower = robot.model.lowerPositionLimit[q_index].copy()
        self._q_upper = robot.model.upperPositionLimit[q_index].copy()
        self._gain = 2.0 / horizon**2
        self._horizon = horizon

    def affine_bounds(self, space: DecisionSpace) -> AffineBounds:
        """Rows in z = (q_a, v_a): gain (q_limit - q - h v) with gain 2 / h^2."""
        eye, gain = np.eye(space.na), self._gain
        rows = np.hstack([-gain * eye, -gain * self._horizon * eye])
        unbounded = np.full(space.na, np.inf)
        return AffineBounds(
            rows, gain * self._q_lower, -unbounded, rows.copy(), gain * self._q_upper, unbounded
        )


class JointSpeedLimit(_JointAccelerationLimit):
    """Speed limits of the actuated joints as acceleration bounds over a horizon h.

    ``(-w_max - v) / h <= qddot <= (w_max - v) / h`` (rad/s^2).
    """

    name = "qddot_speed"

    def __init__(self, robot: RobotModel, horizon: float) -> None:
        self.names = tuple(f"qddot_{a}_speed" for a in robot.actuated_names)
        self._v_max = robot.speed_limit.copy()
        self._inv_horizon = 1.0 / horizon

    def affine_bounds(self, space: DecisionSpace) -> AffineBounds:
        """Rows in z = (q_a, v_a): (-w_max - v) / h and (w_max - v) / h."""
        na, inv = space.na, self._inv_horizon
        rows = np.hstack([np.zeros((na, na)), -inv * np.eye(na)])
        unbounded = np.full(na, np.inf)
        return AffineBounds(
            rows, -inv * self._v_max, -unbounded, rows.copy(), inv * self._v_max, unbounded
        )


def build_limits(robot: RobotModel, limits: Limits, actuator: ActuatorModel) -> list[HardLimit]:
    """The hard limits a :class:`Limits` selection enforces, physical ones first."""
    out: list[HardLimit] = []
    if limits.torque:
        out.append(TorqueEnvelope(robot, actuator))
        if actuator.speed_droop:
            out.append(EndOfPeriodEnvelope(robot, actuator, limits.speed_horizon))
    if limits.unilateral:
        out.append(UnilateralContact(robot, limits.min_normal_force))
        if max_support_rows(robot):
            out.append(SupportPolygon(robot, limits.min_normal_force))
    if limits.friction:
        out.append(FrictionPyramid())
    if limits.joint_position:
        out.append(JointPositionLimit(robot, limits.horizon))
    if limits.joint_speed:
        out.append(JointSpeedLimit(robot, limits.speed_horizon))
    if limits.torque_rate is not None:
        out.append(TorqueRate(robot, limits.torque_rate))
    return out
