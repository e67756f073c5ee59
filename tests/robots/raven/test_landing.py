"""The landing after a hop: the CoM's path to rest, the feet's placement, the state machine
that follows the simulator's touchdowns, the landing summary, and the ``height_jump`` run."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from raven_wbc.controllers.base import RobotState
from raven_wbc.core.contact import ContactState, FootContact, initial_contact
from raven_wbc.core.feet import Element
from raven_wbc.core.values import GRAVITY
from raven_wbc.exceptions import ConfigError
from raven_wbc.experiments.behaviour import behaviour
from raven_wbc.experiments.run import run
from raven_wbc.robots.raven.landing import (
    PLACEMENT_ANKLE_RANGE,
    LandingSpec,
    placement_posture,
    settle_profile,
)
from raven_wbc.robots.raven.landing_summary import LASTING_TOUCHDOWN_S, landing_metrics
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.robots.raven.takeoff import TakeoffReference, TakeoffSpec


@pytest.fixture(scope="module")
def robot():
    return load_raven("planar")


# ------------------------------------------------------------------ the path to rest
@pytest.mark.parametrize(("e0", "v0"), [(0.1, -1.8), (-0.13, 1.3), (0.0, 0.5), (0.02, 0.0)])
def test_settle_profile_starts_at_the_touchdown_and_comes_to_rest(e0, v0):
    tau = 0.1
    e, de, dde = settle_profile(np.array(e0), np.array(v0), tau, 0.0)
    assert e == pytest.approx(e0) and de == pytest.approx(v0)
    assert dde == pytest.approx(-(2.0 * v0 + e0 / tau) / tau)
    h = 1e-6
    for s in (0.01, 0.05, 0.2):  # its rates are the derivatives of its position
        e_p, de_p, _ = settle_profile(np.array(e0), np.array(v0), tau, s + h)
        e_m, de_m, _ = settle_profile(np.array(e0), np.array(v0), tau, s - h)
        _, de_s, dde_s = settle_profile(np.array(e0), np.array(v0), tau, s)
        assert (e_p - e_m) / (2 * h) == pytest.approx(de_s, abs=1e-6)
        assert (de_p - de_m) / (2 * h) == pytest.approx(dde_s, abs=1e-4)
    path = [
        float(settle_profile(np.array(e0), np.array(v0), tau, s)[0]) for s in np.linspace(0, 2, 400)
    ]
    assert abs(path[-1]) < 1e-6 * (1 + abs(e0) + abs(v0))
    crossings = sum(1 for a, b in zip(path[:-1], path[1:], strict=True) if a * b < 0)
    assert crossings <= 1  # critically damped: no oscillation


def test_settle_profile_of_a_capture_landing_is_a_plain_decay():
    """Landed v tau behind the rest point, the path decays exponentially at rate 1/tau."""
    tau, v0 = 0.1, 1.3
    for s in (0.0, 0.05, 0.3):
        e, de, _ = settle_profile(np.array(-v0 * tau), np.array(v0), tau, s)
        assert e == pytest.approx(-v0 * tau * math.exp(-s / tau))
        assert de == pytest.approx(v0 * math.exp(-s / tau))


# ------------------------------------------------------------------ the feet's placement
def foot_geometry(robot, q):
    data = robot.model.createData()
    pin.centerOfMass(robot.model, data, q)
    pin.framesForwardKinematics(robot.model, data, q)
    foot = robot.feet[0]
    joint = data.oMf[foot.points[0][1]].translation
    tip = data.oMf[foot.toe_tip_frame].translation
    return joint, tip, data.com[0]


@pytest.mark.parametrize("speed", [0.0, 0.5, 1.0])
@pytest.mark.parametrize("pitch_deg", [10.0, 0.0, -5.0])
def test_placement_lays_the_foot_flat_at_the_capture_point(robot, speed, pitch_deg):
    q = robot.q0.copy()
    q[1] += 0.2
    q[2] = math.radians(pitch_deg)
    hip, ankle = placement_posture(robot, robot.model.createData(), q, speed)
    foot = robot.feet[0]
    q[foot.hip_q], q[foot.ankle_q], q[foot.toe_q] = hip, ankle, 0.0
    joint, tip, com = foot_geometry(robot, q)
    assert joint[2] == pytest.approx(tip[2], abs=1e-9)  # the toe at rest lies flat
    middle = 0.5 * (joint + tip)
    height = com[2] - middle[2]
    ahead = speed * math.sqrt(height / GRAVITY)
    lo, hi = PLACEMENT_ANKLE_RANGE
    if lo < ankle < hi:
        assert middle[0] - com[0] == pytest.approx(ahead, abs=2e-4)
    else:  # clipped to the reachable range: the nearest end
        assert ankle in (lo, hi)


def test_placement_reaches_further_for_faster_landings_and_clips(robot):
    q = robot.q0.copy()
    ankles = [placement_posture(robot, robot.model.createData(), q, s)[1] for s in (0.2, 0.6, 1.0)]
    assert ankles[0] > ankles[1] > ankles[2]  # a straighter leg reaches further ahead
    assert (
        placement_posture(robot, robot.model.createData(), q, 50.0)[1] == (PLACEMENT_ANKLE_RANGE[0])
    )


# ------------------------------------------------------------------ the spec
def test_landing_spec_takes_numpy_numbers():
    spec = LandingSpec(settle_s=np.float32(0.2), posture=(np.int64(4), 1.0))
    assert spec.settle_s == pytest.approx(0.2)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"settle_s": 0.001}, "settle_s"),
        ({"settle_s": math.nan}, "settle_s"),
        ({"rest_height": -0.1}, "rest_height"),
        ({"rest_speed": 0.0}, "rest_speed"),
        ({"posture": (1.0, math.inf)}, "posture"),
        ({"settle_s": "x"}, "settle_s"),  # values of the wrong type: ConfigError, not TypeError
        ({"rest_height": "1"}, "rest_height"),
        ({"rest_speed": None}, "rest_speed"),
        ({"posture": 5}, "posture"),
        ({"posture": ("a", "b")}, "posture"),
    ],
)
def test_landing_spec_refuses_bad_values(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        LandingSpec(**kwargs)


def test_hop_table_is_validated():
    hop = behaviour("hop")
    spec = hop.parse({"speed_mps": 2.0, "settle_s": 0.2, "landing_posture_deg": [215, 90]})
    assert spec.takeoff.speed == 2.0 and spec.landing.settle_s == 0.2
    assert spec.landing.posture == pytest.approx((math.radians(215), math.radians(90)))
    with pytest.raises(ConfigError, match="settle"):
        hop.parse({"settle": 0.2})
    with pytest.raises(ConfigError, match="legs must be 'push'"):
        hop.check(load_raven("planar"), hop.parse({"legs": "hold"}))
    with pytest.raises(ConfigError, match=r"\[hop\] speed_mps must be a number"):  # its table
        hop.parse({"speed_mps": "x"})
    planar = load_raven("planar")
    hop.check(planar, spec)  # within the joints' ranges
    for posture, word in (
        ([1e6, 90], r"hip angle 1e\+06 deg is outside .*\[60, 300\]"),
        ([215, 170], r"ankle angle 170 deg is outside .*\[0, 160\]"),
    ):
        with pytest.raises(ConfigError, match=word):
            hop.check(planar, hop.parse({"landing_posture_deg": posture}))


# ------------------------------------------------------------------ the state machine
def landing_reference(robot, q0):
    return TakeoffReference(
        robot, TakeoffSpec(speed=2.0, angle_deg=50.0), q0, landing=LandingSpec()
    )


def test_the_landing_follows_the_touchdowns(robot):
    q0 = robot.q0.copy()
    ref = landing_reference(robot, q0)
    q = q0.copy()
    q[1] += 0.2
    v = np.zeros(robot.nv)
    v[0], v[1] = 1.0, -1.5  # falling forward
    air = ContactState((FootContact(),))
    refs = ref(0.3, RobotState(q, v, air))
    assert ref.phase == "FLIGHT"  # a run that starts in the air flies
    expected = placement_posture(robot, robot.model.createData(), q, float(v[0]))
    np.testing.assert_allclose(refs["posture"].position, expected)  # reaching for the ground
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    tip = data.oMf[robot.feet[0].toe_tip_frame].translation.copy()
    on_tip = ContactState((FootContact(frozenset({Element.TIP}), {Element.TIP: tip}),))
    ref(0.31, RobotState(q, v, on_tip))
    assert ref.phase == "FLIGHT"  # the light toe's tip alone does not carry the body
    flat = initial_contact(robot, q, "FLAT")
    refs = ref(0.32, RobotState(q, v, flat))
    assert ref.phase == "LANDING" and ref.phase_times["LANDING"] == 0.32
    pin.centerOfMass(robot.model, data, q)
    np.testing.assert_allclose(refs["com_x"].position, data.com[0][0])  # the path starts here
    np.testing.assert_allclose(refs["com_x"].velocity, v[0], atol=1e-12)
    rising = v.copy()
    rising[1] = 0.5
    ref(0.35, RobotState(q, rising, air))
    assert ref.phase == "FLIGHT"  # a bounce
    refs = ref(0.36, RobotState(q, v, air))  # falling again: reach for the ground
    np.testing.assert_allclose(
        refs["posture"].position, placement_posture(robot, data, q, float(v[0]))
    )
    refs = ref(0.4, RobotState(q, v, flat))
    assert ref.phase == "LANDING"
    assert ref.touchdown_times == [0.32, 0.4]  # every landing touchdown
    assert ref.phase_times["FLIGHT"] == 0.3 and ref.phase_times["LANDING"] == 0.32  # first ones
    np.testing.assert_allclose(refs["com_x"].velocity, v[0], atol=1e-12)  # a new path


def test_reset_forgets_the_previous_landing(robot):
    """A run after reset() is the run of a new reference: a touchdown while the CoM still
    rises (no reaching tick before it) lands with the initial posture, not the last run's."""
    q0 = robot.q0.copy()
    q = q0.copy()
    q[1] += 0.2
    air = ContactState((FootContact(),))
    flat = initial_contact(robot, q, "FLAT")
    fall, rise = np.zeros(robot.nv), np.zeros(robot.nv)
    fall[0], fall[1] = 1.0, -1.5
    rise[0], rise[1] = 1.0, 0.5

    def rising_touchdown(ref):
        ref(0.30, RobotState(q, rise, air))
        return ref(0.31, RobotState(q, rise, flat))

    fresh = rising_touchdown(landing_reference(robot, q0))
    used = landing_reference(robot, q0)
    used(0.30, RobotState(q, fall, air))
    used(0.32, RobotState(q, fall, flat))
    used.reset()
    assert used.touchdown_times == [] and used.phase == "PUSH"
    again = rising_touchdown(used)
    assert used.phase == "LANDING"
    np.testing.assert_array_equal(again["posture"].position, fresh["posture"].position)
    np.testing.assert_array_equal(again["posture"].position, used.posture0)


