"""Parsers of the scenario tables every robot shares.

``[sim]``, ``[contact]``, ``[[push]]`` and ``[[terrain]]``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from raven_wbc.config import check_keys, get_number, get_numbers
from raven_wbc.core.terrain import FLAT_GROUND, KINDS, Terrain, TerrainPiece
from raven_wbc.exceptions import ConfigError, SimulationError
from raven_wbc.sim.simulator import ExternalPush, SimSettings

SIM_KEYS = frozenset(
    {"duration_s", "dt", "control_period", "baumgarte", "stop_after_takeoff_s", "log_every"}
)
"""Keys of the ``[sim]`` table."""
PUSH_KEYS = frozenset({"frame", "force_n", "start_s", "duration_s"})
"""Keys of a ``[[push]]`` table."""
TERRAIN_KEYS = frozenset({"kind", "name", "x_m", "y_m", "height_m", "depth_m"})
"""Keys of a ``[[terrain]]`` table (a box has ``height_m``, a gap ``depth_m``)."""


def get_bool(
    table: Mapping[str, Any], key: str, default: bool, where: str, source: str | None
) -> bool:
    """``table[key]`` as a boolean (``default`` when absent), or :class:`ConfigError`."""
    value = table.get(key, default)
    if not isinstance(value, bool):
        raise ConfigError(f"[{where}] {key} must be true or false, got {value!r}", source=source)
    return value


def get_int(
    table: Mapping[str, Any], key: str, default: int, where: str, source: str | None
) -> int:
    """``table[key]`` as an integer >= 1 (``default`` when absent), or :class:`ConfigError`."""
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(f"[{where}] {key} must be an integer >= 1, got {value!r}", source=source)
    return value


def parse_settings(
    sim: Mapping[str, Any], source: str | None = None, extra_keys: Sequence[str] = ()
) -> SimSettings:
    """The ``[sim]`` table of a scenario as :class:`SimSettings` (validated).

    ``extra_keys``: keys a robot package reads from the same table (accepted, ignored here).
    """
    check_keys(sim, SIM_KEYS | set(extra_keys), "sim", source)
    defaults = SimSettings()
    baumgarte = get_numbers(
        sim, "baumgarte", defaults.baumgarte, "sim", source, length=2, minimum=0.0
    )
    stop = sim.get("stop_after_takeoff_s")
    try:
        settings = SimSettings(
            dt=get_number(sim, "dt", defaults.dt, "sim", source),
            control_period=get_number(
                sim, "control_period", defaults.control_period, "sim", source
            ),
            duration=get_number(sim, "duration_s", defaults.duration, "sim", source),
            baumgarte=(float(baumgarte[0]), float(baumgarte[1])),
            stop_after_takeoff=None
            if stop is None
            else get_number(sim, "stop_after_takeoff_s", 0.0, "sim", source, minimum=0.0),
            log_every=get_int(sim, "log_every", 1, "sim", source),
        )
    except ConfigError:
        raise
    except Exception as exc:  # SimulationError from the settings' own checks
        raise ConfigError(str(exc), source=source) from exc
    return settings


def parse_friction(contact: Mapping[str, Any], source: str | None = None) -> float | None:
    """The ``[contact]`` table's friction coefficient (>= 0), None if not given."""
    if "friction" not in contact:
        return None
    return get_number(contact, "friction", 0.8, "contact", source, minimum=0.0)


def parse_pushes(
    pushes: Sequence[Mapping[str, Any]],
    source: str | None,
    default_frame: str,
) -> tuple[ExternalPush, ...]:
    """The ``[[push]]`` tables of a scenario (validated); frames default to ``default_frame``."""
    out = []
    for i, push in enumerate(
        table_array(pushes, "push", "frame, force_n, start_s, duration_s", source)
    ):
        where = f"push {i}"
        check_keys(push, PUSH_KEYS, where, source, required=("force_n",))
        force = numbers(push["force_n"], 3, f"[{where}] force_n (N)", source)
        start = get_number(push, "start_s", 0.0, where, source, minimum=0.0)
        duration = get_number(push, "duration_s", 0.0, where, source, minimum=0.0)
        try:
            out.append(
                ExternalPush(
                    frame=str(push.get("frame", default_frame)),
                    force_world=(force[0], force[1], force[2]),
                    start=start,
                    duration=duration,
                )
            )
        except SimulationError as exc:
            raise ConfigError(f"[{where}] {exc}", source=source) from None
    return tuple(out)


