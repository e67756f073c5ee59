"""Small QP solvers used by the hierarchy, behind one interface, with input checks.

Every level of the hierarchy is a QP

.. math:: \\min_w \\tfrac12 w^T H w + g^T w \\quad \\text{s.t.} \\quad l \\le C w \\le u.

ProxQP neither rejects ``l > u`` nor NaN (it reports SOLVED or MAX_ITER with garbage:
a row with l > u returns SOLVED with x = 0), so :func:`check_qp` validates every problem
before it is solved and :class:`LevelSolution` carries the solver's status so the caller
can refuse anything that is not solved.
"""

from __future__ import annotations

import time
from typing import Any, NamedTuple, Protocol

import numpy as np
import proxsuite
import qpsolvers

from raven_wbc.exceptions import QPError, UnknownNameError

QPSOLVERS_BACKENDS = ("daqp", "quadprog", "osqp", "proxqp")
"""Back-ends reachable through qpsolvers (stateless, one call per level)."""


class LevelSolution(NamedTuple):
    """Result of one QP solve.

    Attributes:
        x: solution.
        ok: the solver reports an optimal solution.
        status: solver status, as text.
        iterations: solver iterations (-1 if unknown).
        solve_us: wall time of the solver call (microseconds).
        multipliers: the multipliers of the rows ``lower <= C x <= upper`` (one per row,
            positive where the upper bound holds the solution, negative where the lower one
            does, 0 for an inactive row), in the units of the QP's objective; None when the
            solver gave none.
    """

    x: np.ndarray
    ok: bool
    status: str
    iterations: int
    solve_us: float
    multipliers: np.ndarray | None = None


def check_qp(
    H: np.ndarray,
    g: np.ndarray,
    C: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    level: str | None = None,
    tolerance: float = 0.0,
    symmetric: bool = False,
) -> None:
    """Validate a QP before it reaches a solver.

    ``symmetric=True`` skips the symmetry test for a Hessian symmetric by construction
    (A^T A + eps I); every other check always runs.

    Raises:
        QPError: non-finite data, shapes that do not match, a non-symmetric H, or a row with
            ``lower > upper`` (the message names the level and the rows).
    """
    n = g.shape[0]
    if (
        H.shape != (n, n)
        or C.ndim != 2
        or C.shape[1] != n
        or lower.shape != upper.shape
        or lower.shape != (C.shape[0],)
    ):
        raise QPError(
            f"inconsistent shapes H {H.shape}, g {g.shape}, C {C.shape}, "
            f"l {lower.shape}, u {upper.shape}",
            level=level,
        )
    if not np.isfinite(H.sum() + g.sum() + C.sum()):
        bad = [
            label for label, arr in (("H", H), ("g", g), ("C", C)) if not np.all(np.isfinite(arr))
        ]
        raise QPError(f"{', '.join(bad)} contain(s) NaN or inf", level=level)
    ordered = lower <= upper + tolerance  # False on a crossed row and on NaN
    if not ordered.all():
        if np.isnan(lower).any() or np.isnan(upper).any():
            raise QPError("bounds contain NaN", level=level)
        crossed = np.flatnonzero(~ordered)
        i = int(crossed[0])
        raise QPError(
            f"row {i} has lower bound {lower[i]:.6g} > upper bound {upper[i]:.6g} "
            f"({crossed.size} such rows); bounds must satisfy l <= u",
            level=level,
        )
    if not symmetric:
        asym = float(np.abs(H - H.T).max(initial=0.0))
        if asym > 1e-10 * (1.0 + float(np.abs(H).max(initial=0.0))):
            raise QPError(f"H is not symmetric (max |H - H^T| = {asym:.3g})", level=level)


class LevelSolver(Protocol):
    """Solves the QPs of one level, possibly keeping state (warm start) between calls."""

    def solve(
        self, H: np.ndarray, g: np.ndarray, C: np.ndarray, lower: np.ndarray, upper: np.ndarray
    ) -> LevelSolution:
        """Solve one QP."""


