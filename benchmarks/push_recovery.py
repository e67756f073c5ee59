"""talos_legs push recovery margin: lateral pushes of growing size at the pelvis.

Each run is ``sim/talos_legs_push.toml`` (controller ``hqp_talos``) with its 0.1 s lateral
push replaced by F = 40 ... 150 N. Reported: largest horizontal CoM deviation, final CoM error
and speed, feet lift-offs, slips, relaxed ticks, base tilt, and whether the robot recovered
(final CoM error < 1 cm and speed < 0.05 m/s). Outcomes, not timings (deterministic runs).

    python benchmarks/push_recovery.py [--quick]
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from typing import Any

try:
    from benchmarks import common
except ImportError:  # run as a script: benchmarks/ is on sys.path
    import common  # type: ignore[no-redef]

from raven_wbc.experiments.run import run as run_scenario
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.sim.simulator import ExternalPush

FORCES = (40.0, 60.0, 80.0, 100.0, 120.0, 150.0)


def run_case(scenario: Scenario, force: float) -> dict[str, Any]:
    """One push of ``force`` N (0.1 s, +y, pelvis) and its outcome."""
    base = scenario.pushes[0]
    push = ExternalPush(base.frame, (0.0, force, 0.0), base.start, base.duration)
    run = run_scenario(replace(scenario, pushes=(push,)))
    s = run.summary
    return {
        "force_N": force,
        "impulse_Ns": force * base.duration,
        "max_com_deviation_m": s.metrics.max_com_deviation_m,
        "final_com_error_m": s.metrics.final_com_error_m,
        "final_com_speed_mps": s.metrics.final_com_speed_mps,
        "max_base_tilt_deg": s.max_base_tilt_deg,
        "liftoffs": len(run.log.events_of("liftoff")),
        "slip_events": s.slip_events,
        "relaxed_ticks": s.relaxed_ticks,
        "torque_limit_excess_Nm": s.torque_limit_excess_Nm,
        "recovered": s.metrics.final_com_error_m < 0.01 and s.metrics.final_com_speed_mps < 0.05,
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="three forces only")
    args = parser.parse_args(argv)
    scenario = Scenario.load("talos_legs_push")
    forces = (60.0, 100.0, 150.0) if args.quick else FORCES
    progress = common.Progress(len(forces), "push_recovery")
    cases = []
    for force in forces:
        cases.append(run_case(scenario, force))
        progress.update(1, f"{force:.0f} N")
    progress.close()
    print(
        common.format_table(
            [
                "push N",
                "impulse N s",
                "max dev m",
                "final err m",
                "final speed",
                "tilt deg",
                "lift-offs",
                "slips",
                "relaxed",
                "recovered",
            ],
            [
                [
                    c["force_N"],
                    c["impulse_Ns"],
                    c["max_com_deviation_m"],
                    c["final_com_error_m"],
                    c["final_com_speed_mps"],
                    c["max_base_tilt_deg"],
                    c["liftoffs"],
                    c["slip_events"],
                    c["relaxed_ticks"],
                    c["recovered"],
                ]
                for c in cases
            ],
            title="talos_legs: 0.1 s lateral push at the pelvis, hqp_talos",
        )
    )
    payload = {"scenario": scenario.name, "cases": cases}
    print(f"wrote {common.write_result('push_recovery', payload)}")
    return payload


if __name__ == "__main__":
    main()
