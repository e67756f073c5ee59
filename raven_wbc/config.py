"""Reading and validating the TOML definitions (controllers/, sim/).

Every table is checked against the keys it may hold: an unknown key is an error that names
the valid ones (a typo must not silently fall back to a default).
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from raven_wbc.exceptions import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file.

    Raises:
        ConfigError: missing file or malformed TOML (with the parser's location).
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"file not found: {path}")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"malformed TOML: {exc}", source=str(path)) from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"not a UTF-8 text file (byte {exc.start}: {exc.reason}); TOML files are UTF-8",
            source=str(path),
        ) from None
    except OSError as exc:
        raise ConfigError(f"cannot read the file: {exc.strerror}", source=str(path)) from None


def check_keys(
    table: Mapping[str, Any],
    allowed: Iterable[str],
    where: str,
    source: str | None = None,
    required: Iterable[str] = (),
) -> None:
    """Raise :class:`ConfigError` on unknown or missing keys of ``table``."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"[{where}] must be a table, got {table!r}", source=source)
    allowed = set(allowed)
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ConfigError(
            f"unknown key(s) {unknown} in [{where}]; valid keys: {sorted(allowed)}", source=source
        )
    missing = sorted(set(required) - set(table))
    if missing:
        raise ConfigError(f"missing key(s) {missing} in [{where}]", source=source)


def get_number(
    table: Mapping[str, Any],
    key: str,
    default: float,
    where: str,
    source: str | None = None,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
) -> float:
    """A float from ``table`` (default if absent): a finite number in [minimum, maximum]."""
    return _number(table.get(key, default), f"[{where}] {key}", source, minimum, maximum)


def _number(
    value: Any, label: str, source: str | None, minimum: float | None, maximum: float | None
) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{label} must be a number, got {value!r}", source=source)
    value = float(value)
    if value != value or value in (float("inf"), float("-inf")):
        raise ConfigError(f"{label} must be finite, got {value}", source=source)
    if minimum is not None and value < minimum:
        raise ConfigError(f"{label} must be >= {minimum}, got {value}", source=source)
    if maximum is not None and value > maximum:
        raise ConfigError(f"{label} must be <= {maximum}, got {value}", source=source)
    return value


def get_numbers(
    table: Mapping[str, Any],
    key: str,
    default: Iterable[float],
    where: str,
    source: str | None = None,
    *,
    length: int | None = None,
    minimum: float | None = None,
    maximum: float | None = None,
) -> tuple[float, ...]:
    """A list of numbers from ``table`` (default if absent).

    Each item is checked like :func:`get_number`; the list has ``length`` items if given.
    """
    values = table.get(key, list(default))
    shape = f"a list of {length} numbers" if length is not None else "a list of numbers"
    if not isinstance(values, list) or (length is not None and len(values) != length):
        raise ConfigError(f"[{where}] {key} must be {shape}, got {values!r}", source=source)
    return tuple(
        _number(v, f"[{where}] {key}[{i}]", source, minimum, maximum) for i, v in enumerate(values)
    )
