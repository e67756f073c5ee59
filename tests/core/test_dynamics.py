"""Rigid-body terms, constrained dynamics, impact map, and planar-vs-3D agreement.

Every check compares the code under test with an independent computation on a separate
``pin.Data``: RNEA columns, ABA, Pinocchio's kinetic energy, point accelerations from
``forwardKinematics(q, v, a)``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import raven_wbc as rw
from raven_wbc.core.contact import Element, Phase
from raven_wbc.core.dynamics import kinetic_energy, solve_kkt
from raven_wbc.robots.raven.forces import force_parts, spring_torques

N_STATES = 5
WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    scale = max(1.0, float(np.abs(a).max(initial=0.0)), float(np.abs(b).max(initial=0.0)))
    return float(np.abs(np.asarray(a) - np.asarray(b)).max(initial=0.0)) / scale


def frame_kinematics(robot, q, v, a=None):
    """Fresh Data with forward kinematics of (q, v, a)."""
    data = robot.model.createData()
    a = np.zeros(robot.nv) if a is None else a
    pin.forwardKinematics(robot.model, data, q, v, a)
    pin.updateFramePlacements(robot.model, data)
    return data


def point_frames(robot, state):
    """(foot index, element, frame id) of every active point element."""
    out = []
    for i, (foot, fc) in enumerate(zip(robot.feet, state.feet, strict=True)):
        for element, fid in (
            (Element.JOINT_POINT, foot.toe_joint_frame),
            (Element.TIP, foot.toe_tip_frame),
        ):
            if element in fc.active:
                out.append((i, element, fid))
    return out


def row_values(robot, data_fk, q, state, kind):
    """Independent (position error, velocity, classical acceleration) of one constraint row."""
    foot = robot.feet[kind.foot]
    fc = state.feet[kind.foot]
    if kind.element is Element.STOP:
        return (-(q[foot.toe_q] - robot.params.leg.toe_stop), None, None)
    fid = foot.toe_joint_frame if kind.element is Element.JOINT_POINT else foot.toe_tip_frame
    ax = "xyz".index(kind.axis)
    pos = data_fk.oMf[fid].translation
    ref = fc.ground_height if ax == 2 else fc.anchors[kind.element][ax]
    vel = pin.getFrameVelocity(robot.model, data_fk, fid, WORLD).linear[ax]
    acc = pin.getFrameClassicalAcceleration(robot.model, data_fk, fid, WORLD).linear[ax]
    return pos[ax] - ref, vel, acc


def random_generalized_force(robot, q, rng):
    tau = rng.uniform(-1.0, 1.0, len(robot.actuated_v))
    return robot.selection.T @ tau + spring_torques(robot, q)


# ---------------------------------------------------------------------- joint-space terms


def test_mass_matrix_symmetric_positive_definite(robot, random_state):
    for _ in range(N_STATES):
        q, v = random_state(robot)
        terms = rw.compute_terms(robot, robot.model.createData(), q, v)
        M = terms.mass_matrix
        assert M.shape == (robot.nv, robot.nv)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0.0
        np.linalg.cholesky(M)


def test_mass_matrix_columns_are_rnea_differences(robot, random_state):
    model = robot.model
    for _ in range(N_STATES):
        q, v = random_state(robot)
        M = rw.compute_terms(robot, model.createData(), q, v).mass_matrix
        data = model.createData()
        zero = np.zeros(robot.nv)
        g = pin.rnea(model, data, q, zero, zero).copy()
        for i in range(robot.nv):
            e = np.zeros(robot.nv)
            e[i] = 1.0
            col = pin.rnea(model, data, q, zero, e) - g
            np.testing.assert_allclose(M[:, i], col, rtol=0, atol=1e-12 * (1 + abs(M).max()))


def test_aba_inverts_rnea(robot, random_state, rng):
    model = robot.model
    for _ in range(N_STATES):
        q, v = random_state(robot)
        a = rng.normal(size=robot.nv)
        tau = pin.rnea(model, model.createData(), q, v, a)
        a_back = pin.aba(model, model.createData(), q, v, tau)
        assert rel_err(a_back, a) < 1e-9
        # and with the package's M and h: M a + h = tau
        terms = rw.compute_terms(robot, model.createData(), q, v)
        assert rel_err(terms.mass_matrix @ a + terms.bias, tau) < 1e-10


def test_kinetic_energy_matches_pinocchio(robot, random_state):
    model = robot.model
    for _ in range(N_STATES):
        q, v = random_state(robot)
        terms = rw.compute_terms(robot, model.createData(), q, v)
        ke_pin = pin.computeKineticEnergy(model, model.createData(), q, v)
        assert ke_pin > 0.0
        assert kinetic_energy(terms, v) == pytest.approx(ke_pin, rel=1e-11)
        assert 0.5 * v @ terms.mass_matrix @ v == pytest.approx(ke_pin, rel=1e-11)


def test_compute_terms_bias_and_gravity(robot, random_state):
    model = robot.model
    for _ in range(N_STATES):
        q, v = random_state(robot)
        terms = rw.compute_terms(robot, model.createData(), q, v)
        zero = np.zeros(robot.nv)
        h = pin.rnea(model, model.createData(), q, v, zero)
        g = pin.rnea(model, model.createData(), q, zero, zero)
        assert rel_err(terms.bias, h) < 1e-12
        at_rest = rw.compute_terms(robot, model.createData(), q, zero)
        assert rel_err(at_rest.bias, g) < 1e-12
        assert rel_err(at_rest.mass_matrix, terms.mass_matrix) == 0.0


def test_gravity_force_on_base_is_total_weight(robot, random_state):
    """The base's generalized gravity is the weight m g: planar (x, z) rows directly."""
    q, _ = random_state(robot)
    g = rw.compute_terms(robot, robot.model.createData(), q, np.zeros(robot.nv)).bias
    weight = 0.6 * 9.81
    if robot.kind == "planar":
        assert g[0] == pytest.approx(0.0, abs=1e-12)
        assert g[1] == pytest.approx(weight, rel=1e-12)
    else:  # local-frame linear rows: R^T (0, 0, m g)
        rot = pin.Quaternion(q[3:7]).toRotationMatrix()
        np.testing.assert_allclose(g[:3], rot.T @ np.array([0.0, 0.0, weight]), atol=1e-12)


