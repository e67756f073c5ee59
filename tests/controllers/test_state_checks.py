"""Every controller checks the state it is given before it uses it: a clear StateError, not
a traceback from deep inside Pinocchio or a torque computed from NaN."""

from __future__ import annotations

import numpy as np
import pytest

from raven_wbc.controllers.base import RobotState
from raven_wbc.core.contact import ContactState, FootContact
from raven_wbc.exceptions import StateError
from raven_wbc.experiments.run import RobotCache, build
from raven_wbc.experiments.scenario import Scenario


@pytest.fixture(scope="module", params=["hqp", "nullspace", "hold"])
def controlled(request):
    scenario = Scenario.load("jumping_takeoff")
    robot = RobotCache()(scenario.setup, scenario.friction)
    q0, _, contact0 = scenario.setup.initial_state(robot)
    _, controller = build(scenario, robot, request.param, q0, contact0)
    return controller, robot, q0, contact0


def test_a_list_state_is_read_as_arrays(controlled):
    controller, robot, q0, contact0 = controlled
    controller.reset()
    command = controller.compute(RobotState(list(q0), [0.0] * robot.nv, contact0), 0.0)
    assert np.isfinite(command.tau).all()


@pytest.mark.parametrize(
    "change, word",
    [
        ({"q": "nan"}, "q"),
        ({"v": "short"}, "v"),
        ({"contact": None}, "ContactState"),
        ({"contact": "3 feet"}, "one FootContact per foot"),
        ({"contact": "every group"}, "one FootContact per foot"),  # the body contacts too
        ({"contact": "not feet"}, "one FootContact per foot"),
        ({"t": "x"}, "finite time"),
        ({"t": float("nan")}, "finite time"),
    ],
)
def test_a_malformed_state_is_a_state_error(controlled, change, word):
    controller, robot, q0, contact0 = controlled
    q, v, contact, t = q0.copy(), np.zeros(robot.nv), contact0, 0.0
    if change.get("q") == "nan":
        q[0] = np.nan
    if change.get("v") == "short":
        v = v[:-1]
    if "contact" in change:
        contact = ContactState((FootContact(),) * 3) if change["contact"] == "3 feet" else None
    t = change.get("t", t)
    controller.reset()
    with pytest.raises(StateError, match=word):
        controller.compute(RobotState(q, v, contact), t)


def test_a_joint_far_beyond_its_stop_is_a_state_error(controlled):
    """A measured joint may sit a little past its stop (noise, the stops' drift correction:
    accepted up to MEASURED_LIMIT_TOLERANCE), but 0.2 rad past it is no pose the robot can be
    in: refused, where every controller used to plan torques for it."""
    from raven_wbc.core.model import MEASURED_LIMIT_TOLERANCE

    controller, robot, q0, contact0 = controlled
    ankle = robot.feet[0].ankle_q
    upper = robot.model.upperPositionLimit[ankle]
    for beyond, refused in ((0.5 * MEASURED_LIMIT_TOLERANCE, False), (0.2, True)):
        q = q0.copy()
        q[ankle] = upper + beyond
        controller.reset()
        state = RobotState(q, np.zeros(robot.nv), contact0)
        if refused:
            with pytest.raises(StateError, match=rf"q\[{ankle}\] \(joint .ankle.\) = .* by 0.2 "):
                controller.compute(state, 0.0)
        else:
            assert np.isfinite(controller.compute(state, 0.0).tau).all()
