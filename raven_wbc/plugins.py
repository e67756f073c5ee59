"""Loading the objects packages register under an entry-point group (robots, behaviours)."""

from __future__ import annotations

from importlib.metadata import entry_points
from typing import TypeVar

from raven_wbc.exceptions import ConfigError

T = TypeVar("T")


def registered(group: str, kind: type[T]) -> list[T]:
    """Every object registered under the entry-point ``group``, each an instance of ``kind``.

    Raises:
        ConfigError: an entry point cannot be loaded (a broken package: the message names it)
            or is not a ``kind``.
    """
    found: list[T] = []
    for entry in entry_points(group=group):
        try:
            obj = entry.load()
        except Exception as exc:  # a broken third-party package: say which one
            raise ConfigError(
                f"entry point {entry.name!r} ({entry.value}) of {group!r} cannot be loaded: "
                f"{type(exc).__name__}: {exc}"
            ) from exc
        if not isinstance(obj, kind):
            raise ConfigError(
                f"entry point {entry.name!r} of {group!r} is {obj!r}, not a {kind.__name__}"
            )
        found.append(obj)
    return found
