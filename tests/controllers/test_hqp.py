"""Hierarchical QP controller on random FLAT / PIVOT / TIP states of the planar RAVEN.

Everything the controller returns is re-checked independently:

* physics: the equation of motion and the contact accelerations from M, h, f_ext computed here;
  the contact forces recomputed from the torques by ``constrained_dynamics``; torques against
  ``ActuatorModel`` bounds; normal forces, friction pyramid and joint acceleration bounds from
  their definitions; the reduced problem's ``A_in / l_in / u_in`` and ``A_eq / b_eq`` rows;
* optimality: every level's residual against an independent sequential solve (explicit
  null-space bases from ``scipy.linalg.null_space`` and quadprog called directly), and against
  DAQP's hierarchical mode;
* feasibility of the hard set: a linear program (``scipy.optimize.linprog``) maximizing the
  margin of every hard row decides which states are feasible.

States are drawn around the paper's initial pose (seeded); a quarter of them sit 0.01 rad from
a hip or ankle limit, moving toward it. The stack pitch > com_x > com_z > posture has more rows
than the two motors can serve, so its lower levels always conflict with the higher ones; the
limit sets ``torque_scale=0.05`` and ``friction=0.05`` make torque and friction rows active.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest
import qpsolvers
import scipy.linalg as sla
from scipy.optimize import linprog

from raven_wbc.controllers.base import RobotState
from raven_wbc.controllers.hqp import (
    BACKENDS,
    HQPController,
    Limits,
    WholeBodyProblem,
)
from raven_wbc.core.actuators import ActuatorModel
from raven_wbc.core.contact import contact_constraints, foot_tangential_force, initial_contact
from raven_wbc.core.dynamics import compute_terms, constrained_dynamics
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import InfeasibleStackError, QPError, RavenError
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.tasks import ComTask, PitchTask, PostureTask, constant_reference

SEED = 31_337
N_STATES = 90  # 30 per phase; about half are infeasible at torque_scale 0.05
PHASES = ("FLAT", "PIVOT", "TIP")
CONFIGS = {
    "default": (Limits(), None),
    "torque_scale=0.05": (Limits(torque_scale=0.05), None),
    "friction=0.05": (Limits(), 0.05),
    "torque_scale=0.05+friction=0.05": (Limits(torque_scale=0.05), 0.05),
}
OK_STATUS = {
    "proxqp": {"PROXQP_SOLVED", "UNCONSTRAINED", "INTERVAL", "skipped"},
    "qpsolvers:quadprog": {"found", "UNCONSTRAINED", "INTERVAL", "skipped"},
    "qpsolvers:daqp": {"found", "UNCONSTRAINED", "INTERVAL", "skipped"},
    "qpsolvers:osqp": {"found", "UNCONSTRAINED", "INTERVAL", "skipped"},
    "qpsolvers:proxqp": {"found", "UNCONSTRAINED", "INTERVAL", "skipped"},
    "daqp-native": {"exitflag 1", "exitflag 2"},
    "weighted": {"PROXQP_SOLVED", "UNCONSTRAINED"},
}
MAX_ITER = 200


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return load_raven("planar")


# ----------------------------------------------------------------------------- sampling
def sample_state(robot: RobotModel, rng: np.random.Generator, phase: str, near_limit: bool):
    model = robot.model
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    q = robot.q0.copy()
    q[2] += rng.uniform(-0.3, 0.3)
    q[3] += rng.uniform(-0.4, 0.4)
    q[4] += rng.uniform(-0.4, 0.4)
    q[5] = rng.uniform(-0.1, 0.8)
    v = 0.3 * rng.normal(size=robot.nv)
    if near_limit:
        j = int(rng.choice([3, 4]))
        upper = bool(rng.integers(2))
        q[j] = hi[j] - 0.01 if upper else lo[j] + 0.01
        v[j] = (1.0 if upper else -1.0) * rng.uniform(0.2, 1.0)
    if phase == "PIVOT":
        q[5] = robot.params.leg.toe_stop - rng.uniform(0.0, 0.01)
    q = np.clip(q, lo, hi)
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    foot = robot.feet[0]
    ground = data.oMf[foot.toe_joint_frame if phase == "FLAT" else foot.toe_tip_frame]
    return q, v, initial_contact(robot, q, phase, ground_height=float(ground.translation[2]))


def sample_refs(robot: RobotModel, q: np.ndarray, rng: np.random.Generator) -> dict:
    com = pin.centerOfMass(robot.model, robot.model.createData(), q)
    return {
        "pitch": constant_reference(q[2] + rng.uniform(-0.2, 0.2)),
        "com_x": constant_reference(
            com[0] + rng.uniform(-0.05, 0.05), rng.uniform(-1, 1), rng.uniform(-10, 10)
        ),
        "com_z": constant_reference(
            com[2] + rng.uniform(-0.05, 0.05), rng.uniform(-1, 1), rng.uniform(-10, 10)
        ),
        "posture": constant_reference(q[3:5] + rng.uniform(-0.5, 0.5, 2)),
    }


def stack(n: int = 4):
    return [
        PitchTask("pitch", 400.0, 40.0),
        ComTask("com_x", "x", 400.0, 40.0),
        ComTask("com_z", "z", 400.0, 40.0),
        PostureTask("posture", ["hip", "ankle"], 400.0, 40.0),
    ][:n]


def controller(robot, refs, backend="proxqp", config="default", n_tasks=4, **kwargs):
    limits, mu = CONFIGS[config]
    kwargs.setdefault("on_infeasible", "raise")
    return HQPController(
        robot,
        stack(n_tasks),
        lambda t, s: refs,
        backend=backend,
        limits=limits,
        friction=mu,
        max_iter=MAX_ITER,
        verify=True,
        **kwargs,
    )


# ----------------------------------------------------------------------------- references
def feasibility_margin(problem: WholeBodyProblem) -> float:
    """Largest s such that every finite hard row holds with margin s |row| (LP); < 0 if none."""
    rows, rhs = [], []
    for i in range(problem.C.shape[0]):
        row = problem.C[i]
        for sign, bound in ((1.0, problem.upper[i]), (-1.0, -problem.lower[i])):
            if np.isfinite(bound):
                rows.append(sign * row)
                rhs.append(bound)
    G, h = np.array(rows), np.array(rhs)
    norms = np.linalg.norm(G, axis=1)
    zero = norms < 1e-12
    if np.any(h[zero] < 0):
        return -1.0
    G, h, norms = G[~zero], h[~zero], norms[~zero]
    d = G.shape[1]
    res = linprog(
        np.r_[np.zeros(d), -1.0],
        A_ub=np.hstack([G, norms[:, None]]),
        b_ub=h,
        bounds=[(None, None)] * d + [(None, 1.0)],
        method="highs",
    )
    return float(-res.fun) if res.status == 0 else -1.0


def one_sided(C, lower, upper):
    rows, rhs = [], []
    for i in range(C.shape[0]):
        if np.isfinite(upper[i]):
            rows.append(C[i])
            rhs.append(upper[i])
        if np.isfinite(lower[i]):
            rows.append(-C[i])
            rhs.append(-lower[i])
    G, h = np.array(rows), np.array(rhs)
    norms = np.linalg.norm(G, axis=1)
    keep = norms > 1e-12
    return G[keep] / norms[keep, None], h[keep] / norms[keep]


def independent_hierarchy(problem: WholeBodyProblem) -> tuple[np.ndarray, list[float]]:
    """Sequential lexicographic solve: level k minimizes |T_k y - t_k| over the optimal set of
    the levels above, parametrized y = y_{k-1} + Z_{k-1} w with Z from scipy's null_space;
    each small QP is solved by quadprog."""
    d = problem.C.shape[1]
    G, h = one_sided(problem.C, problem.lower, problem.upper)
    y, Z = np.zeros(d), np.eye(d)
    residuals = []
    for k, (_, T, t) in enumerate(problem.blocks):
        if Z.shape[1]:
            A = T @ Z
            r = t - T @ y
            H = A.T @ A
            scale = max(float(np.abs(H).max()), 1e-12)
            H = H / scale + 1e-12 * np.eye(Z.shape[1])
            g = -(A.T @ r) / scale
            hz = h - G @ y
            if k:  # y (w = 0) is feasible: absorb the previous solve's round-off
                hz = np.maximum(hz, 0.0) + 1e-12
            w = qpsolvers.solve_qp(H, g, G @ Z, hz, solver="quadprog")
            assert w is not None, f"independent solve failed at level {k}"
            y = y + Z @ w
            Z = Z @ sla.null_space(A, rcond=1e-9)
        residuals.append(float(np.linalg.norm(T @ y - t)))
    return y, residuals


def independent_relaxation(problem: WholeBodyProblem, n_joint_rows: int = 2) -> float:
    """max |s| of the documented two-stage relaxation (quadprog): first min |s_j|^2 with
    slack on the last (joint-limit) rows only; if that is infeasible, min sum w_i s_i^2 with
    w = 1e4 on the physical rows and 1 on the joint rows."""
    d, p = problem.C.shape[1], problem.C.shape[0]
    j = n_joint_rows
    sel = np.zeros((p, j))
    sel[p - j :, :] = np.eye(j)
    H1 = np.zeros((d + j, d + j))
    H1[d:, d:] = np.eye(j)
    H1 += 1e-10 * np.eye(d + j)
    G1, h1 = one_sided(np.hstack([problem.C, sel]), problem.lower, problem.upper)
    z = qpsolvers.solve_qp(H1, np.zeros(d + j), G1, h1, solver="quadprog")
    if z is not None:
        return float(np.abs(z[d:]).max())
    H = np.zeros((d + p, d + p))
    weights = np.full(p, 1e4)
    weights[p - j :] = 1.0
    H[d:, d:] = np.diag(weights)
    H += 1e-10 * np.eye(d + p)
    G, h = one_sided(np.hstack([problem.C, np.eye(p)]), problem.lower, problem.upper)
    z = qpsolvers.solve_qp(H, np.zeros(d + p), G, h, solver="quadprog")
    return float(np.abs(z[d:]).max())


# ----------------------------------------------------------------------------- cases
@dataclass
class Case:
    index: int
    phase: str
    near_limit: bool
    q: np.ndarray
    v: np.ndarray
    contact: object
    refs: dict
    problems: dict  # config -> WholeBodyProblem
    margins: dict  # config -> LP margin
    reference: dict  # config -> (y, residuals) of the independent solve (feasible only)

    @property
    def state(self) -> RobotState:
        return RobotState(self.q, self.v, self.contact)


@pytest.fixture(scope="module")
def cases(robot) -> list[Case]:
    rng = np.random.default_rng(SEED)
    out = []
    for i in range(N_STATES):
        phase = PHASES[i % 3]
        near = i % 4 == 0  # a quarter of the states, in every phase
        q, v, contact = sample_state(robot, rng, phase, near)
        refs = sample_refs(robot, q, rng)
        problems, margins, reference = {}, {}, {}
        for config in CONFIGS:
            ctl = controller(robot, refs, "qpsolvers:quadprog", config)
            terms = compute_terms(robot, ctl.data, q, v)
            ext = ctl.forces.compute(ctl.data, q, 0.0)
            problem = ctl.assemble(RobotState(q, v, contact), terms, ext.total, refs)
            problems[config] = problem
            margins[config] = feasibility_margin(problem)
            if margins[config] > 1e-6:
                reference[config] = independent_hierarchy(problem)
        out.append(Case(i, phase, near, q, v, contact, refs, problems, margins, reference))
    return out


def feasible(cases, config):
    return [c for c in cases if config in c.reference]


def test_sample_covers_the_required_situations(cases):
    """>= 30 feasible states per limit set, all three phases, near-limit states, conflicts,
    and states where torque and friction rows are active (checked on the independent
    solution)."""
    for config in CONFIGS:
        ok = feasible(cases, config)
        assert len(ok) >= 30, (config, len(ok))
        assert {c.phase for c in ok} == set(PHASES)
        assert sum(c.near_limit for c in ok) >= 3
    active = {"tau": 0, "friction": 0, "qddot": 0}
    for config in CONFIGS:
        for c in feasible(cases, config):
            y, residuals = c.reference[config]
            p = c.problems[config]
            cy = p.C @ y
            on = (np.abs(cy - p.upper) < 1e-7) | (np.abs(cy - p.lower) < 1e-7)
            for key in active:
                active[key] += int(
                    any(on[i] for i, n in enumerate(p.row_names) if n.startswith(key))
                )
            # conflict: the com_z and posture levels cannot be met
            assert residuals[2] + residuals[3] > 1e-3
    assert all(n >= 3 for n in active.values()), active


# ----------------------------------------------------------------------------- physics
def check_command(robot, case: Case, config: str, ctl: HQPController, cmd) -> dict:
    """Independent checks of one command; returns the measured numbers."""
    limits, mu = CONFIGS[config]
    friction = robot.params.contact.friction_coefficient if mu is None else mu
    assert ctl.mu == friction
    q, v = case.q, case.v
    data = robot.model.createData()
    terms = compute_terms(robot, data, q, v)
    ext = ctl.forces.compute(data, q, 0.0).total
    cons = contact_constraints(robot, data, q, v, case.contact, friction)
    qdd, tau, f = cmd.qddot, cmd.tau, cmd.forces
    assert f.shape == (cons.size,)
    # equation of motion and contact accelerations
    generalized = robot.selection.T @ tau + cons.force_map.T @ f + ext
    eom = terms.mass_matrix @ qdd + terms.bias - generalized
    eom_res = float(np.abs(eom).max() / (1.0 + np.abs(ext - terms.bias).max()))
    assert eom_res <= 1e-8
    target = cons.desired_acceleration(*ctl.baumgarte)
    contact_res = float(np.abs(cons.jacobian @ qdd - target).max(initial=0.0))
    assert contact_res <= 1e-8 * (1.0 + np.abs(target).max(initial=0.0))
    assert cmd.info["eom_residual"] <= 1e-8
    # forces recomputed from the torques
    real = constrained_dynamics(
        robot, terms, cons, robot.selection.T @ tau + ext, baumgarte=ctl.baumgarte
    )
    force_err = float(np.abs(real.forces - f).max(initial=0.0))
    assert force_err <= 1e-7 * (1.0 + np.abs(f).max(initial=0.0))
    np.testing.assert_allclose(real.acceleration, qdd, atol=1e-7 * (1 + np.abs(qdd).max()))
    # torque envelope
    tol = 1e-7
    bounds = ActuatorModel(robot, torque_scale=limits.torque_scale).bounds(v)
    tau_viol = float(np.maximum(0, np.maximum(bounds.lower - tau, tau - bounds.upper)).max())
    assert tau_viol <= tol * (1 + np.abs(tau).max())
    # unilateral contact and friction pyramid
    viol = [tau_viol]
    for k, kind in enumerate(cons.kinds):
        if kind.axis == "z":
            viol.append(max(0.0, limits.min_normal_force - f[k]))
        elif kind.axis == "stop":
            viol.append(max(0.0, -f[k]))
    for foot in range(len(robot.feet)):
        fn, ft = foot_tangential_force(cons, f, foot)
        viol.append(max(0.0, float(np.abs(ft).max()) - friction * fn))
    # joint position / speed limits as acceleration bounds (definition in Limits)
    act_q = np.array([robot.feet[0].hip_q, robot.feet[0].ankle_q])
    act_v = robot.actuated_v
    lo_q, hi_q = robot.model.lowerPositionLimit[act_q], robot.model.upperPositionLimit[act_q]
    vmax = robot.model.velocityLimit[act_v]
    hz, vh = limits.horizon, limits.speed_horizon
    lo = np.maximum(2 * (lo_q - q[act_q] - hz * v[act_v]) / hz**2, (-vmax - v[act_v]) / vh)
    hi = np.minimum(2 * (hi_q - q[act_q] - hz * v[act_v]) / hz**2, (vmax - v[act_v]) / vh)
    crossed = lo > hi
    lo, hi = np.where(crossed, 0.5 * (lo + hi), lo), np.where(crossed, 0.5 * (lo + hi), hi)
    acc = qdd[act_v]
    acc_viol = np.maximum(0, np.maximum(lo - acc, acc - hi)).max()
    viol.append(float(acc_viol / (1 + np.abs(acc).max())))
    max_viol = max(viol)
    assert max_viol <= 1e-6, viol
    # the reduced problem's own rows
    problem = case.problems[config]
    x = np.zeros(problem.A_in.shape[1])
    nv, na = robot.nv, len(robot.actuated_v)
    x[:nv], x[nv : nv + na], x[nv + na : nv + na + f.size] = qdd, tau, f
    ax = problem.A_in @ x
    row_viol = np.maximum(0, np.maximum(problem.l_in - ax, ax - problem.u_in))
    # x = x_p + Z0 tau (Z0's torque rows are the identity): a row's round-off scales with
    # |C_i| |tau| + |A_in,i x_p|, up to ~5e3 * |tau| for the joint-acceleration rows
    scale = (
        1
        + np.linalg.norm(problem.C, axis=1) * np.linalg.norm(tau)
        + np.abs(problem.A_in @ problem.x_p)
    )
    assert (row_viol <= 1e-7 * scale).all(), row_viol / scale
    eq = problem.A_eq @ x - problem.b_eq
    assert np.abs(eq).max() <= 1e-8 * (1 + np.abs(problem.b_eq).max())
    assert cmd.info["max_violation"] == pytest.approx(float(row_viol.max()), abs=1e-9)
    assert not cmd.info["relaxed"]
    return {
        "eom": eom_res,
        "violation": max(max_viol, float((row_viol / scale).max())),
        "force": force_err,
    }


def check_levels(backend: str, cmd) -> None:
    for lr in cmd.info["levels"]:
        assert lr.status in OK_STATUS[backend], (lr.name, lr.status)
        assert lr.iterations <= (10_000 if backend == "daqp-native" else MAX_ITER)
        assert np.isfinite(lr.residual) and lr.residual >= 0


@pytest.mark.parametrize("backend", ["proxqp", "qpsolvers:quadprog", "daqp-native"])
@pytest.mark.parametrize("config", list(CONFIGS))
def test_commands_satisfy_physics_and_limits(robot, cases, backend, config):
    """Whenever the controller returns, its output satisfies the EOM, the contact rows and
    every hard inequality (checked from the physics and from the problem rows)."""
    checked, failures = 0, []
    worst = {"eom": 0.0, "violation": 0.0, "force": 0.0}
    for case in feasible(cases, config):
        ctl = controller(robot, case.refs, backend, config)
        try:
            cmd = ctl.compute(case.state, 0.0)
        except QPError as exc:  # solver failures on feasible states: see the robustness test
            failures.append((case.index, str(exc)[:60]))
            continue
        for key, value in check_command(robot, case, config, ctl, cmd).items():
            worst[key] = max(worst[key], value)
        checked += 1
    print(
        f"{backend} [{config}]: {checked} states checked, worst {worst}, "
        f"{len(failures)} solver failures"
    )
    assert checked >= 30


STATUS_BUGS: dict[str, str] = {}
"""Back-ends whose levels do not all end solved (none since ProxQP's settings were tuned:
primal-dual LDLT, mu_in 1e-3, eps_primal_inf 1e-12, equality-constrained cold start)."""


@pytest.mark.parametrize(
    "backend",
    [
        pytest.param(b, marks=pytest.mark.xfail(strict=True, reason=STATUS_BUGS[b]))
        if b in STATUS_BUGS
        else b
        for b in ("proxqp", "qpsolvers:quadprog", "daqp-native")
    ],
)
def test_level_statuses_and_iterations(robot, cases, backend):
    """Every level ends SOLVED (or found / exitflag 1-2), UNCONSTRAINED or skipped, within
    the iteration cap, on every feasible state of every limit set."""
    bad = []
    for config in CONFIGS:
        for case in feasible(cases, config):
            cmd = controller(robot, case.refs, backend, config).compute(case.state, 0.0)
            assert (
                "failed_levels" not in cmd.info
                or not cmd.info["failed_levels"]
                or bad.append((config, case.index, cmd.info["failed_levels"])) is None
            )
            try:
                check_levels(backend, cmd)
            except AssertionError as exc:
                bad.append((config, case.index, str(exc)[:80]))
    assert not bad, bad[:4]


@pytest.mark.parametrize("dim", [1, 2])
def test_proxqp_alone_solves_every_level(robot, cases, dim):
    """With the shortcut off every level of dimension ``dim`` goes through ProxQP and ends
    PROXQP_SOLVED (no quadprog fallback, no kept levels).

    It used to fail on about one in five one-variable levels (45 of 235): 44 whose feasible
    set, the levels above being at a vertex of the hard rows, was a sliver 1e-11-1e-9 wide
    (ProxQP reached max_iter), one feasible on a 1.5e-3 interval (PRIMAL_INFEASIBLE). From
    its equality-constrained start ProxQP stalls there; the level solver's second cold
    attempt from x = 0 solves all of them.
    """
    bad, solved = [], 0
    for config in CONFIGS:
        for case in feasible(cases, config):
            ctl = controller(robot, case.refs, "proxqp", config, shortcut=False)
            for lr in ctl.compute(case.state, 0.0).info["levels"]:
                if lr.dim != dim:
                    continue
                if lr.status == "PROXQP_SOLVED":
                    solved += 1
                else:
                    bad.append((config, case.index, lr.name, lr.status))
    assert solved >= 30
    assert not bad, bad[:4]


ROBUST_BUGS = {}


@pytest.mark.parametrize(
    "backend",
    [
        pytest.param(b, marks=pytest.mark.xfail(strict=True, reason=ROBUST_BUGS[b]))
        if b in ROBUST_BUGS
        else b
        for b in (
            "qpsolvers:quadprog",
            "qpsolvers:daqp",
            "daqp-native",
            "weighted",
            "qpsolvers:osqp",
        )
    ],
)
def test_no_solver_failure_on_feasible_states(robot, cases, backend):
    failures = []
    for config in CONFIGS:
        for case in feasible(cases, config):
            try:
                controller(robot, case.refs, backend, config).compute(case.state, 0.0)
            except QPError as exc:
                failures.append((config, case.index, type(exc).__name__, str(exc)[:70]))
    assert not failures, failures[:5]


# ----------------------------------------------------------------------------- optimality
def level_gaps(problem: WholeBodyProblem, residuals, reference) -> list[float]:
    """|r_k - r_k,ref| / (1 + |t_k|) per level."""
    return [
        abs(r - r0) / (1.0 + float(np.linalg.norm(t)))
        for r, r0, (_, _, t) in zip(residuals, reference, problem.blocks, strict=True)
    ]


OPTIMALITY_BUGS = {
    "qpsolvers:daqp": "BUG: DAQP (dense) refuses the near-singular level Hessians "
    "(false 'infeasible')",
}


@pytest.mark.parametrize(
    "backend",
    [
        pytest.param(b, marks=pytest.mark.xfail(strict=True, reason=OPTIMALITY_BUGS[b]))
        if b in OPTIMALITY_BUGS
        else b
        for b in ("qpsolvers:quadprog", "proxqp", "daqp-native", "qpsolvers:daqp")
    ],
)
def test_level_residuals_match_independent_solve(robot, cases, backend):
    """Each level's residual equals the independent sequential solve's (1e-6 relative)."""
    worst, where = worst_level_gap(robot, cases, backend)
    print(f"{backend} vs independent solve: worst level residual gap {worst:.2e} at {where}")
    assert worst < 1e-6, (worst, where)


@pytest.mark.parametrize("backend", ["qpsolvers:quadprog", "proxqp"])
def test_level_residuals_match_independent_solve_without_shortcut(robot, cases, backend):
    """Every level through the solver (no closed-form shortcut, no interval): each level's
    residual still equals the independent sequential solve's (1e-6 relative)."""
    worst, where = worst_level_gap(robot, cases, backend, shortcut=False)
    print(f"{backend}, no shortcut: worst level residual gap {worst:.2e} at {where}")
    assert worst < 1e-6, (worst, where)


