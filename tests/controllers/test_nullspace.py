"""The paper's null-space cascade (eq. 16-22) against an independent implementation.

The reference implementation here uses the SVD form of the damped pseudo-inverse,
``A^+ = V diag(s / (s^2 + lambda)) U^T`` (algebraically equal to the paper's
``A^T (lambda I + A A^T)^-1``), and the torque projection through an orthonormal basis of
null(J_c) from ``scipy.linalg.null_space`` instead of a QR factorization. A hand-computed
two-task example pins the recursion to numbers derived on paper.

On a fully actuated fixed-base arm with equality tasks only (no active inequality) the
hierarchical QP must return the undamped standard recursion's qddot.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg as sla

from raven_wbc.controllers.base import RobotState
from raven_wbc.controllers.hqp import HQPController, Limits, Regularization
from raven_wbc.controllers.nullspace import (
    NullSpaceController,
    cascade_accelerations,
    constrained_torques,
    damped_pinv,
)
from raven_wbc.core.contact import ContactState, contact_constraints, initial_contact
from raven_wbc.core.dynamics import compute_terms
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import ConfigError, RavenError
from raven_wbc.robots.raven.forces import force_parts
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.tasks import (
    ComTask,
    FramePositionTask,
    PitchTask,
    PostureTask,
    TaskEquation,
    constant_reference,
)

SEED = 4_242


# ----------------------------------------------------------------------------- reference code
def svd_pinv(a: np.ndarray, lam: float) -> np.ndarray:
    """Damped pseudo-inverse by SVD: V diag(s / (s^2 + lambda)) U^T."""
    u, s, vt = np.linalg.svd(a, full_matrices=False)
    return vt.T @ np.diag(s / (s**2 + lam)) @ u.T


def reference_cascade(jacobians, targets, nv, lam, recursion):
    """Eq. 18-20 written out: qddot_i = qddot_{i-1} + P_i (J_i N_{i-1})^+ (b_i - J_i qddot_{i-1}),
    P_i = N_i (printed) or N_{i-1} (standard), N_i = I - J_A,i^+ J_A,i, N_0 = I."""
    qdd = np.zeros(nv)
    n_prev = np.eye(nv)
    history = []
    for i, (jac, b) in enumerate(zip(jacobians, targets, strict=True)):
        j_aug = np.vstack(jacobians[: i + 1])
        n_i = np.eye(nv) - svd_pinv(j_aug, lam) @ j_aug
        update = svd_pinv(jac @ n_prev, lam) @ (b - jac @ qdd)
        qdd = qdd + (n_i if recursion == "printed" else n_prev) @ update
        history.append(qdd.copy())
        n_prev = n_i
    return qdd, history


def exact_lexicographic(jacobians, targets, nv):
    """Minimum-norm lexicographic least squares through explicit null-space bases."""
    x = np.zeros(nv)
    basis = np.eye(nv)
    for jac, b in zip(jacobians, targets, strict=True):
        a = jac @ basis
        w = np.linalg.lstsq(a, b - jac @ x, rcond=None)[0]
        x = x + basis @ w
        basis = basis @ sla.null_space(a, rcond=1e-10)
    return x


def equations(jacobians, targets) -> list[TaskEquation]:
    """TaskEquations with the given J and target b (drift 0, so target = desired)."""
    return [
        TaskEquation(
            f"t{i}", j, np.zeros(j.shape[0]), b, np.zeros(j.shape[0]), np.zeros(j.shape[0])
        )
        for i, (j, b) in enumerate(zip(jacobians, targets, strict=True))
    ]


def reference_torques(mass, bias, external, selection, jc, qdd, lam):
    """Eq. 21-22 with an orthonormal basis W of null(J_c) in place of the rows S_u Q^T."""
    required = mass @ qdd + bias - external
    w = sla.null_space(jc) if jc.shape[0] else np.eye(mass.shape[0])
    a = w.T @ selection.T
    tau = svd_pinv(a, lam) @ (w.T @ required)
    return tau, float(np.linalg.norm(a @ tau - w.T @ required))


def random_problem(rng, nv=6, dims=(1, 2, 2)):
    jacobians = [rng.normal(size=(k, nv)) for k in dims]
    targets = [rng.normal(scale=3.0, size=k) for k in dims]
    return jacobians, targets


# ----------------------------------------------------------------------------- eq. 17
def test_damped_pinv_matches_svd_form():
    rng = np.random.default_rng(SEED)
    for shape in [(1, 6), (2, 6), (3, 6), (6, 6), (4, 3)]:
        a = rng.normal(size=shape)
        for lam in (1e-3, 0.5, 10.0):
            np.testing.assert_allclose(damped_pinv(a, lam), svd_pinv(a, lam), rtol=1e-9, atol=1e-12)
        if shape[0] <= shape[1]:  # wide: A A^T is well conditioned even for tiny lambda
            np.testing.assert_allclose(damped_pinv(a, 1e-10), svd_pinv(a, 1e-10), rtol=1e-8)
    # and the textbook identity A^T (lam + A A^T)^-1 = (lam + A^T A)^-1 A^T
    a = rng.normal(size=(2, 5))
    np.testing.assert_allclose(
        damped_pinv(a, 0.3), np.linalg.solve(0.3 * np.eye(5) + a.T @ a, a.T), rtol=1e-12
    )


# ----------------------------------------------------------------------------- eq. 18-20
def test_hand_computed_two_task_example():
    """nv = 3, J1 = [1 0 0], b1 = 2; J2 = [1 1 0], b2 = 5; lambda = 1/2, by hand.

    J1^+ = e1 / (1 + lam) and N1 = diag(lam / (1 + lam), 1, 1) = diag(1/3, 1, 1).
    standard: qdd1 = 2 / (1 + lam) e1 = (4/3, 0, 0).
              J2 N1 = (1/3, 1, 0), |J2 N1|^2 = 10/9, (J2 N1)^+ = (1/3, 1, 0) / (10/9 + 1/2);
              r2 = 5 - 4/3 = 11/3; qdd2 = qdd1 + N1 (J2 N1)^+ r2
                 = (4/3 + (1/9) k, k, 0) with k = (11/3) / (29/18) = 66/29.
    printed:  qdd1 = N1 J1^+ b1 = (1/3)(4/3) e1 = (4/9, 0, 0);
              r2 = 5 - 4/9 = 41/9; N2 = I - J_A^+ J_A with J_A = [J1; J2] (computed below),
              qdd2 = qdd1 + N2 (J2 N1)^+ r2.
    """
    lam = 0.5
    j1, j2 = np.array([[1.0, 0.0, 0.0]]), np.array([[1.0, 1.0, 0.0]])
    eqs = equations([j1, j2], [np.array([2.0]), np.array([5.0])])
    std, hist = cascade_accelerations(eqs, 3, lam, "standard")
    k = (11.0 / 3.0) / (29.0 / 18.0)
    np.testing.assert_allclose(hist[0], [4.0 / 3.0, 0.0, 0.0], rtol=1e-14)
    np.testing.assert_allclose(std, [4.0 / 3.0 + k / 9.0, k, 0.0], rtol=1e-13)
    printed, hist_p = cascade_accelerations(eqs, 3, lam, "printed")
    np.testing.assert_allclose(hist_p[0], [4.0 / 9.0, 0.0, 0.0], rtol=1e-14)
    # N2 by hand: J_A = [[1,0,0],[1,1,0]], G = J_A J_A^T + lam I = [[1.5, 1], [1, 2.5]],
    # det = 2.75, J_A^+ J_A = J_A^T G^-1 J_A restricted to the (x, y) block:
    g_inv = np.array([[2.5, -1.0], [-1.0, 1.5]]) / 2.75
    ja = np.array([[1.0, 0.0], [1.0, 1.0]])
    n2_xy = np.eye(2) - ja.T @ g_inv @ ja
    upd = np.array([1.0 / 3.0, 1.0]) / (10.0 / 9.0 + 0.5) * (41.0 / 9.0)
    expected = np.array([4.0 / 9.0, 0.0]) + n2_xy @ upd
    np.testing.assert_allclose(printed, [expected[0], expected[1], 0.0], rtol=1e-13)


@pytest.mark.parametrize("recursion", ["printed", "standard"])
@pytest.mark.parametrize("lam", [1e-6, 1e-3, 0.1])
def test_cascade_matches_reference(recursion: str, lam: float):
    rng = np.random.default_rng(SEED + int(lam * 1e6) % 97)
    for dims in [(1, 2, 2), (2, 1), (3, 3), (1, 1, 1, 2)]:
        jacobians, targets = random_problem(rng, 6, dims)
        qdd, hist = cascade_accelerations(equations(jacobians, targets), 6, lam, recursion)
        ref, ref_hist = reference_cascade(jacobians, targets, 6, lam, recursion)
        np.testing.assert_allclose(qdd, ref, rtol=1e-7, atol=1e-9)
        assert len(hist) == len(dims)
        for a, b in zip(hist, ref_hist, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-7, atol=1e-9)
    # the two recursions differ measurably at finite damping
    std, _ = cascade_accelerations(equations(jacobians, targets), 6, 0.1, "standard")
    pri, _ = cascade_accelerations(equations(jacobians, targets), 6, 0.1, "printed")
    assert np.linalg.norm(std - pri) > 1e-2 * np.linalg.norm(std)


def test_uses_task_target_including_drift():
    """b = xddot_d - Jdot v: the drift enters with a minus sign."""
    j = np.array([[0.0, 2.0, 0.0]])
    eq = TaskEquation("t", j, np.array([1.0]), np.array([5.0]), np.zeros(1), np.zeros(1))
    qdd, _ = cascade_accelerations([eq], 3, 1e-12, "standard")
    np.testing.assert_allclose(qdd, [0.0, 2.0, 0.0], atol=1e-9)  # 2 * 2 = 5 - 1


def test_printed_update_vanishes_with_tiny_damping_standard_tracks():
    """The documented behaviour: N_i annihilates (J_i N_{i-1})^+, so with lambda -> 0 the
    printed cascade barely moves while the standard one solves the tasks."""
    rng = np.random.default_rng(SEED + 1)
    jacobians, targets = random_problem(rng, 6, (1, 2, 2))
    eqs = equations(jacobians, targets)
    exact = exact_lexicographic(jacobians, targets, 6)
    for lam in (1e-8, 1e-10):
        printed, _ = cascade_accelerations(eqs, 6, lam, "printed")
        standard, _ = cascade_accelerations(eqs, 6, lam, "standard")
        assert np.linalg.norm(printed) < 1e3 * lam * np.linalg.norm(exact)
        np.testing.assert_allclose(standard, exact, rtol=1e3 * lam, atol=1e3 * lam)
        for jac, b in zip(jacobians, targets, strict=True):
            np.testing.assert_allclose(jac @ standard, b, rtol=1e-5)
            # the printed cascade leaves essentially the whole target unsolved
            assert np.linalg.norm(jac @ printed - b) > 0.99 * np.linalg.norm(b)


def test_printed_first_level_scaling_factor():
    """One task: J qdd_printed = U diag(lam s^2 / (s^2 + lam)^2) U^T b (damping factor
    lambda / (lambda + s^2) on top of the damped solve)."""
    rng = np.random.default_rng(SEED + 2)
    jac = rng.normal(size=(2, 6))
    b = rng.normal(size=2)
    u, s, _ = np.linalg.svd(jac, full_matrices=False)
    for lam in (1e-4, 1e-1, 1.0):
        qdd, _ = cascade_accelerations(equations([jac], [b]), 6, lam, "printed")
        expected = u @ np.diag(lam * s**2 / (s**2 + lam) ** 2) @ u.T @ b
        np.testing.assert_allclose(jac @ qdd, expected, rtol=1e-9)


def test_bad_recursion_and_damping(planar):
    with pytest.raises(ConfigError, match="printed"):
        cascade_accelerations([], 6, 1e-3, "usual")
    ref = lambda t, s: {}  # noqa: E731
    with pytest.raises(ConfigError, match="standard"):
        NullSpaceController(planar, [PitchTask("p")], ref, recursion="N_i")
    for damping in (0.0, -1e-3, float("nan")):
        with pytest.raises(ConfigError) as info:
            NullSpaceController(planar, [PitchTask("p")], ref, damping=damping)
        assert isinstance(info.value, RavenError)


# ----------------------------------------------------------------------------- eq. 21-22
def random_spd(rng, n):
    a = rng.normal(size=(n, n))
    return a @ a.T + n * np.eye(n)


@pytest.mark.parametrize("m", [0, 1, 2, 3])
def test_qr_torques_match_nullspace_basis_formula(m: int):
    rng = np.random.default_rng(SEED + 10 + m)
    nv = 6
    selection = np.zeros((2, nv))
    selection[0, 3] = selection[1, 4] = 1.0
    for _ in range(5):
        mass, jc = random_spd(rng, nv), rng.normal(size=(m, nv))
        bias, ext, qdd = rng.normal(size=nv), rng.normal(size=nv), rng.normal(size=nv)
        for lam in (1e-4, 1e-2, 0.1):
            tau, gap = constrained_torques(mass, bias, ext, selection, jc, qdd, lam)
            ref_tau, ref_gap = reference_torques(mass, bias, ext, selection, jc, qdd, lam)
            np.testing.assert_allclose(tau, ref_tau, rtol=1e-8, atol=1e-10)
            assert gap == pytest.approx(ref_gap, rel=1e-8, abs=1e-10)


def test_damped_pinv_of_tall_matrix_at_small_damping():
    rng = np.random.default_rng(SEED + 3)
    a = rng.normal(size=(3, 2))  # the shape of S_u Q^T S^T in the FLAT phase
    for lam in (1e-8, 1e-10, 1e-12):
        np.testing.assert_allclose(damped_pinv(a, lam), svd_pinv(a, lam), rtol=1e-9)


def test_qr_torques_consistent_case_realizes_qddot():
    """With as many motors as unconstrained directions (nv - m = na) the torques realize
    qddot_d exactly: M qdd + h - f_ext - S^T tau lies in range(J_c^T), and the gap is 0."""
    rng = np.random.default_rng(SEED + 20)
    nv, m = 6, 3
    selection = np.zeros((3, nv))
    selection[[0, 1, 2], [3, 4, 5]] = 1.0
    mass, jc = random_spd(rng, nv), rng.normal(size=(m, nv))
    bias, ext, qdd = rng.normal(size=nv), rng.normal(size=nv), rng.normal(size=nv)
    tau, gap = constrained_torques(mass, bias, ext, selection, jc, qdd, 1e-12)
    assert gap < 1e-8
    residual = mass @ qdd + bias - ext - selection.T @ tau
    forces, *_ = np.linalg.lstsq(jc.T, residual, rcond=None)
    np.testing.assert_allclose(jc.T @ forces, residual, atol=1e-8)


def test_qr_torques_underactuated_gap_is_positive():
    """Two motors, nv - m = 3 unconstrained directions: the gap is the least-squares
    residual, which no other torque beats."""
    rng = np.random.default_rng(SEED + 21)
    nv, m = 6, 3
    selection = np.zeros((2, nv))
    selection[[0, 1], [3, 4]] = 1.0
    mass, jc = random_spd(rng, nv), rng.normal(size=(m, nv))
    bias, ext, qdd = rng.normal(size=nv), rng.normal(size=nv), rng.normal(size=nv)
    tau, gap = constrained_torques(mass, bias, ext, selection, jc, qdd, 1e-12)
    w = sla.null_space(jc)
    required = mass @ qdd + bias - ext
    assert gap > 1e-3
    for _ in range(20):
        other = tau + rng.normal(scale=0.1, size=2)
        assert np.linalg.norm(w.T @ (selection.T @ other - required)) >= gap - 1e-12


def test_qr_torques_rank_deficient_contact_rows():
    rng = np.random.default_rng(SEED + 22)
    nv = 6
    selection = np.zeros((2, nv))
    selection[[0, 1], [3, 4]] = 1.0
    a, b, c = rng.normal(size=(3, nv))
    jc = np.vstack([a, b, a + b, c])  # rank 3, the dependent row in the middle
    mass = random_spd(rng, nv)
    bias, ext, qdd = rng.normal(size=nv), rng.normal(size=nv), rng.normal(size=nv)
    tau, gap = constrained_torques(mass, bias, ext, selection, jc, qdd, 1e-8)
    ref_tau, ref_gap = reference_torques(mass, bias, ext, selection, jc, qdd, 1e-8)
    np.testing.assert_allclose(tau, ref_tau, rtol=1e-6)


# ----------------------------------------------------------------------------- controller
@pytest.fixture(scope="module")
def planar() -> RobotModel:
    return load_raven("planar")


@pytest.mark.parametrize("recursion", ["printed", "standard"])
@pytest.mark.parametrize("phase", ["FLAT", "PIVOT", "TIP"])
def test_nullspace_controller_matches_reference(planar: RobotModel, recursion: str, phase: str):
    """The controller's qddot_d and torques equal eq. 16-22 recomputed here."""
    rng = np.random.default_rng(SEED + 30)
    tasks = [
        PitchTask("pitch", 400, 40),
        ComTask("com_x", "x", 400, 40),
        ComTask("com_z", "z", 400, 40),
    ]
    lam = 1e-4
    for _ in range(3):
        q = planar.q0.copy()
        q[2:6] += rng.uniform(-0.2, 0.2, 4)
        v = rng.normal(scale=0.3, size=planar.nv)
        refs = {
            "pitch": constant_reference(0.1, 0.0, 0.0),
            "com_x": constant_reference(0.05, 1.0, 5.0),
            "com_z": constant_reference(0.12, 0.5, 2.0),
        }
        contact = initial_contact(planar, q, phase)
        ctl = NullSpaceController(
            planar,
            tasks,
            lambda t, s, r=refs: r,
            damping=lam,
            recursion=recursion,
            forces=planar.external_force_model(aero=False),
        )
        cmd = ctl.compute(RobotState(q, v, contact), 0.0)
        data = planar.model.createData()
        terms = compute_terms(planar, data, q, v)
        ext = force_parts(planar, data, q, 0.0, aero=False)
        eqs = [t.compute_equation(planar, data, q, v, refs[t.name]) for t in tasks]
        ref_qdd, _ = reference_cascade(
            [e.jacobian for e in eqs], [e.target for e in eqs], planar.nv, lam, recursion
        )
        np.testing.assert_allclose(cmd.qddot, ref_qdd, rtol=1e-8, atol=1e-9)
        np.testing.assert_allclose(cmd.info["qddot_desired"], ref_qdd, rtol=1e-8, atol=1e-9)
        cons = contact_constraints(planar, data, q, v, contact)
        ref_tau, ref_gap = reference_torques(
            terms.mass_matrix, terms.bias, ext.total, planar.selection, cons.jacobian, ref_qdd, lam
        )
        np.testing.assert_allclose(cmd.tau, ref_tau, rtol=1e-7, atol=1e-9)
        assert cmd.info["consistency_gap"] == pytest.approx(ref_gap, rel=1e-6, abs=1e-9)
        # the realized accelerations come from the bilateral KKT system under tau
        if "qddot_realized" in cmd.info:
            m = cons.size
            kkt = np.block(
                [[terms.mass_matrix, -cons.jacobian.T], [cons.jacobian, np.zeros((m, m))]]
            )
            rhs = np.concatenate(
                [
                    planar.selection.T @ cmd.tau + ext.total - terms.bias,
                    cons.desired_acceleration(*ctl.baumgarte),
                ]
            )
            realized = np.linalg.solve(kkt, rhs)[: planar.nv]
            np.testing.assert_allclose(cmd.info["qddot_realized"], realized, rtol=1e-7, atol=1e-8)


