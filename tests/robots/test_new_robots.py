"""Your own robot, first try: robots the project never tuned for, run through the one pipeline.

The shipped ``hqp_legged`` definition runs unchanged (its frames are symbolic: ``@base``) on
example-robot-data's bolt, anymal and go1 from a standing start: one second of balance, no
fall, no limit crossed. The starting-pose helper is what makes bolt stand (its reference pose
has the CoM 19 mm off the line of its two point feet), and an unbalanced start is refused with
the CoM's offset; placeholder limits are refused unless real ones are given; a URDF file with
its feet named in the scenario runs the same way.
"""

from __future__ import annotations

import example_robot_data
import numpy as np
import pinocchio as pin
import pytest
from example_robot_data.robots_loader import BoltLoader

from raven_wbc.exceptions import ConfigError, ModelError, StateError
from raven_wbc.experiments.run import run
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.robots.erd import load_robot
from raven_wbc.robots.legged import legged_robot
from raven_wbc.robots.stance import standing_configuration, support_margin


def standing(robot: str, **extra: object) -> Scenario:
    table = {
        "name": f"{robot}_first_try",
        "robot": robot,
        "behaviour": "balance",
        "controller": "hqp_legged",
        "initial": {"pose": "standing"},
        "sim": {"duration_s": 1.0},
        **extra,
    }
    return Scenario.from_dict(table)


@pytest.mark.parametrize("robot", ["bolt", "anymal", "go1"])
def test_the_shipped_legged_definition_stands_any_robot(robot: str) -> None:
    result = run(standing(robot), verify=True)
    s = result.summary
    assert not s.fell, s.fall_reason
    assert s.duration_s == pytest.approx(1.0)
    assert s.metrics.max_com_deviation_m < 1e-6  # it holds its CoM
    assert s.metrics.takeoff_time_s is None  # no foot left the ground
    assert s.torque_limit_excess_Nm == 0.0 and s.relaxed_ticks == 0 and s.slip_events == 0
    assert s.min_normal_force_N > 0.0
    assert s.controller_diagnostics["max_eom_residual"] < 1e-6  # verified HQP solutions


def test_bolt_reference_pose_cannot_stand_and_the_helper_fixes_it() -> None:
    bolt = load_robot("bolt", visuals=False)
    margin = support_margin(bolt, bolt.q0)
    assert margin == pytest.approx(-0.019, abs=1e-3)  # the CoM is off its feet's line
    with pytest.raises(StateError, match=r"19\.\d mm outside the support polygon"):
        run(standing("bolt", initial={"pose": "reference"}))
    q = standing_configuration(bolt)
    assert support_margin(bolt, q) > -1e-9
    data = bolt.model.createData()
    pin.framesForwardKinematics(bolt.model, data, q)
    for foot in bolt.feet:
        for _, fid in foot.points:
            assert abs(data.oMf[fid].translation[2]) < 1e-9  # feet on the ground


def test_placeholder_limits_are_refused_unless_given() -> None:
    model = example_robot_data.load("bolt").model
    feet = {"FL": ["FL_FOOT"], "FR": ["FR_FOOT"]}
    with pytest.raises(ModelError, match="placeholder") as err:
        legged_robot(model, feet, name="bolt")
    assert "torque_limit" in str(err.value)
    robot = legged_robot(model, feet, name="bolt", torque_limit=2.7, speed_limit=30.0)
    np.testing.assert_array_equal(robot.torque_limit, 2.7)


def test_crossed_joint_limits_are_a_model_error() -> None:
    """A joint whose lower position limit exceeds its upper one (a URDF typo) is refused
    when the robot is made, naming the joint: the HQP's look-ahead rows would otherwise
    bound its acceleration by an inverted window."""
    model = example_robot_data.load("bolt").model.copy()
    feet = {"FL": ["FL_FOOT"], "FR": ["FR_FOOT"]}
    j = model.getJointId("FL_KFE")
    i = model.joints[j].idx_q
    lower, upper = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    lower[i], upper[i] = 1.0, -1.0
    model.lowerPositionLimit, model.upperPositionLimit = lower, upper
    with pytest.raises(ModelError, match=r"joint 'FL_KFE': position limits \[1, -1\]"):
        legged_robot(model, feet, name="bolt", torque_limit=2.7, speed_limit=30.0)


def test_a_urdf_robot_runs_from_its_scenario(tmp_path) -> None:
    """A scenario file naming a URDF and its feet, next to it."""
    urdf = tmp_path / "bolt.urdf"
    urdf.write_text(open(BoltLoader().df_path).read())
    scenario = tmp_path / "my_robot.toml"
    scenario.write_text(
        'name = "my_robot"\nbehaviour = "balance"\n\n[robot]\nname = "urdf"\n'
        'urdf = "bolt.urdf"\nfeet = { FL = ["FL_FOOT"], FR = ["FR_FOOT"] }\n'
        'base_frame = "base_link"\ntorque_limit_nm = 2.7\nspeed_limit_radps = 30.0\n\n'
        '[initial]\npose = "standing"\n\n[sim]\nduration_s = 0.3\n'
    )
    result = run(scenario)
    assert result.robot.name == "bolt" and not result.summary.fell
    assert result.summary.metrics.max_com_deviation_m < 1e-6
    # the same file without the limits: the URDF's are placeholders
    scenario.write_text(scenario.read_text().replace("torque_limit_nm = 2.7\n", ""))
    with pytest.raises(ConfigError, match="placeholder"):
        Scenario.load(scenario)


