"""Legged references (raven_wbc.references.balance): balance and the vertical-jump state machine.

The jump's phases are driven here by synthetic robot states (no simulation): a standing
solo12, the same robot moving straight up, lifted, in the air, landed elsewhere.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from raven_wbc.controllers.base import RobotState
from raven_wbc.core.contact import ContactState, FootContact, initial_contact
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import ConfigError, RavenError
from raven_wbc.references.balance import LEGGED_TASKS, BalanceReference
from raven_wbc.references.jump import JUMP_PHASES, JumpSpec, VerticalJumpReference
from raven_wbc.robots.erd import load_robot

SPEC = JumpSpec(stand=0.1, speed=0.6, push_height=0.05)


@pytest.fixture(scope="module")
def solo() -> RobotModel:
    return load_robot("solo12", visuals=False)


def com_of(robot: RobotModel, q: np.ndarray, v: np.ndarray | None = None):
    data = robot.model.createData()
    if v is None:
        return pin.centerOfMass(robot.model, data, q).copy(), None
    pin.centerOfMass(robot.model, data, q, v)
    return data.com[0].copy(), data.vcom[0].copy()


def standing(robot: RobotModel, q: np.ndarray | None = None) -> ContactState:
    return initial_contact(robot, robot.q0 if q is None else q, "TIP")


def flying(robot: RobotModel) -> ContactState:
    return ContactState(tuple(FootContact() for _ in robot.feet))


def rising(robot: RobotModel, speed: float) -> np.ndarray:
    """A velocity translating the whole robot straight up at ``speed`` (world z)."""
    v = np.zeros(robot.nv)
    rotation = pin.Quaternion(robot.q0[3:7]).toRotationMatrix()
    v[:3] = rotation.T @ np.array([0.0, 0.0, speed])  # base linear velocity is local
    return v


def at_rest(robot: RobotModel, contact: ContactState | None = None) -> RobotState:
    return RobotState(robot.q0.copy(), np.zeros(robot.nv), contact or standing(robot))


def assert_at_rest(refs: dict, com: np.ndarray, reference: BalanceReference) -> None:
    np.testing.assert_allclose(refs["com"].position, com, atol=1e-12)
    np.testing.assert_allclose(refs["com_xy"].position, com[:2], atol=1e-12)
    np.testing.assert_allclose(refs["com_z"].position, [com[2]], atol=1e-12)
    np.testing.assert_array_equal(refs["base_orientation"].position, reference.rpy0)
    np.testing.assert_array_equal(refs["posture"].position, reference.posture0)
    for name in LEGGED_TASKS:
        assert not refs[name].velocity.any(), name
        assert not refs[name].acceleration.any(), name


# ---------------------------------------------------------------------- balance
def test_balance_holds_the_initial_com_orientation_and_posture(solo: RobotModel) -> None:
    ref = BalanceReference(solo, solo.q0)
    com0, _ = com_of(solo, solo.q0)
    np.testing.assert_allclose(ref.com0, com0, atol=1e-15)
    data = solo.model.createData()
    pin.framesForwardKinematics(solo.model, data, solo.q0)
    rpy = pin.rpy.matrixToRpy(data.oMf[solo.frame_id("base_link")].rotation)
    np.testing.assert_allclose(ref.rpy0, rpy, atol=1e-15)
    np.testing.assert_array_equal(ref.posture0, solo.q0[solo.actuated_q])
    assert ref.posture0.shape == (12,)
    refs = ref(0.0, at_rest(solo))
    assert set(refs) == set(LEGGED_TASKS)
    assert_at_rest(refs, com0, ref)
    assert ref.contact_plan(0.0, at_rest(solo)) is None
    # the references ignore the state (a push is unknown to them) and the time
    q = solo.q0.copy()
    q[:3] += [0.02, -0.01, 0.03]
    moved = RobotState(q, np.ones(solo.nv), flying(solo))
    assert_at_rest(ref(3.0, moved), com0, ref)
    assert ref.phase == "STAND"


def test_balance_of_another_configuration(solo: RobotModel) -> None:
    q = solo.q0.copy()
    q[solo.actuated_q] += 0.1
    ref = BalanceReference(solo, q)
    np.testing.assert_allclose(ref.com0, com_of(solo, q)[0], atol=1e-15)
    np.testing.assert_array_equal(ref.posture0, q[solo.actuated_q])
    assert np.abs(ref.com0 - com_of(solo, solo.q0)[0]).max() > 1e-3


# ---------------------------------------------------------------------- jump spec
def test_jump_spec_defaults_and_acceleration() -> None:
    spec = JumpSpec()
    assert (spec.stand, spec.speed, spec.push_height) == (0.1, 0.6, 0.05)
    assert spec.acceleration == pytest.approx(0.6**2 / (2 * 0.05))
    assert JumpSpec(stand=0.0, speed=1.0, push_height=0.2).acceleration == pytest.approx(2.5)
    # the push reaches v* after rising h: v*^2 = 2 a h
    assert math.sqrt(2 * spec.acceleration * spec.push_height) == pytest.approx(spec.speed)


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"stand": -0.1}, "stand"),
        ({"stand": math.nan}, "stand"),
        ({"stand": math.inf}, "stand"),
        ({"speed": 0.0}, "speed"),
        ({"speed": -0.5}, "speed"),
        ({"speed": math.nan}, "speed"),
        ({"push_height": 0.0}, "push_height"),
        ({"push_height": -0.05}, "push_height"),
        ({"push_height": math.inf}, "push_height"),
    ],
)
def test_jump_spec_rejects_bad_values(kwargs: dict, word: str) -> None:
    with pytest.raises(ConfigError, match=word) as err:
        JumpSpec(**kwargs)
    assert isinstance(err.value, RavenError)


# ---------------------------------------------------------------------- jump machine
def test_jump_stands_then_pushes_with_constant_acceleration(solo: RobotModel) -> None:
    ref = VerticalJumpReference(solo, solo.q0, SPEC)
    com0 = ref.com0
    refs = ref(0.05, at_rest(solo))
    assert ref.phase == "STAND"
    assert_at_rest(refs, com0, ref)
    assert ref.contact_plan(0.05, at_rest(solo)) is None

    ref(0.1, at_rest(solo))
    assert ref.phase == "PUSH"
    assert ref.phase_times["PUSH"] == pytest.approx(0.1)
    a = SPEC.speed**2 / (2 * SPEC.push_height)  # 3.6 m/s^2
    tt = 0.05
    refs = ref(0.1 + tt, at_rest(solo))
    assert ref.phase == "PUSH"
    np.testing.assert_allclose(refs["com"].position, com0 + [0, 0, 0.5 * a * tt**2], atol=1e-12)
    np.testing.assert_allclose(refs["com"].velocity, [0, 0, a * tt], atol=1e-12)
    np.testing.assert_allclose(refs["com"].acceleration, [0, 0, a], atol=1e-12)
    np.testing.assert_allclose(refs["com_z"].acceleration, [a], atol=1e-12)
    np.testing.assert_allclose(refs["com_z"].velocity, [a * tt], atol=1e-12)
    np.testing.assert_allclose(refs["com_xy"].position, com0[:2], atol=1e-12)
    assert not refs["com_xy"].velocity.any() and not refs["com_xy"].acceleration.any()
    np.testing.assert_array_equal(refs["base_orientation"].position, ref.rpy0)
    np.testing.assert_array_equal(refs["posture"].position, ref.posture0)
    assert ref.contact_plan(0.15, at_rest(solo)) is None  # measured contacts while pushing
    # the push's reference reaches v* exactly when it has risen h
    t_star = SPEC.speed / a
    refs = ref(0.1 + t_star, at_rest(solo))
    np.testing.assert_allclose(refs["com"].velocity[2], SPEC.speed, rtol=1e-12)
    np.testing.assert_allclose(refs["com"].position[2] - com0[2], SPEC.push_height, rtol=1e-12)


def test_jump_releases_at_take_off_speed(solo: RobotModel) -> None:
    ref = VerticalJumpReference(solo, solo.q0, SPEC)
    ref(0.1, at_rest(solo))
    assert ref.phase == "PUSH"
    contact = standing(solo)
    slow = RobotState(solo.q0, rising(solo, 0.99 * SPEC.speed), contact)
    assert com_of(solo, slow.q, slow.v)[1][2] == pytest.approx(0.99 * SPEC.speed, rel=1e-12)
    ref(0.2, slow)
    assert ref.phase == "PUSH"
    # v* itself (a hair above it: the CoM speed is a sum over the bodies, rounded)
    fast = RobotState(solo.q0, rising(solo, SPEC.speed * (1 + 1e-12)), contact)
    refs = ref(0.21, fast)
    assert ref.phase == "RELEASE"
    assert ref.phase_times["RELEASE"] == pytest.approx(0.21)
    plan = ref.contact_plan(0.21, fast)
    assert plan is not None and len(plan.feet) == len(solo.feet)
    assert not plan.in_contact
    assert all(not f.active for f in plan.feet)
    # ballistic CoM: the reference is the CoM itself, no correction; legs to the posture
    com, vcom = com_of(solo, fast.q, fast.v)
    np.testing.assert_allclose(refs["com"].position, com, atol=1e-12)
    np.testing.assert_allclose(refs["com"].velocity, vcom, atol=1e-12)
    np.testing.assert_allclose(refs["com_z"].velocity, [SPEC.speed], rtol=1e-9)
    assert not refs["com"].acceleration.any()
    np.testing.assert_array_equal(refs["posture"].position, ref.posture0)
    # the measured contact still holds: stays RELEASE (the plan keeps every foot in FLIGHT)
    ref(0.22, fast)
    assert ref.phase == "RELEASE"


def test_jump_releases_after_rising_the_push_height(solo: RobotModel) -> None:
    ref = VerticalJumpReference(solo, solo.q0, SPEC)
    ref(0.1, at_rest(solo))
    q = solo.q0.copy()
    q[2] += 0.9 * SPEC.push_height
    ref(0.2, RobotState(q, np.zeros(solo.nv), standing(solo)))
    assert ref.phase == "PUSH"
    q[2] = solo.q0[2] + SPEC.push_height + 1e-9
    ref(0.21, RobotState(q, np.zeros(solo.nv), standing(solo)))
    assert ref.phase == "RELEASE"


def test_jump_flight_and_landing(solo: RobotModel) -> None:
    ref = VerticalJumpReference(solo, solo.q0, SPEC)
    ref(0.1, at_rest(solo))
    ref(0.2, RobotState(solo.q0, rising(solo, 1.01 * SPEC.speed), standing(solo)))
    assert ref.phase == "RELEASE"
    q_air = solo.q0.copy()
    q_air[2] += 0.06
    air = RobotState(q_air, rising(solo, 0.3), flying(solo))
    refs = ref(0.25, air)
    assert ref.phase == "FLIGHT"
    assert ref.contact_plan(0.25, air) is None
    com, vcom = com_of(solo, air.q, air.v)
    np.testing.assert_allclose(refs["com"].position, com, atol=1e-12)
    np.testing.assert_allclose(refs["com"].velocity, vcom, atol=1e-12)
    np.testing.assert_array_equal(refs["posture"].position, ref.posture0)
    ref(0.3, air)
    assert ref.phase == "FLIGHT"
    # touchdown 3 cm forward, 1 cm to the left of the take-off point, feet bent lower
    q_land = solo.q0.copy()
    q_land[:3] += [0.03, 0.01, -0.02]
    landed = RobotState(q_land, np.zeros(solo.nv), standing(solo, q_land))
    refs = ref(0.35, landed)
    assert ref.phase == "LANDING"
    com_land, _ = com_of(solo, q_land)
    target = np.array([com_land[0], com_land[1], ref.com0[2]])
    assert_at_rest(refs, target, ref)
    assert ref.contact_plan(0.35, landed) is None
    # standing height held, not the landing height
    assert refs["com_z"].position[0] == pytest.approx(com_land[2] + 0.02, abs=1e-12)
    # never back: airborne or early times keep LANDING, with the same target
    refs = ref(0.0, air)
    assert ref.phase == "LANDING"
    assert_at_rest(refs, target, ref)
    times = [ref.phase_times[p] for p in JUMP_PHASES]
    assert times == sorted(times) and times == pytest.approx([0.0, 0.1, 0.2, 0.25, 0.35])
    ref.reset()
    assert ref.phase == "STAND" and ref.phase_times == {"STAND": 0.0}
    assert_at_rest(ref(0.0, at_rest(solo)), ref.com0, ref)


def test_jump_losing_contact_while_pushing_is_flight(solo: RobotModel) -> None:
    ref = VerticalJumpReference(solo, solo.q0, SPEC)
    ref(0.1, at_rest(solo))
    ref(0.12, RobotState(solo.q0, np.zeros(solo.nv), flying(solo)))
    assert ref.phase == "FLIGHT"
    assert "RELEASE" not in ref.phase_times


def test_jump_stand_ignores_a_lost_contact_and_the_take_off_speed(solo: RobotModel) -> None:
    ref = VerticalJumpReference(solo, solo.q0, SPEC)
    ref(0.05, RobotState(solo.q0, rising(solo, 2.0), flying(solo)))
    assert ref.phase == "STAND"
    assert ref.contact_plan(0.05, at_rest(solo)) is None
