"""Rigid-body terms, constrained forward dynamics and the impact map.

Equation of motion (ground-reaction sign convention, see :mod:`raven_wbc.core.contact`):

.. math::
    M(q)\\ddot q + h(q, \\dot q) = S^T \\tau + J_c^T f_c + f_{ext}, \\qquad
    J_c \\ddot q + \\dot J_c \\dot q = r,

with r the Baumgarte-corrected constraint acceleration. We solve the KKT system ourselves
(sizes are tiny) and check its residual: Pinocchio's own contact solvers return NaN or huge
opposing forces on rank-deficient stacks without raising.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import eigenpy
import numpy as np
import pinocchio as pin

from raven_wbc.core.contact import (
    ContactConstraints,
    ContactElement,
    ContactState,
    Element,
    contact_constraints,
    foot_tangential_force,
    support_reactions,
    support_switches,
)
from raven_wbc.core.model import RobotModel, check_vector
from raven_wbc.exceptions import DynamicsError, StateError

KKT_TOLERANCE = 1e-9
"""Relative KKT residual above which a constrained solve raises :class:`DynamicsError`."""


class DynamicsTerms(NamedTuple):
    """Joint-space terms at (q, v).

    Attributes:
        mass_matrix: M(q) (nv, nv), symmetric.
        bias: h(q, v) = C(q, v) v + g(q) (nv,).
    """

    mass_matrix: np.ndarray
    bias: np.ndarray


def compute_terms(
    robot: RobotModel, data: pin.Data, q: np.ndarray, v: np.ndarray, *, checked: bool = False
) -> DynamicsTerms:
    """Compute M, h, joint Jacobians, frame placements, drift accelerations, CoM at (q, v).

    After this call ``data`` serves :func:`contact_constraints`, the task Jacobians and the
    force models for the same (q, v). ``checked=True``: q and v were validated by the caller
    (:meth:`RobotModel.check_configuration`, :meth:`RobotModel.check_velocity`).
    """
    if not checked:
        q = robot.check_configuration(q, limits=False)
        v = robot.check_velocity(v)
    if data.nle.shape[0] != robot.nv:
        raise StateError(
            "data",
            f"was created for another model (nv {data.nle.shape[0]}, this robot's nv "
            f"{robot.nv}); use robot.model.createData()",
        )
    model = robot.model
    pin.computeAllTerms(model, data, q, v)
    pin.updateFramePlacements(model, data)
    # computeAllTerms leaves the zero-acceleration (drift) joint accelerations in data.a:
    # this turns them into the CoM drift data.acom[0] used by CoM tasks.
    pin.centerOfMass(model, data, pin.KinematicLevel.ACCELERATION, False)
    mass = data.M.copy()  # Pinocchio fills the upper triangle only
    lower = robot.lower_triangle
    mass[lower] = mass.T[lower]
    return DynamicsTerms(mass, data.nle.copy())


@dataclass(frozen=True)
class ConstrainedDynamics:
    """Result of a constrained forward-dynamics solve.

    Attributes:
        acceleration: qddot (nv,).
        forces: constraint forces, one per row of ``constraints`` (N, or N m for stop rows).
        constraints: the rows that were enforced.
        kkt_residual: relative residual of the KKT system.
        contact_acceleration: J qddot + Jdot v (m,), equal to the Baumgarte target.
    """

    acceleration: np.ndarray
    forces: np.ndarray
    constraints: ContactConstraints
    kkt_residual: float
    contact_acceleration: np.ndarray


DEPENDENCE_TOLERANCE = 1e-10
"""Singular values of a Delassus matrix below this fraction of the largest count as zero.

