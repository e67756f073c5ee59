"""QP layer: input validation, level solvers against independent solutions, solver pitfalls.

Independent references: closed-form KKT solutions of small QPs, and quadprog / scipy SLSQP
called directly. The two ProxQP regressions use the exact data of level QPs captured from the
HQP controller on the planar RAVEN (its first level, pitch, at the paper's initial pose):

* ``_FLAT_*`` then ``_PIVOT_*``: the same level after a FLAT -> PIVOT contact change (same
  shape, so the persistent ProxQP problem is ``update``-d, not re-``init``-ed);
* ``_VERTEX_*``: a level whose optimum sits on a vertex of the torque / friction polytope.
"""

from __future__ import annotations

import numpy as np
import proxsuite
import pytest
import qpsolvers
from scipy.optimize import minimize

from raven_wbc.controllers.qp import (
    QPSOLVERS_BACKENDS,
    ProxQPLevelSolver,
    QPSolversLevelSolver,
    check_qp,
    make_level_solver,
)
from raven_wbc.exceptions import QPError, RavenError, UnknownNameError

SEED = 9_090

# Level QPs captured from HQPController (see the module docstring).
INF = np.inf
_FLAT_H = np.array(
    [[1.0000000001, -0.09493613808374116], [-0.09493613808374116, 0.009012870414255166]]
)
_FLAT_g = np.array([-0.039487289989241746, 0.003748770814971384])
_FLAT_C = np.array(
    [
        [1.0, 0.0],
        [0.0, 1.0],
        [0.23517549072182126, 0.9719529250759784],
        [-0.509790971613929, 0.860298300161593],
        [-6.776296369807685e-17, 5.951355942178924e-16],
        [0.0, 0.0],
        [0.7042091452937017, -0.7099925912886093],
        [0.3621611567067446, -0.9321154952970327],
        [0.6736372615661173, -0.7390621352969604],
        [-0.4907356224986696, 0.8713085267635359],
    ]
)
_FLAT_l = np.array(
    [
        -7.021858736081777,
        -7.021858736081777,
        -INF,
        0.0992719695235365,
        -5.256550000016606,
        -INF,
        -INF,
        -INF,
        -2.53262002360399,
        -1.4898675575497902,
    ]
)
_FLAT_u = np.array(
    [
        7.021858736081777,
        7.021858736081777,
        INF,
        INF,
        INF,
        INF,
        0.2150103462959931,
        0.05611708549436987,
        1.7071407496696118,
        0.6215262720483489,
    ]
)
_PIVOT_H = np.array(
    [[1.0000000001, -0.1463789836113468], [-0.1463789836113468, 0.02142680694309094]]
)
_PIVOT_g = np.array([-0.032967377251202426, 0.004825731174362848])
_PIVOT_C = np.array(
    [
        [1.0, 0.0],
        [0.0, 1.0],
        [0.996362502029579, -0.08521598763939314],
        [-0.5032677595566991, 0.8641305238161539],
        [-0.503439802343241, 0.8640303035291056],
        [0.0, 0.0],
        [0.689698077552165, -0.7240970665738455],
        [0.1827534411626733, -0.9831587764665489],
        [0.8058801469581625, -0.5920787014736222],
        [-0.553476517626957, 0.8328647816035547],
    ]
)
_PIVOT_l = np.array(
    [
        -7.021858736081777,
        -7.021858736081777,
        -INF,
        -0.19505132151356044,
        0.12640930433933145,
        -INF,
        -INF,
        -INF,
        -3.79836387812664,
        -3.8954120727136607,
    ]
)
_PIVOT_u = np.array(
    [
        7.021858736081777,
        7.021858736081777,
        INF,
        INF,
        INF,
        INF,
        0.1626081059307557,
        0.2231328689340309,
        3.0616702504106708,
        0.9141695654581378,
    ]
)
_VERTEX_H = np.array(
    [[1.0000000001, -0.251118514802933], [-0.251118514802933, 0.06306050857683089]]
)
_VERTEX_g = np.array([-0.6687107212580491, 0.16792564315511943])
_VERTEX_C = np.array(
    [
        [1.0, 0.0],
        [0.0, 1.0],
        [0.10945312116038942, 0.9939919588549241],
        [-0.017612544310627365, -0.999844887111449],
        [0.0, 0.0],
        [0.0, 0.0],
        [0.10685597378908232, 0.9942745098138577],
        [-0.11220525778643167, -0.9936850507706557],
        [0.4771046742822637, -0.8788464767967242],
        [-0.45442955277896097, 0.8907826791990926],
    ]
)
_VERTEX_l = np.array(
    [
        -0.35061718286032334,
        -0.3510929368040889,
        -INF,
        0.0981130052139372,
        -INF,
        -INF,
        -INF,
        -INF,
        -0.15015221408952273,
        -0.25654931529099495,
    ]
)
_VERTEX_u = np.array(
    [
        0.3510929368040889,
        0.3489810177941449,
        INF,
        INF,
        INF,
        INF,
        -0.20137937214416296,
        0.20754934880516937,
        0.32156973445396536,
        -0.07361259099136258,
    ]
)


