"""RAVEN's body touches the ground like a foot does (frictional unilateral points), and a start
with a point under the ground, or a 'touching' foot in the air, is refused."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from raven_wbc import StateError
from raven_wbc.controllers import ZeroTorque
from raven_wbc.core.contact import initial_contact, with_body_contacts
from raven_wbc.experiments.run import run as run_scenario
from raven_wbc.robots.raven.model import BODY_CONTACTS, load_raven
from raven_wbc.sim.simulator import SimSettings, Simulator


@pytest.fixture(scope="module")
def robot():
    return load_raven("planar")


def heights(robot, q, names):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return {n: float(data.oMf[robot.frame_id(n)].translation[2]) for n in names}


def test_body_contacts_outline_the_body(robot):
    assert [g.name for g in robot.body_contacts] == list(BODY_CONTACTS)
    assert robot.contact_groups == (*robot.feet, *robot.body_contacts)
    z = heights(robot, robot.q0, BODY_CONTACTS)
    assert z["tail_tip"] == pytest.approx(0.005, abs=5e-4)  # 5 mm clear in the crouch
    assert min(z.values()) > 0.0


def test_a_body_dropped_flat_rests_on_its_tail_and_nose(robot):
    """Level body 2 cm up, legs tucked (no foot below the body): it lands on the tail and the
    nose, which then carry its weight; nothing sinks."""
    q0 = robot.configuration(0.0, 0.02, 0.0, math.radians(90), math.radians(60), 0.0)
    feet = [f.name for f in robot.feet]
    low_foot = min(heights(robot, q0, ["toe_joint_point", "toe_tip"]).values())
    assert low_foot > 0.1 and feet == ["leg"]  # the legs raised above the body
    state = initial_contact(robot, q0, "FLIGHT")
    log = Simulator(
        robot,
        SimSettings(duration=0.5),
        controller=ZeroTorque(robot),
        forces=robot.external_force_model(aero=False),
    ).run(q0, np.zeros(robot.nv), state)
    touched = {e.foot for e in log.events_of("touchdown")}
    assert {"tail_tip", "nose"} <= touched
    final = heights(robot, log.q[-1], BODY_CONTACTS)
    assert final["tail_tip"] == pytest.approx(0.0, abs=1e-4)
    assert final["nose"] == pytest.approx(0.0, abs=1e-4)
    weight = robot.total_mass * 9.81
    body = log.body_forces[-1].reshape(-1, 3)[:, 2]
    feet = log.foot_forces()[0][-1]
    assert body[:2].min() > 0.0  # tail and nose both push
    assert body.sum() + feet.sum() == pytest.approx(weight, rel=1e-2)  # at rest, all carried
    assert np.abs(log.v[-1, :3]).max() < 1e-2


def test_the_standing_take_off_starts_on_its_toes_and_tail():
    from raven_wbc.experiments.scenario import Scenario

    scenario = Scenario.load("standing_takeoff")
    robot = scenario.setup.build(None)
    q0, _, contact0 = scenario.setup.initial_state(robot)
    state = with_body_contacts(robot, contact0, q0)
    resting = [g.name for g, fc in zip(robot.contact_groups, state.feet, strict=True) if fc.active]
    assert resting == ["leg", "tail_tip"]
    run = run_scenario(scenario)
    assert run.summary.metrics.took_off  # the thrust lifts it off its toes and tail


def test_a_point_under_the_ground_is_an_impossible_start(robot):
    q = robot.q0.copy()
    q[1] -= 0.05  # feet 5 cm under the floor
    with pytest.raises(StateError, match="under its ground"):
        with_body_contacts(robot, initial_contact(robot, robot.q0, "FLAT"), q)
    q = robot.configuration(0.0, 0.12, math.radians(60), *robot.q0[3:6])
    assert min(heights(robot, q, ["toe_joint_point", "toe_tip"]).values()) > 0.0
    with pytest.raises(StateError, match="body point 'tail_tip' is .* under the ground"):
        with_body_contacts(robot, initial_contact(robot, q, "FLIGHT"), q)


def test_a_touching_foot_in_the_air_is_an_impossible_start(robot):
    q = robot.q0.copy()
    state = initial_contact(robot, q, "FLAT")
    q[1] += 0.2
    with pytest.raises(StateError, match="in contact .* above its ground"):
        Simulator(
            robot, SimSettings(duration=0.01), forces=robot.external_force_model(aero=False)
        ).run(q, np.zeros(robot.nv), state)
