"""Per-phase task orders of the HQP (``phase_stacks``): which levels a tick solves, and that
each order is a strict hierarchy of its own (the levels of a phase's order match a controller
built with that order outright)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from raven_wbc.controllers.base import RobotState
from raven_wbc.controllers.definition import ControllerDefinition, build_controller
from raven_wbc.controllers.hqp import HQPController
from raven_wbc.core.contact import initial_contact
from raven_wbc.exceptions import ConfigError, UnknownNameError
from raven_wbc.references.base import Reference
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.tasks import ComTask, PitchTask, PostureTask, constant_reference


class PhasedReference(Reference):
    """Fixed references, and a phase set by the test."""

    phases = ("STAND", "AIR")

    def __init__(self, refs: dict, phase: str = "STAND") -> None:
        self.refs = refs
        self.phase = phase

    def __call__(self, t, state):
        return self.refs


@pytest.fixture(scope="module")
def robot():
    return load_raven("planar")


def tasks():
    return [
        PitchTask("pitch", 400.0, 40.0),
        ComTask("com_x", "x", 400.0, 40.0),
        ComTask("com_z", "z", 400.0, 40.0),
        PostureTask("posture", ["hip", "ankle"], 400.0, 40.0),
    ]


def references(robot, q):
    com = pin.centerOfMass(robot.model, robot.model.createData(), q)
    return {
        "pitch": constant_reference(q[2] + 0.1),
        "com_x": constant_reference(com[0] + 0.02, 0.3, 2.0),
        "com_z": constant_reference(com[2] + 0.01, -0.2, 1.0),
        "posture": constant_reference(q[3:5] + np.array([0.3, -0.4])),
    }


def states(robot):
    """The paper's crouch on the ground (FLAT) and the same pose in the air."""
    q = robot.q0.copy()
    v = np.zeros(robot.nv)
    v[3:5] = [1.0, -2.0]
    on_ground = RobotState(q, v, initial_contact(robot, q, "FLAT"))
    q_air = q.copy()
    q_air[1] += 0.1
    in_air = RobotState(q_air, v, initial_contact(robot, q_air, "FLIGHT"))
    return {"ground": on_ground, "air": in_air}


AIR_ORDER = ["posture", "pitch"]


def level_names(cmd):
    return [lr.name for lr in cmd.info["levels"]]


@pytest.mark.parametrize("where", ["ground", "air"])
def test_a_phase_solves_its_own_order(robot, where):
    state = states(robot)[where]
    refs = references(robot, state.q)
    reference = PhasedReference(refs)
    ctl = HQPController(robot, tasks(), reference, phase_stacks={"AIR": AIR_ORDER}, verify=True)
    default = level_names(ctl.compute(state, 0.0))
    assert default == ["pitch", "com_x", "com_z", "posture", "regularization"]
    reference.phase = "AIR"
    assert level_names(ctl.compute(state, 0.0)) == [*AIR_ORDER, "regularization"]
    reference.phase = "STAND"
    assert level_names(ctl.compute(state, 0.0)) == default


@pytest.mark.parametrize("where", ["ground", "air"])
def test_a_phase_order_is_the_hierarchy_of_that_order(robot, where):
    """Torques and level residuals in phase AIR equal a controller built with AIR's order."""
    state = states(robot)[where]
    refs = references(robot, state.q)
    staged = HQPController(
        robot, tasks(), PhasedReference(refs, "AIR"), phase_stacks={"AIR": AIR_ORDER}
    )
    by_name = {t.name: t for t in tasks()}
    direct = HQPController(robot, [by_name[n] for n in AIR_ORDER], PhasedReference(refs))
    a, b = staged.compute(state, 0.0), direct.compute(state, 0.0)
    np.testing.assert_allclose(a.tau, b.tau, rtol=1e-7, atol=1e-9)
    for la, lb in zip(a.info["levels"], b.info["levels"], strict=True):
        assert la.name == lb.name
        assert la.residual == pytest.approx(lb.residual, rel=1e-7, abs=1e-9)


def test_the_order_changes_what_gives_way_in_the_air(robot):
    """In the air two motors cannot hold the pitch and set the posture at once: first in
    the order, the posture is met; second, it is not (the test of why a landing needs it)."""
    state = states(robot)["air"]
    refs = references(robot, state.q)
    reference = PhasedReference(refs)
    ctl = HQPController(robot, tasks(), reference, phase_stacks={"AIR": AIR_ORDER})
    levels = ctl.compute(state, 0.0).info["levels"]
    posture_second = next(lr for lr in levels if lr.name == "posture")
    reference.phase = "AIR"
    posture_first = ctl.compute(state, 0.0).info["levels"][0]
    assert posture_first.name == "posture"
    assert posture_first.residual < 1e-6
    assert posture_second.residual > 1.0


def test_reset_returns_to_the_default_order(robot):
    state = states(robot)["ground"]
    reference = PhasedReference(references(robot, state.q), "AIR")
    ctl = HQPController(robot, tasks(), reference, phase_stacks={"AIR": AIR_ORDER})
    ctl.compute(state, 0.0)
    assert ctl.solver is ctl.stacks["AIR"].solver
    ctl.reset()
    assert ctl.solver is not ctl.stacks["AIR"].solver
    assert ctl.level_names == ["pitch", "com_x", "com_z", "posture", "regularization"]


