"""Every shipped scenario, with its own controller and the cascades, stays physical: no joint
beyond its limits, no point of RAVEN's body under the ground (the simulator's joint stops and
body contacts), at any step and at the end."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from raven_wbc.core.terrain import FLAT_GROUND
from raven_wbc.exceptions import TerrainCollisionError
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
NO_CASCADE = {"footprint_3d_lateral_push", "stand_push_3d"}
"""3D stances: the 3D cascade is the take-off's (its tasks follow the take-off direction)."""
CASES = [(name, None) for name in RAVEN] + [
    (name, cascade)
    for name in RAVEN
    if name not in NO_CASCADE
    for cascade in (("nullspace_3d",) if "3d" in name else ("nullspace", "nullspace_printed"))
]


def joint_limit_excess(robot, q):
    """Largest excess (rad) of any one-dof joint over its limits, every logged step."""
    model = robot.model
    idx = [s.q for s in robot.joint_stops] + [f.stop.q for f in robot.feet if f.stop]
    lo, hi = model.lowerPositionLimit[idx], model.upperPositionLimit[idx]
    return float(np.max(np.maximum(q[:, idx] - hi, lo - q[:, idx]), initial=0.0))


def lowest(robot, q, frames, terrain=FLAT_GROUND):
    """Lowest height (m) of ``frames`` above the terrain's surface under each."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    positions = [data.oMf[robot.frame_id(f)].translation for f in frames]
    return min(float(p[2]) - terrain.height_at(p[0], p[1]) for p in positions)


def test_the_shipped_scenarios_are_all_covered():
    assert "jumping_takeoff" in RAVEN and "passive_drop" in RAVEN and len(LEGGED) == 4


TERRAIN_COLLISIONS = {
    ("hop_gap", "nullspace"): "leg tip: moved from over 'gap' into the side of 'ground'",
    ("obstacle_jump", "nullspace"): "leg tip: moved from over 'ground' into the side of 'box'",
}
"""Runs that end in an error because a point met a terrain piece's wall (the contact model
has none): the cascade, which plans no landing, stretches its leg down into the gap and its
toe tip meets the gap's far wall; on the obstacle jump its toe meets the box's near face."""


@pytest.mark.parametrize(("scenario", "controller"), CASES, ids=lambda x: str(x))
def test_raven_scenario_stays_physical(scenario, controller):
    wall = TERRAIN_COLLISIONS.get((scenario, controller))
    if wall is not None:
        with pytest.raises(TerrainCollisionError, match=wall):
            run_scenario(scenario, controller, verify=True)
        return
    run = run_scenario(scenario, controller, verify=True)
    robot, log = run.robot, run.log
    assert joint_limit_excess(robot, log.q) < 1e-9
    terrain = run.scenario.terrain
    heights = [lowest(robot, q, BODY_POINTS, terrain) for q in log.q[::4]]
    assert min(heights) > -IMPACT_PENETRATION
    if np.linalg.norm(log.com_velocity[-1]) < AT_REST:  # resting contacts drift little
        assert lowest(robot, log.q[-1], BODY_POINTS, terrain) > -RESTING


@pytest.mark.parametrize("scenario", LEGGED)
def test_legged_scenario_keeps_its_joints_within_limits(scenario):
    run = run_scenario(scenario, verify=True)
    assert joint_limit_excess(run.robot, run.log.q) < 1e-9
    base = [lowest(run.robot, q, (run.robot.base_frame,)) for q in run.log.q[::10]]
    assert min(base) > 0.0
