"""The hierarchy's solves on a reduced :class:`~raven_wbc.controllers.hqp.problem.WholeBodyProblem`.

**Lexicographic** (``proxqp`` and ``qpsolvers:<name>``): level k minimizes
``|| T_k y - t_k ||^2`` over the optimal set of the levels above. Because the objective is
strictly convex in ``T_k y``, that optimal set is exactly ``{y feasible : T_k y = T_k y_k*}``:
the next level works in ``y = y_k* + Z_k w`` with ``Z_k`` the null space of ``T_k`` restricted
to the current parametrization. One persistent solver per level keeps its warm start.

**DAQP hierarchical** (``daqp-native``): DAQP's own hierarchical mode on the identical
problem. **Weighted** (``weighted``): one QP with the priorities turned into weights
(TSID-style), for comparison.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any, NamedTuple

import daqp
import eigenpy
import numpy as np

from raven_wbc.controllers.hqp.problem import WholeBodyProblem
from raven_wbc.controllers.hqp.relaxation import relax_hard_rows
from raven_wbc.controllers.qp import LevelSolution, LevelSolver, make_level_solver
from raven_wbc.exceptions import InfeasibleStackError, QPError

BACKENDS = (
    "proxqp",
    "qpsolvers:daqp",
    "qpsolvers:quadprog",
    "qpsolvers:osqp",
    "qpsolvers:proxqp",
    "daqp-native",
    "weighted",
)
POLICIES = ("raise", "relax")

UNCONTROLLABLE = 1e-10
"""A level whose matrix in the remaining freedom is this small relative to its task's is
skipped: the freedom left cannot move it (the noise would otherwise be amplified)."""
UNCONSTRAINED_STATUS = "UNCONSTRAINED"
"""Status of a level whose unconstrained optimum kept every hard row (no solver call)."""
INTERVAL_STATUS = "INTERVAL"
"""Status of a one-variable level solved in closed form (no solver call)."""
FEASIBILITY_TOLERANCE = 1e-7
"""Largest violation of a level's (scaled) inequality rows accepted from a solver."""
_FULL_V = int(eigenpy.DecompositionOptions.ComputeFullV)


class LevelResult(NamedTuple):
    """Outcome of one level of the hierarchy.

    Attributes:
        name: level name (task names joined by '+', ``regularization``).
        residual: || T y - t || at the final solution (task units).
        optimal_residual: the level's optimum when it was solved (equal to ``residual`` in
            a strict hierarchy: lower levels never change it).
        status: solver status (``skipped`` if no freedom was left).
        iterations: solver iterations.
        solve_us: solver wall time.
        dim: number of free variables the level had.
    """

    name: str
    residual: float
    optimal_residual: float
    status: str
    iterations: int
    solve_us: float
    dim: int


def _norm(x: np.ndarray) -> float:
    return float(np.sqrt(x @ x))


