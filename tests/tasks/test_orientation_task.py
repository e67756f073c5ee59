"""OrientationTask: roll/pitch/yaw (Z-Y-X) angles of a frame, its Jacobian and drift.

Every quantity is recomputed independently of the task:

* the value against the frame rotation rebuilt as Rz(yaw) Ry(pitch) Rx(roll) with numpy;
* the Jacobian by central differences of the angles along ``pin.integrate(q, h e_i)``, on a
  separate ``pin.Data``;
* the drift ``Jdot v`` as the time derivative of the rate J(q(t)) v along the constant
  velocity path q(t) = integrate(q, t v) (qddot = 0), and as the second derivative of the
  angles along that path.

States are drawn on the 3D RAVEN model with a base orientation of moderate roll, pitch and yaw
(and rejected if the frame under test comes near the gimbal lock at pitch = +-90 deg).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from raven_wbc.controllers.definition import ControllerDefinition, build_controller, build_task
from raven_wbc.core.dynamics import compute_terms
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import ConfigError, FrameNotFoundError, RavenError
from raven_wbc.tasks import OrientationTask, TaskReference

SEED = 4_242
N_STATES = 5
FRAMES = ("base", "left_toe_segment", "right_upper_limb")
ANGLE_SETS = (("roll", "pitch", "yaw"), ("roll", "yaw"), ("yaw", "roll"), ("pitch",))
MAX_PITCH = 1.2  # rad: keep E(rpy) well conditioned (gimbal lock at pi/2)


def fresh_terms(robot: RobotModel, q: np.ndarray, v: np.ndarray) -> pin.Data:
    data = robot.model.createData()
    compute_terms(robot, data, q, v)
    return data


def frame_rpy(robot: RobotModel, q: np.ndarray, frame: str) -> np.ndarray:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return pin.rpy.matrixToRpy(data.oMf[robot.frame_id(frame)].rotation)


def moderate_state(
    robot: RobotModel, rng: np.random.Generator, frames: tuple[str, ...] = FRAMES
) -> tuple[np.ndarray, np.ndarray]:
    """Base rpy in +-0.8 rad, joints inside their limits; every frame |pitch| < MAX_PITCH."""
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    for _ in range(1000):
        q = np.zeros(robot.nq)
        q[:3] = rng.uniform(-0.5, 0.5, 3)
        rot = pin.rpy.rpyToMatrix(*rng.uniform(-0.8, 0.8, 3))
        q[3:7] = pin.Quaternion(rot).coeffs()
        q[7:] = rng.uniform(lo[7:], hi[7:])
        if all(abs(frame_rpy(robot, q, f)[1]) < MAX_PITCH for f in frames):
            return q, rng.normal(scale=1.5, size=robot.nv)
    raise AssertionError("no state with moderate angles found")


def value_at(task: OrientationTask, robot: RobotModel, q: np.ndarray) -> np.ndarray:
    return task.compute_value(robot, fresh_terms(robot, q, np.zeros(robot.nv)), q)


def path(robot: RobotModel, q: np.ndarray, v: np.ndarray, t: float) -> np.ndarray:
    return pin.integrate(robot.model, q, t * v)


def zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rz(yaw) Ry(pitch) Rx(roll), written out."""
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def all_tasks() -> list[OrientationTask]:
    return [
        OrientationTask(f"{frame}_{'_'.join(angles)}", frame, angles)
        for frame in FRAMES
        for angles in ANGLE_SETS
    ]


# ----------------------------------------------------------------------------- value
def test_value_is_matrix_to_rpy_of_the_frame(robot3d: RobotModel):
    rng = np.random.default_rng(SEED)
    for _ in range(N_STATES):
        q, v = moderate_state(robot3d, rng)
        data = fresh_terms(robot3d, q, v)
        for frame in FRAMES:
            rot = data.oMf[robot3d.frame_id(frame)].rotation
            full = OrientationTask("rpy", frame, ("roll", "pitch", "yaw"))
            rpy = full.compute_value(robot3d, data, q)
            np.testing.assert_allclose(rpy, pin.rpy.matrixToRpy(rot), atol=1e-14)
            # independent of Pinocchio's rpy module: the angles rebuild the rotation
            np.testing.assert_allclose(zyx(*rpy), rot, atol=1e-12)
            for angles in ANGLE_SETS:
                task = OrientationTask("sub", frame, angles)
                idx = [("roll", "pitch", "yaw").index(a) for a in angles]
                assert task.dim == len(angles)
                np.testing.assert_array_equal(task.compute_value(robot3d, data, q), rpy[idx])