COLD_MAX_ITER_IN = 50
"""Inner (BCL) iteration cap of a cold solve: by default a failing solve runs max_iter x 1500
of them (seen: 300200 iterations, 1.4 s for a 2-variable level)."""


class ProxQPLevelSolver:
    """A persistent ProxQP dense problem: ``init`` once per shape, then ``update`` + ``solve``.

    Each solve first warm-starts from the previous result with a short budget (``warm_max_iter``
    outer, ``warm_max_iter_in`` inner iterations); if that does not converge the same problem
    is solved again cold with the full ``max_iter``. Either way only ``SOLVED`` counts. The
    budget matters: a warm start that fails runs to its cap, and with 20 x 50 iterations the
    talos_legs push took 10-20 ms on such ticks (p95 10.6-16.9 ms, median 0.95-1.7 ms); with
    5 x 10 its p95 is 2.4 ms, and the take-offs' medians are unchanged. Cold solves are
    cheap with these settings (4 iterations on the take-off's levels).

    Settings, chosen on the take-off's levels (2 variables, 14 rows) and on a level whose
    feasible set is a vertex (``tests/test_qp.py``), each measured against quadprog's exact
    optimum:

    * the primal-dual LDLT back-end: 6 iterations where the automatic choice (primal LDLT)
      takes 11, at the same accuracy;
    * an initial inequality proximal parameter ``mu_in = 1e-3`` (ProxQP's default 0.1), a
      primal-infeasibility threshold ``eps_primal_inf = 1e-12`` (default 1e-4, loose for
      rows scaled to unit norm: it declared feasible levels infeasible) and, for cold
      solves, the equality-constrained initial guess. On the 200 two-variable level QPs of
      the HQP tests' random states, solved cold: 199 end SOLVED at quadprog's optimum
      (objective within 1e-8) in a median of 4 iterations; with ProxQP's defaults 187, in
      8 (with no initial guess, a level with a near-singular Hessian stalled at max_iter).
      On the take-off's levels 4 iterations instead of 11. The vertex level of
      ``tests/test_qp.py`` is SOLVED at its optimum where the default ends
      PRIMAL_INFEASIBLE (mu_in 1e-2 to 1e-4 work there, 1e-5 fails);
    * the duality-gap test on: without it ProxQP reports SOLVED at points that break
      complementarity (a bound of 0.4 returned as 0.39998, levels 2-10 % off);
    * a cold solve that does not converge is tried once more from x = 0 (no initial guess):
      from the equality-constrained start ProxQP ended 45 of the 235 one-variable levels of
      the HQP tests' states unsolved -- 44 whose feasible set, the levels above sitting on a
      vertex of the hard rows, is a sliver 1e-11 to 1e-9 wide (MAX_ITER), and one feasible
      on a 1.5e-3 interval (PRIMAL_INFEASIBLE, solved from zero in 5 iterations); from
      zero all 45 end SOLVED at quadprog's optimum.

    Args:
        eps_abs: absolute tolerance (set explicitly; the default 1e-5 lets bounds be violated
            by ~5e-6).
        max_iter: iteration cap of the cold solve; reaching it is a reported failure.
        warm_start: try the previous result first.
        warm_max_iter: outer iteration budget of the warm attempt.
        warm_max_iter_in: inner (BCL) iteration budget of the warm attempt.
        mu_in: ProxQP's initial proximal parameter of the inequalities.
        eps_primal_inf: ProxQP's primal-infeasibility threshold.
    """

    def __init__(
        self,
        eps_abs: float = 1e-9,
        max_iter: int = 200,
        warm_start: bool = True,
        warm_max_iter: int = 5,
        warm_max_iter_in: int = 10,
        mu_in: float = 1e-3,
        eps_primal_inf: float = 1e-12,
    ):
        self.eps_abs = eps_abs
        self.max_iter = max_iter
        self.warm_start = warm_start
        self.warm_max_iter = warm_max_iter
        self.warm_max_iter_in = warm_max_iter_in
        self.mu_in = mu_in
        self.eps_primal_inf = eps_primal_inf
        self._qp: proxsuite.proxqp.dense.QP | None = None
        self._shape: tuple[int, int] | None = None
        self._warm = False
        self.cold_retries = 0
        """Warm-started solves that did not converge and were redone cold (a diagnostic)."""
        self.zero_start_retries = 0
        """Cold solves that did not converge and were redone from x = 0 (a diagnostic)."""

    def _create(self, n: int, n_in: int) -> proxsuite.proxqp.dense.QP:
        qp = proxsuite.proxqp.dense.QP(
            n,
            0,
            n_in,
            False,
            proxsuite.proxqp.dense.HessianType.Dense,
            proxsuite.proxqp.dense.DenseBackend.PrimalDualLDLT,
        )
        st = qp.settings
        st.eps_abs = self.eps_abs
        st.eps_rel = 0.0
        st.verbose = False
        st.check_duality_gap = True
        st.eps_duality_gap_abs = self.eps_abs
        st.eps_duality_gap_rel = 0.0
        st.default_mu_in = self.mu_in
        st.eps_primal_inf = self.eps_primal_inf
        self._warm = True
        self._set_warm(qp, False)
        return qp

    def _set_warm(self, qp: proxsuite.proxqp.dense.QP, warm: bool) -> None:
        if warm == self._warm:
            return
        st = qp.settings
        # Never select WARM_START_WITH_PREVIOUS_RESULT before a first solve: proxsuite 0.8
        # segfaults (seen here).
        st.initial_guess = (
            proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            if warm
            else proxsuite.proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        )
        st.max_iter = self.warm_max_iter if warm else self.max_iter
        st.max_iter_in = self.warm_max_iter_in if warm else COLD_MAX_ITER_IN
        self._warm = warm

    def solve(
        self, H: np.ndarray, g: np.ndarray, C: np.ndarray, lower: np.ndarray, upper: np.ndarray
    ) -> LevelSolution:
        """Solve; re-initializes only if the problem's shape changed."""
        shape = (g.shape[0], C.shape[0])
        tic = time.perf_counter()
        solved = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        qp = self._qp
        if qp is None or shape != self._shape:
            qp = self._qp = self._create(*shape)
            self._shape = shape
            qp.init(H, g, None, None, C, lower, upper)
            qp.solve()
        else:
            # The preconditioner must follow the data: a stale one (e.g. after a contact
            # change) ends in MAX_ITER with x = NaN.
            qp.update(H=H, g=g, C=C, l=lower, u=upper, update_preconditioner=True)
            self._set_warm(qp, self.warm_start)
            qp.solve()
            if self.warm_start and qp.results.info.status != solved:
                self.cold_retries += 1
                self._set_warm(qp, False)
                qp.solve()
        if qp.results.info.status != solved:
            # The equality-constrained start can mislead ProxQP on a thin feasible set (a
            # sliver around a vertex: MAX_ITER; a level feasible on [-8.0e-4, 6.7e-4]:
            # PRIMAL_INFEASIBLE); from zero it solves them. Try that start once.
            self.zero_start_retries += 1
            self._set_warm(qp, False)
            st = qp.settings
            st.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
            qp.solve()
            st.initial_guess = proxsuite.proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        elapsed = (time.perf_counter() - tic) * 1e6
        info = qp.results.info
        return LevelSolution(
            qp.results.x.copy(),
            info.status == solved,
            info.status.name,
            int(info.iter),
            elapsed,
            qp.results.z.copy(),
        )


