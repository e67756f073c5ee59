"""Passive joint holding: PD on the actuated joints (the paper's flight behaviour)."""

from __future__ import annotations

import numpy as np

from raven_wbc.controllers.base import ControlCommand, RobotState, checked_state
from raven_wbc.controllers.diagnostics import StepDiagnostics
from raven_wbc.core.model import RobotModel


class JointHold:
    """Hold the hips and ankles at fixed angles with a PD law, tau = kp (q* - q) - kd qdot.

    Args:
        robot: the robot.
        kp: stiffness (N m/rad), per modelled joint.
        kd: damping (N m s/rad).
        target: joint angles to hold (one per actuated joint); default: those of the first
            state seen after :meth:`reset`.
        feedforward: constant torques added to the PD (e.g. from
            :func:`raven_wbc.core.dynamics.static_torques`), N m.
    """

    def __init__(
        self,
        robot: RobotModel,
        kp: float = 5.0,
        kd: float = 0.1,
        target: np.ndarray | None = None,
        feedforward: np.ndarray | None = None,
    ) -> None:
        self.robot = robot
        self.kp = kp
        self.kd = kd
        self.feedforward = (
            np.zeros(len(robot.actuated_v))
            if feedforward is None
            else np.asarray(feedforward, dtype=float)
        )
        self._initial_target = None if target is None else np.asarray(target, dtype=float)
        self._q_index = robot.actuated_q
        self.target = self._initial_target

    def reset(self) -> None:
        """Forget the held target (it is taken again from the next state)."""
        self.target = self._initial_target

    def compute(self, state: RobotState, t: float) -> ControlCommand:
        """PD torques at ``state``."""
        state = checked_state(self.robot, state, t)
        q_act = state.q[self._q_index]
        if self.target is None:
            self.target = q_act.copy()
        tau = (
            self.feedforward
            + self.kp * (self.target - q_act)
            - self.kd * state.v[self.robot.actuated_v]
        )
        return ControlCommand(tau, info=StepDiagnostics())


class ZeroTorque:
    """No actuation at all (limp legs)."""

    def __init__(self, robot: RobotModel) -> None:
        self.n = len(robot.actuated_v)

    def reset(self) -> None:
        """Nothing to reset."""

    def compute(self, state: RobotState, t: float) -> ControlCommand:
        """Zero torques."""
        return ControlCommand(np.zeros(self.n), info=StepDiagnostics())
