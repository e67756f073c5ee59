"""Every shipped scenario runs through the one pipeline and gives the summary recorded for it.

``data/recorded_summaries.json`` holds the summaries of every shipped scenario with its own
controller. They were first recorded with the two pipelines (take-off and legged) that the
single :func:`raven_wbc.experiments.run.run` replaced, which is how that change was shown to
keep every result; since then they pin every figure against unintended change. Each
recorded value must come back unchanged, from the new summary's behaviour section or its
generic part: floats to 1e-4 relative or 1e-6 absolute (SI units: near-zero figures such as
a held roll or a task residual at the solver's tolerance carry the noise below), and events
less than 1 us apart in any order. Two processes running the *same* code differ: memory
alignment changes the order of floating-point sums in the vectorized kernels (about 1e-11),
and a 3D take-off amplifies it -- the gust run (53 slips) lands on one of two outcomes up to
1.2e-3 apart (its roll rate at take-off) from one process to the next, so it is held to 1 %
(:data:`CHAOTIC`), the mirrored feet of the symmetric run lift off 0.3 us
apart in either order -- so bit identity across processes is not a property to test.

After a change meant to move the physics or a controller, re-record the same keys with

    .venv/bin/python tests/experiments/test_recorded_summaries.py --record

and say in the commit which figures moved and why. Re-recorded for the 3D friction pyramid
with its vertices on the sagittal axis and the take-off release's leg brake (2026-12-17).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from raven_wbc.experiments.run import run
from raven_wbc.resources import shipped_names

RECORDED = Path(__file__).parent / "data" / "recorded_summaries.json"
BEFORE = json.loads(RECORDED.read_text())
TIMING = {"control_step_us"}  # wall-clock figures differ from run to run


CHAOTIC = {"jumping_takeoff_3d_gust": 1e-2}
"""Scenarios whose round-off differences across processes grow past 1e-4: relative tolerance."""


def same(a: object, b: object, rel: float = 1e-4) -> bool:
    """``a`` (now) equals ``b`` (before), floats to ``rel`` relative or 1e-6 absolute, recursively.

    A dict now may carry more keys than before (events gained fields); every key it had
    must come back equal.
    """
    if isinstance(a, float) or isinstance(b, float):
        if a is None or b is None:
            return a is b
        return math.isclose(float(a), float(b), rel_tol=rel, abs_tol=1e-6)  # type: ignore
    if isinstance(a, dict) and isinstance(b, dict):
        return all(k in a and same(a[k], b[k], rel) for k in b)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y, rel) for x, y in zip(a, b, strict=True))
    return a == b


def same_events(now: list[dict], before: list[dict]) -> bool:
    """The same events, those less than 1 us apart in any order (the step is 500 us)."""
    if len(now) != len(before):
        return False
    left = sorted(before, key=lambda e: e["time_s"])
    for event in sorted(now, key=lambda e: e["time_s"]):
        match = next(
            (
                k
                for k, old in enumerate(left)
                if abs(old["time_s"] - event["time_s"]) < 1e-6
                and same({**event, "time_s": 0.0}, {**old, "time_s": 0.0})
            ),
            None,
        )
        if match is None:
            return False
        left.pop(match)
    return True


ADDED_SINCE = {"talos_legs_sole_push"}  # needs feet of four points, which came after


def test_same_events_matches_near_simultaneous_events_in_any_order_and_nothing_else():
    a = {"time_s": 0.1349603, "kind": "liftoff", "foot": "right", "element": "tip"}
    b = {"time_s": 0.1349606, "kind": "liftoff", "foot": "left", "element": "tip"}
    swapped = [{**a, "foot": "left"}, {**b, "foot": "right"}]
    assert same_events([a, b], swapped)
    assert not same_events([a, b], [a, {**b, "time_s": 0.13497}])  # 9.4 us later
    assert not same_events([a, b], [a])
    assert not same_events([a, b], [a, {**b, "kind": "touchdown"}])


def test_every_shipped_scenario_was_recorded():
    assert sorted(BEFORE) == sorted(set(shipped_names("sim")) - ADDED_SINCE)


@pytest.mark.parametrize("name", sorted(BEFORE))
def test_scenario_gives_the_same_summary_as_before(name):
    summary = run(name).summary.to_dict()
    metrics = summary["metrics"]
    # A take-off's own figures (limits up to the take-off) are in its section; the legged
    # behaviours' limits over the whole run are the generic ones.
    first, second = (metrics, summary) if summary["behaviour"] == "takeoff" else (summary, metrics)
    for key, before in BEFORE[name].items():
        if key in TIMING:
            continue
        assert key in first or key in second, f"{name}: {key} is no longer reported"
        now = first[key] if key in first else second[key]
        if key == "events":
            assert same_events(now, before), f"{name}: events = {now!r}, were {before!r}"
            continue
        assert same(now, before, CHAOTIC.get(name, 1e-4)), (
            f"{name}: {key} = {now!r}, was {before!r}"
        )


def _record() -> None:
    """Re-run every recorded scenario and write its recorded keys' new values."""
    out = {}
    for name in sorted(BEFORE):
        summary = run(name).summary.to_dict()
        metrics = summary["metrics"]
        first, second = (
            (metrics, summary) if summary["behaviour"] == "takeoff" else (summary, metrics)
        )
        out[name] = {key: first[key] if key in first else second[key] for key in BEFORE[name]}
        print(f"recorded {name}", flush=True)
    RECORDED.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    import sys

    if sys.argv[1:] != ["--record"]:
        raise SystemExit("usage: test_recorded_summaries.py --record")
    _record()
