"""The planar and 3D Pinocchio models: sizes, mass, initial pose, kinematics, bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import raven_wbc as rw
from raven_wbc.core.model import wrap_angle
from raven_wbc.robots.raven.model import BODY_FRAMES, LEG_FRAMES, load_raven
from raven_wbc.robots.raven.urdf import raven_urdf

COMMITTED = Path(__file__).resolve().parents[3] / "urdf" / "raven.urdf"
DEG = math.pi / 180.0


def positions(robot, q):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return {f.name: data.oMf[i].translation.copy() for i, f in enumerate(robot.model.frames)}


def u(angle):
    """Unit vector at ``angle`` in the x-z plane (positive turns +x toward +z), as (x, 0, z)."""
    return np.array([math.cos(angle), 0.0, math.sin(angle)])


def hand_leg_points(q, leg):
    """The paper's planar constraint equations, with the cumulative angle convention."""
    x, z, pitch, hip, ankle, toe = q
    phi_upper = pitch + hip
    phi_lower = phi_upper + ankle
    phi_toe = phi_lower + leg.theta3 + toe
    hip_p = np.array([x, 0.0, z])
    ankle_p = hip_p + leg.l1 * u(phi_upper)
    limb_end = ankle_p + leg.l2 * u(phi_lower)
    toe_joint = limb_end + leg.l3 * u(phi_lower + leg.theta3)
    toe_tip = toe_joint + leg.l4 * u(phi_toe)
    claw = limb_end + leg.claw_length * u(phi_lower + leg.claw_angle)
    return {
        "hip": hip_p,
        "ankle": ankle_p,
        "toe": toe_joint,
        "toe_joint_point": toe_joint,
        "toe_tip": toe_tip,
        "back_claw": claw,
    }


def symmetric_configuration(robot3d, rng):
    lo, hi = robot3d.model.lowerPositionLimit[7:10], robot3d.model.upperPositionLimit[7:10]
    return robot3d.configuration(
        *rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi), *rng.uniform(lo, hi)
    )


# ---------------------------------------------------------------------- structure


def test_sizes(planar, robot3d):
    assert (planar.nq, planar.nv) == (6, 6)
    assert (robot3d.nq, robot3d.nv) == (13, 12)
    assert [f.name for f in planar.feet] == ["leg"]
    assert [f.name for f in robot3d.feet] == ["left", "right"]
    assert planar.leg_multiplicity == 2 and robot3d.leg_multiplicity == 1
    assert planar.actuated_names == ["hip", "ankle"]
    assert robot3d.actuated_names == ["left_hip", "left_ankle", "right_hip", "right_ankle"]
    assert "nv=6" in repr(planar) and "0.6000 kg" in repr(robot3d)


def test_total_mass(robot):
    assert robot.total_mass == pytest.approx(0.6, rel=1e-12)
    data = robot.model.createData()
    pin.centerOfMass(robot.model, data, robot.q0)
    assert data.mass[0] == pytest.approx(0.6, rel=1e-12)


def test_planar_leg_carries_both_legs(planar, robot3d):
    for name in ("hip", "ankle", "toe"):
        i3 = robot3d.model.inertias[robot3d.model.getJointId(f"left_{name}")]
        ip = planar.model.inertias[planar.model.getJointId(name)]
        assert ip.mass == pytest.approx(2 * i3.mass, rel=1e-12)
        np.testing.assert_allclose(ip.lever, i3.lever, atol=1e-15)
        np.testing.assert_allclose(ip.inertia, 2 * i3.inertia, atol=1e-15)
    np.testing.assert_allclose(planar.model.effortLimit[3:5], 2 * robot3d.model.effortLimit[6:8])
    lo_p, hi_p = planar.model.lowerPositionLimit, planar.model.upperPositionLimit
    lo_3, hi_3 = robot3d.model.lowerPositionLimit, robot3d.model.upperPositionLimit
    np.testing.assert_allclose(lo_p[3:], lo_3[7:10])
    np.testing.assert_allclose(hi_p[3:], hi_3[7:10])


