"""Parsers of the scenario tables every robot shares: ``[sim]``, ``[contact]``, ``[[push]]``."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from raven_wbc.config import check_keys, get_number, get_numbers
from raven_wbc.exceptions import ConfigError, SimulationError
from raven_wbc.sim.simulator import ExternalPush, SimSettings

SIM_KEYS = frozenset(
    {"duration_s", "dt", "control_period", "baumgarte", "stop_after_takeoff_s", "log_every"}
)
"""Keys of the ``[sim]`` table."""
PUSH_KEYS = frozenset({"frame", "force_n", "start_s", "duration_s"})
"""Keys of a ``[[push]]`` table."""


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
    if not isinstance(pushes, list):
        raise ConfigError(
            f"push must be an array of tables ([[push]] with frame, force_n, start_s, "
            f"duration_s), got {pushes!r}",
            source=source,
        )
    out = []
    for i, push in enumerate(pushes):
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
