"""Simulator speed: simulated seconds per wall-clock second, and what a step costs.

Three 1 s cases at the default integration settings (``SimSettings()``: dt, 1 ms control
period, aerodynamics on):

* ``passive_drop``: the shipped scenario (dropped from 0.3 m, FLIGHT) with its ``hold``
  controller, built as :func:`raven_wbc.experiments.run.run` builds it (``build``);
* ``open_loop_push``: standing at the paper's pose (FLAT), a JointHold (kp 5 N m/rad,
  kd 0.1 N m s/rad, static feed-forward) pulls the ankle towards its initial flexion
  - 0.6 rad (extension); no thrust. The robot pushes off, takes off at about 1 m/s, flies
  and lands again, so the second exercises stance, release, flight and touchdown;
* ``hqp_takeoff``: the shipped jumping take-off in closed loop with its HQP (``hqp``), built
  as :func:`raven_wbc.experiments.run.run` builds it, run for the whole duration (push,
  release, flight), its controller's cost included.

The ``python_floor`` figure is the fewest Python-level calls one constrained step of the
simulator's formulation makes (:func:`python_floor`): a lower bound on the step time of a
Python loop that solves its own KKT system, printed with the real-time factor it allows, and
beside it the same stance stepped by Pinocchio's C++ ``constraintDynamics`` alone.

Only ``Simulator.run`` is timed (the controller's own cost is inside it; building the
scenario, the controller and the summary is not). Each case runs ``--repeats`` times (>= 5);
the table gives the min and median wall time and the realtime factor (simulated / wall) from
the median and from the best run. One extra run per case under cProfile lists the 8
functions with the largest own time (tottime) and their share of the profiled total.

    .venv/bin/python benchmarks/sim_speed.py [--quick] [--repeats N]

Writes ``benchmarks/results/sim_speed.json`` atomically.
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import pstats
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

try:
    from benchmarks import common
except ImportError:  # run as a script: benchmarks/ is on sys.path
    import common  # type: ignore[no-redef]

from raven_wbc import initial_contact
from raven_wbc.controllers import JointHold
from raven_wbc.core.dynamics import static_torques
from raven_wbc.experiments.run import build as make_controller
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.sim import SimSettings, Simulator

PUSH = {"kp": 5.0, "kd": 0.1, "ankle_offset_rad": -0.6}

Case = Callable[[], tuple[Simulator, tuple[Any, Any, Any]]]


def passive_drop_case(duration: float) -> Case:
    """The shipped passive drop with its hold controller, at the default settings."""

    def build() -> tuple[Simulator, tuple[Any, Any, Any]]:
        sc = Scenario.load("passive_drop")
        settings = dataclasses.replace(
            sc.settings,
            dt=SimSettings().dt,
            control_period=SimSettings().control_period,
            duration=duration,
        )
        sc = dataclasses.replace(sc, settings=settings)
        robot = sc.setup.build(None)
        q0, v0, contact0 = sc.setup.initial_state(robot)
        _, controller = make_controller(sc, robot, "hold", q0, contact0)
        sim = Simulator(robot, settings, controller=controller, forces=sc.setup.forces(robot))
        return sim, (q0, v0, contact0)

    return build


def open_loop_push_case(duration: float) -> Case:
    """Ankle extension by a JointHold with an offset target, from the paper's pose."""

    def build() -> tuple[Simulator, tuple[Any, Any, Any]]:
        robot = load_raven("planar")
        contact0 = initial_contact(robot, robot.q0, "FLAT")
        springs = robot.forces.spring_torques(robot.q0)
        tau0, _, _ = static_torques(robot, robot.model.createData(), robot.q0, contact0, springs)
        target = robot.q0[[robot.feet[0].hip_q, robot.feet[0].ankle_q]] + [
            0.0,
            PUSH["ankle_offset_rad"],
        ]
        controller = JointHold(robot, PUSH["kp"], PUSH["kd"], target=target, feedforward=tau0)
        settings = SimSettings(duration=duration)
        sim = Simulator(robot, settings, controller=controller)
        return sim, (robot.q0.copy(), np.zeros(robot.nv), contact0)

    return build


