"""The jump onto a box (``obstacle_jump``): the feet pass over the 26 cm box's edge and land
on its top, within the torque envelope and the joint limits; coming to rest upright is a known
limit (strict xfail, as for the other hops)."""

from __future__ import annotations

import pytest
from hop_runs import landing_touchdowns, start_feet_x

from raven_wbc.experiments.run import run

PAPER_BOX_M = 0.26


@pytest.fixture(scope="module")
def obstacle_jump():
    return run("obstacle_jump", verify=True)


def test_the_scenario_has_the_papers_box_ahead_of_the_feet(obstacle_jump):
    (box,) = obstacle_jump.scenario.terrain.pieces
    assert box.kind == "box" and box.height == pytest.approx(PAPER_BOX_M)
    assert max(start_feet_x(obstacle_jump)) < box.x_range[0]  # the feet start before it


def test_the_jump_lands_on_the_box_top_within_its_limits(obstacle_jump):
    summary = obstacle_jump.summary
    off, landing = summary.metrics.takeoff, summary.metrics.landing
    (box,) = obstacle_jump.scenario.terrain.pieces
    assert off.took_off and off.torque_limit_excess_Nm == 0.0
    assert landing.landed and landing.torque_limit_excess_Nm < 1e-9
    assert landing.joint_limit_excess_deg < 1e-9
    assert summary.feet_final_surface == {"leg": "box"}
    assert landing.apex_height_m > PAPER_BOX_M + 0.05  # the CoM's rise above its start
    # Every foot touchdown after the take-off is on the box top; the first one (the landing)
    # at its height, to one step's travel (later ones of a sliding toe that chatters on and
    # off sink further: tests/experiments/test_feet_above_ground.py).
    landings = landing_touchdowns(obstacle_jump)
    assert landings
    assert all(box.x_range[0] <= point[0] <= box.x_range[1] for _, point in landings)
    heights = [float(point[2]) for _, point in landings]
    assert heights[0] == pytest.approx(PAPER_BOX_M, abs=2e-3)
    assert min(heights) > PAPER_BOX_M - 0.01


@pytest.mark.xfail(
    strict=True,
    reason="as the other hops: on one foot (3 degrees of freedom, 2 motors) the landing holds "
    "the pitch and the CoM height and the forward motion carries the body over the toe tip",
)
def test_the_jump_comes_to_rest_upright_within_one_second(obstacle_jump):
    landing = obstacle_jump.summary.metrics.landing
    assert landing.at_rest and landing.time_to_rest_s < 1.0 and not obstacle_jump.summary.fell