# ----------------------------------------------------------------------------- helpers
def reference_solve(H, g, C, lower, upper):
    """quadprog on the one-sided form (independent of the level solvers' conversion)."""
    rows, rhs = [], []
    for i in range(C.shape[0]):
        if np.isfinite(upper[i]):
            rows.append(C[i])
            rhs.append(upper[i])
        if np.isfinite(lower[i]):
            rows.append(-C[i])
            rhs.append(-lower[i])
    G = np.array(rows) if rows else None
    h = np.array(rhs) if rows else None
    return qpsolvers.solve_qp(H, g, G, h, solver="quadprog")


def objective(H, g, x):
    return 0.5 * x @ H @ x + g @ x


def slsqp_solve(H, g, C, lower, upper):
    """scipy SLSQP on the same QP (a second, unrelated algorithm)."""
    cons = [
        {"type": "ineq", "fun": (lambda x, i=i: upper[i] - C[i] @ x)}
        for i in range(C.shape[0])
        if np.isfinite(upper[i])
    ]
    cons += [
        {"type": "ineq", "fun": (lambda x, i=i: C[i] @ x - lower[i])}
        for i in range(C.shape[0])
        if np.isfinite(lower[i])
    ]
    res = minimize(
        lambda x: objective(H, g, x),
        np.zeros(g.shape[0]),
        jac=lambda x: H @ x + g,
        constraints=cons,
        method="SLSQP",
        options={"ftol": 1e-15, "maxiter": 500},
    )
    return res.x


def all_solvers():
    return [ProxQPLevelSolver()] + [
        QPSolversLevelSolver(s) for s in QPSOLVERS_BACKENDS if s in qpsolvers.available_solvers
    ]


def label(solver) -> str:
    return getattr(solver, "solver", "proxqp-persistent")


# ----------------------------------------------------------------------------- check_qp
def good_qp():
    H = np.array([[2.0, 0.5], [0.5, 1.0]])
    g = np.array([-1.0, 0.5])
    C = np.array([[1.0, 0.0], [1.0, 1.0]])
    return H, g, C, np.array([-1.0, -np.inf]), np.array([1.0, 2.0])


def test_check_qp_accepts_valid_problem():
    check_qp(*good_qp(), level="ok")


def test_check_qp_rejects_crossed_bounds():
    H, g, C, lo, hi = good_qp()
    lo = np.array([0.5, 3.0])  # row 1: 3 > 2
    with pytest.raises(QPError) as info:
        check_qp(H, g, C, lo, hi, level="pitch")
    assert info.value.level == "pitch"
    assert "pitch" in str(info.value) and "row 1" in str(info.value)
    assert isinstance(info.value, RavenError)
    # within the tolerance passes, beyond it fails
    check_qp(H, g, C, np.array([0.5, 2.0 + 1e-13]), hi, tolerance=1e-12)
    with pytest.raises(QPError):
        check_qp(H, g, C, np.array([0.5, 2.0 + 1e-11]), hi, tolerance=1e-12)


@pytest.mark.parametrize(
    "where, bad",
    [(w, b) for w in ("H", "g", "C") for b in (np.nan, np.inf)]
    + [("lower", np.nan), ("upper", np.nan)],
)  # infinite bounds are legal
def test_check_qp_rejects_non_finite_data(where, bad):
    H, g, C, lo, hi = (a.copy() for a in good_qp())
    target = {"H": H, "g": g, "C": C, "lower": lo, "upper": hi}[where]
    target.flat[0] = bad
    with pytest.raises(QPError):
        check_qp(H, g, C, lo, hi, level="lvl")


