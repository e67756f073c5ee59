"""Scenarios: loading and validation of sim/*.toml, the passive drop's events, determinism."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from raven_wbc import ConfigError, Phase, RavenError
from raven_wbc.core.actuators import ActuatorModel
from raven_wbc.core.contact import Element
from raven_wbc.experiments.run import run as run_scenario
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.resources import shipped_file, shipped_names
from raven_wbc.sim import SimSettings
from raven_wbc.sim.log import SERIES

EVENT_KINDS = {
    "touchdown",
    "liftoff",
    "takeoff",
    "stop_engaged",
    "stop_released",
    "slip",
    "limit_engaged",
    "limit_released",
}
PHASE_NAMES = {p.value for p in Phase}
WALL_CLOCK_META = {"wall_time_s", "control_step_us"}


# --------------------------------------------------------------------------- loading
RAVEN_SCENARIOS = [n for n in shipped_names("sim") if Scenario.load(n).behaviour == "takeoff"]


@pytest.mark.parametrize("name", RAVEN_SCENARIOS)
def test_every_shipped_scenario_loads_with_a_consistent_initial_state(name):
    sc = Scenario.load(name)
    assert sc.name == name and sc.source == str(shipped_file("sim", name))
    assert isinstance(sc.settings, SimSettings)
    assert sc.settings.control_period >= sc.settings.dt
    assert 0.0 <= sc.setup.throttle <= 1.0
    robot = sc.setup.build(None)
    assert robot.kind == sc.setup.model
    q0, v0, contact0 = sc.setup.initial_state(robot)
    robot.check_configuration(q0)
    assert np.array_equal(v0, np.zeros(robot.nv))
    assert contact0.phases == (Phase.from_name(sc.setup.initial_phase),) * len(robot.feet)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q0)
    heights = sc.setup.feet_ground_heights(len(robot.feet))
    for foot, fc, ground in zip(robot.feet, contact0.feet, heights, strict=True):
        lift = sc.setup.initial_height + ground
        assert fc.ground_height == ground
        for element, fid in (
            (Element.JOINT_POINT, foot.toe_joint_frame),
            (Element.TIP, foot.toe_tip_frame),
        ):
            z = data.oMf[fid].translation[2]
            assert z == pytest.approx(lift, abs=1e-9), (name, element)  # toes flat
            if element in fc.active:
                np.testing.assert_allclose(
                    fc.anchors[element], data.oMf[fid].translation, atol=1e-12
                )
    schedule = sc.setup.throttle_schedule()
    assert schedule(sc.setup.thrust_start) == sc.setup.throttle
    if sc.setup.thrust_start > 0:
        assert schedule(0.0) == 0.0


BASE = """\
name = "case"
description = "a scenario written by the tests"
robot = "raven_planar"
behaviour = "takeoff"
controller = "hold"

[initial]
pose = "paper"
height = 0.3
phase = "FLIGHT"

