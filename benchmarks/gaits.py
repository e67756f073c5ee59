"""RAVEN's gaits that land: the height jump, the hop over a gap, the jump onto a box.

Scenarios ``height_jump``, ``hop_gap`` and ``obstacle_jump`` (``sim/*.toml``), each with its
own controller (``hqp_hop``: the take-off's order on the push, the posture first in flight,
the CoM's path to rest after the touchdown) and the paper's cascade on the same schedule
(``nullspace``, ``nullspace_printed``). Reported per run, beside the paper's figures (hop:
26.6 cm over an 11.5 cm gap; jump: 37 cm onto a 26 cm box): the take-off speed and
direction (achieved against commanded), the CoM's apex gain above its start, the hop
distance (the feet's), where the feet end (surface) and the gaps cleared, whether it landed,
how far ahead of the CoM its feet touched down beside the capture point's distance
(v_x sqrt(h / g)), whether it came to rest, the final pitch, the largest torque beyond the
envelope and joint-limit excess over the landing, the electrical energy drawn over the run
and the cost of transport E_in / (m g d) over the hop distance d. A run that ends in a
``TerrainCollisionError`` (a toe meeting a box's face or a gap's wall) is reported with its
error. Outcomes, not timings: each run is deterministic, one repeat is enough. The figure
(``benchmarks/results/gaits.png``) has the paper's Fig. 3 d-f panels: CoM trajectories over
the terrain, the horizontal CoM speed, the energy drawn.

    python benchmarks/gaits.py [--quick]
"""

from __future__ import annotations

import argparse
from typing import Any

try:
    from benchmarks import common
except ImportError:  # run as a script: benchmarks/ is on sys.path
    import common  # type: ignore[no-redef]

from raven_wbc.core.values import GRAVITY
from raven_wbc.exceptions import RavenError
from raven_wbc.experiments.run import Run
from raven_wbc.experiments.run import run as run_scenario
from raven_wbc.robots.raven.plots import plot_gaits

SCENARIOS = ("height_jump", "hop_gap", "obstacle_jump")
CASCADES = ("nullspace", "nullspace_printed")
PAPER = {
    "hop_gap": {"hop_distance_m": 0.266, "gap_m": 0.115},
    "obstacle_jump": {"jump_height_m": 0.37, "box_height_m": 0.26},
}
"""The paper's figures for the gaits it shows (the height jump has none)."""


def figures(run: Run) -> dict[str, Any]:
    """The figures of one gait run."""
    s = run.summary
    off, landing = s.metrics.takeoff, s.metrics.landing
    distance = landing.hop_distance_m
    weight = run.robot.total_mass * GRAVITY
    return {
        "took_off": off.took_off,
        "takeoff_speed_mps": off.takeoff_speed_mps,
        "takeoff_direction_deg": off.takeoff_direction_deg,
        "commanded_direction_deg": off.commanded_direction_deg,
        "apex_gain_m": landing.apex_height_m,  # above the start
        "hop_distance_m": distance,
        "feet_final_surface": s.feet_final_surface,
        "gaps_cleared": s.gaps_cleared,
        "landed": landing.landed,
        "touchdown_feet_ahead_m": landing.touchdown_feet_ahead_m,
        "capture_point_ahead_m": landing.capture_point_ahead_m,
        "at_rest": landing.at_rest,
        "fell": s.fell,
        "final_pitch_deg": landing.final_pitch_deg,
        "landing_torque_excess_Nm": landing.torque_limit_excess_Nm,
        "landing_joint_limit_excess_deg": landing.joint_limit_excess_deg,
        "max_torque_ratio_landing": landing.max_torque_ratio,
        "energy_in_J": s.energy_in_J,
        "cost_of_transport": (
            s.energy_in_J / (weight * distance) if distance and distance > 0.05 else None
        ),
        "slip_events": s.slip_events,
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="the HQP runs only")
    args = parser.parse_args(argv)
    cases = [(name, None) for name in SCENARIOS]
    if not args.quick:
        cases += [(name, cascade) for name in SCENARIOS for cascade in CASCADES]
    progress = common.Progress(len(cases), "gaits")
    results, runs = [], []
    for scenario, controller in cases:
        entry: dict[str, Any] = {"scenario": scenario, "controller": controller or "own"}
        try:
            run = run_scenario(scenario, controller)
        except RavenError as exc:
            entry["error"] = str(exc)
        else:
            entry["controller"] = run.controller_name
            entry.update(figures(run))
            runs.append(run)
        results.append(entry)
        progress.update(1, f"{scenario}/{entry['controller']}")
    progress.close()
    rows = [
        [
            r["scenario"],
            r["controller"],
            r.get("takeoff_speed_mps"),
            r.get("takeoff_direction_deg"),
            r.get("apex_gain_m"),
            r.get("hop_distance_m"),
            ",".join(f"{k}:{v}" for k, v in (r.get("feet_final_surface") or {}).items()),
            r.get("landed"),
            r.get("touchdown_feet_ahead_m"),
            r.get("capture_point_ahead_m"),
            r.get("at_rest"),
            r.get("final_pitch_deg"),
            r.get("landing_torque_excess_Nm"),
            r.get("cost_of_transport"),
            (r.get("error") or "")[:48],
        ]
        for r in results
    ]
    print(
        common.format_table(
            [
                "scenario",
                "controller",
                "v (m/s)",
                "dir (deg)",
                "apex gain (m)",
                "hop (m)",
                "feet end on",
                "landed",
                "feet ahead (m)",
                "capture (m)",
                "at rest",
                "final pitch",
                "tau excess",
                "CoT",
                "error",
            ],
            rows,
            title="Gaits that land (paper: hop 0.266 m over a 0.115 m gap; jump 0.37 m "
            "onto a 0.26 m box)",
        )
    )
    path = common.write_result("gaits", {"paper": PAPER, "cases": results})
    figure = plot_gaits(runs, path.with_suffix(".png"))
    print(f"wrote {path}\nwrote {figure}")
    return {"paper": PAPER, "cases": results}


if __name__ == "__main__":
    main()
