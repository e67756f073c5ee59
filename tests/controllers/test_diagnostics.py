"""Every controller reports one typed record, with the same fields."""

import math

import numpy as np
import pytest

from raven_wbc.controllers import StepDiagnostics
from raven_wbc.controllers.base import RobotState
from raven_wbc.controllers.definition import ControllerDefinition
from raven_wbc.experiments.run import build as make_controller
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.robots.raven.model import load_raven


@pytest.fixture(scope="module")
def commands():
    sc = Scenario.load("jumping_takeoff")
    robot = sc.setup.build(None)
    q0, v0, contact0 = sc.setup.initial_state(robot)
    state = RobotState(q0, v0, contact0)
    out = {}
    for name in ("hqp", "nullspace", "hold"):
        _, ctrl = make_controller(sc, robot, ControllerDefinition.load(name), q0, contact0)
        ctrl.reset()
        out[name] = ctrl.compute(state, 0.0)
    return out


def test_every_controller_returns_the_same_record(commands):
    for name, cmd in commands.items():
        assert isinstance(cmd.info, StepDiagnostics), name
        assert cmd.info.field_names() == StepDiagnostics.field_names()


def test_each_controller_fills_what_it_measures(commands):
    hqp, cascade, hold = (commands[k].info for k in ("hqp", "nullspace", "hold"))
    assert hqp.levels and hqp.levels[-1].name == "regularization"
    assert hqp.relaxed is False and hqp.fallbacks == 0 and hqp.step_us > 0
    assert set(hqp.timing_us) >= {"model", "reference", "assembly", "solve", "levels"}
    assert hqp.consistency_gap is None and hqp.eom_residual is None  # not verified
    assert cascade.consistency_gap is not None and math.isfinite(cascade.consistency_gap)
    assert cascade.levels is None and cascade.normal_forces is not None  # diagnostics on
    assert cascade.task_errors.keys() == {"pitch", "com_x", "com_z"}
    assert all(getattr(hold, f) is None for f in StepDiagnostics.field_names())


def test_the_record_reads_like_the_former_dict():
    d = StepDiagnostics(step_us=12.0, levels=[])
    assert d["step_us"] == 12.0 and d.get("eom_residual") is None
    assert "step_us" in d and "eom_residual" not in d
    with pytest.raises(KeyError):
        d["eom_residual"]  # noqa: B018
    d.update({"relaxed": True}, custom=np.ones(2))
    assert d.relaxed is True and d["custom"].shape == (2,) and d.extra == {"custom": d["custom"]}
    assert set(d) == {"step_us", "levels", "relaxed", "custom"} and len(d) == 4


def test_a_verified_hqp_fills_the_residuals():
    robot = load_raven("planar")
    sc = Scenario.load("jumping_takeoff")
    q0, v0, contact0 = sc.setup.initial_state(robot)
    _, ctrl = make_controller(sc, robot, "hqp", q0, contact0, verify=True)
    info = ctrl.compute(RobotState(q0, v0, contact0), 0.0).info
    assert info.eom_residual <= 1e-8 and info.contact_residual <= 1e-8
    assert info.max_violation <= 1e-9 and isinstance(info.active, list)
