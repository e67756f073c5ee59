"""The reference protocol: what feeds a controller's tasks at every tick.

A reference is a :class:`Reference` (a base class, subclassed by every behaviour) or any
plain function ``(t, state) -> {task name: TaskReference}`` (wrapped by :func:`as_reference`).
Controllers call ``reference.references(t, state, model)`` for the task references (``model``
is the tick's :class:`~raven_wbc.core.model_pass.ModelPass`; by default this is
``reference(t, state)``), ``contact_plan(t, state)`` for the contact state to plan with (None:
the measured one) and ``reset()`` before a run; ``phase`` names the current phase of a
reference with a state machine.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from raven_wbc.exceptions import ConfigError

if TYPE_CHECKING:
    from raven_wbc.controllers.base import RobotState
    from raven_wbc.core.contact import ContactState
    from raven_wbc.core.model_pass import ModelPass
    from raven_wbc.tasks.base import TaskReference


class Reference:
    """A source of task references for a controller: ``reference(t, state)``.

    Subclasses implement :meth:`__call__`; a reference with phases also overrides
    :meth:`reset`, :meth:`contact_plan` and :attr:`phase`. A reference that needs the robot's
    kinematics or forces overrides :meth:`references` to read the controller's model pass
    instead of evaluating the model again (and implements ``__call__`` through it, with no
    pass). A plain function
    ``(t, state) -> {task name: TaskReference}`` is wrapped by :func:`as_reference`.

    Attributes:
        phase: the current phase of a reference with a state machine (None otherwise).
        phases: the phases it can be in (empty: not declared); a controller checks the
            phase names of its per-phase task orders against them.
    """

    phase: str | None = None
    phases: tuple[str, ...] = ()

    def __call__(self, t: float, state: RobotState) -> dict[str, TaskReference]:
        """{task name: reference} at time ``t`` (s) for ``state``."""
        raise NotImplementedError

    def references(
        self, t: float, state: RobotState, model: ModelPass | None = None
    ) -> dict[str, TaskReference]:
        """What controllers call: the references at ``t`` given the tick's model pass.

        ``model`` holds the robot's kinematics, terms and external forces at ``state``,
        computed once by the controller (:func:`raven_wbc.core.model_pass.compute_model_pass`);
        None when there is none. The default ignores it and returns ``self(t, state)``.
        """
        return self(t, state)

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
