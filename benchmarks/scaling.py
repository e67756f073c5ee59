"""How the HQP step time scales with the number of task levels and with the robot's size.

* **Levels** (planar RAVEN, nv = 6): stacks of 1 to 6 task levels -- pitch, along (CoM along
  the take-off direction), cross (CoM across it), posture (hips and ankles), angular momentum
  (y), hip position (frame ``base``, x) -- each solved on the same recorded states of a
  nominal HQP take-off (replayed through compute(), shortcut on and off).
* **DOF**: planar RAVEN (nv 6, 2 motors) against 3D RAVEN (nv 12, free flyer, 4 motors), same
  stack pitch > CoM > posture ("actuated"), feet FLAT from the robot's q0, a slow CoM sway as
  the reference. Each model is simulated in closed loop and its states replayed for timing.
* **Other robots** (example-robot-data, :mod:`raven_wbc.robots`): the same HQP in closed loop
  on the legged scenarios ``solo12_jump`` (nv 18, 12 motors, 4 point feet),
  ``talos_legs_push`` (nv 18, 12 motors, 2 heel-toe soles) and ``talos_legs_sole_push`` (one
  foot down, its sole's four corners, pushed sideways), with ``hqp_legged`` /
  ``hqp_talos`` on ProxQP and on DAQP-native (runs alternated): step time over every control
  tick, its ratio to planar RAVEN's median in the same run, ProxQP / DAQP-native, and the
  ProxQP run's outcome.

    python benchmarks/scaling.py [--quick]
"""

from __future__ import annotations

import argparse
import dataclasses
import warnings
from typing import Any

import numpy as np
import pinocchio as pin

try:
    from benchmarks import common, variants
except ImportError:  # run as a script: benchmarks/ is on sys.path
    import common  # type: ignore[no-redef]
    import variants  # type: ignore[no-redef]

from raven_wbc.controllers.base import RobotState
from raven_wbc.controllers.definition import ControllerDefinition, build_controller
from raven_wbc.core.contact import initial_contact, max_constraint_rows
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import RavenError
from raven_wbc.experiments.run import build
from raven_wbc.experiments.run import run as run_scenario
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.references.base import Reference
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.sim import SimSettings, Simulator
from raven_wbc.tasks.base import constant_reference

LEVEL_TASKS = (
    {"name": "pitch", "type": "pitch", "kp": 400.0, "kd": 40.0},
    {"name": "along", "type": "com", "direction": "takeoff", "kp": 400.0, "kd": 40.0},
    {"name": "cross", "type": "com", "direction": "takeoff_normal", "kp": 400.0, "kd": 40.0},
    {"name": "posture", "type": "posture", "joints": "actuated", "kp": 400.0, "kd": 40.0},
    {"name": "angular_momentum", "type": "angular_momentum", "axes": "y", "kd": 40.0},
    {
        "name": "hip_x",
        "type": "frame_position",
        "frame": "base",
        "axes": "x",
        "kp": 400.0,
        "kd": 40.0,
    },
)
LEGGED_SCENARIOS = ("solo12_jump", "talos_legs_push", "talos_legs_sole_push")
RECORD_BACKEND = "daqp-native"
TAKEOFF_SCENARIOS = ("jumping_takeoff", "jumping_takeoff_3d")
DOF_VARIANTS = (
    ("shortcut_on", "proxqp", True),
    ("shortcut_off", "proxqp", False),
    ("daqp_native", "daqp-native", True),
)


