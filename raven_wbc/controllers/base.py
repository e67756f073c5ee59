"""The interface every controller implements, what it returns, and what feeds it."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

import numpy as np

from raven_wbc.controllers.diagnostics import StepDiagnostics
from raven_wbc.core.contact import ContactState

if TYPE_CHECKING:
    pass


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
