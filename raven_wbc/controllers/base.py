"""The interface every controller implements, what it returns, and what feeds it."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

import numpy as np

from raven_wbc.contact import ContactState
from raven_wbc.controllers.diagnostics import StepDiagnostics
from raven_wbc.exceptions import ConfigError

if TYPE_CHECKING:
    from raven_wbc.tasks.base import TaskReference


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


class Reference:
    """A source of task references for a controller: ``reference(t, state)``.

    Subclasses implement :meth:`__call__`; a reference with phases also overrides
    :meth:`reset`, :meth:`contact_plan` and :attr:`phase`. A plain function
    ``(t, state) -> {task name: TaskReference}`` is wrapped by :func:`as_reference`.

    Attributes:
        phase: the current phase of a reference with a state machine (None otherwise).
    """

    phase: str | None = None

    def __call__(self, t: float, state: RobotState) -> dict[str, TaskReference]:
        """{task name: reference} at time ``t`` (s) for ``state``."""
        raise NotImplementedError

    def reset(self) -> None:
        """Back to the initial phase before a new run (default: nothing to reset)."""

    def contact_plan(self, t: float, state: RobotState) -> ContactState | None:
        """The contact state the controller should plan with; None: the measured one."""
        return None


class FunctionReference(Reference):
    """A plain function ``(t, state) -> references`` as a :class:`Reference`."""

    def __init__(self, function: Callable[[float, RobotState], dict[str, TaskReference]]):
        self.function = function

    def __call__(self, t: float, state: RobotState) -> dict[str, TaskReference]:
        """The function's references."""
        return self.function(t, state)


def as_reference(source: Reference | Callable[..., Any]) -> Reference:
    """``source`` as a :class:`Reference` (a plain function is wrapped).

    Raises:
        ConfigError: ``source`` is neither a Reference nor callable.
    """
    if isinstance(source, Reference):
        return source
    if callable(source):
        return FunctionReference(source)
    raise ConfigError(
        f"reference {source!r} is not a Reference nor a function (t, state) -> "
        "{task name: TaskReference}"
    )
