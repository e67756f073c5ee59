"""Linear-quadratic regulator of a continuous-time linear system.

For :math:`\\dot x = A x + B u` and the cost :math:`\\int_0^\\infty x^T Q x + u^T R u\\, dt`
the optimal feedback is :math:`u = -K x`, :math:`K = R^{-1} B^T P`, with P the stabilizing
solution of the continuous algebraic Riccati equation

.. math::

    A^T P + P A - P B R^{-1} B^T P + Q = 0.

:func:`solve_continuous_riccati` finds P from the stable invariant subspace of the
Hamiltonian matrix (eigenvector method: the sizes here are a few states), then checks the
equation's residual and the closed loop's stability margin: a system that is not
stabilizable, a mode on the imaginary axis that Q does not weigh, or weights so lopsided that
a closed-loop pole sits at the imaginary axis raise
:class:`~raven_wbc.exceptions.ControlDesignError` instead of returning a gain that does not
stabilize.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from raven_wbc.exceptions import ControlDesignError

RICCATI_TOLERANCE = 1e-8
"""Largest accepted Riccati residual, relative to the size of its terms."""
STABILITY_MARGIN = 1e-5
"""Smallest accepted distance of the closed-loop poles from the imaginary axis, relative to
the largest pole's modulus (at least 1/s): a pole nearer the axis is a mode left drifting."""


class LqrGain(NamedTuple):
    """An LQR design.

    Attributes:
        gain: K (m, n): the feedback u = -K x.
        riccati: P (n, n), symmetric positive semidefinite (definite when Q is): x^T P x
            is the cost to go.
        closed_loop_poles: eigenvalues of A - B K (n,), all with negative real parts.
    """

    gain: np.ndarray
    riccati: np.ndarray
    closed_loop_poles: np.ndarray


def _check_matrices(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> None:
    """Shapes, finiteness, symmetry and definiteness of (A, B, Q, R)."""
    n = a.shape[0] if a.ndim == 2 else -1
    if a.ndim != 2 or a.shape != (n, n) or n == 0:
        raise ControlDesignError(f"A must be a square matrix, got shape {a.shape}")
    if b.ndim != 2 or b.shape[0] != n or b.shape[1] == 0:
        raise ControlDesignError(f"B must have shape ({n}, m), got {b.shape}")
    m = b.shape[1]
    if q.shape != (n, n):
        raise ControlDesignError(f"Q must have shape ({n}, {n}), got {q.shape}")
    if r.shape != (m, m):
        raise ControlDesignError(f"R must have shape ({m}, {m}), got {r.shape}")
    for name, x in (("A", a), ("B", b), ("Q", q), ("R", r)):
        if not np.all(np.isfinite(x)):
            raise ControlDesignError(f"{name} has non-finite entries")
    for name, x in (("Q", q), ("R", r)):
        if not np.allclose(x, x.T, atol=1e-12 * max(1.0, np.abs(x).max())):
            raise ControlDesignError(f"{name} must be symmetric")
    if np.linalg.eigvalsh(q).min() < -1e-12 * max(1.0, np.abs(q).max()):
        raise ControlDesignError("Q must be positive semidefinite")
    if np.linalg.eigvalsh(r).min() <= 0.0:
        raise ControlDesignError("R must be positive definite")


def solve_continuous_riccati(
    a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray
) -> np.ndarray:
    """The stabilizing solution P of A^T P + P A - P B R^-1 B^T P + Q = 0.

    The Hamiltonian H = [[A, -B R^-1 B^T], [-Q, -A^T]] has its eigenvalues in pairs
    (lambda, -lambda); the n eigenvectors [X; Y] of the stable ones give P = Y X^-1.

    Raises:
        ControlDesignError: bad shapes or values, no stabilizing solution (the stable
            subspace is not a graph over x: (A, B) not stabilizable, or a mode on the
            imaginary axis that Q does not weigh), or a residual above
            :data:`RICCATI_TOLERANCE`.
    """
    a, b, q, r = (np.asarray(x, dtype=float) for x in (a, b, q, r))
    _check_matrices(a, b, q, r)
    n = a.shape[0]
    coupling = b @ np.linalg.solve(r, b.T)
    hamiltonian = np.block([[a, -coupling], [-q, -a.T]])
    values, vectors = np.linalg.eig(hamiltonian)
    scale = max(1.0, float(np.abs(values).max()))
    stable = values.real < -1e-9 * scale
    if int(stable.sum()) != n:
        raise ControlDesignError(
            f"the Hamiltonian has {int(stable.sum())} stable eigenvalues for {n} states: "
            "eigenvalues on the imaginary axis (a mode on the axis that Q does not weigh, "
            "or that B cannot move)"
        )
    x_part, y_part = vectors[:n, stable], vectors[n:, stable]
    if np.linalg.cond(x_part) > 1e12:
        raise ControlDesignError("no stabilizing Riccati solution: (A, B) is not stabilizable")
    p = np.real(y_part @ np.linalg.inv(x_part))
    p = 0.5 * (p + p.T)
    residual = a.T @ p + p @ a - p @ coupling @ p + q
    size = max(1.0, float(np.abs(a.T @ p).max()), float(np.abs(q).max()))
    if float(np.abs(residual).max()) > RICCATI_TOLERANCE * size:
        raise ControlDesignError(
            f"Riccati residual {float(np.abs(residual).max()):.3e} exceeds "
            f"{RICCATI_TOLERANCE:.0e} (relative {size:.3e}): ill-conditioned design"
        )
    return p


def lqr(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> LqrGain:
    """The LQR gain of (A, B) for the weights (Q, R): u = -K x.

    Raises:
        ControlDesignError: see :func:`solve_continuous_riccati`; also a closed loop whose
            slowest pole is not at least :data:`STABILITY_MARGIN` (relative to the largest
            pole's size) left of the imaginary axis: a gain that leaves a mode drifting.
    """
    p = solve_continuous_riccati(a, b, q, r)
    b = np.asarray(b, dtype=float)
    gain = np.linalg.solve(np.asarray(r, dtype=float), b.T @ p)
    poles = np.linalg.eigvals(np.asarray(a, dtype=float) - b @ gain)
    margin = STABILITY_MARGIN * max(1.0, float(np.abs(poles).max()))
    if not np.all(poles.real < -margin):
        raise ControlDesignError(
            f"the LQR closed loop is not stable with a margin: its slowest pole has real part "
            f"{float(poles.real.max()):.3e} (needs < {-margin:.1e}): weigh every state that "
            "must return (Q) against the inputs (R)"
        )
    return LqrGain(gain, p, poles)
