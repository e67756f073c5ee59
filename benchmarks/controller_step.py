"""Per-control-step cost of every controller on the same states of a jumping take-off.

One HQP-ProxQP take-off is simulated and every RobotState its controller saw is recorded.
Those exact states are then replayed, in order, through each controller's ``compute()``
(reset before each pass, so references and warm starts evolve as in a run), several passes
and with the controllers interleaved pass by pass, until the push-off alone has >= 1000
samples per controller. Wall time is ``time.perf_counter()`` around ``compute()`` with the
garbage collector paused.

What one step includes: model update (M, h, Jacobians, forces) + task assembly + all levels
(HQP: hard-constraint elimination, every level's QP and the final residual check; null-space:
the cascade and the QR torque projection). By default the null-space ``compute()`` also runs a
diagnostic constrained forward dynamics of its own command: both recursions are timed as
shipped (``nullspace``, ``nullspace_printed``: diagnostics on) and with
``diagnostics=False`` (``*_nodiag``, the fair comparison); the ratios are given against both.

    python benchmarks/controller_step.py [--quick] [--min-samples N]
"""

from __future__ import annotations

import argparse
import time
from collections import Counter, defaultdict
from typing import Any

import numpy as np
import pinocchio as pin

try:
    from benchmarks import common, variants
except ImportError:  # run as a script: benchmarks/ is on sys.path
    import common  # type: ignore[no-redef]
    import variants  # type: ignore[no-redef]

from raven_wbc.experiments.scenario import Scenario

CONTROLLERS = (
    "hqp_proxqp",
    "hqp_proxqp_noshortcut",
    "hqp_daqp_native",
    "hqp_weighted",
    "nullspace",
    "nullspace_printed",
    "nullspace_nodiag",
    "nullspace_printed_nodiag",
)
BASELINE = "nullspace"
FAIR_BASELINE = "nullspace_nodiag"


def replay(
    controllers: dict[str, Any], states: list, passes: int, progress: common.Progress
) -> dict[str, list[dict[str, Any]]]:
    """Replay ``states`` through every controller ``passes`` times; per-tick samples (the
    wall time and the controller's own StepDiagnostics)."""
    samples: dict[str, list[dict[str, Any]]] = {name: [] for name in controllers}
    names = list(controllers)
    for p in range(passes):
        order = names[p % len(names) :] + names[: p % len(names)]  # rotate: no fixed order bias
        for name in order:
            for wall, info in common.time_pass(controllers[name], states):
                samples[name].append(
                    {
                        "wall_us": wall,
                        "info_step_us": info.step_us,
                        "push_off": info.reference_phase == "PUSH",
                        "timing_us": info.timing_us,
                        "levels": [(lr.name, lr.status) for lr in info.levels or ()],
                        "diagnosed": info.acceleration_gap is not None
                        or info.dynamics_error is not None,
                    }
                )
            progress.update(1, name)
    return samples


