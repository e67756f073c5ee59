"""Position tasks: a frame's or the centre of mass's world coordinates."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import ConfigError
from raven_wbc.tasks.base import Task

WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
AXES = {"x": 0, "y": 1, "z": 2}


def _axes(axes: Sequence[str] | str, name: str) -> list[int]:
    axes = list(axes)
    if not axes or any(a not in AXES for a in axes):
        raise ConfigError(f"task {name!r}: axes must be a non-empty subset of x, y, z, got {axes}")
    return [AXES[a] for a in axes]


class FramePositionTask(Task):
    """World position (m) of a frame's origin along chosen axes.

    Args:
        name: task name.
        frame: frame name (``base`` is the hip, ``body_com`` the body's CoM).
        axes: world axes, e.g. ``"x"`` (horizontal) or ``"z"`` (vertical).
        kp, kd: PD gains.
    """

    def __init__(
        self,
        name: str,
        frame: str,
        axes: Sequence[str] | str = "xz",
        kp: float | np.ndarray = 100.0,
        kd: float | np.ndarray = 20.0,
    ) -> None:
        self.frame = frame
        self.axes = _axes(axes, name)
        self.dim = len(self.axes)
        super().__init__(name, kp, kd)

    def compute_value(self, robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """Frame position along the axes (m)."""
        return data.oMf[robot.frame_id(self.frame)].translation[self.axes].copy()

    def compute_jacobian(self, robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """Linear rows of the world-aligned frame Jacobian (k, nv)."""
        jac = pin.getFrameJacobian(robot.model, data, robot.frame_id(self.frame), WORLD)
        return jac[self.axes]

    def compute_drift(
        self, robot: RobotModel, data: pin.Data, q: np.ndarray, v: np.ndarray
    ) -> np.ndarray:
        """Classical acceleration of the frame origin at qddot = 0 (m/s^2)."""
        acc = pin.getFrameClassicalAcceleration(
            robot.model, data, robot.frame_id(self.frame), WORLD
        )
        return acc.linear[self.axes].copy()


class ComTask(Task):
    """Whole-robot centre of mass (m) along world axes, or along one world direction.

    Args:
        name: task name.
        axes: world axes (``"x"``, ``"z"``, ``"xz"``...); ignored if ``direction`` is given.
        direction: a world direction (3,); the task is then the scalar d^T c / |d|.
        kp, kd: PD gains; ``kp = 0`` makes it a CoM *velocity* task.
    """

    def __init__(
        self,
        name: str,
        axes: Sequence[str] | str = "xz",
        kp: float | np.ndarray = 100.0,
        kd: float | np.ndarray = 20.0,
        direction: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        if direction is not None:
            d = np.asarray(direction, dtype=float).reshape(-1)
            if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-12:
                raise ConfigError(
                    f"task {name!r}: direction must be a non-zero 3-vector, got {direction!r}"
                )
            self.projection = (d / np.linalg.norm(d))[None, :]
        else:
            rows = np.eye(3)[_axes(axes, name)]
            self.projection = rows
        self.dim = self.projection.shape[0]
        super().__init__(name, kp, kd)

    def compute_value(self, robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """CoM position projected (m) (``data.com[0]`` from compute_terms)."""
        return self.projection @ data.com[0]

    def compute_jacobian(self, robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """Projected CoM Jacobian (k, nv) (``data.Jcom`` from compute_terms)."""
        return self.projection @ data.Jcom

    def compute_drift(
        self, robot: RobotModel, data: pin.Data, q: np.ndarray, v: np.ndarray
    ) -> np.ndarray:
        """CoM acceleration at qddot = 0, projected (m/s^2), from ``data.acom[0]``."""
        return self.projection @ data.acom[0]
