"""Actuator envelope: stall torque, no-load speed, saturation, electrical power."""

from __future__ import annotations

import math

import numpy as np
import pytest

import raven_wbc as rw
from raven_wbc.core.actuators import ActuatorModel

DEG = math.pi / 180.0
NO_LOAD_JOINT_SPEED = 99_900.0 / 19.13 * DEG  # paper: motor 99,900 deg/s, gear ratio 19.13


def stall_torque(robot) -> float:
    """One joint's stall torque by hand: 4 P / w0 at the motor (linear line whose peak power
    at w0 / 2 is the rated 100 W), times the gear ratio and the (assumed) efficiency."""
    motor_stall = 4.0 * 100.0 / (99_900.0 * DEG)
    return motor_stall * 19.13 * robot.params.actuator.gearbox_efficiency


def velocity_with_joint_speeds(robot, speeds):
    v = np.zeros(robot.nv)
    v[robot.actuated_v] = speeds
    return v


def test_derived_constants(planar):
    act = planar.params.actuator
    assert act.joint_speed_limit == pytest.approx(NO_LOAD_JOINT_SPEED, rel=1e-12)
    assert math.degrees(act.joint_speed_limit) == pytest.approx(5222.16, rel=1e-5)
    assert act.joint_stall_torque == pytest.approx(stall_torque(planar), rel=1e-12)
    # peak mechanical power of the line, at half the no-load speed, is the rated 100 W per motor
    w = 0.5 * act.motor_no_load_speed
    assert act.motor_stall_torque * 0.5 * w == pytest.approx(100.0, rel=1e-12)
    assert act.torque_constant == pytest.approx(60.0 / (2 * math.pi * 1500.0), rel=1e-12)
    # winding resistance: stall current V / R equals tau_stall / K_t
    assert 11.1 / act.winding_resistance == pytest.approx(
        act.motor_stall_torque / act.torque_constant, rel=1e-12
    )


def test_bounds_at_zero_speed_are_stall_torque(robot):
    bounds = ActuatorModel(robot).bounds(np.zeros(robot.nv))
    expected = stall_torque(robot) * (2.0 if robot.kind == "planar" else 1.0)
    assert len(bounds.lower) == len(robot.actuated_v) == (2 if robot.kind == "planar" else 4)
    np.testing.assert_allclose(bounds.upper, expected, rtol=1e-12)
    np.testing.assert_allclose(bounds.lower, -expected, rtol=1e-12)


def test_upper_bound_vanishes_at_no_load_speed(robot):
    act = ActuatorModel(robot)
    n = len(robot.actuated_v)
    forward = act.bounds(velocity_with_joint_speeds(robot, np.full(n, NO_LOAD_JOINT_SPEED)))
    np.testing.assert_allclose(forward.upper, 0.0, atol=1e-12)
    np.testing.assert_allclose(forward.lower, -act.stall_torque, rtol=1e-12)  # braking: full
    backward = act.bounds(velocity_with_joint_speeds(robot, np.full(n, -NO_LOAD_JOINT_SPEED)))
    np.testing.assert_allclose(backward.lower, 0.0, atol=1e-12)
    np.testing.assert_allclose(backward.upper, act.stall_torque, rtol=1e-12)


def test_bounds_follow_the_linear_line(robot, rng):
    act = ActuatorModel(robot)
    n = len(robot.actuated_v)
    tau_s = stall_torque(robot) * robot.leg_multiplicity
    for _ in range(20):
        w = rng.uniform(-1.5, 1.5, n) * NO_LOAD_JOINT_SPEED
        lo, hi = act.bounds(velocity_with_joint_speeds(robot, w))
        ratio = w / NO_LOAD_JOINT_SPEED
        np.testing.assert_allclose(hi, np.where(w > 0, tau_s * (1 - ratio), tau_s), rtol=1e-12)
        np.testing.assert_allclose(lo, np.where(w < 0, -tau_s * (1 + ratio), -tau_s), rtol=1e-12)
        assert np.all(lo <= hi)


def test_only_actuated_speeds_matter(robot, rng):
    act = ActuatorModel(robot)
    v = rng.normal(size=robot.nv) * 10
    w = v[robot.actuated_v].copy()
    v_other = rng.normal(size=robot.nv) * 10
    v_other[robot.actuated_v] = w
    for a, b in zip(act.bounds(v), act.bounds(v_other), strict=True):
        np.testing.assert_array_equal(a, b)


def test_saturate_lands_inside_bounds(robot, rng):
    act = ActuatorModel(robot)
    n = len(robot.actuated_v)
    for _ in range(50):
        v = velocity_with_joint_speeds(robot, rng.uniform(-1.2, 1.2, n) * NO_LOAD_JOINT_SPEED)
        tau = rng.normal(size=n) * 10.0
        lo, hi = act.bounds(v)
        sat = act.saturate(tau, v)
        inside = (tau >= lo) & (tau <= hi)
        # inside: untouched; outside: on the nearest bound (or between when lo > hi)
        np.testing.assert_array_equal(sat[inside], tau[inside])
        ok = lo <= hi
        assert np.all(sat[ok] >= lo[ok]) and np.all(sat[ok] <= hi[ok])
        np.testing.assert_allclose(act.excess(sat, v)[ok], 0.0, atol=1e-15)
        np.testing.assert_allclose(
            act.excess(tau, v), np.maximum(0, np.maximum(tau - hi, lo - tau))
        )


