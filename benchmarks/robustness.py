"""Robustness of the take-off to model errors, friction, thrust, weaker motors and noise
(issue 6, table 2).

A seeded random set of perturbed jumping take-offs; every controller flies the *same* cases
(paired comparison). Each case draws:

* body mass x U(0.8, 1.2) and body CoM offset U(-1, 1) cm in x and in z -- in the simulated
  robot only: the controller keeps the nominal model;
* ground friction U(0.3, 1.0) -- the controller is told it (``--friction-unknown``: it
  assumes the nominal value instead);
* thrust on (90 % throttle) or off, 50/50 -- the controller knows the throttle;
* torque limits tightened 30 % (simulator envelope x 0.7) or not, 50/50 -- unknown to the
  controller;
* Gaussian sensor noise on the q and v the controller sees, std U(0, 1e-3) (m, rad) and
  U(0, 1e-2) (m/s, rad/s), seeded per case.

Success: took off within 5 % of the commanded speed and no violated limit (commanded torque
inside the simulator's envelope, commanded normal force >= 0 for each foot and at each contact
point, commanded friction ratio <= mu, no controller failure). Secondary success: took off
with |pitch rate| <= 0.1 rad/s and no violated limit.

The commanded figures are the controllers' own diagnostics (StepDiagnostics: the HQP's
planned forces, with ``verify=True``; the forces the cascade's torques produce), aggregated
by RecordingController. :func:`raven_wbc.experiments.run.run` simulates the robot its
controller believes, so each case composes the same parts itself: the controller built on the
nominal model (``experiments.run.build``), a simulator of the perturbed robot with its own
torque envelope, and the package's summary.

    python benchmarks/robustness.py [--runs N | --quick] [--workers 2] [--seed 0]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before numpy: one BLAS thread per worker
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import multiprocessing  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

try:
    from benchmarks import common, variants
except ImportError:  # run as a script: benchmarks/ is on sys.path
    import common  # type: ignore[no-redef]
    import variants  # type: ignore[no-redef]

import pinocchio as pin  # noqa: E402

from raven_wbc.controllers.base import ControlCommand, RobotState  # noqa: E402
from raven_wbc.core.actuators import ActuatorModel  # noqa: E402
from raven_wbc.exceptions import RavenError  # noqa: E402
from raven_wbc.experiments.run import RecordingController, build  # noqa: E402
from raven_wbc.experiments.scenario import Scenario  # noqa: E402
from raven_wbc.experiments.summary import Summary, summarize  # noqa: E402
from raven_wbc.robots.raven.forces import thrust_force  # noqa: E402
from raven_wbc.robots.raven.model import load_raven  # noqa: E402
from raven_wbc.robots.raven.params import RavenParams  # noqa: E402
from raven_wbc.robots.raven.push_bound import push_friction_bound  # noqa: E402
from raven_wbc.sim import Simulator  # noqa: E402

CONTROLLERS = ("hqp_proxqp", "nullspace")
SPEED_TOL = 0.05
PITCH_RATE_TOL = 0.1
TOL = 1e-6
THROTTLE_ON = 0.9


def draw_case(seed: int, index: int) -> dict[str, Any]:
    """The perturbation of case ``index`` (independent of the controller)."""
    rng = np.random.default_rng([seed, index])
    return {
        "index": index,
        "mass_scale": float(rng.uniform(0.8, 1.2)),
        "com_dx_m": float(rng.uniform(-0.01, 0.01)),
        "com_dz_m": float(rng.uniform(-0.01, 0.01)),
        "friction": float(rng.uniform(0.3, 1.0)),
        "thrust": bool(rng.random() < 0.5),
        "torque_tightened": bool(rng.random() < 0.5),
        "noise_q": float(rng.uniform(0.0, 1e-3)),
        "noise_v": float(rng.uniform(0.0, 1e-2)),
        "noise_seed": int(rng.integers(2**31)),
    }


class Noisy:
    """Gaussian noise on the q and v a controller sees (seeded; reset restarts the draws)."""

    def __init__(self, controller: Any, sigma_q: float, sigma_v: float, seed: int) -> None:
        self.controller, self.sigma, self.seed = controller, (sigma_q, sigma_v), seed
        self.rng = np.random.default_rng(seed)
        self.model = controller.robot.model

    def reset(self) -> None:
        self.controller.reset()
        self.rng = np.random.default_rng(self.seed)

    def compute(self, state: RobotState, t: float) -> ControlCommand:
        nv = self.model.nv
        dq, dv = (self.rng.normal(0.0, s, nv) for s in self.sigma)
        q = pin.integrate(self.model, state.q, dq)
        return self.controller.compute(RobotState(q, state.v + dv, state.contact), t)


def simulate(
    label: str, scenario: Scenario, params: RavenParams, case: dict[str, Any]
) -> tuple[Summary | None, list, str | None]:
    """The case's run: (summary, ticks, error). The controller keeps the nominal model."""
    nominal = scenario.setup.build(scenario.friction)
    q0, v0, contact0 = scenario.setup.initial_state(nominal)
    plant = load_raven(scenario.setup.model, params)
    # The HQP reports its commanded figures when it verifies its solutions.
    hqp = variants.definition(label).kind == "hqp"
    _, ctrl = build(scenario, nominal, variants.definition(label, verify=hqp), q0, contact0)
    recorder = RecordingController(
        Noisy(ctrl, case["noise_q"], case["noise_v"], case["noise_seed"])
    )
    settings = dataclasses.replace(scenario.settings, friction=case["friction"])
    torque_scale = 0.7 if case["torque_tightened"] else 1.0
    sim = Simulator(
        plant,
        settings,
        recorder,
        scenario.setup.forces(plant),
        actuator=ActuatorModel(plant, torque_scale=torque_scale),
    )
    try:
        log = sim.run(q0, v0, contact0)
    except (RavenError, np.linalg.LinAlgError, FloatingPointError) as exc:
        last = recorder.ticks[-1][0] if recorder.ticks else 0.0
        return None, recorder.ticks, f"{type(exc).__name__} at t = {last:.3f} s: {exc}"
    act = scenario.behaviour_object
    metrics = act.metrics(plant, log, scenario.spec, recorder)
    summary = summarize(
        plant,
        log,
        scenario=scenario.name,
        behaviour=scenario.behaviour,
        controller=label,
        recorder=recorder,
        metrics=metrics,
    )
    return summary, recorder.ticks, None


