"""Tasks: Jacobians and drifts against finite differences, the PD law, input validation.

Every check recomputes the task quantity independently of the task classes:

* Jacobians by central differences of the task value along ``pin.integrate(q, h e_i)``,
  evaluated on a *separate* ``pin.Data``;
* drifts ``Jdot v`` as the second time derivative of x(q(t)) along q(t) = integrate(q, t v)
  (a path with qddot = 0), and as the time derivative of the rate J(q(t)) v;
* the centroidal angular momentum summed body by body from ``data.oMi`` / ``data.v`` (not from
  the centroidal momentum matrix the task uses).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pinocchio as pin
import pytest

from raven_wbc.core.dynamics import compute_terms
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import (
    ConfigError,
    FrameNotFoundError,
    RavenError,
    StateError,
    UnknownNameError,
)
from raven_wbc.tasks import (
    AngularMomentumTask,
    ComTask,
    FramePositionTask,
    PitchTask,
    PostureTask,
    Task,
    TaskReference,
    constant_reference,
)

SEED = 7_311
N_STATES = 4


def random_state(
    robot: RobotModel, rng: np.random.Generator, pure_pitch: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Joints uniform inside their limits, random base pose and velocity."""
    model = robot.model
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    q = np.zeros(robot.nq)
    v = rng.normal(scale=1.5, size=robot.nv)
    if robot.kind == "planar":
        q[:2] = rng.uniform(-1.0, 1.0, 2)
        q[2] = rng.uniform(-math.pi, math.pi)
        start = 3
    else:
        q[:3] = rng.uniform(-1.0, 1.0, 3)
        if pure_pitch:  # rotation about -y only; no roll/yaw rate (PitchTask is exact there)
            quat = pin.Quaternion(pin.AngleAxis(rng.uniform(-1.2, 1.2), np.array([0, -1.0, 0])))
            v[3] = v[5] = 0.0
        else:
            raw = rng.normal(size=4)
            quat = pin.Quaternion(*(raw / np.linalg.norm(raw)))
        q[3:7] = quat.coeffs()
        start = 7
    q[start:] = rng.uniform(lo[start:], hi[start:])
    return q, v


def make_tasks(robot: RobotModel) -> list[Task]:
    """One of every task type (several frames and CoM variants)."""
    joints = (
        ["hip", "ankle", "toe"]
        if robot.kind == "planar"
        else ["left_hip", "right_ankle", "left_toe"]
    )
    leg = "" if robot.kind == "planar" else "left_"
    a = math.radians(20.0)
    return [
        ComTask("com_xz", axes="xz"),
        ComTask("com_z", axes="z"),
        ComTask("com_dir", direction=[math.cos(a), 0.0, math.sin(a)]),
        FramePositionTask("tip", f"{leg}toe_tip", "xz"),
        FramePositionTask("toe_point", f"{leg}toe_joint_point", "xz"),
        FramePositionTask("hip", "base", "xz"),
        FramePositionTask("body_com", "body_com", "x"),
        PostureTask("posture", joints),
    ] + ([FramePositionTask("tip_xyz", "left_toe_tip", "xyz")] if robot.kind == "3d" else [])


def fresh_terms(robot: RobotModel, q: np.ndarray, v: np.ndarray) -> pin.Data:
    data = robot.model.createData()
    compute_terms(robot, data, q, v)
    return data


def value_at(task: Task, robot: RobotModel, q: np.ndarray) -> np.ndarray:
    data = fresh_terms(robot, q, np.zeros(robot.nv))
    return task.compute_value(robot, data, q)


