"""The forward hop over a gap (``hop_gap``): the feet clear the 11.5 cm gap and land beyond
it, within the torque envelope and the joint limits; coming to rest is a known limit (strict
xfail, as for the height jump)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hop_runs import landing_touchdowns, start_feet_x

from raven_wbc.experiments.run import run
from raven_wbc.robots.raven.model import BODY_CONTACTS

PAPER_GAP_M = 0.115


@pytest.fixture(scope="module")
def hop_gap():
    return run("hop_gap", verify=True)


def test_the_scenario_has_the_papers_gap_ahead_of_the_feet(hop_gap):
    (gap,) = hop_gap.scenario.terrain.pieces
    assert gap.kind == "gap" and gap.x_range[1] - gap.x_range[0] == pytest.approx(PAPER_GAP_M)
    assert max(start_feet_x(hop_gap)) < gap.x_range[0]  # the feet start before the gap


def test_the_hop_clears_the_gap_and_lands_within_its_limits(hop_gap):
    summary = hop_gap.summary
    off, landing = summary.metrics.takeoff, summary.metrics.landing
    (gap,) = hop_gap.scenario.terrain.pieces
    assert off.took_off and off.torque_limit_excess_Nm == 0.0
    assert landing.landed and landing.torque_limit_excess_Nm < 1e-9
    assert landing.joint_limit_excess_deg < 1e-9
    assert summary.gaps_cleared == {"gap": True}
    assert summary.feet_final_surface == {"leg": "ground"}
    # Every touchdown after the take-off is on the far side: each touching point lands past
    # the gap's far edge (the toe joint may still be over the gap when the tip lands).
    landings = landing_touchdowns(hop_gap)
    assert landings
    assert all(point[0] > gap.x_range[1] for _, point in landings)
    assert landing.hop_distance_m > PAPER_GAP_M
    # Nothing of the body went into the gap (its floor is 0.3 m down).
    robot, log = hop_gap.robot, hop_gap.log
    data = robot.model.createData()
    body = [robot.frame_id(n) for n in BODY_CONTACTS]
    lowest = np.inf
    for q in log.q[::10]:
        pin.framesForwardKinematics(robot.model, data, q)
        lowest = min(lowest, min(data.oMf[fid].translation[2] for fid in body))
    assert lowest > -2e-3


@pytest.mark.xfail(
    strict=True,
    reason="as the height jump: on one foot (3 degrees of freedom, 2 motors) the landing holds "
    "the pitch and the CoM height and the forward motion carries the body over the toe tip",
)
def test_the_hop_comes_to_rest_within_one_second(hop_gap):
    landing = hop_gap.summary.metrics.landing
    assert landing.at_rest and landing.time_to_rest_s < 1.0 and not hop_gap.summary.fell


def test_the_gaits_figure_draws_the_run_and_its_gap(hop_gap, tmp_path):
    import matplotlib.image

    from raven_wbc.exceptions import ModelError
    from raven_wbc.robots.raven.plots import plot_gaits

    path = plot_gaits([hop_gap], tmp_path / "gaits.png")
    image = matplotlib.image.imread(path)
    assert image.shape[0] > 400 and image.shape[1] > 1500  # three panels side by side
    # The gap is drawn dark grey (0.15) in the trajectory panel, the leftmost third.
    left = image[:, : image.shape[1] // 3, :3]
    dark = np.all(np.abs(left - 0.15 * 0.6 - 0.4) < 0.06, axis=2)  # 0.15 at alpha 0.6 on white
    assert dark.sum() > 200
    with pytest.raises(ModelError, match="at least one run"):
        plot_gaits([], tmp_path / "none.png")
