"""The vertical-jump reference for any legged robot.

:class:`VerticalJumpReference` is a state machine:

``STAND``
    hold, for ``stand`` seconds;
``PUSH``
    the CoM accelerates straight up with a = v*^2 / (2 h), v* the take-off speed and h the
    push height; horizontal CoM, orientation held;
``RELEASE``
    entered when the CoM's vertical speed reaches v* or it has risen h: the contact plan
    becomes FLIGHT for *all* feet at once and the legs are driven back to the initial
    posture, so every foot's force falls to zero together and the feet leave together;
``FLIGHT``
    no foot on the ground: legs hold the initial posture;
``LANDING``
    after the first touchdown: the measured contacts again, the CoM brought back to its
    standing height under where it landed, at rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from raven_wbc.controllers.base import RobotState
from raven_wbc.core.contact import ContactState, FootContact
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import ConfigError
from raven_wbc.references.balance import BalanceReference
from raven_wbc.tasks.base import TaskReference, constant_reference

JUMP_PHASES = ("STAND", "PUSH", "RELEASE", "FLIGHT", "LANDING")


@dataclass(frozen=True)
class JumpSpec:
    """A vertical jump.

    Attributes:
        stand: standing time before the push (s).
        speed: vertical CoM take-off speed v* (m/s).
        push_height: CoM rise h over which the push reaches v* (m).
    """

    stand: float = 0.1
    speed: float = 0.6
    push_height: float = 0.05

    def __post_init__(self) -> None:
        for name in ("stand", "speed", "push_height"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"jump {name} must be finite and >= 0, got {value}")
        if self.push_height <= 0 or self.speed <= 0:
            raise ConfigError("jump speed and push_height must be > 0")

    @property
    def acceleration(self) -> float:
        """Push acceleration v*^2 / (2 h) (m/s^2)."""
        return self.speed**2 / (2.0 * self.push_height)


class VerticalJumpReference(BalanceReference):
    """The vertical-jump state machine (see the module docstring).

    Args:
        robot: the robot.
        q0: the standing configuration.
        spec: the jump.
    """

    phases = JUMP_PHASES

    def __init__(self, robot: RobotModel, q0: np.ndarray, spec: JumpSpec) -> None:
        super().__init__(robot, q0)
        self.spec = spec
        self.phase_times: dict[str, float] = {"STAND": 0.0}
        self._landing_com: np.ndarray | None = None

    def reset(self) -> None:
        """Back to STAND."""
        self.phase = "STAND"
        self.phase_times = {"STAND": 0.0}
        self._landing_com = None

    def _enter(self, phase: str, t: float) -> None:
        self.phase = phase
        self.phase_times.setdefault(phase, t)

    def update_phase(self, t: float, state: RobotState) -> str:
        """Advance STAND -> PUSH -> RELEASE -> FLIGHT -> LANDING (never back)."""
        spec = self.spec
        in_contact = state.contact.in_contact
        if self.phase == "STAND" and t >= spec.stand:
            self._enter("PUSH", t)
        if self.phase == "PUSH":
            pin.centerOfMass(self.robot.model, self.data, state.q, state.v)
            rise = float(self.data.com[0][2] - self.com0[2])
            if float(self.data.vcom[0][2]) >= spec.speed or rise >= spec.push_height:
                self._enter("RELEASE", t)
        if self.phase in ("PUSH", "RELEASE") and not in_contact:
            self._enter("FLIGHT", t)
        if self.phase == "FLIGHT" and in_contact:
            pin.centerOfMass(self.robot.model, self.data, state.q)
            self._landing_com = np.array([*self.data.com[0][:2], self.com0[2]])
            self._enter("LANDING", t)
        return self.phase

    def contact_plan(self, t: float, state: RobotState) -> ContactState | None:
        """FLIGHT for every foot during RELEASE; the measured contacts otherwise."""
        if self.phase == "RELEASE":
            return ContactState(tuple(FootContact() for _ in state.contact.feet))
        return None

    def __call__(self, t: float, state: RobotState) -> dict[str, TaskReference]:
        """References for every task of :data:`LEGGED_TASKS` at ``t``."""
        phase = self.update_phase(t, state)
        if phase == "STAND":
            return self.hold(self.com0)
        if phase == "PUSH":
            a = self.spec.acceleration
            tt = t - self.phase_times["PUSH"]
            com = self.com0 + np.array([0.0, 0.0, 0.5 * a * tt**2])
            refs = self.hold(com)
            refs["com"] = constant_reference(
                com, np.array([0.0, 0.0, a * tt]), np.array([0.0, 0.0, a])
            )
            refs["com_z"] = constant_reference(com[2], a * tt, a)
            return refs
        if phase == "LANDING":
            assert self._landing_com is not None
            return self.hold(self._landing_com)
        # RELEASE and FLIGHT: the CoM is ballistic (no reachable goal); legs to the posture
        pin.centerOfMass(self.robot.model, self.data, state.q, state.v)
        com, vcom = self.data.com[0].copy(), self.data.vcom[0].copy()
        refs = self.hold(com)
        refs["com"] = constant_reference(com, vcom)
        refs["com_xy"] = constant_reference(com[:2], vcom[:2])
        refs["com_z"] = constant_reference(com[2], vcom[2])
        return refs