# ----------------------------------------------------------------------------- HQP = NS
ARM_JOINTS = ("j1", "j2", "j3", "hip", "ankle", "toe")


def fully_actuated_arm() -> RobotModel:
    """A 6-link planar arm (revolute about y, fixed base), every joint actuated.

    A generic :class:`RobotModel` with no feet and all six joints actuated; it is light enough
    that no torque limit is active.
    """
    model = pin.Model()
    parent = 0
    for i, name in enumerate(ARM_JOINTS):
        placement = pin.SE3(np.eye(3), np.array([0.1 if i else 0.0, 0.0, 0.0]))
        parent = model.addJoint(
            parent,
            pin.JointModelRY(),
            placement,
            name,
            np.full(1, 10.0),
            np.full(1, 50.0),
            np.full(1, -3.0),
            np.full(1, 3.0),
        )
        model.appendBodyToJoint(
            parent,
            pin.Inertia(0.05, np.array([0.05, 0.0, 0.0]), np.diag([1e-5, 5e-5, 5e-5])),
            pin.SE3.Identity(),
        )
        model.addFrame(
            pin.Frame(f"link_{name}", parent, pin.SE3.Identity(), pin.FrameType.OP_FRAME)
        )
    tip = pin.SE3(np.eye(3), np.array([0.1, 0.0, 0.0]))
    model.addFrame(pin.Frame("ee", parent, tip, pin.FrameType.OP_FRAME))
    return RobotModel(
        model,
        [],
        list(ARM_JOINTS),
        np.zeros(model.nq),
        name="arm",
        kind="planar",
        friction_coefficient=0.8,
    )


