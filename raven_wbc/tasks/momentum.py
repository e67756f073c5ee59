"""Centroidal angular momentum task (velocity level)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from raven_wbc.core.model import RobotModel
from raven_wbc.tasks.base import Task
from raven_wbc.tasks.position import _axes


class AngularMomentumTask(Task):
    """Centroidal angular momentum k_G (kg m^2/s) about chosen world axes (``"y"`` planar).

    Velocity-level: the desired rate is ``kdot_ff - kd (k - k_d)``; ``kp`` is unused. The
    momentum is ``A_g v`` (the angular rows of the centroidal momentum matrix) and its rate
    ``A_g qddot + Adot_g v``. In the planar model the pitch rate is about -y, so a nose-up
    rotation has negative k_y.
    """

    velocity_level = True

    def __init__(
        self,
        name: str,
        axes: Sequence[str] | str = "y",
        kp: float | np.ndarray = 0.0,
        kd: float | np.ndarray = 20.0,
    ) -> None:
        self.axes = [3 + a for a in _axes(axes, name)]
        self.dim = len(self.axes)
        super().__init__(name, kp, kd)
        self._scratch: tuple[pin.Model, pin.Data] | None = None

    def compute_value(self, robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """Not a position: the momentum itself is the velocity-level quantity."""
        return np.zeros(self.dim)

    def compute_jacobian(self, robot: RobotModel, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """Angular rows of A_g (k, nv) (``data.Ag`` from compute_terms)."""
        return data.Ag[self.axes].copy()

    def compute_drift(
        self, robot: RobotModel, data: pin.Data, q: np.ndarray, v: np.ndarray
    ) -> np.ndarray:
        """Adot_g v (angular part), N m."""
        if self._scratch is None or self._scratch[0] is not robot.model:
            self._scratch = (robot.model, robot.model.createData())
        scratch = self._scratch[1]
        pin.computeCentroidalMomentumTimeVariation(robot.model, scratch, q, v, np.zeros(robot.nv))
        return np.asarray(scratch.dhg.angular)[[a - 3 for a in self.axes]].copy()