def test_torque_scale(robot):
    full = ActuatorModel(robot).bounds(np.zeros(robot.nv))
    scaled = ActuatorModel(robot, torque_scale=0.7).bounds(np.zeros(robot.nv))
    np.testing.assert_allclose(scaled.upper, 0.7 * full.upper, rtol=1e-12)
    per_joint = np.linspace(0.5, 1.0, len(robot.actuated_v))
    np.testing.assert_allclose(
        ActuatorModel(robot, per_joint).bounds(np.zeros(robot.nv)).lower,
        per_joint * full.lower,
        rtol=1e-12,
    )


def test_urdf_effort_and_velocity_limits_match_the_envelope(planar, robot3d):
    for robot in (planar, robot3d):
        act = ActuatorModel(robot)
        np.testing.assert_allclose(
            robot.model.effortLimit[robot.actuated_v], act.stall_torque, rtol=1e-9
        )
        np.testing.assert_allclose(
            robot.model.velocityLimit[robot.actuated_v], NO_LOAD_JOINT_SPEED, rtol=1e-9
        )


def test_electrical_power_by_hand(robot, rng):
    act = ActuatorModel(robot)
    p = robot.params.actuator
    n = len(robot.actuated_v)
    w = rng.uniform(-0.5, 0.5, n) * NO_LOAD_JOINT_SPEED
    v = velocity_with_joint_speeds(robot, w)
    tau = rng.uniform(-1.0, 1.0, n)
    legs = robot.leg_multiplicity
    total = 0.0
    for tau_j, w_j in zip(tau, w, strict=True):
        current = tau_j / legs / (19.13 * p.gearbox_efficiency) / p.torque_constant
        power = p.winding_resistance * current**2 + p.torque_constant * (w_j * 19.13) * current
        total += legs * max(power, 0.0)
    assert act.electrical_power(tau, v) == pytest.approx(total, rel=1e-12)
    assert act.electrical_power(np.zeros(n), v) == 0.0
    # holding a stall torque at rest costs R I^2 per motor
    stall = act.stall_torque
    expected = n * legs * p.winding_resistance * (p.motor_stall_torque / p.torque_constant) ** 2
    assert act.electrical_power(stall, np.zeros(robot.nv)) == pytest.approx(expected, rel=1e-12)


def test_planar_and_3d_envelopes_agree(planar, robot3d):
    """A planar joint stands for two motors: its bounds are the sum of the two 3D legs'."""
    w = np.array([0.3, -0.6]) * NO_LOAD_JOINT_SPEED
    lo_p, hi_p = ActuatorModel(planar).bounds(velocity_with_joint_speeds(planar, w))
    lo_3, hi_3 = ActuatorModel(robot3d).bounds(velocity_with_joint_speeds(robot3d, np.tile(w, 2)))
    np.testing.assert_allclose(hi_p, hi_3[:2] + hi_3[2:], rtol=1e-12)
    np.testing.assert_allclose(lo_p, lo_3[:2] + lo_3[2:], rtol=1e-12)


def test_bounds_type(planar):
    bounds = ActuatorModel(planar).bounds(np.zeros(6))
    assert isinstance(bounds, rw.TorqueBounds)
    assert bounds.lower is bounds[0]


def test_beyond_twice_the_no_load_speed_the_envelope_is_the_voltage_lines_end(robot):
    """A joint back-driven beyond 2 w0 (an impact, a push) leaves no torque within the
    current limit: the envelope is the one torque the voltage line reaches nearest to it,
    -tau_s (1 + w / w0) > tau_s when spun backward, tau_s (1 - w / w0) < -tau_s forward. It
    used to be empty (lower > upper), and the HQP's torque rows refused it (a QPError on a
    1 kN push)."""
    act = ActuatorModel(robot)
    n = len(robot.actuated_v)
    tau_s = act.stall_torque
    for ratio in (2.45, 3.0, 10.0):
        for sign in (-1.0, 1.0):
            v = velocity_with_joint_speeds(robot, np.full(n, sign * ratio * NO_LOAD_JOINT_SPEED))
            lo, hi = act.bounds(v)
            point = tau_s * (1 - sign * ratio) if sign > 0 else -tau_s * (1 + sign * ratio)
            np.testing.assert_allclose(lo, point, rtol=1e-12)
            np.testing.assert_allclose(hi, point, rtol=1e-12)
            assert np.all(np.abs(point) > tau_s)  # beyond the current limit
            np.testing.assert_allclose(act.saturate(np.zeros(n), v), point, rtol=1e-12)
    # At exactly 2 w0 the two windows touch: the stall torque, braking.
    v = velocity_with_joint_speeds(robot, np.full(n, -2.0 * NO_LOAD_JOINT_SPEED))
    lo, hi = act.bounds(v)
    np.testing.assert_allclose(lo, tau_s, rtol=1e-12)
    np.testing.assert_allclose(hi, tau_s, rtol=1e-12)