def hqp_takeoff_case(duration: float) -> Case:
    """The shipped jumping take-off with its HQP, closed loop, for ``duration`` s."""

    def build() -> tuple[Simulator, tuple[Any, Any, Any]]:
        sc = Scenario.load("jumping_takeoff")
        settings = dataclasses.replace(sc.settings, duration=duration, stop_after_takeoff=None)
        if sc.friction is not None:
            settings = dataclasses.replace(settings, friction=sc.friction)
        sc = dataclasses.replace(sc, settings=settings)
        robot = sc.setup.build(None)
        q0, v0, contact0 = sc.setup.initial_state(robot)
        _, controller = make_controller(sc, robot, None, q0, contact0)
        sim = Simulator(
            robot, settings, controller=controller, forces=sc.setup.forces(robot), pushes=sc.pushes
        )
        return sim, (q0, v0, contact0)

    return build


def python_floor(steps: int, repeats: int) -> dict[str, Any]:
    """The fewest Python-level calls one constrained step of the simulator's formulation makes.

    Planar RAVEN standing flat (the paper's pose: its lumped foot's toe joint point and toe
    tip on the ground), per step: ``pin.computeAllTerms``, the linear rows and classical
    accelerations of the two contact frames, the KKT matrix filled in a preallocated array,
    one ``np.linalg.solve``, the velocity update and ``pin.integrate``. No springs, thrust or
    aerodynamics, no contact switching, friction, events or logging: a lower bound on the
    step time of a Python loop that assembles and solves its own KKT system (the simulator
    does, to check its residual and to take the same decisions as the HQP on dependent
    rows), so an upper bound on its real-time factor at ``SimSettings().dt``.

    For comparison, ``pinocchio_step_us``: the same stance stepped by Pinocchio's own
    ``constraintDynamics`` (one C++ call for the whole constrained step, 3D point contacts,
    proximal settings 1e-12 / 1e-6 / 10 iterations) and ``pin.integrate``: what is left when
    the dynamics leave Python entirely.
    """
    robot = load_raven("planar")
    model, data = robot.model, robot.model.createData()
    contact0 = initial_contact(robot, robot.q0, "FLAT")
    frames = [
        fid
        for foot, fc in zip(robot.feet, contact0.feet, strict=True)
        for element, fid in foot.points
        if element in fc.active
    ]
    # The joint point's x and z, the other points' z (their x repeats the joint point's).
    axes = [(0, 2)] + [(2,)] * (len(frames) - 1)
    nv, rows = robot.nv, sum(len(a) for a in axes)
    starts = np.cumsum([nv] + [len(a) for a in axes])
    lower = np.tril(np.ones((nv, nv), dtype=bool), -1)
    kkt = np.zeros((nv + rows, nv + rows))
    rhs = np.zeros(nv + rows)
    dt = SimSettings().dt
    world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    walls = []
    for _ in range(repeats):
        q, v = robot.q0.copy(), np.zeros(nv)
        with common.gc_paused():
            tic = time.perf_counter()
            for _ in range(steps):
                pin.computeAllTerms(model, data, q, v)
                pin.updateFramePlacements(model, data)
                mass = kkt[:nv, :nv]
                mass[...] = data.M  # the upper triangle, mirrored
                np.copyto(mass, mass.T, where=lower)
                rhs[:nv] = -data.nle
                for fid, ax, r in zip(frames, axes, starts, strict=False):
                    jac = pin.getFrameJacobian(model, data, fid, world)[ax, :]
                    kkt[r : r + len(ax), :nv] = jac
                    kkt[:nv, r : r + len(ax)] = -jac.T
                    rhs[r : r + len(ax)] = -pin.getFrameClassicalAcceleration(
                        model, data, fid, world
                    ).linear[ax,]
                acc = np.linalg.solve(kkt, rhs)[:nv]
                v = v + dt * acc
                q = pin.integrate(model, q, dt * v)
            walls.append(time.perf_counter() - tic)
    step_us = 1e6 * np.asarray(walls) / steps
    pinocchio_us = pinocchio_step_us(robot, frames, steps, repeats)
    return {
        "what": "computeAllTerms + contact rows + KKT solve + integrate, per step",
        "pinocchio_step_us": pinocchio_us,
        "pinocchio_realtime_factor_bound": float(1e6 * dt / pinocchio_us["median"]),
        "contact_points": len(frames),
        "steps": steps,
        "repeats": repeats,
        "step_us": {"min": float(step_us.min()), "median": float(np.median(step_us))},
        "dt": dt,
        "realtime_factor_bound": float(1e6 * dt / np.median(step_us)),
    }