def run_case(job: tuple[str, dict[str, Any], str, bool]) -> dict[str, Any]:
    """Simulate one case with one controller; the per-run record."""
    label, case, scenario_name, friction_known = job
    base = Scenario.load(scenario_name)
    scenario = dataclasses.replace(
        base,
        setup=dataclasses.replace(base.setup, throttle=THROTTLE_ON if case["thrust"] else 0.0),
        friction=case["friction"] if friction_known else None,
    )
    nominal = RavenParams()
    x, y, z = nominal.body.com_from_hip
    params = nominal.replace(
        body=dataclasses.replace(
            nominal.body,
            mass=nominal.body.mass * case["mass_scale"],
            com_from_hip=(x + case["com_dx_m"], y, z + case["com_dz_m"]),
        )
    )
    tic = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s, ticks, error = simulate(label, scenario, params, case)
    wall = time.perf_counter() - tic
    record: dict[str, Any] = {"controller": label, **case, "error": error, "wall_s": wall}
    record.update(reachability(scenario, params, case))
    if s is None:
        record.update(
            took_off=False, success=False, success_secondary=False, violations=[], violated=True
        )
        return record
    diag = s.controller_diagnostics
    m = s.metrics
    mu = s.friction_coefficient
    violations = []
    if m.torque_limit_excess_Nm > TOL:
        violations.append("torque")
    min_fn = diag.get("commanded_min_normal_force_N")
    if min_fn is not None and min_fn < -TOL:
        violations.append("normal_force")
    points = [min(i.point_normal_forces) for _, i in ticks if i.point_normal_forces]
    min_point = min(points) if points else None
    if min_point is not None and min_point < -TOL:
        violations.append("point_normal_force")
    ratio = diag.get("commanded_max_friction_ratio")
    if ratio is not None and ratio > mu + TOL:
        violations.append("friction")
    target = scenario.spec.speed
    speed = m.takeoff_speed_mps
    speed_ok = m.took_off and abs(speed - target) <= SPEED_TOL * target
    pitch_ok = m.took_off and abs(m.takeoff_pitch_rate_radps) <= PITCH_RATE_TOL
    relaxed = [t for t, i in ticks if i.relaxed]
    record.update(
        took_off=m.took_off,
        takeoff_speed_mps=speed,
        takeoff_direction_deg=m.takeoff_direction_deg,
        speed_error_rel=None if speed is None else (speed - target) / target,
        pitch_rate_radps=m.takeoff_pitch_rate_radps,
        pitch_deg=m.takeoff_pitch_deg,
        torque_excess_Nm=m.torque_limit_excess_Nm,
        commanded_torque_excess_Nm=diag.get("commanded_torque_excess_Nm"),
        commanded_min_normal_force_N=min_fn,
        commanded_min_point_normal_force_N=min_point,
        commanded_max_friction_ratio=ratio,
        friction_coefficient=mu,
        realized_max_friction_ratio=m.max_friction_ratio,
        slip_events=s.slip_events,
        relaxed_ticks=diag.get("relaxed_ticks"),
        first_relaxed_t_s=relaxed[0] if relaxed else None,
        failed_level_ticks=sum(bool(i.failed_levels) for _, i in ticks),
        takeoff_time_s=m.takeoff_time_s,
        violations=violations,
        violated=bool(violations),
        success=bool(speed_ok and not violations),
        success_secondary=bool(pitch_ok and not violations),
    )
    return record


