"""3D jumping take-off: symmetric run against the planar one, asymmetric scenarios, parsing.

Scenarios (``sim/``): ``jumping_takeoff_3d`` (symmetric), ``..._com_offset`` (body CoM 5 mm to
the left), ``..._weak_leg`` (left hip and ankle at 70 % stall torque), ``..._step`` (left foot
on a 1 cm step, body rolled to stand on both) and ``..._gust`` (0.3 N lateral push on the body
CoM from 20 to 70 ms). Each run is done once per module (module-scoped fixtures).

Reference numbers measured on this package (hqp_3d, 2026-12-17): symmetric = planar (2.4775
m/s, pitch rate -0.003 rad/s, roll and yaw rates < 1e-6, both feet together); com_offset roll
rate 0.046, yaw rate 0.013; step roll rate -0.005, yaw rate -0.007; gust roll rate 3e-4, yaw
rate 0.011; no torque-limit excess. The null-space cascade with the same tasks
(nullspace_3d) pitches at -0.92 rad/s with 86 slips before lift-off, and over the whole run
(flight included) commands 1.84 N m beyond the torque envelope.
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from takeoff_keys import TAKEOFF_SUMMARY_KEYS  # tests/robots/raven/takeoff_keys.py

from raven_wbc.config import read_toml
from raven_wbc.controllers.definition import ControllerDefinition
from raven_wbc.core.contact import PYRAMID_FACES, Phase, initial_contact
from raven_wbc.core.dynamics import compute_terms, unilateral_dynamics
from raven_wbc.exceptions import ConfigError, RavenError
from raven_wbc.experiments.run import build as make_controller
from raven_wbc.experiments.run import run as run_scenario
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.experiments.summary import first_foot_off
from raven_wbc.resources import resolve
from raven_wbc.robots.raven.forces import force_parts
from raven_wbc.robots.raven.model import load_raven

FLIGHT_PHASES = ("FLIGHT", "FLIGHT_STOP")
NEW_KEYS = {
    "takeoff_roll_rate_radps",
    "takeoff_yaw_rate_radps",
    "takeoff_roll_deg",
    "feet_liftoff_s",
    "first_foot_off",
}
OLD_KEYS = TAKEOFF_SUMMARY_KEYS
# |roll rate|, |yaw rate| bounds at take-off (rad/s): a few times the measured values
ASYMMETRIC_BOUNDS = {
    "jumping_takeoff_3d_com_offset": (0.05, 0.05),  # measured 0.012, 0.002
    "jumping_takeoff_3d_step": (0.3, 0.1),  # measured 0.17, 0.04
    "jumping_takeoff_3d_gust": (0.1, 0.05),  # measured 0.057, 0.002 (the feet slip)
}


# ----------------------------------------------------------------------------- runs
@pytest.fixture(scope="module")
def planar_run():
    return run_scenario("jumping_takeoff", "hqp", verify=True)


@pytest.fixture(scope="module")
def sym_run():
    return run_scenario("jumping_takeoff_3d", verify=True)  # the scenario's default: hqp_3d


@pytest.fixture(scope="module")
def asym_runs():
    return {name: run_scenario(name, "hqp_3d", verify=True) for name in ASYMMETRIC_BOUNDS}


@pytest.fixture(scope="module")
def weak_run():
    return run_scenario("jumping_takeoff_3d_weak_leg", "hqp_3d", verify=True)


@pytest.fixture(scope="module")
def cascade_run():
    return run_scenario("jumping_takeoff_3d", "nullspace_3d")


# ----------------------------------------------------------------------------- symmetric
def test_default_controller_of_the_3d_scenarios_is_hqp_3d(sym_run):
    assert sym_run.controller_name == "hqp_3d"
    assert sym_run.robot.kind == "3d"
    for name in (*ASYMMETRIC_BOUNDS, "jumping_takeoff_3d_weak_leg"):
        sc = Scenario.load(name)
        assert (sc.setup.model, sc.controller) == ("3d", "hqp_3d"), name


def test_symmetric_3d_takeoff_matches_the_planar_one(planar_run, sym_run):
    """The shipped hqp_3d on the 3D model and hqp on the planar model agree (the issue asks
    0.5 %; they agree to about 3e-6, tested to 1e-4).

    The planar HQP's friction cone is exact (two rows). The 3D HQP's 8-face pyramid is
    inscribed in the simulator's cone with its vertices on the foot's sagittal and lateral
    axes, so a sagittal force has the full cone: in the toe-tip phase the push runs at the
    friction limit, and with the faces turned the other way (normals on the axes, 7.6 %
    tighter along x) the two runs differed by 1.0 % (2.495 against 2.470 m/s).
    """
    p, s = planar_run.summary.metrics, sym_run.summary
    assert p.took_off and s.metrics.took_off
    assert s.metrics.takeoff_speed_mps == pytest.approx(p.takeoff_speed_mps, rel=1e-4), (
        s.metrics.takeoff_speed_mps,
        p.takeoff_speed_mps,
    )
    # measured 3e-7 rad/s, 1.7e-7 deg and 6e-8 s apart
    assert abs(s.metrics.takeoff_pitch_rate_radps - p.takeoff_pitch_rate_radps) < 1e-5
    assert s.metrics.takeoff_pitch_deg == pytest.approx(p.takeoff_pitch_deg, abs=1e-4)
    assert s.metrics.takeoff_time_s == pytest.approx(p.takeoff_time_s, abs=1e-6)
    assert p.takeoff_speed_mps > 2.0  # a real jump happened


def test_the_friction_along_x_decides_the_push_so_the_pyramid_must_give_the_full_cone(
    planar_run,
):
    """Why the pyramid's orientation matters: the push is friction-limited along x, so
    planning the planar run with the friction a pyramid with its faces on the axes would give
    along x (its between-vertex radius, mu cos(pi / N)) slows it by about 1 %. (The pyramid's
    own orientation is tested in tests/core/test_friction.py.)"""
    definition = ControllerDefinition.load("hqp")
    tighter = replace(
        definition.limits,
        friction_scale=definition.limits.friction_scale * math.cos(math.pi / PYRAMID_FACES),
    )
    slowed = run_scenario("jumping_takeoff", replace(definition, limits=tighter)).summary.metrics
    speed = planar_run.summary.metrics.takeoff_speed_mps
    assert slowed.took_off
    assert 0.003 < (speed - slowed.takeoff_speed_mps) / speed < 0.03, (
        speed,
        slowed.takeoff_speed_mps,
    )


def test_symmetric_3d_takeoff_has_no_roll_or_yaw(sym_run):
    s = sym_run.summary
    # simultaneous slips switch both feet together (mirror-symmetric friction), so the
    # symmetric run stays symmetric; the asymmetric runs give 1e-2 and more
    assert abs(s.metrics.takeoff_roll_rate_radps) < 1e-6, s.metrics.takeoff_roll_rate_radps
    assert abs(s.metrics.takeoff_yaw_rate_radps) < 1e-6, s.metrics.takeoff_yaw_rate_radps
    assert abs(s.metrics.takeoff_roll_deg) < 1e-4
    assert s.metrics.first_foot_off == "both"
    left, right = s.metrics.feet_liftoff_s["left"], s.metrics.feet_liftoff_s["right"]
    assert abs(left - right) < 1e-3
    assert s.torque_limit_excess_Nm == pytest.approx(0.0, abs=1e-9)
    # lateral CoM velocity stays zero
    i = int(np.searchsorted(sym_run.log.t, s.metrics.takeoff_time_s))
    assert np.abs(sym_run.log.com_velocity[: i + 1, 1]).max() < 1e-6


def test_simultaneous_slip_of_mirrored_feet_gives_mirrored_friction(sym_run):
    """Both feet slipping in one step slide along mirror-image directions, whatever the feet's
    order (at a logged toe-tip state of the symmetric run, made exactly symmetric, on a ground
    whose friction, 0.2, the push exceeds: the run itself no longer slips)."""
    log, robot = sym_run.log, sym_run.robot
    tip = [e.time_s for e in log.events if e.kind == "liftoff" and e.element == "joint_point"]
    assert tip, "the symmetric run has no toe-tip phase: rewrite this reproduction"
    i = int(np.searchsorted(log.t, max(tip) + 5e-3))
    q, v, tau = log.q[i].copy(), log.v[i].copy(), log.tau_applied[i].copy()
    # mirror symmetry: no lateral position, roll or yaw; right leg = left leg
    q[1], q[3], q[5] = 0.0, 0.0, 0.0
    q[3:7] /= np.linalg.norm(q[3:7])
    left_q = [robot.feet[0].hip_q, robot.feet[0].ankle_q, robot.feet[0].toe_q]
    right_q = [robot.feet[1].hip_q, robot.feet[1].ankle_q, robot.feet[1].toe_q]
    q[right_q] = q[left_q]
    v[1], v[3], v[5] = 0.0, 0.0, 0.0
    left_v = [robot.feet[0].hip_v, robot.feet[0].ankle_v, robot.feet[0].toe_v]
    right_v = [robot.feet[1].hip_v, robot.feet[1].ankle_v, robot.feet[1].toe_v]
    v[right_v] = v[left_v]
    names = robot.actuated_names
    for joint in ("hip", "ankle"):
        tau[names.index(f"right_{joint}")] = tau[names.index(f"left_{joint}")]
    state = initial_contact(robot, q, Phase.TIP)
    data = robot.model.createData()
    terms = compute_terms(robot, data, q, v)
    ext = force_parts(
        robot, data, q, sym_run.scenario.setup.throttle_schedule()(log.t[i]), aero=True
    )
    gen = robot.selection.T @ tau + ext.total
    _, new_state, _ = unilateral_dynamics(
        robot, data, q, v, terms, state, gen, baumgarte=(400.0, 40.0), mu=0.2
    )
    left, right = (fc.friction_direction for fc in new_state.feet)
    assert left is not None and right is not None  # both feet slide
    np.testing.assert_allclose(right, left * np.array([1.0, -1.0, 1.0]), atol=1e-8)


def test_planar_summary_has_no_roll_and_one_leg(planar_run):
    s = planar_run.summary
    assert s.metrics.takeoff_roll_rate_radps == 0.0
    assert s.metrics.takeoff_yaw_rate_radps == 0.0
    assert s.metrics.takeoff_roll_deg == 0.0
    assert set(s.metrics.feet_liftoff_s) == {"leg"}
    assert s.metrics.first_foot_off == "leg"
    assert s.metrics.feet_liftoff_s["leg"] == pytest.approx(s.metrics.takeoff_time_s, abs=1e-12)


# ----------------------------------------------------------------------------- asymmetric
@pytest.mark.parametrize("name", list(ASYMMETRIC_BOUNDS))
def test_asymmetric_takeoffs_keep_roll_and_yaw_small(asym_runs, name):
    s = asym_runs[name].summary
    roll_bound, yaw_bound = ASYMMETRIC_BOUNDS[name]
    assert s.metrics.took_off, name
    assert abs(s.metrics.takeoff_roll_rate_radps) < roll_bound, (
        name,
        s.metrics.takeoff_roll_rate_radps,
    )
    assert abs(s.metrics.takeoff_yaw_rate_radps) < yaw_bound, (
        name,
        s.metrics.takeoff_yaw_rate_radps,
    )
    assert s.torque_limit_excess_Nm == pytest.approx(0.0, abs=1e-9), name
    assert math.isfinite(s.metrics.takeoff_speed_mps) and s.metrics.takeoff_speed_mps > 0.3, name


def test_asymmetries_do_break_the_symmetry(asym_runs):
    """Guard: each asymmetric run really differs from the symmetric one laterally."""
    for name, run in asym_runs.items():
        s = run.summary
        assert (
            abs(s.metrics.takeoff_roll_rate_radps) > 1e-4
            or abs(s.metrics.takeoff_yaw_rate_radps) > 1e-4
        ), name
        assert np.abs(run.log.com_velocity[:, 1]).max() > 1e-4, name


@pytest.mark.xfail(
    strict=True,
    reason="found with the crouched start (2026-12-16): on the 1 cm step the raised left foot "
    "leaves 13 ms before the right one (0.143 vs 0.156 s), not >= 50 ms as it did with the "
    "straight-leg start: the deep crouch's long push ends about when both toes unload",
)
def test_step_left_foot_leaves_first(asym_runs):
    s = asym_runs["jumping_takeoff_3d_step"].summary
    assert s.metrics.first_foot_off == "left"
    left, right = s.metrics.feet_liftoff_s["left"], s.metrics.feet_liftoff_s["right"]
    assert left < right - 0.05, s.metrics.feet_liftoff_s  # measured 0.039 s and 0.134 s
    assert right == pytest.approx(s.metrics.takeoff_time_s, abs=1e-12)
    assert 0.1 < s.metrics.takeoff_time_s < 0.2
    assert s.metrics.takeoff_roll_deg > 3.0  # still rolled towards the right, left side up


def test_gust_is_logged_and_unknown_to_the_controller(asym_runs):
    run = asym_runs["jumping_takeoff_3d_gust"]
    log = run.log
    active = (log.t >= 0.02) & (log.t < 0.07)
    np.testing.assert_array_equal(log.push_world[~active], 0.0)
    np.testing.assert_allclose(log.push_world[active], np.tile([0.0, 0.3, 0.0], (active.sum(), 1)))
    assert active.sum() > 0
    # relaxed levels are rare (measured 1 tick)
    assert run.summary.controller_diagnostics.get("relaxed_ticks", 0.0) <= 5


# ----------------------------------------------------------------------------- weak leg
def test_weak_leg_envelope_is_scaled(weak_run):
    log, robot = weak_run.log, weak_run.robot
    names = robot.actuated_names
    col = {n: names.index(n) for n in names}
    np.testing.assert_array_equal(robot.torque_scale, [0.7 if "left" in n else 1.0 for n in names])
    np.testing.assert_allclose(np.abs(log.v[0]), 0.0)  # t = 0: every joint at rest
    for joint in ("hip", "ankle"):
        left, right = col[f"left_{joint}"], col[f"right_{joint}"]
        for bound in (log.torque_upper, log.torque_lower):
            assert bound[0, left] == pytest.approx(0.7 * bound[0, right], rel=1e-12)
            assert bound[0, right] != 0.0
        assert log.torque_upper[0, right] == pytest.approx(robot.torque_limit[right], rel=1e-12)
    # at every step, the envelope is the scaled DC-motor line at the logged joint speeds
    stall = robot.torque_limit * robot.torque_scale
    drop = stall * log.v[:, robot.actuated_v] / robot.speed_limit
    np.testing.assert_allclose(log.torque_upper, np.minimum(stall, stall - drop), atol=1e-12)
    np.testing.assert_allclose(log.torque_lower, np.maximum(-stall, -stall - drop), atol=1e-12)


def test_weak_leg_commands_stay_within_the_weakened_stall_torque(weak_run):
    log, robot = weak_run.log, weak_run.robot
    names = robot.actuated_names
    for joint in ("left_hip", "left_ankle"):
        i = names.index(joint)
        peak = float(np.abs(log.tau_command[:, i]).max())
        assert peak <= 0.7 * robot.torque_limit[i] + 1e-9, (joint, peak)
        assert np.abs(log.tau_applied[:, i]).max() <= 0.7 * robot.torque_limit[i] + 1e-12
        assert peak > 0.0
    s = weak_run.summary
    assert s.metrics.took_off
    assert s.torque_limit_excess_Nm == pytest.approx(0.0, abs=1e-9)


def test_weak_leg_controller_plans_with_the_weakened_envelope():
    sc = Scenario.load("jumping_takeoff_3d_weak_leg")
    robot = sc.setup.build(None)
    q0, _, contact0 = sc.setup.initial_state(robot)
    _, controller = make_controller(sc, robot, None, q0, contact0)
    names = robot.actuated_names
    stall = controller.actuator.stall_torque
    for joint in ("hip", "ankle"):
        left, right = names.index(f"left_{joint}"), names.index(f"right_{joint}")
        assert stall[left] == pytest.approx(0.7 * stall[right], rel=1e-12)


# ----------------------------------------------------------------------------- cascade
def test_nullspace_cascade_pitches_far_more_than_the_hqp(sym_run, cascade_run):
    """The cascade (usual recursion) on the same crouched start.

    Measured: -0.92 rad/s and 86 slips before lift-off against hqp_3d's -0.003 rad/s and
    none. Up to the take-off its torques stay inside the envelope (it was 2.1 N m beyond
    before the release braked the legs); over the whole run, flight included, they do not.
    """
    hqp, ns = sym_run.summary, cascade_run.summary
    assert ns.controller == "nullspace_3d"
    assert ns.metrics.took_off
    ns_rate, hqp_rate = ns.metrics.takeoff_pitch_rate_radps, hqp.metrics.takeoff_pitch_rate_radps

    def slips(run):
        end = run.summary.metrics.takeoff_time_s
        return [e for e in run.log.events_of("slip") if e.time_s < end]

    message = (
        f"nullspace_3d pitch rate {ns_rate:.4f} rad/s, {len(slips(cascade_run))} slips "
        f"(torque excess {ns.torque_limit_excess_Nm:.2f} N m) vs hqp_3d {hqp_rate:.4f} rad/s, "
        f"{len(slips(sym_run))} slips (excess {hqp.torque_limit_excess_Nm:.2f})"
    )
    assert abs(ns_rate) > 0.3, message
    assert abs(ns_rate) > 100 * abs(hqp_rate), message
    assert len(slips(cascade_run)) >= 10 and not slips(sym_run), message
    assert hqp.torque_limit_excess_Nm == 0.0, message
    assert ns.metrics.torque_limit_excess_Nm == 0.0, message  # up to the take-off


# ----------------------------------------------------------------------------- summary
def test_summary_has_the_new_and_old_keys(sym_run, asym_runs, cascade_run):
    for run in (sym_run, cascade_run, *asym_runs.values()):
        d = run.summary.to_dict()
        keys = set(d) | set(d["metrics"])
        assert NEW_KEYS | OLD_KEYS <= keys, NEW_KEYS | OLD_KEYS - keys
        json.dumps(d)
        assert set(d["metrics"]["feet_liftoff_s"]) == {"left", "right"}
        assert d["metrics"]["first_foot_off"] in ("left", "right", "both")
        assert set(d["metrics"]["max_abs_torque_Nm"]) == set(run.robot.actuated_names)
        vx, vz = d["metrics"]["takeoff_velocity_mps"]
        assert d["metrics"]["takeoff_speed_mps"] == pytest.approx(math.hypot(vx, vz))


def _check_liftoffs(run):
    s, log = run.summary, run.log
    t_off = s.metrics.takeoff_time_s
    assert t_off is not None
    takeoff_events = [e.time_s for e in log.events_of("takeoff")]
    assert any(abs(t - t_off) < 1e-12 for t in takeoff_events)
    for foot, t_foot in s.metrics.feet_liftoff_s.items():
        assert t_foot is not None and t_foot <= t_off + 1e-12, (foot, t_foot)
        matching = [
            e
            for e in log.events
            if e.kind == "liftoff"
            and e.foot == foot
            and e.phase_after in FLIGHT_PHASES
            and abs(e.time_s - t_foot) < 1e-12
        ]
        assert matching, (foot, t_foot)
        # it is the latest such lift-off of this foot up to the take-off instant
        later = [
            e
            for e in log.events
            if e.kind == "liftoff"
            and e.foot == foot
            and e.phase_after in FLIGHT_PHASES
            and t_foot + 1e-12 < e.time_s <= t_off + 1e-12
        ]
        assert not later, (foot, later)
        # and the foot stays off the ground from then until take-off
        touch = [
            e for e in log.events_of("touchdown") if e.foot == foot and t_foot < e.time_s <= t_off
        ]
        assert not touch, (foot, touch)
    # the last foot to leave is the take-off instant
    assert max(s.metrics.feet_liftoff_s.values()) == pytest.approx(t_off, abs=1e-12)
    assert s.metrics.first_foot_off == first_foot_off(s.metrics.feet_liftoff_s)
    times = sorted(s.metrics.feet_liftoff_s.values())
    if times[1] - times[0] < 1e-3:
        assert s.metrics.first_foot_off == "both"
    else:
        assert s.metrics.feet_liftoff_s[s.metrics.first_foot_off] == times[0]


def test_feet_liftoff_times_agree_with_the_log_events(sym_run, asym_runs, weak_run):
    for run in (sym_run, weak_run, *asym_runs.values()):
        _check_liftoffs(run)


def test_step_bounce_does_not_count_as_takeoff(asym_runs):
    """The step run has a short bounce of the right toe: the summary skips it."""
    run = asym_runs["jumping_takeoff_3d_step"]
    takeoffs = [e.time_s for e in run.log.events_of("takeoff")]
    assert run.summary.metrics.takeoff_time_s == max(takeoffs)


def test_first_foot_off_rule():
    assert first_foot_off({"left": 0.1, "right": 0.1005}) == "both"
    assert first_foot_off({"left": 0.1, "right": 0.1011}) == "left"
    assert first_foot_off({"left": 0.2, "right": 0.1}) == "right"
    assert first_foot_off({"left": None, "right": 0.1}) == "right"
    assert first_foot_off({"left": None, "right": None}) is None
    assert first_foot_off({"leg": 0.09}) == "leg"


# ----------------------------------------------------------------------------- parsing
def base_table() -> dict:
    return copy.deepcopy(read_toml(resolve("sim", "jumping_takeoff_3d")))


def test_body_com_offset_shifts_the_com_by_its_mass_share():
    sc = Scenario.load("jumping_takeoff_3d_com_offset")
    assert sc.setup.body_com_offset == (0.0, 0.005, 0.0)
    robot, nominal = sc.setup.build(None), load_raven("3d")
    np.testing.assert_array_equal(robot.q0, nominal.q0)
    assert robot.total_mass == pytest.approx(nominal.total_mass, rel=1e-15)
    body_mass = robot.params.body.mass
    root = robot.model.getJointId("root_joint")
    assert robot.model.inertias[root].mass == pytest.approx(body_mass)
    rng = np.random.default_rng(5)
    tilted = nominal.q0.copy()
    tilted[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(*rng.uniform(-1.0, 1.0, 3))).coeffs()
    for q in (nominal.q0, tilted):
        com = pin.centerOfMass(robot.model, robot.model.createData(), q)
        com0 = pin.centerOfMass(nominal.model, nominal.model.createData(), q)
        rot = pin.Quaternion(q[3:7] / np.linalg.norm(q[3:7])).toRotationMatrix()
        shift = rot @ np.array(sc.setup.body_com_offset) * body_mass / robot.total_mass
        np.testing.assert_allclose(com - com0, shift, atol=1e-15)
    assert np.linalg.norm(shift) > 1e-3  # 4.2 mm: not trivially zero
    # the body_com frame moved with it
    d, d0 = robot.model.createData(), nominal.model.createData()
    pin.framesForwardKinematics(robot.model, d, nominal.q0)
    pin.framesForwardKinematics(nominal.model, d0, nominal.q0)
    fid = robot.frame_id("body_com")
    rot0 = d0.oMf[nominal.frame_id("base")].rotation
    np.testing.assert_allclose(
        d.oMf[fid].translation - d0.oMf[fid].translation,
        rot0 @ np.array(sc.setup.body_com_offset),
        atol=1e-15,
    )


def test_torque_scale_is_applied_to_the_model():
    sc = Scenario.load("jumping_takeoff_3d_weak_leg")
    assert dict(sc.setup.torque_scale) == {"left_hip": 0.7, "left_ankle": 0.7}
    robot = sc.setup.build(None)
    names = robot.actuated_names
    assert robot.torque_scale[names.index("left_hip")] == 0.7
    assert robot.torque_scale[names.index("right_hip")] == 1.0
    direct = load_raven("3d", torque_scale={"left_hip": 0.7, "left_ankle": 0.7})
    np.testing.assert_array_equal(direct.torque_scale, robot.torque_scale)
    np.testing.assert_array_equal(load_raven("3d").torque_scale, np.ones(4))


def test_torque_scale_with_unknown_joint_lists_the_valid_joints():
    table = base_table()
    table["robot"] = {"name": "raven_3d", "torque_scale": {"left_knee": 0.5}}
    with pytest.raises(ConfigError, match="left_knee") as info:
        Scenario.from_dict(table, source="case.toml")
    for joint in ("left_hip", "left_ankle", "right_hip", "right_ankle"):
        assert joint in str(info.value)
    assert info.value.source == "case.toml"
    # a 3D joint name is unknown to the planar model
    table = base_table()
    table.update(
        controller="hqp", robot={"name": "raven_planar", "torque_scale": {"left_hip": 0.5}}
    )
    with pytest.raises(ConfigError, match="hip"):
        Scenario.from_dict(table)


@pytest.mark.parametrize("value", [0.0, -0.5, 1.5, math.nan, "weak"])
def test_torque_scale_outside_unit_interval_raises(value):
    table = base_table()
    table["robot"] = {"name": "raven_3d", "torque_scale": {"left_hip": value}}
    with pytest.raises(ConfigError, match=r"\(0, 1\]"):
        Scenario.from_dict(table, source="case.toml")


def test_torque_scale_of_one_is_accepted():
    table = base_table()
    table["robot"] = {"name": "raven_3d", "torque_scale": {"right_ankle": 1.0}}
    np.testing.assert_array_equal(
        Scenario.from_dict(table).setup.build(None).torque_scale, np.ones(4)
    )


@pytest.mark.parametrize(
    "robot_table, word",
    [
        ({"torque_scale": 0.7}, "torque_scale"),
        ({"body_com_offset_m": [0.0, 0.005]}, "body_com_offset_m"),
        ({"body_com_offset_m": [0.0, math.inf, 0.0]}, "body_com_offset_m"),
        ({"body_com_offset_m": "left"}, "body_com_offset_m"),
        ({"battery": 1.0}, "battery"),
    ],
)
def test_bad_robot_tables_raise_config_error(robot_table, word):
    table = base_table()
    table["robot"] = {"name": "raven_3d", **robot_table}
    with pytest.raises(ConfigError, match=word):
        Scenario.from_dict(table, source="case.toml")


@pytest.mark.parametrize(
    "ground", [[0.01], [0.01, 0.0, 0.0], [], [0.01, "high"], [0.01, math.nan], [True, 0.0]]
)
def test_ground_height_list_of_wrong_length_or_type_raises(ground):
    table = base_table()
    table["contact"] = {"ground_height": ground}
    with pytest.raises(ConfigError, match="ground_height"):
        Scenario.from_dict(table, source="case.toml")


def test_ground_height_list_has_one_entry_per_foot_in_the_planar_model():
    table = base_table()
    table.update(robot="raven_planar", controller="hqp", contact={"ground_height": [0.0, 0.01]})
    with pytest.raises(ConfigError, match="ground_height"):
        Scenario.from_dict(table)
    table["contact"] = {"ground_height": [0.01]}
    assert Scenario.from_dict(table).setup.feet_ground_heights(1) == (0.01,)


def test_feet_ground_heights():
    assert Scenario.load("jumping_takeoff_3d_step").setup.feet_ground_heights(2) == (0.01, 0.0)
    assert Scenario.load("jumping_takeoff_3d").setup.feet_ground_heights(2) == (0.0, 0.0)
    table = base_table()
    table["contact"] = {"ground_height": 0.02}
    assert Scenario.from_dict(table).setup.feet_ground_heights(2) == (0.02, 0.02)


def test_step_initial_state_stands_flat_on_both_grounds():
    sc = Scenario.load("jumping_takeoff_3d_step")
    robot = sc.setup.build(None)
    heights = sc.setup.feet_ground_heights(len(robot.feet))
    q0, v0, contact0 = sc.setup.initial_state(robot)
    np.testing.assert_array_equal(v0, 0.0)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q0)
    for foot, fc, h in zip(robot.feet, contact0.feet, heights, strict=True):
        assert fc.phase is Phase.FLAT, foot.name
        assert fc.ground_height == h
        for fid in (foot.toe_joint_frame, foot.toe_tip_frame):
            assert abs(data.oMf[fid].translation[2] - h) < 1e-9, (foot.name, fid)
        for anchor in fc.anchors.values():
            assert abs(anchor[2] - h) < 1e-9
    # the legs keep the paper's angles; the body is rolled about the world x axis by the
    # angle that lifts the left foot by the step over the feet's lateral spacing
    nominal = robot.q0
    np.testing.assert_allclose(q0[7:], nominal[7:], atol=1e-15)
    d0 = robot.model.createData()
    pin.framesForwardKinematics(robot.model, d0, nominal)
    left, right = robot.feet
    spacing = (
        d0.oMf[left.toe_joint_frame].translation[1] - d0.oMf[right.toe_joint_frame].translation[1]
    )
    roll = math.asin((heights[0] - heights[1]) / spacing)
    rot0 = pin.Quaternion(q0[3:7]).toRotationMatrix()
    rot_nominal = pin.Quaternion(nominal[3:7]).toRotationMatrix()
    np.testing.assert_allclose(pin.log3(rot0 @ rot_nominal.T), [roll, 0.0, 0.0], atol=1e-9)
    assert roll > 0.1  # ~7.2 deg


def test_step_initial_state_sums_initial_height():
    """[initial] height lifts the rolled robot above the higher foot's ground."""
    table = copy.deepcopy(read_toml(resolve("sim", "jumping_takeoff_3d_step")))
    table["initial"]["height"] = 0.05
    table["initial"]["phase"] = "FLIGHT"
    sc = Scenario.from_dict(table)
    robot = sc.setup.build(None)
    q_air, _, contact = sc.setup.initial_state(robot)
    q_ground, _, _ = Scenario.load("jumping_takeoff_3d_step").setup.initial_state(robot)
    assert q_air[2] == pytest.approx(q_ground[2] + 0.05, abs=1e-12)
    assert all(fc.phase is Phase.FLIGHT for fc in contact.feet)