def test_a_robot_without_torques_collapses_and_the_verdict_says_so() -> None:
    """solo12 with its motors off folds onto its belly: the summary's verdict is a fall."""
    from raven_wbc.core.contact import initial_contact
    from raven_wbc.experiments.summary import base_heights, base_tilts, fall_verdict
    from raven_wbc.sim.simulator import SimSettings, Simulator

    robot = load_robot("solo12", visuals=False)
    contact = initial_contact(robot, robot.q0, "TIP")
    log = Simulator(robot, SimSettings(duration=1.0)).run(robot.q0, np.zeros(robot.nv), contact)
    heights = base_heights(robot, log.q)
    reason = fall_verdict(robot, log, heights, base_tilts(robot, log.q))
    assert reason is not None and ("below the ground" in reason or "standing height" in reason)
    assert heights[-1] < 0.5 * heights[0]
    # and the standing robot's own verdict is no fall
    held = run(standing("solo12"))
    assert held.summary.fell is False and held.summary.fall_reason is None


def test_a_python_model_scenario_is_checked_like_a_file() -> None:
    bolt = load_robot("bolt", visuals=False)
    with pytest.raises(ConfigError, match="dance.*balance"):
        Scenario.of(bolt, "dance")
    with pytest.raises(ConfigError, match="RobotModel"):
        Scenario.of("bolt", "balance")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="initial pose"):
        Scenario.of(bolt, "balance", pose="crouch")
    with pytest.raises(ConfigError, match="speed_mps"):
        Scenario.of(bolt, "jump", options={"speed_mps": -1.0})
    sc = Scenario.of(bolt, "jump", options={"speed_mps": 0.3}, duration_s=0.5)
    assert sc.spec.speed == 0.3 and sc.settings.duration == 0.5 and sc.robot == "bolt"
    for bad, word in (
        ({"options": [1, 2]}, "options"),
        ({"pushes": [{"force_n": [0, 1, 0]}]}, "ExternalPush"),
        ({"friction": "a"}, "friction"),
        ({"friction": -1.0}, "friction"),
        ({"settings": {"dt": 1e-3}}, "SimSettings"),
        ({"controller": 5}, "controller"),
        ({"duration_s": "long"}, "duration_s"),
        ({"duration_s": -1.0}, "duration"),
    ):
        with pytest.raises(ConfigError, match=word):
            Scenario.of(bolt, "balance", **bad)  # type: ignore[arg-type]


def test_a_push_on_the_symbolic_base_frame() -> None:
    sc = Scenario.from_dict(
        {
            "name": "push",
            "robot": "solo12",
            "behaviour": "balance",
            "push": [{"frame": "@base", "force_n": [0.0, 5.0, 0.0], "duration_s": 0.1}],
        }
    )
    assert sc.pushes[0].frame == "base_link"
    with pytest.raises(ConfigError, match="name must be a string"):
        Scenario.from_dict({"name": 5, "robot": "solo12", "behaviour": "balance"})


def test_talos_on_one_flat_sole_recovers_from_a_push_a_line_foot_cannot_stand() -> None:
    """The shipped talos_legs_sole_push: one four-corner sole on the ground, the other foot
    5 cm up, a 30 N lateral push for 0.1 s at the pelvis. The sole carries the moment about
    its heel-toe line; the same start on heel-toe line feet (a foot of two points) topples."""
    result = run("talos_legs_sole_push", verify=True)
    s = result.summary
    assert not s.fell, s.fall_reason
    assert s.metrics.max_com_deviation_m > 1e-3  # the push moved it
    assert s.metrics.final_com_error_m < 1e-4 and s.metrics.final_com_speed_mps < 1e-3
    assert s.relaxed_ticks == 0 and s.torque_limit_excess_Nm == 0.0 and s.slip_events == 0
    assert not [e for e in s.events if e["kind"] in ("liftoff", "touchdown")]  # corners held
    left, right = (result.robot.foot(n) for n in ("left", "right"))
    assert len(left.points) == 4 and len(right.points) == 4
    phases = set(result.log.phases(0)), set(result.log.phases(1))
    assert phases == ({"FLAT"}, {"FLIGHT"})  # one sole flat, the other foot up, all along
    line = Scenario.from_dict(
        {
            "name": "line_feet",
            "robot": "talos_legs",
            "behaviour": "balance",
            "controller": "hqp_talos",
            "initial": {"pose": "standing", "stance": ["left"]},
            "push": [
                {
                    "frame": "base_link",
                    "force_n": [0.0, 30.0, 0.0],
                    "start_s": 0.2,
                    "duration_s": 0.1,
                }
            ],
            "sim": {"duration_s": 1.5},
        }
    )
    assert run(line).summary.fell