def test_without_a_landing_the_take_off_flies_on(robot):
    q0 = robot.q0.copy()
    ref = TakeoffReference(robot, TakeoffSpec(), q0)
    q = q0.copy()
    q[1] += 0.2
    v = np.zeros(robot.nv)
    ref(0.3, RobotState(q, v, ContactState((FootContact(),))))
    ref(0.4, RobotState(q, v, initial_contact(robot, q, "FLAT")))
    assert ref.phase == "FLIGHT"


# ------------------------------------------------------------------ the run
@pytest.fixture(scope="module")
def height_jump():
    return run("height_jump", verify=True)


def test_height_jump_takes_off_flies_and_lands_within_its_limits(height_jump):
    metrics = height_jump.summary.metrics
    off, landing = metrics.takeoff, metrics.landing
    assert off.took_off and off.torque_limit_excess_Nm == 0.0
    assert landing.landed and landing.touchdown_time_s > off.takeoff_time_s
    assert landing.apex_height_m > 0.2
    assert landing.flight_time_s == pytest.approx(landing.touchdown_time_s - off.takeoff_time_s)
    assert landing.torque_limit_excess_Nm < 1e-9  # the envelope holds through the landing
    assert landing.joint_limit_excess_deg < 1e-9
    assert height_jump.summary.relaxed_ticks == 0
    phases = {t[1].reference_phase for t in height_jump.ticks}
    assert {"PUSH", "RELEASE", "FLIGHT", "LANDING"} <= phases