def time_replay(
    controller: Any,
    states: list,
    passes: int,
    label: str,
    progress: common.Progress,
    failures: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Replay ``states`` through ``controller`` (reset per pass); per-tick samples from its
    StepDiagnostics. With ``failures`` given, ticks that raise are counted there, not timed."""
    rows = []
    for _ in range(passes):
        for wall, info in common.time_pass(controller, states, failures):
            rows.append(
                {
                    "wall_us": wall,
                    "timing_us": info.timing_us,
                    "levels": [(lr.name, lr.status, lr.dim) for lr in info.levels or ()],
                    "push_off": info.reference_phase == "PUSH",
                    "failed_levels": bool(info.failed_levels),
                }
            )
        progress.update(1, label)
    return rows


def summarize_rows(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Step statistics, time split and how many levels the solver actually saw."""
    out: dict[str, Any] = {"step_us": common.stats([r["wall_us"] for r in rows])}
    push = [r for r in rows if r["push_off"]]
    out["step_us_push_off"] = common.stats([r["wall_us"] for r in push])
    timed = [r for r in rows if r["timing_us"]]
    out["parts_us_median"] = (
        {
            k: float(np.median([r["timing_us"][k] for r in timed]))
            for k in ("model", "assembly", "solve")
        }
        if timed
        else None
    )
    solved = [
        sum(1 for _, st, _ in r["levels"] if st not in ("skipped", "UNCONSTRAINED")) for r in rows
    ]
    live = [sum(1 for _, st, _ in r["levels"] if st != "skipped") for r in rows]
    out["levels_through_solver_mean"] = float(np.mean(solved)) if solved else None
    out["levels_not_skipped_mean"] = float(np.mean(live)) if live else None
    out["ticks_with_failed_levels"] = int(sum(r["failed_levels"] for r in rows))
    return out


# ---------------------------------------------------------------------------- levels


def levels_scaling(passes: int, progress: common.Progress) -> dict[str, Any]:
    scenario = Scenario.load("jumping_takeoff")
    recorder, _ = common.record_states(scenario, variants.definition("hqp_proxqp"))
    states = recorder.states
    robot = scenario.setup.build(scenario.friction)
    q0, _, contact0 = scenario.setup.initial_state(robot)
    base = ControllerDefinition.load("hqp")
    out: dict[str, Any] = {
        "model": "planar",
        "nv": robot.nv,
        "recorded_ticks": len(states),
        "passes": passes,
        "stacks": [],
    }
    for k in range(1, len(LEVEL_TASKS) + 1):
        definition = dataclasses.replace(
            base, name=f"hqp_{k}_levels", tasks=tuple(dict(t) for t in LEVEL_TASKS[:k])
        )
        entry: dict[str, Any] = {"levels": k, "tasks": [t["name"] for t in LEVEL_TASKS[:k]]}
        for shortcut in (True, False):
            _, ctrl = build(scenario, robot, definition, q0, contact0)
            ctrl.shortcut = shortcut
            key = "shortcut_on" if shortcut else "shortcut_off"
            try:
                rows = time_replay(ctrl, states, passes, f"levels {k} {key}", progress)
                entry[key] = summarize_rows(rows)
            except RavenError as exc:
                entry[key] = {"error": f"{type(exc).__name__}: {exc}"}
                progress.update(passes, "error")
        entry["qp"] = {
            "free_variables_y": len(robot.actuated_v),
            "x_dim": ctrl.n,
            "contact_rows_max": max_constraint_rows(robot),
        }
        out["stacks"].append(entry)
    one = out["stacks"][0]["shortcut_on"].get("step_us", {})
    for entry in out["stacks"]:
        for key in ("shortcut_on", "shortcut_off"):
            if "step_us" in entry[key]:
                entry[key]["ratio_to_1_level"] = common.ratio_stats(entry[key]["step_us"], one)
    return out


# ---------------------------------------------------------------------------- DOF


class SwayReference(Reference):
    """Balance at q0: constant pitch and posture, CoM swaying 5 mm in x and z (task refs)."""

    def __init__(self, robot: RobotModel, q0: np.ndarray) -> None:
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, q0)
        rot = data.oMf[robot.frame_id("base")].rotation
        self.pitch0 = (
            float(q0[2]) if robot.kind == "planar" else float(np.arctan2(rot[2, 0], rot[0, 0]))
        )
        pin.centerOfMass(robot.model, data, q0)
        self.com0 = data.com[0].copy()
        act_q = np.array([i for f in robot.feet for i in (f.hip_q, f.ankle_q)])
        self.posture0 = q0[act_q].copy()
        self.axes = [0, 2] if robot.kind == "planar" else [0, 1, 2]
        self.phase = "STAND"

    def __call__(self, t: float, state: RobotState) -> dict[str, Any]:
        w = 2 * np.pi * 2.0
        pos = self.com0 + 0.005 * np.array([np.sin(w * t), 0.0, np.sin(w * t) - 0.0])
        vel = 0.005 * w * np.array([np.cos(w * t), 0.0, np.cos(w * t)])
        acc = -0.005 * w**2 * np.array([np.sin(w * t), 0.0, np.sin(w * t)])
        return {
            "pitch": constant_reference(self.pitch0),
            "com": constant_reference(pos[self.axes], vel[self.axes], acc[self.axes]),
            "posture": constant_reference(self.posture0),
        }