ARM_STACKS = {
    "ee>com_x>posture": lambda: [
        FramePositionTask("ee", "ee", "xz", 50.0, 10.0),
        ComTask("com_x", "x", 30.0, 5.0),
        PostureTask("j1", ["j1"], 10.0, 2.0),
    ],
    "posture2>link3": lambda: [
        PostureTask("hip_ankle", ["hip", "ankle"], 20.0, 4.0),
        FramePositionTask("link3", "link_j3", "xz", 40.0, 8.0),
    ],
}
ARM_REFS = {
    "ee": constant_reference([0.3, 0.2], [0.1, 0.0], [1.0, -1.0]),
    "com_x": constant_reference(0.2, 0.0, 0.5),
    "j1": constant_reference(0.3),
    "hip_ankle": constant_reference([0.2, -0.4], [0.0, 0.5], [1.0, 0.0]),
    "link3": constant_reference([0.2, 0.1], [0.0, 0.0], [0.0, 2.0]),
}


@pytest.mark.parametrize("stack", list(ARM_STACKS))
@pytest.mark.parametrize(
    "shortcut, epsilon, tol",
    [
        (True, 1e-10, 1e-5),  # default Tikhonov epsilon: its bias dominates (measured <= 4.4e-6)
        (True, 1e-13, 1e-8),  # exact linear solves: agreement to round-off (measured ~1e-10)
        (False, 1e-13, 3e-5),  # through ProxQP at eps_abs 1e-9 (measured <= 8.5e-6)
    ],
)
def test_hqp_equals_undamped_standard_recursion_on_fully_actuated_arm(
    stack, shortcut, epsilon, tol
):
    """Equality tasks only, no active inequality: HQP qddot = standard recursion (lambda
    1e-12) = exact minimum-norm lexicographic solution. The HQP's last level must then
    minimize |qddot| (the recursion's minimum-norm choice). The agreement is limited by the
    HQP's Tikhonov ``epsilon`` (documented as numerical only) and the solver tolerance."""
    arm = fully_actuated_arm()
    rng = np.random.default_rng(SEED + 40)
    worst = 0.0
    for _ in range(6):
        q, v = rng.uniform(-1.0, 1.0, arm.nq), rng.normal(size=arm.nv)
        tasks = ARM_STACKS[stack]()
        ctl = HQPController(
            arm,
            tasks,
            lambda t, s: ARM_REFS,
            shortcut=shortcut,
            limits=Limits(joint_position=False, joint_speed=False),
            regularization=Regularization(qddot=1.0, torque=0.0, force=0.0, epsilon=epsilon),
            verify=True,
        )
        cmd = ctl.compute(RobotState(q, v, ContactState(())), 0.0)
        assert cmd.info["active"] == []
        expected_status = "UNCONSTRAINED" if shortcut else "PROXQP_SOLVED"
        assert {lr.status for lr in cmd.info["levels"]} <= {expected_status, "skipped"}
        data = arm.model.createData()
        terms = compute_terms(arm, data, q, v)
        eqs = [t.compute_equation(arm, data, q, v, ARM_REFS[t.name]) for t in tasks]
        ns, _ = cascade_accelerations(eqs, arm.nv, 1e-12, "standard")
        exact = exact_lexicographic([e.jacobian for e in eqs], [e.target for e in eqs], arm.nv)
        np.testing.assert_allclose(ns, exact, rtol=1e-7, atol=1e-7 * np.abs(exact).max())
        rel = float(np.abs(cmd.qddot - ns).max() / np.abs(ns).max())
        worst = max(worst, rel)
        assert rel < tol, (stack, shortcut, rel)
        # fully actuated: tau = M qddot + h - f_ext (a generic robot has no external forces)
        ext = arm.forces.compute(data, q, 0.0).total
        np.testing.assert_allclose(
            cmd.tau, terms.mass_matrix @ cmd.qddot + terms.bias - ext, atol=1e-9
        )
    print(
        f"HQP vs undamped standard recursion ({stack}, shortcut={shortcut}, "
        f"epsilon={epsilon}): max relative qddot difference {worst:.2e}"
    )
    assert worst > 0.0
