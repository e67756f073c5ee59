"""Standing on the passive toes: the stance LQR through the HQP against holding the joints."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from raven_wbc.config import read_toml
from raven_wbc.exceptions import ConfigError
from raven_wbc.experiments.run import run
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.resources import resolve
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.robots.raven.stand import StanceReference, StandSpec, sagittal_configuration


def scenario(**stand):
    table = read_toml(resolve("sim", "stand_push"))
    table["stand"] = {**table["stand"], **stand}
    return Scenario.from_dict(table, source="stand_push (test)")


@pytest.fixture(scope="module")
def lqr_run():
    return run("stand_push")


def unpushed():
    table = read_toml(resolve("sim", "stand_push"))
    table["push"] = []
    return Scenario.from_dict(table, source="stand_push (no push)")


def test_lqr_stance_rejects_both_pushes_with_the_foot_flat(lqr_run):
    m = lqr_run.summary.metrics
    assert m.foot_stayed_flat and not m.ground_left and not m.body_touched
    # The pushes moved it farther than the start's own move from the crouch to the rest.
    calm = run(unpushed()).summary.metrics
    assert m.max_com_deviation_m > calm.max_com_deviation_m + 2e-3
    assert m.largest_deviation_time_s > 0.5  # after the first push's onset
    assert m.final_com_error_m < 1e-4 and m.at_rest
    assert m.disturbed_until_s == pytest.approx(2.1, abs=1e-3)  # the second push's end
    assert m.time_to_rest_s is not None and m.time_to_rest_s < 1.0
    assert m.torque_limit_excess_Nm == 0.0 and m.joint_limit_excess_deg == 0.0
    assert max(p[0] for p in m.closed_loop_poles) < -1.0  # no slow drift left
    assert not lqr_run.summary.fell


def test_holding_the_joints_instead_leaves_the_toe_spring_swinging(lqr_run):
    # Joints held by the posture task's PD: the passive toe's spring oscillates undamped
    # (the open-loop poles are on the imaginary axis); the foot rocks and the tail touches.
    m = run(scenario(balance="hold")).summary.metrics
    assert not m.foot_stayed_flat
    assert m.body_touched
    assert m.final_com_error_m > 1e-3 > lqr_run.summary.metrics.final_com_error_m
    assert m.final_com_speed_mps > 10 * lqr_run.summary.metrics.final_com_speed_mps


@pytest.mark.parametrize(
    ("stand", "match"),
    [
        ({"balance": "wobble"}, "balance must be one of"),
        ({"support_fraction": 0.99}, "support_fraction"),
        ({"state_weights": [1.0, 2.0]}, "state_weights"),
        ({"state_weights": [0.0, 0.0, 0.0, 1.0, 1.0, 1.0]}, "angles' > 0"),
        ({"pitch_weight": -1.0}, "pitch_weight"),
        ({"input_weight": 0.0}, "input_weight"),
        ({"rest_pitch_deg": 95.0}, "rest_pitch_deg"),
        ({"kp": 3.0}, "kp"),
    ],
)
def test_bad_stand_options_are_refused_before_the_run(stand, match):
    with pytest.raises(ConfigError, match=match):
        scenario(**stand)


def test_stand_needs_the_planar_model_or_the_3d_footprints():
    table = read_toml(resolve("sim", "stand_push"))
    table["robot"] = "raven_3d"  # the paper's line feet
    with pytest.raises(ConfigError, match="footprint"):
        Scenario.from_dict(table, source="stand_push (3d)")


def test_a_2_cm_drop_lands_and_comes_to_rest_over_its_foot():
    result = run("stand_drop")
    m = result.summary.metrics
    touchdowns = result.log.events_of("touchdown")
    assert touchdowns and touchdowns[0].element == "tip"  # the toe spring at rest: tip first
    assert m.ground_left and not m.body_touched and not result.summary.fell
    assert m.at_rest and m.final_com_speed_mps < 1e-3
    # The tip touches, lifts off in the same step and lands for good 0.3 ms later: the
    # landing is that last touchdown; the joint point's (the foot rolling flat) is after it.
    tip_landings = [e.time_s for e in touchdowns if e.element == "tip"]
    assert m.disturbed_until_s == pytest.approx(tip_landings[-1])
    assert m.disturbed_until_s < next(e.time_s for e in touchdowns if e.element != "tip")
    assert m.time_to_rest_s is not None and m.time_to_rest_s < 1.0  # at rest within 1 s
    assert m.final_com_error_m < 1e-4  # over the landed foot as at the rest
    assert m.torque_limit_excess_Nm == 0.0 and m.joint_limit_excess_deg == 0.0


@pytest.mark.xfail(
    strict=True,
    reason="the stance LQR's basin under the unilateral contact is small: from a 5 cm drop "
    "(0.9 m/s downward after the tip's touchdown) the flat foot rolls onto its tip, the "
    "robot bounces and its tail touches; the landing needs its own absorbing phase before "
    "the hand-over",
)
def test_a_5_cm_drop_lands_and_comes_to_rest_over_its_foot():
    table = read_toml(resolve("sim", "stand_drop"))
    table["initial"] = {**table["initial"], "height": 0.05}
    m = run(Scenario.from_dict(table, source="stand_drop (5 cm)")).summary.metrics
    assert not m.body_touched and m.at_rest and m.final_com_error_m < 1e-3


def test_the_3d_model_stands_on_its_footprints_as_the_planar_one(lqr_run):
    # stand_push_3d: stand_push's two pushes, then 1 N sideways at 3 s. Each leg follows
    # the planar LQR with its own state; both soles flat lock the sideways motion.
    run3d = run("stand_push_3d")
    m, planar = run3d.summary.metrics, lqr_run.summary.metrics
    assert m.foot_stayed_flat and not m.body_touched and not run3d.summary.fell
    assert m.max_com_deviation_m == pytest.approx(planar.max_com_deviation_m, rel=1e-3)
    assert m.largest_deviation_time_s == pytest.approx(planar.largest_deviation_time_s, abs=1e-3)
    assert run3d.log.time_to_rest(2.1, 0.01, 0.1) == pytest.approx(planar.time_to_rest_s, abs=2e-3)
    assert m.final_pitch_deg == pytest.approx(planar.final_pitch_deg, abs=0.05)
    sideways = run3d.log.t >= 3.0
    assert run3d.log.push_world[sideways, 1].max() == pytest.approx(1.0)  # it was pushed
    assert np.abs(run3d.log.com[sideways, 1]).max() < 1e-9  # and the push moves nothing
    pushed = np.nonzero(run3d.log.push_world[:, 1] > 0)[0]
    ground_y = run3d.log.foot_point_forces()[pushed][:, :, :, 1].sum(axis=(1, 2))
    np.testing.assert_allclose(ground_y, -1.0, atol=1e-6)  # the soles' friction carries it
    assert m.disturbed_until_s == pytest.approx(3.1, abs=1e-3) and m.time_to_rest_s == 0.0
    assert m.torque_limit_excess_Nm == 0.0 and m.joint_limit_excess_deg == 0.0


@pytest.fixture(scope="module")
def robot3d():
    return load_raven("3d", footprint=True)


def test_a_3d_configuration_reads_as_the_planar_one(robot3d):
    q = robot3d.configuration(0.01, 0.05, 0.3, 2.3, 2.5, 0.4)
    np.testing.assert_allclose(sagittal_configuration(robot3d, q), [0.01, 0.05, 0.3, 2.3, 2.5, 0.4])
    yawed = q.copy()  # a yawed base keeps its pitch
    rotation = pin.Quaternion(q[3:7]).toRotationMatrix()
    yawed[3:7] = pin.Quaternion(pin.utils.rpyToMatrix(0.0, 0.0, 0.3) @ rotation).coeffs()
    assert sagittal_configuration(robot3d, yawed)[2] == pytest.approx(0.3, abs=1e-12)


def test_each_3d_leg_follows_the_lqr_on_its_own_state(robot3d):
    reference = StanceReference(
        robot3d, StandSpec(), robot3d.q0, forces=robot3d.external_force_model()
    )
    planar = reference.design_robot
    q, v = robot3d.q0.copy(), np.zeros(robot3d.nv)
    q_p = sagittal_configuration(robot3d, q)
    both = reference.acceleration(q, v)
    np.testing.assert_allclose(
        both, np.tile(reference.lqr.acceleration(q_p, np.zeros(planar.nv)), 2)
    )
    right = robot3d.feet[1]
    v[right.toe_v] = 1.0  # only the right leg moves
    moved = reference.acceleration(q, v) - both
    assert np.abs(moved[:2]).max() == 0.0 and np.abs(moved[2:]).max() > 0.0


def test_the_3d_stance_needs_the_body_com_on_the_centre_line():
    table = read_toml(resolve("sim", "stand_push_3d"))
    table["robot"] = {**table["robot"], "body_com_offset_m": [0.0, 0.001, 0.0]}
    with pytest.raises(ConfigError, match="centre line"):
        Scenario.from_dict(table, source="offset (test)")


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"support_fraction": "x"}, "support_fraction"),
        ({"rest_pitch": "x"}, "rest_pitch_deg"),
        ({"rest_pitch": 2.0}, "within"),
        ({"input_weight": "x"}, "input_weight"),
        ({"state_weights": None}, "state_weights"),
        ({"state_weights": (1.0,) * 5}, "state_weights"),
        ({"rest_speed": float("nan")}, "rest_speed"),
    ],
)
def test_the_stand_spec_refuses_bad_values_of_any_type(kwargs, word):
    from raven_wbc.exceptions import ConfigError
    from raven_wbc.robots.raven.stand import StandSpec

    with pytest.raises(ConfigError, match=word):
        StandSpec(**kwargs)
