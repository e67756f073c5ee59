"""Actuators: torque-speed envelope and power of a robot's actuated joints.

RAVEN (``robot.speed_droop``):

Each actuator is a DC motor behind a gearbox of ratio ``N`` and efficiency ``eta``. Its
torque-speed envelope at the joint is the motor's linear line through the no-load speed
``w0 / N`` (the joint speed limit), with stall torque ``tau_s = N eta tau_s,motor``:

.. math::
    -\\tau_s (1 + \\omega / \\omega_0) \\le \\tau \\le \\tau_s (1 - \\omega / \\omega_0),
    \\qquad |\\tau| \\le \\tau_s,

i.e. the full stall torque is available when braking, and the motoring torque falls to zero
at the no-load speed. In the planar model each joint stands for both legs' motors, so its
bounds are ``leg_multiplicity`` times one motor's.

Other robots (no motor data, :mod:`raven_wbc.robots`): a box ``|tau| <= tau_limit`` at any
speed below the speed limit, and the *mechanical* power ``max(tau omega, 0)`` in place of the
electrical one.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from raven_wbc.model import RavenModel, RobotModel


class TorqueBounds(NamedTuple):
    """Joint torque bounds (N m) for the actuated joints at the current joint speeds."""

    lower: np.ndarray
    upper: np.ndarray


class ActuatorModel:
    """The envelope and power model of a robot's actuated joints.

    Args:
        robot: the robot.
        torque_scale: multiplies the stall torque (e.g. 0.7 for "limits tightened 30 %"), one
            value or one per actuated joint; applied on top of the robot's own
            :attr:`~raven_wbc.model.RobotModel.torque_scale` (weakened motors).
    """

    def __init__(self, robot: RobotModel, torque_scale: float | np.ndarray = 1.0) -> None:
        n = len(robot.actuated_v)
        self.robot = robot
        self.actuated_v = robot.actuated_v
        self.speed_limit = robot.speed_limit.copy()
        self.speed_droop = robot.speed_droop
        self.stall_torque = (
            robot.torque_limit
            * robot.torque_scale
            * np.broadcast_to(np.asarray(torque_scale, dtype=float), (n,))
        )

    def bounds(self, v: np.ndarray) -> TorqueBounds:
        """Torque bounds at the velocity ``v`` (nv,) of the robot."""
        stall = self.stall_torque
        if not self.speed_droop:
            return TorqueBounds(-stall, stall.copy())
        drop = stall * v[self.actuated_v] / self.speed_limit
        return TorqueBounds(np.maximum(-stall, -stall - drop), np.minimum(stall, stall - drop))

    def saturate(self, tau: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Clip ``tau`` into the envelope at ``v`` (what the motor drivers physically deliver)."""
        lo, hi = self.bounds(v)
        return np.minimum(np.maximum(tau, lo), hi)

    def excess(self, tau: np.ndarray, v: np.ndarray) -> np.ndarray:
        """How far ``tau`` lies outside the envelope at ``v`` (N m, 0 inside), per joint."""
        lo, hi = self.bounds(v)
        return np.maximum(0.0, np.maximum(tau - hi, lo - tau))

    def electrical_power_series(self, tau: np.ndarray, v: np.ndarray) -> np.ndarray:
        """:meth:`electrical_power` of every row of ``tau`` (N, n_act) and ``v`` (N, nv) (W)."""
        tau = np.asarray(tau, dtype=float).reshape(-1, len(self.actuated_v))
        v = np.asarray(v, dtype=float).reshape(tau.shape[0], -1)
        if not isinstance(self.robot, RavenModel):
            return np.maximum(tau * v[:, self.actuated_v], 0.0).sum(axis=1)
        act = self.robot.params.actuator
        n = self.robot.leg_multiplicity
        tau = np.asarray(tau, dtype=float).reshape(-1, len(self.actuated_v))
        v = np.asarray(v, dtype=float).reshape(tau.shape[0], -1)
        current = tau / n / (act.gear_ratio * act.gearbox_efficiency) / act.torque_constant
        omega_motor = v[:, self.actuated_v] * act.gear_ratio
        power = act.winding_resistance * current**2 + act.torque_constant * omega_motor * current
        return n * np.maximum(power, 0.0).sum(axis=1)

    def electrical_power(self, tau: np.ndarray, v: np.ndarray) -> float:
        """Electrical power (W) drawn by the leg motors, no regeneration.

        Per motor: current I = tau_m / K_t with tau_m = tau / (N eta) (one motor's share),
        P = R I^2 + K_t omega_m I, clipped at 0 (a braking motor returns nothing).
        """
        if not isinstance(self.robot, RavenModel):
            return float(np.maximum(tau * v[self.actuated_v], 0.0).sum())
        act = self.robot.params.actuator
        n = self.robot.leg_multiplicity
        tau_motor = tau / n / (act.gear_ratio * act.gearbox_efficiency)
        current = tau_motor / act.torque_constant
        omega_motor = v[self.actuated_v] * act.gear_ratio
        power = act.winding_resistance * current**2 + act.torque_constant * omega_motor * current
        return float(n * np.sum(np.maximum(power, 0.0)))