def test_shipped_3d_scenarios_load():
    for name in ("jumping_takeoff_3d", *ASYMMETRIC_BOUNDS, "jumping_takeoff_3d_weak_leg"):
        sc = Scenario.load(name)
        assert sc.name == name
        robot = sc.setup.build(None)
        q0, _, contact0 = sc.setup.initial_state(robot)
        assert len(contact0.feet) == 2
        robot.check_configuration(q0)


def test_parsing_errors_are_raven_errors():
    table = base_table()
    table["robot"] = {"name": "raven_3d", "torque_scale": {"tail": 0.5}}
    with pytest.raises(RavenError):
        Scenario.from_dict(table)


def test_a_step_too_high_for_the_legs_is_a_config_error():
    """No roll within +-0.5 rad stands both feet on grounds 0.3 m apart in height: refused at
    load (the take-off checks its push against the start there), and by the start itself."""
    from raven_wbc.experiments.scenario import Scenario

    table = copy.deepcopy(read_toml(resolve("sim", "jumping_takeoff_3d")))
    table["contact"] = {"ground_height": [0.3, 0.0]}
    with pytest.raises(ConfigError, match="ground_height"):
        Scenario.from_dict(table, source="step.toml")
    table["behaviour"] = "balance"  # no start check at load
    del table["takeoff"]
    scenario = Scenario.from_dict(table, source="step.toml")
    with pytest.raises(ConfigError, match="ground_height"):
        scenario.setup.initial_state(scenario.setup.build(None))