def table_array(value: Any, name: str, keys: str, source: str | None) -> list[Mapping[str, Any]]:
    """``value`` as the array of tables ``[[name]]`` (``keys``: its keys, for the message).

    Raises:
        ConfigError: not a list of tables.
    """
    if not isinstance(value, list) or not all(isinstance(item, Mapping) for item in value):
        raise ConfigError(
            f"{name} must be an array of tables ([[{name}]] with {keys}), got {value!r}",
            source=source,
        )
    return value


def numbers(value: Any, n: int, label: str, source: str | None) -> list[float]:
    """``value`` as ``n`` finite numbers (booleans are not numbers here)."""
    ok = (
        isinstance(value, list)
        and len(value) == n
        and all(
            isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
            for x in value
        )
    )
    if not ok:
        what = "a number" if n == 1 else f"{n} finite numbers"
        raise ConfigError(f"{label} must be {what}, got {value!r}", source=source)
    return [float(x) for x in value]


def parse_terrain(pieces: Any, source: str | None = None) -> Terrain:
    """The ``[[terrain]]`` tables of a scenario as a :class:`Terrain` over the plane z = 0.

    ::

        [[terrain]]
        kind = "box"            # a block: its top at height_m
        name = "obstacle"       # optional: box_0, gap_1, ... by default
        x_m = [0.45, 0.85]      # world x range (m)
        y_m = [-0.3, 0.3]       # optional world y range (m): the whole width by default
        height_m = 0.26

        [[terrain]]
        kind = "gap"            # a pit: its floor depth_m under the ground
        x_m = [0.10, 0.215]
        depth_m = 0.5

    Raises:
        ConfigError: not an array of tables, an unknown key or kind, a missing or
            non-positive height or depth, a bad range, overlapping pieces.
    """
    out = []
    for i, table in enumerate(
        table_array(pieces, "terrain", 'kind = "box" or "gap", x_m, ...', source)
    ):
        where = f"terrain {i}"
        kind = table.get("kind")
        if kind not in KINDS:
            raise ConfigError(
                f"[{where}] kind must be one of {', '.join(KINDS)}, got {kind!r}", source=source
            )
        size = "height_m" if kind == "box" else "depth_m"
        other = "depth_m" if kind == "box" else "height_m"
        check_keys(table, TERRAIN_KEYS - {other}, where, source, required=("kind", "x_m", size))
        name = table.get("name", f"{kind}_{i}")
        if not isinstance(name, str) or not name:
            raise ConfigError(
                f"[{where}] name must be a non-empty string, got {name!r}", source=source
            )
        x = numbers(table["x_m"], 2, f"[{where}] x_m ([x_min, x_max], m)", source)
        y = (
            numbers(table["y_m"], 2, f"[{where}] y_m ([y_min, y_max], m)", source)
            if "y_m" in table
            else [-math.inf, math.inf]
        )
        value = get_number(table, size, 0.0, where, source)
        if value <= 0.0:
            raise ConfigError(f"[{where}] {size} must be > 0 (m), got {value!r}", source=source)
        try:
            out.append(
                TerrainPiece(
                    name, str(kind), (x[0], x[1]), (y[0], y[1]), value if kind == "box" else -value
                )
            )
        except ConfigError as exc:
            raise ConfigError(f"[{where}] {exc}", source=source) from None
    if not out:
        return FLAT_GROUND
    try:
        return Terrain(tuple(out))
    except ConfigError as exc:
        raise ConfigError(str(exc), source=source) from None
