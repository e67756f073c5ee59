"""Every shipped scenario runs through the one pipeline and gives the summary recorded for it.

``data/recorded_summaries.json`` holds the summaries of every shipped scenario with its own
controller. They were first recorded with the two pipelines (take-off and legged) that the
single :func:`raven_wbc.experiments.run.run` replaced, which is how that change was shown to
keep every result; since then they pin every figure against unintended change. Each
recorded value must come back unchanged, from the new summary's behaviour section or its
generic part: floats to 1e-8 relative or 1e-6 absolute (SI units: near-zero figures such as
a held roll or a task residual at the solver's tolerance carry the noise below), and events
less than 1 us apart in any order. Two processes running the *same* code differ: memory
alignment changes the order of floating-point sums in the vectorized kernels (about 1e-11),
and a 3D take-off amplifies it -- the mirrored feet of the symmetric run lift off 0.3 us
apart in either order -- so bit identity across processes is not a property to test. A
scenario whose differences grow past that gets its own tolerance in :data:`CHAOTIC` (the
gust run needed 1 % before the take-off's new release; none does now).

After a change meant to move the physics or a controller, re-record the same keys with

    .venv/bin/python tests/experiments/test_recorded_summaries.py --record

and say in the commit which figures moved and why; a scenario recorded for the first time
gets every figure of its summary. Last re-recorded on 2026-12-17 for the 3D friction pyramid
with its vertices on the sagittal axis and the take-off's new release (leg brake, ramped
unloading, free flight until the feet leave in the speed prediction).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from raven_wbc.experiments.run import run
from raven_wbc.resources import shipped_names

RECORDED = Path(__file__).parent / "data" / "recorded_summaries.json"
BEFORE = json.loads(RECORDED.read_text()) if RECORDED.exists() else {}
TIMING = {"control_step_us"}  # wall-clock figures differ from run to run


CHAOTIC: dict[str, float] = {"jumping_takeoff_3d_com_offset": 1e-7, "jumping_takeoff_3d_gust": 1e-4}
"""Scenarios whose round-off differences across processes grow past 1e-8: their relative
tolerance. The 3D take-off with its CoM 5 mm to the left: its joint speeds came back 1.6e-8
apart in another process (2026-12-17, after the torque rate and the resting stops). The 3D
take-off in a gust: on another machine of the same kind (same Python, numpy and Pinocchio
builds, 2026-12-24) its figures came back up to 4e-5 apart (the smallest normal force,
0.293218 N against 0.293229; peak joint speeds 1e-6), every event and outcome the same."""


def same(a: object, b: object, rel: float = 1e-8) -> bool:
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


def test_same_events_matches_near_simultaneous_events_in_any_order_and_nothing_else():
    a = {"time_s": 0.1349603, "kind": "liftoff", "foot": "right", "element": "tip"}
    b = {"time_s": 0.1349606, "kind": "liftoff", "foot": "left", "element": "tip"}
    swapped = [{**a, "foot": "left"}, {**b, "foot": "right"}]
    assert same_events([a, b], swapped)
    assert not same_events([a, b], [a, {**b, "time_s": 0.13497}])  # 9.4 us later
    assert not same_events([a, b], [a])
    assert not same_events([a, b], [a, {**b, "kind": "touchdown"}])


def figures(name: str) -> dict:
    """A run's figures by name, as recorded: the behaviour's section and the generic part.

    A take-off's own figures (limits up to the take-off) are in its section; the legged
    behaviours' limits over the whole run are the generic ones: where both have a name, the
    take-off's section wins for a take-off, the generic part for the others.
    """
    summary = run(name).summary.to_dict()
    metrics = summary.pop("metrics")
    return {**summary, **metrics} if summary["behaviour"] == "takeoff" else {**metrics, **summary}


def test_every_shipped_scenario_was_recorded():
    assert sorted(BEFORE) == sorted(shipped_names("sim"))


@pytest.mark.parametrize("name", sorted(BEFORE))
def test_scenario_gives_the_same_summary_as_before(name):
    now = figures(name)
    for key, before in BEFORE[name].items():
        if key in TIMING:
            continue
        assert key in now, f"{name}: {key} is no longer reported"
        if key == "events":
            assert same_events(now[key], before), f"{name}: events = {now[key]!r}, were {before!r}"
            continue
        assert same(now[key], before, CHAOTIC.get(name, 1e-8)), (
            f"{name}: {key} = {now[key]!r}, was {before!r}"
        )


def _record() -> None:
    """Re-run every shipped scenario and write its figures: the keys recorded before, every
    figure of a scenario recorded for the first time."""
    old = json.loads(RECORDED.read_text()) if RECORDED.exists() else {}
    out = {}
    for name in sorted(shipped_names("sim")):
        now = figures(name)
        keys = old.get(name) or [k for k in now if k not in TIMING]
        out[name] = {key: now[key] for key in keys}
        print(f"recorded {name}", flush=True)
    RECORDED.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    import sys

    if sys.argv[1:] != ["--record"]:
        raise SystemExit("usage: test_recorded_summaries.py --record")
    _record()
