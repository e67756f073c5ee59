"""Actuators: torque-speed envelope and power of a robot's actuated joints.

A DC motor behind a gearbox (``robot.speed_droop``):

Each actuator is a DC motor behind a gearbox of ratio ``N`` and efficiency ``eta``. Its
torque-speed envelope at the joint is the motor's linear line through the no-load speed
``w0 / N`` (the joint speed limit), with stall torque ``tau_s = N eta tau_s,motor``:

.. math::
    -\\tau_s (1 + \\omega / \\omega_0) \\le \\tau \\le \\tau_s (1 - \\omega / \\omega_0),
    \\qquad |\\tau| \\le \\tau_s,

i.e. the full stall torque is available when braking, and the motoring torque falls to zero
at the no-load speed. A joint back-driven beyond twice the no-load speed (|omega| > 2 omega_0,
by an impact or a push) leaves no torque within the current limit: the driver saturates in
voltage, and the motor delivers the end of its voltage line nearest the limit,
-tau_s (1 + omega / omega_0) (a braking torque above tau_s) for omega < -2 omega_0 and
tau_s (1 - omega / omega_0) for omega > 2 omega_0. In a model whose joints lump several legs' motors
(``leg_multiplicity``) the bounds are that many times one motor's.

Without motor data: a box ``|tau| <= tau_limit`` at any speed below the speed limit.

Power: a robot's :class:`PowerModel` (``robot.power_model``): :class:`MechanicalPower`
(``max(tau omega, 0)``, the default) or :class:`DCMotorPower` (winding losses included).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from raven_wbc.core.model import RobotModel


class MechanicalPower:
    """Mechanical power ``sum max(tau omega, 0)`` (W): no motor data, no regeneration."""

    def series(self, tau: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """Power (W) of each row of joint torques ``tau`` and speeds ``omega`` (N, n_act)."""
        return np.maximum(tau * omega, 0.0).sum(axis=1)


@dataclass(frozen=True)
class DCMotorPower:
    """Electrical power of DC motors behind gearboxes (W), no regeneration.

    Per motor: current I = tau_m / K_t with tau_m = tau / (n N eta) (one motor's share of a
    joint lumping ``n`` motors), P = R I^2 + K_t omega_m I with omega_m = N omega, clipped at 0
    (a braking motor returns nothing).

    Attributes:
        gear_ratio: N.
        gearbox_efficiency: eta in (0, 1].
        torque_constant: K_t (N m / A).
        winding_resistance: R (ohm).
        multiplicity: motors lumped into each modelled joint (n).
    """

    gear_ratio: float
    gearbox_efficiency: float
    torque_constant: float
    winding_resistance: float
    multiplicity: int = 1

    def series(self, tau: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """Power (W) of each row of joint torques ``tau`` and speeds ``omega`` (N, n_act)."""
        n = self.multiplicity
        current = tau / n / (self.gear_ratio * self.gearbox_efficiency) / self.torque_constant
        omega_motor = omega * self.gear_ratio
        power = self.winding_resistance * current**2 + self.torque_constant * omega_motor * current
        return n * np.maximum(power, 0.0).sum(axis=1)


PowerModel = MechanicalPower | DCMotorPower
"""How a robot's actuated joints draw power."""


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
            :attr:`~raven_wbc.core.model.RobotModel.torque_scale` (weakened motors).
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
        """Torque bounds at the velocity ``v`` (nv,) of the robot.

        Beyond twice the no-load speed the envelope is the single torque the voltage-limited
        motor delivers (lower = upper; see the module's docstring).
        """
        stall = self.stall_torque
        if not self.speed_droop:
            return TorqueBounds(-stall, stall.copy())
        drop = stall * v[self.actuated_v] / self.speed_limit
        low, high = -stall - drop, stall - drop  # the voltage line's window
        return TorqueBounds(
            np.minimum(np.maximum(-stall, low), high), np.maximum(np.minimum(stall, high), low)
        )

    def saturate(self, tau: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Clip ``tau`` into the envelope at ``v`` (what the motor drivers physically deliver)."""
        lo, hi = self.bounds(v)
        return np.minimum(np.maximum(tau, lo), hi)

    def excess(self, tau: np.ndarray, v: np.ndarray) -> np.ndarray:
        """How far ``tau`` lies outside the envelope at ``v`` (N m, 0 inside), per joint."""
        lo, hi = self.bounds(v)
        return np.maximum(0.0, np.maximum(tau - hi, lo - tau))

    def electrical_power_series(self, tau: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Power (W) of every row of ``tau`` (N, n_act) and ``v`` (N, nv) (the robot's model)."""
        v = np.asarray(v, dtype=float).reshape(-1, self.robot.nv)
        tau = np.asarray(tau, dtype=float).reshape(v.shape[0], len(self.actuated_v))
        return self.robot.power_model.series(tau, v[:, self.actuated_v])

    def electrical_power(self, tau: np.ndarray, v: np.ndarray) -> float:
        """Power (W) drawn by the actuated joints at one state (:class:`PowerModel`)."""
        return float(self.electrical_power_series(tau, v)[0])
