"""Minimal relaxation of an infeasible hard set, look-ahead heuristics first.

Given the scaled hard rows ``lo <= C y <= hi`` with no feasible y, find the smallest slack s
with ``lo <= C y + s <= hi`` and return the relaxed bounds ``lo - s, hi - s``:

1. slack on the non-physical rows only (joint position and speed look-ahead bounds, the
   torque rate: one least-squares over them all), the torque envelope, contact forces and
   friction cone staying hard: ``min |s_j|^2``;
2. if that is infeasible, slack on every row, the physical rows' violations weighing 1e4
   times more (a pulling foot or a friction excess as a last resort).
"""

from __future__ import annotations

import numpy as np

from raven_wbc.controllers.qp import LevelSolver, check_qp
from raven_wbc.exceptions import InfeasibleStackError

PHYSICAL_WEIGHT = 1e4
"""Weight of a physical row's squared violation relative to a look-ahead row's (stage 2)."""


def _padded(lo: np.ndarray, hi: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    # Pad the relaxed bounds slightly: the exact minimum leaves a single feasible point, on
    # which the proximal solvers stall.
    pad = 1e-9 * (1.0 + np.abs(s))
    return lo - s - pad, hi - s + pad, float(np.abs(s).max(initial=0.0))


def relax_hard_rows(
    C: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    physical: np.ndarray,
    *,
    exact: LevelSolver,
    proximal: LevelSolver,
    epsilon: float,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Relaxed bounds (lo', hi') and the largest slack (scaled rows).

    Args:
        C: the scaled hard rows on y (p, d).
        lo: their lower bounds (p,).
        hi: their upper bounds (p,).
        physical: True for rows of physical limits.
        exact: an exact active-set solver (quadprog).
        proximal: the back-end's solver for stage 2 (falls back to ``exact``).
        epsilon: Tikhonov term of the Hessians.

    Raises:
        InfeasibleStackError: not even the violation could be minimized.
    """
    d, p = C.shape[1], C.shape[0]
    heuristic = np.flatnonzero(~physical)
    j = heuristic.size
    if j:
        sel = np.zeros((p, j))
        sel[heuristic, np.arange(j)] = 1.0
        C1 = np.hstack([C, sel])
        H1 = np.zeros((d + j, d + j))
        H1[d:, d:] = np.eye(j)
        H1 += epsilon * np.eye(d + j)
        check_qp(H1, np.zeros(d + j), C1, lo, hi, level="hard (relaxation)", symmetric=True)
        sol = exact.solve(H1, np.zeros(d + j), C1, lo, hi)
        if sol.ok:
            s = np.zeros(p)
            s[heuristic] = sol.x[d:]
            return _padded(lo, hi, s)
    weights = np.where(physical, 1.0, 1.0 / np.sqrt(PHYSICAL_WEIGHT))
    A = np.hstack([np.zeros((p, d)), np.diag(weights)])
    C2 = np.hstack([C, np.eye(p)])
    H = A.T @ A + epsilon * np.eye(d + p)
    lo_f = np.where(np.isfinite(lo), lo, -1e20)
    hi_f = np.where(np.isfinite(hi), hi, 1e20)
    check_qp(H, np.zeros(d + p), C2, lo_f, hi_f, level="hard (relaxation)", symmetric=True)
    sol = proximal.solve(H, np.zeros(d + p), C2, lo_f, hi_f)
    if not sol.ok:  # exact active-set fallback
        sol = exact.solve(H, np.zeros(d + p), C2, lo, hi)
    if not sol.ok:
        raise InfeasibleStackError(
            "could not even minimize the hard-constraint violation",
            level="hard",
            status=sol.status,
        )
    return _padded(lo, hi, sol.x[d:])
