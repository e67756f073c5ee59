"""Generic legged robots (raven_wbc.robots): example-robot-data robots and hand-built models.

Physics checked: masses and sizes, the nominal stance on the ground, limits, the rigid-body
terms (M symmetric positive definite, RNEA = M a + h), static equilibrium within the torque
limits, contact rows and their Jacobians against finite differences. Every bad input must
raise one of the package's own exceptions with a message naming what is wrong.
"""

from __future__ import annotations

import example_robot_data
import numpy as np
import pinocchio as pin
import pytest

from raven_wbc.core.actuators import ActuatorModel
from raven_wbc.core.contact import (
    ContactState,
    FootContact,
    Phase,
    contact_constraints,
    initial_contact,
    max_constraint_rows,
)
from raven_wbc.core.dynamics import compute_terms, static_torques
from raven_wbc.core.feet import Element
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import (
    FrameNotFoundError,
    ModelError,
    RavenError,
    UnknownNameError,
)
from raven_wbc.robots.erd import ROBOTS, load_robot, robot_assumptions
from raven_wbc.robots.legged import ContactPoint, legged_robot

G = 9.81
NAMES = ("solo12", "talos_legs")
EXPECTED = {
    # name: (mass kg, nq, nv, feet, points per foot, stance phase)
    "solo12": (2.5, 19, 18, ["FL", "FR", "HL", "HR"], 1, "TIP"),
    "talos_legs": (48.7, 19, 18, ["left", "right"], 2, "FLAT"),
}


@pytest.fixture(scope="module")
def robots() -> dict[str, RobotModel]:
    return {name: load_robot(name) for name in NAMES}


@pytest.fixture(params=NAMES)
def named(request: pytest.FixtureRequest, robots: dict[str, RobotModel]) -> RobotModel:
    return robots[request.param]


def stance(robot: RobotModel) -> ContactState:
    return initial_contact(robot, robot.q0, EXPECTED[robot.name][5])


