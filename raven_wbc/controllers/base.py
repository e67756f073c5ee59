"""The interface every controller implements, what it returns, and what feeds it."""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

import numpy as np

from raven_wbc.controllers.diagnostics import StepDiagnostics
from raven_wbc.core.contact import ContactState, FootContact
from raven_wbc.core.model import MEASURED_LIMIT_TOLERANCE
from raven_wbc.exceptions import StateError

if TYPE_CHECKING:
    from raven_wbc.core.model import RobotModel


class RobotState(NamedTuple):
    """What a controller sees at a control tick.

    Attributes:
        q: configuration (nq,).
        v: velocity (nv,).
        contact: the contact state of the feet.
    """

    q: np.ndarray
    v: np.ndarray
    contact: ContactState


def checked_state(
    robot: RobotModel, state: RobotState, t: float, *, arrays: bool = True
) -> RobotState:
    """``state`` checked at a controller's boundary, its q and v as float arrays.

    Args:
        robot: the controlled robot.
        state: what the controller was given.
        t: the time it was given (s).
        arrays: also check q and v (shape, finite, the base quaternion, the joints within
            :data:`~raven_wbc.core.model.MEASURED_LIMIT_TOLERANCE` of their limits); False
            when the caller's model pass checks them.

    Raises:
        StateError: t not a finite number, q or v malformed, or a contact state that is not
            a :class:`~raven_wbc.core.contact.ContactState` of one
            :class:`~raven_wbc.core.contact.FootContact` per foot (what the simulator gives
            a controller: ``ContactState.for_controller``).
    """
    if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
        raise StateError("t", f"must be a finite time in s, got {t!r}")
    contact = state.contact
    n_feet = len(robot.feet)
    if (
        not isinstance(contact, ContactState)
        or len(contact.feet) != n_feet
        or not all(isinstance(f, FootContact) for f in contact.feet)
    ):
        got = (
            f"{len(contact.feet)} entries"
            if isinstance(contact, ContactState)
            else type(contact).__name__
        )
        raise StateError(
            "contact",
            f"must be a ContactState of one FootContact per foot ({n_feet}), got {got}",
        )
    if not arrays:
        return state
    q = robot.check_configuration(state.q, tolerance=MEASURED_LIMIT_TOLERANCE)
    return RobotState(q, robot.check_velocity(state.v), contact)


class ControlCommand(NamedTuple):
    """A controller's output.

    Attributes:
        tau: actuated joint torques (hips, ankles), N m.
        qddot: the joint accelerations the controller expects (nv,), or None.
        forces: the contact forces it expects (one per contact row), or None.
        info: the step's :class:`StepDiagnostics` (the same fields for every controller of
            the package); a read-only empty mapping for a controller that reports none.
    """

    tau: np.ndarray
    qddot: np.ndarray | None = None
    forces: np.ndarray | None = None
    info: StepDiagnostics | Mapping[str, Any] = MappingProxyType({})


class Controller(Protocol):
    """A torque controller: ``compute(state, t) -> ControlCommand``."""

    def reset(self) -> None:
        """Forget internal state (warm starts, references) before a new run."""

    def compute(self, state: RobotState, t: float) -> ControlCommand:
        """Torques for ``state`` at time ``t`` (s)."""
