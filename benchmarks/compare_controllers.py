"""Controllers head to head on a jumping take-off (issue 6, table 1).

Each controller flies the same scenario in closed loop through
:func:`raven_wbc.experiments.run.run` (``--repeats`` times, timings pooled). Outcomes and the
controllers' diagnostics come from one more run per HQP with ``verify=True`` (the HQP then
reports its commanded figures; the solution is the same), and from the first run of the
null-space cascades (their shipped ``diagnostics = true``). Reported per controller:

* step time: wall time around ``compute()`` (the simulator's ``control_step_us``) over the
  push-off ticks (reference phase PUSH, feet on the ground), min / median / p95, and its
  ratio to the null-space cascade (standard recursion) of the same invocation; all ticks too;
* task error RMS per priority level over the push-off, from the controller's own
  ``task_errors`` (its own stack), and on a *common* set of tasks (pitch, com_x, com_z,
  along, cross): a controller's own error where it has the task, else the task evaluated on
  the logged state with the same take-off reference;
* dynamic-consistency gap ``|| S_u Q^T (S^T tau - (M qddot + h - f_ext)) ||`` as the
  controllers report it (``StepDiagnostics.consistency_gap``: the cascade for its qddot_d,
  the verified HQP for its qddot and tau), with the verified HQP's equation-of-motion residual;
* constraint violations: torque over the simulator's envelope (up to take-off), commanded
  normal force < 0 (per foot and per contact point), commanded friction ratio > mu (the HQP's
  planned forces; the forces the cascade's torques produce), and what the simulator realized;
* take-off outcome: speed error against the commanded 2.5 m/s, pitch rate at take-off.

    python benchmarks/compare_controllers.py [--quick] [--repeats N]
"""

from __future__ import annotations

import argparse
import warnings
from typing import Any

import numpy as np

try:
    from benchmarks import common, variants
except ImportError:  # run as a script: benchmarks/ is on sys.path
    import common  # type: ignore[no-redef]
    import variants  # type: ignore[no-redef]

from raven_wbc.controllers.base import RobotState
from raven_wbc.controllers.definition import build_task
from raven_wbc.core.dynamics import compute_terms
from raven_wbc.exceptions import RavenError
from raven_wbc.experiments.run import Run, run
from raven_wbc.experiments.scenario import Scenario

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


def attempt(scenario: Scenario, label: str, verify: bool | None = None) -> Run | str:
    """One closed-loop run of variant ``label``, or why it failed."""
    with warnings.catch_warnings(), common.quiet_c_stdout():
        warnings.simplefilter("ignore")
        try:
            return run(scenario, variants.definition(label), verify=verify)
        except (RavenError, np.linalg.LinAlgError, FloatingPointError) as exc:
            return f"{type(exc).__name__}: {exc}"


def common_task_errors(result: Run, push: list[int]) -> dict[str, list[np.ndarray]]:
    """Errors of the common tasks over the push-off ticks, evaluated identically for all.

    A task the controller has (same name and definition, gains aside) is its own reported
    error; another is evaluated on the logged state with its own take-off reference (in PUSH
    its references depend on the time alone, as the controller's reference did).
    """
    sc, robot, log = result.scenario, result.robot, result.log
    act = sc.behaviour_object
    q0, _, contact0 = sc.setup.initial_state(robot)
    tasks = [build_task(spec, robot, act.directions(sc.spec)) for spec in COMMON_TASKS]
    names = [t.name for t in tasks]
    reference = act.reference(robot, sc.spec, q0, forces=sc.setup.forces(robot), tasks=names)
    own = {t["name"]: t for t in variants.definition(result.controller_name).tasks}

    def same(spec: dict[str, Any]) -> bool:
        mine = {k: v for k, v in own.get(spec["name"], {}).items() if k not in ("kp", "kd")}
        return mine == spec

    data = robot.model.createData()
    out: dict[str, list[np.ndarray]] = {name: [] for name in names}
    for k in push:
        t, info = result.ticks[k]
        i = int(np.searchsorted(log.t, t - 1e-12))
        q, v = log.q[i], log.v[i]
        refs = reference(t, RobotState(q, v, contact0))
        if reference.phase != "PUSH":  # left the push where the controller did not
            break
        compute_terms(robot, data, q, v)
        for spec, task in zip(COMMON_TASKS, tasks, strict=True):
            if same(spec) and task.name in info.task_errors:
                out[task.name].append(info.task_errors[task.name])
            else:
                eq = task.compute_equation(robot, data, q, v, refs[task.name])
                out[task.name].append(eq.error.copy())
    return out