def worst_level_gap(robot, cases, backend, **kwargs) -> tuple[float, tuple | None]:
    """The largest relative gap between a level's residual and the independent solve's, over
    every feasible case and limit set, and where (config, case, level)."""
    worst, where = 0.0, None
    for config in CONFIGS:
        for case in feasible(cases, config):
            problem = case.problems[config]
            ctl = controller(robot, case.refs, backend, config, **kwargs)
            _, results, _ = ctl.solve(problem)
            gaps = level_gaps(problem, [lr.residual for lr in results], case.reference[config][1])
            if max(gaps) > worst:
                worst, where = max(gaps), (config, case.index, int(np.argmax(gaps)))
    return worst, where


def test_daqp_native_agrees_with_independent_solve_loosely(robot, cases):
    """Guard against gross errors of the DAQP hierarchical path at its present accuracy."""
    worst = 0.0
    for config in CONFIGS:
        for case in feasible(cases, config):
            problem = case.problems[config]
            _, results, info = controller(robot, case.refs, "daqp-native", config).solve(problem)
            worst = max(
                worst,
                *level_gaps(problem, [lr.residual for lr in results], case.reference[config][1]),
            )
            assert not info["relaxed"]
    print(f"daqp-native vs independent solve: worst level residual gap {worst:.2e}")
    assert worst < 1e-3


