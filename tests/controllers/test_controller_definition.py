"""Controller definitions: every shipped TOML loads, builds and runs; malformed ones raise.

The expected contents are read from the TOML files with the plain parser (``read_toml``),
independently of :meth:`ControllerDefinition.from_dict`.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

import raven_wbc as rw
from raven_wbc.config import read_toml
from raven_wbc.controllers.base import RobotState
from raven_wbc.controllers.definition import (
    KINDS,
    TASK_TYPES,
    ControllerDefinition,
    build_controller,
)
from raven_wbc.controllers.hold import JointHold
from raven_wbc.controllers.hqp import BACKENDS, HQPController
from raven_wbc.controllers.nullspace import RECURSIONS, NullSpaceController
from raven_wbc.core.contact import initial_contact
from raven_wbc.exceptions import ConfigError, RavenError, UnknownNameError
from raven_wbc.resources import shipped_file, shipped_names
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.robots.raven.takeoff import TakeoffReference, TakeoffSpec
from raven_wbc.tasks import AngularMomentumTask, ComTask, FramePositionTask, PitchTask, PostureTask

TASK_CLASSES = {
    "pitch": PitchTask,
    "com": ComTask,
    "frame_position": FramePositionTask,
    "orientation": rw.tasks.OrientationTask,
    "posture": PostureTask,
    "angular_momentum": AngularMomentumTask,
}
SHIPPED = shipped_names("controllers")


@pytest.fixture(scope="module")
def robot():
    return load_raven("planar")


def raw(name: str) -> dict:
    return read_toml(shipped_file("controllers", name))  # the plain TOML parse


def build(definition, robot):
    spec = TakeoffSpec()
    reference = TakeoffReference(robot, spec, robot.q0)
    contact = initial_contact(robot, robot.q0, "FLAT")
    return build_controller(
        definition,
        robot,
        reference,
        directions={"takeoff": spec.direction, "takeoff_normal": spec.normal},
        initial_state=(robot.q0, contact),
    ), contact


def test_the_documented_definitions_are_shipped():
    for name in (
        "hqp",
        "hqp_paper_order",
        "hqp_weighted",
        "hqp_daqp_native",
        "nullspace",
        "nullspace_printed",
        "hold",
    ):
        assert name in SHIPPED


LEGGED = {"hqp_legged": "solo12", "hqp_talos": "talos_legs"}
"""Shipped definitions for the example-robot-data robots, and the robot each is for."""


def build_legged(definition, name):
    from raven_wbc.references.balance import BalanceReference
    from raven_wbc.robots.erd import load_robot

    legged = load_robot(name, visuals=False)
    phase = "TIP" if len(legged.feet[0].points) == 1 else "FLAT"
    contact = initial_contact(legged, legged.q0, phase)
    reference = BalanceReference(legged, legged.q0)
    ctl = build_controller(definition, legged, reference)
    return legged, ctl, contact


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_definition_loads_builds_and_runs(name, robot):
    table = raw(name)
    definition = ControllerDefinition.load(name)
    assert definition.name == table["name"] and definition.kind == table["kind"]
    by_path = ControllerDefinition.load(shipped_file("controllers", name))
    assert by_path.tasks == definition.tasks and by_path.kind == definition.kind
    if name in LEGGED:
        robot, ctl, contact = build_legged(definition, LEGGED[name])
    else:
        ctl, contact = build(definition, robot)
    expected_type = {"hqp": HQPController, "nullspace": NullSpaceController, "hold": JointHold}[
        table["kind"]
    ]
    assert isinstance(ctl, expected_type)
    if table["kind"] == "hqp":
        solver = table.get("solver", {})
        assert ctl.backend == solver.get("backend", "proxqp")
        assert ctl.on_infeasible == solver.get("on_infeasible", "relax")
        limits = table.get("limits", {})
        for key, value in limits.items():
            assert getattr(ctl.limits, key) == pytest.approx(value), key
        tasks = [t for level in ctl.levels for t in level]
    elif table["kind"] == "nullspace":
        ns = table.get("nullspace", {})
        assert ctl.damping == pytest.approx(ns.get("damping", 1e-4))
        assert ctl.recursion == ns.get("recursion", "standard")
        tasks = ctl.tasks
    else:
        hold = table.get("hold", {})
        assert (ctl.kp, ctl.kd) == (hold.get("kp", 20.0), hold.get("kd", 0.4))
        tasks = []
    assert [t.name for t in tasks] == [t["name"] for t in table.get("tasks", [])]
    for task, spec in zip(tasks, table.get("tasks", []), strict=True):
        assert isinstance(task, TASK_CLASSES[spec["type"]])
        if "kp" in spec and not task.velocity_level:
            np.testing.assert_array_equal(task.kp, spec["kp"])
        if "kd" in spec:
            np.testing.assert_array_equal(task.kd, spec["kd"])
    cmd = ctl.compute(RobotState(robot.q0, np.zeros(robot.nv), contact), 0.0)
    assert cmd.tau.shape == (len(robot.actuated_v),) and np.all(np.isfinite(cmd.tau))


# ----------------------------------------------------------------------------- errors
def mutated(base: str, edit) -> dict:
    table = copy.deepcopy(raw(base))
    edit(table)
    return table


def expect(table, error, *fragments):
    with pytest.raises(error) as info:
        ControllerDefinition.from_dict(table, source="test.toml")
    assert isinstance(info.value, RavenError)
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    return info.value


def test_unknown_keys_list_the_valid_ones():
    expect(
        mutated("hqp", lambda t: t.update(solverr={})),
        ConfigError,
        "solverr",
        "solver",
        "tasks",
        "limits",
    )
    expect(
        mutated("hqp", lambda t: t["solver"].update(backnd="proxqp")),
        ConfigError,
        "backnd",
        "backend",
        "eps_abs",
    )
    expect(
        mutated("hqp", lambda t: t["limits"].update(torque_limit=True)),
        ConfigError,
        "torque_limit",
        "torque_scale",
        "friction",
    )
    expect(
        mutated("hqp", lambda t: t["tasks"][0].update(gain=1.0)), ConfigError, "gain", "kp", "kd"
    )
    expect(
        mutated("nullspace", lambda t: t["nullspace"].update(lambda_=1e-3)),
        ConfigError,
        "lambda_",
        "damping",
        "recursion",
    )
    expect(
        mutated("hqp", lambda t: t.update(regularization={"tau": 1.0})),
        ConfigError,
        "tau",
        "torque",
        "qddot",
    )


def test_unknown_names_list_the_valid_ones():
    err = expect(
        mutated("hqp", lambda t: t["tasks"][1].update(type="centroid")),
        UnknownNameError,
        "centroid",
        *TASK_TYPES,
    )
    assert err.valid == sorted(TASK_TYPES)
    err = expect(
        mutated("hqp", lambda t: t["solver"].update(backend="gurobi")),
        UnknownNameError,
        "gurobi",
        *BACKENDS,
    )
    assert set(err.valid) == set(BACKENDS)
    expect(mutated("hqp", lambda t: t.update(kind="mpc")), UnknownNameError, "mpc", *KINDS)
    expect(
        mutated("nullspace", lambda t: t["nullspace"].update(recursion="usual")),
        UnknownNameError,
        "usual",
        *RECURSIONS,
    )
    expect(
        mutated("hqp", lambda t: t["solver"].update(on_infeasible="ignore")),
        UnknownNameError,
        "ignore",
        "raise",
        "relax",
    )
    with pytest.raises(UnknownNameError) as info:
        ControllerDefinition.load("no_such_controller")
    for name in SHIPPED:
        assert name in str(info.value)


def test_duplicate_task_names():
    def dup(t):
        t["tasks"][2]["name"] = t["tasks"][0]["name"]

    expect(mutated("hqp", dup), ConfigError, repr(raw("hqp")["tasks"][0]["name"]))


@pytest.mark.parametrize(
    "gain, value",
    [
        ("kp", -1.0),
        ("kd", -0.5),
        ("kp", float("nan")),
        ("kd", float("inf")),
        ("kp", "high"),
        ("kd", True),
    ],
)
def test_bad_gains(gain, value):
    expect(mutated("hqp", lambda t: t["tasks"][0].update({gain: value})), ConfigError, gain)
    expect(mutated("nullspace", lambda t: t["tasks"][1].update({gain: value})), ConfigError, gain)


def test_values_beyond_their_upper_bounds_are_refused_at_load():
    """Gains, the solver's tolerance and the joint look-aheads have upper bounds: beyond
    them a run used to end in a QPError mid-way (kp 1e30, eps_abs 0.1)."""
    from raven_wbc.controllers.hqp import MAX_EPS_ABS
    from raven_wbc.controllers.hqp.limits import MAX_HORIZON_S
    from raven_wbc.tasks import MAX_GAINS, PitchTask

    for gain in ("kp", "kd"):
        too_high = 1.5 * MAX_GAINS[gain]
        expect(
            mutated("hqp", lambda t, g=gain, x=too_high: t["tasks"][0].update({g: x})),
            ConfigError,
            f"{gain} must be <= {MAX_GAINS[gain]}",
        )
        with pytest.raises(ConfigError, match=f"{gain} must be <= "):
            PitchTask("pitch", **{gain: too_high})
    PitchTask("pitch", kp=MAX_GAINS["kp"], kd=MAX_GAINS["kd"])  # the bounds themselves pass
    expect(
        mutated("hqp", lambda t: t["solver"].update(eps_abs=0.1)),
        ConfigError,
        f"eps_abs must be <= {MAX_EPS_ABS}",
    )
    for key in ("horizon", "speed_horizon"):
        expect(
            mutated("hqp", lambda t, k=key: t["limits"].update({k: 2 * MAX_HORIZON_S})),
            ConfigError,
            f"{key} must be in (0, {MAX_HORIZON_S:g}] s",
        )


def test_other_malformed_definitions(robot):
    expect(
        mutated("nullspace", lambda t: t["nullspace"].update(damping=-1e-4)), ConfigError, "damping"
    )
    expect(mutated("hqp", lambda t: t["limits"].update(torque="yes")), ConfigError, "torque")
    expect(
        mutated("hqp", lambda t: t["limits"].update(torque_scale=-0.5)), ConfigError, "torque_scale"
    )
    expect(mutated("hqp", lambda t: t.update(tasks=[])), ConfigError, "task")
    expect(mutated("hqp", lambda t: t.pop("tasks")), ConfigError, "tasks")
    expect(mutated("hqp", lambda t: t.pop("kind")), ConfigError, "kind")
    expect(mutated("hqp", lambda t: t["tasks"][0].pop("type")), ConfigError, "type")
    expect(mutated("hqp", lambda t: t["solver"].update(max_iter=0)), ConfigError, "max_iter")
    expect(
        mutated("nullspace", lambda t: t["nullspace"].update(flight_hold=[1.0])),
        ConfigError,
        "flight_hold",
    )
    expect(
        mutated("hold", lambda t: t["hold"].update(feedforward="dynamic")),
        ConfigError,
        "feedforward",
    )
    # caught when building: a frame or a direction that does not exist, weights of the
    # wrong length
    bad_frame = ControllerDefinition.from_dict(
        mutated(
            "hqp",
            lambda t: t["tasks"].append({"name": "foot", "type": "frame_position", "frame": "paw"}),
        )
    )
    with pytest.raises(UnknownNameError, match="toe_tip"):
        build(bad_frame, robot)
    bad_direction = ControllerDefinition.from_dict(
        mutated("hqp", lambda t: t["tasks"][1].update(direction="sideways"))
    )
    with pytest.raises(UnknownNameError, match="takeoff_normal"):
        build(bad_direction, robot)
    bad_weights = ControllerDefinition.from_dict(
        mutated("hqp_weighted", lambda t: t["solver"].update(weights=[1.0, 1e-3]))
    )
    with pytest.raises(ConfigError, match="weights"):
        build(bad_weights, robot)


def test_from_dict_round_trip_of_every_shipped_file():
    for name in SHIPPED:
        table = raw(name)
        definition = ControllerDefinition.from_dict(table)
        assert [t["name"] for t in definition.tasks] == [t["name"] for t in table.get("tasks", [])]


@pytest.mark.parametrize(
    "base, edit, fragments",
    [
        ("hqp", lambda t: t["tasks"][0].update(name=7), ["name must be a non-empty string", "7"]),
        ("hqp", lambda t: t["tasks"][0].update(name=""), ["name must be a non-empty string"]),
        ("hqp", lambda t: t["tasks"][2].update(axes=5), ["axes must be a non-empty string", "5"]),
        ("hqp", lambda t: t["tasks"][1].update(direction=[1, 2]), ["direction", "[x, y, z]"]),
        ("hqp", lambda t: t["tasks"][1].update(direction=[1, True, 0]), ["direction"]),
        ("hqp", lambda t: t["tasks"][3].update(joints=5), ["joints", "actuated"]),
        ("hqp", lambda t: t["tasks"][3].update(joints=["hip", 3]), ["joints"]),
        ("hqp_weighted", lambda t: t["solver"].update(weights="abc"), ["weights", "'abc'"]),
        ("hqp_weighted", lambda t: t["solver"].update(weights=[1, "a"]), ["weights[1]", "'a'"]),
        ("hqp", lambda t: t["solver"].update(max_iter=2.7), ["max_iter must be an integer"]),
        ("hqp", lambda t: t["solver"].update(max_iter=True), ["max_iter must be an integer"]),
        ("hqp", lambda t: t["solver"].update(verify=1), ["verify must be true or false"]),
        ("hqp", lambda t: t["limits"].update(horizon=0.0), ["horizon must be in (0, 1] s"]),
        (
            "nullspace",
            lambda t: t["nullspace"].update(flight_hold=["a", 1.0]),
            ["flight_hold[0] must be a number"],
        ),
        (
            "nullspace",
            lambda t: t["nullspace"].update(diagnostics="yes"),
            ["diagnostics must be true or false"],
        ),
    ],
)
def test_values_of_the_wrong_type_name_the_key(base, edit, fragments):
    """A value of the wrong type anywhere is a ConfigError naming the file, the key, what was
    expected and what was found (not a raw TypeError or a silent truncation)."""
    error = expect(mutated(base, edit), ConfigError, *fragments)
    assert error.source == "test.toml"


def test_a_posture_joint_that_does_not_exist_is_named_when_building(robot):
    definition = ControllerDefinition.from_dict(
        mutated("hqp", lambda t: t["tasks"][3].update(joints=["hip", "knee"]))
    )
    with pytest.raises(UnknownNameError, match="unknown posture joint 'knee'.*ankle, hip"):
        build(definition, robot)


def test_a_hold_controller_with_a_task_stack_is_refused():
    table = mutated("hold", lambda t: t.update(tasks=[{"name": "pitch", "type": "pitch"}]))
    expect(table, ConfigError, "no task stack", "[[tasks]]")


def test_references_share_one_interface(robot):
    """Every shipped reference is a Reference (reset, contact_plan, phase); a plain function
    is wrapped; anything else is refused when the controller is built."""
    from raven_wbc.references.balance import BalanceReference
    from raven_wbc.references.base import FunctionReference, Reference, as_reference
    from raven_wbc.robots.raven.takeoff import TakeoffReference, TakeoffSpec

    assert isinstance(TakeoffReference(robot, TakeoffSpec(), robot.q0), Reference)
    assert isinstance(BalanceReference(robot, robot.q0), Reference)
    wrapped = as_reference(lambda t, s: {"x": 1})
    assert isinstance(wrapped, FunctionReference) and wrapped(0.0, None) == {"x": 1}
    assert wrapped.contact_plan(0.0, None) is None and wrapped.phase is None
    with pytest.raises(ConfigError, match="not a Reference nor a function"):
        HQPController(robot, [], 5)


@pytest.mark.parametrize(
    "kind, section",
    [("nullspace", "limits"), ("nullspace", "solver"), ("hold", "solver"), ("hqp", "hold")],
)
def test_a_section_the_kind_does_not_read_is_refused_not_ignored(kind, section):
    from raven_wbc.config import read_toml
    from raven_wbc.resources import resolve

    table = read_toml(resolve("controllers", kind))
    table[section] = {"verify": True} if section == "solver" else {}
    with pytest.raises(ConfigError, match=rf"\[{section}\] does not apply to a '{kind}'"):
        ControllerDefinition.from_dict(table, source="test")
