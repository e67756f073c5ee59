"""Controllers head to head on a jumping take-off (issue 6, table 1).

Each controller flies the same scenario in closed loop (``--repeats`` times; timings pooled,
outcomes from the first run, which is deterministic). Reported per controller:

* step time: wall time around ``compute()`` over the push-off ticks (reference phase PUSH,
  in contact, before take-off), min / median / p95, and its ratio to the null-space cascade
  (standard recursion) of the same invocation; all-ticks figures too;
* task error RMS per priority level over the push-off, from the controller's own
  ``task_errors`` (its own stack), and on a *common* set of tasks (pitch, com_x, com_z,
  along, cross) evaluated identically for every controller on the true state;
* dynamic-consistency gap: the null-space reports ``|| S_u Q^T (S^T tau - (M qddot_d + h -
  f_ext)) ||``; for the HQP the same quantity is *computed from its own outputs* (qddot, tau)
  -- not assumed zero -- together with the full residual ``|| M qddot + h - S^T tau - G^T f -
  f_ext ||``;
* constraint violations: commanded torque over the (simulator's) envelope, commanded normal
  force < 0, commanded friction ratio > mu; and what the simulator realized;
* take-off outcome: speed error against the commanded 2.5 m/s, pitch rate at take-off.

    python benchmarks/compare_controllers.py [--quick] [--repeats N]
"""

from __future__ import annotations

import argparse
import warnings
from typing import Any

try:
    from benchmarks import common
except ImportError:  # run as a script: benchmarks/ is on sys.path
    import common  # type: ignore[no-redef]

from raven_wbc.controllers.definition import build_task
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.robots.raven.takeoff import TakeoffReference

CONTROLLERS = (
    "nullspace_printed",
    "nullspace",
    "hqp_proxqp",
    "hqp_qpsolvers_daqp",
    "hqp_qpsolvers_quadprog",
    "hqp_qpsolvers_osqp",
    "hqp_daqp_native",
    "hqp_weighted",
)
EXTRAS = ("hqp_qpsolvers_daqp_eps1e-6", "hqp_paper_order")
BASELINE = "nullspace"
COMMON_TASKS = (
    {"name": "pitch", "type": "pitch"},
    {"name": "com_x", "type": "com", "axes": "x"},
    {"name": "com_z", "type": "com", "axes": "z"},
    {"name": "along", "type": "com", "direction": "takeoff"},
    {"name": "cross", "type": "com", "direction": "takeoff_normal"},
)
TOL = 1e-6


def short(error: str | None, width: int = 44) -> str:
    """A failure message cut for a table cell ('ok' when there is none)."""
    if not error:
        return "ok"
    return error if len(error) <= width else error[: width - 3] + "..."


def evaluator(scenario: Scenario) -> tuple[list, TakeoffReference]:
    """The common tasks and their own reference object (same state machine as a run's)."""
    robot = scenario.setup.build(None)
    q0, _, _ = scenario.setup.initial_state(robot)
    directions = {"takeoff": scenario.spec.direction, "takeoff_normal": scenario.spec.normal}
    tasks = [build_task(spec, robot, directions) for spec in COMMON_TASKS]
    return tasks, TakeoffReference(robot, scenario.spec, q0)


