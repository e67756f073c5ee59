"""The take-off's release: unload the ground, brake the legs, then fly."""

from __future__ import annotations

import numpy as np
import pytest

from raven_wbc.config import read_toml
from raven_wbc.controllers.base import RobotState
from raven_wbc.core.contact import ContactState, FootContact
from raven_wbc.exceptions import ConfigError
from raven_wbc.experiments.run import run
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.resources import resolve
from raven_wbc.robots.raven.params import RavenParams
from raven_wbc.robots.raven.takeoff import MAX_RELEASE_DELAY_S, TakeoffReference, TakeoffSpec


@pytest.fixture(scope="module")
def start():
    """The planar robot and the paper's crouched start."""
    scenario = Scenario.load("jumping_takeoff")
    robot = scenario.setup.build(None)
    return (robot, *scenario.setup.initial_state(robot))


def released(start, spec: TakeoffSpec, v: np.ndarray) -> tuple[TakeoffReference, RobotState]:
    """A take-off reference put in RELEASE at t = 0.1 s, and the start's state with ``v``."""
    robot, q0, _, contact0 = start
    ref = TakeoffReference(robot, spec, q0)
    ref.phase, ref.phase_times = "RELEASE", {"PUSH": 0.0, "RELEASE": 0.1}
    return ref, RobotState(q0, v, contact0)


def test_release_brakes_the_legs_from_the_release_holds_them_then_flies(start):
    robot, q0, _, contact0 = start
    spec = TakeoffSpec(release_unload_s=0.002, release_brake_s=0.004)
    v = np.zeros(robot.nv)
    v[robot.actuated_v] = [3.0, -20.0]  # the legs still extending at the release
    ref, state = released(start, spec, v)
    for t in (0.1005, 0.1025):  # during the unloading and after it
        braked = ref(t, state)["posture"]
        np.testing.assert_allclose(braked.position, q0[robot.actuated_q])
        np.testing.assert_allclose(braked.velocity, 0.0)
        np.testing.assert_allclose(braked.acceleration, [-750.0, 5000.0])  # -v / tau
    # 5 tau after the unloading the brake holds the legs where they are then
    moved = q0.copy()
    moved[robot.actuated_q] += 0.01
    held = ref(0.1221, RobotState(moved, v, contact0))["posture"]
    np.testing.assert_allclose(held.position, moved[robot.actuated_q])
    np.testing.assert_allclose(held.acceleration, 0.0)
    assert ref(0.13, state)["posture"] is held  # and keeps holding them
    ref.phase = "FLIGHT"
    flying = ref(0.11, state)["posture"]
    np.testing.assert_allclose(flying.position, np.tile(spec.stretch_back, 1))
    np.testing.assert_allclose(flying.acceleration, 0.0)


def test_without_brake_the_release_goes_straight_to_the_flight_posture(start):
    robot = start[0]
    spec = TakeoffSpec(release_brake_s=0.0)
    ref, state = released(start, spec, np.ones(robot.nv))
    posture = ref(0.11, state)["posture"]
    np.testing.assert_allclose(posture.position, np.tile(spec.stretch_back, 1))


def _lighter_body_takeoff(brake_s: float) -> float:
    """Take-off speed (m/s) of the HQP take-off on a body 15 % lighter than it plans with."""
    table = read_toml(resolve("sim", "jumping_takeoff"))
    table["truth"] = {"params": {"body.mass": 0.85 * RavenParams().body.mass}}
    table["takeoff"]["release_brake_s"] = brake_s
    scenario = Scenario.from_dict(table, source=str(resolve("sim", "jumping_takeoff")))
    metrics = run(scenario).summary.metrics
    assert metrics.took_off
    return float(metrics.takeoff_speed_mps)


def test_braked_legs_keep_a_lighter_body_within_five_percent():
    """The ankle springs' leftover energy no longer reaches the body through the feet.

    Measured: 2.598 m/s braked, 2.878 m/s with the legs driven straight to the flight
    posture (they keep extending on the ground while the controller plans flight).
    """
    braked, unbraked = _lighter_body_takeoff(0.003), _lighter_body_takeoff(0.0)
    assert braked == pytest.approx(2.5, rel=0.05), braked
    assert unbraked > 1.1 * 2.5, unbraked