def _solve_small(H: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve H w = b for a small SPD H (closed form up to 2 x 2)."""
    d = H.shape[0]
    if d == 1:
        return b / H[0, 0]
    if d == 2:
        det = H[0, 0] * H[1, 1] - H[0, 1] * H[1, 0]
        return np.array([H[1, 1] * b[0] - H[0, 1] * b[1], H[0, 0] * b[1] - H[1, 0] * b[0]]) / det
    return np.linalg.solve(H, b)


def interval_minimizer(
    A: np.ndarray, t: np.ndarray, c: np.ndarray, lo: np.ndarray, hi: np.ndarray, epsilon: float
) -> float | None:
    """The exact solution of a one-variable level, or None if its rows admit no w.

    ``min |A w - t|^2`` (A one column) subject to ``lo <= c w <= hi``: each row with
    ``c_i != 0`` bounds w to an interval, the feasible set is their intersection and the
    optimum is the unconstrained minimizer clipped into it. Rows with ``|c_i| <= 1e-12``
    (unit-norm rows that cannot move) do not constrain w.
    """
    a = float(A[:, 0] @ A[:, 0])
    w_free = float(A[:, 0] @ t) / (a + epsilon * max(a, 1e-12))
    moving = np.abs(c) > 1e-12
    cm = c[moving]
    low = np.where(cm > 0.0, lo[moving], hi[moving]) / cm
    high = np.where(cm > 0.0, hi[moving], lo[moving]) / cm
    w_lo = float(low.max(initial=-np.inf))
    w_hi = float(high.min(initial=np.inf))
    if w_lo > w_hi:
        return None
    return min(max(w_free, w_lo), w_hi)


_FLIP = np.array([-1.0, 1.0])


def nullspace(matrix: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
    """Orthonormal basis (columns) of the null space of ``matrix`` (SVD, relative tolerance)."""
    rows, n = matrix.shape
    if rows == 0:
        return np.eye(n)
    if rows == 1 and n <= 2:  # the planar model's common cases, in closed form
        row = matrix[0]
        norm = float(np.sqrt(row @ row))
        if norm <= tolerance * max(1.0, norm):
            return np.eye(n)
        if n == 1:
            return np.zeros((1, 0))
        return (row[::-1] * (_FLIP / norm))[:, None]
    svd = eigenpy.HhJacobiSVD(np.ascontiguousarray(matrix), _FULL_V)
    sv = svd.singularValues()
    rank = int(np.sum(sv > tolerance * max(1.0, float(sv[0])))) if sv.size else 0
    return np.asarray(svd.matrixV())[:, rank:]


class HierarchySolver:
    """Solves the levels of a reduced problem with one back-end.

    Args:
        backend: one of :data:`BACKENDS`.
        eps_abs: solver tolerance; max_iter: solver iteration cap.
        on_infeasible: ``"raise"`` (:class:`InfeasibleStackError`) or ``"relax"``.
        epsilon: Tikhonov term added to every level's Hessian (numerical only).
        shortcut: skip the solver for a level whose unconstrained optimum is feasible.
        weights: per-level weights of the ``weighted`` back-end.
    """

    def __init__(
        self,
        backend: str,
        *,
        eps_abs: float,
        max_iter: int,
        on_infeasible: str,
        epsilon: float,
        shortcut: bool,
        weights: Sequence[float],
    ) -> None:
        self.backend = backend
        self.eps_abs = eps_abs
        self.max_iter = max_iter
        self.on_infeasible = on_infeasible
        self.epsilon = epsilon
        self.shortcut = shortcut
        self.weights = list(weights)
        self._solvers: dict[str, LevelSolver] = {}
        self._quadprog: LevelSolver | None = None

    def reset(self) -> None:
        """Drop the persistent QP problems (warm starts)."""
        self._solvers = {}

    def solve(self, problem: WholeBodyProblem) -> tuple[np.ndarray, list[LevelResult], dict]:
        """Solve the hierarchy of ``problem``; returns (y, level results, info)."""
        if self.backend == "weighted":
            return self._solve_weighted(problem)
        if self.backend == "daqp-native":
            return self._solve_daqp_native(problem)
        return self._solve_lexicographic(problem)

    # ------------------------------------------------------------------ one QP
    def _solver(self, key: str) -> LevelSolver:
        solver = self._solvers.get(key)
        if solver is None:
            backend = "proxqp" if self.backend in ("weighted", "daqp-native") else self.backend
            solver = make_level_solver(backend, self.eps_abs, self.max_iter)
            self._solvers[key] = solver
        return solver

    def _exact(self) -> LevelSolver:
        if self._quadprog is None:
            self._quadprog = make_level_solver("qpsolvers:quadprog", self.eps_abs)
        return self._quadprog

    def _unconstrained(self, A: np.ndarray, t: np.ndarray) -> np.ndarray:
        """The minimizer of |A w - t|^2 + epsilon s |w|^2, s the largest entry of A^T A.

        One row a (the common case): by Sherman-Morrison, w = a^T t / (|a|^2 + epsilon s).
        """
        if A.shape[0] == 1:
            row = A[0]
            sq = row * row
            return row * (
                float(t[0]) / (float(sq.sum()) + self.epsilon * max(float(sq.max()), 1e-12))
            )
        H = A.T @ A
        d = H.shape[0]
        H.flat[:: d + 1] += self.epsilon * max(float(H.max()), 1e-12)
        return _solve_small(H, A.T @ t)

    def _qp(
        self,
        key: str,
        A: np.ndarray,
        t: np.ndarray,
        C: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        *,
        shortcut: bool = False,
    ) -> tuple[np.ndarray, LevelSolution]:
        """Solve min 1/2 |A w - t|^2 s.t. lo <= C w <= hi, objective scaled to O(1).

        Dividing the objective by its largest Hessian entry does not change the solution, but
        without it a 1e-9 absolute tolerance is below the floating-point resolution of levels
        whose Hessian reaches 1e8 (seen with posture tasks) and ProxQP stops at max_iter on an
        interior optimum. The data were validated once per tick. ``shortcut``: return the
        unconstrained optimum without a solver call when it is feasible (exact).
        """
        if shortcut:
            tic = time.perf_counter()
            w = self._unconstrained(A, t)
            cw = C @ w
            eps = self.eps_abs
            if bool((cw >= lo - eps).all()) and bool((cw <= hi + eps).all()):
                return w, LevelSolution(
                    w, True, UNCONSTRAINED_STATUS, 0, (time.perf_counter() - tic) * 1e6
                )
        H = A.T @ A
        scale = max(float(H.max()), 1e-12)  # the largest entry of a PSD matrix is diagonal
        d = H.shape[0]
        H /= scale
        H.flat[:: d + 1] += self.epsilon
        g = (A.T @ t) / -scale
        sol = self._solver(key).solve(H, g, C, lo, hi)
        return sol.x, sol

    def _fallback(
        self,
        key: str,
        A: np.ndarray,
        t: np.ndarray,
        C: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
    ) -> tuple[np.ndarray, LevelSolution]:
        """Re-solve one level with quadprog (exact active set) after a failed solve."""
        H = A.T @ A
        scale = max(float(np.abs(H).max(initial=0.0)), 1e-12)
        H = H / scale
        H.flat[:: H.shape[0] + 1] += max(self.epsilon, 1e-12)
        sol = self._exact().solve(H, -(A.T @ t) / scale, C, lo, hi)
        return sol.x, sol._replace(status=f"{sol.status} (quadprog fallback)")

    def _relax(
        self, problem: WholeBodyProblem, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float]:
        return relax_hard_rows(
            problem.C,
            lo,
            hi,
            problem.physical_rows,
            exact=self._exact(),
            proximal=self._solver("relaxation"),
            epsilon=self.epsilon,
        )

    # ------------------------------------------------------------------ back-ends
    def _solve_lexicographic(
        self, problem: WholeBodyProblem
    ) -> tuple[np.ndarray, list[LevelResult], dict]:
        C = problem.C
        d = C.shape[1]
        y = np.zeros(d)
        Z: np.ndarray | None = None  # None: the identity (no level solved yet)
        eps = self.eps_abs
        lo, hi = problem.lower, problem.upper  # relaxed in place of the problem's if need be
        lo_eps, hi_eps = lo - eps, hi + eps
        # Per level: (optimal residual or None, status, iterations, solve_us, dim).
        outcomes: list[tuple[float | None, str, int, float, int]] = []
        info: dict[str, Any] = {"relaxed": False, "hard_violation": 0.0}
        for k, (name, T, t) in enumerate(problem.blocks):
            dz = d if Z is None else Z.shape[1]
            if dz == 0:  # no freedom left: its residual is the final one
                outcomes.append((None, "skipped", 0, 0.0, 0))
                continue
            if Z is None:  # y = 0
                A, target = T, t
            else:
                A = T @ Z
                target = t - T @ y
                if _norm(A.ravel()) <= UNCONTROLLABLE * max(1.0, _norm(T.ravel())):
                    # The freedom left cannot move this task (e.g. internal contact forces):
                    # any w is optimal; keep w = 0 and all the freedom for the levels below.
                    # Never the first level: its solve also settles the hard rows'
                    # feasibility.
                    outcomes.append((None, "uncontrollable", 0, 0.0, dz))
                    continue
            y_next = None
            if self.shortcut:
                # The level's optimum is the unconstrained one whenever that point keeps the
                # hard rows: no solver call is needed then (exact; most levels have no active
                # inequality).
                tic = time.perf_counter()
                w = self._unconstrained(A, target)
                candidate = y + w if Z is None else y + Z @ w
                cy = C @ candidate
                if float(np.maximum(lo_eps - cy, cy - hi_eps).max()) <= 0.0:
                    y_next = candidate
                    status, iterations, solve_us = (
                        UNCONSTRAINED_STATUS,
                        0,
                        (time.perf_counter() - tic) * 1e6,
                    )
            if y_next is None:
                w, sol, (lo_k, hi_k) = self._constrained_level(
                    k, name, problem, (lo, hi), A, target, Z, y, info
                )
                y_next = y + w if Z is None else y + Z @ w
                status, iterations, solve_us = sol.status, sol.iterations, sol.solve_us
                if lo_k is not lo:  # relaxed: the relaxed rows are the hard set from here on
                    lo, hi = lo_k, hi_k
                    lo_eps, hi_eps = lo - eps, hi + eps
            y = y_next
            outcomes.append((_norm(T @ y - t), status, iterations, solve_us, dz))
            if k < len(problem.blocks) - 1:  # the last level's null space serves nothing
                basis = nullspace(A)
                Z = basis if Z is None else Z @ basis
        # Final residual of each level at the final y (strictness check); a skipped or
        # uncontrollable level's optimum is that residual too (its freedom could not change
        # it).
        final = problem.level_residuals(y)
        results = [
            LevelResult(name, r, r if optimal is None else optimal, status, its, us, dim)
            for (name, _, _), r, (optimal, status, its, us, dim) in zip(
                problem.blocks, final, outcomes, strict=True
            )
        ]
        info["status"] = "SOLVED"
        return y, results, info

    def _constrained_level(
        self,
        k: int,
        name: str,
        problem: WholeBodyProblem,
        bounds: tuple[np.ndarray, np.ndarray],
        A: np.ndarray,
        target: np.ndarray,
        Z: np.ndarray | None,
        y: np.ndarray,
        info: dict[str, Any],
    ) -> tuple[np.ndarray, LevelSolution, tuple[np.ndarray, np.ndarray]]:
        """Level k through the solver: min |A w - target| over the hard rows at y + Z w.

        Returns:
            (w, the solution, the hard rows' bounds from here on: ``bounds`` or, after a
            relaxation of the first level, the relaxed ones).
        """
        lo, hi = bounds
        if Z is None:
            Cz, lo_w, hi_w = problem.C, lo, hi
        else:
            Cz = problem.C @ Z
            off = problem.C @ y
            # w = 0 (the levels above) is feasible up to the solver's tolerance; keep it
            # exactly feasible so that round-off cannot make a lower level infeasible.
            lo_w = np.minimum(lo - off, 0.0)
            hi_w = np.maximum(hi - off, 0.0)
        if self.shortcut and A.shape[1] == 1 and k > 0:
            # One free variable: the level is an interval, solved exactly (w = 0 is in it).
            tic = time.perf_counter()
            w1 = interval_minimizer(A, target, Cz[:, 0], lo_w, hi_w, self.epsilon)
            if w1 is not None:
                w = np.array([w1])
                solution = LevelSolution(
                    w, True, INTERVAL_STATUS, 0, (time.perf_counter() - tic) * 1e6
                )
                return w, solution, (lo, hi)
        w, sol = self._qp(name, A, target, Cz, lo_w, hi_w)
        if not sol.ok:
            # A proximal solver's failure is not a proof of infeasibility (degenerate feasible
            # sets defeat it now and then): re-solve with an exact dense active-set method and
            # count it.
            w, sol = self._fallback(name, A, target, Cz, lo_w, hi_w)
            info["fallbacks"] = info.get("fallbacks", 0) + 1
        if not sol.ok and k == 0:
            if self.on_infeasible == "raise":
                raise InfeasibleStackError(
                    f"hard constraints are infeasible at this state (solver status "
                    f"{sol.status}); set on_infeasible='relax' to minimize their violation",
                    level="hard",
                    status=sol.status,
                )
            lo_r, hi_r, violation = self._relax(problem, lo, hi)
            lo, hi = lo_r, hi_r  # the hard set of every level from here on
            info.update(relaxed=True, hard_violation=violation)
            w, sol = self._qp(name, A, target, Cz, lo_r, hi_r)
            if not sol.ok:
                w, sol = self._fallback(name, A, target, Cz, lo_r, hi_r)
        if not sol.ok and k > 0:
            # Neither solver finished a lower level (numerically degenerate): w = 0, the
            # optimum of the levels above, is feasible by construction; keep it, report.
            info.setdefault("failed_levels", []).append(name)
            w = np.zeros_like(w)
            sol = sol._replace(ok=True, status=f"{sol.status} (kept levels above)")
        if not sol.ok:
            raise QPError(
                f"level solve failed with status {sol.status}", level=name, status=sol.status
            )
        if k > 0:
            w = self._keep_feasible(name, w, Cz, lo_w, hi_w, info)
        return w, sol, (lo, hi)

    @staticmethod
    def _keep_feasible(
        name: str, w: np.ndarray, C: np.ndarray, lo: np.ndarray, hi: np.ndarray, info: dict
    ) -> np.ndarray:
        """Shorten a lower level's step w so that it keeps the hard rows (0 is feasible).

        Even an exact active-set solve can leave rows violated by ~1e-5 on nearly dependent
        rows; the levels above are feasible at w = 0, so the largest feasible alpha w along
        the step keeps every hard row (reported in ``info["truncated_levels"]``).
        """
        cw = C @ w
        over = cw > hi + FEASIBILITY_TOLERANCE
        under = cw < lo - FEASIBILITY_TOLERANCE
        if not (over.any() or under.any()):
            return w
        ratios = np.concatenate([hi[over] / cw[over], lo[under] / cw[under]])
        alpha = float(np.clip(ratios.min(), 0.0, 1.0))
        info.setdefault("truncated_levels", []).append(name)
        return alpha * w

    def _solve_weighted(
        self, problem: WholeBodyProblem
    ) -> tuple[np.ndarray, list[LevelResult], dict]:
        A = np.vstack(
            [np.sqrt(w) * T for w, (_, T, _) in zip(self.weights, problem.blocks, strict=True)]
        )
        t = np.concatenate(
            [np.sqrt(w) * tt for w, (_, _, tt) in zip(self.weights, problem.blocks, strict=True)]
        )
        lo, hi = problem.lower, problem.upper
        y, sol = self._qp("weighted", A, t, problem.C, lo, hi, shortcut=self.shortcut)
        info: dict[str, Any] = {"relaxed": False, "hard_violation": 0.0}
        if not sol.ok:  # not a proof of infeasibility: exact re-solve first
            y, sol = self._fallback("weighted", A, t, problem.C, lo, hi)
            info["fallbacks"] = 1
        if not sol.ok:
            if self.on_infeasible == "raise":
                raise InfeasibleStackError(
                    "hard constraints are infeasible", level="hard", status=sol.status
                )
            lo, hi, violation = self._relax(problem, lo, hi)
            info.update(relaxed=True, hard_violation=violation)
            y, sol = self._qp("weighted", A, t, problem.C, lo, hi)
            if not sol.ok:
                y, sol = self._fallback("weighted", A, t, problem.C, lo, hi)
            if not sol.ok:
                raise QPError("weighted QP failed", level="weighted", status=sol.status)
        results = [
            LevelResult(
                name,
                _norm(T @ y - tt),
                _norm(T @ y - tt),
                sol.status,
                sol.iterations,
                sol.solve_us if k == 0 else 0.0,
                problem.C.shape[1],
            )
            for k, (name, T, tt) in enumerate(problem.blocks)
        ]
        info["status"] = sol.status
        return y, results, info

    def _solve_daqp_native(
        self, problem: WholeBodyProblem
    ) -> tuple[np.ndarray, list[LevelResult], dict]:
        """DAQP's hierarchical mode: level 0 the hard inequalities, then each task block."""
        d = problem.C.shape[1]
        # DAQP fails (exit flag -1) on all-zero rows; they constrain nothing, so drop them.
        nonzero = np.abs(problem.C).max(axis=1) > 1e-12
        keep = (np.isfinite(problem.lower) | np.isfinite(problem.upper)) & nonzero
        rows = [problem.C[keep]]
        up = [np.where(np.isfinite(problem.upper[keep]), problem.upper[keep], 1e30)]
        low = [np.where(np.isfinite(problem.lower[keep]), problem.lower[keep], -1e30)]
        breaks = [int(keep.sum())]
        for _, T, t in problem.blocks:
            # A row the torques cannot move (e.g. the lateral CoM of a symmetric stance, norm
            # 8e-12 against 0.8 for the other CoM rows) has a fixed residual; as an equality
            # level of DAQP it ends the whole solve with exit flag -1. Dropped, like a level
            # that is uncontrollable as a whole in the lexicographic back-end.
            norms = np.sqrt((T * T).sum(axis=1))
            live = norms > UNCONTROLLABLE * max(1.0, float(norms.max(initial=0.0)))
            rows.append(T[live])
            up.append(t[live])
            low.append(t[live])
            breaks.append(breaks[-1] + int(live.sum()))
        A = np.ascontiguousarray(np.vstack(rows))
        bu = np.concatenate(up)
        bl = np.concatenate(low)
        sense = np.zeros(A.shape[0], dtype=np.int32)
        H = np.eye(d)  # final tie-break; a near-singular epsilon I costs DAQP accuracy
        tic = time.perf_counter()
        y, _, exitflag, dinfo = daqp.solve(
            H,
            np.zeros(d),
            A,
            bu,
            bl,
            sense,
            np.array(breaks, dtype=np.int32),
            primal_tol=self.eps_abs,
        )
        elapsed = (time.perf_counter() - tic) * 1e6
        if exitflag not in (1, 2, 3):
            raise QPError(
                f"DAQP hierarchical solve failed (exit flag {exitflag})",
                level="daqp-native",
                status=str(exitflag),
            )
        y = np.asarray(y, dtype=float)
        cy = problem.C @ y
        viol = np.maximum(0.0, np.maximum(cy - problem.upper, problem.lower - cy))
        worst = float(viol.max(initial=0.0))
        if self.on_infeasible == "raise" and (exitflag == 3 or worst > 1e-7):
            raise InfeasibleStackError(
                f"hard constraints are infeasible at this state (DAQP exit flag {exitflag}, "
                f"violation {worst:.3g} in scaled rows)",
                level="hard",
                status=str(exitflag),
            )
        results = [
            LevelResult(
                name,
                _norm(T @ y - t),
                _norm(T @ y - t),
                f"exitflag {exitflag}",
                int(dinfo.get("iterations", -1)),
                elapsed if k == 0 else 0.0,
                d,
            )
            for k, (name, T, t) in enumerate(problem.blocks)
        ]
        info = {
            "relaxed": bool(worst > 1e-9),
            "hard_violation": worst,
            "status": f"exitflag {exitflag}",
        }
        return y, results, info
