"""One model pass per tick: what it holds, and references that read it instead of their own."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from raven_wbc.controllers.base import RobotState
from raven_wbc.core.dynamics import compute_terms
from raven_wbc.core.model_pass import compute_model_pass
from raven_wbc.exceptions import StateError
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.references.base import Reference
from raven_wbc.robots.raven.forces import RavenForces, constant_throttle
from raven_wbc.robots.raven.takeoff import TakeoffReference


@pytest.fixture(scope="module")
def start():
    scenario = Scenario.load("jumping_takeoff")
    robot = scenario.setup.build(None)
    q0, _, contact0 = scenario.setup.initial_state(robot)
    return scenario, robot, q0, contact0


def moving_state(robot, q0, contact0, seed=0):
    rng = np.random.default_rng(seed)
    v = 0.5 * rng.standard_normal(robot.nv)
    v[:2] = [1.2, 2.0]  # the CoM rising forward: the release's prediction is evaluated
    return RobotState(q0, v, contact0)


def test_the_pass_holds_the_terms_kinematics_and_forces_of_its_state(start):
    _, robot, q0, contact0 = start
    state = moving_state(robot, q0, contact0)
    forces = RavenForces(robot, throttle=0.8)
    mp = compute_model_pass(robot, robot.model.createData(), forces, state.q, state.v, 0.05)
    ref_data = robot.model.createData()
    terms = compute_terms(robot, ref_data, state.q, state.v)
    np.testing.assert_array_equal(mp.terms.mass_matrix, terms.mass_matrix)
    np.testing.assert_array_equal(mp.terms.bias, terms.bias)
    pin.centerOfMass(robot.model, ref_data, state.q, state.v)
    np.testing.assert_array_equal(mp.data.com[0], ref_data.com[0])
    np.testing.assert_array_equal(mp.data.vcom[0], ref_data.vcom[0])
    expected = forces.compute(ref_data, state.q, 0.05)
    np.testing.assert_array_equal(mp.external.total, expected.total)
    assert np.abs(mp.external.points_world[0]).max() > 1.0  # the thrust is in it
    assert mp.serves(robot) and mp.serves(robot, forces)
    assert not mp.serves(robot, robot.forces)  # another force model
    assert not mp.serves(Scenario.load("jumping_takeoff").setup.build(None))  # another robot


def test_a_bad_state_is_refused_before_any_evaluation(start):
    _, robot, q0, _ = start
    data = robot.model.createData()
    with pytest.raises(StateError, match="NaN"):
        compute_model_pass(robot, data, robot.forces, q0, np.full(robot.nv, np.nan), 0.0)
    with pytest.raises(StateError, match="shape"):
        compute_model_pass(robot, data, robot.forces, q0[:-1], np.zeros(robot.nv), 0.0)


@pytest.mark.parametrize("phase", ["PUSH", "RELEASE", "FLIGHT"])
def test_the_take_off_reference_gives_the_same_references_from_the_pass(start, phase):
    scenario, robot, q0, contact0 = start
    state = moving_state(robot, q0, contact0)
    forces = RavenForces(robot, throttle=constant_throttle(0.9))
    spec = scenario.spec
    own, shared = (TakeoffReference(robot, spec, q0, forces=forces) for _ in range(2))
    for ref in (own, shared):
        if phase != "PUSH":
            ref.phase, ref.phase_times = phase, {"PUSH": 0.0, phase: 0.049}
    t = 0.05
    mp = compute_model_pass(robot, robot.model.createData(), forces, state.q, state.v, t)
    a, b = own(t, state), shared.references(t, state, mp)
    assert own.phase == shared.phase
    assert a.keys() == b.keys()
    for name in a:
        for part_a, part_b in zip(a[name], b[name], strict=True):
            np.testing.assert_array_equal(part_a, part_b, err_msg=name)
    np.testing.assert_array_equal(
        own.free_flight_acceleration(t, state), shared.free_flight_acceleration(t, state, mp)
    )
    speed = own.predicted_takeoff_speed(t, state)
    assert speed > 1.0  # the free flight until the feet leave is in it
    assert speed == shared.predicted_takeoff_speed(t, state, mp)


def test_a_pass_of_another_force_model_is_not_read(start):
    """A controller that knows other forces than the reference does: the reference's own."""
    scenario, robot, q0, contact0 = start
    state = moving_state(robot, q0, contact0)
    thrusting = RavenForces(robot, throttle=1.0)
    ref = TakeoffReference(robot, scenario.spec, q0, forces=robot.forces)  # no thrust
    mp = compute_model_pass(robot, robot.model.createData(), thrusting, state.q, state.v, 0.05)
    np.testing.assert_array_equal(
        ref.free_flight_acceleration(0.05, state, mp), ref.free_flight_acceleration(0.05, state)
    )
    with_thrust = TakeoffReference(robot, scenario.spec, q0, forces=thrusting)
    assert with_thrust.free_flight_acceleration(0.05, state, mp)[2] > (
        ref.free_flight_acceleration(0.05, state)[2] + 1.0
    )


def test_a_plain_reference_is_called_without_the_pass(start):
    class Plain(Reference):
        def __call__(self, t, state):
            return {"seen": (t, state)}

    _, robot, q0, contact0 = start
    state = RobotState(q0, np.zeros(robot.nv), contact0)
    mp = compute_model_pass(robot, robot.model.createData(), robot.forces, q0, state.v, 0.0)
    assert Plain().references(0.25, state, mp) == {"seen": (0.25, state)}
