"""Checks of an HQP solution: cheap invariants every tick, the full re-check on request.

The cheap check (:func:`check_solution`) runs on every tick: the solution is finite and keeps
the scaled hard rows within the tolerance. The full check (:func:`verify_solution`, the
controller's ``verify=True``) rebuilds the *unreduced* problem and measures the equation of
motion, the contact rows and every hard inequality in physical units; tests and the
benchmarks' correctness passes turn it on.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from raven_wbc.controllers.hqp.problem import WholeBodyProblem
from raven_wbc.exceptions import QPError


class Verification(NamedTuple):
    """Residuals of the unreduced problem at a solution x.

    Attributes:
        eom_residual: max |M qddot - S^T tau - G^T f - (f_ext - h)|, relative to
            1 + max |f_ext - h|.
        contact_residual: max contact-row residual (in the Delassus range for dependent
            rows), relative to 1 + max |r_c|.
        max_violation: largest hard-inequality violation (physical units: N m, N, rad/s^2).
        active: names of the hard rows on their bound.
    """

    eom_residual: float
    contact_residual: float
    max_violation: float
    active: list[str]


def scaled_violation(problem: WholeBodyProblem, y: np.ndarray) -> np.ndarray:
    """Violation of each scaled hard row at y (0 inside)."""
    cy = problem.C @ y
    return np.maximum(0.0, np.maximum(cy - problem.upper, problem.lower - cy))


def check_solution(
    problem: WholeBodyProblem, y: np.ndarray, tolerance: float, *, relaxed: bool
) -> None:
    """The invariants checked on every tick: y finite, scaled hard rows kept.

    Raises:
        QPError: a non-finite solution, or a hard row violated beyond ``tolerance`` (in the
            rows' scaled units, what the solvers' tolerances refer to) without relaxation.
    """
    if not np.isfinite(y).all():
        raise QPError("the solver returned a non-finite solution", level="hard")
    if relaxed:
        return
    violation = scaled_violation(problem, y)
    worst = float(violation.max(initial=0.0))
    if worst > tolerance:
        i = int(np.argmax(violation))
        raise QPError(
            f"solution violates hard inequality row {problem.row_names[i]!r} by {worst:.2e} "
            "(scaled rows)",
            level="hard",
        )


def verify_solution(
    problem: WholeBodyProblem, x: np.ndarray, tolerance: float, *, relaxed: bool
) -> Verification:
    """Residuals of the full (unreduced) problem at x; raise if beyond tolerance.

    Raises:
        QPError: the equalities' relative residual or (unless ``relaxed``) a hard row's
            scaled violation exceeds ``tolerance``.
    """
    A_eq, b_eq = problem.A_eq, problem.b_eq
    eq_res = A_eq @ x - b_eq
    nv = problem.mass_matrix.shape[0]
    eom = float(np.abs(eq_res[:nv]).max()) / (1.0 + float(np.abs(b_eq[:nv]).max()))
    # Relative, like the EOM. With dependent rows only their combinations in the
    # Delassus range can hold (solve_delassus): the residual is measured there.
    m = problem.constraints.size
    res_c = eq_res[nv:].copy()  # contact rows, then the unused force slots (f = 0)
    if problem.contact_range is not None:
        res_c[:m] = problem.contact_range @ (problem.contact_range.T @ res_c[:m])
    con = float(np.abs(res_c).max(initial=0.0)) / (1.0 + float(np.abs(b_eq[nv:]).max(initial=0.0)))
    ax = problem.A_in @ x
    violation = np.maximum(0.0, np.maximum(ax - problem.u_in, problem.l_in - ax))
    slack = np.minimum(np.abs(ax - problem.u_in), np.abs(ax - problem.l_in))
    bound = np.minimum(np.abs(problem.l_in), np.abs(problem.u_in))
    bounded = np.isfinite(problem.l_in) | np.isfinite(problem.u_in)
    names = problem.row_names
    active = [names[i] for i in np.flatnonzero(bounded & (slack < 1e-6 * (1.0 + bound)))]
    max_violation = float(violation.max(initial=0.0))
    scaled = violation / problem.row_scale
    worst = float(scaled.max(initial=0.0))
    if worst > tolerance and not relaxed:
        raise QPError(
            f"solution violates hard inequality rows by {max_violation:.2e} "
            f"({worst:.2e} in scaled rows, worst row {names[int(np.argmax(scaled))]!r})",
            level="hard",
        )
    if eom > tolerance or con > tolerance:
        raise QPError(
            f"solution violates the hard equalities (EOM {eom:.2e}, contact {con:.2e})",
            level="hard",
        )
    return Verification(eom, con, max_violation, active)


def physical_violation(problem: WholeBodyProblem, x: np.ndarray) -> float:
    """Largest hard-inequality violation at x in physical units (N m, N, rad/s^2)."""
    ax = problem.A_in @ x
    return float(np.maximum(0.0, np.maximum(ax - problem.u_in, problem.l_in - ax)).max(initial=0.0))
