"""RAVEN standing on its passive toes: the largest push each balance keeps the foot flat under.

Each run is ``sim/stand_push.toml`` (planar RAVEN on its flat foot, the rest 80 % along the
foot at 5 deg of pitch) with its pushes replaced by one 0.1 s horizontal push at the body's
CoM, forward or backward, of F = 0.1 ... 3 N. Three balances on the same scenario: the stance
LQR through the HQP (``hqp_stance``, ``balance = "lqr"``), the rest's joint angles held by the
HQP's posture PD (``balance = "hold"``) and the paper's cascade holding pitch, CoM x and z
(``nullspace``). Kept flat: the foot stayed flat (both toe points on the ground at every
step), no body contact, and at the end the CoM within 1 mm of the rest. For each balance
and direction the table gives the largest push kept flat among those tried (bisection
between the largest success and the smallest failure, 6 steps), beside the capture bound
of a point mass whose centre of pressure can reach the toe tip (forward) or the toe joint
point (backward): v = d sqrt(g / h), d the CoM's horizontal distance to that point at rest,
h its height, as a push impulse m v. The run without a push is reported too (a balance that
does not keep the unpushed stance flat and at rest keeps no push). Outcomes, not timings
(deterministic runs).

    python benchmarks/stand_push.py [--quick]
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from typing import Any

try:
    from benchmarks import common
except ImportError:  # run as a script: benchmarks/ is on sys.path
    import common  # type: ignore[no-redef]

import pinocchio as pin

from raven_wbc.config import read_toml
from raven_wbc.core.values import GRAVITY
from raven_wbc.experiments.run import run as run_scenario
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.resources import resolve
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.robots.raven.stance_lqr import rest_stance
from raven_wbc.robots.raven.stand import StandSpec
from raven_wbc.sim.simulator import ExternalPush

BALANCES = {"lqr": ("lqr", None), "hold": ("hold", None), "nullspace": ("lqr", "nullspace")}
"""Label: (the ``[stand] balance``, the controller; None: the scenario's ``hqp_stance``)."""
DURATION_S = 0.1
START_S = 0.5
RUN_S = 2.5
BRACKET = (0.1, 3.0)
STEPS = 6


def scenario(balance: str) -> Scenario:
    """``stand_push`` with ``balance``, no pushes, 2.5 s."""
    table = read_toml(resolve("sim", "stand_push"))
    table["stand"] = {**table["stand"], "balance": balance}
    table["push"] = []
    table["sim"] = {**table["sim"], "duration_s": RUN_S}
    return Scenario.from_dict(table, source="stand_push (benchmark)")


def run_case(base: Scenario, controller: str | None, force: float) -> dict[str, Any]:
    """One push of ``force`` N (signed: + forward) and its outcome."""
    push = ExternalPush("body_com", (force, 0.0, 0.0), START_S, DURATION_S)
    run = run_scenario(replace(base, pushes=(push,)), controller=controller)
    m = run.summary.metrics
    return {
        "force_N": force,
        "impulse_Ns": force * DURATION_S,
        "foot_stayed_flat": m.foot_stayed_flat,
        "body_touched": m.body_touched,
        "max_com_deviation_m": m.max_com_deviation_m,
        "final_com_error_m": m.final_com_error_m,
        "fell": run.summary.fell,
        "kept_flat": m.foot_stayed_flat and not m.body_touched and m.final_com_error_m < 1e-3,
    }


def capture_bounds() -> dict[str, float]:
    """Forward and backward capture impulses (N s) of the rest as a point mass."""
    robot = load_raven("planar")
    spec = StandSpec()
    table = read_toml(resolve("sim", "stand_push"))["stand"]
    rest = rest_stance(
        robot,
        robot.external_force_model(aero=False),
        robot.initial_configuration(),
        table.get("support_fraction", spec.support_fraction),
        math.radians(table["rest_pitch_deg"]) if "rest_pitch_deg" in table else None,
    )
    data = robot.model.createData()
    com = pin.centerOfMass(robot.model, data, rest)
    pin.framesForwardKinematics(robot.model, data, rest)
    foot = robot.feet[0]
    tip = data.oMf[foot.toe_tip_frame].translation[0]
    joint = data.oMf[foot.toe_joint_frame].translation[0]
    omega = math.sqrt(GRAVITY / com[2])
    mass = robot.total_mass
    return {
        "forward_Ns": mass * omega * (tip - com[0]),
        "backward_Ns": mass * omega * (com[0] - joint),
        "com_height_m": float(com[2]),
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="3 bisection steps")
    args = parser.parse_args(argv)
    steps = 3 if args.quick else STEPS
    bounds = capture_bounds()
    progress = common.Progress(len(BALANCES) * 2, "stand_push")
    results: dict[str, Any] = {}
    unpushed: dict[str, Any] = {}
    for label, (balance, controller) in BALANCES.items():
        base = scenario(balance)
        unpushed[label] = run_case(base, controller, 0.0)
        for direction, sign in (("forward", 1.0), ("backward", -1.0)):
            results[f"{label}/{direction}"] = common.bisect_largest(
                lambda f, b=base, c=controller, s=sign: run_case(b, c, s * f), BRACKET, steps
            )
            progress.update(1, f"{label} {direction}")
    progress.close()
    rows = []
    for key, r in results.items():
        label, direction = key.split("/")
        kept = r["largest_kept_N"]
        rows.append(
            [
                label,
                direction,
                unpushed[label]["kept_flat"],
                kept,
                r["smallest_lost_N"],
                None if kept is None else kept * DURATION_S,
                bounds[f"{direction}_Ns"],
            ]
        )
    print(
        common.format_table(
            [
                "balance",
                "push",
                "unpushed kept",
                "kept flat N",
                "lost N",
                "impulse N s",
                "capture bound N s",
            ],
            rows,
            title="stand_push: largest 0.1 s push at the body CoM with the foot kept flat",
        )
    )
    payload = {
        "scenario": "stand_push",
        "capture_bounds": bounds,
        "unpushed": unpushed,
        "results": results,
    }
    print(f"wrote {common.write_result('stand_push', payload)}")
    return payload


if __name__ == "__main__":
    main()
