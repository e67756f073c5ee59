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
        self._compiled: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._model_id: int | None = None

    def _compile(self, robot: RobotModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q indices, v indices, selection rows (k, nv), read-only), built once per model."""
        if self._compiled is None or self._model_id != id(robot.model):
            qi, vi = [], []
            for j in self.joints:
                if not robot.model.existJointName(j):
                    raise UnknownNameError("joint", j, [n for n in robot.model.names[1:]])
                jid = robot.model.getJointId(j)
                qi.append(robot.model.idx_qs[jid])
                vi.append(robot.model.idx_vs[jid])
            selection = np.zeros((self.dim, robot.nv))
            selection[np.arange(self.dim), vi] = 1.0
            selection.setflags(write=False)
            self._compiled = (np.array(qi), np.array(vi), selection)
            self._model_id = id(robot.model)
        return self._compiled

    def compute_value(self, robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """Joint angles (rad)."""
        return q[self._compile(robot)[0]]  # indexing with an array copies

    def compute_jacobian(self, robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """Selection rows (k, nv)."""
        return self._compile(robot)[2].copy()

    def compute_drift(
        self, robot: RobotModel, data: pin.Data, q: np.ndarray, v: np.ndarray
    ) -> np.ndarray:
        """Zero: joint coordinates have no drift."""
        return np.zeros(self.dim)