def fd_jacobian(task: Task, robot: RobotModel, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(robot.nv):
        e = np.zeros(robot.nv)
        e[i] = h
        plus = value_at(task, robot, pin.integrate(robot.model, q, e))
        minus = value_at(task, robot, pin.integrate(robot.model, q, -e))
        cols.append((plus - minus) / (2 * h))
    return np.column_stack(cols)


def path(robot: RobotModel, q: np.ndarray, v: np.ndarray, t: float) -> np.ndarray:
    """q(t) = integrate(q, t v): constant generalized velocity, qddot = 0."""
    return pin.integrate(robot.model, q, t * v)


def independent_angular_momentum(robot: RobotModel, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Angular momentum about the CoM, world axes, summed body by body."""
    model = robot.model
    data = model.createData()
    pin.forwardKinematics(model, data, q, v)
    total = pin.Force.Zero()
    for j in range(1, model.njoints):
        total += data.oMi[j].act(model.inertias[j] * data.v[j])
    com = pin.centerOfMass(model, model.createData(), q)
    return total.angular - np.cross(com, total.linear)


# ----------------------------------------------------------------------------- Jacobians
@pytest.mark.parametrize("kind", ["planar", "3d"])
def test_jacobians_match_finite_differences(kind: str, planar: RobotModel, robot3d: RobotModel):
    robot = planar if kind == "planar" else robot3d
    rng = np.random.default_rng(SEED)
    worst = 0.0
    for _ in range(N_STATES):
        q, v = random_state(robot, rng)
        data = fresh_terms(robot, q, v)
        for task in make_tasks(robot):
            jac = task.compute_jacobian(robot, data, q)
            assert jac.shape == (task.dim, robot.nv)
            fd = fd_jacobian(task, robot, q)
            err = float(np.abs(jac - fd).max())
            worst = max(worst, err)
            assert err < 1e-6 * (1.0 + np.abs(fd).max()), (task.name, err)
    assert worst > 0.0  # the comparison did run on non-trivial numbers


def test_pitch_jacobian_planar_and_3d(planar: RobotModel, robot3d: RobotModel):
    rng = np.random.default_rng(SEED + 1)
    task = PitchTask("pitch")
    for robot in (planar, robot3d):
        for _ in range(N_STATES):
            q, v = random_state(robot, rng, pure_pitch=True)
            data = fresh_terms(robot, q, v)
            fd = fd_jacobian(task, robot, q)
            jac = task.compute_jacobian(robot, data, q)
            np.testing.assert_allclose(jac, fd, atol=1e-7)
            # pitch is read independently from the base rotation (nose-up positive)
            rot = data.oMf[robot.frame_id("base")].rotation
            expected = math.atan2(rot[2, 0], rot[0, 0])
            assert task.compute_value(robot, data, q)[0] == pytest.approx(expected, abs=1e-12)
    # planar: the coordinate q[2] itself
    q, v = random_state(planar, rng)
    jac = task.compute_jacobian(planar, fresh_terms(planar, q, v), q)
    np.testing.assert_array_equal(jac, np.eye(planar.nv)[2:3])


def test_angular_momentum_jacobian_is_momentum_map(planar: RobotModel, robot3d: RobotModel):
    """A_g v equals the angular momentum summed body by body, for every v (so A_g is right)."""
    rng = np.random.default_rng(SEED + 2)
    for robot, axes, rows in ((planar, "y", [1]), (robot3d, "xyz", [0, 1, 2])):
        task = AngularMomentumTask("k", axes=axes)
        for _ in range(N_STATES):
            q, v = random_state(robot, rng)
            data = fresh_terms(robot, q, v)
            jac = task.compute_jacobian(robot, data, q)
            for vv in [v, *rng.normal(size=(3, robot.nv))]:
                expected = independent_angular_momentum(robot, q, vv)[rows]
                np.testing.assert_allclose(jac @ vv, expected, atol=1e-10)


def test_planar_pitch_up_has_negative_angular_momentum(planar: RobotModel):
    """Documented sign: a pure nose-up rotation of the rigid robot has k_y < 0."""
    q = planar.q0.copy()
    v = np.zeros(planar.nv)
    v[2] = 1.0
    task = AngularMomentumTask("k")
    k = task.compute_jacobian(planar, fresh_terms(planar, q, v), q) @ v
    assert k[0] < -1e-4
    assert k[0] == pytest.approx(independent_angular_momentum(planar, q, v)[1], abs=1e-12)


# ----------------------------------------------------------------------------- drifts
@pytest.mark.parametrize("kind", ["planar", "3d"])
def test_drifts_match_second_derivative_along_constant_velocity(
    kind: str, planar: RobotModel, robot3d: RobotModel
):
    """Jdot v = d^2/dt^2 x(integrate(q, t v)) at t = 0 and = d/dt [J(q(t)) v]."""
    robot = planar if kind == "planar" else robot3d
    rng = np.random.default_rng(SEED + 3)
    h2, h1 = 1e-4, 1e-6
    for _ in range(N_STATES):
        q, v = random_state(robot, rng)
        data = fresh_terms(robot, q, v)
        for task in make_tasks(robot):
            drift = task.compute_drift(robot, data, q, v)
            x0 = value_at(task, robot, q)
            xp = value_at(task, robot, path(robot, q, v, h2))
            xm = value_at(task, robot, path(robot, q, v, -h2))
            second = (xp - 2 * x0 + xm) / h2**2
            np.testing.assert_allclose(
                drift, second, atol=2e-4 * (1 + np.abs(second).max()), err_msg=task.name
            )
            qp, qm = path(robot, q, v, h1), path(robot, q, v, -h1)
            rate_p = task.compute_jacobian(robot, fresh_terms(robot, qp, v), qp) @ v
            rate_m = task.compute_jacobian(robot, fresh_terms(robot, qm, v), qm) @ v
            np.testing.assert_allclose(
                drift,
                (rate_p - rate_m) / (2 * h1),
                atol=1e-6 * (1 + np.abs(drift).max()),
                err_msg=task.name,
            )


def test_pitch_drift(planar: RobotModel, robot3d: RobotModel):
    rng = np.random.default_rng(SEED + 4)
    task = PitchTask("pitch")
    h = 1e-4
    for robot in (planar, robot3d):
        for _ in range(N_STATES):
            q, v = random_state(robot, rng, pure_pitch=True)
            drift = task.compute_drift(robot, fresh_terms(robot, q, v), q, v)
            x = [value_at(task, robot, path(robot, q, v, s))[0] for s in (-h, 0.0, h)]
            second = (x[0] - 2 * x[1] + x[2]) / h**2
            assert drift[0] == pytest.approx(second, abs=1e-4)
            if robot.kind == "planar":
                assert drift[0] == 0.0


def test_angular_momentum_drift(planar: RobotModel, robot3d: RobotModel):
    """Adot v = d/dt k(q(t), v) along q(t) = integrate(q, t v), k summed body by body."""
    rng = np.random.default_rng(SEED + 5)
    h = 1e-6
    for robot, axes, rows in ((planar, "y", [1]), (robot3d, "xyz", [0, 1, 2])):
        task = AngularMomentumTask("k", axes=axes)
        for _ in range(N_STATES):
            q, v = random_state(robot, rng)
            drift = task.compute_drift(robot, fresh_terms(robot, q, v), q, v)
            kp = independent_angular_momentum(robot, path(robot, q, v, h), v)[rows]
            km = independent_angular_momentum(robot, path(robot, q, v, -h), v)[rows]
            np.testing.assert_allclose(drift, (kp - km) / (2 * h), atol=1e-6)


def test_drift_vanishes_at_zero_velocity(planar: RobotModel):
    rng = np.random.default_rng(SEED + 6)
    q, _ = random_state(planar, rng)
    v = np.zeros(planar.nv)
    data = fresh_terms(planar, q, v)
    for task in [*make_tasks(planar), PitchTask("p"), AngularMomentumTask("k")]:
        np.testing.assert_allclose(task.compute_drift(planar, data, q, v), 0.0, atol=1e-12)


# ----------------------------------------------------------------------------- PD law
def test_pd_law_position_tasks_exact(planar: RobotModel):
    """xddot_d = a_ff + kp (x_d - x) + kd (xdot_d - xdot) with x and xdot computed here."""
    rng = np.random.default_rng(SEED + 7)
    h = 1e-6
    for _ in range(N_STATES):
        q, v = random_state(planar, rng)
        data = fresh_terms(planar, q, v)
        for base in [*make_tasks(planar), PitchTask("pitch")]:
            k = base.dim
            kp, kd = rng.uniform(1.0, 500.0, k), rng.uniform(0.5, 50.0, k)
            task = copy.copy(base)
            task.kp, task.kd = kp, kd
            ref = TaskReference(rng.normal(size=k), rng.normal(size=k), rng.normal(size=k))
            eq = task.compute_equation(planar, data, q, v, ref)
            x = value_at(task, planar, q)
            xdot = (
                value_at(task, planar, path(planar, q, v, h))
                - value_at(task, planar, path(planar, q, v, -h))
            ) / (2 * h)
            expected = ref.acceleration + kp * (ref.position - x) + kd * (ref.velocity - xdot)
            np.testing.assert_allclose(
                eq.desired_acceleration, expected, rtol=1e-7, atol=1e-6, err_msg=task.name
            )
            np.testing.assert_allclose(eq.error, x - ref.position, atol=1e-12)
            np.testing.assert_allclose(eq.rate, xdot, atol=1e-7)
            np.testing.assert_allclose(eq.target, eq.desired_acceleration - eq.drift, atol=0)
            assert eq.name == task.name
            np.testing.assert_array_equal(eq.jacobian, task.compute_jacobian(planar, data, q))


def test_pd_law_exact_arithmetic(planar: RobotModel):
    """Hand-computed numbers on the posture task (value q, rate v, no drift)."""
    task = PostureTask("posture", ["hip", "ankle"], kp=[100.0, 400.0], kd=[10.0, 40.0])
    q = planar.q0.copy()
    v = np.array([0.0, 0.0, 0.0, 0.5, -0.25, 0.0])
    data = fresh_terms(planar, q, v)
    ref = constant_reference([q[3] + 0.1, q[4] - 0.2], [1.0, 2.0], [3.0, -4.0])
    eq = task.compute_equation(planar, data, q, v, ref)
    expected = np.array(
        [3.0 + 100.0 * 0.1 + 10.0 * (1.0 - 0.5), -4.0 + 400.0 * -0.2 + 40.0 * (2.0 + 0.25)]
    )
    np.testing.assert_allclose(eq.desired_acceleration, expected, rtol=1e-12)
    np.testing.assert_allclose(eq.target, expected, rtol=1e-12)  # no drift on joints
    np.testing.assert_allclose(eq.error, [-0.1, 0.2], atol=1e-13)


def test_pd_law_velocity_level_task(planar: RobotModel):
    """Angular momentum: xddot_d = a_ff - kd (k - k_d); kp plays no role."""
    rng = np.random.default_rng(SEED + 8)
    q, v = random_state(planar, rng)
    data = fresh_terms(planar, q, v)
    ref = constant_reference(123.0, 0.01, -0.3)  # the position part must be ignored
    k = independent_angular_momentum(planar, q, v)[1]
    out = []
    for kp in (0.0, 1e3):
        task = AngularMomentumTask("k", kp=kp, kd=7.0)
        eq = task.compute_equation(planar, data, q, v, ref)
        assert eq.desired_acceleration[0] == pytest.approx(-0.3 - 7.0 * (k - 0.01), rel=1e-10)
        assert eq.error[0] == pytest.approx(k - 0.01, rel=1e-10)
        out.append(eq.desired_acceleration[0])
    assert out[0] == out[1]


def test_scalar_reference_broadcasts(planar: RobotModel):
    task = ComTask("com", axes="xz", kp=10.0, kd=1.0)
    q = planar.q0
    v = np.zeros(planar.nv)
    data = fresh_terms(planar, q, v)
    a = task.compute_equation(planar, data, q, v, TaskReference(0.1, 0.0, 0.0))
    b = task.compute_equation(planar, data, q, v, constant_reference([0.1, 0.1], [0, 0], [0, 0]))
    np.testing.assert_array_equal(a.desired_acceleration, b.desired_acceleration)


# ----------------------------------------------------------------------------- validation
BAD_REFERENCES = [
    ("wrong shape position", lambda k: TaskReference(np.zeros(k + 1), np.zeros(k), np.zeros(k))),
    ("wrong shape velocity", lambda k: TaskReference(np.zeros(k), np.zeros((k, 2)), np.zeros(k))),
    ("NaN position", lambda k: TaskReference(np.full(k, np.nan), np.zeros(k), np.zeros(k))),
    ("NaN velocity", lambda k: TaskReference(np.zeros(k), np.full(k, np.nan), np.zeros(k))),
    ("inf acceleration", lambda k: TaskReference(np.zeros(k), np.zeros(k), np.full(k, np.inf))),
    ("NaN scalar", lambda k: TaskReference(float("nan"), 0.0, 0.0)),
    ("list with NaN", lambda k: TaskReference([0.0] * (k - 1) + [np.nan], [0.0] * k, [0.0] * k)),
    ("non-numeric", lambda k: TaskReference("up", 0.0, 0.0)),
]


@pytest.mark.parametrize("label, make", BAD_REFERENCES, ids=[b[0] for b in BAD_REFERENCES])
def test_bad_reference_raises_state_error(label, make, planar: RobotModel):
    q = planar.q0
    v = np.zeros(planar.nv)
    data = fresh_terms(planar, q, v)
    for task in [
        PitchTask("pitch"),
        ComTask("com", axes="xz"),
        AngularMomentumTask("k"),
        PostureTask("posture", ["hip", "ankle"]),
        FramePositionTask("t", "toe_tip"),
    ]:
        if label == "list with NaN" and task.dim == 1:
            continue
        with pytest.raises(StateError) as info:
            task.compute_equation(planar, data, q, v, make(task.dim))
        assert isinstance(info.value, RavenError)
        assert task.name in str(info.value)


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), [1.0, -2.0]])
def test_bad_gains_raise_config_error(bad):
    for label in ("kp", "kd"):
        with pytest.raises(ConfigError, match=label):
            ComTask("com", axes="xz", **{label: bad})
        with pytest.raises(ConfigError, match=label):
            PostureTask("posture", ["hip", "ankle"], **{label: bad})


@pytest.mark.parametrize("bad", [[1.0, 2.0, 3.0], [[1.0]], "stiff"])
def test_gains_of_wrong_shape_or_type_raise_config_error(bad):
    with pytest.raises(ConfigError, match="kp"):
        ComTask("com", axes="xz", kp=bad)


def test_bad_task_definitions(planar: RobotModel):
    with pytest.raises(ConfigError, match="axes"):
        ComTask("c", axes="q")
    with pytest.raises(ConfigError, match="axes"):
        FramePositionTask("f", "toe_tip", axes="")
    with pytest.raises(ConfigError, match="axes"):
        AngularMomentumTask("k", axes="w")
    for direction in ([0.0, 0.0, 0.0], [1.0, 0.0], [np.nan, 0.0, 1.0]):
        with pytest.raises(ConfigError, match="direction"):
            ComTask("c", direction=direction)
    q = planar.q0
    data = fresh_terms(planar, q, np.zeros(planar.nv))
    with pytest.raises(FrameNotFoundError, match="toe_tip"):  # the message lists valid frames
        FramePositionTask("f", "no_such_frame").compute_jacobian(planar, data, q)
    with pytest.raises(UnknownNameError, match="ankle"):
        PostureTask("p", ["knee"]).compute_jacobian(planar, data, q)


def test_direction_task_is_normalized_projection(planar: RobotModel):
    """ComTask(direction=d) = d^T c / |d| for any scaling of d."""
    q = planar.q0
    data = fresh_terms(planar, q, np.zeros(planar.nv))
    com = pin.centerOfMass(planar.model, planar.model.createData(), q)
    d = np.array([3.0, 0.0, 4.0])
    for scale in (1.0, 10.0):
        task = ComTask("c", direction=scale * d)
        assert task.compute_value(planar, data, q)[0] == pytest.approx(d @ com / 5.0, rel=1e-12)