@pytest.mark.parametrize(
    ("stacks", "match"),
    [
        ({"AIR": ["posture", "yaw"]}, "yaw"),
        ({"AIR": ["posture", "posture"]}, "twice|distinct"),
        ({"AIR": []}, "one or more"),
        ({"FLYING": ["posture"]}, "FLYING"),
        ({"AIR": [[], "posture"]}, "empty level"),
        ({"AIR": "posture"}, "list of task names"),
    ],
)
def test_bad_phase_stacks_are_named_errors(robot, stacks, match):
    state = states(robot)["ground"]
    with pytest.raises((ConfigError, UnknownNameError), match=match):
        HQPController(
            robot, tasks(), PhasedReference(references(robot, state.q)), phase_stacks=stacks
        )


def test_phase_stacks_need_a_reference_that_names_its_phases(robot):
    """A reference without phases would never switch order: refused, not ignored."""

    class Unphased(PhasedReference):
        phases = ()

    refs = references(robot, robot.q0)
    with pytest.raises(ConfigError, match="names none"):
        HQPController(robot, tasks(), Unphased(refs), phase_stacks={"AIR": AIR_ORDER})


def test_weights_must_fit_every_phase_order(robot):
    refs = references(robot, robot.q0)
    with pytest.raises(ConfigError, match="weights give 5 values"):
        HQPController(
            robot,
            tasks(),
            PhasedReference(refs),
            weights=[1.0, 1e-3, 1e-6, 1e-9, 1e-12],
            phase_stacks={"AIR": AIR_ORDER},
        )


def test_a_phase_needs_references_only_for_its_own_tasks(robot):
    """In the air the order is posture > pitch: com_x and com_z need no reference there."""
    state = states(robot)["air"]
    refs = references(robot, state.q)
    air_only = {name: refs[name] for name in AIR_ORDER}
    ctl = HQPController(
        robot, tasks(), PhasedReference(air_only, "AIR"), phase_stacks={"AIR": AIR_ORDER}
    )
    assert level_names(ctl.compute(state, 0.0)) == [*AIR_ORDER, "regularization"]
    ctl.reference.phase = "STAND"  # the default order needs them all
    with pytest.raises(UnknownNameError, match="com_x"):
        ctl.compute(states(robot)["ground"], 0.0)


def test_assemble_takes_the_order_of_the_phase_it_is_given(robot):
    state = states(robot)["air"]
    refs = references(robot, state.q)
    ctl = HQPController(
        robot, tasks(), PhasedReference(refs, "STAND"), phase_stacks={"AIR": AIR_ORDER}
    )
    from raven_wbc.core.dynamics import compute_terms

    terms = compute_terms(robot, ctl.data, state.q, state.v)
    ext = np.zeros(robot.nv)
    air = ctl.assemble(state, terms, ext, refs, phase="AIR")
    assert [eq.name for eq in air.equations] == AIR_ORDER
    y_air, levels, _ = ctl.solve(air)
    assert [lr.name for lr in levels] == [*AIR_ORDER, "regularization"]
    stand = ctl.assemble(state, terms, ext, refs, phase="STAND")
    assert [eq.name for eq in stand.equations] == ["pitch", "com_x", "com_z", "posture"]
    with pytest.raises(UnknownNameError, match="FLYING"):
        ctl.assemble(state, terms, ext, refs, phase="FLYING")


BASE = {
    "name": "staged",
    "kind": "hqp",
    "tasks": [
        {"name": "pitch", "type": "pitch"},
        {"name": "com_x", "type": "com", "direction": [1.0, 0.0, 0.0]},
        {"name": "posture", "type": "posture", "joints": "actuated"},
    ],
}


def test_definition_reads_phase_stacks(robot):
    table = {**BASE, "phase_stacks": {"AIR": ["posture", ["pitch", "com_x"]]}}
    definition = ControllerDefinition.from_dict(table)
    assert definition.phase_stacks == (("AIR", (("posture",), ("pitch", "com_x"))),)
    state = states(robot)["air"]
    refs = references(robot, state.q)
    ctl = build_controller(definition, robot, PhasedReference(refs, "AIR"))
    assert level_names(ctl.compute(state, 0.0)) == ["posture", "pitch+com_x", "regularization"]


@pytest.mark.parametrize(
    ("stacks", "match"),
    [
        ({"AIR": ["posture", "yaw"]}, "not the name of a \\[\\[tasks\\]\\] entry"),
        ({"AIR": "posture"}, "priority order"),
        ({"AIR": ["posture", 3]}, "task name or a list"),
        ({"AIR": ["posture", ["pitch", "posture"]]}, "twice"),
        ("posture", "table of phase"),
    ],
)
def test_definition_refuses_bad_phase_stacks(stacks, match):
    with pytest.raises(ConfigError, match=match):
        ControllerDefinition.from_dict({**BASE, "phase_stacks": stacks})


def test_the_cascade_has_no_phase_stacks():
    table = {**BASE, "kind": "nullspace", "phase_stacks": {"AIR": ["posture"]}}
    with pytest.raises(ConfigError, match="kind = 'hqp'"):
        ControllerDefinition.from_dict(table)
