"""Base pitch task (the null-space cascade's first priority)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from raven_wbc.core.model import RobotModel
from raven_wbc.tasks.base import Task

WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class PitchTask(Task):
    """Base pitch angle (rad, nose-up positive), of the robot's base frame.

    Planar model: the coordinate q[2] itself. 3D model: the angle of the base's forward axis
    above the horizontal, ``atan2(R[2, 0], R[0, 0])``; its rate is the world angular velocity
    about -y (exact when roll and yaw are zero).
    """

    dim = 1

    def compute_value(self, robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """Pitch (rad)."""
        if robot.kind == "planar":
            return np.array([q[2]])
        rot = data.oMf[robot.frame_id(robot.base_frame)].rotation
        return np.array([math.atan2(rot[2, 0], rot[0, 0])])

    def compute_jacobian(self, robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """Pitch Jacobian d pitch / dq (1, nv)."""
        if robot.kind == "planar":
            jac = np.zeros((1, robot.nv))
            jac[0, 2] = 1.0
            return jac
        full = pin.getFrameJacobian(robot.model, data, robot.frame_id(robot.base_frame), WORLD)
        return -full[4:5]

    def compute_drift(
        self, robot: RobotModel, data: pin.Data, q: np.ndarray, v: np.ndarray
    ) -> np.ndarray:
        """Jdot v (rad/s^2)."""
        if robot.kind == "planar":
            return np.zeros(1)
        acc = pin.getFrameAcceleration(robot.model, data, robot.frame_id(robot.base_frame), WORLD)
        return np.array([-acc.angular[1]])
