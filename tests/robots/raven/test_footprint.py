"""The 3D model's footprint: each foot on its toe joint point and three front toes' tips.

With ``[robot] footprint = true`` a foot is a flat sole on the toe (four points, the toe's
stop kept) instead of the paper's sagittal two-point line. The line lets each foot roll about
it, so on both feet the body sways sideways with nothing to hold it (a strict xfail in
``test_lateral_support.py``); the footprint holds it, up to the push whose roll moment the
feet's lateral centre-of-pressure shifts can no longer carry.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pinocchio as pin
import pytest

from raven_wbc.config import read_toml
from raven_wbc.core.feet import SolePoint
from raven_wbc.exceptions import ConfigError, ModelError, StateError
from raven_wbc.experiments.run import run
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.resources import resolve
from raven_wbc.robots.raven.model import FOOTPRINT_POINTS, load_raven
from raven_wbc.robots.raven.params import RavenParams
from raven_wbc.robots.raven.plots import plot_takeoff
from raven_wbc.robots.raven.push_bound import lateral_push_bound

PUSH_START_S = 0.2


@pytest.fixture(scope="module")
def robot():
    return load_raven("3d", footprint=True)


def pushed(force_n, duration_s=0.6):
    return Scenario.from_dict(
        {
            "name": "raven_3d_footprint_pushed",
            "robot": {"name": "raven_3d", "footprint": True},
            "behaviour": "balance",
            "controller": "hqp_legged",
            "initial": {"pose": "paper", "phase": "FLAT"},
            "push": [
                {
                    "frame": "body_com",
                    "force_n": force_n,
                    "start_s": PUSH_START_S,
                    "duration_s": 0.1,
                }
            ],
            "sim": {"duration_s": duration_s, "dt": 5e-4, "control_period": 1e-3, "aero": False},
        },
        source="footprint (test)",
    )


def both_feet_stayed_flat(result):
    return all(set(result.log.phases(k)) == {"FLAT"} for k in range(2))


def test_each_foot_is_a_flat_sole_of_four_points(robot):
    leg = robot.params.leg
    for foot in robot.feet:
        assert foot.many_points and foot.stop is not None
        assert [e for e, _ in foot.points] == [SolePoint(k, 4) for k in range(4)]
        assert foot.toe_joint_frame == robot.frame_id(f"{foot.name}_toe_joint_point")
        assert foot.toe_tip_frame == robot.frame_id(f"{foot.name}_toe_tip")
        assert foot.toe_joint_element == SolePoint(0, 4)
        sole = np.array(foot.sole)
        # In the sole's plane: every tip l4 from the joint point, the side tips
        # 2 l4 sin(spread) apart.
        dist = np.linalg.norm(sole - sole[0], axis=1)
        np.testing.assert_allclose(dist[1:], leg.l4, atol=1e-12)
        spread = np.linalg.norm(sole[2] - sole[3])
        assert spread == pytest.approx(2 * leg.l4 * math.sin(leg.side_toe_angle), abs=1e-12)
    assert FOOTPRINT_POINTS[0] == "toe_joint_point" and FOOTPRINT_POINTS[1] == "toe_tip"


def test_the_inner_toes_point_to_the_centre_line_the_outer_ones_away(robot):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q0)
    leg = robot.params.leg
    ahead = leg.l4 * math.cos(leg.side_toe_angle)
    for foot in robot.feet:
        joint, tip, inner, outer = (data.oMf[fid].translation for _, fid in foot.points)
        out = 1.0 if joint[1] > 0 else -1.0  # left foot at +y
        assert out * (outer[1] - joint[1]) == pytest.approx(leg.l4 * math.sin(leg.side_toe_angle))
        assert out * (inner[1] - joint[1]) == pytest.approx(-leg.l4 * math.sin(leg.side_toe_angle))
        assert tip[1] == pytest.approx(joint[1], abs=1e-12)
        for side in (inner, outer):  # ahead of the toe joint along the foot
            assert side[0] - joint[0] == pytest.approx(ahead * (tip[0] - joint[0]) / leg.l4)


def test_side_toes_must_be_ahead_and_to_their_side():
    for angle in (0.0, -0.2, math.pi / 2, 2.0):
        with pytest.raises(ConfigError, match="side_toe_angle"):
            RavenParams().with_values({"leg.side_toe_angle": angle})


def test_a_urdf_without_the_side_toes_loads_with_the_line_feet(tmp_path, robot):
    text = robot.urdf_text  # an older URDF: the side toes' frames were not in it
    side_toes = [f"{s}_{n}_toe_tip" for s in ("left", "right") for n in ("inner", "outer")]
    kept = text
    for name in side_toes:  # each a massless link on a fixed joint
        kept = re.sub(
            rf'  <link name="{name}"/>\n  <joint name="{name}_fixed".*?</joint>\n',
            "",
            kept,
            flags=re.S,
        )
    assert all(name in text and name not in kept for name in side_toes)
    path = tmp_path / "raven_old.urdf"
    path.write_text(kept)
    assert len(load_raven("3d", urdf_path=path).feet[0].points) == 2
    with pytest.raises(ModelError, match="inner_toe_tip"):
        load_raven("3d", urdf_path=path, footprint=True)


def test_a_footprint_phase_is_checked_on_the_sole():
    table = {"name": "x", "robot": {"name": "raven_3d", "footprint": True}, "behaviour": "balance"}
    Scenario.from_dict({**table, "initial": {"phase": "POINTS_1_STOP"}}, source="test")
    with pytest.raises(ConfigError, match="PIVOT"):
        Scenario.from_dict({**table, "initial": {"phase": "PIVOT"}}, source="test")


def test_the_paper_pose_has_every_toe_tip_on_the_ground(robot):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q0)
    heights = [data.oMf[fid].translation[2] for f in robot.feet for _, fid in f.points]
    np.testing.assert_allclose(heights, 0.0, atol=1e-9)  # the toe flat: its sole on the ground


def test_the_planar_model_has_no_footprint():
    with pytest.raises(ModelError, match="only the 3D model"):
        load_raven("planar", footprint=True)
    with pytest.raises(ConfigError, match="footprint"):
        Scenario.from_dict(
            {
                "name": "x",
                "robot": {"name": "raven_planar", "footprint": True},
                "behaviour": "balance",
            },
            source="test",
        )


def test_a_footprint_on_a_step_is_refused():
    with pytest.raises(ConfigError, match="one ground height"):
        Scenario.from_dict(
            {
                "name": "x",
                "robot": {"name": "raven_3d", "footprint": True},
                "behaviour": "balance",
                "contact": {"ground_height": [0.01, 0.0]},
            },
            source="test",
        )


def test_the_lateral_bound_needs_a_footprint():
    line = load_raven("3d")
    with pytest.raises(ModelError, match="footprint"):
        lateral_push_bound(line, line.q0, np.zeros((2, 2, 3)))


def test_the_lateral_bound_checks_its_input(robot, calm):
    k = int(np.searchsorted(calm.log.t, PUSH_START_S)) - 2
    q, forces = calm.log.q[k], calm.log.foot_point_forces()[k]
    with pytest.raises(StateError, match="point_forces"):
        lateral_push_bound(robot, q, forces[:, :2])
    with pytest.raises(StateError, match="point_forces"):
        lateral_push_bound(robot, q, np.where(np.isfinite(forces), np.nan, 0.0))
    with pytest.raises(StateError, match="must push"):
        lateral_push_bound(robot, q, -forces)
    with pytest.raises(StateError, match="side"):
        lateral_push_bound(robot, q, forces, side=0)
    tilted = q.copy()
    tilted[robot.feet[0].toe_q] += 0.2  # the left toe turned: its sole off the ground
    with pytest.raises(StateError, match="not flat"):
        lateral_push_bound(robot, tilted, forces)
    with pytest.raises(StateError, match="q"):
        lateral_push_bound(robot, q[:-1], forces)
    with pytest.raises(StateError, match="side"):
        lateral_push_bound(robot, q, forces, side=True)  # type: ignore[arg-type]
    with pytest.raises(StateError, match="point_forces"):
        lateral_push_bound(robot, q, "abc")  # type: ignore[arg-type]
    lifted = q.copy()
    lifted[2] += 0.5  # both soles flat, 0.5 m up: the same bound would be a wrong answer
    with pytest.raises(StateError, match="not flat on the ground at 0.0 m"):
        lateral_push_bound(robot, lifted, forces)
    with pytest.raises(StateError, match="1 mm above"):  # a frame in the sole: F h with h 0
        lateral_push_bound(robot, q, forces, frame="left_toe_tip")


def test_the_lateral_bound_is_the_same_both_ways_on_the_symmetric_robot(robot, calm):
    k = int(np.searchsorted(calm.log.t, PUSH_START_S)) - 2
    q, forces = calm.log.q[k], calm.log.foot_point_forces()[k]
    left, right = (lateral_push_bound(robot, q, forces, side=s) for s in (1, -1))
    assert left.fixed_loads == pytest.approx(right.fixed_loads, rel=1e-6)
    assert left.hull == pytest.approx(right.hull, rel=1e-6)


def test_a_footprint_option_must_be_a_boolean():
    with pytest.raises(ConfigError, match="footprint must be true or false"):
        Scenario.from_dict(
            {"name": "x", "robot": {"name": "raven_3d", "footprint": 1}, "behaviour": "balance"},
            source="test",
        )


def bound_at_rest(robot, result):
    """:func:`lateral_push_bound` at the step before the push (the robot at rest)."""
    k = int(np.searchsorted(result.log.t, PUSH_START_S)) - 2
    return lateral_push_bound(robot, result.log.q[k], result.log.foot_point_forces()[k])


@pytest.fixture(scope="module")
def calm(robot):
    return run(pushed([0.0, 0.0, 0.0], duration_s=0.25))


def test_the_feet_carry_a_sideways_push_up_to_their_roll_capacity(robot, calm):
    bounds = bound_at_rest(robot, calm)
    bound = bounds.fixed_loads
    assert 1.0 < bound < 2.5  # N: measured 1.54 (6 cm wide soles, the push 9 cm up)
    assert bounds.hull > 2 * bound  # the load moved between the feet would carry more
    below = run(pushed([0.0, 0.97 * bound, 0.0]))
    assert both_feet_stayed_flat(below) and not below.summary.fell
    assert below.summary.metrics.final_com_error_m < 1e-4
    above = run(pushed([0.0, 1.03 * bound, 0.0]))
    assert not both_feet_stayed_flat(above)  # the soles tip over their outer edges
    lifts = [e for e in above.log.events_of("liftoff") if e.time_s < PUSH_START_S + 0.1]
    assert lifts and min(e.time_s for e in lifts) >= PUSH_START_S - 5e-4  # at the push


def test_a_sideways_push_the_line_feet_fall_to_is_rejected(robot):
    # test_lateral_support: 0.1 N for 0.1 s tips the paper's line feet over; ten times it is
    # carried here without a point lifting or sliding.
    result = run(pushed([0.0, 1.0, 0.0], duration_s=1.2))
    assert both_feet_stayed_flat(result) and not result.log.events_of("slip")
    assert result.summary.metrics.final_com_error_m < 1e-4


def test_the_3d_takeoff_on_the_footprint_matches_the_line_feet(tmp_path):
    table = read_toml(resolve("sim", "jumping_takeoff_3d"))
    line = run(Scenario.from_dict(table, source="line feet (test)")).summary.metrics
    table["robot"] = {"name": "raven_3d", "footprint": True}
    result = run(Scenario.from_dict(table, source="footprint (test)"))
    m = result.summary.metrics
    assert m.took_off and m.takeoff_speed_mps == pytest.approx(line.takeoff_speed_mps, rel=5e-3)
    assert m.torque_limit_excess_Nm == 0.0 and m.joint_limit_excess_deg == 0.0
    assert m.max_friction_ratio <= robot_mu() + 1e-9 and m.min_normal_force_N >= 0.0
    for k in range(2):  # flat, then the toe on its tip as the heel lifts, then flight
        phases = result.log.phases(k)
        assert phases[0] == "FLAT" and phases[-1].startswith("FLIGHT")
        assert "POINTS_1" in phases  # the middle toe is the longest: its tip is the last
    # The take-off figure reads the footprint's force layout (13 slots per foot, not 7).
    assert plot_takeoff(result, tmp_path / "takeoff.png").stat().st_size > 0


def robot_mu() -> float:
    return load_raven("3d").friction_coefficient
