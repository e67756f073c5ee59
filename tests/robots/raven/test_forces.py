"""Springs, propeller thrust and wing/tail aerodynamics against hand computations."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import raven_wbc as rw
from raven_wbc.robots.raven.forces import (
    aero_forces,
    force_parts,
    leg_drag,
    lift_drag_coefficients,
    propeller_power,
    spring_energy,
    spring_torques,
    thrust_force,
    thrust_magnitude,
)
from raven_wbc.robots.raven.model import load_raven

DEG = math.pi / 180.0
K_ANKLE = 3.207e-3 / DEG  # paper: 3.207 N mm/deg, in N m/rad
K_TOE = 6.249e-3 / DEG  # paper: 6.249 N mm/deg
MAX_THRUST = 0.63 * 9.81  # paper: 0.63 kgf


def kinematics(robot, q, v):
    """Data with what the force models need (Jacobians, placements, velocities)."""
    data = robot.model.createData()
    rw.compute_terms(robot, data, q, v)
    return data


def rot2(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def planar_point(q, body_xz):
    """World (x, z) of a point fixed to the planar body, by hand: hip + R(pitch) p."""
    return np.array([q[0], q[1]]) + rot2(q[2]) @ np.asarray(body_xz)


def planar_generalized_point_force(q, body_xz, force_xz):
    """J^T F for a body-fixed point in the planar model: (Fx, Fz, moment about the hip, 0, 0, 0),
    the pitch coordinate turning +x toward +z."""
    r = rot2(q[2]) @ np.asarray(body_xz)
    moment = r[0] * force_xz[1] - r[1] * force_xz[0]
    return np.array([force_xz[0], force_xz[1], moment, 0.0, 0.0, 0.0])


# ---------------------------------------------------------------------- springs


def test_spring_stiffness_values_are_the_papers(planar):
    leg = planar.params.leg
    assert leg.ankle_spring_stiffness == pytest.approx(K_ANKLE, rel=1e-12)
    assert leg.toe_spring_stiffness == pytest.approx(K_TOE, rel=1e-12)
    assert K_ANKLE == pytest.approx(0.18375, rel=1e-4)


def test_planar_springs_are_twice_one_leg(planar, random_state):
    leg = planar.params.leg
    for _ in range(5):
        q, _ = random_state(planar)
        expected = np.zeros(6)
        expected[4] = -2.0 * K_ANKLE * (q[4] - leg.ankle_spring_rest)
        expected[5] = -2.0 * K_TOE * q[5]
        np.testing.assert_allclose(spring_torques(planar, q), expected, rtol=1e-12, atol=1e-15)


def test_3d_springs_per_leg(robot3d, random_state):
    leg = robot3d.params.leg
    q, _ = random_state(robot3d)
    tau = spring_torques(robot3d, q)
    expected = np.zeros(12)
    for ankle_q, ankle_v, toe_q, toe_v in ((8, 7, 9, 8), (11, 10, 12, 11)):
        expected[ankle_v] = -K_ANKLE * (q[ankle_q] - leg.ankle_spring_rest)
        expected[toe_v] = -K_TOE * q[toe_q]
    np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-15)


def test_springs_at_rest_and_at_q0(planar):
    leg = planar.params.leg
    q = planar.q0.copy()
    q[4], q[5] = leg.ankle_spring_rest, 0.0
    np.testing.assert_array_equal(spring_torques(planar, q), 0.0)
    assert spring_energy(planar, q) == 0.0
    # q0: ankle 145 deg, deflection 25 deg
    tau0 = spring_torques(planar, planar.q0)
    assert tau0[5] == pytest.approx(-2 * 6.249e-3 * 25.0, rel=1e-12)  # N m: k [N mm/deg] x deg
    assert tau0[4] == pytest.approx(
        -2 * 3.207e-3 * (145.0 - math.degrees(leg.ankle_spring_rest)), rel=1e-12
    )


def test_spring_torque_is_minus_energy_gradient(robot, random_state):
    q, _ = random_state(robot)
    tau = spring_torques(robot, q)
    h = 1e-6
    for i in range(robot.nv):
        dq = np.zeros(robot.nv)
        dq[i] = h
        grad = (
            spring_energy(robot, pin.integrate(robot.model, q, dq))
            - spring_energy(robot, pin.integrate(robot.model, q, -dq))
        ) / (2 * h)
        assert tau[i] == pytest.approx(-grad, abs=1e-7)


# ---------------------------------------------------------------------- thrust


def test_thrust_magnitude():
    robot = load_raven("planar")
    assert thrust_magnitude(robot, 0.0) == 0.0
    assert thrust_magnitude(robot, 1.0) == pytest.approx(MAX_THRUST, rel=1e-12)
    assert thrust_magnitude(robot, 0.9) == pytest.approx(
        MAX_THRUST * 0.9**robot.params.aero.thrust_exponent, rel=1e-12
    )
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(rw.StateError, match="throttle"):
            thrust_magnitude(robot, bad)


def test_planar_thrust_by_hand(planar, random_state, rng):
    """J^T F = (Fx, Fz, moment about the hip) with F along the body axis turned up 7 deg."""
    tx, tz = planar.params.aero.thrust_point
    for _ in range(5):
        q, v = random_state(planar)
        throttle = float(rng.uniform(0.1, 1.0))
        gen, force = thrust_force(planar, kinematics(planar, q, v), throttle)
        magnitude = MAX_THRUST * throttle**planar.params.aero.thrust_exponent
        angle = q[2] + 7.0 * DEG
        f_xz = magnitude * np.array([math.cos(angle), math.sin(angle)])
        np.testing.assert_allclose(force, [f_xz[0], 0.0, f_xz[1]], atol=1e-12)
        np.testing.assert_allclose(
            gen, planar_generalized_point_force(q, (tx, tz), f_xz), atol=1e-12
        )


def test_3d_thrust_by_hand(robot3d, random_state, rng):
    """Free flyer: J^T F = (R^T F, R^T (r x F)) in the base frame, legs untouched."""
    tx, tz = robot3d.params.aero.thrust_point
    q, v = random_state(robot3d)
    throttle = float(rng.uniform(0.1, 1.0))
    gen, force = thrust_force(robot3d, kinematics(robot3d, q, v), throttle)
    rot = pin.Quaternion(q[3:7]).toRotationMatrix()
    magnitude = MAX_THRUST * throttle**robot3d.params.aero.thrust_exponent
    f = rot @ (magnitude * np.array([math.cos(7 * DEG), 0.0, math.sin(7 * DEG)]))
    r = rot @ np.array([tx, 0.0, tz])
    np.testing.assert_allclose(force, f, atol=1e-12)
    np.testing.assert_allclose(gen[:3], rot.T @ f, atol=1e-12)
    np.testing.assert_allclose(gen[3:6], rot.T @ np.cross(r, f), atol=1e-12)
    np.testing.assert_allclose(gen[6:], 0.0, atol=1e-12)


def test_planar_and_3d_thrust_agree(planar, robot3d, random_state):
    q, v = random_state(planar)
    q3 = robot3d.configuration(*q)
    gen_p, f_p = thrust_force(planar, kinematics(planar, q, v), 0.9)
    gen_3, f_3 = thrust_force(robot3d, kinematics(robot3d, q3, robot3d.velocity(q3, *v)), 0.9)
    np.testing.assert_allclose(f_3, f_p, atol=1e-12)
    # power along any symmetric velocity agrees: v_p . gen_p = v_3 . gen_3
    np.testing.assert_allclose(v @ gen_p, robot3d.velocity(q3, *v) @ gen_3, atol=1e-12)


# ---------------------------------------------------------------------- aerodynamics


def test_no_aero_force_at_zero_airspeed(robot, random_state):
    q, _ = random_state(robot)
    data = kinematics(robot, q, np.zeros(robot.nv))
    gen, wing, tail = aero_forces(robot, data)
    np.testing.assert_array_equal(gen, 0.0)
    np.testing.assert_array_equal(wing, 0.0)
    np.testing.assert_array_equal(tail, 0.0)
    # moving with the wind is zero airspeed too
    if robot.kind == "planar":
        v = np.array([3.0, -1.0, 0.0, 0.0, 0.0, 0.0])
        gen, wing, tail = aero_forces(robot, kinematics(robot, q, v), np.array([3.0, 0.0, -1.0]))
        np.testing.assert_allclose(gen, 0.0, atol=1e-12)
        np.testing.assert_allclose(wing, 0.0, atol=1e-12)


@pytest.mark.parametrize("speed,climb_deg", [(2.5, 0.0), (5.0, 20.0), (3.0, -35.0), (8.0, 80.0)])
def test_lift_perpendicular_drag_opposite(planar, random_state, speed, climb_deg):
    """Translating planar body: each surface's force = q S (C_L n - C_D u), u the direction of
    motion, n = u turned +90 deg, alpha = pitch + incidence - flight path angle."""
    a = planar.params.aero
    q, _ = random_state(planar)
    gamma = climb_deg * DEG
    vel = speed * np.array([math.cos(gamma), math.sin(gamma)])
    v = np.array([vel[0], vel[1], 0.0, 0.0, 0.0, 0.0])
    gen, wing, tail = aero_forces(planar, kinematics(planar, q, v))
    u = vel / speed
    n = np.array([-u[1], u[0]])
    dyn = 0.5 * 1.225 * speed**2
    surfaces = (
        (wing, 0.18, 7.0 * DEG, 1.0**2 / 0.18, a.wing_cd0, a.wing_point),
        (tail, 0.0864, 1.0 * DEG, a.tail_aspect_ratio, a.tail_cd0, a.tail_point),
    )
    expected_gen = np.zeros(6)
    for force, area, incidence, ar, cd0, point in surfaces:
        assert force[1] == 0.0
        f_xz = force[[0, 2]]
        alpha = math.atan2(math.sin(q[2] + incidence - gamma), math.cos(q[2] + incidence - gamma))
        cl, cd = lift_drag_coefficients(alpha, ar, cd0, a.wing_oswald, a.stall_angle, a.stall_blend)
        assert f_xz @ u == pytest.approx(-dyn * area * cd, rel=1e-10)  # drag opposes motion
        assert f_xz @ n == pytest.approx(dyn * area * cl, rel=1e-10, abs=1e-12)  # lift normal
        assert f_xz @ u < 0.0
        expected_gen += planar_generalized_point_force(q, point, f_xz)
    np.testing.assert_allclose(gen, expected_gen, atol=1e-12)


def test_level_flight_lift_points_up(planar):
    q = planar.configuration(0.0, 1.0, 0.0, planar.q0[3], planar.q0[4], planar.q0[5])
    v = np.array([10.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    _, wing, _ = aero_forces(planar, kinematics(planar, q, v))
    assert wing[2] > 0.0 and wing[0] < 0.0
    # about the weight at ~10 m/s: q S C_L(7 deg) with the attached-flow slope
    assert 3.0 < wing[2] < 12.0


def test_3d_aero_matches_planar_for_symmetric_motion(planar, robot3d, random_state):
    q, v = random_state(planar)
    q3 = robot3d.configuration(*q)
    v3 = robot3d.velocity(q3, *v)
    gen_p, wing_p, tail_p = aero_forces(planar, kinematics(planar, q, v))
    gen_3, wing_3, tail_3 = aero_forces(robot3d, kinematics(robot3d, q3, v3))
    np.testing.assert_allclose(wing_3, wing_p, atol=1e-12)
    np.testing.assert_allclose(tail_3, tail_p, atol=1e-12)
    assert v @ gen_p == pytest.approx(v3 @ gen_3, abs=1e-12)


def test_external_forces_sum(robot, random_state):
    q, v = random_state(robot)
    data = kinematics(robot, q, v)
    ext = force_parts(robot, data, q, 0.7)
    np.testing.assert_allclose(ext.spring, spring_torques(robot, q))
    np.testing.assert_allclose(ext.thrust, thrust_force(robot, data, 0.7)[0])
    # The aero part: the wing and the tail, and the legs' drag.
    np.testing.assert_allclose(ext.aero, aero_forces(robot, data)[0] + leg_drag(robot, data)[0])
    np.testing.assert_allclose(ext.total, ext.spring + ext.thrust + ext.aero, atol=1e-14)
    off = force_parts(robot, data, q, 0.0, aero=False)
    np.testing.assert_array_equal(off.thrust, 0.0)
    np.testing.assert_array_equal(off.aero, 0.0)
    np.testing.assert_allclose(off.total, spring_torques(robot, q))


# ---------------------------------------------------------------------- coefficients

AR = 1.0 / 0.18
CD0, OSWALD, STALL, BLEND = 0.03, 0.8, 12.0 * DEG, 3.0 * DEG


def coeffs(alpha):
    return lift_drag_coefficients(alpha, AR, CD0, OSWALD, STALL, BLEND)


def test_lift_slope_at_zero_is_the_finite_wing_slope():
    """dC_L/dalpha at 0: (1 - s0) 2 pi / (1 + 2 / AR) + s0 * 2, s0 the blend weight at 0."""
    attached = 2 * math.pi / (1 + 2 / AR)
    s0 = 1 / (1 + math.exp(STALL / BLEND))
    h = 1e-8
    slope = (coeffs(h)[0] - coeffs(-h)[0]) / (2 * h)
    assert slope == pytest.approx((1 - s0) * attached + 2 * s0, rel=1e-7)
    # exactly, at a finite step (the blend weight is even in alpha)
    h = 1e-3
    s_h = 1 / (1 + math.exp(-(h - STALL) / BLEND))
    slope = (coeffs(h)[0] - coeffs(-h)[0]) / (2 * h)
    assert slope == pytest.approx((1 - s_h) * attached + s_h * math.sin(2 * h) / h, rel=1e-12)
    assert slope == pytest.approx(attached, rel=0.02)
    assert coeffs(0.0) == (0.0, pytest.approx(CD0 + s0 * 0.0, abs=1e-15))


def test_coefficients_symmetry_and_induced_drag():
    for alpha in np.linspace(-1.5, 1.5, 31):
        cl, cd = coeffs(alpha)
        cl_m, cd_m = coeffs(-alpha)
        assert cl_m == pytest.approx(-cl, abs=1e-15)
        assert cd_m == pytest.approx(cd, abs=1e-15)
        assert cd >= CD0 - 1e-15
    # deep in attached flow the drag polar is C_D0 + C_L^2 / (pi e AR) up to the blend weight
    alpha = 2.0 * DEG
    s = 1 / (1 + math.exp(-(alpha - STALL) / BLEND))
    cl_att = 2 * math.pi / (1 + 2 / AR) * alpha
    cd_att = CD0 + cl_att**2 / (math.pi * OSWALD * AR)
    cl, cd = coeffs(alpha)
    assert cl == pytest.approx((1 - s) * cl_att + s * math.sin(2 * alpha), rel=1e-12)
    assert cd == pytest.approx((1 - s) * cd_att + s * (CD0 + 2 * math.sin(alpha) ** 2), rel=1e-12)


def test_stall_behaviour():
    """Past the stall angle the lift falls below the attached-flow line and its slope collapses;
    far past it the surface is a flat plate (C_L = sin 2a, C_D = C_D0 + 2 sin^2 a)."""
    attached = 2 * math.pi / (1 + 2 / AR)
    h = 1e-6
    pre = (coeffs(4 * DEG + h)[0] - coeffs(4 * DEG - h)[0]) / (2 * h)
    post = (coeffs(STALL + 2 * BLEND + h)[0] - coeffs(STALL + 2 * BLEND - h)[0]) / (2 * h)
    assert pre > 0.8 * attached
    assert post < 0.25 * attached
    for alpha in (STALL, STALL + BLEND, STALL + 3 * BLEND):
        assert coeffs(alpha)[0] < 0.85 * attached * alpha
    # halfway through the blend at the stall angle
    cl_stall = coeffs(STALL)[0]
    assert cl_stall == pytest.approx(0.5 * (attached * STALL + math.sin(2 * STALL)), rel=1e-12)
    # drag rises steeply through the stall
    assert coeffs(STALL + 3 * BLEND)[1] > 3 * coeffs(STALL - 3 * BLEND)[1]
    for alpha_deg, cl_plate, cd_plate in ((45.0, 1.0, CD0 + 1.0), (90.0, 0.0, CD0 + 2.0)):
        cl, cd = coeffs(alpha_deg * DEG)
        assert cl == pytest.approx(cl_plate, abs=1e-4)
        assert cd == pytest.approx(cd_plate, abs=1e-4)


# ---------------------------------------------------------------------- propeller power


def test_propeller_power_momentum_theory(planar):
    a = planar.params.aero
    thrust = 4.0
    disc = math.pi * (0.2032 / 2) ** 2  # 8-inch propeller
    ideal = thrust**1.5 / math.sqrt(2 * 1.225 * disc)
    expected = ideal / (a.propeller_figure_of_merit * a.propulsion_motor_efficiency)
    assert propeller_power(planar, thrust) == pytest.approx(expected, rel=1e-12)
    assert propeller_power(planar, 0.0) == 0.0


def test_aero_must_be_a_boolean():
    from raven_wbc.exceptions import ModelError
    from raven_wbc.robots.raven.model import load_raven

    with pytest.raises(ModelError, match="aero must be True or False"):
        load_raven("planar").external_force_model(aero="no")  # type: ignore[arg-type]