def test_selection_picks_hips_and_ankles(robot, rng):
    v = rng.normal(size=robot.nv)
    picked = robot.selection @ v
    expected = [v[i] for f in robot.feet for i in (f.hip_v, f.ankle_v)]
    np.testing.assert_array_equal(picked, expected)
    for f in robot.feet:
        assert robot.model.names[robot.model.joints[1].id] != ""
        joint = robot.model.frames[f.toe_joint_frame].parentJoint
        assert robot.model.names[joint].endswith("toe")


def test_every_frame_is_present(planar, robot3d):
    for name in BODY_FRAMES + LEG_FRAMES:
        assert planar.model.existFrame(name), name
    for name in BODY_FRAMES:
        assert robot3d.model.existFrame(name), name
    for side in ("left", "right"):
        for name in LEG_FRAMES:
            assert robot3d.model.existFrame(f"{side}_{name}")
    assert planar.contact_frames == ["toe_joint_point", "toe_tip"]
    assert robot3d.contact_frames == [
        "left_toe_joint_point",
        "left_toe_tip",
        "right_toe_joint_point",
        "right_toe_tip",
    ]


# ---------------------------------------------------------------------- initial pose


def test_initial_pose_angles(robot):
    q0 = robot.q0
    assert robot.q0 is not robot.initial_configuration()
    hip, ankle, toe = q0[3:6] if robot.kind == "planar" else q0[7:10]
    assert hip == pytest.approx(135 * DEG) and ankle == pytest.approx(145 * DEG)
    assert toe == pytest.approx(25 * DEG)
    if robot.kind == "planar":
        assert q0[2] == pytest.approx(10 * DEG)
    else:
        np.testing.assert_allclose(q0[10:13], q0[7:10])
        rot = pin.Quaternion(q0[3:7]).toRotationMatrix()
        np.testing.assert_allclose(rot @ [1, 0, 0], u(10 * DEG), atol=1e-15)  # nose up 10 deg
        np.testing.assert_allclose(rot @ [0, 1, 0], [0, 1, 0], atol=1e-15)


def test_initial_pose_toes_on_the_ground(robot):
    pos = positions(robot, robot.q0)
    for name in robot.contact_frames:
        assert abs(pos[name][2]) < 1e-9, (name, pos[name])


def test_initial_pose_height_by_hand(planar):
    """Hip height at q0 from the paper's cumulative chain (pitch + hip, + ankle, + theta3)."""
    leg = planar.params.leg
    phi_u = (10 + 135) * DEG
    phi_l = phi_u + 145 * DEG
    assert math.degrees(phi_l) == pytest.approx(290.0)  # lower limb 70 deg below the horizontal
    z0 = -(
        leg.l1 * math.sin(phi_u) + leg.l2 * math.sin(phi_l) + leg.l3 * math.sin(phi_l + leg.theta3)
    )
    assert planar.q0[1] == pytest.approx(z0, abs=1e-12)
    assert planar.q0[0] == 0.0


def test_initial_pose_closes_at_360_deg_with_the_toe_flat(planar, robot3d):
    """Table 2: 10 + 135 + 145 + 45 + 25 = 360 deg, the toe flat on the ground."""
    for robot in (planar, robot3d):
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, robot.q0)
        for foot in robot.feet:
            joint_point = data.oMf[foot.toe_joint_frame].translation
            tip = data.oMf[foot.toe_tip_frame].translation
            rot = data.oMf[foot.toe_tip_frame].rotation
            assert abs(math.atan2(rot[2, 0], rot[0, 0])) < 1e-9
            assert joint_point[2] == pytest.approx(0.0, abs=1e-12)
            assert tip[2] == pytest.approx(0.0, abs=1e-12)
    leg = planar.params.leg
    closure = planar.q0[2] + planar.q0[3] + planar.q0[4] + leg.theta3 + planar.q0[5]
    assert math.degrees(closure) == pytest.approx(360.0, abs=1e-12)


