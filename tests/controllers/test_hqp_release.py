"""The HQP releases a contact that no command within its hard limits keeps pushing.

The state is a touchdown of the planar RAVEN's hop (``height_jump`` at t = 0.544 s, recorded):
the foot lands flat and slides back while the legs fold at 15 rad/s. No torque within the
envelope keeps both points pushing: the least-violation plan of the relaxation pulls on the
ground and asks for torques far beyond the motors. Planned with the pulling point released
(it is going to leave), every hard limit holds.
"""

from __future__ import annotations

import numpy as np
import pytest

from raven_wbc.controllers.base import RobotState
from raven_wbc.controllers.hqp import HQPController
from raven_wbc.core.contact import ContactState, FootContact
from raven_wbc.core.feet import Element
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.tasks import PitchTask, PostureTask, constant_reference

Q = np.array(
    [
        0.5963308134519335,
        0.18770318888679233,
        -0.03468123560870382,
        4.23457665526877,
        1.3011682460319387,
        -0.0061436618197527,
    ]
)
V = np.array(
    [
        1.306341230111839,
        -1.0073366934650965,
        1.4500063361961744,
        -15.32137165098557,
        15.638812701868744,
        -1.767447387079345,
    ]
)
ANCHORS = {
    Element.JOINT_POINT: np.array([0.6451961222571079, 0.0, -0.00066300784472666]),
    Element.TIP: np.array([0.7056185870520346, 0.0, 0.0]),
}


@pytest.fixture(scope="module")
def robot():
    return load_raven("planar")


def command(robot, release: bool):
    contact = ContactState(
        (FootContact(frozenset(ANCHORS), ANCHORS, 0.0, np.array([-1.0, 0.0, 0.0])),)
    )
    refs = {"pitch": constant_reference(Q[2]), "posture": constant_reference(Q[3:5])}
    ctl = HQPController(
        robot,
        [PitchTask("pitch", 400.0, 40.0), PostureTask("posture", ["hip", "ankle"], 400.0, 40.0)],
        lambda t, s: refs,
        verify=True,
        release_pulling=release,
    )
    return ctl.compute(RobotState(Q, V, contact), 0.0), ctl


def test_the_least_violation_plan_pulls_and_overdrives_the_motors(robot):
    cmd, ctl = command(robot, release=False)
    assert cmd.info["relaxed"]
    assert cmd.info["hard_violation"] > 1.0
    assert cmd.info.get("released_contacts") is None
    excess = ctl.actuator.excess(cmd.tau, V).max()
    pulls = min(cmd.info["point_normal_forces"])
    assert excess > 1.0 or pulls < -1e-3


def test_the_pulling_point_is_released_and_every_limit_holds(robot):
    cmd, ctl = command(robot, release=True)
    assert cmd.info["released_contacts"]
    assert all(name.startswith("leg.") for name in cmd.info["released_contacts"])
    assert not cmd.info.get("relaxed")
    assert ctl.actuator.excess(cmd.tau, V).max() <= 1e-9
    assert min(cmd.info["point_normal_forces"], default=0.0) >= -1e-9
    assert cmd.info["eom_residual"] < 1e-6


def test_a_definition_sets_release_pulling(robot):
    from raven_wbc.controllers.definition import ControllerDefinition, build_controller
    from raven_wbc.exceptions import ConfigError

    table = {
        "name": "no_release",
        "kind": "hqp",
        "solver": {"release_pulling": False},
        "tasks": [{"name": "pitch", "type": "pitch"}],
    }
    definition = ControllerDefinition.from_dict(table)
    assert definition.release_pulling is False
    refs = {"pitch": constant_reference(Q[2])}
    ctl = build_controller(definition, robot, lambda t, s: refs)
    assert ctl.release_pulling is False
    assert ControllerDefinition.from_dict({**table, "solver": {}}).release_pulling is True
    with pytest.raises(ConfigError, match="release_pulling must be true or false"):
        ControllerDefinition.from_dict({**table, "solver": {"release_pulling": "yes"}})


def test_a_toe_resting_on_its_released_stop_is_planned_on_it(robot):
    """Toe tip down, toe 1e-5 rad off its stop and leaving it at 0.04 rad/s (the step after
    the simulator released the stop): the HQP plans the stop engaged (one more contact row,
    its reaction >= 0) unless plan_resting_stops=False; a toe far from its stop stays free."""
    q = robot.q0.copy()
    stop = robot.feet[0].stop
    q[stop.q] = stop.position - 1e-5
    v = np.zeros(robot.nv)
    v[stop.v] = -0.04
    tip = FootContact(frozenset({Element.TIP}), {Element.TIP: np.zeros(3)})
    state = RobotState(q, v, ContactState((tip,)))
    refs = {"pitch": constant_reference(q[2]), "posture": constant_reference(q[3:5])}
    tasks = [PitchTask("pitch", 400.0, 40.0), PostureTask("posture", ["hip", "ankle"], 400.0, 40.0)]

    def rows(plan: bool, at: RobotState) -> int:
        ctl = HQPController(robot, tasks, lambda t, s: refs, plan_resting_stops=plan)
        return len(ctl.compute(at, 0.0).forces)

    assert rows(False, state) == 2  # the tip's x and z
    assert rows(True, state) == 3  # and the stop
    far = q.copy()
    far[stop.q] = stop.position - 0.1
    assert rows(True, RobotState(far, v, state.contact)) == 2


def test_a_definition_turns_the_resting_stops_off_and_refuses_a_non_boolean():
    from raven_wbc.config import read_toml
    from raven_wbc.controllers.definition import ControllerDefinition
    from raven_wbc.exceptions import ConfigError
    from raven_wbc.resources import resolve

    table = read_toml(resolve("controllers", "hqp"))
    assert ControllerDefinition.from_dict(table).plan_resting_stops  # the default
    table.setdefault("solver", {})["plan_resting_stops"] = False
    assert not ControllerDefinition.from_dict(table).plan_resting_stops
    table["solver"]["plan_resting_stops"] = "no"
    with pytest.raises(ConfigError, match="plan_resting_stops must be true or false"):
        ControllerDefinition.from_dict(table)