The 3D model's structural dependencies (both feet down) show up at 1e-13 to 1e-16; physical
near-singularities at 1e-10 carry forces of no meaning either."""


def minimum_norm_solve(
    matrix: np.ndarray, rhs: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-norm least-squares solution of ``matrix @ x = rhs`` (SVD, relative cut-off).

    ``rhs`` may be a vector or a matrix of right-hand sides (one per column).

    Returns:
        (x, the part of ``rhs`` outside the range of ``matrix``, an orthonormal basis of
        that range (columns)). With dependent contact rows the drift terms are consistent
        and only round-off and Baumgarte terms of dependent rows fall outside the range.

    Raises:
        np.linalg.LinAlgError: the matrix is zero or not finite.
    """
    u, sv, vt = np.linalg.svd(matrix)
    if not sv.size or not np.isfinite(sv).all() or sv[0] <= 0.0:
        raise np.linalg.LinAlgError("zero or non-finite Delassus matrix")
    rank = int(np.sum(sv > DEPENDENCE_TOLERANCE * sv[0]))
    coeffs = u[:, :rank].T @ rhs
    x = vt[:rank].T @ (coeffs / (sv[:rank, None] if coeffs.ndim == 2 else sv[:rank]))
    return x, rhs - u[:, :rank] @ coeffs, u[:, :rank]


class DelassusSolution(NamedTuple):
    """Forces from a Delassus system (see :func:`solve_delassus`).

    Attributes:
        forces: f (m,) or (m, k) for k right-hand sides.
        inconsistent: the part of the right-hand side outside D's range (zero if regular).
        dependent: True if D was treated as singular (dependent rows: minimum-norm forces).
        range_basis: orthonormal basis (columns) of D's range when ``dependent``, else None:
            only the rows' combinations in it can be enforced.
    """

    forces: np.ndarray
    inconsistent: np.ndarray
    dependent: bool
    range_basis: np.ndarray | None = None


def regular_cholesky(delassus: np.ndarray) -> eigenpy.LLT | None:
    """The Cholesky factor of a clearly regular symmetric Delassus matrix, else None.

    Regular means positive definite, its smallest Cholesky pivot above 1e-6 of its largest
    and its smallest eigenvalue above :data:`DEPENDENCE_TOLERANCE` of its largest (the rank
    cut of :func:`minimum_norm_solve`: a symmetric matrix's eigenvalues are its singular
    values; eigvalsh reads one triangle, so the two agree to the round-off of D's symmetry,
    about 1e-6 relative at the cut, and at half the SVD's cost). The pivots alone
    do not tell: a footprint's nearly dependent rows (the 3D stance on two soles, after a
    0.82 N push) gave a smallest-to-largest pivot ratio of 2e-6 but a singular value ratio
    of 1.5e-11, and, solved as regular, forces of 6e6 N whose round-off failed the KKT
    check.
    """
    chol = eigenpy.LLT(delassus)
    if chol.info() != eigenpy.ComputationInfo.Success:
        return None
    pivots = np.asarray(chol.matrixL()).diagonal() ** 2
    if pivots.min() <= 1e-6 * pivots.max():
        return None
    eigenvalues = np.linalg.eigvalsh(delassus)  # ascending; a symmetric D's singular values
    return chol if eigenvalues[0] > DEPENDENCE_TOLERANCE * eigenvalues[-1] else None


def solve_delassus(delassus: np.ndarray, rhs: np.ndarray, *, symmetric: bool) -> DelassusSolution:
    """Contact forces from the Delassus system D f = rhs (one or several right-hand sides).

    A well-conditioned symmetric D (sticking contacts) is solved by Cholesky; otherwise (sliding
    feet make D unsymmetric; dependent rows make it singular) by :func:`minimum_norm_solve`.
    The simulator and the HQP both call this, so that they take the same decision and the same
    forces at the same state (for sliding feet the HQP plans with its friction margin,
    :attr:`raven_wbc.controllers.hqp.Limits.friction_scale`).
    """
    if symmetric:
        chol = regular_cholesky(delassus)
        if chol is not None:
            sol = np.asarray(chol.solve(rhs)).reshape(rhs.shape)
            return DelassusSolution(sol, np.zeros_like(rhs), False)
    return dependent_solve(delassus, rhs)