def test_crouch_leaves_at_least_15_cm_of_stroke(planar):
    """Hip-to-toe-joint distance: 0.065 m in the crouch, 0.257 m with the leg straight."""
    data = planar.model.createData()

    def hip_to_toe_joint(q):
        pin.framesForwardKinematics(planar.model, data, q)
        hip = data.oMf[planar.frame_id("base")].translation
        return float(np.linalg.norm(data.oMf[planar.feet[0].toe_joint_frame].translation - hip))

    crouch = hip_to_toe_joint(planar.q0)
    q = planar.q0.copy()
    q[4] = planar.model.lowerPositionLimit[4]  # straight leg
    straight = hip_to_toe_joint(q)
    assert crouch == pytest.approx(0.0649, abs=5e-4)
    assert straight - crouch >= 0.15


def test_3d_feet_mirror(robot3d, rng):
    """Right frames are the left ones with y flipped, at q0 and at random symmetric poses."""
    for q in [robot3d.q0] + [symmetric_configuration(robot3d, rng) for _ in range(5)]:
        pos = positions(robot3d, q)
        for name in LEG_FRAMES:
            left, right = pos[f"left_{name}"], pos[f"right_{name}"]
            np.testing.assert_allclose(right, left * [1, -1, 1], atol=1e-14)
        assert pos["left_toe_tip"][1] == pytest.approx(robot3d.params.body.hip_lateral_offset)


# ---------------------------------------------------------------------- kinematics


def test_planar_kinematics_by_hand(planar, random_state):
    leg = planar.params.leg
    for _ in range(10):
        q, _ = random_state(planar)
        pos = positions(planar, q)
        for name, expected in hand_leg_points(q, leg).items():
            np.testing.assert_allclose(pos[name], expected, atol=1e-14, err_msg=name)
        tx, tz = planar.params.aero.wing_point
        c, s = math.cos(q[2]), math.sin(q[2])
        np.testing.assert_allclose(
            pos["wing_force_point"], [q[0] + c * tx - s * tz, 0, q[1] + s * tx + c * tz], atol=1e-14
        )


def test_planar_frames_are_the_3d_left_frames(planar, robot3d, random_state):
    for _ in range(5):
        q, _ = random_state(planar)
        pos_p = positions(planar, q)
        pos_3 = positions(robot3d, robot3d.configuration(*q))
        for name in BODY_FRAMES:
            np.testing.assert_allclose(pos_p[name], pos_3[name], atol=1e-14)
        for name in LEG_FRAMES:
            expected = pos_3[f"left_{name}"] * [1, 0, 1]
            np.testing.assert_allclose(pos_p[name], expected, atol=1e-14, err_msg=name)


def test_3d_configuration_and_velocity_conventions(robot3d, rng):
    """velocity() takes world (xd, zd) and pitch rate; integrating it moves configuration()'s
    arguments by dt times the rates."""
    args = np.array([0.3, 0.25, 0.2, 2.0, 2.4, 0.3])
    rates = rng.normal(size=6)
    q = robot3d.configuration(*args)
    v = robot3d.velocity(q, *rates)
    dt = 1e-7
    q_next = pin.integrate(robot3d.model, q, dt * v)
    expected = robot3d.configuration(*(args + dt * rates))
    np.testing.assert_allclose(pin.difference(robot3d.model, expected, q_next), 0.0, atol=1e-13)
    data = robot3d.model.createData()
    pin.forwardKinematics(robot3d.model, data, q, v)
    pin.updateFramePlacements(robot3d.model, data)
    base = pin.getFrameVelocity(
        robot3d.model, data, robot3d.frame_id("base"), pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    )
    np.testing.assert_allclose(base.linear, [rates[0], 0.0, rates[1]], atol=1e-14)
    np.testing.assert_allclose(base.angular, [0.0, -rates[2], 0.0], atol=1e-14)