@pytest.mark.parametrize("backend", ["qpsolvers:quadprog", "proxqp"])
def test_strict_priority_adding_lower_levels(robot, cases, backend):
    """Stacks [t1], [t1, t2], [t1, t2, t3], [t1..t4]: a level's optimum never changes when
    lower levels are added, and lower levels never change the final residual of higher ones."""
    worst = 0.0
    for config in ("default", "torque_scale=0.05+friction=0.05"):
        for case in feasible(cases, config)[:20]:
            optimum = {}
            for n in (1, 2, 3, 4):
                cmd = controller(robot, case.refs, backend, config, n_tasks=n).compute(
                    case.state, 0.0
                )
                levels = cmd.info["levels"]
                assert [lr.name for lr in levels] == [t.name for t in stack(n)] + ["regularization"]
                for k, lr in enumerate(levels[:n]):
                    scale = 1.0 + lr.optimal_residual
                    if k in optimum:  # adding a lower level: same optimum
                        assert lr.optimal_residual <= optimum[k] + 1e-9 * scale
                        worst = max(worst, abs(lr.optimal_residual - optimum[k]) / scale)
                    optimum.setdefault(k, lr.optimal_residual)
                    # strictness: the final residual equals the level's optimum
                    assert lr.residual == pytest.approx(lr.optimal_residual, rel=1e-9, abs=1e-9)
    print(f"{backend}: largest change of a level's optimum when adding lower levels {worst:.1e}")