# ---------------------------------------------------------------------- constrained dynamics

CONTACT_PHASES = [Phase.FLAT, Phase.PIVOT, Phase.TIP, Phase.HEEL, Phase.FLAT_STOP]


@pytest.mark.parametrize("phase", CONTACT_PHASES, ids=lambda p: p.value)
def test_constrained_dynamics_kkt(robot, random_state, rng, phase):
    model = robot.model
    kp, kd = 400.0, 40.0
    for _ in range(3):
        q, v = random_state(robot)
        data = model.createData()
        terms = rw.compute_terms(robot, data, q, v)
        state = rw.initial_contact(robot, q, phase, ground_height=float(rng.uniform(-0.2, 0.2)))
        cons = rw.contact_constraints(robot, data, q, v, state)
        gen = random_generalized_force(robot, q, rng)
        res = rw.constrained_dynamics(robot, terms, cons, gen, baumgarte=(kp, kd))
        a, f = res.acceleration, res.forces
        # dynamics, with M and h recomputed independently
        M = pin.crba(model, model.createData(), q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.rnea(model, model.createData(), q, v, np.zeros(robot.nv))
        lhs = M @ a + h
        rhs = gen + cons.jacobian.T @ f
        scale = max(
            np.abs(M @ a).max(),
            np.abs(h).max(),
            np.abs(gen).max(),
            np.abs(cons.jacobian.T @ f).max(),
            1.0,
        )
        assert np.abs(lhs - rhs).max() / scale < 1e-9
        assert res.kkt_residual < 1e-9
        # constraint rows: J a + Jdot v = -kd (J v) - kp e, each value recomputed by hand.
        # With dependent rows (3D, both feet) only the part of the target in J's range can
        # hold: J a = P (target - Jdot v), P the projector onto range(J) (P = I otherwise).
        fk = frame_kinematics(robot, q, v, a)
        accs, targets = [], []
        for kind in cons.kinds:
            err, vel, acc = row_values(robot, fk, q, state, kind)
            if kind.element is Element.STOP:
                vel, acc = -v[robot.feet[kind.foot].toe_v], -a[robot.feet[kind.foot].toe_v]
            accs.append(acc)
            targets.append(-kd * vel - kp * err)
        u, sv, _ = np.linalg.svd(cons.jacobian)
        basis = u[:, : int(np.sum(sv > 1e-10 * sv[0]))]
        reachable = cons.drift + basis @ (basis.T @ (np.array(targets) - cons.drift))
        tol = 1e-8 * (1 + np.abs(reachable))
        assert np.all(np.abs(np.array(accs) - reachable) <= tol)
        assert np.all(np.abs(res.contact_acceleration - reachable) <= tol)
        if basis.shape[1] == cons.size:
            atol = 1e-8 * (1 + max(map(abs, targets)))
            np.testing.assert_allclose(accs, targets, rtol=0, atol=atol)


@pytest.mark.parametrize("phase", [Phase.FLAT, Phase.PIVOT, Phase.TIP], ids=lambda p: p.value)
def test_zero_gains_give_zero_contact_acceleration(robot, random_state, rng, phase):
    """With kp = kd = 0 the held points do not accelerate, whatever v and the error.

    With dependent rows (3D, both feet) the rows' drifts are consistent only for velocities
    the contact allows (J v = 0, as in a simulation), so v is projected onto them there.
    """
    for _ in range(3):
        q, v = random_state(robot)
        data = robot.model.createData()
        state = rw.initial_contact(robot, q, phase)
        rw.compute_terms(robot, data, q, v)
        cons = rw.contact_constraints(robot, data, q, v, state)
        if np.linalg.matrix_rank(cons.jacobian) < cons.size:
            _, _, vt = np.linalg.svd(cons.jacobian)
            free = vt[np.linalg.matrix_rank(cons.jacobian) :].T
            v = free @ (free.T @ v)
        terms = rw.compute_terms(robot, data, q, v)
        cons = rw.contact_constraints(robot, data, q, v, state)
        res = rw.constrained_dynamics(robot, terms, cons, random_generalized_force(robot, q, rng))
        fk = frame_kinematics(robot, q, v, res.acceleration)
        for kind in cons.kinds:
            if kind.element is Element.STOP:
                assert res.acceleration[robot.feet[kind.foot].toe_v] == pytest.approx(0, abs=1e-9)
                continue
            _, _, acc = row_values(robot, fk, q, state, kind)
            assert acc == pytest.approx(0.0, abs=1e-9)


def test_q0_flat_state_is_consistent_and_stays_put(robot, rng):
    """At q0 on flat ground the error is zero; with v on the constraint manifold and any gains,
    every held point (all axes, also the tip's x that has no row) has zero acceleration.

    The 3D draw is symmetric (v = robot.velocity(...), equal leg torques): the symmetric double
    stance is a singular configuration of the 3D contact rows (the two toe lines are parallel,
    the legs can sway sideways as a parallelogram), where an arbitrary v in ker J need not be
    admissible to second order.
    """
    q = robot.q0
    data = robot.model.createData()
    state = rw.initial_contact(robot, q, "FLAT")
    v_raw = robot.velocity(q, *rng.normal(size=6))
    tau = rng.uniform(-1.0, 1.0, 2) / robot.leg_multiplicity
    gen = robot.selection.T @ np.tile(tau, len(robot.feet)) + spring_torques(robot, q)
    terms = rw.compute_terms(robot, data, q, v_raw)
    cons = rw.contact_constraints(robot, data, q, v_raw, state)
    np.testing.assert_allclose(cons.error, 0.0, atol=1e-9)
    v, _ = rw.impact_map(terms, cons, v_raw)  # M-projection onto J v = 0
    assert np.abs(v).max() > 1e-3
    terms = rw.compute_terms(robot, data, q, v)
    cons = rw.contact_constraints(robot, data, q, v, state)
    kp = 1e3
    res = rw.constrained_dynamics(robot, terms, cons, gen, baumgarte=(kp, 60.0))
    fk = frame_kinematics(robot, q, v, res.acceleration)
    tol = 1e-9 + kp * np.abs(cons.error).max()  # q0's residual heights are ~1e-11 m
    for _, _, fid in point_frames(robot, state):
        vel = pin.getFrameVelocity(robot.model, fk, fid, WORLD).linear
        acc = pin.getFrameClassicalAcceleration(robot.model, fk, fid, WORLD).linear
        np.testing.assert_allclose(vel, 0.0, atol=1e-12)
        np.testing.assert_allclose(acc, 0.0, atol=tol)


@pytest.mark.parametrize("offset", [3e-5, 5e-5, 7e-5])
def test_nearly_symmetric_3d_double_stance_solves(robot3d, offset):
    robot = robot3d
    q = robot.q0.copy()
    q[robot.feet[1].hip_q] += offset
    v = np.zeros(robot.nv)
    data = robot.model.createData()
    terms = rw.compute_terms(robot, data, q, v)
    cons = rw.contact_constraints(robot, data, q, v, rw.initial_contact(robot, q, "FLAT"))
    gen = spring_torques(robot, q)
    res = rw.constrained_dynamics(robot, terms, cons, gen)
    lhs = terms.mass_matrix @ res.acceleration + terms.bias
    assert np.abs(lhs - gen - cons.jacobian.T @ res.forces).max() < 1e-9
    assert np.abs(res.forces).max() < 10.0  # bounded: no internal force blow-up


def test_flight_is_unconstrained_forward_dynamics(robot, random_state, rng):
    q, v = random_state(robot)
    data = robot.model.createData()
    terms = rw.compute_terms(robot, data, q, v)
    cons = rw.contact_constraints(robot, data, q, v, rw.initial_contact(robot, q, "FLIGHT"))
    gen = random_generalized_force(robot, q, rng)
    res = rw.constrained_dynamics(robot, terms, cons, gen)
    assert res.forces.shape == (0,)
    a_aba = pin.aba(robot.model, robot.model.createData(), q, v, gen)
    assert rel_err(res.acceleration, a_aba) < 1e-9


def test_planar_and_3d_constrained_dynamics_agree(planar, robot3d, rng):
    """Symmetric state: the 3D solution is the planar one, each 3D foot carrying half the force."""
    tau = rng.uniform(-1.0, 1.0, 2)  # planar (hip, ankle) torques = both legs' sum
    gen_p = planar.selection.T @ tau + spring_torques(planar, planar.q0)
    q3 = robot3d.configuration(*planar.q0)
    gen_3 = robot3d.selection.T @ np.concatenate([tau, tau]) / 2 + spring_torques(robot3d, q3)
    out = {}
    for robot, q, gen in ((planar, planar.q0, gen_p), (robot3d, q3, gen_3)):
        data = robot.model.createData()
        v = np.zeros(robot.nv)
        terms = rw.compute_terms(robot, data, q, v)
        cons = rw.contact_constraints(robot, data, q, v, rw.initial_contact(robot, q, "PIVOT"))
        out[robot.kind] = (rw.constrained_dynamics(robot, terms, cons, gen), cons)
    (res_p, cons_p), (res_3, cons_3) = out["planar"], out["3d"]
    for legs in (slice(6, 9), slice(9, 12)):
        np.testing.assert_allclose(
            res_3.acceleration[legs], res_p.acceleration[3:], rtol=1e-9, atol=1e-8
        )
    for kind_p, f_p in zip(cons_p.kinds, res_p.forces, strict=True):
        total = sum(
            f
            for k, f in zip(cons_3.kinds, res_3.forces, strict=True)
            if (k.element, k.axis) == (kind_p.element, kind_p.axis)
        )
        assert total == pytest.approx(f_p, rel=1e-9, abs=1e-9)


def test_unilateral_dynamics_releases_pulling_elements(robot, rng):
    """At q0 an ankle torque of 1 N m (flexing) lifts the heel: the joint point would have to
    pull, is released, and the final forces are all pushing. The result is the bilateral solve
    of the final set. (With no torque the crouch stands: q0 is a static equilibrium.)"""
    q = robot.q0
    v = np.zeros(robot.nv)
    data = robot.model.createData()
    terms = rw.compute_terms(robot, data, q, v)
    tau = np.tile([0.0, 1.0], len(robot.feet))
    gen = spring_torques(robot, q) + robot.selection.T @ tau
    state = rw.initial_contact(robot, q, "FLAT")
    res, final, released = rw.unilateral_dynamics(robot, data, q, v, terms, state, gen)
    assert released, "expected the joint point to be released"
    assert all(el is Element.JOINT_POINT and force < 0 for _, el, force in released)
    assert final.phases == (Phase.TIP,) * len(robot.feet)
    assert np.all(res.forces[res.constraints.normal_rows] >= -1e-9)
    direct = rw.constrained_dynamics(
        robot, terms, rw.contact_constraints(robot, data, q, v, final), gen
    )
    np.testing.assert_allclose(res.acceleration, direct.acceleration, rtol=1e-12, atol=1e-12)
    # KKT on the final set, independently
    M = pin.crba(robot.model, robot.model.createData(), q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.rnea(robot.model, robot.model.createData(), q, v, np.zeros(robot.nv))
    lhs = M @ res.acceleration + h
    rhs = gen + res.constraints.force_map.T @ res.forces  # G = J unless a foot slides
    assert np.abs(lhs - rhs).max() / max(1.0, np.abs(M @ res.acceleration).max()) < 1e-9


def static_problem(robot, q, state):
    data = robot.model.createData()
    v = np.zeros(robot.nv)
    terms = rw.compute_terms(robot, data, q, v)
    return data, terms, rw.contact_constraints(robot, data, q, v, state)


@pytest.mark.parametrize("phase", [Phase.FLAT, Phase.PIVOT], ids=lambda p: p.value)
def test_unilateral_dynamics_keeps_pushing_contacts(robot, rng, phase):
    """Known answer: the generalized force g - J^T f* with pushing normals f* (tangential parts
    well inside the friction cone) makes q0 an equilibrium: a = 0, f = f*, nothing released."""
    q, v = robot.q0, np.zeros(robot.nv)
    state = rw.initial_contact(robot, q, phase)
    data, terms, cons = static_problem(robot, q, state)
    f_star = rng.uniform(-0.2, 0.2, cons.size)
    f_star[cons.normal_rows] = rng.uniform(1.0, 3.0, cons.normal_rows.size)
    gen = terms.bias - cons.jacobian.T @ f_star  # v = 0: the bias is g(q)
    res, final, released = rw.unilateral_dynamics(robot, data, q, v, terms, state, gen)
    assert released == []
    assert final.phases == state.phases
    np.testing.assert_allclose(res.acceleration, 0.0, atol=1e-8)
    # With dependent rows (3D, both feet) f* is only determined up to J^T's null space: the
    # dynamics returns its minimum-norm representative, f*'s projection onto range(J).
    u, sv, _ = np.linalg.svd(cons.jacobian)
    basis = u[:, : int(np.sum(sv > 1e-10 * sv[0]))]
    np.testing.assert_allclose(res.forces, basis @ (basis.T @ f_star), rtol=1e-9, atol=1e-9)
    if basis.shape[1] == cons.size:
        np.testing.assert_allclose(res.forces, f_star, rtol=1e-9, atol=1e-9)


def test_unilateral_dynamics_releases_the_element_that_would_pull(planar):
    """Known answer: the same construction with the tip asked to pull releases the tip."""
    robot = planar
    q, v = robot.q0, np.zeros(robot.nv)
    state = rw.initial_contact(robot, q, "FLAT")
    f_star = np.array([0.3, 4.0, -1.0])  # joint point x, z; tip z pulling
    data, terms, cons = static_problem(robot, q, state)
    assert [(k.element, k.axis) for k in cons.kinds][2] == (Element.TIP, "z")
    gen = terms.bias - cons.jacobian.T @ f_star  # v = 0: the bias is g(q)
    res, final, released = rw.unilateral_dynamics(robot, data, q, v, terms, state, gen)
    assert [(foot, el) for foot, el, _ in released] == [(0, Element.TIP)]
    assert released[0][2] == pytest.approx(-1.0, rel=1e-9)
    assert final.phases == (Phase.HEEL,)
    assert np.all(res.forces[res.constraints.normal_rows] >= 0.0)
    # the joint point stays put: its acceleration is zero
    fk = frame_kinematics(robot, q, v, res.acceleration)
    acc = pin.getFrameClassicalAcceleration(robot.model, fk, robot.feet[0].toe_joint_frame, WORLD)
    np.testing.assert_allclose(acc.linear, 0.0, atol=1e-9)


def test_unilateral_dynamics_slides_outside_the_friction_cone(planar):
    """Known answer: asking for a tangential force beyond mu f_n makes the foot slide; friction
    is then mu f_n along the force it could not supply, the foot accelerates the other way,
    and the normal rows still hold (KKT checked with the force map built by hand)."""
    robot, mu = planar, 0.5
    q, v = robot.q0, np.zeros(robot.nv)
    state = rw.initial_contact(robot, q, "FLAT")
    data, terms, cons = static_problem(robot, q, state)
    f_star = np.array([3.0, 2.0, 2.0])  # |f_x| = 3 > mu (2 + 2) = 2
    gen = terms.bias - cons.jacobian.T @ f_star
    res, final, released = rw.unilateral_dynamics(robot, data, q, v, terms, state, gen, mu=mu)
    assert released == []
    assert final.phases == (Phase.FLAT,)
    assert final.feet[0].sliding
    np.testing.assert_allclose(final.feet[0].friction_direction, [1.0, 0.0, 0.0], atol=1e-12)
    assert [(k.element, k.axis) for k in res.constraints.kinds] == [
        (Element.JOINT_POINT, "z"),
        (Element.TIP, "z"),
    ]
    fn = res.forces
    assert np.all(fn > 0)
    # generalized contact force by hand: sum_k f_k (J_z,k + mu J_x,k)
    pdata = robot.model.createData()
    pin.computeJointJacobians(robot.model, pdata, q)
    pin.updateFramePlacements(robot.model, pdata)
    jac = [
        pin.getFrameJacobian(robot.model, pdata, fid, WORLD)[:3]
        for fid in (robot.feet[0].toe_joint_frame, robot.feet[0].toe_tip_frame)
    ]
    contact = sum(f * (j[2] + mu * j[0]) for f, j in zip(fn, jac, strict=True))
    M = terms.mass_matrix
    assert np.abs(M @ res.acceleration + terms.bias - gen - contact).max() < 1e-9
    fk = frame_kinematics(robot, q, v, res.acceleration)
    for fid in (robot.feet[0].toe_joint_frame, robot.feet[0].toe_tip_frame):
        acc = pin.getFrameClassicalAcceleration(robot.model, fk, fid, WORLD).linear
        assert acc[2] == pytest.approx(0.0, abs=1e-9)
        assert acc[0] < -1e-3  # sliding against the friction force


def test_static_torques_known_answer(robot, rng):
    """With f_ext = g - S^T tau* - J^T f*, static_torques returns (tau*, f*) and no residual."""
    from raven_wbc.core.dynamics import static_torques

    q = robot.q0
    state = rw.initial_contact(robot, q, "PIVOT")
    data, terms, cons = static_problem(robot, q, state)
    tau_star = rng.uniform(-0.5, 0.5, len(robot.actuated_v))
    f_star = rng.uniform(0.5, 2.0, cons.size)
    external = terms.bias - robot.selection.T @ tau_star - cons.jacobian.T @ f_star
    tau, f, residual = static_torques(robot, robot.model.createData(), q, state, external)
    assert residual < 1e-10
    np.testing.assert_allclose(tau, tau_star, atol=1e-9)
    # f is f* up to forces the robot cannot feel (dependent 3D rows: a lateral squeeze)
    np.testing.assert_allclose(cons.jacobian.T @ f, cons.jacobian.T @ f_star, atol=1e-9)
    np.testing.assert_allclose(f[cons.normal_rows], f_star[cons.normal_rows], atol=1e-9)


def test_initial_pose_is_nearly_a_static_equilibrium(robot):
    """params.body.com_from_hip's x is derived so that q0 (with its 25 deg toe deflection held
    by the toe spring) is an equilibrium, rounded to 1 mm: the moment residual is then below
    m g x 0.5 mm. The feet carry the weight and push."""
    from raven_wbc.core.dynamics import static_torques

    q = robot.q0
    state = rw.initial_contact(robot, q, "FLAT")
    spring = spring_torques(robot, q)
    tau, f, residual = static_torques(robot, robot.model.createData(), q, state, spring)
    assert residual < 0.6 * 9.81 * 0.5e-3
    cons = static_problem(robot, q, state)[2]
    assert np.all(f[cons.normal_rows] > 0.0)
    assert f[cons.normal_rows].sum() == pytest.approx(0.6 * 9.81, rel=1e-4)
    # The documented balance condition: without thrust it stands; with the take-offs' 90 %
    # throttle it does not (the thrust tips it forward over the toe tips).
    data = robot.model.createData()
    pin.computeAllTerms(robot.model, data, q, np.zeros(robot.nv))
    pin.updateFramePlacements(robot.model, data)
    thrust = force_parts(robot, data, q, 0.9, aero=False).total
    _, f_thrust, residual_thrust = static_torques(robot, robot.model.createData(), q, state, thrust)
    assert residual_thrust > 0.05 or f_thrust[cons.normal_rows].min() < 0.0


def test_solve_kkt_dependent_rows_give_minimum_norm_forces(planar):
    """Two dependent rows (the second twice the first): x is determined, the forces are the
    minimum-norm split, and the inconsistent part of the right-hand side is not enforced."""
    M = np.eye(planar.nv)
    J = np.array([[1.0, 0, 0, 0, 0, 0], [2.0, 0, 0, 0, 0, 0]])
    x, f, res = solve_kkt(M, np.zeros(6), J, np.array([1.0, 2.0]))
    np.testing.assert_allclose(x, [1.0, 0, 0, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(f, np.array([1.0, 2.0]) / 5.0, atol=1e-12)
    assert res < 1e-12
    # [1, 3] is not in J's range: the least-squares part (1.4) holds, 0.2 is dropped
    x, f, _ = solve_kkt(M, np.zeros(6), J, np.array([1.0, 3.0]))
    assert x[0] == pytest.approx(1.4)


def test_solve_kkt_rejects_zero_rows(planar):
    with pytest.raises(rw.DynamicsError, match="singular"):
        solve_kkt(np.eye(planar.nv), np.zeros(6), np.zeros((2, 6)), np.zeros(2))


def test_nearly_dependent_rows_with_regular_looking_pivots_get_the_minimum_norm_forces():
    """A Delassus matrix the simulator met (the 3D stance on two footprint soles after a
    0.82 N push): its smallest-to-largest Cholesky pivot ratio is 2e-6, its singular value
    ratio 1.5e-11. Solved as
    regular it gave forces of 6e6 N and a KKT residual of 5e-8; it is treated as dependent,
    with forces of the robot's weight's order."""
    from pathlib import Path

    from raven_wbc.core.dynamics import DEPENDENCE_TOLERANCE, regular_cholesky, solve_delassus

    table = np.loadtxt(Path(__file__).parent / "data" / "near_dependent_delassus.txt")
    delassus, rhs = table[:, :8], table[:, 8]
    singular = np.linalg.svd(delassus, compute_uv=False)
    assert singular[-1] < DEPENDENCE_TOLERANCE * singular[0]
    pivots = np.linalg.cholesky(delassus).diagonal() ** 2
    assert pivots.min() > 1e-6 * pivots.max()  # what the pivots alone would have accepted
    assert regular_cholesky(delassus) is None
    solution = solve_delassus(delassus, rhs, symmetric=True)
    assert solution.dependent
    assert np.abs(solution.forces).max() < 50.0  # N; the robot weighs 5.9 N
    # The forces solve the system on its range; only the cut direction's part is left out.
    assert np.linalg.norm(delassus @ solution.forces - (rhs - solution.inconsistent)) < 1e-9


# ---------------------------------------------------------------------- impact map


@pytest.mark.parametrize("phase", [Phase.FLAT, Phase.PIVOT, Phase.TIP], ids=lambda p: p.value)
def test_impact_map(robot, random_state, phase):
    model = robot.model
    for _ in range(N_STATES):
        q, v = random_state(robot)
        data = model.createData()
        terms = rw.compute_terms(robot, data, q, v)
        state = rw.initial_contact(robot, q, phase)
        cons = rw.contact_constraints(robot, data, q, v, state)
        vplus, impulses = rw.impact_map(terms, cons, v)
        # J v+ = 0, with J recomputed independently (points) / by hand (stop)
        fk = frame_kinematics(robot, q, vplus)
        for kind in cons.kinds:
            if kind.element is Element.STOP:
                assert vplus[robot.feet[kind.foot].toe_v] == pytest.approx(0.0, abs=1e-10)
            else:
                _, vel, _ = row_values(robot, fk, q, state, kind)
                assert vel == pytest.approx(0.0, abs=1e-10)
        M = pin.crba(model, model.createData(), q)
        M = np.triu(M) + np.triu(M, 1).T
        ke_before, ke_after = 0.5 * v @ M @ v, 0.5 * vplus @ M @ vplus
        assert ke_after <= ke_before * (1 + 1e-12)
        # momentum jump is the impulse: M (v+ - v) = J^T Lambda
        assert rel_err(M @ (vplus - v), cons.jacobian.T @ impulses) < 1e-9
        # energy lost equals the kinetic energy of the removed part (Carnot), M-orthogonality
        dv = v - vplus
        assert ke_before - ke_after == pytest.approx(0.5 * dv @ M @ dv, rel=1e-8, abs=1e-12)
        # idempotent (random 3D double-stance draws can be ill-conditioned: cond(D) ~ 1e8)
        vplus2, imp2 = rw.impact_map(terms, cons, vplus)
        np.testing.assert_allclose(vplus2, vplus, atol=1e-8 * (1 + np.abs(v).max()))
        np.testing.assert_allclose(imp2, 0.0, atol=1e-8 * (1 + np.abs(impulses).max()))


def test_impact_of_a_feasible_velocity_changes_nothing(planar):
    robot = planar
    q = robot.q0
    data = robot.model.createData()
    # v in the null space of J (from an SVD, independent of the code under test)
    terms = rw.compute_terms(robot, data, q, np.zeros(robot.nv))
    cons = rw.contact_constraints(
        robot, data, q, np.zeros(robot.nv), rw.initial_contact(robot, q, "FLAT")
    )
    _, _, vt = np.linalg.svd(cons.jacobian)
    null = vt[cons.size :].T
    v = null @ np.arange(1.0, null.shape[1] + 1)
    vplus, impulses = rw.impact_map(terms, cons, v)
    np.testing.assert_allclose(vplus, v, atol=1e-12)
    np.testing.assert_allclose(impulses, 0.0, atol=1e-10)


# ---------------------------------------------------------------------- planar vs 3D


def symmetric_states(planar, robot3d, random_state, rng, n=N_STATES):
    """Random planar (q, v, a) and the symmetric 3D configuration."""
    for _ in range(n):
        q, v = random_state(planar)
        yield q, v, 2.0 * rng.normal(size=6), robot3d.configuration(*q)


def planar_to_3d_map(pitch: float) -> np.ndarray:
    """P (12 x 6): 3D velocity of the symmetric motion with planar velocity v, v3 = P v."""
    rot = pin.AngleAxis(pitch, np.array([0.0, -1.0, 0.0])).toRotationMatrix()
    P = np.zeros((12, 6))
    P[0:3, 0] = rot.T @ np.array([1.0, 0.0, 0.0])
    P[0:3, 1] = rot.T @ np.array([0.0, 0.0, 1.0])
    P[4, 2] = -1.0
    for j in range(3):
        P[6 + j, 3 + j] = 1.0
        P[9 + j, 3 + j] = 1.0
    return P


def planar_to_3d_map_rate(pitch: float, pitch_rate: float) -> np.ndarray:
    """dP/dt along the motion. Only R depends on q: R^T = Ry(pitch), d Ry/dp = Ry [e_y]x."""
    rot_t = pin.AngleAxis(pitch, np.array([0.0, 1.0, 0.0])).toRotationMatrix()
    skew_y = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    d_rot_t = rot_t @ skew_y
    Pdot = np.zeros((12, 6))
    Pdot[0:3, 0] = pitch_rate * d_rot_t @ np.array([1.0, 0.0, 0.0])
    Pdot[0:3, 1] = pitch_rate * d_rot_t @ np.array([0.0, 0.0, 1.0])
    return Pdot


def test_velocity_map_matches_robot_velocity(planar, robot3d, random_state, rng):
    for q, v, _, q3 in symmetric_states(planar, robot3d, random_state, rng):
        P = planar_to_3d_map(q[2])
        np.testing.assert_allclose(robot3d.velocity(q3, *v), P @ v, atol=1e-14)
        # and P maps the planar velocity to the same world point velocities (left toe tip)
        v3 = P @ v
        for name in ("toe_tip", "toe_joint_point", "body_com", "thrust_point"):
            n3 = name if name in ("body_com", "thrust_point") else "left_" + name
            fk_p = frame_kinematics(planar, q, v)
            fk_3 = frame_kinematics(robot3d, q3, v3)
            vp = pin.getFrameVelocity(planar.model, fk_p, planar.model.getFrameId(name), WORLD)
            v3w = pin.getFrameVelocity(robot3d.model, fk_3, robot3d.model.getFrameId(n3), WORLD)
            np.testing.assert_allclose(v3w.linear, vp.linear, atol=1e-12)
            np.testing.assert_allclose(v3w.angular, vp.angular, atol=1e-12)


def test_planar_mass_matrix_and_gravity_are_the_3d_ones_restricted(
    planar, robot3d, random_state, rng
):
    worst = 0.0
    for q, _, _, q3 in symmetric_states(planar, robot3d, random_state, rng):
        P = planar_to_3d_map(q[2])
        M3 = pin.crba(robot3d.model, robot3d.model.createData(), q3)
        M3 = np.triu(M3) + np.triu(M3, 1).T
        Mp = rw.compute_terms(planar, planar.model.createData(), q, np.zeros(6)).mass_matrix
        zero3 = np.zeros(12)
        g3 = pin.rnea(robot3d.model, robot3d.model.createData(), q3, zero3, zero3)
        gp = pin.rnea(planar.model, planar.model.createData(), q, np.zeros(6), np.zeros(6))
        np.testing.assert_allclose(P.T @ M3 @ P, Mp, rtol=0, atol=1e-12)
        np.testing.assert_allclose(P.T @ g3, gp, rtol=0, atol=1e-12)
        worst = max(worst, np.abs(P.T @ M3 @ P - Mp).max())
    assert worst < 1e-12


def test_planar_rnea_is_the_3d_rnea_restricted(planar, robot3d, random_state, rng):
    for q, v, a, q3 in symmetric_states(planar, robot3d, random_state, rng):
        P = planar_to_3d_map(q[2])
        Pdot = planar_to_3d_map_rate(q[2], v[2])
        v3 = P @ v
        a3 = P @ a + Pdot @ v
        tau3 = pin.rnea(robot3d.model, robot3d.model.createData(), q3, v3, a3)
        taup = pin.rnea(planar.model, planar.model.createData(), q, v, a)
        np.testing.assert_allclose(P.T @ tau3, taup, rtol=0, atol=1e-8 * (1 + np.abs(taup).max()))
        # the 3D generalized force has no out-of-plane part (y, roll, yaw)
        np.testing.assert_allclose(tau3[[1, 3, 5]], 0.0, atol=1e-9 * (1 + np.abs(tau3).max()))
        # legs carry equal torques, each half the planar leg's
        np.testing.assert_allclose(tau3[6:9], tau3[9:12], atol=1e-10)
        np.testing.assert_allclose(2 * tau3[6:9], taup[3:], atol=1e-8 * (1 + np.abs(taup).max()))


def test_planar_and_3d_energy_rate_agree(planar, robot3d, random_state, rng):
    """Kinetic energy equal, and its time derivative along q(t) = q + t v + t^2 a / 2 (FD)."""
    dt = 1e-6

    def ke(robot, q, v):
        return pin.computeKineticEnergy(robot.model, robot.model.createData(), q, v)

    for q, v, a, q3 in symmetric_states(planar, robot3d, random_state, rng, n=3):
        assert ke(robot3d, q3, robot3d.velocity(q3, *v)) == pytest.approx(
            ke(planar, q, v), rel=1e-12
        )
        rate_p, rate_3 = 0.0, 0.0
        for s in (-1.0, 1.0):
            qs, vs = q + s * dt * v + 0.5 * dt**2 * a, v + s * dt * a
            q3s = robot3d.configuration(*qs)
            rate_p += s * ke(planar, qs, vs) / (2 * dt)
            rate_3 += s * ke(robot3d, q3s, robot3d.velocity(q3s, *vs)) / (2 * dt)
        # dT/dt = v^T M a + v^T Mdot v / 2 = v^T (M a + C v) = v^T (rnea(q, v, a) - g)
        zero = np.zeros(6)
        power = v @ (
            pin.rnea(planar.model, planar.model.createData(), q, v, a)
            - pin.rnea(planar.model, planar.model.createData(), q, zero, zero)
        )
        assert rate_3 == pytest.approx(rate_p, rel=1e-6, abs=1e-8)
        assert rate_p == pytest.approx(power, rel=1e-6, abs=1e-8)
