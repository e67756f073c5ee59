"""The flat-foot stance of RAVEN's planar model: rest, held dynamics, linearization, LQR."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from raven_wbc.core.contact import contact_constraints
from raven_wbc.core.dynamics import compute_terms, constrained_dynamics
from raven_wbc.exceptions import ConfigError, ControlDesignError
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.robots.raven.stance_lqr import (
    HeldStance,
    flat_foot_configuration,
    held_stance_accelerations,
    linearize_stance,
    pitch_gradient,
    rest_stance,
    stance_lqr,
)


@pytest.fixture(scope="module")
def robot():
    return load_raven("planar")


@pytest.fixture(scope="module")
def forces(robot):
    return robot.external_force_model(aero=False)


@pytest.fixture(scope="module")
def rest(robot, forces):
    return rest_stance(robot, forces, robot.initial_configuration(), 0.8, math.radians(5.0))


def foot_points(robot, q):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    f = robot.feet[0]
    return (
        data.oMf[f.toe_joint_frame].translation.copy(),
        data.oMf[f.toe_tip_frame].translation.copy(),
    )


def test_held_configuration_keeps_both_toe_points_where_they_were(robot, forces):
    q0 = robot.initial_configuration()
    stance = HeldStance.at(robot, forces, q0)
    data = robot.model.createData()
    q = stance.configuration(data, q0[stance.joints] + np.radians([4.0, -7.0, 3.0]))
    for before, after in zip(foot_points(robot, q0), foot_points(robot, q), strict=True):
        np.testing.assert_allclose(after, before, atol=1e-12)
    np.testing.assert_allclose(stance.configuration(data, q0[stance.joints]), q0, atol=1e-12)


def test_rest_is_a_static_equilibrium_with_the_asked_pitch_and_com(robot, forces, rest):
    stance = HeldStance.at(robot, forces, rest)
    data = robot.model.createData()
    qdd, tau, f = held_stance_accelerations(stance, data, rest, np.zeros(robot.nv), np.zeros(2))
    assert np.abs(qdd).max() < 1e-9
    assert rest[2] == pytest.approx(math.radians(5.0), abs=1e-12)
    joint, tip = foot_points(robot, rest)
    com = pin.centerOfMass(robot.model, data, rest)
    assert com[0] == pytest.approx(joint[0] + 0.8 * (tip[0] - joint[0]), abs=1e-10)
    assert abs(joint[2]) < 1e-12 and abs(tip[2]) < 1e-12
    # Both toe points push on the ground and the weight is carried.
    compute_terms(robot, data, rest, np.zeros(robot.nv))
    cons = contact_constraints(robot, data, rest, np.zeros(robot.nv), stance.contact)
    normals = f[cons.normal_rows]
    assert len(normals) == 2 and normals.min() > 0
    assert normals.sum() == pytest.approx(robot.total_mass * 9.81, rel=1e-3)


def test_held_dynamics_agree_with_the_simulators_constrained_dynamics(robot, forces, rest):
    stance = HeldStance.at(robot, forces, rest)
    data = robot.model.createData()
    q = stance.configuration(data, rest[stance.joints] + np.radians([2.0, -3.0, 1.5]))
    v = stance.velocity(data, q, np.array([0.3, -0.2, 0.5]))
    u = np.array([4.0, -2.5])
    qdd, tau, _ = held_stance_accelerations(stance, data, q, v, u)
    np.testing.assert_allclose(qdd[robot.actuated_v], u, atol=1e-10)
    # The torques found, applied to the foot-held forward dynamics, give the same qddot.
    terms = compute_terms(robot, data, q, v)
    cons = contact_constraints(robot, data, q, v, stance.contact)
    forward = constrained_dynamics(
        robot, terms, cons, robot.selection.T @ tau + forces.spring_torques(q)
    )
    np.testing.assert_allclose(forward.acceleration, qdd, atol=1e-8)


def test_linearization_predicts_the_nonlinear_motion_to_second_order(robot, forces, rest):
    lin = linearize_stance(robot, forces, rest)
    a, b = lin.state_matrix, lin.input_matrix
    np.testing.assert_allclose(a[:3], np.hstack([np.zeros((3, 3)), np.eye(3)]), atol=1e-9)
    np.testing.assert_allclose(b[3:5], np.eye(2), atol=1e-6)
    stance = HeldStance.at(robot, forces, rest)
    data = robot.model.createData()
    direction = np.array([1.0, -0.5, 0.8, 2.0, -1.0, 1.5])
    errors = []
    for size in (1e-2, 5e-3, 2.5e-3):
        x = size * direction
        q = stance.configuration(data, rest[stance.joints] + x[:3])
        v = stance.velocity(data, q, x[3:])
        qdd, _, _ = held_stance_accelerations(stance, data, q, v, np.zeros(2))
        errors.append(np.abs(qdd[stance.joints] - (a @ x)[3:]).max())
    # Halving the perturbation quarters the error: the linear part is exact.
    assert errors[1] / errors[0] == pytest.approx(0.25, abs=0.05)
    assert errors[2] / errors[1] == pytest.approx(0.25, abs=0.05)
    # At a fixed state the dynamics are affine in u: B's last row (the toe's response to the
    # hip's and ankle's accelerations) is exact for any u.
    for u in (np.array([10.0, -7.0]), np.array([-3.0, 25.0])):
        qdd, _, _ = held_stance_accelerations(stance, data, rest, np.zeros(robot.nv), u)
        assert qdd[stance.joints[2]] == pytest.approx(b[5] @ u, rel=1e-6, abs=1e-6)


def test_open_loop_stance_oscillates_on_the_toe_spring_and_the_lqr_damps_it(robot, forces, rest):
    lin = linearize_stance(robot, forces, rest)
    open_loop = np.linalg.eigvals(lin.state_matrix)
    assert np.abs(open_loop.real).max() < 1e-6  # joints held: an undamped toe oscillation
    assert np.abs(open_loop.imag).max() > 1.0
    design = stance_lqr(robot, forces, rest).design
    assert design.closed_loop_poles.real.max() < -1.0


def test_pitch_is_minus_the_sum_of_the_held_joint_angles(robot, forces, rest):
    # With the toe held, the chain closes: pitch + hip + ankle + toe is constant.
    np.testing.assert_allclose(pitch_gradient(robot, forces, rest), [-1.0, -1.0, -1.0], atol=1e-8)


def test_flat_foot_configuration_lays_any_toe_flat_on_the_ground(robot):
    q0 = robot.initial_configuration()
    dropped = q0.copy()
    dropped[1] += 0.03  # in the air
    dropped[robot.feet[0].toe_q] -= 0.2  # the toe deflected otherwise
    flat = flat_foot_configuration(robot, dropped)
    np.testing.assert_allclose(flat, q0, atol=1e-12)  # the paper's crouch closes at 360 deg
    joint, tip = foot_points(robot, flat)
    assert abs(joint[2]) < 1e-12 and abs(tip[2]) < 1e-12


def test_stance_lqr_refuses_bad_input(robot, forces, rest):
    tilted = robot.initial_configuration()
    tilted[robot.feet[0].toe_q] -= 0.2
    with pytest.raises(ConfigError, match="foot flat"):
        HeldStance.at(robot, forces, tilted)
    with pytest.raises(ConfigError, match="planar"):
        HeldStance.at(load_raven("3d"), forces, load_raven("3d").initial_configuration())
    q0 = robot.initial_configuration()
    with pytest.raises(ConfigError, match="support_fraction"):
        rest_stance(robot, forces, q0, 0.99)
    with pytest.raises(ControlDesignError, match="under the ground"):
        rest_stance(robot, forces, q0, 0.5)  # at 10 deg of pitch the tail goes down
    with pytest.raises(ControlDesignError, match="not at rest"):
        linearize_stance(robot, forces, q0)  # the paper's crouch is 0.02 rad/s^2 off rest
    with pytest.raises(ConfigError, match="state_weights"):
        stance_lqr(robot, forces, rest, state_weights=(1.0, 1.0))
    with pytest.raises(ConfigError, match="input_weight"):
        stance_lqr(robot, forces, rest, input_weight=0.0)