def random_state(robot: RobotModel, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Random base pose, joint angles uniform inside their limits (capped at +-pi), random v."""
    model = robot.model
    q = np.zeros(robot.nq)
    q[:3] = rng.uniform(-1.0, 1.0, 3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    lo = np.maximum(model.lowerPositionLimit[7:], -np.pi)
    hi = np.minimum(model.upperPositionLimit[7:], np.pi)
    q[7:] = rng.uniform(lo, hi)
    return q, rng.normal(scale=2.0, size=robot.nv)


# ---------------------------------------------------------------------- toy model
def toy_biped() -> pin.Model:
    """A 4.6 kg free-flyer biped: box trunk, two legs of hip and knee pitch joints."""
    m = pin.Model()
    m.name = "toy"
    root = m.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")
    m.addJointFrame(root)
    m.appendBodyToJoint(root, pin.Inertia.FromBox(3.0, 0.3, 0.2, 0.1), pin.SE3.Identity())
    for side, y in (("left", 0.1), ("right", -0.1)):
        hip = m.addJoint(
            root,
            pin.JointModelRY(),
            pin.SE3(np.eye(3), np.array([0.0, y, 0.0])),
            f"{side}_hip",
            np.array([5.0]),
            np.array([10.0]),
            np.array([-1.5]),
            np.array([1.5]),
        )
        m.addJointFrame(hip)
        m.appendBodyToJoint(
            hip,
            pin.Inertia.FromCylinder(0.5, 0.02, 0.2),
            pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.1])),
        )
        knee = m.addJoint(
            hip,
            pin.JointModelRY(),
            pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.2])),
            f"{side}_knee",
            np.array([7.0]),
            np.array([12.0]),
            np.array([-2.5]),
            np.array([0.0]),
        )
        m.addJointFrame(knee)
        m.appendBodyToJoint(
            knee,
            pin.Inertia.FromCylinder(0.3, 0.02, 0.2),
            pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.1])),
        )
        m.addFrame(
            pin.Frame(
                f"{side}_foot",
                knee,
                pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.2])),
                pin.FrameType.OP_FRAME,
            )
        )
    return m


TOY_FEET = {
    "left": ["left_foot"],
    "right": [
        ContactPoint("right_knee", (-0.05, 0.0, -0.2)),
        ContactPoint("right_knee", (0.05, 0.0, -0.2)),
    ],
}


def frame_position(robot: RobotModel, q: np.ndarray, fid: int) -> np.ndarray:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[fid].translation.copy()


def test_legged_robot_on_a_hand_built_biped() -> None:
    robot = legged_robot(toy_biped(), TOY_FEET, name="toy")
    assert robot.name == "toy" and robot.kind == "3d" and robot.free_flyer
    assert (robot.nq, robot.nv) == (11, 10)
    assert robot.total_mass == pytest.approx(3.0 + 2 * (0.5 + 0.3), abs=1e-12)
    assert robot.actuated_names == ["left_hip", "left_knee", "right_hip", "right_knee"]
    np.testing.assert_array_equal(robot.actuated_v, [6, 7, 8, 9])
    np.testing.assert_array_equal(robot.actuated_q, [7, 8, 9, 10])
    # limits default to the model's own effort / velocity limits
    np.testing.assert_array_equal(robot.torque_limit, [5.0, 7.0, 5.0, 7.0])
    np.testing.assert_array_equal(robot.speed_limit, [10.0, 12.0, 10.0, 12.0])
    assert not robot.speed_droop
    assert [f.name for f in robot.feet] == ["left", "right"]
    left, right = robot.feet
    assert [e for e, _ in left.points] == [Element.TIP]
    assert [e for e, _ in right.points] == [Element.JOINT_POINT, Element.TIP]
    assert robot.contact_frames == ["left_foot", "right_point0", "right_point1"]
    # the offset frames sit on the knee joint, 5 cm behind / ahead of the knee frame's origin
    knee = robot.model.getJointId("right_knee")
    for k, dx in enumerate((-0.05, 0.05)):
        frame = robot.model.frames[right.points[k][1]]
        assert frame.parentJoint == knee
        np.testing.assert_allclose(frame.placement.translation, [dx, 0.0, -0.2], atol=1e-15)
    # neutral pose, legs straight: every point 0.4 m below the base, shifted onto z = 0
    np.testing.assert_allclose(robot.q0[:3], [0.0, 0.0, 0.4], atol=1e-12)
    for foot in robot.feet:
        for _, fid in foot.points:
            assert frame_position(robot, robot.q0, fid)[2] == pytest.approx(0.0, abs=1e-12)
    heel = frame_position(robot, robot.q0, right.points[0][1])
    toe = frame_position(robot, robot.q0, right.points[1][1])
    np.testing.assert_allclose(toe - heel, [0.1, 0.0, 0.0], atol=1e-12)
    robot.check_configuration(robot.q0)


def test_legged_robot_puts_the_lowest_point_on_the_ground() -> None:
    """With the left knee bent, the right foot is the lowest point: it lands on z = 0."""
    model = toy_biped()
    q = pin.neutral(model)
    q[8] = -1.0  # left knee bent: the left foot rises
    robot = legged_robot(model, TOY_FEET, name="toy", q0=q)
    np.testing.assert_array_equal(robot.q0[3:], q[3:])
    assert robot.q0[2] == pytest.approx(0.4, abs=1e-12)
    left = frame_position(robot, robot.q0, robot.feet[0].points[0][1])
    expected = 0.2 * (1.0 - np.cos(1.0))  # the shank swings up through 1 rad
    assert left[2] == pytest.approx(expected, abs=1e-12)
    for _, fid in robot.feet[1].points:
        assert frame_position(robot, robot.q0, fid)[2] == pytest.approx(0.0, abs=1e-12)


def test_legged_robot_options() -> None:
    robot = legged_robot(
        toy_biped(),
        TOY_FEET,
        name="toy",
        actuated=["left_knee", "right_knee"],
        friction_coefficient=0.5,
        torque_limit=3.0,
        speed_limit=np.array([4.0, 6.0]),
        torque_scale={"right_knee": 0.5},
    )
    assert robot.actuated_names == ["left_knee", "right_knee"]
    assert robot.friction_coefficient == 0.5
    np.testing.assert_array_equal(robot.torque_limit, [3.0, 3.0])
    np.testing.assert_array_equal(robot.speed_limit, [4.0, 6.0])
    np.testing.assert_array_equal(robot.torque_scale, [1.0, 0.5])
    lo, hi = ActuatorModel(robot).bounds(np.zeros(robot.nv))
    np.testing.assert_array_equal(hi, [3.0, 1.5])
    np.testing.assert_array_equal(lo, [-3.0, -1.5])


# ---------------------------------------------------------------------- ERD robots
def test_load_robot_sizes_masses_and_feet(named: RobotModel) -> None:
    mass, nq, nv, feet, points, _ = EXPECTED[named.name]
    assert named.total_mass == pytest.approx(mass, abs=0.01)
    assert named.total_mass == pytest.approx(pin.computeTotalMass(named.model), rel=1e-12)
    assert (named.nq, named.nv) == (nq, nv)
    assert named.free_flyer and named.kind == "3d"
    assert len(named.actuated_v) == 12
    assert [f.name for f in named.feet] == feet
    assert all(len(f.points) == points for f in named.feet)
    assert named.base_frame == "base_link"
    assert named.visual_model is not None and named.visual_model.ngeoms > 0
    assert named.friction_coefficient == 0.8


def test_load_robot_without_visuals_and_with_overrides() -> None:
    robot = load_robot("solo12", visuals=False, friction_coefficient=0.5)
    assert robot.visual_model is None
    assert robot.friction_coefficient == 0.5


def test_q0_puts_every_contact_point_on_the_ground(named: RobotModel) -> None:
    data = named.model.createData()
    pin.framesForwardKinematics(named.model, data, named.q0)
    for foot in named.feet:
        for _, fid in foot.points:
            assert data.oMf[fid].translation[2] == pytest.approx(0.0, abs=1e-9)
    named.check_configuration(named.q0)
    assert np.linalg.norm(named.q0[3:7]) == pytest.approx(1.0, abs=1e-12)
    # the base stands above its feet
    assert data.oMf[named.frame_id("base_link")].translation[2] > 0.1


def test_talos_soles_are_heel_toe_lines(robots: dict[str, RobotModel]) -> None:
    talos = robots["talos_legs"]
    data = talos.model.createData()
    pin.framesForwardKinematics(talos.model, data, talos.q0)
    for foot in talos.feet:
        assert [e for e, _ in foot.points] == [Element.JOINT_POINT, Element.TIP]
        heel = data.oMf[foot.frame(Element.JOINT_POINT)]
        toe = data.oMf[foot.frame(Element.TIP)]
        sole = data.oMf[talos.frame_id(f"{foot.name}_sole_link")]
        np.testing.assert_allclose(toe.translation - heel.translation, [0.21, 0.0, 0.0], atol=1e-6)
        np.testing.assert_allclose(
            0.5 * (toe.translation + heel.translation), sole.translation, atol=1e-12
        )


def test_solo12_limits_are_the_assumed_values(robots: dict[str, RobotModel]) -> None:
    solo = robots["solo12"]
    np.testing.assert_array_equal(solo.torque_limit, np.full(12, 2.7))
    np.testing.assert_array_equal(solo.speed_limit, np.full(12, 30.0))
    # not ERD's 1000 placeholders
    assert np.all(solo.model.effortLimit[solo.actuated_v] > 100.0)


def test_talos_limits_are_example_robot_data_s(robots: dict[str, RobotModel]) -> None:
    talos = robots["talos_legs"]
    erd = example_robot_data.load("talos_legs").model
    idx = [erd.idx_vs[erd.getJointId(name)] for name in talos.actuated_names]
    np.testing.assert_array_equal(talos.torque_limit, erd.effortLimit[idx])
    np.testing.assert_array_equal(talos.speed_limit, erd.velocityLimit[idx])
    assert talos.torque_limit.min() >= 100.0  # PAL's motors: 100 to 300 N m


def test_robot_assumptions_list_the_solo12_values() -> None:
    rows = {name: (value, unit, note) for name, value, unit, note in robot_assumptions()}
    assert rows["solo12.torque_limit"][:2] == (2.7, "N m")
    assert rows["solo12.speed_limit"][:2] == (30.0, "rad/s")
    assert "placeholder" in rows["solo12.torque_limit"][2]
    assert "solo12.friction_coefficient" in rows
    assert "talos_legs.torque_limit" not in rows  # talos keeps ERD's limits
    assert all(note for _, _, note in rows.values())
    assert rows["bolt.torque_limit"][:2] == (2.7, "N m")  # ERD's are placeholders there too
    assert "anymal.torque_limit" not in rows and "go1.torque_limit" not in rows  # real ones
    assert set(ROBOTS) == {"anymal", "bolt", "go1", "solo12", "talos_legs", "talos_legs_sole"}


# ---------------------------------------------------------------------- dynamics
def test_mass_matrix_and_rnea(named: RobotModel) -> None:
    rng = np.random.default_rng(7)
    data = named.model.createData()
    for _ in range(5):
        q, v = random_state(named, rng)
        a = rng.normal(size=named.nv)
        mass, bias = compute_terms(named, data, q, v)
        np.testing.assert_allclose(mass, mass.T, atol=0.0)
        assert np.linalg.eigvalsh(mass).min() > 0.0
        check = named.model.createData()
        tau = pin.rnea(named.model, check, q, v, a)
        scale = 1.0 + np.abs(tau).max()
        assert np.abs(mass @ a + bias - tau).max() < 1e-10 * scale
        np.testing.assert_allclose(bias, pin.rnea(named.model, check, q, v, 0 * v), atol=1e-10)
        # total mass from the base's translational block
        assert mass[0, 0] == pytest.approx(named.total_mass, rel=1e-12)


def test_static_stance_within_limits(named: RobotModel) -> None:
    data = named.model.createData()
    tau, forces, residual = static_torques(named, data, named.q0, stance(named))
    assert residual < 1e-9
    assert np.all(np.abs(tau) <= named.torque_limit)
    cons = contact_constraints(named, data, named.q0, np.zeros(named.nv), stance(named))
    normals = forces[cons.normal_rows]
    assert np.all(normals > 0.0)
    assert normals.sum() == pytest.approx(named.total_mass * G, rel=1e-9)
    # horizontal forces balance
    for axis in ("x", "y"):
        rows = [k for k, kind in enumerate(cons.kinds) if kind.axis == axis]
        assert abs(forces[rows].sum()) < 1e-9 * named.total_mass * G


def test_solo12_stance_forces_share_the_weight(robots: dict[str, RobotModel]) -> None:
    solo = robots["solo12"]
    data = solo.model.createData()
    _, forces, _ = static_torques(solo, data, solo.q0, stance(solo))
    np.testing.assert_allclose(forces[2::3], solo.total_mass * G / 4, rtol=1e-3)


def test_contact_rows_per_foot(named: RobotModel) -> None:
    data = named.model.createData()
    v = np.zeros(named.nv)
    compute_terms(named, data, named.q0, v)
    cons = contact_constraints(named, data, named.q0, v, stance(named))
    per_foot = 3 if named.name == "solo12" else 5
    assert cons.size == per_foot * len(named.feet) == max_constraint_rows(named)
    for i in range(len(named.feet)):
        axes = [(k.element, k.axis) for k in cons.kinds if k.foot == i]
        if named.name == "solo12":
            assert axes == [(Element.TIP, "x"), (Element.TIP, "y"), (Element.TIP, "z")]
        else:
            assert axes == [
                (Element.JOINT_POINT, "x"),
                (Element.JOINT_POINT, "y"),
                (Element.JOINT_POINT, "z"),
                (Element.TIP, "y"),
                (Element.TIP, "z"),
            ]
    assert np.linalg.matrix_rank(cons.jacobian) > 0
    # one point of a line foot: three rows
    if named.name == "talos_legs":
        one = initial_contact(named, named.q0, "TIP")
        assert contact_constraints(named, data, named.q0, v, one).size == 3 * len(named.feet)


def test_contact_jacobian_and_drift_match_finite_differences(
    robots: dict[str, RobotModel],
) -> None:
    talos = robots["talos_legs"]
    model = talos.model
    rng = np.random.default_rng(11)
    q = pin.integrate(model, talos.q0, 0.05 * rng.normal(size=talos.nv))
    v = rng.normal(size=talos.nv)
    data = model.createData()
    state = initial_contact(talos, talos.q0, "FLAT")
    compute_terms(talos, data, q, v)
    cons = contact_constraints(talos, data, q, v, state)
    fids = {(i, e): fid for i, f in enumerate(talos.feet) for e, fid in f.points}
    axis = {"x": 0, "y": 1, "z": 2}

    def rows_at(qq: np.ndarray) -> np.ndarray:
        d = model.createData()
        pin.framesForwardKinematics(model, d, qq)
        return np.array(
            [d.oMf[fids[(k.foot, k.element)]].translation[axis[k.axis]] for k in cons.kinds]
        )

    eps = 1e-6
    fd = np.zeros_like(cons.jacobian)
    for j in range(talos.nv):
        dq = np.zeros(talos.nv)
        dq[j] = eps
        fd[:, j] = (
            rows_at(pin.integrate(model, q, dq)) - rows_at(pin.integrate(model, q, -dq))
        ) / (2 * eps)
    np.testing.assert_allclose(cons.jacobian, fd, atol=1e-7)
    np.testing.assert_allclose(cons.velocity, fd @ v, atol=1e-6)

    def jv_at(qq: np.ndarray) -> np.ndarray:
        d = model.createData()
        compute_terms(talos, d, qq, v)
        return contact_constraints(talos, d, qq, v, state).jacobian @ v

    h = 1e-6
    drift = (jv_at(pin.integrate(model, q, h * v)) - jv_at(pin.integrate(model, q, -h * v))) / (
        2 * h
    )
    np.testing.assert_allclose(cons.drift, drift, atol=1e-5 * (1 + np.abs(drift).max()))


# ---------------------------------------------------------------------- actuators
def test_generic_actuator_box_envelope_and_mechanical_power(named: RobotModel) -> None:
    act = ActuatorModel(named)
    assert not act.speed_droop
    rng = np.random.default_rng(3)
    zero = act.bounds(np.zeros(named.nv))
    np.testing.assert_array_equal(zero.upper, named.torque_limit)
    np.testing.assert_array_equal(zero.lower, -named.torque_limit)
    for _ in range(5):
        v = rng.normal(scale=3.0 * named.speed_limit.max(), size=named.nv)  # beyond the limit
        lo, hi = act.bounds(v)
        np.testing.assert_array_equal(lo, zero.lower)
        np.testing.assert_array_equal(hi, zero.upper)
        tau = rng.uniform(-2.0, 2.0, 12) * named.torque_limit
        sat = act.saturate(tau, v)
        np.testing.assert_array_equal(sat, np.clip(tau, -named.torque_limit, named.torque_limit))
        np.testing.assert_allclose(act.excess(tau, v), np.abs(tau - sat), atol=0.0)
        power = act.electrical_power(tau, v)
        omega = v[named.actuated_v]
        assert power >= 0.0
        assert power == pytest.approx(np.maximum(tau * omega, 0.0).sum(), rel=1e-12)
        assert act.electrical_power(-tau, v) >= 0.0  # braking returns nothing, never < 0
    taus = rng.normal(size=(4, 12))
    vs = rng.normal(size=(4, named.nv))
    series = act.electrical_power_series(taus, vs)
    np.testing.assert_allclose(
        series, [act.electrical_power(t, v) for t, v in zip(taus, vs, strict=True)]
    )
    assert np.all(series >= 0.0)


def test_torque_scale_weakens_one_actuator() -> None:
    solo = load_robot("solo12", torque_scale={"FL_KFE": 0.5}, visuals=False)
    hi = ActuatorModel(solo).bounds(np.zeros(solo.nv)).upper
    k = solo.actuated_names.index("FL_KFE")
    assert hi[k] == pytest.approx(1.35)
    assert np.all(np.delete(hi, k) == 2.7)


# ---------------------------------------------------------------------- errors
def test_unknown_robot_name_lists_the_valid_ones() -> None:
    with pytest.raises(UnknownNameError) as err:
        load_robot("atlas")
    assert isinstance(err.value, RavenError)
    assert err.value.valid == ["anymal", "bolt", "go1", "solo12", "talos_legs", "talos_legs_sole"]
    message = str(err.value)
    assert "atlas" in message and "solo12" in message and "talos_legs" in message


@pytest.mark.parametrize(
    ("count", "why"), [(0, "foot 'left' has no contact point"), (3, "its contact points coincide")]
)
def test_foot_needs_a_point_and_distinct_sole_points(count: int, why: str) -> None:
    """A foot has at least one point; three or more (a sole, tests/test_contact_sole.py) must
    be distinct points of one body."""
    with pytest.raises(ModelError, match=why):
        legged_robot(
            toy_biped(), {"left": ["left_foot"] * count, "right": ["right_foot"]}, name="toy"
        )


def test_unknown_contact_frame() -> None:
    with pytest.raises(FrameNotFoundError) as err:
        legged_robot(toy_biped(), {"left": ["left_toe"], "right": ["right_foot"]}, name="toy")
    assert "left_toe" in str(err.value) and "left_foot" in err.value.valid
    with pytest.raises(FrameNotFoundError):
        legged_robot(toy_biped(), {"left": [ContactPoint("nope", (0.0, 0.0, -0.1))]}, name="toy")


def test_fixed_base_model_is_rejected() -> None:
    model = pin.Model()
    jid = model.addJoint(0, pin.JointModelRY(), pin.SE3.Identity(), "hip")
    model.appendBodyToJoint(jid, pin.Inertia.FromSphere(1.0, 0.1), pin.SE3.Identity())
    model.addFrame(pin.Frame("foot", jid, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    with pytest.raises(ModelError, match="free flyer"):
        legged_robot(model, {"foot": ["foot"]}, name="arm")
    with pytest.raises(ModelError, match="free flyer"):
        legged_robot(pin.Model(), {"foot": ["universe"]}, name="empty")


def test_unknown_torque_scale_joint() -> None:
    with pytest.raises(UnknownNameError) as err:
        load_robot("solo12", torque_scale={"FL_ANKLE": 0.5}, visuals=False)
    assert "FL_ANKLE" in str(err.value) and "FL_KFE" in str(err.value)
    with pytest.raises(ModelError, match=r"\(0, 1\]"):
        load_robot("solo12", torque_scale={"FL_KFE": 1.5}, visuals=False)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"torque_limit": -1.0}, "torque_limit"),
        ({"speed_limit": np.nan}, "speed_limit"),
        ({"friction_coefficient": -0.1}, "friction"),
        ({"actuated": ["left_ankle"]}, "left_ankle"),
    ],
)
def test_bad_limits_and_joints(kwargs: dict, match: str) -> None:
    with pytest.raises(ModelError, match=match):
        legged_robot(
            toy_biped(), {"left": ["left_foot"], "right": ["right_foot"]}, name="toy", **kwargs
        )


def test_unknown_base_frame() -> None:
    with pytest.raises(FrameNotFoundError, match="pelvis"):
        legged_robot(toy_biped(), {"left": ["left_foot"]}, name="toy", base_frame="pelvis")


def test_wrong_size_q0_raises_model_error() -> None:
    with pytest.raises(RavenError):
        legged_robot(toy_biped(), {"left": ["left_foot"]}, name="toy", q0=np.zeros(3))


def test_nan_q0_raises_model_error() -> None:
    q = pin.neutral(toy_biped())
    q[8] = np.nan
    with pytest.raises(RavenError):
        legged_robot(toy_biped(), {"left": ["left_foot"]}, name="toy", q0=q)


def test_wrong_length_torque_limit_raises_model_error() -> None:
    with pytest.raises(ModelError):
        legged_robot(toy_biped(), {"left": ["left_foot"]}, name="toy", torque_limit=np.ones(3))


def test_no_feet_raises_model_error() -> None:
    with pytest.raises(ModelError):
        legged_robot(toy_biped(), {}, name="toy")


def test_initial_contact_with_a_phase_the_foot_cannot_have(
    robots: dict[str, RobotModel],
) -> None:
    solo, talos = robots["solo12"], robots["talos_legs"]
    with pytest.raises(UnknownNameError) as err:
        initial_contact(solo, solo.q0, "FLAT")
    message = str(err.value)
    assert "FLAT" in message and "TIP" in message and "FLIGHT" in message
    assert "joint_point" in message
    assert set(err.value.valid) == {"TIP", "FLIGHT"}
    with pytest.raises(UnknownNameError, match="stop"):
        initial_contact(talos, talos.q0, "PIVOT")  # a sole has no joint stop
    with pytest.raises(UnknownNameError, match="valid phases"):
        initial_contact(talos, talos.q0, "STANDING")
    # the phases they can have
    assert initial_contact(solo, solo.q0, "TIP").phases == (Phase.TIP,) * 4
    heel = initial_contact(talos, talos.q0, "HEEL")
    assert heel.phases == (Phase.HEEL, Phase.HEEL) and heel.in_contact
    flight = ContactState(tuple(FootContact() for _ in solo.feet))
    assert not flight.in_contact


def test_continuous_joints_and_bad_arguments_are_model_errors():
    """A continuous joint (nq 2, nv 1) cannot be an actuated angle; friction must be a number;
    a foot's points must be a list."""
    m = pin.Model()
    ff = m.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")
    m.appendBodyToJoint(ff, pin.Inertia.FromBox(5.0, 0.3, 0.2, 0.1), pin.SE3.Identity())
    m.addJointFrame(ff)
    j = m.addJoint(ff, pin.JointModelRY(), pin.SE3(np.eye(3), np.array([0, 0, -0.2])), "hip")
    m.appendBodyToJoint(j, pin.Inertia.FromSphere(0.5, 0.05), pin.SE3.Identity())
    m.addFrame(
        pin.Frame("foot", j, 0, pin.SE3(np.eye(3), np.array([0, 0, -0.1])), pin.FrameType.OP_FRAME)
    )
    wheel = pin.Model(m)
    k = wheel.addJoint(j, pin.JointModelRUBY(), pin.SE3.Identity(), "wheel")
    wheel.appendBodyToJoint(k, pin.Inertia.FromSphere(0.1, 0.02), pin.SE3.Identity())
    with pytest.raises(ModelError, match="one coordinate"):
        legged_robot(wheel, {"f": ["foot"]}, name="w", torque_limit=1.0, speed_limit=1.0)
    for mu in ("0.8", None, True):
        with pytest.raises(ModelError, match="friction"):
            legged_robot(m, {"f": ["foot"]}, name="w", friction_coefficient=mu,
                         torque_limit=1.0, speed_limit=1.0)  # fmt: skip
    with pytest.raises(ModelError, match="must list its points"):
        legged_robot(m, {"f": "foot"}, name="w", torque_limit=1.0, speed_limit=1.0)