@pytest.mark.xfail(
    strict=True,
    reason="the planar robot on one foot has 3 degrees of freedom and 2 motors (the toe is "
    "passive): the landing holds the pitch and the CoM height, and the forward motion it "
    "leaves free carries the body over the toe tip onto its nose",
)
def test_height_jump_comes_to_rest_on_its_feet(height_jump):
    landing = height_jump.summary.metrics.landing
    assert landing.at_rest and not height_jump.summary.fell and not landing.body_touched


def touchdown_figures(run, touchdown_time):
    """(feet's middles ahead of the CoM, capture point ahead) recomputed with Pinocchio from
    the logged q and v just before ``touchdown_time`` (m)."""
    robot, log = run.robot, run.log
    k = int(np.searchsorted(log.t, touchdown_time)) - 1
    data = robot.model.createData()
    pin.centerOfMass(robot.model, data, log.q[k], log.v[k])
    pin.updateFramePlacements(robot.model, data)
    middles = [
        0.5 * (data.oMf[f.points[0][1]].translation + data.oMf[f.toe_tip_frame].translation)
        for f in robot.feet
    ]
    feet = np.mean(middles, axis=0)
    com, vcom = data.com[0], data.vcom[0]
    return feet[0] - com[0], vcom[0] * np.sqrt((com[2] - feet[2]) / GRAVITY)