def test_check_qp_rejects_shapes_and_asymmetry():
    H, g, C, lo, hi = good_qp()
    with pytest.raises(QPError, match="shape"):
        check_qp(H, g, C[:, :1], lo, hi)
    with pytest.raises(QPError, match="shape"):
        check_qp(H, g, C, lo[:1], hi)
    with pytest.raises(QPError, match="shape"):
        check_qp(np.eye(3), g, C, lo, hi)
    asym = np.array([[2.0, 0.5], [0.4, 1.0]])
    with pytest.raises(QPError, match="symmetric"):
        check_qp(asym, g, C, lo, hi)
    check_qp(asym, g, C, lo, hi, symmetric=True)  # documented: the caller vouches for it


def test_proxqp_itself_reports_solved_on_crossed_bounds():
    """The pitfall check_qp exists for: raw ProxQP 'solves' l > u."""
    qp = proxsuite.proxqp.dense.QP(2, 0, 1)
    qp.settings.eps_abs = 1e-9
    qp.settings.max_iter = 50  # unbounded, it iterates for ~30 s
    qp.init(
        np.eye(2), np.zeros(2), None, None, np.array([[1.0, 0.0]]), np.array([1.0]), np.array([0.0])
    )
    qp.solve()
    raw_status = qp.results.info.status
    x = qp.results.x.copy()
    with pytest.raises(QPError):
        check_qp(np.eye(2), np.zeros(2), np.array([[1.0, 0.0]]), np.array([1.0]), np.array([0.0]))
    # whatever ProxQP says, its x cannot satisfy 1 <= x0 <= 0
    assert not (1.0 <= x[0] <= 0.0)
    assert raw_status in (
        proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED,
        proxsuite.proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED,
        proxsuite.proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE,
    )


def test_level_solvers_never_report_success_on_bad_input():
    """The level solvers do not validate (check_qp is the guard); they must at least not
    report success on l > u, on inconsistent rows, or on NaN in H."""
    H, g = np.eye(2), np.array([-1.0, -1.0])
    crossed = (H, g, np.eye(2), np.array([1.0, -1.0]), np.array([0.0, 1.0]))
    inconsistent = (
        H,
        g,
        np.array([[1.0, 0.0], [1.0, 0.0]]),
        np.array([1.0, -np.inf]),
        np.array([np.inf, -1.0]),
    )
    for solver in [ProxQPLevelSolver(max_iter=50)] + [
        QPSolversLevelSolver(s) for s in ("daqp", "quadprog")
    ]:
        for problem in (crossed, inconsistent):
            assert not solver.solve(*problem).ok, label(solver)
    with pytest.raises(QPError, match="NaN"):
        check_qp(np.array([[np.nan, 0.0], [0.0, 1.0]]), g, np.eye(2), -np.ones(2), np.ones(2))


# ----------------------------------------------------------------------------- solvers
SOLVER_NAMES = ["proxqp-persistent"] + [
    s for s in QPSOLVERS_BACKENDS if s in qpsolvers.available_solvers
]


def make(name: str):
    return ProxQPLevelSolver() if name == "proxqp-persistent" else QPSolversLevelSolver(name)


def tolerance(name: str) -> float:
    """Accuracy expected at eps_abs = 1e-9 (OSQP is looser; DAQP runs with eps_prox = 1e-6,
    which removes false infeasibilities on near-singular levels at ~1e-8 accuracy)."""
    return {"osqp": 1e-6, "proxqp": 1e-8, "proxqp-persistent": 1e-8, "daqp": 1e-8}.get(name, 1e-9)


@pytest.mark.parametrize("name", SOLVER_NAMES)
def test_level_solvers_closed_form_active_constraint(name):
    """min 1/2 |x - c|^2 s.t. a^T x <= b (active): x = c - a (a^T c - b) / |a|^2."""
    c = np.array([1.0, 2.0, -0.5])
    a = np.array([1.0, 1.0, 1.0])
    b = 0.5
    expected = c - a * (a @ c - b) / (a @ a)
    sol = make(name).solve(np.eye(3), -c, a[None, :], np.array([-np.inf]), np.array([b]))
    assert sol.ok
    np.testing.assert_allclose(sol.x, expected, atol=tolerance(name))


@pytest.mark.parametrize("name", SOLVER_NAMES)
def test_level_solvers_two_sided_rows_and_infinite_bounds(name):
    """Box 0.2 <= x0 <= 0.4 and infinite rows: the optimum clips x0 at 0.4 exactly (ProxQP
    cold-started without a guess stops at 0.39998 with the bound's multiplier non-zero)."""
    H = np.diag([1.0, 4.0])
    g = np.array([-1.0, -2.0])  # unconstrained optimum (1, 0.5)
    C = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    lo = np.array([0.2, -np.inf, -np.inf])
    hi = np.array([0.4, np.inf, np.inf])
    sol = make(name).solve(H, g, C, lo, hi)
    assert sol.ok
    np.testing.assert_allclose(sol.x, [0.4, 0.5], atol=tolerance(name))


