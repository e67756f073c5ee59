"""The simulated world may differ from what the controller knows: ``[truth]`` in a scenario.

The controller plans with the scenario's robot, friction and clean measurements; the
simulator integrates the truth: other robot parameters, another ground friction, weaker
motors, and the controller's measurements carry seeded sensor noise.
"""

from __future__ import annotations

import numpy as np
import pytest

from raven_wbc.config import read_toml
from raven_wbc.exceptions import ConfigError
from raven_wbc.experiments.run import run
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.resources import resolve


def table(**truth: object) -> dict:
    base = read_toml(resolve("sim", "jumping_takeoff"))
    base["sim"]["duration_s"] = 0.1
    base.pop("description", None)
    return {**base, "truth": truth}


def test_the_simulated_robot_has_the_true_parameters_the_controller_does_not():
    sc = Scenario.from_dict(table(params={"body.mass": 0.6}))
    model = sc.setup.build(None)
    result = run(sc)
    assert model.total_mass == pytest.approx(0.6)  # the controller's model: the paper's
    assert result.robot.total_mass == pytest.approx(0.7)  # the simulated one: 0.1 kg more
    nominal = run(Scenario.from_dict(table()))
    assert not np.allclose(nominal.log.com, result.log.com)


def test_weaker_motors_and_another_ground_are_the_simulators_only():
    told = table(friction=0.3, torque_scale=0.7)
    told["contact"] = {"friction": 0.8}
    result = run(Scenario.from_dict(told), "nullspace")
    nominal = run(Scenario.from_dict(table()), "nullspace")
    np.testing.assert_allclose(result.log.torque_upper[0], 0.7 * nominal.log.torque_upper[0])
    assert result.log.meta["friction"] == 0.3 and result.summary.friction_coefficient == 0.3


def test_sensor_noise_is_seeded_and_only_the_controller_sees_it():
    a = run(Scenario.from_dict(table(sensor_noise_q=1e-3, sensor_noise_v=1e-2, noise_seed=3)))
    b = run(Scenario.from_dict(table(sensor_noise_q=1e-3, sensor_noise_v=1e-2, noise_seed=3)))
    c = run(Scenario.from_dict(table(sensor_noise_q=1e-3, sensor_noise_v=1e-2, noise_seed=4)))
    clean = run(Scenario.from_dict(table()))
    np.testing.assert_array_equal(a.log.tau_command, b.log.tau_command)  # reproducible
    assert not np.array_equal(a.log.tau_command, c.log.tau_command)
    assert not np.array_equal(a.log.tau_command, clean.log.tau_command)
    np.testing.assert_array_equal(a.log.q[0], clean.log.q[0])  # the truth starts the same


@pytest.mark.parametrize(
    "truth, words",
    [
        ({"params": {"body.mas": 0.6}}, ["body.mas", "body.mass"]),
        ({"params": {"body.mass": -1.0}}, ["body.mass", "> 0"]),
        ({"params": 5}, ["params"]),
        ({"torque_scale": 1.5}, ["torque_scale"]),
        ({"torque_scale": 0.0}, ["torque_scale"]),
        ({"friction": -0.1}, ["friction"]),
        ({"sensor_noise_q": -1.0}, ["sensor_noise_q"]),
        ({"sensor_noise_q": 0.05}, ["sensor_noise_q must be <= 0.01"]),
        (
            {"params": {"leg.toe_stop": 0.9774}},  # 56 deg against the model's 50
            ["joint 'toe' reaches", "0.977", "more than 0.1 beyond", "0.872665"],
        ),
        ({"noise_seed": 1.5}, ["noise_seed"]),
        ({"gravity": 9.0}, ["gravity", "torque_scale"]),
    ],
)
def test_bad_truth_tables_are_config_errors(truth, words):
    with pytest.raises(ConfigError) as err:
        Scenario.from_dict(table(**truth), source="case.toml")
    for word in words:
        assert word in str(err.value)


def test_a_true_joint_range_within_the_controllers_tolerance_runs():
    """53 deg of toe stop against the model's 50 (0.05 rad further): the simulated toe may
    go there, within what the controller accepts of a measured pose."""
    result = run(Scenario.from_dict(table(params={"leg.toe_stop": 0.925})))
    assert result.robot.params.leg.toe_stop == 0.925  # the simulated robot's
    assert result.log.t[-1] == pytest.approx(0.1, abs=1e-9)  # to its end, no StateError


def test_a_robot_without_parameters_refuses_true_ones():
    with pytest.raises(ConfigError, match="declares no parameters"):
        Scenario.from_dict(
            {
                "name": "s",
                "robot": "solo12",
                "behaviour": "balance",
                "truth": {"params": {"body.mass": 1.0}},
            }
        )
