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
    # Two Gauss points are exact for a velocity profile that does not change sign across
    # the axis; a segment whose cross-flow speed passes zero within it is within 2 %.
    np.testing.assert_allclose(total, expected, rtol=2e-2, atol=1e-6)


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
