"""Exceptions raised by raven_wbc.

Every error the package raises on purpose derives from :class:`RavenError`, so a caller can
catch the whole family with one ``except`` clause. Subclasses carry the offending value and,
where there is a finite set of valid choices, the list of those choices.
"""

from __future__ import annotations

from collections.abc import Iterable


class RavenError(Exception):
    """Root of every exception raised by raven_wbc."""


class ConfigError(RavenError, ValueError):
    """A scenario, controller definition or parameter file is malformed."""

    def __init__(self, message: str, *, source: str | None = None) -> None:
        self.source = source
        super().__init__(f"{source}: {message}" if source else message)


def plural(kind: str) -> str:
    """The plural of a kind of name, for an error's list of valid ones.

    Its noun's plural (``policy`` -> ``policies``, ``foot`` -> ``feet``, ``axis`` ->
    ``axes``), the noun ending before a parenthesis or an ``of``: ``phase of foot 'f' (4
    points)`` -> ``phases of foot 'f' (4 points)``.
    """
    head, paren, tail = kind.partition(" (")
    noun, of, rest = head.partition(" of ")
    if noun.endswith("foot"):
        noun = noun[:-4] + "feet"
    elif noun.endswith("is"):
        noun = noun[:-2] + "es"
    elif noun.endswith("y") and noun[-2:-1] not in ("a", "e", "i", "o", "u", ""):
        noun = noun[:-1] + "ies"
    elif noun.endswith(("s", "x", "sh", "ch")):
        noun += "es"
    else:
        noun += "s"
    return noun + of + rest + paren + tail


class UnknownNameError(RavenError, KeyError):
    """A name (frame, task, phase, back-end, scenario...) is not one of the valid choices."""

    def __init__(
        self, kind: str, name: str, valid: Iterable[str], *, message: str | None = None
    ) -> None:
        self.kind = kind
        self.name = name
        self.valid = sorted(valid)
        listed = f"valid {plural(kind)}: {', '.join(self.valid)}"
        super().__init__(f"unknown {kind} {name!r}; {listed}" if message is None else message)

    def __str__(self) -> str:  # KeyError would quote the whole message otherwise
        return str(self.args[0])


class FrameNotFoundError(UnknownNameError):
    """A frame name is not in the model."""

    def __init__(self, name: str, valid: Iterable[str], *, context: str = "") -> None:
        super().__init__("frame", name, valid)
        self.context = context
        if context:  # where the name came from, e.g. a controller definition's task
            self.args = (f"{context}: {self.args[0]}",)

    def __str__(self) -> str:
        return str(self.args[0])


class ModelError(RavenError):
    """The robot description cannot be built or loaded (missing or malformed URDF...)."""


class StateError(RavenError, ValueError):
    """A configuration, velocity or torque vector has the wrong shape, NaN, or is out of range."""

    def __init__(self, name: str, message: str) -> None:
        self.name = name
        super().__init__(f"{name}: {message}")


class DynamicsError(RavenError):
    """A dynamics computation failed its own check (KKT residual, singular constraint...)."""

    def __init__(self, message: str, *, residual: float | None = None) -> None:
        self.residual = residual
        super().__init__(message)


class ControlDesignError(RavenError):
    """A controller design failed: no stabilizing LQR, no rest stance, a bad weight."""


class QPError(RavenError):
    """A quadratic program is malformed (l > u, NaN, non-symmetric cost) or was not solved."""

    def __init__(self, message: str, *, level: str | None = None, status: str | None = None):
        self.level = level
        self.status = status
        where = f"level {level!r}: " if level is not None else ""
        super().__init__(where + message)


class InfeasibleStackError(QPError):
    """A hard level of the task hierarchy has no feasible point."""


class SimulationError(RavenError):
    """The simulator was given bad settings or reached a state it cannot integrate."""


class TerrainCollisionError(SimulationError):
    """A point met the terrain where the contact model has no surface.

    A box's or a gap's wall, or a foot across an edge (two surfaces at once).
    """

    def __init__(self, message: str, *, time_s: float, point: str, surface: str) -> None:
        self.time_s = time_s
        self.point = point
        self.surface = surface
        super().__init__(f"t = {time_s:.4f} s: {point}: {message}")


class OutputError(RavenError):
    """An output folder cannot be written (not a folder, not writable, in use by another run)."""

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        super().__init__(f"output folder {path}: {message}")