def test_shortcut_is_exact(robot, cases):
    """Skipping the solver for levels whose unconstrained optimum is feasible changes
    nothing (quadprog, both ways)."""
    for config in CONFIGS:
        for case in feasible(cases, config)[:15]:
            a = controller(robot, case.refs, "qpsolvers:quadprog", config, shortcut=True).compute(
                case.state, 0.0
            )
            b = controller(robot, case.refs, "qpsolvers:quadprog", config, shortcut=False).compute(
                case.state, 0.0
            )
            np.testing.assert_allclose(a.tau, b.tau, rtol=1e-6, atol=1e-9)


# ----------------------------------------------------------------------------- back-ends
TAU_BUGS = {
    "qpsolvers:daqp": "found with the crouched start (2026-12-16): qpsolvers' daqp differs from "
    "the reference torques by 2.1e-5 N m on the replayed cases (bound 1e-5)",
}


@pytest.mark.parametrize(
    "backend",
    [
        pytest.param(b, marks=pytest.mark.xfail(strict=True, reason=TAU_BUGS[b]))
        if b in TAU_BUGS
        else b
        for b in (
            "qpsolvers:quadprog",
            "proxqp",
            "qpsolvers:daqp",
            "qpsolvers:osqp",
            "qpsolvers:proxqp",
            "daqp-native",
        )
    ],
)
def test_backends_agree_on_torques(robot, cases, backend):
    """Same states, same stack: tau equals the independent hierarchy's (y = tau, since Z0's
    torque rows are the identity) to 1e-5 relative (OSQP 1e-3), and no back-end fails."""
    tol = 1e-3 if backend == "qpsolvers:osqp" else 1e-5
    worst, where, failures = 0.0, None, []
    for config in CONFIGS:
        for case in feasible(cases, config):
            problem = case.problems[config]
            ref = case.reference[config][0]
            np.testing.assert_array_equal(problem.Z0[robot.nv : robot.nv + 2], np.eye(2))
            try:
                cmd = controller(robot, case.refs, backend, config).compute(case.state, 0.0)
            except QPError as exc:
                failures.append((config, case.index, str(exc)[:50]))
                continue
            rel = float(np.abs(cmd.tau - ref).max() / (1e-3 + np.abs(ref).max()))
            if rel > worst:
                worst, where = rel, (config, case.index)
    print(
        f"{backend}: worst relative tau difference to the independent solve {worst:.2e} "
        f"at {where}, {len(failures)} failures"
    )
    assert not failures, failures[:3]
    assert worst < tol