def test_to_3d(planar, robot3d, random_state):
    q, v = random_state(planar)
    q3, v3 = planar.to_3d(q, v)
    np.testing.assert_allclose(q3, robot3d.configuration(*q))
    np.testing.assert_allclose(v3, robot3d.velocity(q3, *v))
    assert planar.to_3d(q)[1] is None
    with pytest.raises(rw.ModelError, match="planar"):
        robot3d.to_3d(robot3d.q0)


def test_load_from_urdf_path_equals_generated(planar):
    robot = load_raven("planar", urdf_path=COMMITTED)
    q = planar.q0
    np.testing.assert_allclose(
        pin.crba(robot.model, robot.model.createData(), q),
        pin.crba(planar.model, planar.model.createData(), q),
        atol=1e-15,
    )
    assert robot.urdf_text == raven_urdf()


def test_wrap_angle():
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(0.25) == 0.25
    assert wrap_angle(math.pi) == math.pi
    for angle in np.linspace(-20, 20, 81):
        wrapped = wrap_angle(angle)
        assert -math.pi <= wrapped <= math.pi
        assert math.cos(wrapped) == pytest.approx(math.cos(angle), abs=1e-12)
        assert math.sin(wrapped) == pytest.approx(math.sin(angle), abs=1e-12)


def test_wrap_angle_half_open_range():
    assert wrap_angle(-math.pi) == math.pi


# ---------------------------------------------------------------------- bad input


def test_unknown_model_kind():
    with pytest.raises(rw.UnknownNameError) as info:
        load_raven("2.5d")
    assert isinstance(info.value, rw.RavenError)
    assert "'2.5d'" in str(info.value) and "planar" in str(info.value) and "3d" in str(info.value)


def test_missing_urdf_path(tmp_path):
    path = tmp_path / "nope.urdf"
    with pytest.raises(rw.ModelError, match="not found") as info:
        load_raven("3d", urdf_path=path)
    assert str(path) in str(info.value)


