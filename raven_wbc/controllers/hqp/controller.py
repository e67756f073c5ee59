"""The hierarchical QP controller: one tick = model pass, reduced problem, level solves."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from raven_wbc.controllers.base import ControlCommand, RobotState, checked_state
from raven_wbc.controllers.diagnostics import StepDiagnostics, contact_force_figures
from raven_wbc.controllers.hqp.limits import HardLimit, Limits, build_limits
from raven_wbc.controllers.hqp.problem import ProblemWorkspace, WholeBodyProblem, check_problem
from raven_wbc.controllers.hqp.solve import BACKENDS, POLICIES, HierarchySolver, LevelResult
from raven_wbc.controllers.hqp.space import DecisionSpace
from raven_wbc.controllers.hqp.verification import (
    check_solution,
    physical_violation,
    verify_solution,
)
from raven_wbc.controllers.nullspace import consistency_gap
from raven_wbc.core.actuators import ActuatorModel
from raven_wbc.core.contact import ContactState, contact_constraints, with_resting_stops
from raven_wbc.core.dynamics import DynamicsTerms
from raven_wbc.core.forces import ExternalForceModel, check_force_model
from raven_wbc.core.model import RobotModel
from raven_wbc.core.model_pass import compute_model_pass
from raven_wbc.exceptions import ConfigError, QPError, UnknownNameError
from raven_wbc.references.base import Reference, as_reference
from raven_wbc.tasks.base import Task, TaskReference, check_references

MIN_EPS_ABS = 1e-14
"""Tightest level-solver tolerance accepted: below, round-off (1e-16 relative) on the rows."""
MAX_EPS_ABS = 1e-4
"""Loosest level-solver tolerance accepted (absolute, on the scaled rows): each solution is
checked against its rows to 1e-6 in physical units, and a looser solver returns plans that
check refuses mid-run (measured on the take-off: 1e-3 passes, 1e-1 violates a contact row by
1.5e-3 in its first ticks); 1e-4 keeps a decade of margin below the loosest that passed."""

ReferenceSource = Reference | Callable[[float, RobotState], dict[str, TaskReference]]


@dataclass(frozen=True)
class Regularization:
    """Weights of the last level, min w_q |qddot|^2 + w_tau |tau|^2 + w_f |f|^2.

    ``epsilon`` is a tiny Tikhonov term added to every level's Hessian (numerical only).
    """

    qddot: float = 1e-4
    torque: float = 1e-3
    force: float = 1e-5
    epsilon: float = 1e-10


@dataclass(frozen=True)
class TaskStack:
    """One priority order of the controller's tasks, with its own compiled problem.

    Attributes:
        levels: the tasks, level by level in priority order.
        tasks: the tasks in that order, flattened.
        level_names: each level's name (its tasks' names joined by ``+``).
        workspace: the problem buffers sized for these levels.
        solver: the hierarchy's solver (its warm starts belong to this order).
    """

    levels: tuple[tuple[Task, ...], ...]
    tasks: tuple[Task, ...]
    level_names: tuple[str, ...]
    workspace: ProblemWorkspace
    solver: HierarchySolver


class HQPController:
    """Hierarchical QP controller (strict priorities) with every hard limit.

    Args:
        robot: the robot.
        tasks: tasks in priority order; or a list of lists (tasks sharing a level).
        reference: t, state -> {task name: TaskReference}.
        backend: one of :data:`~raven_wbc.controllers.hqp.solve.BACKENDS`.
        limits: which limits to enforce (:class:`Limits`).
        regularization: last-level weights (:class:`Regularization`).
        weights: per-level weights for ``backend="weighted"`` (default 10^(-3k)).
        eps_abs: solver tolerance; max_iter: solver iteration cap.
        on_infeasible: ``"raise"`` or ``"relax"`` (see the package docstring).
        forces: the external forces the controller knows
            (:class:`~raven_wbc.core.forces.ExternalForceModel`); default the robot's own.
        baumgarte: contact drift correction (must match the simulator's).
        friction: friction coefficient the controller assumes (default: the robot's).
        check_tolerance: largest equation-of-motion residual and inequality violation
            accepted in the final solution; beyond it :class:`QPError` is raised.
        shortcut: skip the solver for a level whose unconstrained optimum is feasible (exact;
            the benchmark measures both).
        extra_limits: further hard limits (:class:`~raven_wbc.controllers.hqp.HardLimit`
            subclasses), after the built-in ones.
        verify: re-check every solution against the unreduced problem (equation of motion,
            contact rows, hard rows in physical units) and report the residuals in ``info``,
            with what the solution commands: its dynamic-consistency gap, planned contact
            forces and torque excess (the figures the cascade reports).
            Off, only the cheap invariants run (finite data, l <= u, solver status, the
            scaled hard rows at the solution).
        phase_stacks: per phase of the reference (its :attr:`Reference.phase`), another
            priority order of the tasks: {phase: [task name or [names sharing a level],
            ...]}, a subset of ``tasks``; the tasks left out are not followed in that phase.
            A phase not listed uses ``tasks``. E.g. a landing gives the posture priority over
            the pitch in flight, where the legs cannot hold the pitch and reach for the ground
            at once.
        release_pulling: when the hard limits cannot all hold and the least-violation plan
            makes a foot point or a toe stop pull on the ground, plan again with it released
            (it is going to leave: the simulator releases a contact whose force crosses
            zero), until no element pulls. The elements released are reported in the
            diagnostics' ``released_contacts``. False: keep the least-violation plan.
        plan_resting_stops: plan a touching foot's stop as engaged while its joint rests on
            it, although the simulator has just released it
            (:func:`~raven_wbc.core.contact.with_resting_stops`): no stop engaged and released
            every tick. False: plan with the measured contact alone.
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
        forces: ExternalForceModel | None = None,
        baumgarte: tuple[float, float] = (400.0, 40.0),
        friction: float | None = None,
        check_tolerance: float = 1e-6,
        shortcut: bool = True,
        verify: bool = False,
        extra_limits: Sequence[HardLimit] = (),
        phase_stacks: Mapping[str, Sequence[str | Sequence[str]]] | None = None,
        release_pulling: bool = True,
        plan_resting_stops: bool = True,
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
        self.reference = as_reference(reference)
        if not (
            isinstance(eps_abs, int | float)
            and not isinstance(eps_abs, bool)
            and MIN_EPS_ABS <= eps_abs <= MAX_EPS_ABS
        ):
            raise ConfigError(
                f"eps_abs must be a number in [{MIN_EPS_ABS:g}, {MAX_EPS_ABS:g}], got {eps_abs!r}"
            )
        if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
            raise ConfigError(f"max_iter must be an integer >= 1, got {max_iter!r}")
        self.backend = backend
        self.limits = limits or Limits()
        self.reg = regularization or Regularization()
        n_levels = len(self.levels) + 1
        if weights is not None and len(weights) != n_levels:
            raise ConfigError(
                f"weights: need {n_levels} values (tasks + regularization), got {len(weights)}"
            )
        self.forces = check_force_model(forces, robot.nv) or robot.forces
        self.baumgarte = baumgarte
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
        self.verify = verify
        self.release_pulling = release_pulling
        self.plan_resting_stops = plan_resting_stops
        self.actuator = ActuatorModel(robot, torque_scale=self.limits.torque_scale)
        self.data = robot.model.createData()
        self.space = DecisionSpace.of(robot)
        self.nv, self.na, self.m_max = self.space.nv, self.space.na, self.space.m_max
        self.n = self.space.n
        for limit in extra_limits:
            if not isinstance(limit, HardLimit):
                raise ConfigError(
                    f"extra_limits: {limit!r} is not a HardLimit (subclass "
                    "raven_wbc.controllers.hqp.HardLimit)"
                )
        self.hard_limits: tuple[HardLimit, ...] = (
            *build_limits(robot, self.limits, self.actuator),
            *extra_limits,
        )
        self._reg_weights = np.concatenate(
            [
                np.full(self.nv, np.sqrt(self.reg.qddot)),
                np.full(self.na, np.sqrt(self.reg.torque)),
                np.full(self.m_max, np.sqrt(self.reg.force)),
            ]
        )
        self._eps_abs, self._max_iter = eps_abs, max_iter
        self._on_infeasible, self._shortcut = on_infeasible, shortcut
        self._weights = None if weights is None else list(weights)
        self._default_stack = self._compile(self.levels)
        by_name = {t.name: t for level in self.levels for t in level}
        self._stacks: dict[str, TaskStack] = {}
        known = tuple(getattr(self.reference, "phases", ()))
        if phase_stacks and not known:
            raise ConfigError(
                f"phase_stacks needs a reference that names its phases (Reference.phases); "
                f"{type(self.reference).__name__} names none, so no order would ever apply"
            )
        for phase, order in (phase_stacks or {}).items():
            if phase not in known:
                raise UnknownNameError("reference phase (phase_stacks)", str(phase), known)
            if isinstance(order, str) or not isinstance(order, Sequence):
                raise ConfigError(
                    f"phase_stacks.{phase}: an order is a list of task names (or of lists of "
                    f"names: one level each), got {order!r}"
                )
            levels = []
            for item in order:
                group = [item] if isinstance(item, str) else list(item)
                if not group:
                    raise ConfigError(f"phase_stacks.{phase}: an empty level in {order!r}")
                for name in group:
                    if name not in by_name:
                        raise UnknownNameError(
                            f"task (phase_stacks.{phase})", name, sorted(by_name)
                        )
                levels.append([by_name[name] for name in group])
            listed = [t.name for level in levels for t in level]
            if len(set(listed)) != len(listed) or not listed:
                raise ConfigError(
                    f"phase_stacks.{phase}: need one or more distinct task names, got {listed}"
                )
            if self._weights is not None and len(levels) + 1 != len(self._weights):
                raise ConfigError(
                    f"phase_stacks.{phase}: {len(levels)} levels, but weights give "
                    f"{len(self._weights)} values (for {len(self.levels)} levels + "
                    "regularization): give every phase's order as many levels, or no weights"
                )
            self._stacks[phase] = self._compile(levels)
        self._stack = self._default_stack
        self._row_cache: dict = {}

    def _compile(self, levels: Sequence[Sequence[Task]]) -> TaskStack:
        """The workspace and solver of one priority order."""
        level_names = tuple("+".join(t.name for t in level) for level in levels)
        n_levels = len(levels) + 1
        weights = (
            self._weights
            if self._weights is not None
            else [10.0 ** (-3 * k) for k in range(n_levels)]
        )
        workspace = ProblemWorkspace(
            self.space,
            self.robot.selection,
            self.hard_limits,
            self._reg_weights,
            self.baumgarte,
            [
                (name, [t.dim for t in level])
                for name, level in zip(level_names, levels, strict=True)
            ],
        )
        solver = HierarchySolver(
            self.backend,
            eps_abs=self._eps_abs,
            max_iter=self._max_iter,
            on_infeasible=self._on_infeasible,
            epsilon=self.reg.epsilon,
            shortcut=self._shortcut,
            weights=weights,
        )
        return TaskStack(
            tuple(tuple(level) for level in levels),
            tuple(t for level in levels for t in level),
            level_names,
            workspace,
            solver,
        )

    # ------------------------------------------------------------------ settings
    @property
    def workspace(self) -> ProblemWorkspace:
        """The problem buffers of the task order in use (the default before any tick)."""
        return self._stack.workspace

    @property
    def solver(self) -> HierarchySolver:
        """The hierarchy's solver of the task order in use."""
        return self._stack.solver

    @property
    def _tasks(self) -> tuple[Task, ...]:
        return self._stack.tasks

    @property
    def _level_names(self) -> tuple[str, ...]:
        return self._stack.level_names

    @property
    def stacks(self) -> dict[str, TaskStack]:
        """The per-phase task orders (phase: stack); phases not listed use the default."""
        return dict(self._stacks)

    @property
    def shortcut(self) -> bool:
        """Skip the solver for levels whose unconstrained optimum is feasible."""
        return self._default_stack.solver.shortcut

    @shortcut.setter
    def shortcut(self, value: bool) -> None:
        for stack in (self._default_stack, *self._stacks.values()):
            stack.solver.shortcut = bool(value)

    @property
    def on_infeasible(self) -> str:
        """``"raise"`` or ``"relax"``."""
        return self.solver.on_infeasible

    @property
    def weights(self) -> list[float]:
        """Per-level weights of the ``weighted`` back-end."""
        return self.solver.weights

    @property
    def hard_row_count(self) -> int:
        """Number of hard inequality rows (fixed for the controller's life)."""
        return self.workspace.n_rows

    # ------------------------------------------------------------------ API
    def reset(self) -> None:
        """Start afresh: no warm starts, no past ticks in the limits, the reference reset.

        Drops the persistent QP problems (warm starts), makes the hard limits forget their
        past ticks (the torque rate's last command) and resets the reference.
        """
        for stack in (self._default_stack, *self._stacks.values()):
            stack.solver.reset()
        for limit in self.hard_limits:
            limit.reset()
        self.reference.reset()
        self._stack = self._default_stack

    @property
    def level_names(self) -> list[str]:
        """Names of the levels, regularization last."""
        return [*self._level_names, "regularization"]

    def compute(self, state: RobotState, t: float) -> ControlCommand:
        """Torques, expected accelerations and contact forces for ``state`` at ``t``."""
        tic = time.perf_counter()
        state = checked_state(self.robot, state, t, arrays=False)  # q, v: by the model pass
        model = compute_model_pass(self.robot, self.data, self.forces, state.q, state.v, t)
        q, v, terms, ext = model.q, model.v, model.terms, model.external
        state = RobotState(q, v, state.contact)
        t_model = time.perf_counter()
        raw = self.reference.references(t, state, model)  # advances the reference's phase
        self._stack = self._stacks.get(self.reference.phase or "", self._default_stack)
        refs = check_references(self._tasks, raw)  # the tasks of this phase's order
        planned = self.reference.contact_plan(t, state)
        contact = planned if planned is not None else state.contact
        if self.plan_resting_stops:
            contact = with_resting_stops(self.robot, q, v, contact)
        state = RobotState(q, v, contact)
        t_reference = time.perf_counter()
        for limit in self.hard_limits:
            limit.start_tick(t)
            if planned is not None:  # the reference decides the contact
                limit.follow_plan()
        problem = self._assemble(state, terms, ext.total, refs)
        t_assembly = time.perf_counter()
        y, level_results, info = self.solver.solve(problem)
        released: list[str] = []
        while info.get("relaxed", False) and self.release_pulling:
            lifted = self._pulling_elements(problem, y, state.contact)
            if lifted is None:
                break
            contact, names = lifted
            candidate = RobotState(q, v, contact)
            problem_c = self._assemble(candidate, terms, ext.total, refs)
            y_c, levels_c, info_c = self.solver.solve(problem_c)
            released += names
            state, problem, y, level_results, info = candidate, problem_c, y_c, levels_c, info_c
        t_solve = time.perf_counter()
        x = problem.x_p + problem.Z0 @ y
        nv, na = self.nv, self.na
        relaxed = bool(info.get("relaxed", False))
        check_solution(problem, y, self.check_tolerance, relaxed=relaxed)
        for limit in self.hard_limits:
            limit.finish_tick(t, x[nv : nv + na])
        diagnostics = StepDiagnostics(levels=level_results, fallbacks=0)
        diagnostics.update(info)
        if self.verify:
            diagnostics.update(
                verify_solution(problem, x, self.check_tolerance, relaxed=relaxed)._asdict()
            )
            self._commanded(diagnostics, problem, x, state)
        if relaxed:  # physical units, not scaled rows
            diagnostics.hard_violation = physical_violation(problem, x)
        diagnostics.task_errors = {eq.name: eq.error for eq in problem.equations}
        diagnostics.reference_phase = self.reference.phase
        if released:
            diagnostics.released_contacts = released
        diagnostics.timing_us = {
            "model": (t_model - tic) * 1e6,
            "reference": (t_reference - t_model) * 1e6,
            "assembly": (t_assembly - t_reference) * 1e6,
            "solve": (t_solve - t_assembly) * 1e6,
            "levels": [lr.solve_us for lr in level_results],
        }
        diagnostics.step_us = (time.perf_counter() - tic) * 1e6
        return ControlCommand(
            x[nv : nv + na], x[:nv], x[nv + na : nv + na + problem.constraints.size], diagnostics
        )

    def _pulling_elements(
        self, problem: WholeBodyProblem, y: np.ndarray, contact: ContactState
    ) -> tuple[ContactState, list[str]] | None:
        """The contact without the elements a relaxed plan made pull; None if none pulls.

        A unilateral element (a foot point, a toe stop) that no command within the hard
        limits keeps pushing is going to leave the ground (the simulator releases it when its
        force crosses zero): planning it as released gives the command the robot will act
        with, where keeping it asks for the least violation of every limit (the torque
        envelope included).
        """
        cons = problem.constraints
        if not cons.size:
            return None
        x = problem.x_p + problem.Z0 @ y
        forces = x[self.nv + self.na : self.nv + self.na + cons.size]
        drop: dict[int, set] = {}
        for k in cons.normal_rows:
            if forces[k] < -self.check_tolerance:
                kind = cons.kinds[k]
                drop.setdefault(kind.foot, set()).add(kind.element)
        if not drop:
            return None
        feet = list(contact.feet)
        names = []
        for i, elements in drop.items():
            feet[i] = feet[i].with_active(feet[i].active - frozenset(elements), {})
            names += [f"{self.robot.feet[i].name}.{e.value}" for e in sorted(elements, key=str)]
        return contact.with_feet(feet), names

    def _commanded(
        self,
        diagnostics: StepDiagnostics,
        problem: WholeBodyProblem,
        x: np.ndarray,
        state: RobotState,
    ) -> None:
        """What the solution commands (``verify=True``): the cascade's figures, from x."""
        nv, na, cons = self.nv, self.na, problem.constraints
        qddot, tau, f = x[:nv], x[nv : nv + na], x[nv + na : nv + na + cons.size]
        required = problem.mass_matrix @ qddot - problem.eom_rhs  # M qddot + h - f_ext
        diagnostics.consistency_gap = consistency_gap(
            cons.force_map, self.robot.selection, tau, required
        )
        diagnostics.normal_forces, diagnostics.friction_ratio, diagnostics.point_normal_forces = (
            contact_force_figures(cons, f, range(len(self.robot.feet)), state.contact, self.mu)
        )
        diagnostics.torque_excess = float(self.actuator.excess(tau, state.v).max(initial=0.0))

    # ------------------------------------------------------------------ assembly
    def assemble(
        self,
        state: RobotState,
        terms: DynamicsTerms,
        external: np.ndarray,
        references: dict[str, TaskReference],
        phase: str | None = None,
    ) -> WholeBodyProblem:
        """The reduced QP data of this tick (``data`` holds the state's kinematics).

        ``phase``: the reference phase whose task order to use (:attr:`stacks`); it becomes
        the order in use, which :meth:`solve` then solves. None keeps the one in use (the
        last :meth:`compute`'s, the default before any tick or after :meth:`reset`).
        Returns an independent copy (the controller's workspace reuses its buffers).

        Raises:
            UnknownNameError: ``phase`` has no order of its own and is not the reference's.
        """
        if phase is not None:
            known = tuple(getattr(self.reference, "phases", ()))
            if phase not in self._stacks and phase not in known:
                raise UnknownNameError("reference phase", phase, known or tuple(self._stacks))
            self._stack = self._stacks.get(phase, self._default_stack)
        refs = check_references(self._tasks, references)
        return self._assemble(state, terms, external, refs).copy()

    def _assemble(
        self,
        state: RobotState,
        terms: DynamicsTerms,
        external: np.ndarray,
        references: dict[str, TaskReference],
    ) -> WholeBodyProblem:
        robot, data = self.robot, self.data
        q, v = state.q, state.v
        cons = contact_constraints(robot, data, q, v, state.contact, self.mu, self._row_cache)
        equations = tuple(
            task.compute_equation(robot, data, q, v, references[task.name], checked=True)
            for task in self._tasks
        )
        for task, eq in zip(self._tasks, equations, strict=True):
            if eq.jacobian.shape != (task.dim, self.nv):
                raise QPError(
                    f"task {task.name!r} gave a Jacobian of shape {eq.jacobian.shape}, "
                    f"expected {(task.dim, self.nv)}"
                )
        problem = self.workspace.assemble(state, terms, external, cons, equations)
        check_problem(problem)
        return problem

    def check_problem(self, problem: WholeBodyProblem) -> None:
        """Validate a problem's data (finite, l <= u); see :func:`check_problem`."""
        check_problem(problem)

    def solve(self, problem: WholeBodyProblem) -> tuple[np.ndarray, list[LevelResult], dict]:
        """Solve the hierarchy of ``problem`` with the task order in use.

        Returns (y, level results, info). ``problem`` must come from :meth:`assemble` with
        the same order (its levels are that order's).
        """
        return self.solver.solve(problem)