def dof_case(kind: str, passes: int, duration: float, progress: common.Progress) -> dict[str, Any]:
    robot = load_raven(kind)
    q0 = robot.q0.copy()
    contact0 = initial_contact(robot, q0, "FLAT")
    base = ControllerDefinition.load("hqp")
    tasks = (
        {"name": "pitch", "type": "pitch", "kp": 400.0, "kd": 40.0},
        {
            "name": "com",
            "type": "com",
            "axes": "xz" if kind == "planar" else "xyz",
            "kp": 400.0,
            "kd": 40.0,
        },
        {"name": "posture", "type": "posture", "joints": "actuated", "kp": 400.0, "kd": 40.0},
    )
    definition = dataclasses.replace(base, name=f"hqp_balance_{kind}", tasks=tasks)
    settings = SimSettings(duration=duration)

    def make(backend: str = "proxqp") -> Any:
        return build_controller(
            dataclasses.replace(definition, backend=backend),
            robot,
            SwayReference(robot, q0),
            baumgarte=settings.baumgarte,
        )

    entry: dict[str, Any] = {
        "model": kind,
        "nq": robot.nq,
        "nv": robot.nv,
        "motors": len(robot.actuated_v),
        "tasks": [t["name"] for t in tasks],
    }
    # States from a closed loop under the DAQP-native back-end (ProxQP used to fail on some
    # 3D ticks; a replayed tick that raises is counted per variant below).
    recorder = common.StateRecorder(make(RECORD_BACKEND))
    try:
        log = Simulator(robot, settings, controller=recorder).run(q0, np.zeros(robot.nv), contact0)
    except RavenError as exc:
        entry["error"] = f"closed-loop run failed: {type(exc).__name__}: {exc}"
        progress.update(len(DOF_VARIANTS) * passes, "error")
        return entry
    entry["closed_loop"] = {
        "backend": RECORD_BACKEND,
        "duration_s": duration,
        "ticks": len(recorder.states),
        "events": [e.kind for e in log.events][:20],
    }
    states = recorder.states
    for key, backend, shortcut in DOF_VARIANTS:
        ctrl = make(backend)
        ctrl.shortcut = shortcut
        failures: dict[str, Any] = {}
        rows = time_replay(ctrl, states, passes, f"{kind} {key}", progress, failures)
        entry[key] = summarize_rows(rows) if rows else {"error": failures.get("first_error")}
        entry[key]["failed_ticks"] = failures.get("failed_ticks", 0)
        entry[key]["ticks_replayed"] = passes * len(states)
        if failures:
            entry[key]["first_error"] = failures["first_error"]
    entry["qp"] = {
        "free_variables_y": len(robot.actuated_v),
        "x_dim": ctrl.n,
        "contact_rows_max": max_constraint_rows(robot),
        "hard_inequality_rows": int(ctrl.hard_row_count)
        if hasattr(ctrl, "hard_row_count")
        else None,
    }
    return entry


def takeoff_case(name: str, repeats: int, progress: common.Progress) -> dict[str, Any]:
    """Closed-loop take-off of a shipped scenario with its own HQP: step time and outcome."""
    try:
        scenario = Scenario.load(name)
    except RavenError as exc:
        progress.update(repeats, "absent")
        return {"scenario": name, "error": f"{type(exc).__name__}: {exc}"}
    walls: list[float] = []
    push: list[float] = []
    entry: dict[str, Any] = {"scenario": name, "model": scenario.setup.model, "error": None}
    for _ in range(repeats):
        try:  # the scenario's own HQP (hqp planar, hqp_3d in 3D)
            result = run_scenario(scenario)
        except RavenError as exc:
            progress.update(1, "error")
            entry["error"] = f"{type(exc).__name__}: {exc}"
            continue
        progress.update(1, name)
        steps = result.log.meta["control_step_us"]
        walls += steps
        push += [steps[k] for k in common.push_off(result.ticks)]
        s = result.summary
        entry.update(nv=result.robot.nv, motors=len(result.robot.actuated_v))
        entry["outcome"] = {
            "took_off": s.metrics.took_off,
            "takeoff_speed_mps": s.metrics.takeoff_speed_mps,
            "takeoff_pitch_rate_radps": s.metrics.takeoff_pitch_rate_radps,
            "failed_level_ticks": sum(bool(i.failed_levels) for _, i in result.ticks),
            "relaxed_ticks": s.relaxed_ticks,
        }
    entry["step_us"] = common.stats(walls)
    entry["step_us_push_off"] = common.stats(push)
    return entry


