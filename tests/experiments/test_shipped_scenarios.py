"""Every shipped scenario, with its own controller and the cascades, stays physical: no joint
beyond its limits, no point of RAVEN's body under the ground (the simulator's joint stops and
body contacts), at any step and at the end."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from raven_wbc.experiments.run import run as run_scenario
from raven_wbc.resources import shipped_names
from raven_wbc.robots.raven.model import BODY_CONTACTS

BODY_POINTS = (*BODY_CONTACTS, "base", "body_com", "thrust_point", "wing_force_point")
IMPACT_PENETRATION = 2e-3  # m: a point crossing the ground moves at most a step before it
RESTING = 1e-4  # m: a resting contact's drift (Baumgarte-corrected)
AT_REST = 0.05  # m/s: a run ending with its CoM slower than this ends at rest (a run still
# tumbling at its end, like the cascade's height jump, may have a sliding contact's drift
# of a few 0.1 mm at a point that just lifted off: the impact bound above covers it)

RAVEN = [n for n in shipped_names("sim") if not n.startswith(("solo12", "talos"))]
LEGGED = [n for n in shipped_names("sim") if n.startswith(("solo12", "talos"))]
CASES = [(name, None) for name in RAVEN] + [
    (name, cascade)
    for name in RAVEN
    for cascade in (("nullspace_3d",) if "3d" in name else ("nullspace", "nullspace_printed"))
]


def joint_limit_excess(robot, q):
    """Largest excess (rad) of any one-dof joint over its limits, every logged step."""
    model = robot.model
    idx = [s.q for s in robot.joint_stops] + [f.stop.q for f in robot.feet if f.stop]
    lo, hi = model.lowerPositionLimit[idx], model.upperPositionLimit[idx]
    return float(np.max(np.maximum(q[:, idx] - hi, lo - q[:, idx]), initial=0.0))


def lowest(robot, q, frames):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return min(float(data.oMf[robot.frame_id(f)].translation[2]) for f in frames)


def test_the_shipped_scenarios_are_all_covered():
    assert "jumping_takeoff" in RAVEN and "passive_drop" in RAVEN and len(LEGGED) == 4


@pytest.mark.parametrize(("scenario", "controller"), CASES, ids=lambda x: str(x))
def test_raven_scenario_stays_physical(scenario, controller):
    run = run_scenario(scenario, controller, verify=True)
    robot, log = run.robot, run.log
    assert joint_limit_excess(robot, log.q) < 1e-9
    heights = [lowest(robot, q, BODY_POINTS) for q in log.q[::4]]
    assert min(heights) > -IMPACT_PENETRATION
    if np.linalg.norm(log.com_velocity[-1]) < AT_REST:  # resting contacts drift little
        assert lowest(robot, log.q[-1], BODY_POINTS) > -RESTING


@pytest.mark.parametrize("scenario", LEGGED)
def test_legged_scenario_keeps_its_joints_within_limits(scenario):
    run = run_scenario(scenario, verify=True)
    assert joint_limit_excess(run.robot, run.log.q) < 1e-9
    base = [lowest(run.robot, q, (run.robot.base_frame,)) for q in run.log.q[::10]]
    assert min(base) > 0.0
