"""What the controller measures: the true state, or the true state with sensor noise.

:class:`NoisySensors` wraps a controller: at every tick it hands the controller the state the
simulator integrates with zero-mean Gaussian noise added (seeded, reproducible), so the
controller plans with a state slightly off the truth while the simulator keeps the truth.
The configuration noise is a tangent-space displacement (``pin.integrate``), so a free-flyer's
quaternion stays a unit quaternion.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from raven_wbc.controllers.base import ControlCommand, Controller, RobotState
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import ConfigError


class NoisySensors:
    """A controller that sees the state through noisy sensors.

    Args:
        controller: the wrapped controller.
        robot: the model (its tangent space sizes the noise).
        std_q: standard deviation of the configuration noise (m or rad, per coordinate of v).
        std_v: standard deviation of the velocity noise (m/s or rad/s).
        seed: the noise's seed; :meth:`reset` restarts the same sequence.

    Raises:
        ConfigError: a negative or non-finite standard deviation, a non-integer seed.
    """

    def __init__(
        self,
        controller: Controller,
        robot: RobotModel,
        *,
        std_q: float,
        std_v: float,
        seed: int = 0,
    ) -> None:
        for name, value in (("std_q", std_q), ("std_v", std_v)):
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ConfigError(
                    f"sensor noise {name} must be a finite number >= 0, got {value!r}"
                )
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise ConfigError(f"sensor noise seed must be an integer, got {seed!r}")
        self.controller = controller
        self.robot = robot
        self.std_q, self.std_v, self.seed = float(std_q), float(std_v), seed
        self.rng = np.random.default_rng(seed)

    def reset(self) -> None:
        """Reset the controller and restart the noise sequence."""
        self.controller.reset()
        self.rng = np.random.default_rng(self.seed)

    def compute(self, state: RobotState, t: float) -> ControlCommand:
        """The controller's command for the measured (noisy) state."""
        nv = self.robot.nv
        dq = self.rng.normal(0.0, self.std_q, nv)
        dv = self.rng.normal(0.0, self.std_v, nv)
        seen = RobotState(pin.integrate(self.robot.model, state.q, dq), state.v + dv, state.contact)
        return self.controller.compute(seen, t)
