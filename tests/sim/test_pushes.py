"""External pushes: validation, the force window, momentum balance in free fall, parsing.

The momentum checks run RAVEN 3D in free fall (no contact, zero torque, no thrust, no aero), so
the only external forces are gravity and the push:

* at every logged step, Newton's law for the whole robot, m a_com = m g + F_push, holds to
  round-off with a_com recomputed by Pinocchio from the logged (q, v, qddot): the push enters
  the dynamics as exactly the force F on the robot, wherever it is applied;
* summed over the run with the simulator's step, the impulse beyond gravity is F T exactly
  (to 1e-6 relative), and ``log.push_world`` records F during the window and 0 outside;
* the momentum m v_com read from the log changes by F T beyond gravity up to the first-order
  error of the semi-implicit Euler step (exact without a push, where nothing moves inside the
  robot; O(dt) with one, and shrinking with dt).

Time steps are powers of two so that the window [start, start + T) covers a whole number of
steps exactly.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pinocchio as pin
import pytest

from raven_wbc.config import read_toml
from raven_wbc.controllers.hold import ZeroTorque
from raven_wbc.core.contact import Phase, initial_contact
from raven_wbc.exceptions import (
    ConfigError,
    FrameNotFoundError,
    RavenError,
    SimulationError,
    UnknownNameError,
)
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.resources import resolve
from raven_wbc.robots.raven.model import RavenModel, load_raven
from raven_wbc.sim.scenario import parse_pushes
from raven_wbc.sim.simulator import ExternalPush, SimSettings, Simulator

FORCE = (0.3, -0.2, 0.5)  # N, world
DT = 2.0**-11
START = 16 * DT
DURATION = 32 * DT


# ----------------------------------------------------------------------------- ExternalPush
def test_push_is_a_frozen_record():
    push = ExternalPush("body_com", FORCE, 0.02, 0.05)
    assert push.frame == "body_com"
    assert push.force_world == FORCE
    with pytest.raises(AttributeError):
        push.start = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"force_world": (math.nan, 0.0, 0.0)}, "force_world"),
        ({"force_world": (0.0, math.inf, 0.0)}, "force_world"),
        ({"force_world": (0.0, 1.0)}, "force_world"),
        ({"force_world": (0.0, 1.0, 2.0, 3.0)}, "force_world"),
        ({"start": -0.01}, "start"),
        ({"start": math.nan}, "start"),
        ({"duration": -1e-3}, "duration"),
        ({"duration": math.inf}, "duration"),
        ({"start": "soon"}, "start"),
    ],
    ids=[
        "nan-force",
        "inf-force",
        "two-components",
        "four-components",
        "negative-start",
        "nan-start",
        "negative-duration",
        "inf-duration",
        "string-start",
    ],
)
def test_bad_push_raises_simulation_error(kwargs, word):
    args = {"frame": "body_com", "force_world": FORCE, "start": 0.0, "duration": 0.1, **kwargs}
    with pytest.raises(SimulationError, match=word) as info:
        ExternalPush(**args)
    assert isinstance(info.value, RavenError)


def test_force_at_is_the_force_on_a_half_open_window():
    push = ExternalPush("body_com", FORCE, 0.25, 0.5)  # exact binary fractions
    for t in (0.0, 0.2499, 0.75, 0.7500001, 1.0):
        np.testing.assert_array_equal(push.force_at(t), np.zeros(3))
    for t in (0.25, 0.5, 0.7499):
        np.testing.assert_array_equal(push.force_at(t), np.array(FORCE))
    out = push.force_at(0.5)
    out[0] = 99.0  # the returned array is a copy, not the push's own state
    np.testing.assert_array_equal(push.force_at(0.5), np.array(FORCE))
    assert push.force_at(0.5).shape == (3,)


def test_zero_duration_push_never_acts():
    push = ExternalPush("body_com", FORCE, 0.1, 0.0)
    for t in (0.0, 0.1, 0.1 + 1e-12, 0.2):
        assert not push.force_at(t).any()


# ----------------------------------------------------------------------------- Simulator
@pytest.fixture(scope="module")
def raven3d() -> RavenModel:
    return load_raven("3d")


def free_fall_start(robot: RavenModel) -> tuple[np.ndarray, np.ndarray]:
    """Lifted 0.5 m, toes and ankles at their spring rest, at rest: nothing moves inside."""
    q = robot.q0.copy()
    q[2] += 0.5
    for foot in robot.feet:
        q[foot.toe_q] = 0.0
        q[foot.ankle_q] = robot.params.leg.ankle_spring_rest
    return q, np.zeros(robot.nv)


def free_fall(robot, pushes, dt=DT, duration=64 * DT, controller=True):
    settings = SimSettings(dt=dt, control_period=dt, duration=duration)
    q0, v0 = free_fall_start(robot)
    contact0 = initial_contact(robot, q0, Phase.FLIGHT)
    sim = Simulator(
        robot,
        settings,
        controller=ZeroTorque(robot) if controller else None,
        pushes=pushes,
        forces=robot.external_force_model(aero=False),
    )
    return sim.run(q0, v0, contact0)


def newton_residuals(robot, log) -> np.ndarray:
    """m a_com - m g - F_push at every logged step (N), a_com from Pinocchio."""
    model = robot.model
    data = model.createData()
    mass = robot.total_mass
    gravity = model.gravity.linear
    out = []
    for q, v, a, push in zip(log.q, log.v, log.a, log.push_world, strict=True):
        pin.centerOfMass(model, data, q, v, a)
        out.append(mass * data.acom[0] - mass * gravity - push)
    return np.array(out)


@pytest.mark.parametrize("frame", ["body_com", "base", "left_toe_tip"])
def test_push_changes_momentum_by_force_times_duration(raven3d, frame):
    log = free_fall(raven3d, [ExternalPush(frame, FORCE, START, DURATION)])
    assert not [e for e in log.events if not e.kind.startswith("limit_")]  # no contact ever
    assert np.abs(log.tau_applied).max() == 0.0
    assert np.abs(log.point_force("thrust")).max() == 0.0
    force = np.array(FORCE)
    impulse = force * DURATION
    # log.push_world: F inside [start, start + T), 0 elsewhere
    inside = (log.t >= START) & (log.t < START + DURATION)
    assert inside.sum() == round(DURATION / DT)
    np.testing.assert_array_equal(log.push_world[inside], np.tile(force, (inside.sum(), 1)))
    np.testing.assert_array_equal(log.push_world[~inside], 0.0)
    np.testing.assert_allclose(log.push_world.sum(axis=0) * DT, impulse, rtol=1e-12)
    # Newton's law for the whole robot at every step: the push is exactly F on the robot
    residual = newton_residuals(raven3d, log)
    assert np.abs(residual).max() < 1e-6 * np.linalg.norm(force)
    # the impulse of the net force beyond gravity, step by step, is F T
    mass, gravity = raven3d.total_mass, raven3d.model.gravity.linear
    data = raven3d.model.createData()
    net = np.zeros(3)
    for q, v, a in zip(log.q[:-1], log.v[:-1], log.a[:-1], strict=True):
        pin.centerOfMass(raven3d.model, data, q, v, a)
        net += DT * (mass * data.acom[0] - mass * gravity)
    np.testing.assert_allclose(net, impulse, rtol=1e-6, atol=1e-6 * np.linalg.norm(impulse))
    # the logged momentum follows, up to the integrator's O(dt) error (measured 6e-3 relative
    # for a push on the light toe, which swings fast; a push counted twice or on the wrong
    # rows would be off by 100 %)
    momentum = mass * log.com_velocity
    change = momentum[-1] - momentum[0] - mass * gravity * (log.t[-1] - log.t[0])
    assert np.linalg.norm(change - impulse) < 2e-2 * np.linalg.norm(impulse), (change, impulse)


def test_free_fall_without_push_keeps_momentum_exactly(raven3d):
    log = free_fall(raven3d, [], controller=False)
    assert not log.push_world.any()
    mass, gravity = raven3d.total_mass, raven3d.model.gravity.linear
    momentum = mass * log.com_velocity
    expected = momentum[0] + np.outer(log.t - log.t[0], mass * gravity)
    np.testing.assert_allclose(momentum, expected, atol=1e-12)
    assert np.abs(newton_residuals(raven3d, log)).max() < 1e-10


def test_momentum_error_of_the_integrator_shrinks_with_the_step(raven3d):
    """The gap between logged momentum change and F T is the O(dt) Euler error."""
    force = np.array(FORCE)
    gaps = []
    for dt in (DT, DT / 4):
        log = free_fall(raven3d, [ExternalPush("body_com", FORCE, START, DURATION)], dt=dt)
        mass, gravity = raven3d.total_mass, raven3d.model.gravity.linear
        momentum = mass * log.com_velocity
        change = momentum[-1] - momentum[0] - mass * gravity * (log.t[-1] - log.t[0])
        gaps.append(np.linalg.norm(change - force * DURATION))
    assert gaps[1] < 0.5 * gaps[0], gaps


def test_two_pushes_add_up(raven3d):
    pushes = [
        ExternalPush("body_com", FORCE, START, DURATION),
        ExternalPush("right_toe_tip", (0.0, 0.0, -1.0), START + 8 * DT, 8 * DT),
    ]
    log = free_fall(raven3d, pushes)
    both = (log.t >= START + 8 * DT) & (log.t < START + 16 * DT)
    np.testing.assert_array_equal(log.push_world[both], np.tile([0.3, -0.2, -0.5], (8, 1)))
    assert np.abs(newton_residuals(raven3d, log)).max() < 1e-9


def test_unknown_push_frame_raises_at_construction(raven3d):
    with pytest.raises(FrameNotFoundError, match="beak") as info:
        Simulator(
            raven3d,
            SimSettings(),
            pushes=[ExternalPush("beak", FORCE, 0.0, 0.1)],
            forces=raven3d.external_force_model(aero=False),
        )
    assert isinstance(info.value, UnknownNameError)
    assert "body_com" in info.value.valid  # lists the valid frames


def test_an_absurd_push_is_refused_at_construction_and_at_load(raven3d, tmp_path):
    """A push above a thousand weights (1e30 N used to end the run in the contact solve's
    KKT check) is a SimulationError at construction, a ConfigError naming it at load."""
    from raven_wbc.sim.simulator import MAX_PUSH_WEIGHTS

    weight = raven3d.total_mass * 9.81
    forces = raven3d.external_force_model(aero=False)
    just = ExternalPush("body_com", (0.0, 0.99 * MAX_PUSH_WEIGHTS * weight, 0.0), 0.0, 0.1)
    Simulator(raven3d, SimSettings(), pushes=[just], forces=forces)
    with pytest.raises(SimulationError, match=r"1\.01e\+03 times the robot's weight"):
        Simulator(
            raven3d,
            SimSettings(),
            pushes=[
                ExternalPush("body_com", (0.0, 1.01 * MAX_PUSH_WEIGHTS * weight, 0.0), 0.0, 0.1)
            ],
            forces=forces,
        )
    table = {
        "name": "absurd",
        "behaviour": "balance",
        "robot": {"name": "raven_3d", "footprint": True},
        "push": [{"frame": "body_com", "force_n": [0.0, 1e30, 0.0], "duration_s": 0.1}],
    }
    with pytest.raises(ConfigError, match="at most 1000 times it is accepted"):
        Scenario.from_dict(table, source="test")


def test_push_on_the_planar_model(planar):
    """The planar model: a vertical push is the force on its (x, z) CoM."""
    settings = SimSettings(dt=DT, control_period=DT, duration=32 * DT)
    q0 = planar.q0.copy()
    q0[1] += 0.5
    contact0 = initial_contact(planar, q0, Phase.FLIGHT)
    push = ExternalPush("body_com", (0.0, 0.0, 2.0), 0.0, 16 * DT)
    log = Simulator(
        planar, settings, pushes=[push], forces=planar.external_force_model(aero=False)
    ).run(q0, np.zeros(planar.nv), contact0)
    assert log.push_world[:16, 2].tolist() == [2.0] * 16
    assert not log.push_world[16:].any()
    residual = newton_residuals(planar, log)
    assert np.abs(residual[:, [0, 2]]).max() < 1e-9


# ----------------------------------------------------------------------------- parsing
def test_parse_pushes_defaults_and_values():
    pushes = parse_pushes(
        [{"force_n": [0.0, 0.3, 0.0], "start_s": 0.02, "duration_s": 0.05}, {"force_n": [1, 2, 3]}],
        None,
        default_frame="body_com",
    )
    assert pushes[0] == ExternalPush("body_com", (0.0, 0.3, 0.0), 0.02, 0.05)
    assert pushes[1] == ExternalPush("body_com", (1.0, 2.0, 3.0), 0.0, 0.0)
    assert parse_pushes([{"force_n": [0, 0, 1]}], None, default_frame="base")[0].frame == "base"
    assert parse_pushes([], None, default_frame="base") == ()


def test_gust_scenario_parses_its_push():
    sc = Scenario.load("jumping_takeoff_3d_gust")
    assert sc.pushes == (ExternalPush("body_com", (0.0, 0.3, 0.0), 0.02, 0.05),)
    assert Scenario.load("jumping_takeoff_3d").pushes == ()


def base_table() -> dict:
    return copy.deepcopy(read_toml(resolve("sim", "jumping_takeoff_3d")))


FORCE_N_ERROR = r"force_n \(N\) must be 3 finite numbers"
BAD_PUSHES = {
    "force of two numbers": ({"force_n": [0.0, 0.3]}, FORCE_N_ERROR),
    "force of four numbers": ({"force_n": [0.0, 0.3, 0.0, 1.0]}, FORCE_N_ERROR),
    "force a string": ({"force_n": "strong"}, FORCE_N_ERROR),
    "force a number": ({"force_n": 0.3}, FORCE_N_ERROR),
    "force of strings": ({"force_n": ["a", 0.0, 0.0]}, "push"),
    "negative duration": ({"force_n": [0, 0.3, 0], "duration_s": -0.01}, "duration_s"),
    "negative start": ({"force_n": [0, 0.3, 0], "start_s": -0.01}, "start_s"),
    "duration a string": ({"force_n": [0, 0.3, 0], "duration_s": "long"}, "duration_s"),
    "unknown frame": ({"force_n": [0, 0.3, 0], "frame": "beak"}, "unknown frame 'beak'"),
    "no force": ({"frame": "body_com"}, "force_n"),
    "unknown key": ({"force_n": [0, 0.3, 0], "torque_n": [0, 0, 1]}, "torque_n"),
}


@pytest.mark.parametrize("case", list(BAD_PUSHES))
def test_bad_push_tables_raise_config_error(case):
    push, pattern = BAD_PUSHES[case]
    table = base_table()
    table["push"] = [push]
    with pytest.raises(ConfigError, match=pattern) as info:
        Scenario.from_dict(table, source="case.toml")
    assert info.value.source == "case.toml"


def test_unknown_push_frame_error_lists_the_valid_frames():
    table = base_table()
    table["push"] = [{"force_n": [0, 0.3, 0], "frame": "beak"}]
    with pytest.raises(ConfigError) as info:
        Scenario.from_dict(table)
    assert "body_com" in str(info.value) and "left_toe_tip" in str(info.value)


def test_non_finite_push_force_raises_config_error():
    table = base_table()
    table["push"] = [{"force_n": [math.nan, 0.3, 0.0]}]
    with pytest.raises(ConfigError, match="force"):
        Scenario.from_dict(table, source="case.toml")


def test_a_sideways_push_on_the_planar_model_is_refused_not_lost():
    """The planar model moves in x-z only: a push along y would have a zero generalized
    force (it used to run as if there were no push). On the 3D model it is a push."""
    table = read_toml(resolve("sim", "jumping_takeoff"))
    table["push"] = [
        {"frame": "body_com", "force_n": [0.0, 1000.0, 0.0], "start_s": 0.0, "duration_s": 0.05}
    ]
    with pytest.raises(ConfigError, match=r"along y, an axis the robot 'raven' \(planar\) cannot"):
        Scenario.from_dict(copy.deepcopy(table), source="test")
    table["robot"] = "raven_3d"
    table["controller"] = "hqp_3d"
    (push,) = Scenario.from_dict(table, source="test").pushes
    assert push.force_world == (0.0, 1000.0, 0.0)


def test_the_simulator_refuses_a_sideways_push_on_the_planar_model_too():
    """The same check where a push enters the simulation (a scenario changed with
    dataclasses.replace, or a Simulator built by hand, skips the scenario's)."""
    robot = load_raven("planar")
    push = ExternalPush("body_com", (0.5, 1.0, 0.0), 0.0, 0.1)
    with pytest.raises(SimulationError, match="along y"):
        Simulator(robot, SimSettings(duration=0.01), pushes=(push,))
    forward = ExternalPush("body_com", (0.5, 0.0, 0.0), 0.0, 0.1)
    assert Simulator(robot, SimSettings(duration=0.01), pushes=(forward,)).pushes == (forward,)