def reachability(scenario: Scenario, params: RavenParams, case: dict[str, Any]) -> dict[str, Any]:
    """Whether the commanded speed along the commanded direction is within physical reach.

    The point-mass bound of :func:`raven_wbc.robots.raven.push_bound.push_friction_bound` on
    the simulated robot (its mass and CoM) with this case's thrust: if the least friction ratio
    a push needs exceeds the case's mu, no controller can succeed.
    """
    robot = load_raven(scenario.setup.model, params)
    q0, _, _ = scenario.setup.initial_state(robot)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q0)
    thrust = thrust_force(robot, data, THROTTLE_ON)[1] if case["thrust"] else np.zeros(3)
    bound = push_friction_bound(robot, q0, scenario.spec.direction, scenario.spec.speed, thrust)
    return {
        "needed_friction_ratio": bound.friction_ratio,
        "reachable": bool(bound.friction_ratio <= case["friction"]),
    }


def aggregate(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts and distributions of one controller's runs."""
    n = len(records)
    ok = [r for r in records if r["error"] is None]

    def count(pred: Any) -> int:
        return int(sum(1 for r in records if pred(r)))

    def by(flag: str) -> dict[str, Any]:
        out = {}
        for value in (True, False):
            sub = [r for r in records if r[flag] is value]
            out[str(value).lower()] = {
                "runs": len(sub),
                "successes": sum(r["success"] for r in sub),
                "successes_secondary": sum(r["success_secondary"] for r in sub),
                "violating_runs": sum(r["violated"] for r in sub),
            }
        return out

    return {
        "runs": n,
        "successes": count(lambda r: r["success"]),
        "success_rate": count(lambda r: r["success"]) / n if n else None,
        "successes_secondary": count(lambda r: r["success_secondary"]),
        "success_rate_secondary": count(lambda r: r["success_secondary"]) / n if n else None,
        "violating_runs": count(lambda r: r["violated"]),
        "violations": {
            k: count(lambda r, k=k: k in r["violations"])
            for k in ("torque", "normal_force", "point_normal_force", "friction")
        },
        "errored_runs": count(lambda r: r["error"] is not None),
        "took_off": count(lambda r: r["took_off"]),
        "takeoff_speed_mps": common.stats(
            [r["takeoff_speed_mps"] for r in ok if r.get("took_off")]
        ),
        "abs_pitch_rate_radps": common.stats(
            [abs(r["pitch_rate_radps"]) for r in ok if r.get("took_off")]
        ),
        "reachable_runs": count(lambda r: r["reachable"]),
        "successes_reachable": count(lambda r: r["reachable"] and r["success"]),
        "success_rate_reachable": (
            count(lambda r: r["reachable"] and r["success"]) / count(lambda r: r["reachable"])
            if count(lambda r: r["reachable"])
            else None
        ),
        "by_thrust": by("thrust"),
        "by_reachable": by("reachable"),
        "by_torque_tightened": by("torque_tightened"),
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=100, help="cases per controller (100)")
    parser.add_argument("--quick", action="store_true", help="10 cases per controller")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (2)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--controllers",
        default=",".join(CONTROLLERS),
        help=f"comma-separated (default {','.join(CONTROLLERS)})",
    )
    parser.add_argument(
        "--friction-unknown",
        action="store_true",
        help="the controller assumes the nominal friction, not the ground's",
    )
    parser.add_argument("--scenario", default="jumping_takeoff")
    args = parser.parse_args(argv)
    n_runs = 10 if args.quick else args.runs
    labels = [x.strip() for x in args.controllers.split(",") if x.strip()]
    for label in labels:
        variants.definition(label)  # fail early on a bad name
    cases = [draw_case(args.seed, i) for i in range(n_runs)]
    jobs = [
        (label, case, args.scenario, not args.friction_unknown)
        for case in cases
        for label in labels
    ]
    progress = common.Progress(len(jobs), "robustness")
    records: list[dict[str, Any]] = []
    if args.workers > 1:
        ctx = multiprocessing.get_context("fork")
        with ctx.Pool(args.workers) as pool:
            for rec in pool.imap_unordered(run_case, jobs, chunksize=1):
                records.append(rec)
                progress.update(1, f"{rec['controller']} #{rec['index']}")
    else:
        for job in jobs:
            rec = run_case(job)
            records.append(rec)
            progress.update(1, f"{rec['controller']} #{rec['index']}")
    progress.close()
    records.sort(key=lambda r: (r["controller"], r["index"]))
    per = {label: aggregate([r for r in records if r["controller"] == label]) for label in labels}

    rows = []
    for label in labels:
        a = per[label]
        rows.append(
            [
                label,
                a["runs"],
                a["took_off"],
                a["successes"],
                a["successes_secondary"],
                a["violating_runs"],
                a["violations"]["torque"],
                a["violations"]["normal_force"],
                a["violations"]["point_normal_force"],
                a["violations"]["friction"],
                a["errored_runs"],
                a["takeoff_speed_mps"]["median"],
                a["abs_pitch_rate_radps"]["median"],
            ]
        )
    print(
        common.format_table(
            [
                "controller",
                "runs",
                "took off",
                "success",
                "success 2nd",
                "violating",
                "torque",
                "foot fn<0",
                "point fn<0",
                "friction",
                "errors",
                "med v_to",
                "med |pitch rate|",
            ],
            rows,
            title=f"Table 2: {n_runs} perturbed take-offs per controller (seed {args.seed}); "
            f"success = v_to within {100 * SPEED_TOL:.0f} % of 2.5 m/s and no violated "
            f"limit; 2nd = |pitch rate| <= {PITCH_RATE_TOL} rad/s and no violated limit",
        )
    )
    unreachable = [r for r in records if r["controller"] == labels[0] and not r["reachable"]]
    print(
        f"\n{len(unreachable)} of {n_runs} cases are out of physical reach along the commanded "
        "direction: the least friction ratio a point-mass push over the whole leg stroke needs "
        "exceeds the ground's mu (raven_wbc.robots.raven.push_bound):"
    )
    for r in unreachable:
        print(
            f"  case {r['index']}: needs {r['needed_friction_ratio']:.2f} > mu "
            f"{r['friction']:.2f} (thrust {'on' if r['thrust'] else 'off'})"
        )
    for label in labels:
        a = per[label]
        print(
            f"{label}: {a['successes']} / {a['runs']} succeed overall, "
            f"{a['successes_reachable']} / {a['reachable_runs']} of the reachable cases"
        )
    print()
    rows = []
    for label in labels:
        a = per[label]
        for flag in ("by_reachable", "by_thrust", "by_torque_tightened"):
            for value, sub in a[flag].items():
                rows.append(
                    [
                        label,
                        f"{flag[3:]}={value}",
                        sub["runs"],
                        sub["successes"],
                        sub["successes_secondary"],
                        sub["violating_runs"],
                    ]
                )
    print(
        common.format_table(
            ["controller", "subset", "runs", "success", "success 2nd", "violating"],
            rows,
            title="Breakdown",
        )
    )
    payload = {
        "scenario": args.scenario,
        "runs_per_controller": n_runs,
        "seed": args.seed,
        "quick": args.quick,
        "workers": args.workers,
        "friction_known_to_controller": not args.friction_unknown,
        "criteria": {
            "success": f"took off, |v_to - 2.5| <= {SPEED_TOL} * 2.5 m/s, no violated limit",
            "success_secondary": f"took off, |pitch rate| <= {PITCH_RATE_TOL} rad/s, no "
            "violated limit",
            "violated_limit": "commanded torque outside the simulator's (possibly tightened) "
            "envelope, commanded normal force < 0 (per foot, or at any contact point), "
            "commanded friction ratio > mu, or the controller raised an error",
            "commanded_forces": "the controllers' StepDiagnostics: HQP (verify=True) its "
            "planned contact forces f; null-space the forces its torques produce under the "
            "contact (its diagnostic constrained forward dynamics on the nominal model)",
        },
        "perturbations": {
            "mass_scale": "U(0.8, 1.2) on the body mass (simulated robot only)",
            "com_offset": "U(-0.01, 0.01) m on the body CoM x and z (simulated robot only)",
            "friction": "U(0.3, 1.0)",
            "thrust": "90 % throttle or 0, 50/50 (known to the controller)",
            "torque_tightened": "simulator envelope x 0.7, 50/50 (unknown to the controller)",
            "noise": "Gaussian on q, v seen by the controller: std U(0, 1e-3), U(0, 1e-2)",
        },
        "controllers": per,
        "records": records,
    }
    path = common.write_result("robustness", payload)
    print(f"\nwrote {path}")
    return payload


if __name__ == "__main__":
    main()