def test_weighted_differs_from_strict_on_conflicting_stack(robot, cases):
    """The weighted QP trades the top level against the others: its tau differs measurably
    and its top-level residual is larger than the strict hierarchy's."""
    diffs, larger = [], 0
    for case in feasible(cases, "default")[:24]:
        strict = controller(robot, case.refs, "qpsolvers:quadprog").compute(case.state, 0.0)
        wctl = controller(robot, case.refs, "weighted")
        try:
            weighted = wctl.compute(case.state, 0.0)
        except QPError:  # see test_no_solver_failure_on_feasible_states[weighted]
            continue
        r_strict = strict.info["levels"][0].residual
        r_weighted = weighted.info["levels"][0].residual
        assert r_strict <= r_weighted + 1e-7 * (1 + r_weighted)
        larger += r_weighted > r_strict + 1e-6 * (1 + r_strict)
        diffs.append(
            float(np.abs(weighted.tau - strict.tau).max() / (1e-3 + np.abs(strict.tau).max()))
        )
        check_command(robot, case, "default", wctl, weighted)  # weighted is physical too
    assert len(diffs) >= 15
    print(
        f"weighted vs strict: relative tau difference median {np.median(diffs):.2e}, "
        f"max {max(diffs):.2e}; top level worse in {larger}/{len(diffs)} states"
    )
    assert max(diffs) < 0.1  # close (weights 1, 1e-3, 1e-6, ... make it nearly strict) ...
    assert np.median(diffs) > 1e-6 and max(diffs) > 1e-3  # ... but measurably not equal,
    assert larger >= len(diffs) // 2  # and the top level pays for it


