"""The legs' drag in flight: the stretched-back posture against the crouch and others.

Two measurements on the planar model, both with the legs' aerodynamic drag of
``raven_wbc.robots.raven.forces`` (each segment a 1 cm cylinder in cross flow, C_d 1.2):

* **steady**: the legs' drag with the body flying at the commanded take-off velocity
  (2.5 m/s along 30 deg, pitch 10 deg, joints still) for the flight postures: the crouch
  held (``flight_posture = "hold"``), the default stretch-back (hip 160, ankle 120 deg), the
  legs trailing along the flow (hip 170, ankle 0) and hanging (hip 260, ankle 20); beside the
  wing's drag (its force's component against the airflow) for scale;
* **in flight**: the ``jumping_takeoff`` run with each of the two shipped flight postures,
  the legs' drag logged from 20 ms after the take-off to the run's end (the legs still
  folding: their own swing meets the air too).

Outcomes, not timings (deterministic runs).

    python benchmarks/leg_drag.py
"""

from __future__ import annotations

import argparse
import math
from typing import Any

try:
    from benchmarks import common
except ImportError:  # run as a script: benchmarks/ is on sys.path
    import common  # type: ignore[no-redef]

import numpy as np
import pinocchio as pin

from raven_wbc.config import read_toml
from raven_wbc.experiments.run import run as run_scenario
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.resources import resolve
from raven_wbc.robots.raven.forces import force_parts
from raven_wbc.robots.raven.model import load_raven

POSTURES = {
    "crouch (hold)": (135.0, 145.0),
    "stretch-back (default)": (160.0, 120.0),
    "trailing": (170.0, 0.0),
    "hanging": (260.0, 20.0),
}
"""Flight postures: (hip, ankle) in deg, the toe at its spring's rest."""
SPEED, ANGLE_DEG, PITCH_DEG = 2.5, 30.0, 10.0


def steady_drag(hip_deg: float, ankle_deg: float) -> dict[str, float]:
    """The legs' and the wing's drag (N) at the flight velocity, joints still."""
    robot = load_raven("planar")
    data = robot.model.createData()
    q = robot.configuration(
        0.0, 1.0, math.radians(PITCH_DEG), math.radians(hip_deg), math.radians(ankle_deg), 0.0
    )
    flow = np.array([math.cos(math.radians(ANGLE_DEG)), 0.0, math.sin(math.radians(ANGLE_DEG))])
    v = np.zeros(robot.nv)
    v[0], v[1] = SPEED * flow[0], SPEED * flow[2]
    pin.computeAllTerms(robot.model, data, q, v)
    pin.updateFramePlacements(robot.model, data)
    parts = force_parts(robot, data, q, 0.0)
    return {
        "legs_drag_N": float(-parts.legs_world @ flow),
        "legs_force_N": float(np.linalg.norm(parts.legs_world)),
        "wing_drag_N": float(-parts.wing_world @ flow),
    }


def in_flight(posture: str) -> dict[str, Any]:
    """The take-off run with a flight posture: the legs' drag logged in flight."""
    table = read_toml(resolve("sim", "jumping_takeoff"))
    table["takeoff"] = {**table["takeoff"], "flight_posture": posture}
    result = run_scenario(Scenario.from_dict(table, source=f"jumping_takeoff ({posture})"))
    log, m = result.log, result.summary.metrics
    after = log.t > (m.takeoff_time_s or math.inf) + 0.02
    legs = log.point_force("legs")[after]
    velocity = log.com_velocity[after]
    speed = np.linalg.norm(velocity, axis=1)
    along = -np.einsum("ij,ij->i", legs, velocity) / np.maximum(speed, 1e-9)
    return {
        "takeoff_speed_mps": m.takeoff_speed_mps,
        "samples": int(after.sum()),
        "legs_drag_mean_N": float(along.mean()) if along.size else None,
        "legs_force_max_N": float(np.linalg.norm(legs, axis=1).max(initial=0.0)),
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.parse_args(argv)
    steady = {name: steady_drag(*angles) for name, angles in POSTURES.items()}
    crouch = steady["crouch (hold)"]["legs_drag_N"]
    print(
        common.format_table(
            ["posture", "hip deg", "ankle deg", "legs drag mN", "x crouch", "wing drag mN"],
            [
                [
                    name,
                    POSTURES[name][0],
                    POSTURES[name][1],
                    1e3 * s["legs_drag_N"],
                    s["legs_drag_N"] / crouch,
                    1e3 * s["wing_drag_N"],
                ]
                for name, s in steady.items()
            ],
            title=f"steady: {SPEED} m/s along {ANGLE_DEG:.0f} deg, pitch {PITCH_DEG:.0f} deg",
        )
    )
    flights = {p: in_flight(p) for p in ("stretch_back", "hold")}
    print(
        common.format_table(
            ["flight posture", "take-off m/s", "legs drag mean mN", "legs |F| max mN"],
            [
                [
                    p,
                    f["takeoff_speed_mps"],
                    None if f["legs_drag_mean_N"] is None else 1e3 * f["legs_drag_mean_N"],
                    1e3 * f["legs_force_max_N"],
                ]
                for p, f in flights.items()
            ],
            title="jumping_takeoff, from 20 ms after the take-off to the run's end",
        )
    )
    payload = {
        "flight_velocity": {"speed_mps": SPEED, "angle_deg": ANGLE_DEG, "pitch_deg": PITCH_DEG},
        "steady": {
            name: {"hip_deg": POSTURES[name][0], "ankle_deg": POSTURES[name][1], **s}
            for name, s in steady.items()
        },
        "in_flight": flights,
    }
    print(f"wrote {common.write_result('leg_drag', payload)}")
    return payload


if __name__ == "__main__":
    main()
