"""The balance reference for any legged robot: stand, reject pushes.

A reference source ``reference(t, state) -> {task name: TaskReference}`` for the controllers
(:class:`~raven_wbc.references.base.Reference`), providing the task names of
:data:`LEGGED_TASKS` (as does the vertical jump, :mod:`raven_wbc.references.jump`):

``com``, ``com_xy``, ``com_z``
    the whole-body CoM (m), all axes, horizontal, vertical;
``base_orientation``
    roll, pitch and yaw of the robot's base frame (rad,
    :class:`~raven_wbc.tasks.orientation.OrientationTask`);
``posture``
    the actuated joints (rad).

:class:`BalanceReference` holds the initial CoM, base orientation and posture; a push
(:class:`~raven_wbc.sim.simulator.ExternalPush`) is the simulator's, unknown to it.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from raven_wbc.controllers.base import RobotState
from raven_wbc.core.contact import ContactState
from raven_wbc.core.model import RobotModel
from raven_wbc.references.base import Reference
from raven_wbc.tasks.base import TaskReference, constant_reference

LEGGED_TASKS = ("com", "com_xy", "com_z", "base_orientation", "posture")
"""Task names the legged references provide references for."""


class BalanceReference(Reference):
    """Hold the initial CoM, base orientation and posture (``reference(t, state)``).

    Args:
        robot: the robot.
        q0: the configuration to hold.
    """

    phase: str = "STAND"

    def __init__(self, robot: RobotModel, q0: np.ndarray) -> None:
        self.robot = robot
        self.data = robot.model.createData()
        self.com0 = pin.centerOfMass(robot.model, self.data, q0).copy()
        pin.framesForwardKinematics(robot.model, self.data, q0)
        rotation = self.data.oMf[robot.frame_id(robot.base_frame)].rotation
        self.rpy0 = pin.rpy.matrixToRpy(rotation).copy()
        self.posture0 = q0[robot.actuated_q].copy()
        self.phase = "STAND"

    def reset(self) -> None:
        """Nothing to reset (kept for the reference-source interface)."""

    def contact_plan(self, t: float, state: RobotState) -> ContactState | None:
        """Plan with the measured contacts."""
        return None

    def hold(self, com: np.ndarray) -> dict[str, TaskReference]:
        """References that hold ``com`` (3,) at rest, the initial orientation and posture."""
        return {
            "com": constant_reference(com),
            "com_xy": constant_reference(com[:2]),
            "com_z": constant_reference(com[2]),
            "base_orientation": constant_reference(self.rpy0),
            "posture": constant_reference(self.posture0),
        }

    def __call__(self, t: float, state: RobotState) -> dict[str, TaskReference]:
        """References for every task of :data:`LEGGED_TASKS` at ``t``."""
        return self.hold(self.com0)
