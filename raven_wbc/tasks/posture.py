"""Joint posture task."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import UnknownNameError
from raven_wbc.tasks.base import Task


class PostureTask(Task):
    """Angles (rad) of named one-dof joints, e.g. ``["hip", "ankle"]`` (planar model)."""

    def __init__(
        self,
        name: str,
        joints: Sequence[str],
        kp: float | np.ndarray = 100.0,
        kd: float | np.ndarray = 20.0,
    ) -> None:
        self.joints = list(joints)
        self.dim = len(self.joints)
        super().__init__(name, kp, kd)
        self._indices: tuple[np.ndarray, np.ndarray] | None = None
        self._model_id: int | None = None

    def _idx(self, robot: RobotModel) -> tuple[np.ndarray, np.ndarray]:
        if self._indices is None or self._model_id != id(robot.model):
            qi, vi = [], []
            for j in self.joints:
                if not robot.model.existJointName(j):
                    raise UnknownNameError("joint", j, [n for n in robot.model.names[1:]])
                jid = robot.model.getJointId(j)
                qi.append(robot.model.idx_qs[jid])
                vi.append(robot.model.idx_vs[jid])
            self._indices = (np.array(qi), np.array(vi))
            self._model_id = id(robot.model)
        return self._indices

    def compute_value(self, robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """Joint angles (rad)."""
        return q[self._idx(robot)[0]].copy()

    def compute_jacobian(self, robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """Selection rows (k, nv)."""
        jac = np.zeros((self.dim, robot.nv))
        jac[np.arange(self.dim), self._idx(robot)[1]] = 1.0
        return jac

    def compute_drift(
        self, robot: RobotModel, data: pin.Data, q: np.ndarray, v: np.ndarray
    ) -> np.ndarray:
        """Zero: joint coordinates have no drift."""
        return np.zeros(self.dim)
