"""Hierarchical QP whole-body controller (strict priorities) on ProxQP.

Decision variables ``x = (qddot, tau, f)`` with ``f`` padded to the largest contact-row count,
so that every QP keeps its size across contact phases.

**Hard level** (never traded against a task):

* equations of motion ``M qddot - S^T tau - G^T f = f_ext - h`` (springs, thrust, aero in f_ext);
* contact acceleration ``J_c qddot = -Jdot_c v - K_d J_c v - K_p e`` (the simulator's
  Baumgarte correction), padded force slots ``f_k = 0``;
* torque-speed envelope ``tau_min(v) <= tau <= tau_max(v)``, at the tick's speed and on the
  motor line at the speed reached after one control period, ``v + T qddot`` (so that the
  held torque stays inside the envelope while the joint accelerates);
* unilateral contact ``f_n >= f_min`` (and stop torque >= 0); friction pyramid ``F f <= 0``;
* joint position and speed limits as acceleration bounds on the actuated joints.

The equalities are eliminated once per tick: their solution set is affine in the torques,
``x = x_p + Z_0 tau`` (the constrained forward dynamics as a function of tau: one solve with
M, one with the Delassus matrix), so each level is a small QP in y = tau subject only to
inequalities. This avoids re-imposing near-dependent equalities (on ProxQP, re-imposing a
higher level's residuals as equalities returned points violating them, or hit max_iter,
when tasks conflicted with active torque limits) and shrinks every QP to the number of
motors.

**Task levels**, in priority order: level k minimizes ``|| T_k y - t_k ||^2`` over the
optimal set of the levels above. Because the objective is strictly convex in ``T_k y``, that
optimal set is exactly ``{y feasible : T_k y = T_k y_k*}``: the next level works in
``y = y_k* + Z_k w`` with ``Z_k`` the null space of ``T_k`` restricted to the current
parametrization. A final regularization level (small qddot, torques and forces) makes the
solution unique.

Back-ends: ``proxqp`` (one persistent ProxQP problem per level, warm-started with update +
solve), ``qpsolvers:<name>`` (the same levels through qpsolvers), ``daqp-native`` (DAQP's
own hierarchical mode on the identical y-space problem) and ``weighted`` (one QP with
priorities turned into weights, TSID-style, for comparison).

Infeasible hard constraints: ``on_infeasible="raise"`` raises
:class:`~raven_wbc.exceptions.InfeasibleStackError`; ``"relax"`` first minimizes the violation
of the hard inequalities, keeps that minimum as the new hard set, reports it in
``info["hard_violation"]`` and proceeds.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import daqp
import eigenpy
import numpy as np

from raven_wbc.actuators import ActuatorModel
from raven_wbc.contact import (
    ContactConstraints,
    contact_constraints,
    max_constraint_rows,
    max_friction_rows,
)
from raven_wbc.controllers.base import ControlCommand, RobotState
from raven_wbc.controllers.qp import LevelSolution, LevelSolver, check_qp, make_level_solver
from raven_wbc.dynamics import DynamicsTerms, compute_terms, solve_delassus
from raven_wbc.exceptions import ConfigError, InfeasibleStackError, QPError, UnknownNameError
from raven_wbc.forces import external_forces
from raven_wbc.model import RobotModel
from raven_wbc.tasks.base import Task, TaskEquation, TaskReference, check_references

ReferenceSource = Callable[[float, RobotState], dict[str, TaskReference]]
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


@dataclass(frozen=True)
class Limits:
    """Which physical limits the hard level enforces, and how.

    Attributes:
        torque: the torque-speed envelope.
        unilateral: normal forces >= ``min_normal_force`` and stop torque >= 0.
        friction: friction pyramid with the robot's friction coefficient.
        joint_position: joint position limits as acceleration bounds over ``horizon``.
        joint_speed: joint speed limits as acceleration bounds over ``speed_horizon``.
        min_normal_force: floor of each normal force (N).
        horizon: look-ahead (s) turning position limits into acceleration bounds.
        speed_horizon: look-ahead (s) for speed limits (typically the control period).
        torque_scale: fraction of the stall torque the controller may use.
        friction_scale: fraction of the friction coefficient the controller plans with
            (< 1 keeps a margin: the torques are held over the control period while the
            state moves, so a plan exactly on the cone slips in the next integration step).
            It scales the friction pyramid and the friction of sliding feet alike.
    """

    torque: bool = True
    unilateral: bool = True
    friction: bool = True
    joint_position: bool = True
    joint_speed: bool = True
    min_normal_force: float = 0.0
    horizon: float = 0.05
    speed_horizon: float = 1e-3
    torque_scale: float = 1.0
    friction_scale: float = 1.0

    def __post_init__(self) -> None:
        for name in ("torque_scale", "friction_scale"):
            value = getattr(self, name)
            if not 0.0 < value <= 1.0:
                raise ConfigError(f"limits {name} must be in (0, 1], got {value}")


@dataclass(frozen=True)
class Regularization:
    """Weights of the last level, min w_q |qddot|^2 + w_tau |tau|^2 + w_f |f|^2.

    ``epsilon`` is a tiny Tikhonov term added to every level's Hessian (numerical only).
    """

    qddot: float = 1e-4
    torque: float = 1e-3
    force: float = 1e-5
    epsilon: float = 1e-10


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


class WholeBodyProblem(NamedTuple):
    """The QP data of one control tick, reduced to the null space of the hard equalities.

    ``x = x_p + Z0 y``; hard inequalities ``lower <= C y <= upper``; task blocks
    ``(T_k, t_k)``; row names for reporting active constraints.
    """

    x_p: np.ndarray
    Z0: np.ndarray
    C: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    row_names: tuple[str, ...]
    blocks: tuple[tuple[str, np.ndarray, np.ndarray], ...]
    A_eq: np.ndarray
    b_eq: np.ndarray
    A_in: np.ndarray
    l_in: np.ndarray
    u_in: np.ndarray
    constraints: ContactConstraints
    equations: tuple[TaskEquation, ...]
    row_scale: np.ndarray
    contact_range: np.ndarray | None = None

    def level_residuals(self, y: np.ndarray) -> list[float]:
        """|| T_k y - t_k || of every level at ``y``."""
        return [_norm(T @ y - t) for _, T, t in self.blocks]


UNCONTROLLABLE = 1e-10
"""A level whose matrix in the remaining freedom is this small relative to its task's is
skipped: the freedom left cannot move it (the noise would otherwise be amplified)."""
FEASIBILITY_TOLERANCE = 1e-7
"""Largest violation of a level's (scaled) inequality rows accepted from a solver."""
_FULL_V = int(eigenpy.DecompositionOptions.ComputeFullV)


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


