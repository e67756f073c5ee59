"""Robustness of the take-off to model errors, friction, thrust, weaker motors and noise
(issue 6, table 2): a thin wrapper over the ``robustness`` sweep (``sweeps/robustness.toml``).

The sweep draws each case from ``numpy.random.default_rng([seed, index])`` -- the body's mass
x U(0.8, 1.2) and CoM offset U(-1, 1) cm in x and z (simulated robot only), ground friction
U(0.3, 1.0) (told to the controller; ``--friction-unknown``: it assumes the nominal value),
thrust on (90 %) or off 50/50 (known), motors 30 % weaker 50/50 (unknown), sensor noise std
U(0, 1e-3) and U(0, 1e-2) on the q and v the controller sees -- and runs once per controller
(paired: every controller flies the same cases). This script reads the sweep's rows and
applies the success rule.

Success: took off within 5 % of the commanded speed and no violated limit (commanded torque
inside the simulator's envelope, commanded normal force >= 0 for each foot and at each contact
point, commanded friction ratio <= mu, no controller failure). Secondary success: took off
with |pitch rate| <= 0.1 rad/s and no violated limit. The commanded figures are the
controllers' own diagnostics (the HQP's planned forces with ``[solver] verify = true``; the
forces the cascade's torques produce), aggregated by RecordingController.

    python benchmarks/robustness.py [--runs N | --quick] [--workers 2] [--seed 0]
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
from typing import Any

import numpy as np
import pinocchio as pin

try:
    from benchmarks import common
except ImportError:  # run as a script: benchmarks/ is on sys.path
    import common  # type: ignore[no-redef]

from raven_wbc.config import read_toml
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.experiments.sweep import SweepDefinition, run_sweep
from raven_wbc.resources import resolve
from raven_wbc.robots.raven.forces import thrust_force
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.robots.raven.params import RavenParams
from raven_wbc.robots.raven.push_bound import push_friction_bound

CONTROLLERS = {"hqp_proxqp": "hqp", "hqp_reserve_07": "hqp", "nullspace": "nullspace"}
"""Benchmark label: the controller definition its sweep runs."""
OVERRIDES = {"hqp_reserve_07": {"controller.limits.torque_scale": 0.7}}
"""Benchmark label: controller settings changed from its definition. ``hqp_reserve_07``: the
HQP planning within 70 % of the rated envelope -- exactly the weakened motors of half the
cases, so what it gains over ``hqp_proxqp`` there is the study's design, not robustness; run
to show how much of the failures the unknown weakness explains."""
SPEED_TOL = 0.05
PITCH_RATE_TOL = 0.1
TOL = 1e-6
THROTTLE_ON = 0.9


def sweep_definition(
    controller: str, runs: int, seed: int, friction_known: bool, label: str | None = None
) -> Any:
    """The robustness sweep for one controller (its rows are this benchmark's cases)."""
    table = read_toml(resolve("sweeps", "robustness"))
    table["name"] = f"robustness_{label or controller}"
    table["controller"] = controller
    table["design"] = {**table["design"], "runs": runs, "seed": seed}
    parameters = [dict(p) for p in table["parameter"]]
    if not friction_known:  # the ground's friction only: the controller keeps the nominal
        for p in parameters:
            if p["path"] == "truth.friction":
                p.pop("also", None)
    if controller.startswith("hqp"):  # last: the draws of the cases above are unchanged
        parameters.append({"path": "controller.solver.verify", "values": [True]})
    for path, value in OVERRIDES.get(label or "", {}).items():
        parameters.append({"path": path, "values": [value]})
    table["parameter"] = parameters
    return SweepDefinition.from_dict(table, source=str(resolve("sweeps", "robustness")))


CASE_COLUMNS = {
    "mass_scale": "param:truth.body.mass",
    "com_dx_m": "param:truth.body.com_from_hip[0]",
    "com_dz_m": "param:truth.body.com_from_hip[2]",
    "friction": "param:truth.friction",
    "throttle": "param:scenario.thrust.throttle",
    "torque_scale": "param:truth.torque_scale",
    "noise_q": "param:truth.sensor_noise_q",
    "noise_v": "param:truth.sensor_noise_v",
}


def record(label: str, row: dict[str, Any], target: float) -> dict[str, Any]:
    """One sweep row as this benchmark's record: the case, the outcome, the success rule."""
    case: dict[str, Any] = {k: row[c] for k, c in CASE_COLUMNS.items()}
    case.update(
        index=row["index"],
        thrust=case["throttle"] > 0,
        torque_tightened=case["torque_scale"] < 1.0,
    )
    rec: dict[str, Any] = {
        "controller": label,
        **case,
        "error": row["error"] or None,
        "wall_s": row["wall_s"],
    }
    rec.update(reachability(case))
    if row["status"] != "ok":
        rec.update(
            took_off=False, success=False, success_secondary=False, violations=[], violated=True
        )
        return rec
    mu = row["friction_coefficient"]
    violations = []
    if row["metrics.torque_limit_excess_Nm"] > TOL:
        violations.append("torque")
    min_fn = row.get("controller_diagnostics.commanded_min_normal_force_N")
    if min_fn is not None and min_fn < -TOL:
        violations.append("normal_force")
    min_point = row.get("controller_diagnostics.commanded_min_point_normal_force_N")
    if min_point is not None and min_point < -TOL:
        violations.append("point_normal_force")
    ratio = row.get("controller_diagnostics.commanded_max_friction_ratio")
    if ratio is not None and ratio > mu + TOL:
        violations.append("friction")
    took_off = bool(row["metrics.took_off"])
    speed = row.get("metrics.takeoff_speed_mps")
    pitch_rate = row.get("metrics.takeoff_pitch_rate_radps")
    speed_ok = took_off and abs(speed - target) <= SPEED_TOL * target
    pitch_ok = took_off and abs(pitch_rate) <= PITCH_RATE_TOL
    rec.update(
        took_off=took_off,
        takeoff_speed_mps=speed,
        takeoff_direction_deg=row.get("metrics.takeoff_direction_deg"),
        speed_error_rel=None if speed is None else (speed - target) / target,
        pitch_rate_radps=pitch_rate,
        pitch_deg=row.get("metrics.takeoff_pitch_deg"),
        torque_excess_Nm=row["metrics.torque_limit_excess_Nm"],
        commanded_torque_excess_Nm=row.get("controller_diagnostics.commanded_torque_excess_Nm"),
        commanded_min_normal_force_N=min_fn,
        commanded_min_point_normal_force_N=min_point,
        commanded_max_friction_ratio=ratio,
        friction_coefficient=mu,
        realized_max_friction_ratio=row["metrics.max_friction_ratio"],
        slip_events=row["slip_events"],
        relaxed_ticks=row.get("controller_diagnostics.relaxed_ticks"),
        first_relaxed_t_s=row.get("controller_diagnostics.first_relaxed_t_s"),
        takeoff_time_s=row.get("metrics.takeoff_time_s"),
        violations=violations,
        violated=bool(violations),
        success=bool(speed_ok and not violations),
        success_secondary=bool(pitch_ok and not violations),
    )
    return rec


def reachability(case: dict[str, Any]) -> dict[str, Any]:
    """Whether the commanded speed along the commanded direction is within physical reach.

    The point-mass bound of :func:`raven_wbc.robots.raven.push_bound.push_friction_bound` on
    the simulated robot (its mass and CoM) with this case's thrust: if the least friction ratio
    a push needs exceeds the case's mu, no controller can succeed.
    """
    scenario = Scenario.load("jumping_takeoff")
    nominal = RavenParams()
    x, y, z = nominal.body.com_from_hip
    params = nominal.replace(
        body=dataclasses.replace(
            nominal.body,
            mass=nominal.body.mass * case["mass_scale"],
            com_from_hip=(x + case["com_dx_m"], y, z + case["com_dz_m"]),
        )
    )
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
        help=f"comma-separated of {', '.join(CONTROLLERS)} (default all)",
    )
    parser.add_argument(
        "--friction-unknown",
        action="store_true",
        help="the controller assumes the nominal friction, not the ground's",
    )
    args = parser.parse_args(argv)
    n_runs = 10 if args.quick else args.runs
    labels = [x.strip() for x in args.controllers.split(",") if x.strip()]
    for label in labels:
        if label not in CONTROLLERS:
            raise SystemExit(f"unknown controller {label!r}; valid: {', '.join(CONTROLLERS)}")
    target = Scenario.load("jumping_takeoff").spec.speed
    records: list[dict[str, Any]] = []
    sweeps: dict[str, Any] = {}
    for label in labels:
        definition = sweep_definition(
            CONTROLLERS[label], n_runs, args.seed, not args.friction_unknown, label
        )
        folder = common.RESULTS_DIR / "robustness-sweeps" / label
        if folder.exists():  # a benchmark measures afresh: no rows of an earlier run
            shutil.rmtree(folder)
        result = run_sweep(definition, folder, workers=args.workers, progress=True)
        sweeps[label] = {
            "folder": str(folder),
            "wall_s": result.wall_s,
            "digest": definition.digest,
        }
        records += [record(label, row, target) for row in result.rows]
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
        "scenario": "jumping_takeoff (sweeps/robustness.toml)",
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
        "sweeps": sweeps,
        "records": records,
    }
    path = common.write_result("robustness", payload)
    print(f"\nwrote {path}")
    return payload


if __name__ == "__main__":
    main()
