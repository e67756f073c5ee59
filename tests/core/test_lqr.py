"""The LQR: closed-form cases, the Riccati equation's residual, and its refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from raven_wbc.core.lqr import lqr, solve_continuous_riccati
from raven_wbc.exceptions import ControlDesignError, RavenError


@pytest.mark.parametrize(("a", "q", "r"), [(1.0, 1.0, 1.0), (-2.0, 3.0, 0.5), (5.0, 0.0, 2.0)])
def test_scalar_riccati_matches_its_closed_form(a, q, r):
    # 2 a p - p^2 / r + q = 0, stabilizing root: p = r (a + sqrt(a^2 + q / r)).
    p = solve_continuous_riccati([[a]], [[1.0]], [[q]], [[r]])
    assert p[0, 0] == pytest.approx(r * (a + math.sqrt(a * a + q / r)), rel=1e-10)


def test_double_integrator_gain_is_the_known_one():
    # x'' = u, Q = I, R = 1: K = [1, sqrt(3)], closed-loop poles (-sqrt(3) +- i) / 2.
    design = lqr([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], np.eye(2), [[1.0]])
    np.testing.assert_allclose(design.gain, [[1.0, math.sqrt(3.0)]], rtol=1e-10)
    poles = np.sort_complex(design.closed_loop_poles)
    np.testing.assert_allclose(poles, [(-math.sqrt(3) - 1j) / 2, (-math.sqrt(3) + 1j) / 2])


def test_random_stabilizable_system_solves_the_riccati_equation():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(5, 5))
    b = rng.normal(size=(5, 2))
    q = np.diag(rng.uniform(0.5, 2.0, 5))
    r = np.diag([0.3, 2.0])
    design = lqr(a, b, q, r)
    p = design.riccati
    residual = a.T @ p + p @ a - p @ b @ np.linalg.solve(r, b.T) @ p + q
    assert np.abs(residual).max() < 1e-8 * np.abs(p).max()
    assert np.allclose(p, p.T) and np.linalg.eigvalsh(p).min() > 0
    assert design.closed_loop_poles.real.max() < 0


def test_a_gain_that_leaves_a_mode_drifting_is_refused():
    # Position weighed 1e-14 against the input: the closed loop's slow pole is -1e-7 1/s.
    with pytest.raises(ControlDesignError, match="margin"):
        lqr([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], np.diag([1e-14, 1.0]), [[1.0]])


def test_an_unstable_mode_no_input_moves_is_refused():
    with pytest.raises(ControlDesignError, match="stable eigenvalues|stabilizable"):
        lqr(np.diag([1.0, 2.0]), [[1.0], [0.0]], np.eye(2), [[1.0]])


@pytest.mark.parametrize(
    ("a", "b", "q", "r", "match"),
    [
        (np.eye(2), np.ones((3, 1)), np.eye(2), np.eye(1), "B must have shape"),
        (np.ones((2, 3)), np.ones((2, 1)), np.eye(2), np.eye(1), "A must be a square"),
        (np.eye(2), np.ones((2, 1)), np.eye(3), np.eye(1), "Q must have shape"),
        (np.eye(2), np.ones((2, 1)), np.eye(2), np.zeros((1, 1)), "R must be positive definite"),
        (np.eye(2), np.ones((2, 1)), -np.eye(2), np.eye(1), "Q must be positive semidefinite"),
        (np.eye(2), np.ones((2, 1)), [[1.0, 2.0], [0.0, 1.0]], np.eye(1), "Q must be symmetric"),
        (np.full((2, 2), np.nan), np.ones((2, 1)), np.eye(2), np.eye(1), "non-finite"),
    ],
)
def test_bad_matrices_get_a_clear_error(a, b, q, r, match):
    with pytest.raises(ControlDesignError, match=match) as info:
        lqr(a, b, q, r)
    assert isinstance(info.value, RavenError)