def random_qps(seed: int, count: int):
    """``count`` random strictly convex QPs (H, g, C, lo, hi) with two-sided rows, about 30 %
    of their lower bounds infinite, feasible around a point near the origin."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        n, m = int(rng.integers(2, 5)), int(rng.integers(1, 6))
        a = rng.normal(size=(n, n))
        H = a @ a.T + 0.1 * np.eye(n)
        g = rng.normal(size=n) * 3.0
        C = rng.normal(size=(m, n))
        center = C @ rng.normal(scale=0.1, size=n)
        lo = center - rng.uniform(0.1, 1.0, m)
        hi = center + rng.uniform(0.1, 1.0, m)
        lo[rng.random(m) < 0.3] = -np.inf
        yield H, g, C, lo, hi


@pytest.mark.parametrize("name", SOLVER_NAMES)
def test_level_solvers_random_qps_match_references(name):
    """Random strictly convex QPs with two-sided rows: the back-end finds quadprog's
    optimum, which scipy SLSQP confirms independently."""
    solver = make(name)
    worst = 0.0
    for H, g, C, lo, hi in random_qps(SEED, 15):
        ref = reference_solve(H, g, C, lo, hi)
        np.testing.assert_allclose(ref, slsqp_solve(H, g, C, lo, hi), atol=1e-5)
        sol = solver.solve(H, g, C, lo, hi)
        assert sol.ok
        err = float(np.abs(sol.x - ref).max() / (1 + np.abs(ref).max()))
        worst = max(worst, err)
    print(f"{name}: worst relative error vs quadprog {worst:.1e}")
    assert worst < tolerance(name), worst


@pytest.mark.parametrize("name", SOLVER_NAMES)
def test_level_solvers_multipliers_satisfy_kkt(name):
    """The reported multipliers z of the rows make H x + g + C^T z = 0, with z > 0 only on
    rows at their upper bound and z < 0 only on rows at their lower bound."""
    solver = make(name)
    tol = 1e3 * tolerance(name)
    active_seen = 0
    for H, g, C, lo, hi in random_qps(SEED, 15):  # the random-QP test's problems
        m = C.shape[0]
        sol = solver.solve(H, g, C, lo, hi)
        assert sol.ok
        assert sol.multipliers is not None  # every level solver reports them
        z = sol.multipliers
        assert z.shape == (m,)
        np.testing.assert_allclose(H @ sol.x + g + C.T @ z, 0.0, atol=tol)
        cx = C @ sol.x
        upper, lower = z > tol, z < -tol
        np.testing.assert_allclose(cx[upper], hi[upper], atol=tol)
        np.testing.assert_allclose(cx[lower], lo[lower], atol=tol)
        active_seen += int(upper.sum() + lower.sum())
    assert active_seen >= 5  # the draws do press on their rows


def test_proxqp_thin_feasible_set_is_solved_from_zero():
    """A one-variable level feasible on [-8.0e-4, 6.7e-4] (found on the HQP tests' states):
    ProxQP from its equality-constrained start ends PRIMAL_INFEASIBLE; the solver's second
    cold attempt from x = 0 finds the optimum, the lower end of the interval."""
    H = np.eye(1)
    g = np.array([4.28912515])
    C = np.array([[0.584], [-0.5813], [0.6914]])
    lo = np.array([-np.inf, -np.inf, -0.756524])
    hi = np.array([0.000389703, 0.000465601, 1.18028])
    solver = ProxQPLevelSolver()
    sol = solver.solve(H, g, C, lo, hi)
    assert sol.ok and sol.status == "PROXQP_SOLVED"
    np.testing.assert_allclose(sol.x, [-0.000465601 / 0.5813], rtol=1e-7)
    assert solver.zero_start_retries == 1
    np.testing.assert_allclose(reference_solve(H, g, C, lo, hi), sol.x, rtol=1e-7)


def test_persistent_proxqp_warm_start_and_reshape():
    """A second problem of the same shape goes through update(); another shape re-inits.
    Both must reproduce the fresh solution."""
    rng = np.random.default_rng(SEED + 1)
    solver = ProxQPLevelSolver()
    for n in (2, 2, 3, 3, 2):
        a = rng.normal(size=(n, n))
        H = a @ a.T + np.eye(n)
        g = rng.normal(size=n)
        C = np.eye(n)
        lo, hi = -0.1 * np.ones(n), 0.1 * np.ones(n)
        sol = solver.solve(H, g, C, lo, hi)
        assert sol.ok and sol.status == "PROXQP_SOLVED"
        np.testing.assert_allclose(sol.x, reference_solve(H, g, C, lo, hi), atol=1e-7)


def test_make_level_solver_names():
    assert isinstance(make_level_solver("proxqp"), ProxQPLevelSolver)
    for name in QPSOLVERS_BACKENDS:
        if name in qpsolvers.available_solvers:
            solver = make_level_solver(f"qpsolvers:{name}")
            assert isinstance(solver, QPSolversLevelSolver) and solver.solver == name
    for bad in ("gurobi", "qpsolvers:gurobi", "daqp", ""):
        with pytest.raises(UnknownNameError) as info:
            make_level_solver(bad)
        message = str(info.value)
        assert "proxqp" in message and "qpsolvers:quadprog" in message or "quadprog" in message
        assert isinstance(info.value, RavenError)
    with pytest.raises(UnknownNameError, match="osqp"):
        QPSolversLevelSolver("cvxopt")


# ----------------------------------------------------------------------------- regressions
def test_proxqp_update_after_contact_change():
    solver = ProxQPLevelSolver()
    first = solver.solve(_FLAT_H, _FLAT_g, _FLAT_C, _FLAT_l, _FLAT_u)
    assert first.ok
    fresh = ProxQPLevelSolver().solve(_PIVOT_H, _PIVOT_g, _PIVOT_C, _PIVOT_l, _PIVOT_u)
    assert fresh.ok  # the PIVOT problem itself is fine
    ref = reference_solve(_PIVOT_H, _PIVOT_g, _PIVOT_C, _PIVOT_l, _PIVOT_u)
    assert objective(_PIVOT_H, _PIVOT_g, fresh.x) == pytest.approx(
        objective(_PIVOT_H, _PIVOT_g, ref), abs=1e-9
    )
    second = solver.solve(_PIVOT_H, _PIVOT_g, _PIVOT_C, _PIVOT_l, _PIVOT_u)
    assert second.ok, second.status
    assert objective(_PIVOT_H, _PIVOT_g, second.x) == pytest.approx(
        objective(_PIVOT_H, _PIVOT_g, ref), abs=1e-9
    )


def test_vertex_level_reference_solutions_agree():
    """The vertex problem is well posed: quadprog and SLSQP agree on its optimum."""
    ref = reference_solve(_VERTEX_H, _VERTEX_g, _VERTEX_C, _VERTEX_l, _VERTEX_u)
    slsqp = slsqp_solve(_VERTEX_H, _VERTEX_g, _VERTEX_C, _VERTEX_l, _VERTEX_u)
    assert objective(_VERTEX_H, _VERTEX_g, slsqp) == pytest.approx(
        objective(_VERTEX_H, _VERTEX_g, ref), abs=1e-9
    )
    for name in ("quadprog", "daqp"):
        sol = QPSolversLevelSolver(name).solve(
            _VERTEX_H, _VERTEX_g, _VERTEX_C, _VERTEX_l, _VERTEX_u
        )
        if sol.ok:  # daqp may refuse the near-singular Hessian, see test_hqp
            assert objective(_VERTEX_H, _VERTEX_g, sol.x) == pytest.approx(
                objective(_VERTEX_H, _VERTEX_g, ref), abs=1e-9
            )


def test_proxqp_solved_means_optimal_on_vertex_level():
    """A cold solve of a level whose feasible set is a vertex ends SOLVED at the optimum.

    With ProxQP's default mu_in = 0.1 it ended PRIMAL_INFEASIBLE (and, with the duality-gap
    test off, SOLVED 2 % above the optimum); the solver's mu_in = 1e-3 fixes both.
    """
    sol = ProxQPLevelSolver().solve(_VERTEX_H, _VERTEX_g, _VERTEX_C, _VERTEX_l, _VERTEX_u)
    ref = reference_solve(_VERTEX_H, _VERTEX_g, _VERTEX_C, _VERTEX_l, _VERTEX_u)
    assert sol.ok
    assert objective(_VERTEX_H, _VERTEX_g, sol.x) == pytest.approx(
        objective(_VERTEX_H, _VERTEX_g, ref), abs=1e-8
    )