def status_text(entry: dict[str, Any]) -> str:
    """'ok', or how many replayed ticks raised / kept a failed lower level."""
    parts = []
    if entry.get("failed_ticks"):
        parts.append(f"{entry['failed_ticks']}/{entry['ticks_replayed']} raised")
    if entry.get("ticks_with_failed_levels"):
        parts.append(f"{entry['ticks_with_failed_levels']} lvl-fail")
    return ", ".join(parts) or "ok"


def legged_case(name: str, repeats: int, progress: common.Progress) -> dict[str, Any]:
    """Closed-loop runs of a legged scenario with its HQP on ProxQP and on DAQP-native,
    alternated run by run: step times, their ratio, and the ProxQP run's outcome."""
    steps: dict[str, list[float]] = {"proxqp": [], "daqp-native": []}
    entry: dict[str, Any] = {"scenario": name}
    definition = ControllerDefinition.load(Scenario.load(name).controller)
    for k in range(repeats):
        order = ("proxqp", "daqp-native") if k % 2 == 0 else ("daqp-native", "proxqp")
        for backend in order:
            try:
                run = run_scenario(name, dataclasses.replace(definition, backend=backend))
            except RavenError as exc:
                progress.update(1, "error")
                entry.setdefault("error", f"{backend}: {type(exc).__name__}: {exc}")
                continue
            progress.update(1, f"{name} {backend}")
            steps[backend] += list(run.log.meta.get("control_step_us", []))
            if backend != "proxqp":
                continue
            s = run.summary
            entry.update(
                robot=run.robot.name,
                controller=run.controller_name,
                nv=run.robot.nv,
                motors=len(run.robot.actuated_v),
                outcome={
                    "liftoff_spread_s": s.metrics.liftoff_spread_s,
                    "max_com_deviation_m": s.metrics.max_com_deviation_m,
                    "max_friction_ratio": s.max_friction_ratio,
                    "torque_limit_excess_Nm": s.torque_limit_excess_Nm,
                    "relaxed_ticks": s.relaxed_ticks,
                    "slip_events": s.slip_events,
                },
            )
    entry["step_us"] = common.stats(steps["proxqp"])
    entry["step_us_daqp_native"] = common.stats(steps["daqp-native"])
    entry["ratio_proxqp_to_daqp_native"] = common.ratio_stats(
        entry["step_us"], entry["step_us_daqp_native"]
    )
    return entry


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer passes, shorter runs")
    args = parser.parse_args(argv)
    level_passes = 2 if args.quick else 5
    dof_passes = 2 if args.quick else 4
    duration = 0.15 if args.quick else 0.3
    takeoff_repeats = 1 if args.quick else 3
    progress = common.Progress(
        2 * len(LEVEL_TASKS) * level_passes
        + 2 * len(DOF_VARIANTS) * dof_passes
        + len(TAKEOFF_SCENARIOS) * takeoff_repeats
        + 2 * len(LEGGED_SCENARIOS) * takeoff_repeats,
        "scaling",
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        levels = levels_scaling(level_passes, progress)
        dof = [dof_case(kind, dof_passes, duration, progress) for kind in ("planar", "3d")]
        takeoffs = [takeoff_case(name, takeoff_repeats, progress) for name in TAKEOFF_SCENARIOS]
        others = [legged_case(name, takeoff_repeats, progress) for name in LEGGED_SCENARIOS]
    progress.close()
    planar_median = dof[0].get(DOF_VARIANTS[0][0], {}).get("step_us", {}).get("median")
    for o in others:
        if "step_us" in o and planar_median:
            o["ratio_to_planar_median"] = o["step_us"]["median"] / planar_median
    for key, _, _ in DOF_VARIANTS:
        if all(key in d and "step_us" in d[key] for d in dof):
            dof[1][key]["ratio_to_planar"] = common.ratio_stats(
                dof[1][key]["step_us"], dof[0][key]["step_us"]
            )

    rows = []
    for e in levels["stacks"]:
        on, off = e["shortcut_on"], e["shortcut_off"]
        if "error" in on:
            rows.append([e["levels"], e["tasks"][-1], on["error"][:60]] + [None] * 8)
            continue
        rows.append(
            [
                e["levels"],
                e["tasks"][-1],
                on["step_us"]["min"],
                on["step_us"]["median"],
                on["step_us"]["p95"],
                on["ratio_to_1_level"]["median"],
                on["parts_us_median"]["assembly"],
                on["parts_us_median"]["solve"],
                on["levels_through_solver_mean"],
                on["levels_not_skipped_mean"],
                off.get("step_us", {}).get("median"),
            ]
        )
    print(
        common.format_table(
            [
                "levels",
                "added",
                "min us",
                "med us",
                "p95 us",
                "x 1 lvl",
                "assembly",
                "solve",
                "QP solves",
                "not skipped",
                "med no-shortcut",
            ],
            rows,
            title=f"HQP step vs number of task levels (planar, {levels['recorded_ticks']} states x "
            f"{levels['passes']} passes; y = tau has 2 free variables: once two independent "
            "levels are solved the rest are 'skipped'; 'QP solves' and 'not skipped' are "
            "means per tick, regularization included)",
        )
    )
    print()
    rows = []
    for d in dof:
        if "error" in d:
            rows.append(
                [
                    d["model"],
                    d["nv"],
                    d["motors"],
                    None,
                    None,
                    None,
                    None,
                    None,
                    None,
                    d["error"][:70],
                ]
            )
            continue
        for key, backend, shortcut in DOF_VARIANTS:
            e = d[key]
            st = e.get("step_us", {})
            ratio = e.get("ratio_to_planar", {}).get("median") if d["model"] != "planar" else 1.0
            rows.append(
                [
                    d["model"],
                    d["nv"],
                    d["motors"],
                    d["qp"]["x_dim"],
                    f"{backend}{'' if shortcut else ' no-shortcut'}",
                    st.get("min"),
                    st.get("median"),
                    st.get("p95"),
                    ratio,
                    status_text(e),
                ]
            )
    for o in others:
        for key, label in (("step_us", "proxqp"), ("step_us_daqp_native", "daqp-native")):
            st = o.get(key, {})
            status = o.get("error", "ok")[:60]
            if key == "step_us_daqp_native" and "ratio_proxqp_to_daqp_native" in o:
                ratio = o["ratio_proxqp_to_daqp_native"]["median"]
                status = f"{status}; proxqp / daqp-native median {common.fmt(ratio)}"
            rows.append(
                [
                    o.get("robot", o["scenario"]),
                    o.get("nv"),
                    o.get("motors"),
                    None,
                    f"{label} ({o['scenario']})",
                    st.get("min"),
                    st.get("median"),
                    st.get("p95"),
                    o.get("ratio_to_planar_median") if key == "step_us" else None,
                    status,
                ]
            )
    print(
        common.format_table(
            [
                "robot",
                "nv",
                "motors",
                "x dim",
                "back-end",
                "min us",
                "med us",
                "p95 us",
                "x planar",
                "status",
            ],
            rows,
            title="HQP step vs robot size (balance, pitch > CoM > posture; states from a "
            "DAQP-native closed loop, replayed)",
        )
    )
    for d in dof:
        for key, _, _ in DOF_VARIANTS:
            if d.get(key, {}).get("first_error"):
                print(f"  {d['model']} {key}: first failure {d[key]['first_error'][:120]}")
    print()
    rows = []
    base = next((x for x in takeoffs if x.get("model") == "planar" and "step_us" in x), None)
    for x in takeoffs:
        if "step_us" not in x:
            rows.append([x["scenario"], None, None, None, None, None, None, None, x["error"]])
            continue
        if base is not None:
            x["ratio_to_planar"] = common.ratio_stats(x["step_us"], base["step_us"])
        out = x.get("outcome", {})
        rows.append(
            [
                x["scenario"],
                x.get("nv"),
                x["step_us"]["min"],
                x["step_us"]["median"],
                x["step_us"]["p95"],
                x.get("ratio_to_planar", {}).get("median"),
                out.get("takeoff_speed_mps"),
                out.get("failed_level_ticks"),
                (x["error"] or "")
                if x["error"]
                else ("took off" if out.get("took_off") else "no take-off"),
            ]
        )
    print(
        common.format_table(
            [
                "scenario",
                "nv",
                "min us",
                "med us",
                "p95 us",
                "x planar",
                "v_to m/s",
                "lvl-fail ticks",
                "outcome",
            ],
            rows,
            title="HQP-ProxQP closed-loop take-off, all ticks (shipped scenarios, each with its "
            "own definition: hqp planar, hqp_3d in 3D)",
        )
    )
    payload = {
        "quick": args.quick,
        "levels": levels,
        "dof": dof,
        "dof_takeoff": takeoffs,
        "other_robots": others,
        "notes": [
            "step_us = wall time around compute() on replayed closed-loop states",
            "planar HQP levels act on y = tau (2 motors): after two independent "
            "levels the remaining ones are 'skipped' (no freedom left), so their "
            "cost is task assembly only",
        ],
    }
    path = common.write_result("scaling", payload)
    print(f"\nwrote {path}")
    return payload


if __name__ == "__main__":
    main()