def test_default_proxqp_top_level_beats_weighted(robot, cases):
    """The shipped back-end must keep the strict top level at least as good as weighted."""
    worse = []
    for config in CONFIGS:
        for case in feasible(cases, config):
            strict = controller(robot, case.refs, "proxqp", config).compute(case.state, 0.0)
            try:
                weighted = controller(robot, case.refs, "weighted", config).compute(case.state, 0.0)
            except QPError:
                continue
            r_s, r_w = strict.info["levels"][0].residual, weighted.info["levels"][0].residual
            if r_s > r_w + 1e-6 * (1 + r_w):
                worse.append((config, case.index, r_s, r_w))
    assert not worse, worse[:3]


# ----------------------------------------------------------------------------- infeasible
def infeasible_cases(robot):
    """Hard sets that cannot hold: a normal force floor of 1 kN (no torque can press the
    foot that hard), and a joint 1 mrad from its limit moving at 3 rad/s toward it with
    0.01 % of the stall torque (no braking possible)."""
    q = robot.q0.copy()
    v = np.zeros(robot.nv)
    refs = sample_refs(robot, q, np.random.default_rng(1))
    out = [
        (
            "min_normal_force=1e3",
            q,
            v,
            initial_contact(robot, q, "FLAT"),
            Limits(min_normal_force=1e3),
            refs,
        )
    ]
    q2 = q.copy()
    q2[4] = robot.model.lowerPositionLimit[4] + 1e-3  # 1 mrad from the straight leg
    v2 = v.copy()
    v2[4] = -3.0  # extending toward it
    out.append(
        (
            "torque_scale=1e-4 at the ankle limit",
            q2,
            v2,
            initial_contact(robot, q2, "FLAT"),
            Limits(torque_scale=1e-4),
            refs,
        )
    )
    return out


