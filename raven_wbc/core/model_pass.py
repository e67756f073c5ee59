"""One control tick's model pass: kinematics, dynamics terms and external forces, once.

A controller evaluates the robot's model at the tick's state a single time and every part of
the tick reads the result: the tasks and the contact rows read ``data``, the equation of
motion reads ``terms`` and ``external``, and a reference that needs the robot's kinematics or
forces (the take-off's predicted speed, its free-flight acceleration) reads them too instead
of running its own Pinocchio passes (:meth:`raven_wbc.references.base.Reference.references`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from raven_wbc.core.dynamics import DynamicsTerms, compute_terms
from raven_wbc.core.forces import ExternalForceModel, ExternalForces
from raven_wbc.core.model import MEASURED_LIMIT_TOLERANCE, RobotModel


class ModelPass(NamedTuple):
    """The robot's model evaluated at one state and time.

    A controller passes its reference the pass of the very state and time it passes with
    it (:meth:`raven_wbc.references.base.Reference.references`); a reader checks only that
    it is of its own robot and force model (:meth:`serves`), not the state.

    Attributes:
        robot: the robot.
        data: its ``pin.Data`` at (q, v): ``computeAllTerms`` (joint placements, velocities,
            Jacobians, M, h, CoM position and velocity ``data.com[0]``, ``data.vcom[0]``),
            frame placements ``data.oMf`` and the CoM drift acceleration ``data.acom[0]``.
        q: configuration (nq,).
        v: velocity (nv,).
        t: time (s).
        terms: M (symmetric) and h at (q, v).
        forces: the external-force model that was evaluated.
        external: its value at (q, v, t).
    """

    robot: RobotModel
    data: pin.Data
    q: np.ndarray
    v: np.ndarray
    t: float
    terms: DynamicsTerms
    forces: ExternalForceModel
    external: ExternalForces

    def serves(self, robot: RobotModel, forces: ExternalForceModel | None = None) -> bool:
        """Whether this pass can stand for a reader's own evaluation of the model.

        A reader that was built for another robot object or another force model (a gust the
        controller does not know) computes its own figures instead.

        Args:
            robot: the reader's robot (the same object, not an equal one).
            forces: the reader's force model, when it reads the external forces.

        Returns:
            True if the pass is of ``robot`` and, when ``forces`` is given, evaluated it.
        """
        return self.robot is robot and (forces is None or self.forces is forces)


def compute_model_pass(
    robot: RobotModel,
    data: pin.Data,
    forces: ExternalForceModel,
    q: np.ndarray,
    v: np.ndarray,
    t: float,
) -> ModelPass:
    """Check (q, v) and evaluate the model once: terms, kinematics, external forces.

    Args:
        robot: the robot.
        data: a ``pin.Data`` of ``robot.model``, filled in place.
        forces: the external-force model to evaluate.
        q: configuration (nq,).
        v: velocity (nv,).
        t: time (s), for time-dependent forces (a scheduled actuator, a gust).

    Returns:
        The :class:`ModelPass` at (q, v, t).

    Raises:
        StateError: q or v of the wrong size, not finite or an invalid base quaternion, a
            joint further than :data:`~raven_wbc.core.model.MEASURED_LIMIT_TOLERANCE` beyond
            its limit, or ``data`` of another model.
    """
    q = robot.check_configuration(q, tolerance=MEASURED_LIMIT_TOLERANCE)
    v = robot.check_velocity(v)
    terms = compute_terms(robot, data, q, v, checked=True)
    return ModelPass(robot, data, q, v, t, terms, forces, forces.compute(data, q, t))
