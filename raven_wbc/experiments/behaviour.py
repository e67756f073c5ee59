"""Behaviours: what the robot should do in a scenario, behind one interface.

A :class:`Behaviour` reads its options (the scenario table named by :attr:`Behaviour.section`),
checks that the robot can perform it, builds the reference its controller follows
(:class:`~raven_wbc.references.base.Reference`), names the task directions its controller
definition may use, and computes the behaviour-specific section of the run's summary (a
dataclass: :attr:`raven_wbc.experiments.summary.Summary.metrics`) and its key instants.

Built in: ``balance`` and ``jump`` (:mod:`raven_wbc.experiments.legged`). Robot packages
register further behaviours under the ``raven_wbc.behaviours`` entry-point group, each entry a
:class:`Behaviour` instance.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from raven_wbc.core.forces import ExternalForceModel
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import ConfigError, UnknownNameError
from raven_wbc.plugins import registered
from raven_wbc.references.base import Reference
from raven_wbc.sim.log import SimLog

if TYPE_CHECKING:
    from raven_wbc.experiments.run import RecordingController, Run

ENTRY_POINT_GROUP = "raven_wbc.behaviours"
"""Entry-point group under which packages register their :class:`Behaviour`."""


class Behaviour:
    """A behaviour a scenario can name.

    Attributes:
        name: its name in a scenario (``behaviour = "jump"``).
        section: the scenario table holding its options (None: it has none).
        slow_motion: how many times slower than real time its animation plays by default
            (10 for a fast motion such as a take-off or a jump, 1 for standing or walking).
    """

    name: str = ""
    section: str | None = None
    slow_motion: float = 1.0

    def parse(self, table: Mapping[str, Any], source: str | None = None) -> Any:
        """Validate the behaviour's options (its section, {} when absent) into a spec.

        Raises:
            ConfigError: a bad option, naming the file.
        """
        if table:
            raise ConfigError(
                f"behaviour {self.name!r} has no options, got {dict(table)}", source=source
            )
        return None

    def check(self, robot: RobotModel, spec: Any, source: str | None = None) -> None:
        """Raise :class:`ConfigError` if ``robot`` cannot perform the behaviour."""

    def check_start(
        self, robot: RobotModel, spec: Any, q0: np.ndarray, source: str | None = None
    ) -> None:
        """Raise :class:`ConfigError` if the behaviour cannot be done from the start ``q0``.

        Called when a scenario loads, after :meth:`check`, with the scenario's initial
        configuration (a start that cannot stand is the run's
        :class:`~raven_wbc.exceptions.StateError`, not checked here). Default: any start.
        """

    def reference(
        self,
        robot: RobotModel,
        spec: Any,
        q0: np.ndarray,
        *,
        forces: ExternalForceModel,
        tasks: Collection[str],
    ) -> Reference:
        """The reference for a controller serving the task names ``tasks``."""
        raise NotImplementedError

    def directions(self, spec: Any) -> Mapping[str, np.ndarray] | None:
        """Named directions (unit world vectors) the controller's tasks may refer to."""
        return None

    def commanded(self, spec: Any) -> dict[str, Any]:
        """What the behaviour was asked to do, reported in the metrics (default nothing)."""
        return {}

    def metrics(
        self, robot: RobotModel, log: SimLog, spec: Any, recorder: RecordingController
    ) -> Any:
        """The behaviour-specific section of the summary (a dataclass)."""
        raise NotImplementedError

    def key_instants(self, log: SimLog, metrics: Any) -> dict[str, int]:
        """Log indices of the instants worth drawing (default: the first and the last)."""
        return {"initial": 0, "final": len(log) - 1}

    def plot(self, run: Run, path: Path) -> Path | None:
        """A figure of the run, written to ``path`` (default: none)."""
        return None


def behaviours() -> dict[str, Behaviour]:
    """{name: behaviour} of every behaviour a scenario can name (built in and registered).

    Raises:
        ConfigError: a registered entry point is not a :class:`Behaviour`.
    """
    from raven_wbc.experiments.legged import BALANCE, JUMP

    found: dict[str, Behaviour] = {BALANCE.name: BALANCE, JUMP.name: JUMP}
    for behaviour in registered(ENTRY_POINT_GROUP, Behaviour):
        if behaviour.name in found and found[behaviour.name] is not behaviour:
            raise ConfigError(f"two behaviours are called {behaviour.name!r}")
        found[behaviour.name] = behaviour
    return found


def behaviour(name: str, source: str | None = None) -> Behaviour:
    """The behaviour called ``name``.

    Raises:
        ConfigError: no such behaviour; the message lists the valid names.
    """
    known = behaviours()
    if name not in known:
        raise ConfigError(str(UnknownNameError("behaviour", name, sorted(known))), source=source)
    return known[name]
