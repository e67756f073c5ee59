"""Summary helpers every robot's runs share: the take-off instant, lift-offs, step times."""

from __future__ import annotations

import numpy as np

from raven_wbc.sim.log import SimLog


def interpolate(t: np.ndarray, values: np.ndarray, at: float) -> np.ndarray:
    """``values`` (N, ...) linearly interpolated at the time ``at`` (s) of the times ``t``."""
    i = int(np.searchsorted(t, at, side="right")) - 1
    i = min(max(i, 0), len(t) - 1)
    if i == len(t) - 1 or t[i + 1] == t[i]:
        return values[i]
    w = (at - t[i]) / (t[i + 1] - t[i])
    return (1 - w) * values[i] + w * values[i + 1]


def step_time_stats(samples: list[float] | np.ndarray) -> dict[str, float]:
    """min, median and 95th percentile of control-step times (us); NaN when there are none."""
    arr = np.asarray(samples, dtype=float)
    if arr.size == 0:
        return {"min": float("nan"), "median": float("nan"), "p95": float("nan")}
    return {
        "min": float(arr.min()),
        "median": float(np.median(arr)),
        "p95": float(np.percentile(arr, 95)),
    }


def started_on_the_ground(log: SimLog) -> bool:
    """True if a foot touched the ground at the first logged instant."""
    flight = [log.phase_names.index(p) for p in ("FLIGHT", "FLIGHT_STOP")]
    return bool(len(log) and not np.isin(log.phase_codes[0], flight).all())


def takeoff_instant(log: SimLog, min_flight: float = 0.02) -> float | None:
    """The take-off instant, or None.

    The first lift-off of all feet that is not followed by a touchdown within ``min_flight``
    seconds (a shorter flight is a bounce of the light toe, not the take-off). A run that
    starts in the air has no take-off: its bounces are landings.
    """
    if not started_on_the_ground(log):
        return None
    touchdowns = [e.time_s for e in log.events_of("touchdown")]
    for event in log.events_of("takeoff"):
        later = [td for td in touchdowns if td > event.time_s]
        if not later or min(later) - event.time_s >= min_flight:
            return event.time_s
    return None


def feet_liftoff_times(log: SimLog, takeoff: float | None) -> dict[str, float | None]:
    """When each foot last left the ground before the take-off instant (s; None: never).

    A foot leaves when its last point lifts off; the latest such lift-off at or before the
    take-off instant counts (earlier bounces of the toe are superseded).
    """
    feet = [str(f) for f in log.meta.get("feet", [])]
    out: dict[str, float | None] = {f: None for f in feet}
    if takeoff is None:
        return out
    for e in log.events:
        if (
            e.kind == "liftoff"
            and e.time_s <= takeoff + 1e-12
            and e.phase_after
            in (
                "FLIGHT",
                "FLIGHT_STOP",
            )
        ):
            out[e.foot] = e.time_s
    return out


def first_foot_off(liftoffs: dict[str, float | None]) -> str | None:
    """The foot that left first (``"both"`` within 1 ms of each other, None if none left).

    One foot returns its own name (the planar model's merged ``leg``).
    """
    times = {f: t for f, t in liftoffs.items() if t is not None}
    if not times:
        return None
    if len(times) == 1:
        return next(iter(times))
    ordered = sorted(times.items(), key=lambda kv: kv[1])
    if ordered[1][1] - ordered[0][1] < 1e-3:
        return "both"
    return ordered[0][0]