def pinocchio_step_us(robot: Any, frames: list[int], steps: int, repeats: int) -> dict[str, float]:
    """Step time (us, min and median over ``repeats``) of ``pin.constraintDynamics`` with a
    3D point contact at each frame of ``frames``, plus ``pin.integrate``, at zero torque."""
    model, data = robot.model, robot.model.createData()
    contacts = pin.StdVec_RigidConstraintModel()
    for fid in frames:
        frame = model.frames[fid]
        contacts.append(
            pin.RigidConstraintModel(
                pin.ContactType.CONTACT_3D,
                model,
                frame.parentJoint,
                frame.placement,
                pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
            )
        )
    datas = pin.StdVec_RigidConstraintData()
    for contact in contacts:
        datas.append(contact.createData())
    pin.initConstraintDynamics(model, data, contacts, datas)
    settings = pin.ProximalSettings(1e-12, 1e-6, 10)
    tau, dt = np.zeros(model.nv), SimSettings().dt
    walls = []
    for _ in range(repeats):
        q, v = robot.q0.copy(), np.zeros(model.nv)
        with common.gc_paused():
            tic = time.perf_counter()
            for _ in range(steps):
                acc = pin.constraintDynamics(model, data, q, v, tau, contacts, datas, settings)
                v = v + dt * acc
                q = pin.integrate(model, q, dt * v)
            walls.append(time.perf_counter() - tic)
    step_us = 1e6 * np.asarray(walls) / steps
    return {"min": float(step_us.min()), "median": float(np.median(step_us))}


def time_case(build: Case, repeats: int) -> dict[str, Any]:
    """Wall time of ``repeats`` runs (GC paused inside each run) and one profiled run."""
    walls: list[float] = []
    log = None
    for _ in range(repeats):
        sim, args = build()
        with common.gc_paused():
            tic = time.perf_counter()
            log = sim.run(*args)
            walls.append(time.perf_counter() - tic)
    assert log is not None
    settings = sim.settings
    simulated = float(log.t[-1])
    steps = len(log.t) - 1
    wall_min, wall_median = float(np.min(walls)), float(np.median(walls))
    control_us = np.asarray(log.meta.get("control_step_us", []), dtype=float)
    sim, args = build()
    profiler = cProfile.Profile()
    profiler.runcall(sim.run, *args)
    return {
        "simulated_s": simulated,
        "steps": steps,
        "dt": settings.dt,
        "control_period": settings.control_period,
        "aero": getattr(sim.forces, "aero", None),  # the force model's aerodynamics
        "repeats": repeats,
        "wall_s": {"min": wall_min, "median": wall_median, "all": walls},
        "realtime_factor": simulated / wall_median,
        "realtime_factor_best": simulated / wall_min,
        "step_us": {"min": 1e6 * wall_min / steps, "median": 1e6 * wall_median / steps},
        "controller_share_of_wall": (
            float(control_us.sum()) * 1e-6 / walls[-1] if control_us.size else 0.0
        ),
        "events": len(log.events),
        "takeoff_time_s": log.meta.get("takeoff_time_s"),
        "profile_top8_tottime": top_functions(profiler, 8),
    }