def test_the_touchdown_figures_are_the_flights_last_state(height_jump):
    """The height jump's first touchdown lasts (the foot stays down), so the figures are
    those of the flight's last state before it."""
    landing = height_jump.summary.metrics.landing
    log = height_jump.log
    first = int(np.searchsorted(log.t, landing.touchdown_time_s))
    later = int(np.searchsorted(log.t, landing.touchdown_time_s + 0.01))
    assert all(p not in ("FLIGHT", "FLIGHT_STOP") for p in log.phases()[first:later])  # lasts
    ahead, capture = touchdown_figures(height_jump, landing.touchdown_time_s)
    assert landing.touchdown_feet_ahead_m == pytest.approx(ahead, abs=1e-12)
    assert landing.capture_point_ahead_m == pytest.approx(capture, rel=1e-9)
    assert landing.touchdown_feet_ahead_m > 0.0  # the legs reached forward


def test_a_graze_is_not_the_landings_touchdown():
    """The box jump's first touchdown is a toe tip's 2 ms graze: the figures are read before
    the next touchdown, the one the foot stays down from."""
    jump = run("obstacle_jump")
    landing = jump.summary.metrics.landing
    off = jump.summary.metrics.takeoff.takeoff_time_s
    touchdowns = [e.time_s for e in jump.log.events_of("touchdown") if e.time_s > off]
    lifts = [e.time_s for e in jump.log.events_of("liftoff") if e.time_s > touchdowns[0]]
    assert touchdowns[0] == landing.touchdown_time_s
    assert lifts[0] - touchdowns[0] < LASTING_TOUCHDOWN_S  # the graze
    ahead, capture = touchdown_figures(jump, touchdowns[1])
    assert landing.touchdown_feet_ahead_m == pytest.approx(ahead, abs=1e-12)
    assert landing.capture_point_ahead_m == pytest.approx(capture, rel=1e-9)
    graze_ahead, _ = touchdown_figures(jump, touchdowns[0])
    assert abs(graze_ahead - ahead) > 0.01


def test_a_take_off_that_never_lands_has_no_touchdown_figures():
    flight = run("jumping_takeoff")
    takeoff = flight.summary.metrics.takeoff_time_s
    landing = landing_metrics(flight.robot, flight.log, takeoff, rest_speed=0.05)
    assert not landing.landed
    assert landing.touchdown_feet_ahead_m is None and landing.capture_point_ahead_m is None


@pytest.mark.xfail(
    strict=True,
    reason="the feet land 0.074 m ahead of the CoM, where its 1.35 m/s at 0.24 m of height "
    "needs them 0.21 m ahead: beyond the flat foot's reach too (about 0.16 m at 10 deg of "
    "pitch)",
)
def test_height_jump_lands_its_feet_at_the_capture_point(height_jump):
    landing = height_jump.summary.metrics.landing
    assert landing.touchdown_feet_ahead_m >= 0.9 * landing.capture_point_ahead_m
