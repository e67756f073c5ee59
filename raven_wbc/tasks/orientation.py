"""Frame orientation task: roll, pitch and yaw angles of a frame in the world."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import ConfigError
from raven_wbc.tasks.base import Task

WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
ANGLES = {"roll": 0, "pitch": 1, "yaw": 2}


class OrientationTask(Task):
    """Roll, pitch and/or yaw (rad) of a frame: Z-Y-X angles, R = Rz(yaw) Ry(pitch) Rx(roll).

    With w the frame's world angular velocity and E(rpy) the map ``w = E rpy_dot``
    (``pin.rpy.computeRpyJacobian`` in the world frame), the task is exact:

    .. math::
        \\dot{rpy} = E^{-1} J_\\omega v, \\qquad
        \\ddot{rpy} = E^{-1} (J_\\omega \\ddot q + \\dot J_\\omega v - \\dot E \\dot{rpy}),

    away from the gimbal lock at pitch = +-90 deg. Pitch here is Pinocchio's (about +y, nose
    *down* positive for a base whose x points forward); :class:`~raven_wbc.tasks.pitch.PitchTask`
    is nose-up positive.

    Args:
        name: task name.
        frame: frame name (``robot.base_frame`` for the base; ``@base`` in a definition).
        angles: subset of ``("roll", "pitch", "yaw")``.
        kp, kd: PD gains.
    """

    def __init__(
        self,
        name: str,
        frame: str = "base",
        angles: Sequence[str] | str = ("roll", "yaw"),
        kp: float | np.ndarray = 100.0,
        kd: float | np.ndarray = 20.0,
    ) -> None:
        names = [angles] if isinstance(angles, str) else list(angles)
        if not names or any(a not in ANGLES for a in names) or len(set(names)) != len(names):
            raise ConfigError(
                f"task {name!r}: angles must be distinct names among {tuple(ANGLES)}, "
                f"got {angles!r}"
            )
        self.frame = frame
        self.angles = [ANGLES[a] for a in names]
        self.dim = len(self.angles)
        super().__init__(name, kp, kd)

    def _rpy(self, robot: RobotModel, data: pin.Data) -> tuple[np.ndarray, np.ndarray]:
        rpy = pin.rpy.matrixToRpy(data.oMf[robot.frame_id(self.frame)].rotation)
        e_inv = pin.rpy.computeRpyJacobianInverse(rpy, pin.ReferenceFrame.WORLD)
        return rpy, e_inv

    def compute_value(self, robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """The selected angles (rad)."""
        return self._rpy(robot, data)[0][self.angles]

    def position_error(self, value: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Angle errors wrapped to [-pi, pi) (rad): yaw pi + 0.01 against pi - 0.01 is 0.02."""
        diff = np.asarray(value - target, dtype=float)
        return diff - 2.0 * np.pi * np.floor((diff + np.pi) / (2.0 * np.pi))

    def compute_jacobian(self, robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """Rows of E^-1 J_omega (k, nv)."""
        _, e_inv = self._rpy(robot, data)
        return self._jacobian(robot, data, e_inv)

    def compute_drift(
        self, robot: RobotModel, data: pin.Data, q: np.ndarray, v: np.ndarray
    ) -> np.ndarray:
        """E^-1 (Jdot_omega v - Edot rpy_dot) (rad/s^2)."""
        return self._drift(robot, data, *self._rpy(robot, data))

    def compute_kinematics(
        self, robot: RobotModel, data: pin.Data, q: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(J, Jdot v, the angles) with the frame's roll-pitch-yaw and E^-1 computed once."""
        rpy, e_inv = self._rpy(robot, data)
        return (
            self._jacobian(robot, data, e_inv),
            self._drift(robot, data, rpy, e_inv),
            rpy[self.angles],
        )

    def _jacobian(self, robot: RobotModel, data: pin.Data, e_inv: np.ndarray) -> np.ndarray:
        jac = pin.getFrameJacobian(robot.model, data, robot.frame_id(self.frame), WORLD)[3:]
        return (e_inv @ jac)[self.angles]

    def _drift(
        self, robot: RobotModel, data: pin.Data, rpy: np.ndarray, e_inv: np.ndarray
    ) -> np.ndarray:
        fid = robot.frame_id(self.frame)
        omega = pin.getFrameVelocity(robot.model, data, fid, WORLD).angular
        alpha = pin.getFrameAcceleration(robot.model, data, fid, WORLD).angular
        rpy_dot = e_inv @ omega
        e_dot = pin.rpy.computeRpyJacobianTimeDerivative(rpy, rpy_dot, pin.ReferenceFrame.WORLD)
        return (e_inv @ (alpha - e_dot @ rpy_dot))[self.angles]