def test_single_angle_given_as_a_string(robot3d: RobotModel):
    task = OrientationTask("yaw", "base", "yaw")
    assert task.dim == 1
    q = robot3d.q0.copy()
    rot = pin.rpy.rpyToMatrix(0.1, -0.2, 0.3) @ pin.Quaternion(q[3:7]).toRotationMatrix()
    q[3:7] = pin.Quaternion(rot).coeffs()
    value = task.compute_value(robot3d, fresh_terms(robot3d, q, np.zeros(robot3d.nv)), q)
    assert value.shape == (1,)
    assert value[0] == pytest.approx(pin.rpy.matrixToRpy(rot)[2], abs=1e-14)


def test_pure_yaw_and_roll_of_the_level_base_read_back(robot3d: RobotModel):
    """Sign conventions: a base rotated by Rz(0.3) Rx(0.2) only reads roll 0.2, yaw 0.3."""
    q = robot3d.q0.copy()
    q[3:7] = pin.Quaternion(zyx(0.2, 0.0, 0.3)).coeffs()
    task = OrientationTask("ry", "base", ("roll", "pitch", "yaw"))
    value = task.compute_value(robot3d, fresh_terms(robot3d, q, np.zeros(robot3d.nv)), q)
    np.testing.assert_allclose(value, [0.2, 0.0, 0.3], atol=1e-12)


# ----------------------------------------------------------------------------- Jacobian
def test_jacobian_matches_finite_differences_along_integrate(robot3d: RobotModel):
    rng = np.random.default_rng(SEED + 1)
    h = 1e-6
    tasks = all_tasks()
    worst = 0.0
    for _ in range(N_STATES):
        q, v = moderate_state(robot3d, rng)
        data = fresh_terms(robot3d, q, v)
        plus, minus = [], []
        for i in range(robot3d.nv):
            e = np.zeros(robot3d.nv)
            e[i] = h
            plus.append(pin.integrate(robot3d.model, q, e))
            minus.append(pin.integrate(robot3d.model, q, -e))
        for task in tasks:
            jac = task.compute_jacobian(robot3d, data, q)
            assert jac.shape == (task.dim, robot3d.nv)
            fd = np.column_stack(
                [
                    (value_at(task, robot3d, qp) - value_at(task, robot3d, qm)) / (2 * h)
                    for qp, qm in zip(plus, minus, strict=True)
                ]
            )
            err = float(np.abs(jac - fd).max())
            worst = max(worst, float(np.abs(fd).max()))
            assert err < 1e-6 * (1.0 + np.abs(fd).max()), (task.name, err)
    assert worst > 0.1  # non-trivial Jacobians were compared


def test_base_angles_do_not_depend_on_the_joints(robot3d: RobotModel):
    rng = np.random.default_rng(SEED + 2)
    q, v = moderate_state(robot3d, rng)
    task = OrientationTask("rpy", "base", ("roll", "pitch", "yaw"))
    jac = task.compute_jacobian(robot3d, fresh_terms(robot3d, q, v), q)
    np.testing.assert_array_equal(jac[:, 6:], 0.0)
    np.testing.assert_array_equal(jac[:, :3], 0.0)  # nor on the base translation