def dependent_solve(delassus: np.ndarray, rhs: np.ndarray) -> DelassusSolution:
    """:func:`solve_delassus` for a D that is not clearly regular (its minimum-norm part).

    For a caller that has already tested :func:`regular_cholesky` (the HQP, which solves a
    regular D by QR instead): the same forces as the simulator's, without a second test.
    """
    forces, inconsistent, basis = minimum_norm_solve(delassus, rhs)
    dependent = basis.shape[1] < delassus.shape[0]
    return DelassusSolution(forces, inconsistent, dependent, basis if dependent else None)


def solve_kkt(
    mass: np.ndarray,
    rhs_dyn: np.ndarray,
    jacobian: np.ndarray,
    rhs_con: np.ndarray,
    force_map: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Solve M x - G^T f = rhs_dyn, J x = rhs_con and return (x, f, relative residual).

    G is the force map (default G = J; it differs on sliding contacts). Uses the Schur
    complement: with the Delassus matrix D = J M^-1 G^T, f = D^-1 (rhs_con - J M^-1 rhs_dyn)
    and x = M^-1 (rhs_dyn + G^T f). If the rows are dependent (the 3D model's two feet) D is
    singular and f is the minimum-norm solution D^+ (...): the statically indeterminate part of
    the forces is zero. The part of ``rhs_con`` outside D's range (round-off, Baumgarte terms
    of dependent rows) is then not enforced and not counted in the residual.

    Raises:
        DynamicsError: M is not positive definite, the result is not finite, or the relative
            residual exceeds :data:`KKT_TOLERANCE`.
    """
    m = jacobian.shape[0]
    try:
        llt = eigenpy.LLT(mass)
        if llt.info() != eigenpy.ComputationInfo.Success:
            raise np.linalg.LinAlgError("M is not positive definite")
        if m == 0:
            x = np.asarray(llt.solve(rhs_dyn)).reshape(-1)
            forces = np.zeros(0)
        else:
            gmap = jacobian if force_map is None else force_map
            both = gmap is jacobian or np.array_equal(gmap, jacobian)
            parts = [rhs_dyn, jacobian.T] if both else [rhs_dyn, jacobian.T, gmap.T]
            cols = np.column_stack(parts)
            sol = np.asarray(llt.solve(cols)).reshape(mass.shape[0], -1)
            minv_b, minv_jt = sol[:, 0], sol[:, 1 : 1 + m]
            minv_gt = minv_jt if both else sol[:, 1 + m :]
            rhs_f = rhs_con - jacobian @ minv_b
            delassus = jacobian @ minv_jt if both else jacobian @ minv_gt
            forces, inconsistent, _, _ = solve_delassus(delassus, rhs_f, symmetric=both)
            rhs_con = rhs_con - inconsistent
            x = minv_b + minv_gt @ forces
    except np.linalg.LinAlgError as exc:
        raise DynamicsError(
            f"constrained dynamics is singular ({exc}): the {m} constraint rows must be "
            "independent and M positive definite"
        ) from exc
    r_dyn = mass @ x - (jacobian if force_map is None else force_map).T @ forces - rhs_dyn
    r_con = jacobian @ x - rhs_con
    scale = 1.0 + float(np.abs(rhs_dyn).max(initial=0.0)) + float(np.abs(rhs_con).max(initial=0.0))
    res = float(max(np.abs(r_dyn).max(initial=0.0), np.abs(r_con).max(initial=0.0)) / scale)
    if not np.isfinite(res):
        raise DynamicsError("constrained dynamics returned a non-finite result")
    if res > KKT_TOLERANCE:
        raise DynamicsError(f"KKT residual {res:.3e} exceeds {KKT_TOLERANCE:.0e}", residual=res)
    return x, forces, res


def constrained_dynamics(
    robot: RobotModel,
    terms: DynamicsTerms,
    constraints: ContactConstraints,
    generalized_force: np.ndarray,
    *,
    baumgarte: tuple[float, float] = (0.0, 0.0),
) -> ConstrainedDynamics:
    """Forward dynamics with the given (bilateral) constraint rows.

    Args:
        robot: the robot.
        terms: M and h at the state.
        constraints: rows from :func:`raven_wbc.core.contact.contact_constraints`.
        generalized_force: S^T tau + f_ext (nv,).
        baumgarte: (kp, kd) drift-correction gains (1/s^2, 1/s).

    Raises:
        StateError: ``generalized_force`` is not a finite vector of size nv.
    """
    generalized_force = robot.check_velocity(generalized_force, name="generalized_force")
    kp, kd = baumgarte
    target = constraints.desired_acceleration(kp, kd)
    acc, forces, res = solve_kkt(
        terms.mass_matrix,
        generalized_force - terms.bias,
        constraints.jacobian,
        target,
        constraints.force_map,
    )
    contact_acc = constraints.jacobian @ acc + constraints.drift
    return ConstrainedDynamics(acc, forces, constraints, res, contact_acc)


def unilateral_dynamics(
    robot: RobotModel,
    data: pin.Data,
    q: np.ndarray,
    v: np.ndarray,
    terms: DynamicsTerms,
    state: ContactState,
    generalized_force: np.ndarray,
    *,
    baumgarte: tuple[float, float] = (0.0, 0.0),
    tolerance: float = 1e-9,
    mu: float | None = None,
    cache: dict | None = None,
) -> tuple[ConstrainedDynamics, ContactState, list[tuple[int, ContactElement, float]]]:
    """Constrained dynamics with unilateral elements and Coulomb friction.

    Solves with the active set of ``state``; while some normal (or stop) force is below
    ``-tolerance``, releases the element with the most negative one and solves again. A sole
    on three or more points (:mod:`raven_wbc.core.contact`) counts as one element per hull
    edge, its support row's value: below ``-tolerance`` the active point farthest inside
    that edge is released; else, if a point of its support triangle pulls, the triangle moves
    to one containing the centre of pressure (same rows' span, so the same motion) and the
    solve is repeated. Then, if sticking feet's tangential forces leave the friction cone,
    those feet start sliding together (friction mu f_n along the force each could not
    supply) and the solve is repeated.

    Returns:
        (result, final state, released (foot, element, reaction it would have needed) in
        release order).
    """
    released: list[tuple[int, ContactElement, float]] = []
    mu = robot.friction_coefficient if mu is None else mu
    groups = robot.contact_groups if len(state.feet) > len(robot.feet) else robot.feet
    soles = sum(2 * len(f.points) for f in groups if f.many_points)
    for _ in range(5 * len(state.feet) + len(state.limits) + 1 + soles):
        cons = contact_constraints(robot, data, q, v, state, mu, cache)
        result = constrained_dynamics(robot, terms, cons, generalized_force, baumgarte=baumgarte)
        if cons.normal_rows.size == 0 and not cons.support_kinds:
            return result, state, released
        unilateral = _element_reactions(cons, result.forces)
        if cons.support_kinds:
            unilateral.update(support_reactions(cons, result.forces))
        worst = min(unilateral, key=unilateral.get)  # type: ignore[arg-type]
        if unilateral[worst] >= -tolerance:
            switches = (
                support_switches(robot, cons, result.forces, state, tolerance)
                if cons.support_kinds
                else {}
            )
            if switches:
                feet = list(state.feet)
                for foot, support in switches.items():
                    feet[foot] = feet[foot].supported_by(support)
                state = state.with_feet(feet)
                continue
            slipping = _slipping_feet(state, cons, result.forces, mu)
            if not slipping:
                return result, state, released
            # Every foot outside its cone starts sliding at once, each along the force of
            # this same solve: the result must not depend on the order of the feet.
            feet = list(state.feet)
            for foot, direction in slipping:
                feet[foot] = feet[foot].sliding_along(direction)
            state = state.with_feet(feet)
            continue
        foot, element = worst
        if element is Element.LIMIT:  # ``foot`` is the joint stop's index
            state = ContactState(state.feet, state.limits - {foot})
        else:
            fc = state.feet[foot]
            feet = list(state.feet)
            feet[foot] = fc.with_active(fc.active - {element}, {})
            state = state.with_feet(feet)
        released.append((foot, element, unilateral[worst]))
    raise DynamicsError("contact active-set iteration did not settle")


def _slipping_feet(
    state: ContactState, cons: ContactConstraints, forces: np.ndarray, mu: float
) -> list[tuple[int, np.ndarray]]:
    """Sticking feet whose tangential force exceeds mu f_n, with their friction directions."""
    out = []
    for i, fc in enumerate(state.feet):
        if fc.sliding or not fc.touching:
            continue
        fn, ft = foot_tangential_force(cons, forces, i)
        norm = float(np.linalg.norm(ft))
        if norm > mu * fn * (1.0 + 1e-9) + 1e-12:
            out.append((i, ft / norm))
    return out


def _element_reactions(
    cons: ContactConstraints, forces: np.ndarray
) -> dict[tuple[int, ContactElement], float]:
    out: dict[tuple[int, ContactElement], float] = {}
    for k in cons.normal_rows:
        kind = cons.kinds[k]
        out[(kind.foot, kind.element)] = float(forces[k])
    return out


def impact_map(
    terms: DynamicsTerms, constraints: ContactConstraints, v: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Plastic impact: the velocity after an impact that makes the constraint rows hold.

    Solves M (v+ - v) = J^T Lambda, J v+ = 0, i.e. v+ is the M-orthogonal projection of v onto
    the constraint's null space; kinetic energy cannot increase.

    Returns:
        (v_plus, impulses Lambda (N s, one per row)).

    Raises:
        StateError: ``v`` is not a finite vector of the model's size.
    """
    nv = terms.mass_matrix.shape[0]
    v = check_vector(v, nv, "v")
    if constraints.jacobian.shape[1] != nv:
        raise StateError(
            "constraints", f"have {constraints.jacobian.shape[1]} columns, expected nv = {nv}"
        )
    vplus, impulses, _ = solve_kkt(
        terms.mass_matrix,
        terms.mass_matrix @ v,
        constraints.jacobian,
        np.zeros(constraints.size),
        constraints.force_map,
    )
    return vplus, impulses


def kinetic_energy(terms: DynamicsTerms, v: np.ndarray) -> float:
    """1/2 v^T M v (J)."""
    return 0.5 * float(v @ terms.mass_matrix @ v)


def static_torques(
    robot: RobotModel,
    data: pin.Data,
    q: np.ndarray,
    state: ContactState,
    external: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Motor torques and contact forces that hold ``q`` still (least squares).

    Solves g(q) - f_ext = S^T tau + J^T f for (tau, f) with v = a = 0. The residual is zero
    only if ``q`` is an equilibrium the motors can hold (the passive toe may forbid it).

    Returns:
        (tau, contact forces, residual norm in N / N m).
    """
    v = np.zeros(robot.nv)
    compute_terms(robot, data, q, v)
    cons = contact_constraints(robot, data, q, v, state)
    gravity = pin.computeGeneralizedGravity(robot.model, data, q).copy()
    rhs = gravity - (np.zeros(robot.nv) if external is None else external)
    basis = np.hstack([robot.selection.T, cons.jacobian.T])
    sol, *_ = np.linalg.lstsq(basis, rhs, rcond=None)
    n = robot.selection.shape[0]
    return sol[:n], sol[n:], float(np.linalg.norm(basis @ sol - rhs))