def relaxed_controller(robot, limits, refs, backend, policy):
    return HQPController(
        robot,
        stack(),
        lambda t, s: refs,
        backend=backend,
        limits=limits,
        on_infeasible=policy,
        verify=True,
    )


@pytest.mark.parametrize("backend", ["proxqp", "qpsolvers:quadprog", "weighted", "daqp-native"])
def test_infeasible_stack_raises(robot, backend):
    for label_, q, v, contact, limits, refs in infeasible_cases(robot):
        ctl = relaxed_controller(robot, limits, refs, backend, "raise")
        terms = compute_terms(robot, ctl.data, q, v)
        ext = ctl.forces.compute(ctl.data, q, 0.0)
        assert (
            feasibility_margin(ctl.assemble(RobotState(q, v, contact), terms, ext.total, refs)) < 0
        ), label_
        with pytest.raises(InfeasibleStackError) as info:
            ctl.compute(RobotState(q, v, contact), 0.0)
        assert info.value.level == "hard", label_
        assert "hard" in str(info.value)
        assert isinstance(info.value, QPError) and isinstance(info.value, RavenError)


RELAX_BUG = (
    "BUG: _relax returns bounds lo - s, hi - s that leave a degenerate (vertex) "
    "feasible set; ProxQP then fails the first level (MAX_ITER) or the weighted QP, "
    "and 'relax' raises QPError for the 1 kN normal-force floor"
)