# ----------------------------------------------------------------------------- drift
def test_drift_matches_derivative_of_the_rate_along_the_motion(robot3d: RobotModel):
    """Jdot v = d/dt [J(q(t)) v] along q(t) = integrate(q, t v), to 1e-5 relative."""
    rng = np.random.default_rng(SEED + 3)
    h1, h2 = 1e-6, 1e-4
    tasks = all_tasks()
    largest = 0.0
    for _ in range(N_STATES):
        q, v = moderate_state(robot3d, rng)
        data = fresh_terms(robot3d, q, v)
        qp, qm = path(robot3d, q, v, h1), path(robot3d, q, v, -h1)
        data_p, data_m = fresh_terms(robot3d, qp, v), fresh_terms(robot3d, qm, v)
        for task in tasks:
            drift = task.compute_drift(robot3d, data, q, v)
            assert drift.shape == (task.dim,)
            rate_p = task.compute_jacobian(robot3d, data_p, qp) @ v
            rate_m = task.compute_jacobian(robot3d, data_m, qm) @ v
            fd = (rate_p - rate_m) / (2 * h1)
            largest = max(largest, float(np.abs(fd).max()))
            np.testing.assert_allclose(
                drift, fd, rtol=1e-5, atol=1e-5 * (1.0 + np.abs(fd).max()), err_msg=task.name
            )
            # and the angles' second derivative along the same path (qddot = 0)
            x0 = value_at(task, robot3d, q)
            xp = value_at(task, robot3d, path(robot3d, q, v, h2))
            xm = value_at(task, robot3d, path(robot3d, q, v, -h2))
            second = (xp - 2 * x0 + xm) / h2**2
            np.testing.assert_allclose(
                drift, second, atol=2e-4 * (1.0 + np.abs(second).max()), err_msg=task.name
            )
    assert largest > 0.1  # the drifts compared were not trivially zero


def test_drift_is_zero_at_rest(robot3d: RobotModel):
    rng = np.random.default_rng(SEED + 4)
    q, _ = moderate_state(robot3d, rng)
    v = np.zeros(robot3d.nv)
    for task in all_tasks():
        np.testing.assert_allclose(
            task.compute_drift(robot3d, fresh_terms(robot3d, q, v), q, v), 0.0, atol=1e-14
        )


def test_pd_law_drives_the_angle_error(robot3d: RobotModel):
    """compute_equation: error = value - reference, desired = -kp e - kd (rate - ref rate)."""
    rng = np.random.default_rng(SEED + 5)
    q, v = moderate_state(robot3d, rng)
    data = fresh_terms(robot3d, q, v)
    task = OrientationTask("ry", "base", ("roll", "yaw"), kp=400.0, kd=40.0)
    ref = TaskReference(np.array([0.05, -0.1]), np.array([0.2, 0.0]), np.array([1.0, -1.0]))
    eq = task.compute_equation(robot3d, data, q, v, ref)
    value = task.compute_value(robot3d, data, q)
    rate = task.compute_jacobian(robot3d, data, q) @ v
    np.testing.assert_allclose(eq.error, value - ref[0])
    np.testing.assert_allclose(eq.rate, rate)
    np.testing.assert_allclose(
        eq.desired_acceleration, ref[2] - 400.0 * (value - ref[0]) - 40.0 * (rate - ref[1])
    )


# ----------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "angles",
    [("tilt",), ("roll", "roll"), (), [], "", "Roll", ("roll", "pitch", "yaw", "roll")],
    ids=["unknown", "duplicate", "empty-tuple", "empty-list", "empty-string", "case", "four"],
)
def test_bad_angles_raise_config_error(angles):
    with pytest.raises(ConfigError, match="angles") as info:
        OrientationTask("ori", "base", angles)
    assert isinstance(info.value, RavenError)
    assert "'ori'" in str(info.value)  # names the task


def test_bad_gains_raise_config_error():
    with pytest.raises(ConfigError, match="kp"):
        OrientationTask("ori", "base", ("roll", "yaw"), kp=[1.0, 2.0, 3.0])
    with pytest.raises(ConfigError, match="kd"):
        OrientationTask("ori", "base", ("roll",), kd=-1.0)