def nullspace(matrix: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
    """Orthonormal basis (columns) of the null space of ``matrix`` (SVD, relative tolerance)."""
    n = matrix.shape[1]
    if matrix.shape[0] == 0:
        return np.eye(n)
    if matrix.shape[0] == 1 and n <= 2:  # the planar model's common case, in closed form
        row = matrix[0]
        norm = float(np.sqrt(row @ row))
        if norm <= tolerance * max(1.0, norm):
            return np.eye(n)
        return np.zeros((1, 0)) if n == 1 else np.array([[-row[1]], [row[0]]]) / norm
    svd = eigenpy.HhJacobiSVD(np.ascontiguousarray(matrix), _FULL_V)
    sv = svd.singularValues()
    rank = int(np.sum(sv > tolerance * max(1.0, float(sv[0])))) if sv.size else 0
    return np.asarray(svd.matrixV())[:, rank:]


class HQPController:
    """Hierarchical QP controller.

    Args:
        robot: the robot.
        tasks: tasks in priority order; or a list of lists (tasks sharing a level).
        reference: t, state -> {task name: TaskReference}.
        backend: one of :data:`BACKENDS`.
        limits: which limits to enforce (:class:`Limits`).
        regularization: last-level weights (:class:`Regularization`).
        weights: per-level weights for ``backend="weighted"`` (default 10^(-3k)).
        eps_abs: solver tolerance; max_iter: solver iteration cap.
        on_infeasible: ``"raise"`` or ``"relax"`` (see module docstring).
        throttle: the propeller schedule the controller commands (known thrust).
        baumgarte: contact drift correction (must match the simulator's).
        aero: include aerodynamics in the controller's model.
        friction: friction coefficient the controller assumes (default: the robot's).
        check_tolerance: largest equation-of-motion residual and inequality violation
            accepted in the final solution; beyond it :class:`QPError` is raised.
        shortcut: skip the solver for a level whose unconstrained optimum is feasible (exact;
            the benchmark measures both).
    """

    def __init__(
        self,
        robot: RobotModel,
        tasks: Sequence[Task] | Sequence[Sequence[Task]],
        reference: ReferenceSource,
        *,
        backend: str = "proxqp",
        limits: Limits | None = None,
        regularization: Regularization | None = None,
        weights: Sequence[float] | None = None,
        eps_abs: float = 1e-9,
        max_iter: int = 200,
        on_infeasible: str = "relax",
        throttle: Callable[[float], float] | None = None,
        baumgarte: tuple[float, float] = (400.0, 40.0),
        aero: bool = True,
        friction: float | None = None,
        check_tolerance: float = 1e-6,
        shortcut: bool = True,
    ) -> None:
        if backend not in BACKENDS:
            raise UnknownNameError("back-end", backend, BACKENDS)
        if on_infeasible not in POLICIES:
            raise UnknownNameError("infeasibility policy", on_infeasible, POLICIES)
        self.robot = robot
        self.levels: list[list[Task]] = [
            list(t) if isinstance(t, list | tuple) else [t]  # type: ignore[list-item]
            for t in tasks
        ]
        names = [t.name for level in self.levels for t in level]
        if len(set(names)) != len(names):
            raise ConfigError(f"task names must be unique, got {names}")
        self.reference = reference
        self.backend = backend
        self.limits = limits or Limits()
        self.reg = regularization or Regularization()
        n_levels = len(self.levels) + 1
        self.weights = (
            list(weights) if weights is not None else [10.0 ** (-3 * k) for k in range(n_levels)]
        )
        if len(self.weights) != n_levels:
            raise ConfigError(
                f"weights: need {n_levels} values (tasks + regularization), got {len(self.weights)}"
            )
        self.eps_abs = eps_abs
        self.max_iter = max_iter
        self.on_infeasible = on_infeasible
        self.throttle = throttle or (lambda t: 0.0)
        self.baumgarte = baumgarte
        self.aero = aero
        # The margin applies to the whole friction model the controller plans with: the
        # pyramid of sticking feet and the friction force mu f_n of sliding ones. For a sliding
        # foot the plan therefore under-estimates the friction the simulator applies, by
        # design: it does not count on the slide's help, and the slide ends sooner than
        # planned (planning it exactly lost talos_legs to pushes of 40 and 80 N that this
        # recovers from; benchmarks/push_recovery.py).
        self.mu = (
            robot.friction_coefficient if friction is None else friction
        ) * self.limits.friction_scale
        self.check_tolerance = check_tolerance
        self.shortcut = shortcut
        self.actuator = ActuatorModel(robot, torque_scale=self.limits.torque_scale)
        self.data = robot.model.createData()
        self.nv = robot.nv
        self.na = len(robot.actuated_v)
        self.m_max = max_constraint_rows(robot)
        self.n = self.nv + self.na + self.m_max
        self._act_q = robot.actuated_q
        self._solvers: dict[str, LevelSolver] = {}
        self._last_relaxed = False
        self._build_templates()
        self._row_cache: dict = {}
        self._eye_na = np.eye(self.na)
        self._quadprog: LevelSolver | None = None
        self._level_names = ["+".join(t.name for t in level) for level in self.levels]
        self._tasks = [task for level in self.levels for task in level]
        self._reg_weights = np.concatenate(
            [
                np.full(self.nv, np.sqrt(self.reg.qddot)),
                np.full(self.na, np.sqrt(self.reg.torque)),
                np.full(self.m_max, np.sqrt(self.reg.force)),
            ]
        )

    # ------------------------------------------------------------------ API
    def reset(self) -> None:
        """Drop the persistent QP problems (warm starts) and reset the reference."""
        self._solvers = {}
        reset = getattr(self.reference, "reset", None)
        if reset is not None:
            reset()

    @property
    def level_names(self) -> list[str]:
        """Names of the levels, regularization last."""
        return ["+".join(t.name for t in level) for level in self.levels] + ["regularization"]

    def compute(self, state: RobotState, t: float) -> ControlCommand:
        """Torques, expected accelerations and contact forces for ``state`` at ``t``."""
        tic = time.perf_counter()
        robot = self.robot
        q = robot.check_configuration(state.q, limits=False)
        v = robot.check_velocity(state.v)
        terms = compute_terms(robot, self.data, q, v)
        ext = external_forces(robot, self.data, q, float(self.throttle(t)), aero=self.aero)
        t_model = time.perf_counter()
        refs = self.reference(t, state)
        refs = check_references(self._tasks, refs)
        plan = getattr(self.reference, "contact_plan", None)
        planned = plan(t, state) if plan is not None else None
        if planned is not None:
            state = RobotState(state.q, state.v, planned)
        problem = self.assemble(state, terms, ext.total, refs)
        t_assembly = time.perf_counter()
        y, level_results, info = self.solve(problem)
        t_solve = time.perf_counter()
        x = problem.x_p + problem.Z0 @ y
        qddot, tau = x[: self.nv], x[self.nv : self.nv + self.na]
        forces = x[self.nv + self.na : self.nv + self.na + problem.constraints.size]
        self._last_relaxed = bool(info.get("relaxed", False))
        info.update(self.verify(problem, x, terms, ext.total))
        if info.get("relaxed"):
            info["hard_violation"] = info["max_violation"]  # physical units, not scaled rows
        info["levels"] = level_results
        info["task_errors"] = {eq.name: eq.error.copy() for eq in problem.equations}
        info["timing_us"] = {
            "model": (t_model - tic) * 1e6,
            "assembly": (t_assembly - t_model) * 1e6,
            "solve": (t_solve - t_assembly) * 1e6,
            "levels": [lr.solve_us for lr in level_results],
        }
        info["step_us"] = (time.perf_counter() - tic) * 1e6
        return ControlCommand(tau.copy(), qddot.copy(), forces.copy(), info)

    # ------------------------------------------------------------------ assembly
    def assemble(
        self,
        state: RobotState,
        terms: DynamicsTerms,
        external: np.ndarray,
        references: dict[str, TaskReference],
    ) -> WholeBodyProblem:
        """Build the reduced QP data of this tick (``data`` holds the state's kinematics)."""
        robot, nv, na, n = self.robot, self.nv, self.na, self.n
        q, v = state.q, state.v
        cons = contact_constraints(
            robot,
            self.data,
            q,
            v,
            state.contact,
            self.mu,
            self._row_cache,
        )
        m = cons.size
        if m > self.m_max:
            raise QPError(f"{m} contact rows exceed the {self.m_max} the problem was sized for")
        f0 = nv + na
        # Hard equalities, kept whole for the final check.
        A_eq = np.zeros((nv + self.m_max, n))
        b_eq = np.zeros(nv + self.m_max)
        A_eq[:nv, :nv] = terms.mass_matrix
        A_eq[:nv, nv:f0] = -robot.selection.T
        A_eq[:nv, f0 : f0 + m] = -cons.force_map.T
        b_eq[:nv] = external - terms.bias
        target = cons.desired_acceleration(*self.baumgarte)
        A_eq[nv : nv + m, :nv] = cons.jacobian
        b_eq[nv : nv + m] = target
        for k in range(m, self.m_max):
            A_eq[nv + k, f0 + k] = 1.0
        # Their solution set is affine in the torques: x = x_p + Z0 tau, the constrained
        # forward dynamics as a function of tau (one M solve, one Delassus solve).
        minv = np.asarray(
            eigenpy.LLT(terms.mass_matrix).solve(
                np.hstack([b_eq[:nv, None], robot.selection.T, cons.force_map.T])
            )
        ).reshape(nv, -1)
        a0, a_s, a_g = minv[:, 0], minv[:, 1 : 1 + na], minv[:, 1 + na :]
        x_p = np.zeros(n)
        Z0 = np.zeros((n, na))
        Z0[nv:f0] = self._eye_na
        if m:
            delassus = cons.jacobian @ a_g
            rhs = np.hstack([(target - cons.jacobian @ a0)[:, None], -cons.jacobian @ a_s])
            # The same decision and forces as the simulator (dynamics.solve_delassus): with
            # dependent rows (3D feet) the minimum-norm forces; the inconsistent part of the
            # Baumgarte targets of dependent rows is dropped.
            try:
                sol, inconsistent, dependent, contact_range = solve_delassus(
                    delassus, rhs, symmetric=np.array_equal(cons.force_map, cons.jacobian)
                )
            except np.linalg.LinAlgError as exc:
                raise QPError(f"contact rows: {exc}", level="hard") from None
            if dependent:
                target = target - inconsistent[:, 0]
                b_eq[nv : nv + m] = target
            else:  # regular: pivoted QR is the more accurate on ill-conditioned levels
                sol = np.asarray(eigenpy.ColPivHouseholderQR(delassus).solve(rhs)).reshape(m, -1)
            f_0, f_tau = sol[:, 0], sol[:, 1:]
            x_p[:nv] = a0 + a_g @ f_0
            Z0[:nv] = a_s + a_g @ f_tau
            x_p[f0 : f0 + m] = f_0
            Z0[f0 : f0 + m] = f_tau
        else:
            x_p[:nv] = a0
            Z0[:nv] = a_s
            contact_range = None
        # Hard inequalities (fixed row count).
        A_in, l_in, u_in, names = self._inequalities(state, cons)
        C = A_in @ Z0
        offset = A_in @ x_p
        # Scale each row once per tick (the levels inherit it): the solution does not change,
        # the conditioning of every level's QP does.
        norms = np.sqrt(np.einsum("ij,ij->i", C, C))
        norms[norms < 1e-12] = 1.0
        C = C / norms[:, None]
        lower = (l_in - offset) / norms
        upper = (u_in - offset) / norms
        blocks = []
        equations = []
        for level, level_name in zip(self.levels, self._level_names, strict=False):
            if len(level) == 1:
                task = level[0]
                if task.name not in references:
                    raise UnknownNameError("task reference", task.name, references)
                eq = task.compute_equation(
                    robot, self.data, q, v, references[task.name], checked=True
                )
                equations.append(eq)
                J, b = eq.jacobian, eq.target
            else:
                eqs = []
                for task in level:
                    if task.name not in references:
                        raise UnknownNameError("task reference", task.name, references)
                    eqs.append(
                        task.compute_equation(
                            robot, self.data, q, v, references[task.name], checked=True
                        )
                    )
                equations.extend(eqs)
                J = np.vstack([e.jacobian for e in eqs])
                b = np.concatenate([e.target for e in eqs])
            blocks.append((level_name, J @ Z0[:nv], b - J @ x_p[:nv]))
        w = self._reg_weights
        blocks.append(("regularization", w[:, None] * Z0, -w * x_p))
        problem = WholeBodyProblem(
            x_p,
            Z0,
            C,
            lower,
            upper,
            names,
            tuple(blocks),
            A_eq,
            b_eq,
            A_in,
            l_in,
            u_in,
            cons,
            tuple(equations),
            norms,
            contact_range,
        )
        self.check_problem(problem)
        return problem

    def check_problem(self, problem: WholeBodyProblem) -> None:
        """Validate the tick's QP data once (finite, l <= u); every level derives from it.

        Raises:
            QPError: NaN or inf in the data (e.g. from a NaN state or reference), or a row with
                l > u (the message names the row).
        """
        # The task blocks are products of Z0, x_p and the task equations, whose references
        # were validated in compute(): checking C, x_p and Z0 covers every level.
        # C = A_in Z0 / norms is finite exactly when Z0 is.
        if not np.isfinite(problem.C.sum() + problem.x_p.sum()):
            bad = [
                name
                for name, T, t in problem.blocks
                if not (np.isfinite(T).all() and np.isfinite(t).all())
            ]
            raise QPError(f"non-finite QP data (levels {bad or 'hard'})", level="hard")
        ordered = problem.lower <= problem.upper
        if not ordered.all():
            i = int(np.flatnonzero(~ordered)[0])
            raise QPError(
                f"hard row {problem.row_names[i]!r} has lower bound "
                f"{problem.lower[i]:.6g} > upper bound {problem.upper[i]:.6g} (or "
                "NaN); bounds must satisfy l <= u",
                level="hard",
            )

    def _inequalities(
        self, state: RobotState, cons: ContactConstraints
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[str, ...]]:
        """Hard inequality rows on x: torques, force slots, friction pyramid, joint accelerations.

        The row count is fixed (inactive rows get infinite bounds) so the QPs keep their size.
        """
        robot, na, lim = self.robot, self.na, self.limits
        pattern = self._names_cache.get(cons.kinds)
        if pattern is None:
            pattern = self._inequality_pattern(cons)
            self._names_cache[cons.kinds] = pattern
        A_in, lo_static, hi_static, names = pattern
        lo = lo_static.copy()
        hi = hi_static.copy()
        r1 = lo.shape[0] - na
        if lim.torque:
            bounds = self.actuator.bounds(state.v)
            lo[:na] = bounds.lower
            hi[:na] = bounds.upper
            stall = self.actuator.stall_torque
            drop = stall * state.v[robot.actuated_v] / self.actuator.speed_limit
            lo[r1 - na : r1] = -stall - drop
            hi[r1 - na : r1] = stall - drop
        q, v = state.q, state.v
        qa, va = q[self._act_q], v[robot.actuated_v]
        a_lo, a_hi = lo[r1:], hi[r1:]  # views
        if lim.joint_position:
            h = lim.horizon
            a_lo[:] = 2.0 * (self._q_lower - qa - h * va) / h**2
            a_hi[:] = 2.0 * (self._q_upper - qa - h * va) / h**2
        if lim.joint_speed:
            vh = lim.speed_horizon
            np.maximum(a_lo, (-self._v_max - va) / vh, out=a_lo)
            np.minimum(a_hi, (self._v_max - va) / vh, out=a_hi)
        crossed = a_lo > a_hi
        if crossed.any():  # beyond a limit already: a single braking acceleration
            mid = 0.5 * (a_lo + a_hi)
            a_lo[crossed] = mid[crossed]
            a_hi[crossed] = mid[crossed]
        return A_in, lo, hi, names

    def _inequality_pattern(
        self, cons: ContactConstraints
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[str, ...]]:
        """Rows and state-independent bounds for one contact-row layout (cached)."""
        robot, nv, na, lim = self.robot, self.nv, self.na, self.limits
        f0 = nv + na
        inf = np.inf
        A_in = self._A_in_template.copy()
        lo = np.full(A_in.shape[0], -inf)
        hi = np.full(A_in.shape[0], inf)
        m = cons.size
        if lim.unilateral and m:
            for k in cons.normal_rows:
                lo[na + k] = lim.min_normal_force if cons.kinds[k].axis == "z" else 0.0
        r0 = na + self.m_max
        if lim.friction and m:
            fric = cons.friction  # built with self.mu by contact_constraints
            A_in[r0 : r0 + fric.shape[0], f0 : f0 + m] = fric
            hi[r0 : r0 + fric.shape[0]] = 0.0
        slot = [f"f_slot{k}" for k in range(self.m_max)]
        for k, kind in enumerate(cons.kinds):
            slot[k] = f"f_{robot.feet[kind.foot].name}_{kind.element.value}_{kind.axis}"
        names = (
            tuple(f"tau_{a}" for a in robot.actuated_names)
            + tuple(slot)
            + tuple(f"friction_{k}" for k in range(self._n_fric))
            + tuple(f"tau_end_{a}" for a in robot.actuated_names)
            + tuple(f"qddot_{a}" for a in robot.actuated_names)
        )
        A_in.setflags(write=False)
        return A_in, lo, hi, names

    def _build_templates(self) -> None:
        robot, nv, na, n = self.robot, self.nv, self.na, self.n
        f0 = nv + na
        self._n_fric = max_friction_rows(robot)
        p = 3 * na + self.m_max + self._n_fric
        A = np.zeros((p, n))
        A[np.arange(na), nv + np.arange(na)] = 1.0
        A[na + np.arange(self.m_max), f0 + np.arange(self.m_max)] = 1.0
        # Envelope at the end of the control period: tau + (tau_s T / w0) qddot on the
        # motor's line at v (the speed reached after T under the commanded acceleration).
        r_end = p - 2 * na
        slope = self.actuator.stall_torque * self.limits.speed_horizon / self.actuator.speed_limit
        A[r_end + np.arange(na), nv + np.arange(na)] = 1.0
        A[r_end + np.arange(na), robot.actuated_v] = slope
        A[p - na + np.arange(na), robot.actuated_v] = 1.0
        self._A_in_template = A
        model = robot.model
        self._q_lower = model.lowerPositionLimit[self._act_q].copy()
        self._q_upper = model.upperPositionLimit[self._act_q].copy()
        self._v_max = robot.speed_limit.copy()
        self._names_cache: dict[tuple, tuple] = {}

    # ------------------------------------------------------------------ solving
    def _solver(self, key: str) -> LevelSolver:
        if key not in self._solvers:
            backend = "proxqp" if self.backend in ("weighted", "daqp-native") else self.backend
            self._solvers[key] = make_level_solver(backend, self.eps_abs, self.max_iter)
        return self._solvers[key]

    def solve(self, problem: WholeBodyProblem) -> tuple[np.ndarray, list[LevelResult], dict]:
        """Solve the hierarchy of ``problem``; returns (y, level results, info)."""
        if self.backend == "weighted":
            return self._solve_weighted(problem)
        if self.backend == "daqp-native":
            return self._solve_daqp_native(problem)
        return self._solve_lexicographic(problem)

    def _qp(
        self, key: str, A: np.ndarray, t: np.ndarray, C: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray, LevelSolution]:
        """Solve min 1/2 |A w - t|^2 s.t. lo <= C w <= hi, objective scaled to O(1).

        Dividing the objective by its largest Hessian entry does not change the solution, but
        without it a 1e-9 absolute tolerance is below the floating-point resolution of levels
        whose Hessian reaches 1e8 (seen with posture tasks) and ProxQP stops at max_iter on an
        interior optimum. The data were validated once per tick (:meth:`check_problem`).
        """
        H = A.T @ A
        scale = max(float(np.abs(H).max(initial=0.0)), 1e-12)
        d = H.shape[0]
        H = H / scale
        H.flat[:: d + 1] += self.reg.epsilon
        g = -(A.T @ t) / scale
        if self.shortcut:
            # The QP's optimum is the unconstrained one whenever that point is feasible: no
            # solver call is needed then (exact; most levels have no active inequality).
            tic = time.perf_counter()
            w = _solve_small(H, -g)
            cw = C @ w
            if bool((cw >= lo - self.eps_abs).all()) and bool((cw <= hi + self.eps_abs).all()):
                return w, LevelSolution(
                    w, True, "UNCONSTRAINED", 0, (time.perf_counter() - tic) * 1e6
                )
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
        if self._quadprog is None:
            self._quadprog = make_level_solver("qpsolvers:quadprog", self.eps_abs)
        H = A.T @ A
        scale = max(float(np.abs(H).max(initial=0.0)), 1e-12)
        H = H / scale
        H.flat[:: H.shape[0] + 1] += max(self.reg.epsilon, 1e-12)
        sol = self._quadprog.solve(H, -(A.T @ t) / scale, C, lo, hi)
        return sol.x, sol._replace(status=f"{sol.status} (quadprog fallback)")

    def _relax(
        self, problem: WholeBodyProblem, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Minimize the violation s of the hard inequalities, lo <= C y + s <= hi, in two stages.

        The joint position and speed bounds (the last rows) are look-ahead heuristics; the
        torque envelope, the contact forces and the friction pyramid are physics. Stage 1
        relaxes the joint bounds only, the physical rows staying hard; only if that is
        infeasible does stage 2 relax every row, the physical rows' violations weighing 1e4
        times more (a pulling foot or a friction excess as a last resort).
        """
        d, p = problem.C.shape[1], problem.C.shape[0]
        if self._quadprog is None:
            self._quadprog = make_level_solver("qpsolvers:quadprog", self.eps_abs)
        na = self.na
        # Stage 1: slack on the joint rows only.
        sel = np.zeros((p, na))
        sel[p - na :, :] = np.eye(na)
        C1 = np.hstack([problem.C, sel])
        H1 = np.zeros((d + na, d + na))
        H1[d:, d:] = np.eye(na)
        H1 += self.reg.epsilon * np.eye(d + na)
        check_qp(H1, np.zeros(d + na), C1, lo, hi, level="hard (relaxation)", symmetric=True)
        sol = self._quadprog.solve(H1, np.zeros(d + na), C1, lo, hi)
        if sol.ok:
            s = np.zeros(p)
            s[p - na :] = sol.x[d:]
            pad = 1e-9 * (1.0 + np.abs(s))
            return lo - s - pad, hi - s + pad, float(np.abs(s).max(initial=0.0))
        # Stage 2: every row, physical rows weighted 1e4.
        weights = np.full(p, 1.0)
        weights[p - na :] = 1e-2  # squared: 1e-4, relative to the physical rows
        A = np.hstack([np.zeros((p, d)), np.diag(weights)])
        C = np.hstack([problem.C, np.eye(p)])
        H = A.T @ A + self.reg.epsilon * np.eye(d + p)
        lo_f = np.where(np.isfinite(lo), lo, -1e20)
        hi_f = np.where(np.isfinite(hi), hi, 1e20)
        check_qp(H, np.zeros(d + p), C, lo_f, hi_f, level="hard (relaxation)", symmetric=True)
        sol = self._solver("relaxation").solve(H, np.zeros(d + p), C, lo_f, hi_f)
        if not sol.ok:  # exact active-set fallback
            sol = self._quadprog.solve(H, np.zeros(d + p), C, lo, hi)
        if not sol.ok:
            raise InfeasibleStackError(
                "could not even minimize the hard-constraint violation",
                level="hard",
                status=sol.status,
            )
        s = sol.x[d:]
        # Pad the relaxed bounds slightly: the exact minimum leaves a single feasible point,
        # on which the proximal solvers stall.
        pad = 1e-9 * (1.0 + np.abs(s))
        return lo - s - pad, hi - s + pad, float(np.abs(s).max(initial=0.0))

    def _solve_lexicographic(
        self, problem: WholeBodyProblem
    ) -> tuple[np.ndarray, list[LevelResult], dict]:
        d = problem.C.shape[1]
        y = np.zeros(d)
        Z = np.eye(d)
        lo, hi = problem.lower, problem.upper
        results: list[LevelResult] = []
        info: dict = {"relaxed": False, "hard_violation": 0.0}
        for k, (name, T, t) in enumerate(problem.blocks):
            dz = Z.shape[1]
            if dz == 0:
                r = _norm(T @ y - t)
                results.append(LevelResult(name, r, r, "skipped", 0, 0.0, 0))
                continue
            A = T @ Z
            target = t - T @ y
            if k > 0 and _norm(A.ravel()) <= UNCONTROLLABLE * max(1.0, _norm(T.ravel())):
                # The freedom left cannot move this task (e.g. internal contact forces): any w
                # is optimal; keep w = 0 and all the freedom for the levels below. Never the
                # first level: its solve also settles the hard rows' feasibility.
                r = _norm(T @ y - t)
                results.append(LevelResult(name, r, r, "uncontrollable", 0, 0.0, dz))
                continue
            Cz = problem.C @ Z
            off = problem.C @ y
            lo_w, hi_w = lo - off, hi - off
            if k > 0:
                # w = 0 (the levels above) is feasible up to the solver's tolerance; keep it
                # exactly feasible so that round-off cannot make a lower level infeasible.
                lo_w, hi_w = np.minimum(lo_w, 0.0), np.maximum(hi_w, 0.0)
            w, sol = self._qp(name, A, target, Cz, lo_w, hi_w)
            if not sol.ok:
                # A proximal solver's failure is not a proof of infeasibility (degenerate
                # feasible sets defeat it now and then): re-solve with an exact dense
                # active-set method and count it.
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
                lo, hi, violation = self._relax(problem, lo, hi)
                info.update(relaxed=True, hard_violation=violation)
                w, sol = self._qp(name, A, target, Cz, lo - off, hi - off)
                if not sol.ok:
                    w, sol = self._fallback(name, A, target, Cz, lo - off, hi - off)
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
            y = y + Z @ w
            r = _norm(T @ y - t)
            results.append(LevelResult(name, r, r, sol.status, sol.iterations, sol.solve_us, dz))
            Z = Z @ nullspace(A)
        # Final residual of each solved level at the final y (strictness check); a skipped
        # level was evaluated once no freedom was left, i.e. at the final y already.
        results = [
            lr if lr.status == "skipped" else lr._replace(residual=_norm(T @ y - t))
            for lr, (_, T, t) in zip(results, problem.blocks, strict=True)
        ]
        info["status"] = "SOLVED"
        return y, results, info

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
        y, sol = self._qp("weighted", A, t, problem.C, lo, hi)
        info: dict = {"relaxed": False, "hard_violation": 0.0}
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
            live = np.abs(T).max(axis=1) > 1e-12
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
        viol = np.maximum(
            0.0, np.maximum(problem.C @ y - problem.upper, problem.lower - problem.C @ y)
        )
        if self.on_infeasible == "raise" and (exitflag == 3 or viol.max(initial=0.0) > 1e-7):
            raise InfeasibleStackError(
                f"hard constraints are infeasible at this state (DAQP exit flag {exitflag}, "
                f"violation {viol.max(initial=0.0):.3g} in scaled rows)",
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
            "relaxed": bool(viol.max(initial=0.0) > 1e-9),
            "hard_violation": float(viol.max(initial=0.0)),
            "status": f"exitflag {exitflag}",
        }
        return y, results, info

    # ------------------------------------------------------------------ checks
    def verify(
        self, problem: WholeBodyProblem, x: np.ndarray, terms: DynamicsTerms, external: np.ndarray
    ) -> dict:
        """Residuals of the full (unreduced) problem at x; raise if beyond tolerance."""
        eq_res = problem.A_eq @ x - problem.b_eq
        nv = self.nv
        eom = float(np.abs(eq_res[:nv]).max()) / (1.0 + float(np.abs(problem.b_eq[:nv]).max()))
        # Relative, like the EOM. With dependent rows only their combinations in the
        # Delassus range can hold (solve_delassus): the residual is measured there.
        m = problem.constraints.size
        res_c = eq_res[nv:].copy()  # contact rows, then the unused force slots (f = 0)
        if problem.contact_range is not None:
            res_c[:m] = problem.contact_range @ (problem.contact_range.T @ res_c[:m])
        con = float(np.abs(res_c).max(initial=0.0)) / (
            1.0 + float(np.abs(problem.b_eq[nv:]).max(initial=0.0))
        )
        ax = problem.A_in @ x
        violation = np.maximum(0.0, np.maximum(ax - problem.u_in, problem.l_in - ax))
        slack = np.minimum(np.abs(ax - problem.u_in), np.abs(ax - problem.l_in))
        bound = np.minimum(np.abs(problem.l_in), np.abs(problem.u_in))
        bounded = np.isfinite(problem.l_in) | np.isfinite(problem.u_in)
        names = problem.row_names
        active = [names[i] for i in np.flatnonzero(bounded & (slack < 1e-6 * (1.0 + bound)))]
        max_violation = float(violation.max(initial=0.0))
        out = {
            "eom_residual": eom,
            "contact_residual": con,
            "max_violation": max_violation,
            "active": active,
        }
        # Compare in the rows' scaled units (what the solvers' tolerances refer to).
        scaled_violation = violation / problem.row_scale
        scaled = float(scaled_violation.max(initial=0.0))
        if scaled > self.check_tolerance and not self._last_relaxed:
            worst = names[int(np.argmax(scaled_violation))]
            raise QPError(
                f"solution violates hard inequality rows by {max_violation:.2e} "
                f"({scaled:.2e} in scaled rows, worst row {worst!r})",
                level="hard",
            )
        if eom > self.check_tolerance or con > self.check_tolerance:
            raise QPError(
                f"solution violates the hard equalities (EOM {eom:.2e}, contact {con:.2e})",
                level="hard",
            )
        return out
