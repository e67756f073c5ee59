"""The least friction a take-off push needs (raven_wbc.robots.raven.push_bound)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from raven_wbc.robots.raven.forces import thrust_force
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.robots.raven.push_bound import push_friction_bound, push_reach


@pytest.fixture(scope="module")
def robot():
    return load_raven("planar")


def direction(deg):
    a = math.radians(deg)
    return np.array([math.cos(a), 0.0, math.sin(a)])


def test_reach_is_the_straight_leg_circle_around_the_toe_joint(robot):
    """|hip0 + s d - toe_joint| equals the straight leg's hip-to-toe-joint length."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q0)
    hip = data.oMf[robot.frame_id("base")].translation
    toe_joint = data.oMf[robot.feet[0].toe_joint_frame].translation
    for deg in (20.0, 30.0, 60.0, 90.0):
        s = push_reach(robot, robot.q0, direction(deg))
        end = hip + s * direction(deg) - toe_joint
        assert np.hypot(end[0], end[2]) == pytest.approx(0.2568, abs=5e-4)
    assert push_reach(robot, robot.q0, direction(30.0)) == pytest.approx(0.197, abs=1e-3)


def test_bound_is_the_point_mass_ground_force_ratio(robot):
    m, g, v = robot.total_mass, 9.81, 2.5
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q0)
    thrust = thrust_force(robot, data, 0.9)[1]
    for deg, t in ((30.0, thrust), (30.0, np.zeros(3)), (60.0, np.zeros(3))):
        bound = push_friction_bound(robot, robot.q0, direction(deg), v, t)
        a = v**2 / (2 * bound.reach)
        d = direction(deg)
        fx, fz = m * a * d[0] - t[0], m * a * d[2] + m * g - t[2]
        assert bound.acceleration == pytest.approx(a)
        assert bound.friction_ratio == pytest.approx(abs(fx) / fz, rel=1e-12)
    # Without thrust the nominal 30 deg push needs mu >= 0.77; the thrust brings it to 0.38.
    assert push_friction_bound(robot, robot.q0, direction(30.0), v, np.zeros(3)).friction_ratio == (
        pytest.approx(0.775, abs=2e-3)
    )
    assert push_friction_bound(robot, robot.q0, direction(30.0), v, thrust).friction_ratio == (
        pytest.approx(0.377, abs=2e-3)
    )
    assert push_friction_bound(robot, robot.q0, direction(90.0), v, np.zeros(3)).friction_ratio < (
        1e-12
    )


def test_the_hqp_never_plans_beyond_the_bound(robot):
    """Any push reaching 2.5 m/s needs at least the bound at some instant: the HQP's
    simulated 30 deg take-off with thrust uses at least that much friction."""
    from raven_wbc.experiments.run import run as run_scenario

    run = run_scenario("jumping_takeoff")
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q0)
    bound = push_friction_bound(
        robot, robot.q0, direction(30.0), 2.5, thrust_force(robot, data, 0.9)[1]
    )
    assert run.summary.metrics.takeoff_speed_mps == pytest.approx(2.5, rel=0.02)
    assert run.summary.max_friction_ratio >= bound.friction_ratio


@pytest.mark.parametrize(
    "change, word",
    [
        ({"direction": np.zeros(3)}, "no sagittal"),
        ({"direction": np.array([0.0, 1.0, 0.0])}, "no sagittal"),
        ({"direction": np.array([1.0, 0.0])}, "3 finite numbers"),
        ({"q0": "short"}, "shape"),
        ({"speed": float("nan")}, "speed > 0"),
        ({"speed": -2.5}, "speed > 0"),
        ({"thrust_world": np.array([np.nan, 0.0, 0.0])}, "3 finite numbers"),
    ],
)
def test_the_friction_bound_checks_its_input(change, word):
    """Each used to give NaN or a plausible number (a negative speed the positive one's)."""
    from raven_wbc.exceptions import StateError

    robot = load_raven("planar")
    args = {
        "q0": robot.q0,
        "direction": np.array([math.cos(0.52), 0.0, math.sin(0.52)]),
        "speed": 2.5,
        "thrust_world": np.zeros(3),
        **change,
    }
    if isinstance(args["q0"], str):
        args["q0"] = robot.q0[:2]
    with pytest.raises(StateError, match=word):
        push_friction_bound(robot, **args)