[sim]
duration_s = 1.0
dt = 2.5e-4
control_period = 1e-3
baumgarte = [400.0, 40.0]
aero = true
"""
SIM_TABLE = BASE[BASE.index("[sim]") :]


def scenario_text(**changes: str) -> str:
    """The BASE scenario text with literal replacements applied."""
    text = BASE
    for old, new in changes.items():
        assert old in text, old
        text = text.replace(old, new)
    return text


def load_text(tmp_path: Path, text: str) -> Scenario:
    path = tmp_path / "case.toml"
    path.write_text(text)
    return Scenario.load(path)


BAD_SCENARIOS = {
    "unknown top-level key": (
        {'description = "': 'colour = "red"\ndescription = "'},
        r"unknown key\(s\) \['colour'\] in \[top level\]",
    ),
    "unknown [sim] key": (
        {"[sim]": "[sim]\ndtt = 1e-3"},
        r"unknown key\(s\) \['dtt'\] in \[sim\].*valid keys",
    ),
    "unknown [initial] key": (
        {"[initial]": "[initial]\nheigth = 0.1"},
        r"\['heigth'\] in \[initial\]",
    ),
    "dt is a string": ({"dt = 2.5e-4": 'dt = "fast"'}, r"\[sim\] dt must be a number"),
    "height is a string": (
        {"height = 0.3": 'height = "high"'},
        r"\[initial\] height must be a number",
    ),
    "duration is a bool": (
        {"duration_s = 1.0": "duration_s = true"},
        r"\[sim\] duration_s must be a number",
    ),
    "throttle above 1": (
        {"[sim]": "[thrust]\nthrottle = 1.5\n\n[sim]"},
        r"\[thrust\] throttle must be in \[0, 1\], got 1.5",
    ),
    "negative throttle": (
        {"[sim]": "[thrust]\nthrottle = -0.1\n\n[sim]"},
        r"\[thrust\] throttle must be >= 0",
    ),
    "throttle is a string": (
        {"[sim]": '[thrust]\nthrottle = "max"\n\n[sim]'},
        r"throttle must be a number",
    ),
    "malformed TOML": ({"[sim]": "[sim"}, r"malformed TOML.*line"),
    "negative dt": ({"dt = 2.5e-4": "dt = -1e-3"}, r"dt must be a positive finite number"),
    "control period not a multiple": (
        {"control_period = 1e-3": "control_period = 3.3e-4"},
        r"control_period .* whole multiple of dt",
    ),
    "baumgarte of one gain": (
        {"baumgarte = [400.0, 40.0]": "baumgarte = [400.0]"},
        r"\[sim\] baumgarte must be a list of 2 numbers",
    ),
    "missing name": ({'name = "case"\n': ""}, r"missing key\(s\) \['name'\]"),
    "pose not paper": ({'pose = "paper"': 'pose = "crouch"'}, r"pose must be 'paper'"),
}


@pytest.mark.parametrize("case", list(BAD_SCENARIOS))
def test_bad_scenarios_raise_config_error_naming_the_problem(tmp_path, case):
    changes, pattern = BAD_SCENARIOS[case]
    with pytest.raises(ConfigError, match=pattern) as info:
        load_text(tmp_path, scenario_text(**changes))
    assert str(tmp_path / "case.toml") in str(info.value)  # names the file
    assert info.value.source == str(tmp_path / "case.toml")


def test_missing_scenario_file_and_name_raise(tmp_path):
    with pytest.raises(RavenError, match="no_such_scenario"):
        Scenario.load("no_such_scenario")
    with pytest.raises(RavenError):
        Scenario.load(tmp_path / "absent.toml")


MORE_BAD_SCENARIOS = {
    "unknown phase": ({'phase = "FLIGHT"': 'phase = "HOVER"'}, "HOVER"),
    "unknown robot": ({'robot = "raven_planar"': 'robot = "raven_4d"'}, "raven_4d.*raven_planar"),
    "aero is a string": ({"aero = true": 'aero = "false"'}, "aero"),
    "[sim] is not a table": (
        {SIM_TABLE: "", 'controller = "hold"\n': 'controller = "hold"\nsim = 5\n'},
        "sim",
    ),
    "log_every is not an integer": ({"[sim]": "[sim]\nlog_every = 2.5"}, "log_every"),
    "baumgarte of booleans": (
        {"baumgarte = [400.0, 40.0]": "baumgarte = [true, false]"},
        r"\[sim\] baumgarte\[0\] must be a number, got True",
    ),
    "baumgarte of strings": (
        {"baumgarte = [400.0, 40.0]": 'baumgarte = ["a", 40.0]'},
        r"baumgarte\[0\] must be a number",
    ),
    "stretch-back angle not a number": (
        {"[sim]": '[takeoff]\nstretch_back_deg = ["a", 5]\n\n[sim]'},
        r"\[takeoff\] stretch_back_deg\[0\] must be a number, got 'a'",
    ),
    "stretch-back a scalar": (
        {"[sim]": "[takeoff]\nstretch_back_deg = 5\n\n[sim]"},
        r"stretch_back_deg must be a list of 2 numbers, got 5",
    ),
    "absurd take-off speed": (
        {"[sim]": "[takeoff]\nspeed_mps = 1e300\n\n[sim]"},
        r"\[takeoff\] speed_mps must be <= 100",
    ),
    "dt too coarse for the contact correction": (
        {"dt = 2.5e-4": "dt = 0.05", "control_period = 1e-3": "control_period = 0.05"},
        r"too coarse for the contact drift correction",
    ),
    "a billion steps": (
        {"dt = 2.5e-4": "dt = 1e-9", "control_period = 1e-3": "control_period = 1e-9"},
        r"at most",
    ),
}


def test_a_non_utf8_scenario_is_a_config_error(tmp_path):
    path = tmp_path / "case.toml"
    path.write_bytes(b"\xff\xfe name = 1")
    with pytest.raises(ConfigError, match="not a UTF-8 text file") as info:
        Scenario.load(path)
    assert info.value.source == str(path)


@pytest.mark.parametrize("case", list(MORE_BAD_SCENARIOS))
def test_more_bad_scenarios_raise_config_error(tmp_path, case):
    changes, word = MORE_BAD_SCENARIOS[case]
    with pytest.raises(ConfigError, match=word) as info:
        load_text(tmp_path, scenario_text(**changes))
    assert info.value.source == str(tmp_path / "case.toml")


def test_scenario_overrides_are_applied(tmp_path):
    text = scenario_text(
        **{
            'phase = "FLIGHT"': 'phase = "FLIGHT"\npitch_deg = 20.0',
            "dt = 2.5e-4": "dt = 5e-4",
            "aero = true": "aero = false",
        }
    )
    sc = load_text(tmp_path, text + "\n[contact]\nfriction = 0.5\nground_height = 0.1\n")
    assert sc.settings.dt == 5e-4 and sc.setup.aero is False
    assert sc.friction == 0.5 and sc.setup.ground_height == 0.1
    robot = sc.setup.build(None)
    q0, _, contact0 = sc.setup.initial_state(robot)
    assert q0[2] == pytest.approx(math.radians(20.0))
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q0)
    lowest = min(
        data.oMf[f].translation[2]
        for f in (robot.feet[0].toe_joint_frame, robot.feet[0].toe_tip_frame)
    )
    assert lowest == pytest.approx(0.3 + 0.1, abs=1e-9)
    assert contact0.feet[0].ground_height == 0.1


# --------------------------------------------------------------------------- passive drop
@pytest.fixture(scope="module")
def drop():
    """The shipped passive drop (1 s, dt 2.5e-4, aero on) with the hold controller."""
    return run_scenario("passive_drop", "hold")


def heights(robot, log, element):
    data = robot.model.createData()
    foot = robot.feet[0]
    fid = foot.toe_joint_frame if element is Element.JOINT_POINT else foot.toe_tip_frame
    out = []
    for q in log.q:
        pin.framesForwardKinematics(robot.model, data, q)
        out.append(data.oMf[fid].translation[2])
    return np.array(out)


def test_passive_drop_events_are_well_formed(drop):
    log, dt = drop.log, drop.scenario.settings.dt
    events = log.events
    assert events and log.events_of("touchdown")
    times = [e.time_s for e in events]
    # step by step: within a step an event found later (a touchdown at the step's end) may
    # carry an earlier crossing time, never one of an earlier step
    latest = np.maximum.accumulate(times)
    assert all(t > late - dt for t, late in zip(times, latest, strict=True))
    assert 0.0 <= times[0] and times[-1] <= log.t[-1] + dt
    for e in events:
        assert e.kind in EVENT_KINDS, e
        assert isinstance(e.rule, str) and len(e.rule) > 5, e
        if e.kind == "takeoff":
            assert e.rule == "last ground contact released"
            continue
        if e.kind.startswith("limit_"):  # a joint stop, not a foot
            assert e.foot == "" and e.element in {s.name for s in drop.robot.joint_stops}, e
            continue
        assert e.foot in {g.name for g in drop.robot.contact_groups}, e  # a foot, tail or nose
        assert e.phase_before in PHASE_NAMES and e.phase_after in PHASE_NAMES, e
    for e in log.events_of("touchdown"):
        assert e.rule == "point crossed the ground moving down"
        assert e.element in ("joint_point", "tip")
        assert Element(e.element) not in Phase(e.phase_before).elements
    for e in log.events_of("liftoff"):
        assert e.rule in ("normal force crossed zero", "impact impulse would pull")
        assert Element(e.element) in Phase(e.phase_before).elements
        assert Element(e.element) not in Phase(e.phase_after).elements
    # The first touchdown: the point's height crosses zero in the step of the event, and the
    # event time is the linear interpolation of that height.
    first = log.events_of("touchdown")[0]
    assert log.phases()[0] == "FLIGHT" and first.phase_before == "FLIGHT"
    z = heights(drop.robot, log, Element(first.element))
    k = int(math.floor(first.time_s / dt))
    assert z[k] > 0.0 >= z[k + 1]
    assert first.time_s == pytest.approx(log.t[k] + dt * z[k] / (z[k] - z[k + 1]), abs=1e-12)
    assert np.all(z[: k + 1] > 0.0)
    # Free fall from 0.3 m: the first contact comes within a few cm of fall height.
    assert math.sqrt(2 * 0.25 / 9.81) < first.time_s < math.sqrt(2 * 0.31 / 9.81)


def test_passive_drop_log_agrees_with_its_events(drop):
    """Phase codes per logged step change only where an event says so."""
    log, dt = drop.log, drop.scenario.settings.dt
    phases = log.phases()
    for k in range(1, len(log)):
        if phases[k] == phases[k - 1]:
            continue
        near = [
            e
            for e in log.events
            if e.foot == "leg" and log.t[k - 1] - dt - 1e-12 <= e.time_s <= log.t[k] + 1e-12
        ]
        assert near, (log.t[k], phases[k - 1], phases[k])


def foot_phase_chain_breaks(events, dt):
    """Events of each foot (and body contact) whose phase_before is not the last phase_after."""
    breaks = []
    for name in sorted({e.foot for e in events if e.foot}):
        breaks += _chain_breaks([e for e in events if e.foot == name], dt)
    return breaks


def _chain_breaks(events, dt):
    breaks = []
    last = None
    for e in events:
        if last is not None:
            same_step = abs(e.time_s - last.time_s) <= dt and (e.phase_before, e.phase_after) == (
                last.phase_before,
                last.phase_after,
            )
            if e.phase_before != last.phase_after and not same_step:
                breaks.append((last, e))
        last = e
    return breaks


def test_passive_drop_events_form_a_consistent_phase_chain(drop):
    assert foot_phase_chain_breaks(drop.log.events, drop.scenario.settings.dt) == []


def test_every_loss_of_ground_contact_emits_a_takeoff_event(drop):
    log, dt = drop.log, drop.scenario.settings.dt
    takeoffs = [e.time_s for e in log.events_of("takeoff")]
    ground = {Element.JOINT_POINT, Element.TIP}
    missing = []
    feet = {f.name for f in drop.robot.feet}  # the take-off is the feet's: not the body's
    for e in log.events:
        if (
            e.foot in feet
            and e.kind in ("liftoff", "stop_released")
            and (
                Phase(e.phase_before).elements & ground
                and not Phase(e.phase_after).elements & ground
            )
        ):
            if not any(abs(t - e.time_s) <= dt for t in takeoffs):
                missing.append(e)
    assert missing == []


def test_hold_controller_holds_the_joints_in_flight(drop):
    log = drop.log
    first = log.events_of("touchdown")[0].time_s
    flight = log.t < first
    assert log.t[flight][-1] > 0.2
    stall = ActuatorModel(drop.robot).stall_torque
    assert np.abs(log.tau_applied[flight]).max() < 0.9 * stall.min()
    joints = log.q[flight][:, [3, 4]]
    assert np.abs(joints - log.q[0, [3, 4]]).max() < math.radians(3.0)


# --------------------------------------------------------------------------- determinism
def test_two_runs_of_a_scenario_are_bit_identical():
    base = Scenario.load("passive_drop")
    sc = dataclasses.replace(base, settings=dataclasses.replace(base.settings, duration=0.3))
    first, second = run_scenario(sc, "hold"), run_scenario(sc, "hold")
    a, b = first.log, second.log
    assert len(a) == round(0.3 / sc.settings.dt) + 1
    assert a.events_of("touchdown")  # it reaches the ground
    for name in SERIES:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.events == b.events
    assert a.phase_names == b.phase_names
    strip = {k: v for k, v in a.meta.items() if k not in WALL_CLOCK_META}
    assert strip == {k: v for k, v in b.meta.items() if k not in WALL_CLOCK_META}
    assert np.abs(a.point_force("wing")).max() > 0.0  # aero was on: a non-trivial run


def test_a_lateral_com_offset_on_the_planar_model_is_refused(tmp_path):
    text = scenario_text(**{'robot = "raven_planar"\n': ""})
    text += '\n[robot]\nname = "raven_planar"\nbody_com_offset_m = [0.0, 0.005, 0.0]\n'
    with pytest.raises(ConfigError, match="lateral .y. component.*planar"):
        load_text(tmp_path, text)


def test_a_push_that_is_not_an_array_of_tables_is_refused(tmp_path):
    text = scenario_text(**{'controller = "hold"\n': 'controller = "hold"\npush = 5\n'})
    with pytest.raises(ConfigError, match=r"push must be an array of tables.*got 5"):
        load_text(tmp_path, text)