def analyse(label: str, runs: list[Run | str], diag: Run | str) -> dict[str, Any]:
    """The table-1 entry of one controller from its timing runs and its diagnostic run."""
    d = variants.definition(label)
    ok = [r for r in runs if isinstance(r, Run)]
    failed = next((r for r in (*runs, diag) if isinstance(r, str)), None)
    entry: dict[str, Any] = {
        "note": variants.note(label),
        "kind": d.kind,
        "backend": d.backend if d.kind == "hqp" else None,
        "error": failed,
        "runs": len(runs),
        "diagnostics_run": "verify=True" if d.kind == "hqp" else "the first timing run",
    }
    push_walls, all_walls, internal = [], [], []
    for r in ok:
        walls = r.log.meta["control_step_us"]
        push = common.push_off(r.ticks)
        push_walls += [walls[k] for k in push]
        internal += [r.ticks[k][1].step_us for k in push]
        all_walls += list(walls)
    entry["step_us"] = common.stats(push_walls)
    entry["step_us_internal"] = common.stats(internal)
    entry["step_us_all_ticks"] = common.stats(all_walls)
    if not isinstance(diag, Run):
        entry.update(push_off_ticks=0, task_rms=None, consistency_gap=None)
        entry.update(violations=None, takeoff=None)
        return entry
    push = common.push_off(diag.ticks)
    infos = [diag.ticks[k][1] for k in push]
    entry["push_off_ticks"] = len(push)
    errors = common_task_errors(diag, push)
    entry["task_rms"] = {
        "levels": [
            {
                "level": i + 1,
                "task": t["name"],
                # A phase's own order (phase_stacks) may leave a task out of a tick.
                "rms": common.rms(
                    [
                        x.task_errors[t["name"]]
                        for x in infos
                        if x.task_errors is not None and t["name"] in x.task_errors
                    ]
                ),
            }
            for i, t in enumerate(d.tasks)
        ],
        "common": {name: common.rms(e) for name, e in errors.items()},
        "units": "m for positions, rad for pitch and joint posture (posture: norm over joints)",
    }
    gaps = [x.consistency_gap for x in infos if x.consistency_gap is not None]
    eom = [x.eom_residual for x in infos if x.eom_residual is not None]
    entry["consistency_gap"] = {
        "source": "StepDiagnostics.consistency_gap (cascade: its qddot_d; HQP with "
        "verify=True: its qddot and tau)",
        "push_off": common.stats(gaps),
        "eom_residual_push_off": common.stats(eom) if eom else None,
        "units": "N or N m (generalized force); eom_residual relative (HQP verification)",
    }
    s = diag.summary
    m = s.metrics
    cd = s.controller_diagnostics
    mu = s.friction_coefficient
    points = [min(i.point_normal_forces) for _, i in diag.ticks if i.point_normal_forces]
    min_fn = cd.get("commanded_min_normal_force_N")
    max_fr = cd.get("commanded_max_friction_ratio")
    entry["violations"] = {
        "torque_envelope_excess_Nm": m.torque_limit_excess_Nm,
        "commanded_torque_excess_Nm": cd.get("commanded_torque_excess_Nm"),
        "commanded_min_normal_force_N": min_fn,
        "negative_commanded_normal_force": bool(min_fn is not None and min_fn < -TOL),
        "commanded_min_point_normal_force_N": min(points) if points else None,
        "commanded_max_friction_ratio": max_fr,
        "friction_coefficient": mu,
        "commanded_friction_ratio_over_mu": max(0.0, max_fr - mu) if max_fr is not None else None,
        "realized_min_normal_force_N": m.min_normal_force_N,
        "realized_max_friction_ratio": m.max_friction_ratio,
        "slip_events": s.slip_events,
        "relaxed_ticks": cd.get("relaxed_ticks"),
        "max_hard_violation": cd.get("max_hard_violation"),
        "failed_level_ticks": sum(bool(i.failed_levels) for _, i in diag.ticks)
        if d.kind == "hqp"
        else None,
        "joint_limit_excess_deg": m.joint_limit_excess_deg,
        "notes": "torque excess: commanded vs the simulator's envelope, per motor, up to "
        "take-off (summary); commanded figures: the controller's StepDiagnostics (HQP its "
        "planned f, null-space the forces its torques produce under the contact), aggregated "
        "by RecordingController over every tick",
    }
    target = diag.scenario.spec.speed
    speeds = [r.summary.metrics.takeoff_speed_mps for r in (*ok, diag)]
    entry["outcome_identical_across_repeats"] = bool(
        None not in speeds and len(ok) == len(runs) and max(speeds) - min(speeds) <= 1e-9
    )
    entry["takeoff"] = {
        "took_off": m.took_off,
        "time_s": m.takeoff_time_s,
        "speed_mps": m.takeoff_speed_mps,
        "target_speed_mps": target,
        "speed_error_mps": None if m.takeoff_speed_mps is None else m.takeoff_speed_mps - target,
        "speed_error_rel": None
        if m.takeoff_speed_mps is None
        else (m.takeoff_speed_mps - target) / target,
        "pitch_deg": m.takeoff_pitch_deg,
        "pitch_rate_radps": m.takeoff_pitch_rate_radps,
        "velocity_mps": m.takeoff_velocity_mps,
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
    runs: dict[str, list[Run | str]] = {label: [] for label in labels}
    diag: dict[str, Run | str] = {}
    progress = common.Progress(repeats * len(labels) + len(labels), "compare_controllers")
    for r in range(repeats):
        order = labels[r % len(labels) :] + labels[: r % len(labels)]
        for label in order:
            runs[label].append(attempt(scenario, label))
            progress.update(1, label)
    for label in labels:  # the diagnostics: the verified HQP, the cascade's first run
        hqp = variants.definition(label).kind == "hqp"
        diag[label] = attempt(scenario, label, verify=True) if hqp else runs[label][0]
        progress.update(1, f"{label} diagnostics")
    progress.close()
    results = {label: analyse(label, runs[label], diag[label]) for label in labels}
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