@pytest.mark.parametrize("backend", ["qpsolvers:quadprog", "proxqp", "weighted"])
def test_infeasible_stack_relaxes(robot, backend):
    """'relax' returns, flags the relaxation, keeps the EOM, and its final solution violates
    the (row-normalized) hard rows by exactly the minimal relaxation an independent solve
    finds: the weighted-L2-minimal violation vector is unique and the solution stays inside
    it."""
    for label_, q, v, contact, limits, refs in infeasible_cases(robot):
        ctl = relaxed_controller(robot, limits, refs, backend, "relax")
        cmd = ctl.compute(RobotState(q, v, contact), 0.0)
        assert cmd.info["relaxed"] is True, label_
        assert cmd.info["hard_violation"] > 0.0
        assert cmd.info["eom_residual"] <= 1e-8
        terms = compute_terms(robot, ctl.data, q, v)
        problem = ctl.assemble(
            RobotState(q, v, contact),
            terms,
            ctl.forces.compute(ctl.data, q, 0.0).total,
            refs,
        )
        expected = independent_relaxation(problem)
        cy = problem.C @ cmd.tau  # y = tau
        row_viol = np.maximum(0, np.maximum(problem.lower - cy, cy - problem.upper))
        assert row_viol.max() == pytest.approx(expected, rel=1e-4), label_
        # in physical units the final violation is what verify() reports
        x = problem.x_p + problem.Z0 @ cmd.tau
        ax = problem.A_in @ x
        phys = np.maximum(0, np.maximum(problem.l_in - ax, ax - problem.u_in)).max()
        assert cmd.info["max_violation"] == pytest.approx(phys, rel=1e-9)


def test_relaxed_violation_is_reported_in_physical_units(robot):
    for label_, q, v, contact, limits, refs in infeasible_cases(robot):
        ctl = relaxed_controller(robot, limits, refs, "qpsolvers:quadprog", "relax")
        cmd = ctl.compute(RobotState(q, v, contact), 0.0)
        assert cmd.info["hard_violation"] == pytest.approx(cmd.info["max_violation"], rel=1e-6), (
            label_
        )


# ----------------------------------------------------------------------------- phase change
def test_proxqp_controller_survives_flat_to_pivot(robot):
    refs = sample_refs(robot, robot.q0, np.random.default_rng(5))
    refs["pitch"] = constant_reference(robot.q0[2])
    ctl = controller(robot, refs, "proxqp", on_infeasible="relax")
    v = np.zeros(robot.nv)
    ctl.compute(RobotState(robot.q0, v, initial_contact(robot, robot.q0, "FLAT")), 0.0)
    pivot = RobotState(robot.q0, v, initial_contact(robot, robot.q0, "PIVOT"))
    cmd = ctl.compute(pivot, 0.001)
    fresh = controller(robot, refs, "qpsolvers:quadprog", on_infeasible="relax").compute(
        pivot, 0.001
    )
    np.testing.assert_allclose(cmd.tau, fresh.tau, rtol=1e-5)


@pytest.mark.parametrize("backend", ["proxqp", "qpsolvers:quadprog", "weighted", "daqp-native"])
def test_a_joint_back_driven_beyond_twice_its_no_load_speed_gets_the_one_torque_it_can(
    robot, backend
):
    """The ankle spun backward at 3 w0 (as a 1 kN push or a fall does): the envelope is the
    single braking torque -tau_s (1 + w / w0) = 2 tau_s; the HQP plans it (the torque row a
    point, not an empty interval it used to refuse with a QPError) and the simulator's
    saturation delivers the same."""
    refs = sample_refs(robot, robot.q0, np.random.default_rng(5))
    v = np.zeros(robot.nv)
    v[robot.actuated_v[1]] = -3.0 * robot.speed_limit[1]
    state = RobotState(robot.q0, v, initial_contact(robot, robot.q0, "FLAT"))
    actuator = ActuatorModel(robot)
    braking = 2.0 * actuator.stall_torque[1]
    # The envelope alone (with the contact's unilateral rows): planned exactly.
    exact = Limits(joint_speed=False, joint_position=False, friction=False)
    ctl = HQPController(
        robot, stack(), lambda t, s: refs, backend=backend, limits=exact, verify=True
    )
    cmd = ctl.compute(state, 0.0)
    assert not cmd.info["relaxed"]
    assert cmd.tau[1] == pytest.approx(braking, rel=1e-6)
    assert cmd.info["eom_residual"] <= 1e-8
    # With every limit the state is beyond control (the speed and position look-aheads ask
    # 1e6 rad/s^2, the braking torque exceeds the foot's friction): relaxed, not refused.
    ctl = HQPController(
        robot,
        stack(),
        lambda t, s: refs,
        backend=backend,
        limits=Limits(),
        on_infeasible="relax",
        verify=True,
    )
    cmd = ctl.compute(state, 0.0)
    assert cmd.info["relaxed"] and cmd.info["eom_residual"] <= 1e-8
    assert actuator.saturate(cmd.tau, v)[1] == pytest.approx(braking, rel=1e-12)


def test_backend_names_are_validated(robot):
    from raven_wbc.exceptions import UnknownNameError

    with pytest.raises(UnknownNameError) as info:
        HQPController(robot, stack(), lambda t, s: {}, backend="cvxpy")
    for name in BACKENDS:
        assert name in str(info.value)
    with pytest.raises(UnknownNameError, match="relax"):
        HQPController(robot, stack(), lambda t, s: {}, on_infeasible="ignore")