def analyse(label: str, runs: list[common.BenchRun], scenario: Scenario) -> dict[str, Any]:
    """The table-1 entry of one controller from its runs."""
    first = runs[0]
    spec = common.controller_spec(label)
    entry: dict[str, Any] = {
        "note": spec.note,
        "kind": spec.definition.kind,
        "backend": spec.definition.backend if spec.definition.kind == "hqp" else None,
        "error": first.error,
        "runs": len(runs),
    }
    t_off = first.summary.metrics.takeoff_time_s if first.summary else None
    push_walls, all_walls, internal = [], [], []
    for run in runs:
        t_run = run.summary.metrics.takeoff_time_s if run.summary else None
        push_walls += [k.wall_us for k in run.recorder.push_off(t_run)]
        internal += [
            k.info_step_us for k in run.recorder.push_off(t_run) if k.info_step_us is not None
        ]
        all_walls += [k.wall_us for k in run.recorder.ticks]
    entry["step_us"] = common.stats(push_walls)
    entry["step_us_internal"] = common.stats(internal)
    entry["step_us_all_ticks"] = common.stats(all_walls)
    push = first.recorder.push_off(t_off)
    entry["push_off_ticks"] = len(push)
    # Task RMS per priority level (own stack, in priority order), and on the common tasks.
    own = [t["name"] for t in spec.definition.tasks]
    entry["task_rms"] = {
        "levels": [
            {
                "level": i + 1,
                "task": name,
                "rms": common.rms([k.task_errors[name] for k in push if name in k.task_errors]),
            }
            for i, name in enumerate(own)
        ],
        "common": {
            t["name"]: common.rms(
                [
                    k.task_errors[f"common:{t['name']}"]
                    for k in push
                    if f"common:{t['name']}" in k.task_errors
                ]
            )
            for t in COMMON_TASKS
        },
        "units": "m for positions, rad for pitch and joint posture (posture: norm over joints)",
        "partial": first.error is not None,
    }
    gaps = [k.commanded["consistency_gap"] for k in push if "consistency_gap" in k.commanded]
    eom = [k.commanded["eom_residual"] for k in push if "eom_residual" in k.commanded]
    entry["consistency_gap"] = {
        "source": (
            "reported by the controller (info['consistency_gap'])"
            if spec.definition.kind == "nullspace"
            else "computed from the controller's own outputs (qddot, tau): "
            "||S_u Q^T (S^T tau - (M qddot + h - f_ext))||"
        ),
        "push_off": common.stats(gaps),
        "eom_residual_push_off": common.stats(eom) if eom else None,
        "units": "N or N m (generalized force)",
    }
    s = first.summary
    if s is None:
        entry["violations"] = None
        entry["takeoff"] = None
        return entry
    diag = s.controller_diagnostics
    mu = s.friction_coefficient
    min_fn = diag.get("commanded_min_normal_force_N")
    max_fr = diag.get("commanded_max_friction_ratio")
    entry["violations"] = {
        "torque_envelope_excess_Nm": s.torque_limit_excess_Nm,
        "commanded_torque_excess_Nm": diag.get("commanded_torque_excess_Nm"),
        "commanded_min_normal_force_N": min_fn,
        "negative_commanded_normal_force": bool(min_fn is not None and min_fn < -TOL),
        "commanded_min_point_normal_force_N": diag.get("commanded_min_point_normal_force_N"),
        "commanded_max_friction_ratio": max_fr,
        "friction_coefficient": mu,
        "commanded_friction_ratio_over_mu": (max(0.0, max_fr - mu) if max_fr is not None else None),
        "realized_min_normal_force_N": s.min_normal_force_N,
        "realized_max_friction_ratio": s.max_friction_ratio,
        "slip_events": s.slip_events,
        "relaxed_ticks": diag.get("relaxed_ticks"),
        "max_hard_violation": diag.get("max_hard_violation"),
        "failed_level_ticks": diag.get("failed_level_ticks"),
        "joint_limit_excess_deg": s.metrics.joint_limit_excess_deg,
        "notes": "torque excess: commanded vs the simulator's envelope, per motor, up to "
        "take-off (summary); commanded forces: HQP its f, null-space the forces "
        "its torques produce under the contact (its own diagnostics)",
    }
    target = scenario.spec.speed
    speeds = [r.summary.metrics.takeoff_speed_mps for r in runs if r.summary is not None]
    entry["outcome_identical_across_repeats"] = bool(
        len(speeds) == len(runs) and max(speeds) - min(speeds) <= 1e-9
    )
    entry["takeoff"] = {
        "took_off": s.metrics.took_off,
        "time_s": s.metrics.takeoff_time_s,
        "speed_mps": s.metrics.takeoff_speed_mps,
        "target_speed_mps": target,
        "speed_error_mps": s.metrics.takeoff_speed_mps - target,
        "speed_error_rel": (s.metrics.takeoff_speed_mps - target) / target,
        "pitch_deg": s.metrics.takeoff_pitch_deg,
        "pitch_rate_radps": s.metrics.takeoff_pitch_rate_radps,
        "velocity_mps": s.metrics.takeoff_velocity_mps,
    }
    return entry


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="one run per controller")
    parser.add_argument(
        "--repeats",
        type=int,
        default=3,
        help="closed-loop runs per controller, timings pooled (default 3)",
    )
    parser.add_argument(
        "--no-extras", action="store_true", help=f"skip the extra variants {', '.join(EXTRAS)}"
    )
    parser.add_argument("--scenario", default="jumping_takeoff")
    args = parser.parse_args(argv)
    repeats = 1 if args.quick else max(1, args.repeats)
    labels = CONTROLLERS + (() if args.no_extras else EXTRAS)
    scenario = Scenario.load(args.scenario)
    runs: dict[str, list[common.BenchRun]] = {label: [] for label in labels}
    progress = common.Progress(repeats * len(labels), "compare_controllers")
    for r in range(repeats):
        order = labels[r % len(labels) :] + labels[: r % len(labels)]
        for label in order:
            with warnings.catch_warnings(), common.quiet_c_stdout():
                warnings.simplefilter("ignore")
                run = common.simulate(
                    scenario, common.controller_spec(label), evaluate=evaluator(scenario)
                )
            runs[label].append(run)
            progress.update(1, label)
    progress.close()
    results = {label: analyse(label, runs[label], scenario) for label in labels}
    base = results[BASELINE]["step_us"]
    for entry in results.values():
        entry["ratio_to_nullspace"] = common.ratio_stats(entry["step_us"], base)
        entry["ratio_to_nullspace_without_its_diagnostics"] = common.ratio_stats(
            entry["step_us"], results[BASELINE]["step_us_internal"]
        )
        entry["ratio_to_nullspace_all_ticks"] = common.ratio_stats(
            entry["step_us_all_ticks"], results[BASELINE]["step_us_all_ticks"]
        )

    rows = []
    for label in labels:
        e = results[label]
        st = e["step_us"]
        rows.append(
            [
                label,
                st["min"],
                st["median"],
                st["p95"],
                e["ratio_to_nullspace"]["median"],
                e["ratio_to_nullspace_without_its_diagnostics"]["median"],
                e["push_off_ticks"],
                short(e["error"]),
            ]
        )
    print(
        common.format_table(
            [
                "controller",
                "min us",
                "med us",
                "p95 us",
                "x ns",
                "x ns-nodiag",
                "push ticks",
                "status",
            ],
            rows,
            title=f"Table 1a: push-off control step ({repeats} run(s) pooled); x ns = median / "
            f"null-space median (as measured); x ns-nodiag = / null-space without its "
            f"diagnostic forward dynamics",
        )
    )
    print()
    rows = []
    for label in labels:
        e = results[label]
        lv = e["task_rms"]["levels"]
        cm = e["task_rms"]["common"]
        if e["error"]:
            rows.append([label, "failed (see 1a)", "", "", "", None, None, None])
            continue
        rows.append(
            [label]
            + [f"{x['task']}={common.fmt(x['rms'])}" for x in lv[:4]]
            + [""] * (4 - len(lv[:4]))
            + [cm["pitch"], cm["along"], cm["cross"]]
        )
    print(
        common.format_table(
            ["controller", "L1", "L2", "L3", "L4", "pitch", "along", "cross"],
            rows,
            title="Table 1b: task error RMS over the push-off; L1..L4 = the "
            "controller's own levels; pitch/along/cross = common tasks "
            "(rad, m)",
        )
    )
    print()
    rows = []
    for label in labels:
        e = results[label]
        v, tk, g = e["violations"], e["takeoff"], e["consistency_gap"]
        if v is None:
            rows.append([label] + [None] * 10 + ["failed (see 1a)"])
            continue
        rows.append(
            [
                label,
                g["push_off"]["max"],
                v["torque_envelope_excess_Nm"],
                v["commanded_min_normal_force_N"],
                v["commanded_min_point_normal_force_N"],
                v["commanded_max_friction_ratio"],
                v["relaxed_ticks"],
                v["failed_level_ticks"],
                tk["speed_mps"],
                tk["speed_error_mps"],
                tk["pitch_rate_radps"],
                "took off" if tk["took_off"] else "no take-off",
            ]
        )
    mu = next(
        (
            results[x]["violations"]["friction_coefficient"]
            for x in labels
            if results[x]["violations"]
        ),
        None,
    )
    print(
        common.format_table(
            [
                "controller",
                "gap max",
                "tau exc Nm",
                "min fn N",
                "min pt fn",
                "max ft/fn",
                "relaxed",
                "lvl fail",
                "v_to m/s",
                "dv m/s",
                "pitch rate",
                "outcome",
            ],
            rows,
            title=f"Table 1c: consistency gap (push-off), violations (commanded; mu = {mu}), "
            f"HQP ticks with relaxed hard constraints / a lower level kept at the levels above, "
            f"take-off (target {scenario.spec.speed} m/s)",
        )
    )
    payload = {
        "scenario": scenario.name,
        "repeats": repeats,
        "quick": args.quick,
        "baseline": BASELINE,
        "method": (
            "closed-loop runs; step_us = wall time around compute() over the push-off "
            "ticks (reference phase PUSH, in contact, before take-off), runs pooled; "
            "null-space step includes its diagnostic forward dynamics (inside "
            "compute())"
        ),
        "controllers": results,
    }
    path = common.write_result("compare_controllers", payload)
    print(f"\nwrote {path}")
    return payload


if __name__ == "__main__":
    main()
