"""3D RAVEN on both feet: the largest push each foot model keeps the feet flat under.

Each run is ``sim/footprint_3d_lateral_push.toml`` (the 3D model on both feet in the paper's
crouch, ``balance`` with ``hqp_legged``, no thrust, no aerodynamics) with its push replaced
by one 0.1 s push at the body's CoM of F = 0.05 ... 5 N, sideways (+y), forward (+x) or
backward (-x), on two foot models: the paper's sagittal two-point line (toe joint point and
toe tip, ``footprint = false``) and the footprint (toe joint point and the three front toes'
tips); and ``sim/stand_push_3d.toml`` (the footprint, the stance LQR through ``hqp_stance``,
its rest 80 % along the foot at 5 deg of pitch) with the push at 0.5 s. Kept flat: both feet
flat at every step (every point down), no fall, and the CoM at rest at the end (below 1
cm/s; where it ends is in the JSON: ``hqp_legged``'s CoM task brings it back slowly after a
sagittal push). For each variant and direction the table gives the largest push kept flat
among those tried (bisection between the largest success and the smallest failure, 6
steps), beside, for a footprint's sideways push, the physical bounds of
:func:`raven_wbc.robots.raven.push_bound.lateral_push_bound` at its rest (each foot's load
kept, as the legs' torques keep it; the load free within the hull of both soles). Outcomes,
not timings (deterministic runs).

    python benchmarks/footprint_push.py [--quick]
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from typing import Any

try:
    from benchmarks import common
except ImportError:  # run as a script: benchmarks/ is on sys.path
    import common  # type: ignore[no-redef]

import numpy as np

from raven_wbc.config import read_toml
from raven_wbc.exceptions import DynamicsError, QPError, SimulationError
from raven_wbc.experiments.run import run as run_scenario
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.resources import resolve
from raven_wbc.robots.raven.push_bound import lateral_push_bound
from raven_wbc.sim.simulator import ExternalPush

VARIANTS = {
    "line": ("footprint_3d_lateral_push", False, 0.2, 1.0),
    "footprint": ("footprint_3d_lateral_push", True, 0.2, 1.0),
    "footprint, stance LQR": ("stand_push_3d", True, 0.5, 2.5),
}
"""Label: (scenario, footprint, push start (s), run length (s)). The stance LQR's run first
moves from the paper's crouch to its rest (0.5 s), as ``stand_push.py``'s planar runs do."""
DIRECTIONS = {"sideways": (0.0, 1.0, 0.0), "forward": (1.0, 0.0, 0.0), "backward": (-1.0, 0.0, 0.0)}
DURATION_S = 0.1
FLAT = {"FLAT", "FLAT_STOP"}
"""A foot kept flat: every point down (its toe on its stop or not)."""
AT_REST_MPS = 0.01
BRACKET = (0.05, 5.0)
STEPS = 6


def scenario(name: str, footprint: bool, run_s: float) -> Scenario:
    """The shipped scenario ``name`` on the chosen feet, ``run_s`` long, no push."""
    table = read_toml(resolve("sim", name))
    table["robot"] = {**table["robot"], "footprint": footprint}
    table["push"] = []
    table["sim"] = {**table["sim"], "duration_s": run_s}
    return Scenario.from_dict(table, source="footprint_push (benchmark)")


def run_case(
    base: Scenario, direction: tuple[float, float, float], size: float, start_s: float
) -> dict:
    """One push of ``size`` N along ``direction`` from ``start_s`` and its outcome."""
    push = ExternalPush("body_com", tuple(size * c for c in direction), start_s, DURATION_S)
    try:
        run = run_scenario(replace(base, pushes=(push,)))
    except (SimulationError, DynamicsError, QPError) as exc:  # a run that cannot finish: lost
        return {"force_N": size, "error": f"{type(exc).__name__}: {exc}", "kept_flat": False}
    log = run.log
    flat = all(set(log.phases(k)) <= FLAT for k in range(len(run.robot.feet)))
    speed = float(np.linalg.norm(log.com_velocity[-1]))
    return {
        "force_N": size,
        "feet_stayed_flat": flat,
        "fell": run.summary.fell,
        "com_moved_m": float(np.linalg.norm(log.com[-1] - log.com[0])),
        "final_com_speed_mps": speed,
        "slip_events": len(log.events_of("slip")),
        "kept_flat": flat and not run.summary.fell and speed < AT_REST_MPS,
    }


def sideways_bounds(name: str, start_s: float) -> dict[str, float]:
    """The footprint's sideways bounds (N) at rest, where the pushes start (a run to then)."""
    run = run_scenario(scenario(name, True, start_s))
    log = run.log
    k = int(np.searchsorted(log.t, start_s)) - 2
    bound = lateral_push_bound(run.robot, log.q[k], log.foot_point_forces()[k])
    return {"fixed_loads_N": bound.fixed_loads, "hull_N": bound.hull, "height_m": bound.height}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="3 bisection steps")
    args = parser.parse_args(argv)
    steps = 3 if args.quick else STEPS
    bounds = {
        feet: sideways_bounds(name, start_s)
        for feet, (name, footprint, start_s, _) in VARIANTS.items()
        if footprint
    }
    progress = common.Progress(len(VARIANTS) * len(DIRECTIONS), "footprint_push")
    results: dict[str, Any] = {}
    for feet, (name, footprint, start_s, run_s) in VARIANTS.items():
        base = scenario(name, footprint, run_s)
        for way, direction in DIRECTIONS.items():
            results[f"{feet}/{way}"] = common.bisect_largest(
                lambda f, b=base, d=direction, s=start_s: run_case(b, d, f, s), BRACKET, steps
            )
            progress.update(1, f"{feet} {way}")
    progress.close()
    rows = []
    for key, r in results.items():
        feet, name = key.split("/")
        sideways = feet.startswith("footprint") and name == "sideways"
        rows.append(
            [
                feet,
                name,
                r["largest_kept_N"],
                r["smallest_lost_N"],
                bounds[feet]["fixed_loads_N"] if sideways else None,
                bounds[feet]["hull_N"] if sideways else None,
            ]
        )
    print(
        common.format_table(
            ["feet", "push", "kept flat N", "lost N", "bound, loads kept N", "bound, hull N"],
            rows,
            title="footprint_push: largest 0.1 s push at the body CoM with both feet kept flat",
        )
    )
    payload = {"variants": VARIANTS, "bounds": bounds, "results": results}
    print(f"wrote {common.write_result('footprint_push', payload)}")
    return payload


if __name__ == "__main__":
    main()
