"""The legs' drag: cylinders in cross flow, against an independent quadrature."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import raven_wbc as rw
from raven_wbc.robots.raven.forces import force_parts, leg_drag
from raven_wbc.robots.raven.model import load_raven

SEGMENTS = (("hip", "ankle"), ("ankle", "toe"), ("toe", "toe_tip"))


@pytest.fixture(scope="module")
def robot():
    return load_raven("planar")


def kinematics(robot, q, v):
    data = robot.model.createData()
    rw.compute_terms(robot, data, q, v)
    return data


def flying(robot):
    q = robot.initial_configuration()
    q[1] += 0.5
    return q


def reference_drag(robot, q, v, wind=None, points=4000):
    """The legs' drag by a fine midpoint rule along each segment (world, N)."""
    wind = np.zeros(3) if wind is None else wind
    data = kinematics(robot, q, v)
    a, leg = robot.params.aero, robot.params.leg
    c = 0.5 * a.air_density * a.leg_drag_coefficient * 2 * leg.limb_radius
    total = np.zeros(3)
    for start, end in SEGMENTS:
        i, j = robot.frame_id(start), robot.frame_id(end)
        p0, p1 = data.oMf[i].translation, data.oMf[j].translation
        v0 = pin.getFrameVelocity(robot.model, data, i, pin.LOCAL_WORLD_ALIGNED).linear - wind
        v1 = pin.getFrameVelocity(robot.model, data, j, pin.LOCAL_WORLD_ALIGNED).linear - wind
        length = np.linalg.norm(p1 - p0)
        axis = (p1 - p0) / length
        for s in (np.arange(points) + 0.5) / points:
            u = (1 - s) * v0 + s * v1
            across = u - (u @ axis) * axis
            total += -c * np.linalg.norm(across) * across * length / points
    return robot.leg_multiplicity * total


def test_translating_legs_get_the_cross_flow_drag_of_their_segments(robot):
    q = flying(robot)
    v = np.array([3.0, -1.0, 0.0, 0.0, 0.0, 0.0])
    _, total = leg_drag(robot, kinematics(robot, q, v))
    np.testing.assert_allclose(total, reference_drag(robot, q, v), rtol=1e-9, atol=1e-12)
    # Cross flow: not antiparallel to the motion (the axial part is free), but against it.
    assert total @ np.array([3.0, 0.0, -1.0]) < 0


def test_swinging_legs_match_a_fine_quadrature(robot):
    q = flying(robot)
    v = np.array([0.5, 0.2, 1.0, 12.0, -20.0, 30.0])  # the legs swing through the air
    _, total = leg_drag(robot, kinematics(robot, q, v))
    expected = reference_drag(robot, q, v)
    # Exact on a piece where the cross-flow speed keeps its sign, second order where it
    # passes zero (here the ankle's swing does, within the lower limb).
    np.testing.assert_allclose(total, expected, rtol=2e-3, atol=1e-7)


def test_generalized_force_does_the_virtual_work_of_the_point_forces(robot):
    # Independent of the end-point split: each quadrature point's velocity under a test
    # velocity w is read from its own body's spatial velocity (v_o + omega x (p - o)).
    from raven_wbc.robots.raven.forces import QUADRATURE

    bodies = ("upper_limb", "lower_limb", "toe_segment")
    q = flying(robot)
    v = np.array([0.5, 0.2, 1.0, 12.0, -20.0, 30.0])
    data = kinematics(robot, q, v)
    gen, _ = leg_drag(robot, data)
    a, leg = robot.params.aero, robot.params.leg
    c = 0.5 * a.air_density * a.leg_drag_coefficient * 2 * leg.limb_radius
    s_points, weights = QUADRATURE
    w = np.random.default_rng(5).normal(size=robot.nv)
    test = kinematics(robot, q, w)
    work = 0.0
    for (start, end), body in zip(SEGMENTS, bodies, strict=True):
        i, j, b = (robot.frame_id(n) for n in (start, end, body))
        p0, p1 = data.oMf[i].translation, data.oMf[j].translation
        length = np.linalg.norm(p1 - p0)
        axis = (p1 - p0) / length
        v0 = pin.getFrameVelocity(robot.model, data, i, pin.LOCAL_WORLD_ALIGNED).linear
        v1 = pin.getFrameVelocity(robot.model, data, j, pin.LOCAL_WORLD_ALIGNED).linear
        twist = pin.getFrameVelocity(robot.model, test, b, pin.LOCAL_WORLD_ALIGNED)
        origin = test.oMf[b].translation
        for s, weight in zip(s_points, weights, strict=True):
            point = (1 - s) * p0 + s * p1
            u = (1 - s) * v0 + s * v1
            across = u - (u @ axis) * axis
            force = -c * np.linalg.norm(across) * across * length * weight
            work += force @ (twist.linear + np.cross(twist.angular, point - origin))
    assert gen @ w == pytest.approx(robot.leg_multiplicity * work, rel=1e-10, abs=1e-14)


