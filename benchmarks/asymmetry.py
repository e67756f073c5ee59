"""3D RAVEN take-off under left-right asymmetries: the HQP against the null-space cascade.

Scenarios (``sim/jumping_takeoff_3d*.toml``): symmetric, body CoM 5 mm to the left, left leg's
motors 30 % weaker, left foot on a 1 cm step, a 0.3 N lateral gust for 50 ms. Controllers:
``hqp_3d`` and ``nullspace_3d`` (the paper's cascade with the same task stack). The planar
``jumping_takeoff`` with ``hqp`` is the reference the symmetric 3D run must match (1 %).

Reported per run: take-off speed, pitch / roll / yaw rate at take-off, which foot left first
and when, the largest commanded torque beyond the envelope, the largest joint-limit excess,
slips, relaxed ticks, and the cascade's commanded (pulling) normal force. Outcomes, not
timings: each run is deterministic, so one repeat is enough.

    python benchmarks/asymmetry.py [--quick]
"""

from __future__ import annotations

import argparse
from typing import Any

try:
    from benchmarks import common
except ImportError:  # run as a script: benchmarks/ is on sys.path
    import common  # type: ignore[no-redef]

from raven_wbc.exceptions import RavenError
from raven_wbc.experiments.run import run as run_scenario

CASES = (
    ("jumping_takeoff", "hqp"),
    ("jumping_takeoff_3d", "hqp_3d"),
    ("jumping_takeoff_3d_com_offset", "hqp_3d"),
    ("jumping_takeoff_3d_weak_leg", "hqp_3d"),
    ("jumping_takeoff_3d_step", "hqp_3d"),
    ("jumping_takeoff_3d_gust", "hqp_3d"),
    ("jumping_takeoff_3d", "nullspace_3d"),
    ("jumping_takeoff_3d_com_offset", "nullspace_3d"),
    ("jumping_takeoff_3d_weak_leg", "nullspace_3d"),
    ("jumping_takeoff_3d_step", "nullspace_3d"),
    ("jumping_takeoff_3d_gust", "nullspace_3d"),
)


def run_case(scenario: str, controller: str) -> dict[str, Any]:
    """One closed-loop take-off and the figures of its summary."""
    try:
        run = run_scenario(scenario, controller)
    except RavenError as exc:
        return {"scenario": scenario, "controller": controller, "error": f"{exc}"}
    s = run.summary
    d = s.controller_diagnostics
    return {
        "scenario": scenario,
        "controller": controller,
        "took_off": s.metrics.took_off,
        "takeoff_time_s": s.metrics.takeoff_time_s,
        "takeoff_speed_mps": s.metrics.takeoff_speed_mps,
        "pitch_rate_radps": s.metrics.takeoff_pitch_rate_radps,
        "roll_rate_radps": s.metrics.takeoff_roll_rate_radps,
        "yaw_rate_radps": s.metrics.takeoff_yaw_rate_radps,
        "first_foot_off": s.metrics.first_foot_off,
        "feet_liftoff_s": s.metrics.feet_liftoff_s,
        "torque_limit_excess_Nm": s.metrics.torque_limit_excess_Nm,  # up to take-off
        "joint_limit_excess_deg": s.metrics.joint_limit_excess_deg,
        "max_friction_ratio": s.metrics.max_friction_ratio,
        "slip_events": s.slip_events,
        "relaxed_ticks": d.get("relaxed_ticks"),
        "commanded_min_normal_force_N": d.get("commanded_min_normal_force_N"),
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="HQP cases only")
    args = parser.parse_args(argv)
    cases = [c for c in CASES if not args.quick or c[1] != "nullspace_3d"]
    progress = common.Progress(len(cases), "asymmetry")
    results = []
    for scenario, controller in cases:
        results.append(run_case(scenario, controller))
        progress.update(1, f"{scenario}/{controller}")
    progress.close()
    planar = next(r for r in results if r["scenario"] == "jumping_takeoff")
    sym = next(
        r for r in results if r["scenario"] == "jumping_takeoff_3d" and r["controller"] == "hqp_3d"
    )
    match = {
        "speed_relative_difference": abs(
            sym["takeoff_speed_mps"] / planar["takeoff_speed_mps"] - 1
        ),
        "pitch_rate_difference_radps": abs(sym["pitch_rate_radps"] - planar["pitch_rate_radps"]),
    }
    rows = [
        [
            r["scenario"].replace("jumping_takeoff", "jt"),
            r["controller"],
            r.get("takeoff_speed_mps"),
            r.get("pitch_rate_radps"),
            r.get("roll_rate_radps"),
            r.get("yaw_rate_radps"),
            r.get("first_foot_off"),
            r.get("torque_limit_excess_Nm"),
            r.get("joint_limit_excess_deg"),
            r.get("slip_events"),
            r.get("relaxed_ticks"),
            r.get("error", "")[:40] if "error" in r else "",
        ]
        for r in results
    ]
    print(
        common.format_table(
            [
                "scenario",
                "controller",
                "v (m/s)",
                "pitch rate",
                "roll rate",
                "yaw rate",
                "first off",
                "tau excess",
                "joint excess deg",
                "slips",
                "relaxed",
                "error",
            ],
            rows,
            title="3D take-off under asymmetries (rates at take-off, rad/s)",
        )
    )
    speed_pct = 100 * match["speed_relative_difference"]
    print(
        f"symmetric 3D vs planar: speed differs by {speed_pct:.3f} %, "
        f"pitch rate by {match['pitch_rate_difference_radps']:.2e} rad/s"
    )
    payload = {"cases": results, "symmetric_vs_planar": match}
    path = common.write_result("asymmetry", payload)
    print(f"wrote {path}")
    return payload


if __name__ == "__main__":
    main()