def top_functions(profiler: cProfile.Profile, n: int) -> dict[str, Any]:
    """The n functions with the largest own time, with their share of the profiled total."""
    stats = pstats.Stats(profiler)
    total = float(stats.total_tt)  # type: ignore[attr-defined]
    rows = []
    for (path, line, func), (_, ncalls, tottime, cumtime, _) in stats.stats.items():  # type: ignore[attr-defined]
        rows.append((tottime, ncalls, cumtime, f"{Path(path).name}:{line}({func})"))
    rows.sort(reverse=True)
    return {
        "profiled_total_s": total,
        "functions": [
            {"function": name, "tottime_s": tt, "share": tt / total, "ncalls": nc, "cumtime_s": ct}
            for tt, nc, ct, name in rows[:n]
        ],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per case (>= 5)")
    parser.add_argument("--duration", type=float, default=1.0, help="simulated seconds")
    parser.add_argument(
        "--quick", action="store_true", help="0.3 s cases (still --repeats runs each)"
    )
    args = parser.parse_args(argv)
    if args.repeats < 5:
        parser.error("--repeats must be >= 5")
    duration = 0.3 if args.quick else args.duration
    cases = {
        "passive_drop": passive_drop_case(duration),
        "open_loop_push": open_loop_push_case(duration),
        "hqp_takeoff": hqp_takeoff_case(duration),
    }
    results = {}
    for name, build in cases.items():
        print(f"timing {name} ({args.repeats} x {duration} s) ...", file=sys.stderr)
        results[name] = time_case(build, args.repeats)
    floor = python_floor(2000, args.repeats)
    rows = [
        [
            name,
            r["simulated_s"],
            r["steps"],
            r["dt"],
            r["wall_s"]["min"],
            r["wall_s"]["median"],
            r["realtime_factor"],
            r["realtime_factor_best"],
            r["step_us"]["median"],
        ]
        for name, r in results.items()
    ]
    print(
        common.format_table(
            [
                "case",
                "sim s",
                "steps",
                "dt",
                "wall min s",
                "wall median s",
                "RTF median",
                "RTF best",
                "us/step",
            ],
            rows,
            title=f"Simulator speed ({args.repeats} runs per case)",
        )
    )
    print(
        f"\nPython floor ({floor['what']}, {floor['contact_points']} points): "
        f"{floor['step_us']['median']:.1f} us per step (min {floor['step_us']['min']:.1f}), "
        f"at most {floor['realtime_factor_bound']:.1f} x real time at dt = {floor['dt']} s "
        f"(Pinocchio's constraintDynamics alone: "
        f"{floor['pinocchio_step_us']['median']:.1f} us, "
        f"{floor['pinocchio_realtime_factor_bound']:.1f} x); "
        f"passive drop / floor = "
        f"{results['passive_drop']['step_us']['median'] / floor['step_us']['median']:.1f}"
    )
    for name, r in results.items():
        prof = r["profile_top8_tottime"]
        print()
        print(
            common.format_table(
                ["function", "tottime s", "share", "calls"],
                [
                    [f["function"], f["tottime_s"], f"{100 * f['share']:.1f} %", f["ncalls"]]
                    for f in prof["functions"]
                ],
                title=f"{name}: top 8 by own time (cProfile, {prof['profiled_total_s']:.2f} s "
                f"profiled; controller {100 * r['controller_share_of_wall']:.0f} % of wall)",
            )
        )
    path = common.write_result(
        "sim_speed",
        {"push": PUSH, "duration_s": duration, "cases": results, "python_floor": floor},
    )
    print(f"\nwrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
