"""The external-force protocol: every non-motor force a robot's model includes.

Passive elements (springs), propulsion and aerodynamics enter the equation of motion as one
generalized force on the right-hand side,

.. math:: M(q)\\ddot q + h(q, \\dot q) = S^T \\tau + J_c^T f_c + f_{ext}(q, \\dot q, t),

and the simulator and every controller evaluate the same :class:`ExternalForceModel`: the
controllers with the one they know about, the simulator with the true one (they may differ: a
gust, a wrong model). The base class is the zero force; a robot package subclasses it
(:attr:`raven_wbc.core.model.RobotModel.forces` is the robot's default). Point forces are
mapped with the linear rows of the frame Jacobian in the world-aligned frame,
``f_gen = J_p^T F_world`` (:func:`point_force_to_generalized`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from raven_wbc.exceptions import ModelError

WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class ExternalForces(NamedTuple):
    """The external generalized force at one state, with its parts for logs and diagnostics.

    Attributes:
        total: the whole generalized force (nv,), N or N m per coordinate.
        spring: its elastic part (nv,) (included in ``total``).
        points_world: the world force (N) of each of the model's named point forces,
            shape (len(point_names), 3), in :attr:`ExternalForceModel.point_names` order.
    """

    total: np.ndarray
    spring: np.ndarray
    points_world: np.ndarray


def point_force_to_generalized(
    model: pin.Model, data: pin.Data, frame_id: int, force_world: np.ndarray
) -> np.ndarray:
    """The generalized force (nv,) of a world force (3,) applied at a frame's origin.

    Needs ``pin.computeJointJacobians`` and ``pin.updateFramePlacements`` for the current q.
    """
    jac = pin.getFrameJacobian(model, data, frame_id, WORLD)[:3]
    return jac.T @ force_world


class ExternalForceModel:
    """No external force: the base class of every robot's force model.

    Subclasses override :meth:`compute` (and :meth:`spring_torques`,
    :meth:`stored_energy_series`, :meth:`power_series` when they have springs or powered
    force actuators). :meth:`compute` receives ``data`` holding the kinematics of (q, v) --
    joint Jacobians, frame placements and velocities (``pin.computeAllTerms`` plus
    ``pin.updateFramePlacements``) -- and the time t (s).

    Args:
        nv: the robot's velocity size.
    """

    point_names: tuple[str, ...] = ()
    """Names of the point forces :meth:`compute` reports in ``points_world`` (logged)."""

    def __init__(self, nv: int) -> None:
        self.nv = int(nv)
        self._zero = np.zeros(self.nv)
        self._no_points = np.zeros((len(self.point_names), 3))

    def compute(self, data: pin.Data, q: np.ndarray, t: float) -> ExternalForces:
        """The external forces at (q, v, t); this base model returns zeros."""
        return ExternalForces(self._zero.copy(), self._zero.copy(), self._no_points.copy())

    def spring_torques(self, q: np.ndarray) -> np.ndarray:
        """The elastic generalized force at ``q`` (nv,), N m; zero here."""
        return np.zeros(self.nv)

    def stored_energy_series(self, configurations: np.ndarray) -> np.ndarray:
        """Elastic energy (J) stored at each row of ``configurations`` (N, nq); zero here."""
        return np.zeros(np.asarray(configurations).shape[0])

    def power_series(self, t: np.ndarray) -> np.ndarray:
        """Electrical power (W) the force actuators draw at the times ``t`` (N,); zero here."""
        return np.zeros(np.asarray(t).shape[0])

    def __repr__(self) -> str:
        return f"{type(self).__name__}(nv={self.nv})"


def check_force_model(forces: ExternalForceModel | None, nv: int) -> ExternalForceModel | None:
    """``forces`` if it is an :class:`ExternalForceModel` for ``nv`` velocities (or None).

    Raises:
        ModelError: anything else (a number, another robot's model).
    """
    if forces is None:
        return None
    if not isinstance(forces, ExternalForceModel) or forces.nv != nv:
        raise ModelError(
            f"forces must be an ExternalForceModel of this robot (nv = {nv}), got {forces!r}; "
            "build one with robot.external_force_model(...)"
        )
    return forces