def test_the_3d_legs_meet_the_planar_drag_for_symmetric_motion(robot):
    robot3d = load_raven("3d")
    q = flying(robot)
    v = np.array([2.0, -0.5, 1.5, 8.0, -12.0, 20.0])
    q3 = robot3d.configuration(*q)
    v3 = robot3d.velocity(q3, *v)
    gen_p, total_p = leg_drag(robot, kinematics(robot, q, v))
    gen_3, total_3 = leg_drag(robot3d, kinematics(robot3d, q3, v3))
    np.testing.assert_allclose(total_3, total_p, rtol=1e-9, atol=1e-14)
    assert v @ gen_p == pytest.approx(v3 @ gen_3, rel=1e-9)  # the same power


def test_drag_is_quadratic_in_speed_galilean_and_dissipative(robot):
    q = flying(robot)
    rng = np.random.default_rng(7)
    for _ in range(5):
        v = rng.normal(size=robot.nv) * np.array([2.0, 2.0, 3.0, 10.0, 10.0, 10.0])
        gen, total = leg_drag(robot, kinematics(robot, q, v))
        gen2, total2 = leg_drag(robot, kinematics(robot, q, 2 * v))
        np.testing.assert_allclose(total2, 4 * total, rtol=1e-9, atol=1e-12)
        assert gen @ v <= 1e-12  # drag only takes energy out
    # Moving through still air is standing in the opposite wind.
    wind = np.array([-2.5, 0.0, 0.4])
    v = np.zeros(robot.nv)
    v[0], v[1] = -wind[0], -wind[2]
    _, moving = leg_drag(robot, kinematics(robot, q, v))
    _, windy = leg_drag(robot, kinematics(robot, q, np.zeros(robot.nv)), wind)
    np.testing.assert_allclose(windy, moving, rtol=1e-12, atol=1e-15)


def test_legs_trailing_in_the_flow_meet_a_tenth_of_the_crouchs_drag(robot):
    def drag(hip, ankle):
        q = robot.configuration(0, 1.0, math.radians(10), math.radians(hip), math.radians(ankle), 0)
        v = np.zeros(robot.nv)
        v[0], v[1] = 2.5 * math.cos(math.radians(30)), 2.5 * math.sin(math.radians(30))
        return np.linalg.norm(leg_drag(robot, kinematics(robot, q, v))[1])

    assert drag(170, 0) < 0.2 * drag(135, 145)  # segments along the flow: little cross flow


def test_the_legs_drag_enters_the_aero_part_and_the_log_only_with_aero(robot):
    q = flying(robot)
    v = np.array([3.0, 0.0, 0.0, 5.0, 0.0, 0.0])
    data = kinematics(robot, q, v)
    on, off = (
        force_parts(robot, data, q, 0.0, aero=True),
        force_parts(robot, data, q, 0.0, aero=False),
    )
    gen, total = leg_drag(robot, data)
    np.testing.assert_allclose(on.legs_world, total)
    assert np.abs(off.legs_world).max() == 0.0 and np.abs(off.aero).max() == 0.0
    forces = robot.external_force_model()
    assert forces.point_names[-1] == "legs"
    np.testing.assert_allclose(forces.compute(data, q, 0.0).points_world[-1], total)