class QPSolversLevelSolver:
    """Any qpsolvers back-end, stateless (one ``solve_problem`` per call)."""

    def __init__(self, solver: str, eps_abs: float = 1e-9) -> None:
        if solver not in QPSOLVERS_BACKENDS:
            raise UnknownNameError("QP back-end", solver, QPSOLVERS_BACKENDS)
        if solver not in qpsolvers.available_solvers:
            raise UnknownNameError(
                "installed QP back-end (pip install the solver, e.g. 'raven_wbc[bench]')",
                solver,
                qpsolvers.available_solvers,
            )
        self.solver = solver
        self.settings: dict[str, Any] = {}
        if solver == "osqp":
            self.settings = {
                "eps_abs": eps_abs,
                "eps_rel": 0.0,
                "max_iter": 20000,
                "polishing": True,
                "verbose": False,
            }
        elif solver == "proxqp":
            self.settings = {
                "eps_abs": eps_abs,
                "eps_rel": 0.0,
                "check_duality_gap": True,
                "eps_duality_gap_abs": eps_abs,
                "eps_duality_gap_rel": 0.0,
            }
        elif solver == "daqp":
            # The levels' Hessians are near-singular: without proximal regularization DAQP
            # wrongly reports some feasible levels infeasible.
            self.settings = {"eps_prox": 1e-6}

    def solve(
        self, H: np.ndarray, g: np.ndarray, C: np.ndarray, lower: np.ndarray, upper: np.ndarray
    ) -> LevelSolution:
        """Solve with two-sided rows turned into G w <= h (infinite sides dropped).

        A row whose two bounds are equal (a motor's envelope beyond twice its no-load speed,
        a joint's braking acceleration) is an equality A w = b: as two opposite inequalities
        it leaves one feasible point, which quadprog reports inconsistent.
        """
        eq = np.isfinite(upper) & (lower == upper)
        up = np.isfinite(upper) & ~eq
        lo = np.isfinite(lower) & ~eq
        G = np.vstack([C[up], -C[lo]])
        h = np.concatenate([upper[up], -lower[lo]])
        A, b = (C[eq], upper[eq]) if eq.any() else (None, None)
        tic = time.perf_counter()
        problem = qpsolvers.Problem(
            H, g, G if G.shape[0] else None, h if h.shape[0] else None, A, b
        )
        solution = qpsolvers.solve_problem(problem, solver=self.solver, **self.settings)
        elapsed = (time.perf_counter() - tic) * 1e6
        x = solution.x
        ok = bool(solution.found) and x is not None and bool(np.all(np.isfinite(x)))
        if x is None:
            x = np.full(g.shape[0], np.nan)
        multipliers = None
        z = solution.z
        if ok and z is not None and np.shape(z) == (G.shape[0],):
            # G stacks the rows with a finite upper bound, then minus those with a lower one.
            multipliers = np.zeros(C.shape[0])
            n_up = int(up.sum())
            multipliers[up] += z[:n_up]
            multipliers[lo] -= z[n_up:]
            if eq.any():
                y = solution.y
                if y is None or np.shape(y) != (int(eq.sum()),):
                    multipliers = None
                else:
                    multipliers[eq] = y
        return LevelSolution(
            np.asarray(x, dtype=float),
            ok,
            "found" if ok else "not found",
            -1,
            elapsed,
            multipliers,
        )


def make_level_solver(backend: str, eps_abs: float = 1e-9, max_iter: int = 200) -> LevelSolver:
    """A level solver by name.

    ``proxqp`` is the persistent ProxQP solver; a qpsolvers back-end is named with the prefix
    ``qpsolvers:`` (e.g. ``qpsolvers:daqp``).
    """
    if backend == "proxqp":
        return ProxQPLevelSolver(eps_abs=eps_abs, max_iter=max_iter)
    if backend.startswith("qpsolvers:"):
        return QPSolversLevelSolver(backend.split(":", 1)[1], eps_abs=eps_abs)
    raise UnknownNameError(
        "QP back-end", backend, ["proxqp"] + [f"qpsolvers:{s}" for s in QPSOLVERS_BACKENDS]
    )