# ----------------------------------------------------------------------------- definitions
DEFINITION = {
    "name": "orientation_test",
    "kind": "hqp",
    "tasks": [
        {"name": "pitch", "type": "pitch", "kp": 400.0, "kd": 40.0},
        {
            "name": "roll_yaw",
            "type": "orientation",
            "frame": "base",
            "angles": ["roll", "yaw"],
            "kp": 300.0,
            "kd": 30.0,
        },
        {"name": "posture", "type": "posture", "joints": "actuated"},
    ],
}


def test_orientation_task_in_a_controller_definition(robot3d: RobotModel):
    definition = ControllerDefinition.from_dict(DEFINITION)
    task = build_task(definition.tasks[1], robot3d)
    assert isinstance(task, OrientationTask)
    assert task.frame == "base"
    assert task.dim == 2
    np.testing.assert_array_equal(task.kp, [300.0, 300.0])
    np.testing.assert_array_equal(task.kd, [30.0, 30.0])
    q = robot3d.q0
    data = fresh_terms(robot3d, q, np.zeros(robot3d.nv))
    direct = OrientationTask("direct", "base", ("roll", "yaw"))
    np.testing.assert_array_equal(
        task.compute_value(robot3d, data, q), direct.compute_value(robot3d, data, q)
    )
    # defaults: frame base, angles roll and yaw
    default = build_task({"name": "o", "type": "orientation"}, robot3d)
    assert default.frame == "base" and default.dim == 2
    # a whole controller builds with it
    controller = build_controller(definition, robot3d, lambda *a, **k: None)
    assert controller is not None


def test_shipped_3d_definitions_use_the_orientation_task(robot3d: RobotModel):
    for name in ("hqp_3d", "nullspace_3d"):
        definition = ControllerDefinition.load(name)
        specs = [t for t in definition.tasks if t["type"] == "orientation"]
        assert specs, name
        task = build_task(specs[0], robot3d)
        assert isinstance(task, OrientationTask)
        assert task.angles == [0, 2]  # roll and yaw


def test_unknown_frame_raises_frame_not_found(robot3d: RobotModel):
    spec = {"name": "o", "type": "orientation", "frame": "beak", "angles": ["roll"]}
    with pytest.raises(FrameNotFoundError, match="beak") as info:
        build_task(spec, robot3d)
    assert "base" in info.value.valid
    table = {**DEFINITION, "tasks": [DEFINITION["tasks"][0], spec]}
    definition = ControllerDefinition.from_dict(table)
    with pytest.raises(FrameNotFoundError, match="beak"):
        build_controller(definition, robot3d, lambda *a, **k: None)
    # a task built directly with a bad frame fails when it is evaluated, with the same error
    task = OrientationTask("o", "beak", ("roll",))
    q = robot3d.q0
    with pytest.raises(FrameNotFoundError):
        task.compute_value(robot3d, fresh_terms(robot3d, q, np.zeros(robot3d.nv)), q)


def test_bad_angles_in_a_definition_raise_config_error(robot3d: RobotModel):
    spec = {"name": "o", "type": "orientation", "frame": "base", "angles": ["roll", "spin"]}
    with pytest.raises(ConfigError, match="spin"):
        build_task(spec, robot3d)
    bad_key = {**DEFINITION, "tasks": [{"name": "o", "type": "orientation", "axes": "xy"}]}
    with pytest.raises(ConfigError, match="axes"):
        ControllerDefinition.from_dict(bad_key)


def test_angle_errors_wrap():
    """Yaw pi + 0.01 against a reference of pi - 0.01 is 0.02 rad off, not -2 pi + 0.02."""
    from raven_wbc.tasks.orientation import OrientationTask

    task = OrientationTask("o", angles=["yaw", "roll"])
    value = np.array([-np.pi + 0.01, 0.3])  # matrixToRpy returns angles in (-pi, pi]
    err = task.position_error(value, np.array([np.pi - 0.01, 0.1]))
    np.testing.assert_allclose(err, [0.02, 0.2], atol=1e-12)
    assert np.all(np.abs(task.position_error(np.array([3.0, -3.0]), np.array([-3.0, 3.0]))) < np.pi)
