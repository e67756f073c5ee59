"""The feet stay on or above the ground (the surface under them): a touchdown crosses it by
at most one step's travel. Known limit: a sliding toe whose acceleration-level contact
would need a pulling force (friction coupling the tangential and normal directions, as in
Painleve's paradox) is released, falls back in the next step and touches down again; each
cycle it sinks a little (the height jump's landing: 8 mm)."""

from __future__ import annotations

import pinocchio as pin
import pytest

from raven_wbc.experiments.run import run

STEP_PENETRATION = 2e-3  # m: a point moving down at up to 4 m/s crosses this in one step


def deepest_foot_point(name: str) -> float:
    """Largest depth (m) of a foot's contact point under the surface under it."""
    result = run(name)
    robot, terrain = result.robot, result.scenario.terrain
    data = robot.model.createData()
    frames = [fid for foot in robot.feet for _, fid in foot.points]
    deepest = 0.0
    for q in result.log.q:
        pin.framesForwardKinematics(robot.model, data, q)
        for fid in frames:
            p = data.oMf[fid].translation
            deepest = max(deepest, terrain.height_at(p[0], p[1]) - float(p[2]))
    return deepest


@pytest.mark.parametrize("name", ["passive_drop", "jumping_takeoff", "hop_gap"])
def test_the_feet_cross_the_ground_by_at_most_a_step(name):
    assert deepest_foot_point(name) < STEP_PENETRATION


@pytest.mark.xfail(
    strict=True,
    reason="a sliding toe that would need a pulling force is released and touches down "
    "again every step, sinking a little each time (Painleve-type chatter; a mass-weighted "
    "projection of q at each deep touchdown was tried: it fought the joint stops)",
)
@pytest.mark.parametrize("name", ["height_jump", "obstacle_jump"])
def test_a_landing_toe_that_slides_stays_on_the_ground(name):
    assert deepest_foot_point(name) < STEP_PENETRATION