def test_malformed_urdf(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text(raven_urdf()[: len(raven_urdf()) // 2])  # cut in the middle
    with pytest.raises(rw.ModelError, match="cannot build"):
        load_raven("planar", urdf_path=path)
    path.write_text("this is not xml")
    with pytest.raises(rw.ModelError):
        load_raven("3d", urdf_path=path)


def test_urdf_without_ravens_frames(tmp_path):
    path = tmp_path / "arm.urdf"
    path.write_text(
        '<?xml version="1.0"?>\n<robot name="arm">\n'
        '  <link name="base"><inertial><mass value="1"/>'
        '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>\n'
        '  <link name="l1"><inertial><mass value="1"/>'
        '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>\n'
        '  <joint name="left_hip" type="revolute"><parent link="base"/><child link="l1"/>'
        '<axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>\n'
        "</robot>\n"
    )
    with pytest.raises(rw.ModelError, match="not a RAVEN description") as info:
        load_raven("3d", urdf_path=path)
    message = str(info.value)
    assert "left_ankle" in message and "right_toe_tip" in message and "wing_force_point" in message
    assert "left_hip," not in message  # present, so not listed as missing


def test_unknown_frame_lists_valid_names(robot):
    with pytest.raises(rw.FrameNotFoundError) as info:
        robot.frame_id("beak")
    err = info.value
    assert isinstance(err, rw.RavenError) and isinstance(err, KeyError)
    assert "'beak'" in str(err)
    assert robot.contact_frames[0] in str(err) and "thrust_point" in str(err)
    assert "thrust_point" in err.valid
    with pytest.raises(rw.UnknownNameError, match="foot"):
        robot.foot("middle")


def test_state_validation_shape_and_nan(robot):
    q, v = robot.q0, np.zeros(robot.nv)
    np.testing.assert_array_equal(robot.check_configuration(q), q)
    np.testing.assert_array_equal(robot.check_velocity(v), v)
    shape_msg = rf"q: has shape \({robot.nq + 1},\), expected \({robot.nq},\)"
    with pytest.raises(rw.StateError, match=shape_msg):
        robot.check_configuration(np.zeros(robot.nq + 1))
    bad = q.copy()
    bad[-1] = np.nan
    with pytest.raises(rw.StateError, match=rf"contains NaN or inf at indices \[{robot.nq - 1}\]"):
        robot.check_configuration(bad)
    with pytest.raises(rw.StateError, match=r"v0: has shape"):
        robot.check_velocity(np.zeros((robot.nv, 1)), name="v0")
    vinf = v.copy()
    vinf[0] = np.inf
    with pytest.raises(rw.StateError, match="NaN or inf"):
        robot.check_velocity(vinf)
    n = len(robot.actuated_v)
    np.testing.assert_array_equal(robot.check_torque(np.ones(n)), np.ones(n))
    with pytest.raises(rw.StateError, match=rf"tau: has shape \({n + 1},\)"):
        robot.check_torque(np.ones(n + 1))
    with pytest.raises(rw.StateError, match="NaN"):
        robot.check_torque(np.full(n, np.nan))


def test_state_validation_non_numeric(planar):
    with pytest.raises(rw.StateError, match="tau"):
        planar.check_torque(["a", "b"])


def test_state_validation_limits(robot):
    q = robot.q0.copy()
    toe = robot.feet[0].toe_q
    q[toe] = robot.params.leg.toe_stop + 0.1
    with pytest.raises(
        rw.StateError, match=rf"q\[{toe}\] \(joint '\w*toe'\) = .* is outside its joint limits"
    ):
        robot.check_configuration(q)
    robot.check_configuration(q, limits=False)
    q[toe] = robot.params.leg.toe_stop + 1e-8  # within the default tolerance
    robot.check_configuration(q)
    hip = robot.feet[0].hip_q
    q = robot.q0.copy()
    q[hip] = 0.0
    with pytest.raises(rw.StateError, match="1.0472"):  # the hip's lower limit, 60 deg
        robot.check_configuration(q)


def test_non_unit_quaternion(robot3d):
    q = robot3d.q0.copy()
    q[3:7] *= 1.1
    with pytest.raises(rw.StateError, match="quaternion q\\[3:7\\] has norm 1.1"):
        robot3d.check_configuration(q)
    q[3:7] = 0.0
    with pytest.raises(rw.StateError, match="norm 0"):
        robot3d.check_configuration(q)


@pytest.mark.parametrize(
    "kwargs, error, word",
    [
        ({"kind": "planar", "params": {"body.mass": 1.0}}, "ModelError", "must be a RavenParams"),
        ({"kind": "3d", "footprint": "no"}, "ModelError", "True or False"),
        ({"kind": "planar", "torque_scale": [0.5]}, "ModelError", "must map actuated joint"),
        ({"kind": 3}, "UnknownNameError", "valid model kinds: 3d, planar"),
    ],
)
def test_load_raven_refuses_arguments_of_the_wrong_type(kwargs, error, word):
    with pytest.raises(getattr(rw, error), match=word):
        load_raven(**kwargs)


def test_a_urdf_that_is_not_text_is_a_model_error(tmp_path):
    path = tmp_path / "binary.urdf"
    path.write_bytes(b"\xff\xfe\x00\x01")
    with pytest.raises(rw.ModelError, match="not UTF-8 text"):
        load_raven("planar", urdf_path=path)


def test_parameter_values_must_be_a_mapping():
    from raven_wbc.robots.raven.params import RavenParams

    with pytest.raises(rw.ConfigError, match="must map dotted names"):
        RavenParams().with_values([("body.mass", 1.0)])  # type: ignore[arg-type]