def hqp_breakdown(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Where the HQP time goes: model (state checks, M, h, Jacobians, external forces),
    reference (the reference source and its checks), assembly (contact rows, task equations,
    equality elimination and hard rows), solve (per level), the rest (checks, info)."""
    out: dict[str, Any] = {}
    timed = [r for r in rows if r["timing_us"] is not None]
    if not timed:
        return out
    parts = defaultdict(list)
    level_us: dict[str, list[float]] = defaultdict(list)
    status: dict[str, Counter] = defaultdict(Counter)
    for r in timed:
        tu = r["timing_us"]
        keys = [k for k in ("model", "reference", "assembly", "solve") if k in tu]
        for key in keys:
            parts[key].append(tu[key])
        parts["check_and_info"].append(r["info_step_us"] - sum(tu[k] for k in keys))
        for (name, st), us in zip(r["levels"], tu["levels"], strict=False):
            level_us[name].append(us)
            status[name][st] += 1
    out["parts_us"] = {k: common.stats(v) for k, v in parts.items()}
    total = sum(np.median(v) for v in parts.values())
    out["parts_share_of_median"] = {k: float(np.median(v) / total) for k, v in parts.items()}
    out["levels_solve_us"] = {k: common.stats(v) for k, v in level_us.items()}
    out["levels_status"] = {k: dict(c) for k, c in status.items()}
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--quick", action="store_true", help="fewer passes (>= 1000 samples over all ticks only)"
    )
    parser.add_argument(
        "--min-samples",
        type=int,
        default=1000,
        help="push-off samples per controller to reach (default 1000)",
    )
    parser.add_argument("--scenario", default="jumping_takeoff")
    args = parser.parse_args(argv)

    scenario = Scenario.load(args.scenario)
    # The states one HQP-ProxQP take-off sees, and its push-off ticks (reference in PUSH).
    recorder, rec_metrics = common.record_states(scenario, variants.definition("hqp_proxqp"))
    states = recorder.states
    n_ticks = len(states)
    push = len(common.push_off(recorder.ticks))
    robot = scenario.setup.build(scenario.friction)
    q0, _, contact0 = scenario.setup.initial_state(robot)
    controllers = {
        name: variants.controller(name, scenario, robot, q0, contact0) for name in CONTROLLERS
    }
    if args.quick:
        passes = max(1, -(-1000 // n_ticks))
    else:
        passes = max(-(-args.min_samples // max(push, 1)), -(-1000 // n_ticks))
    progress = common.Progress(passes * len(controllers), "controller_step")
    samples = replay(controllers, states, passes, progress)
    progress.close()

    results: dict[str, Any] = {}
    for name in CONTROLLERS:
        rows = samples[name]
        push_rows = [r for r in rows if r["push_off"]]
        entry = {
            "note": variants.note(name),
            "step_us": common.stats([r["wall_us"] for r in rows]),
            "step_us_push_off": common.stats([r["wall_us"] for r in push_rows]),
            "internal_step_us": common.stats(
                [r["info_step_us"] for r in rows if r["info_step_us"] is not None]
            ),
            "internal_step_us_push_off": common.stats(
                [r["info_step_us"] for r in push_rows if r["info_step_us"] is not None]
            ),
        }
        if name.startswith("nullspace"):
            entry["diagnostics_included_in_step_us"] = not name.endswith("_nodiag")
            entry["diagnosed_ticks"] = int(sum(r["diagnosed"] for r in rows))
            entry["diagnostic_overhead_us_push_off"] = common.stats(
                [r["wall_us"] - r["info_step_us"] for r in push_rows]
            )
        if name.startswith("hqp"):
            entry["breakdown_push_off"] = hqp_breakdown(push_rows)
            entry["breakdown_all"] = hqp_breakdown(rows)
        results[name] = entry
    for entry in results.values():
        base = results[BASELINE]
        fair = results[FAIR_BASELINE]
        printed = results["nullspace_printed"]
        entry["ratio_to_nullspace_nodiag"] = {
            "all_ticks": common.ratio_stats(entry["step_us"], fair["step_us"]),
            "push_off": common.ratio_stats(entry["step_us_push_off"], fair["step_us_push_off"]),
        }
        entry["ratio_to_nullspace"] = {
            "all_ticks": common.ratio_stats(entry["step_us"], base["step_us"]),
            "push_off": common.ratio_stats(entry["step_us_push_off"], base["step_us_push_off"]),
            "push_off_vs_nullspace_without_diagnostics": common.ratio_stats(
                entry["step_us_push_off"], base["internal_step_us_push_off"]
            ),
        }
        entry["ratio_to_nullspace_printed"] = {
            "all_ticks": common.ratio_stats(entry["step_us"], printed["step_us"]),
            "push_off": common.ratio_stats(entry["step_us_push_off"], printed["step_us_push_off"]),
        }
    ratios = {}
    for hqp in ("hqp_proxqp", "hqp_proxqp_noshortcut"):
        ratios[f"{hqp}/hqp_daqp_native"] = {
            "all_ticks": common.ratio_stats(
                results[hqp]["step_us"], results["hqp_daqp_native"]["step_us"]
            ),
            "push_off": common.ratio_stats(
                results[hqp]["step_us_push_off"], results["hqp_daqp_native"]["step_us_push_off"]
            ),
        }
    ratios["hqp_proxqp_noshortcut/hqp_proxqp"] = {
        "all_ticks": common.ratio_stats(
            results["hqp_proxqp_noshortcut"]["step_us"], results["hqp_proxqp"]["step_us"]
        ),
        "push_off": common.ratio_stats(
            results["hqp_proxqp_noshortcut"]["step_us_push_off"],
            results["hqp_proxqp"]["step_us_push_off"],
        ),
    }

    # ---------------------------------------------------------------- the parts' cost
    # One pin.computeAllTerms on the same model and states, in the same run: the yardstick
    # of "a step at the cost of its parts".
    data = robot.model.createData()
    terms_us = []
    with common.gc_paused():
        for _ in range(max(passes, 3)):
            for _, st in states:
                tic = time.perf_counter()
                pin.computeAllTerms(robot.model, data, st.q, st.v)
                terms_us.append((time.perf_counter() - tic) * 1e6)
    all_terms = common.stats(terms_us)
    results["pin_computeAllTerms"] = {"step_us": all_terms}
    ratios["hqp_proxqp/pin_computeAllTerms"] = {
        "all_ticks": common.ratio_stats(results["hqp_proxqp"]["step_us"], all_terms),
        "push_off": common.ratio_stats(results["hqp_proxqp"]["step_us_push_off"], all_terms),
    }

    # ---------------------------------------------------------------- tables
    rows = []
    for name in CONTROLLERS:
        e = results[name]
        s, sp = e["step_us"], e["step_us_push_off"]
        rows.append(
            [
                name,
                s["n"],
                s["min"],
                s["median"],
                s["p95"],
                sp["n"],
                sp["min"],
                sp["median"],
                sp["p95"],
                e["ratio_to_nullspace"]["push_off"]["median"],
                e["ratio_to_nullspace_nodiag"]["push_off"]["median"],
                e["ratio_to_nullspace"]["all_ticks"]["median"],
            ]
        )
    print(
        common.format_table(
            [
                "controller",
                "n",
                "min",
                "median",
                "p95",
                "n push",
                "min push",
                "med push",
                "p95 push",
                "x ns push",
                "x nodiag push",
                "x ns all",
            ],
            rows,
            title=f"Control step wall time (us), {n_ticks} recorded states x {passes} passes "
            f"({push} push-off ticks per pass); 'x ns' = median / null-space (as shipped) "
            "median; 'x nodiag' = median / null-space with diagnostics=False median",
        )
    )
    print()
    rows = []
    for name in ("nullspace", "nullspace_printed"):
        e = results[name]
        rows.append(
            [
                name,
                e["step_us_push_off"]["median"],
                results[f"{name}_nodiag"]["step_us_push_off"]["median"],
                e["internal_step_us_push_off"]["median"],
                e["diagnostic_overhead_us_push_off"]["median"],
            ]
        )
    print(
        common.format_table(
            ["controller", "diagnostics on", "diagnostics=False", "own step_us", "diagnostics"],
            rows,
            title="Null-space push-off step, median (us): as shipped its compute() also runs "
            "a diagnostic forward dynamics; 'own step_us' = info['step_us'] with it on",
        )
    )
    print()
    for name in ("hqp_proxqp", "hqp_proxqp_noshortcut", "hqp_daqp_native", "hqp_weighted"):
        b = results[name]["breakdown_push_off"]
        if not b:
            continue
        rows = [
            [part, st["median"], st["p95"], b["parts_share_of_median"][part]]
            for part, st in b["parts_us"].items()
        ]
        for lvl, st in b["levels_solve_us"].items():
            statuses = ", ".join(f"{k} {v}" for k, v in b["levels_status"][lvl].items())
            rows.append([f"  level {lvl}", st["median"], st["p95"], statuses])
        print(
            common.format_table(
                ["part", "median", "p95", "share / status counts"],
                rows,
                title=f"{name}: where the push-off step goes (us)",
            )
        )
        print()
    rows = [[k, v["push_off"]["median"], v["all_ticks"]["median"]] for k, v in ratios.items()]
    print(
        common.format_table(
            ["ratio", "push-off median", "all-ticks median"], rows, title="HQP ratios (same run)"
        )
    )

    payload = {
        "scenario": scenario.name,
        "method": (
            "states of one HQP-ProxQP take-off replayed through every controller's "
            "compute(); perf_counter around compute(), gc paused; passes interleaved "
            "and rotated; push_off = in contact and reference phase PUSH"
        ),
        "recorded_ticks": n_ticks,
        "push_off_ticks_per_pass": push,
        "passes": passes,
        "quick": args.quick,
        "recording_run": {
            "takeoff_speed_mps": getattr(rec_metrics, "takeoff_speed_mps", None),
            "takeoff_time_s": getattr(rec_metrics, "takeoff_time_s", None),
        },
        "notes": [
            "nullspace and nullspace_printed are timed as shipped (diagnostic constrained "
            "forward dynamics inside compute()); the *_nodiag variants set "
            "diagnostics=False; ratio_to_nullspace_nodiag is the fair comparison. "
            "internal_step_us is the controller's own info['step_us'].",
            "in flight the null-space controllers run a joint PD only, so all-ticks ratios "
            "favour them; compare push-off figures for the cascade itself.",
            "HQP internal_step_us includes the cheap solution check (verify is off).",
        ],
        "controllers": results,
        "ratios": ratios,
    }
    path = common.write_result("controller_step", payload)
    print(f"\nwrote {path}")
    return payload


if __name__ == "__main__":
    main()
