"""Joint position limits are physical stops in the simulator (unilateral rows, plastic impact)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from raven_wbc.controllers.base import ControlCommand
from raven_wbc.core.contact import Element, initial_contact
from raven_wbc.core.dynamics import compute_terms, kinetic_energy
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.sim.simulator import SimSettings, Simulator


class ConstantTorque:
    def __init__(self, tau):
        self.tau = np.asarray(tau, dtype=float)

    def reset(self):
        pass

    def compute(self, state, t):
        assert not state.contact.limits  # controllers plan without the simulator's stops
        return ControlCommand(self.tau.copy())


@pytest.fixture(scope="module")
def robot():
    return load_raven("planar")


def flight_pose(robot, ankle_deg):
    p = robot.params.initial
    return robot.configuration(0.0, 1.0, p.pitch, p.hip, math.radians(ankle_deg), 0.0)


def test_every_finite_limit_is_a_stop_except_the_toes_own(robot):
    names = [s.name for s in robot.joint_stops]
    assert names == ["hip.lower", "hip.upper", "ankle.lower", "ankle.upper", "toe.lower"]
    # the toe's upper limit is its foot STOP (where the foot starts to pivot)
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    for stop in robot.joint_stops:
        assert stop.position == (hi if stop.side > 0 else lo)[stop.q]


def test_a_joint_pushed_into_its_stop_rests_on_it(robot):
    """-1 N m extends the ankle from 20 deg to its straight-leg stop: it engages once, never
    passes 0 (the crossing step is projected onto it), and the stop carries the torque."""
    q0 = flight_pose(robot, 20.0)
    settings = SimSettings(duration=0.3)
    log = Simulator(
        robot,
        settings,
        controller=ConstantTorque([0.0, -1.0]),
        forces=robot.external_force_model(aero=False),
    ).run(q0, np.zeros(robot.nv), initial_contact(robot, q0, "FLIGHT"))
    events = [(e.kind, e.foot, e.element) for e in log.events]
    assert events == [("limit_engaged", "", "ankle.lower")]
    assert log.q[:, 4].min() >= -1e-9
    k = [i for i, s in enumerate(robot.joint_stops) if (s.joint, s.label) == ("ankle", "lower")]
    reaction = log.limit_forces[-1, k[0]]
    assert reaction > 0.5  # pushes back: the motor's 1 N m minus what accelerates the rest
    assert abs(log.v[-1, 4]) < 1e-6


def test_engaging_a_stop_is_a_plastic_impact(robot):
    """Right after the engagement the joint's rate is zero and kinetic energy did not grow."""
    q0 = flight_pose(robot, 20.0)
    settings = SimSettings(dt=5e-4, duration=0.05)
    log = Simulator(
        robot,
        settings,
        controller=ConstantTorque([0.0, -1.0]),
        forces=robot.external_force_model(aero=False),
    ).run(q0, np.zeros(robot.nv), initial_contact(robot, q0, "FLIGHT"))
    t_hit = log.events_of("limit_engaged")[0].time_s
    k1 = int(np.searchsorted(log.t, t_hit + 1e-12))
    assert log.v[k1, 4] == pytest.approx(0.0, abs=1e-9)
    data = robot.model.createData()
    before = kinetic_energy(compute_terms(robot, data, log.q[k1 - 1], log.v[k1 - 1]), log.v[k1 - 1])
    after = kinetic_energy(compute_terms(robot, data, log.q[k1], log.v[k1]), log.v[k1])
    assert after <= before + 1e-3  # one step of -1 N m work at most is added


def test_a_stop_releases_when_the_torque_pulls_away(robot):
    """Torque reversed at 0.1 s: the stop's reaction crosses zero and it releases."""

    class Reverse(ConstantTorque):
        def compute(self, state, t):
            return ControlCommand(np.array([0.0, -1.0 if t < 0.1 else 1.0]))

    q0 = flight_pose(robot, 20.0)
    log = Simulator(
        robot,
        SimSettings(duration=0.2),
        controller=Reverse([0, 0]),
        forces=robot.external_force_model(aero=False),
    ).run(q0, np.zeros(robot.nv), initial_contact(robot, q0, "FLIGHT"))
    first = [(e.kind, e.foot, e.element) for e in log.events[:2]]
    assert first == [("limit_engaged", "", "ankle.lower"), ("limit_released", "", "ankle.lower")]
    released = log.events_of("limit_released")[0].time_s
    assert 0.1 - 1e-3 <= released <= 0.1 + 1e-3
    assert log.q[-1, 4] > 0.05  # flexing again (on to the upper stop, 160 deg)
    assert log.q[:, 4].max() <= robot.model.upperPositionLimit[4] + 1e-9


def test_limit_rows_are_unilateral_constraints(robot):
    """The row of an engaged stop: J = -side e_v, its force in the normal rows."""
    from raven_wbc.core.contact import contact_constraints

    q = flight_pose(robot, 0.0)
    state = initial_contact(robot, q, "FLIGHT")
    index = next(
        i for i, s in enumerate(robot.joint_stops) if (s.joint, s.label) == ("ankle", "lower")
    )
    state = state._replace(limits=frozenset({index}))
    data = robot.model.createData()
    compute_terms(robot, data, q, np.zeros(robot.nv))
    cons = contact_constraints(robot, data, q, np.zeros(robot.nv), state)
    assert [(k.element, k.axis) for k in cons.kinds] == [(Element.LIMIT, "limit")]
    np.testing.assert_array_equal(cons.jacobian, [[0, 0, 0, 0, 1.0, 0]])
    assert cons.normal_rows.tolist() == [0]
    assert cons.error[0] == pytest.approx(0.0)


def test_stops_off_let_a_joint_pass(robot):
    q0 = flight_pose(robot, 20.0)
    settings = SimSettings(duration=0.1, joint_stops=False)
    log = Simulator(
        robot,
        settings,
        controller=ConstantTorque([0.0, -1.0]),
        forces=robot.external_force_model(aero=False),
    ).run(q0, np.zeros(robot.nv), initial_contact(robot, q0, "FLIGHT"))
    assert not log.events and log.q[:, 4].min() < -0.1