@pytest.mark.parametrize(
    "key, bad",
    [
        ("release_brake_s", -0.001),
        ("release_brake_s", 1e-9),  # an acceleration no motor gives
        ("release_brake_s", 0.5),
        ("release_unload_s", -0.001),
        ("release_unload_s", 10.0),  # would never plan flight
        ("push_bounce_s", -0.001),
        ("push_bounce_s", 0.05),  # a flight the summaries call the take-off, taken for a bounce
    ],
)
def test_release_times_come_from_the_scenario_and_are_checked(key, bad):
    table = read_toml(resolve("sim", "jumping_takeoff"))
    table["takeoff"][key] = 0.004
    spec = Scenario.from_dict(table).spec
    assert getattr(spec, key) == 0.004
    table["takeoff"][key] = bad
    with pytest.raises(ConfigError, match=key):
        Scenario.from_dict(table)


def test_release_delay_is_the_toe_joint_rise_over_the_vertical_speed(start):
    """T = h / v_z: zero with no toe deflected or no foot down, None when too slow."""
    robot, q0, _, contact0 = start
    ref = TakeoffReference(robot, TakeoffSpec(), q0)
    state = RobotState(q0, np.zeros(robot.nv), contact0)
    up = np.array([0.0, 0.0, 1.0])
    t1 = ref.release_delay(state, up)
    assert 0.0 < t1 < MAX_RELEASE_DELAY_S  # the crouch's toes are deflected by 25 deg
    assert ref.release_delay(state, 2.0 * up) == pytest.approx(t1 / 2.0, rel=1e-12)
    assert ref.release_delay(state, -up) is None  # falling: the feet would not leave
    assert ref.release_delay(state, up * t1 / MAX_RELEASE_DELAY_S * 0.99) is None  # too slow
    assert ref.predicted_takeoff_speed(0.0, state) == 0.0  # at rest: no take-off to predict
    relaxed = q0.copy()
    for foot in robot.feet:
        relaxed[foot.toe_q] = 0.0
    assert ref.release_delay(RobotState(relaxed, state.v, contact0), up) == 0.0
    flying = ContactState(tuple(FootContact() for _ in contact0.feet))
    assert ref.release_delay(RobotState(q0, state.v, flying), up) == 0.0


def test_unloading_ramps_the_com_acceleration_from_the_push_to_free_flight(start):
    spec = TakeoffSpec(release_unload_s=0.004)
    ref, state = released(start, spec, np.zeros(start[0].nv))
    push = spec.direction * spec.acceleration  # the push's CoM acceleration at the release
    for t, weight in ((0.1, 1.0), (0.101, 0.75), (0.103, 0.25)):
        free = ref.free_flight_acceleration(t, state)
        expected = spec.direction @ (weight * push + (1.0 - weight) * free)
        assert ref(t, state)["along"].acceleration[0] == pytest.approx(expected, rel=1e-9), t
    assert ref(0.1041, state)["along"].acceleration[0] == 0.0  # unloaded: the CoM flies


def test_a_short_loss_of_the_ground_during_the_push_is_a_bounce(start):
    """Feet off for less than push_bounce_s in PUSH: still PUSH (with its push references),
    and back on the ground the count starts again; off for longer: FLIGHT from then. After
    the release, with push_bounce_s = 0, and for a run that starts in the air, the feet
    leaving is the flight at once."""
    robot, q0, _, contact0 = start
    v = np.zeros(robot.nv)
    ground, air = RobotState(q0, v, contact0), RobotState(q0, v, ContactState((FootContact(),)))
    ref = TakeoffReference(robot, TakeoffSpec(push_bounce_s=0.005), q0)
    assert ref.update_phase(0.100, ground) == "PUSH"
    for t in (0.1005, 0.102, 0.1045):
        assert ref.update_phase(t, air) == "PUSH"
    assert ref(0.1045, air)["along"].acceleration[0] > 0  # still pushing
    assert ref.update_phase(0.105, ground) == "PUSH"  # touched down again: a new count
    assert ref.update_phase(0.106, air) == "PUSH"
    assert ref.update_phase(0.1109, air) == "PUSH"
    assert ref.update_phase(0.111, air) == "FLIGHT"
    assert ref.phase_times["FLIGHT"] == 0.106  # the flight began with that loss
    ref.reset()  # forgets the ground: a run that starts in the air flies at once
    assert ref.update_phase(0.0, air) == "FLIGHT"
    at_once = TakeoffReference(robot, TakeoffSpec(push_bounce_s=0.0), q0)
    assert at_once.update_phase(0.1005, air) == "FLIGHT"
    releasing, state = released(start, TakeoffSpec(), v)
    assert releasing.update_phase(0.1005, air) == "FLIGHT"
