"""One control tick's QP data, reduced to the null space of the hard equalities.

The hard equalities are the equations of motion and the contact accelerations,

.. math::
    M \\ddot q - S^T \\tau - G^T f = f_{ext} - h, \\qquad J_c \\ddot q = r_c,

with the unused force slots held at 0. Their solution set is affine in the torques,
``x = x_p + Z_0 tau``: the constrained forward dynamics as a function of tau (one solve with
M, one with the Delassus matrix ``D = J_c M^{-1} G^T``). Every level is then a small QP in
``y = tau`` subject only to inequalities, ``lower <= C y <= upper``.

:class:`ProblemWorkspace` compiles the sizes, the constant blocks and the per-layout limit rows
when the controller is built, and refills its buffers every tick.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import eigenpy
import numpy as np

from raven_wbc.controllers.base import RobotState
from raven_wbc.controllers.hqp.limits import AffineBounds, HardLimit, LimitRows, stack_affine
from raven_wbc.controllers.hqp.space import DecisionSpace
from raven_wbc.core.contact import ContactConstraints
from raven_wbc.core.dynamics import DynamicsTerms, dependent_solve, regular_cholesky
from raven_wbc.exceptions import ConfigError, QPError
from raven_wbc.tasks.base import TaskEquation

TaskBlock = tuple[str, np.ndarray, np.ndarray]
"""A level: (name, T, t) with the level minimizing || T y - t ||."""


def _norm(x: np.ndarray) -> float:
    return float(np.sqrt(x @ x))


class WholeBodyProblem:
    """The reduced QP of one control tick.

    ``x = x_p + Z0 y``; hard inequalities ``lower <= C y <= upper`` (each row scaled by
    ``row_scale``, the norm of ``A_in Z0``'s row); task blocks ``(name, T_k, t_k)``; the
    unreduced rows ``A_in x`` in ``[l_in, u_in]`` and ``A_eq x = b_eq`` for verification.

    Attributes:
        x_p, Z0: the affine parametrization of the equalities' solution set.
        C, lower, upper: the scaled hard inequality rows on y.
        row_names: one name per hard row.
        physical_rows: True for the rows of physical limits (False: look-ahead heuristics).
        blocks: the task levels, the regularization last.
        A_in, l_in, u_in: the hard inequality rows on x (physical units).
        constraints: the contact rows of the tick.
        equations: the tasks' equations (errors and rates for reports).
        row_scale: the scale of each hard row (C = A_in Z0 / row_scale).
        contact_range: with dependent contact rows, an orthonormal basis of the Delassus
            range (only those combinations of the rows can be enforced); else None.
        mass_matrix, eom_rhs: M and f_ext - h of the equation of motion.
        selection: S (na, nv).
        contact_target: the contact rows' right-hand side r_c (after dropping the
            inconsistent part of dependent rows).
        m_max: number of force slots.
        stacked: (T, t, first row of each level) of all the levels stacked, when the blocks
            are views into them (the residuals of every level then take one product).
    """

    __slots__ = (
        "x_p",
        "Z0",
        "C",
        "lower",
        "upper",
        "row_names",
        "physical_rows",
        "blocks",
        "A_in",
        "l_in",
        "u_in",
        "constraints",
        "equations",
        "row_scale",
        "contact_range",
        "mass_matrix",
        "eom_rhs",
        "selection",
        "contact_target",
        "m_max",
        "stacked",
    )

    def __init__(
        self,
        *,
        x_p: np.ndarray,
        Z0: np.ndarray,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        row_names: tuple[str, ...],
        physical_rows: np.ndarray,
        blocks: tuple[TaskBlock, ...],
        A_in: np.ndarray,
        l_in: np.ndarray,
        u_in: np.ndarray,
        constraints: ContactConstraints,
        equations: tuple[TaskEquation, ...],
        row_scale: np.ndarray,
        contact_range: np.ndarray | None,
        mass_matrix: np.ndarray,
        eom_rhs: np.ndarray,
        selection: np.ndarray,
        contact_target: np.ndarray,
        m_max: int,
        stacked: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> None:
        self.x_p = x_p
        self.Z0 = Z0
        self.C = C
        self.lower = lower
        self.upper = upper
        self.row_names = row_names
        self.physical_rows = physical_rows
        self.blocks = blocks
        self.A_in = A_in
        self.l_in = l_in
        self.u_in = u_in
        self.constraints = constraints
        self.equations = equations
        self.row_scale = row_scale
        self.contact_range = contact_range
        self.mass_matrix = mass_matrix
        self.eom_rhs = eom_rhs
        self.selection = selection
        self.contact_target = contact_target
        self.m_max = m_max
        self.stacked = stacked

    @property
    def A_eq(self) -> np.ndarray:
        """The hard equality rows on x: equation of motion, contact rows, unused slots."""
        nv, na = self.mass_matrix.shape[0], self.selection.shape[0]
        m, f0 = self.constraints.size, nv + na
        out = np.zeros((nv + self.m_max, f0 + self.m_max))
        out[:nv, :nv] = self.mass_matrix
        out[:nv, nv:f0] = -self.selection.T
        out[:nv, f0 : f0 + m] = -self.constraints.force_map.T
        out[nv : nv + m, :nv] = self.constraints.jacobian
        for k in range(m, self.m_max):
            out[nv + k, f0 + k] = 1.0
        return out

    @property
    def b_eq(self) -> np.ndarray:
        """Right-hand side of :attr:`A_eq`."""
        nv, m = self.mass_matrix.shape[0], self.constraints.size
        out = np.zeros(nv + self.m_max)
        out[:nv] = self.eom_rhs
        out[nv : nv + m] = self.contact_target
        return out

    def level_residuals(self, y: np.ndarray) -> list[float]:
        """|| T_k y - t_k || of every level at ``y``."""
        if self.stacked is None:
            return [_norm(T @ y - t) for _, T, t in self.blocks]
        T, t, starts = self.stacked
        r = T @ y - t
        return np.sqrt(np.add.reduceat(r * r, starts)).tolist()

    def copy(self) -> WholeBodyProblem:
        """An independent copy (the workspace reuses its buffers at the next tick)."""
        values: dict[str, Any] = {}
        for name in self.__slots__:
            value = getattr(self, name)
            values[name] = value.copy() if isinstance(value, np.ndarray) else value
        values["blocks"] = tuple((n, T.copy(), t.copy()) for n, T, t in self.blocks)
        values["stacked"] = None
        return WholeBodyProblem(**values)


class _LayoutRows:
    """The hard rows of one contact layout (compiled once, reused while the layout holds).

    Besides the rows, it holds the buffers of the tick's arrays whose shapes depend on the
    layout (the number of contact rows ``m``), with the views the tick writes through, so that
    a tick allocates none of them: ``x_p`` and ``Z0`` (their rows of the torques and of the
    unused force slots are constant), the contact solve's right-hand sides, and the scaled
    hard rows.

    Args:
        parts: each limit with its rows for the layout.
        space: the decision layout.
        m: the layout's number of contact rows.
        rhs: the workspace's right-hand sides of the M solve, [f_ext - h, S^T, G^T].
        Z0_template: Z0 with its torque rows (the identity) and zeros elsewhere (n, na).
    """

    __slots__ = (
        "matrix",
        "lower",
        "upper",
        "names",
        "physical",
        "m",
        "rhs_solve",
        "rhs_forces",
        "x_p",
        "Z0",
        "x_p_motion",
        "Z0_motion",
        "x_p_forces",
        "Z0_forces",
        "drhs",
        "drhs_target",
        "drhs_torques",
        "l_in",
        "u_in",
        "C",
        "C_columns",
        "offset",
        "norms",
        "norms_column",
        "scaled_lower",
        "scaled_upper",
    )

    def __init__(
        self,
        parts: Sequence[tuple[HardLimit, LimitRows]],
        space: DecisionSpace,
        m: int,
        rhs: np.ndarray,
        Z0_template: np.ndarray,
    ) -> None:
        self.matrix = np.ascontiguousarray(np.vstack([rows.matrix for _, rows in parts]))
        self.lower = np.concatenate([rows.lower for _, rows in parts])
        self.upper = np.concatenate([rows.upper for _, rows in parts])
        self.names = tuple(name for _, rows in parts for name in rows.names)
        self.physical = np.concatenate(
            [np.full(rows.matrix.shape[0], limit.physical) for limit, rows in parts]
        )
        self.matrix.setflags(write=False)
        nv, na, f0 = space.nv, space.na, space.force_offset
        k = self.matrix.shape[0]
        self.m = m
        self.rhs_solve = rhs[:, : 1 + na + m]
        self.rhs_forces = rhs[:, 1 + na : 1 + na + m]
        self.x_p = np.zeros(space.n)
        self.Z0 = Z0_template.copy()
        self.x_p_motion = self.x_p[:nv]
        self.Z0_motion = self.Z0[:nv]
        self.x_p_forces = self.x_p[f0 : f0 + m]
        self.Z0_forces = self.Z0[f0 : f0 + m]
        self.drhs = np.zeros((m, 1 + na))
        self.drhs_target = self.drhs[:, 0]
        self.drhs_torques = self.drhs[:, 1:]
        self.l_in = np.zeros(k)
        self.u_in = np.zeros(k)
        self.C = np.zeros((k, na))
        self.C_columns = tuple(self.C[:, j] for j in range(na))
        self.offset = np.zeros(k)
        self.norms = np.zeros(k)
        self.norms_column = self.norms[:, None]
        self.scaled_lower = np.zeros(k)
        self.scaled_upper = np.zeros(k)


class ProblemWorkspace:
    """Compiled sizes, constant blocks and buffers of the reduced problem.

    Args:
        space: the decision layout.
        selection: S (na, nv).
        limits: the hard limits, in row order.
        regularization_weights: square roots of the last level's weights on x (n,).
        baumgarte: (kp, kd) of the contact rows' drift correction.
        levels: per task level, its name and its task dimensions (the regularization level
            is appended).
    """

    def __init__(
        self,
        space: DecisionSpace,
        selection: np.ndarray,
        limits: Sequence[HardLimit],
        regularization_weights: np.ndarray,
        baumgarte: tuple[float, float],
        levels: Sequence[tuple[str, Sequence[int]]] = (),
    ) -> None:
        self.space = space
        self.limits = tuple(limits)
        self.selection = np.ascontiguousarray(selection, dtype=float)
        self.baumgarte = baumgarte
        nv, na, n = space.nv, space.na, space.n
        counts = [limit.row_count(space) for limit in self.limits]
        self.row_slices = []
        start = 0
        for k in counts:
            self.row_slices.append(slice(start, start + k))
            start += k
        self.n_rows = start
        # Bounds affine in (q_a, v_a) are evaluated for all such limits at once.
        affine: list[AffineBounds] = []
        rows: list[np.ndarray] = []
        self._custom: list[tuple[HardLimit, slice]] = []
        for limit, sl in zip(self.limits, self.row_slices, strict=True):
            bounds = limit.affine_bounds(space)
            if bounds is None:
                self._custom.append((limit, sl))
            else:
                affine.append(bounds)
                rows.append(np.arange(sl.start, sl.stop))
        self._affine = stack_affine(affine) if affine else None
        self._affine_rows = np.concatenate(rows) if rows else np.zeros(0, dtype=np.intp)
        self._z = np.zeros(2 * na)
        self._affine_lower = np.zeros(self._affine_rows.size)
        self._affine_upper = np.zeros(self._affine_rows.size)
        self._Z0_template = np.zeros((space.n, na))
        self._Z0_template[nv : space.force_offset] = np.eye(na)
        self._layouts: dict[tuple, _LayoutRows] = {}
        # Right-hand sides of the M solve: [f_ext - h, S^T, G^T] (G^T refilled per tick).
        self._rhs = np.zeros((nv, 1 + na + space.m_max))
        self._rhs[:, 1 : 1 + na] = self.selection.T
        self._reg = np.asarray(regularization_weights, dtype=float)
        self.level_names = tuple(name for name, _ in levels) + ("regularization",)
        self.level_rows: list[slice] = []
        start = 0
        for _, dims in levels:
            self.level_rows.append(slice(start, start + sum(dims)))
            start += sum(dims)
        self.task_rows = start
        self.level_rows.append(slice(start, start + n))
        self._level_starts = np.array([rows.start for rows in self.level_rows], dtype=np.intp)
        # The stacked levels (T, t) of every tick and the task rows' parts, written in place.
        self._T_all = np.zeros((self.task_rows + n, na))
        self._t_all = np.zeros(self.task_rows + n)
        self._T_tasks, self._t_tasks = self._T_all[: self.task_rows], self._t_all[: self.task_rows]
        self._T_reg, self._t_reg = self._T_all[self.task_rows :], self._t_all[self.task_rows :]
        self._blocks = tuple(
            (name, self._T_all[rows], self._t_all[rows])
            for name, rows in zip(self.level_names, self.level_rows, strict=True)
        )
        self._stacked = (self._T_all, self._t_all, self._level_starts)
        self._task_jacobian = np.zeros((self.task_rows, nv))
        self._task_desired: np.ndarray = np.zeros(self.task_rows)
        self._task_drift: np.ndarray = np.zeros(self.task_rows)
        self._reg_column = self._reg[:, None]
        self._reg_negative = -self._reg
        self._z_q, self._z_v = self._z[:na], self._z[na:]
        self._eom_rhs = self._rhs[:, 0]
        # Limits that keep the layout's constant bounds (the base update_bounds) need no call.
        self._updated = [
            (limit, sl)
            for limit, sl in self._custom
            if type(limit).update_bounds is not HardLimit.update_bounds
        ]
        self._last_layout: tuple | None = None
        self._last_rows: _LayoutRows | None = None
        # Compile the flight layout now: a limit with inconsistent rows fails before any run.
        flight = self.layout_rows(
            ContactConstraints(
                np.zeros((0, nv)),
                np.zeros(0),
                np.zeros(0),
                np.zeros(0),
                (),
                np.zeros(0, dtype=int),
                np.zeros((0, 0)),
                np.zeros((0, nv)),
            )
        )
        # Look-ahead rows bounding the same quantity (a joint's acceleration from its position
        # and from its speed limit): where their bounds cross, the joint is beyond a limit
        # already and is given one braking acceleration, the midpoint.
        heuristic = np.flatnonzero(~flight.physical)
        pairs = [
            (a, b)
            for n, a in enumerate(heuristic)
            for b in heuristic[n + 1 :]
            if np.array_equal(flight.matrix[a], flight.matrix[b])
        ]
        self._pair_a = np.array([a for a, _ in pairs], dtype=np.intp)
        self._pair_b = np.array([b for _, b in pairs], dtype=np.intp)

    def layout_rows(self, constraints: ContactConstraints) -> _LayoutRows:
        """The compiled hard rows for the contact layout of ``constraints``."""
        key = constraints.layout
        rows = self._layouts.get(key)
        if rows is None:
            parts = [(limit, limit.rows(self.space, constraints)) for limit in self.limits]
            for (limit, part), sl in zip(parts, self.row_slices, strict=True):
                k = sl.stop - sl.start
                if part.matrix.shape != (k, self.space.n) or not (
                    part.lower.shape == part.upper.shape == (k,) and len(part.names) == k
                ):
                    raise ConfigError(
                        f"limit {limit.name!r} gave rows of shape {part.matrix.shape} with "
                        f"{part.lower.shape[0]} bounds and {len(part.names)} names; its "
                        f"row_count() says {k}: expected matrix {(k, self.space.n)}, {k} "
                        f"bounds, {k} names"
                    )
            if not parts:
                empty = LimitRows(np.zeros((0, self.space.n)), np.zeros(0), np.zeros(0), ())
                parts = [(HardLimit(), empty)]
            rows = _LayoutRows(parts, self.space, constraints.size, self._rhs, self._Z0_template)
            self._layouts[key] = rows
        return rows

    def assemble(
        self,
        state: RobotState,
        terms: DynamicsTerms,
        external: np.ndarray,
        constraints: ContactConstraints,
        equations: tuple[TaskEquation, ...],
    ) -> WholeBodyProblem:
        """The reduced problem of this tick.

        Args:
            state: the state the bounds are computed at (the planned contact).
            terms: M and h at the state.
            external: the non-motor generalized forces (nv,).
            constraints: the contact rows to enforce.
            equations: the task equations J qddot = b, level by level in priority order
                (the rows of level k are ``level_rows[k]`` of their stack).
        """
        space = self.space
        na, m_max = space.na, space.m_max
        m = constraints.size
        if m > m_max:
            raise QPError(f"{m} contact rows exceed the {m_max} the problem was sized for")
        key = constraints.layout
        if key is self._last_layout and self._last_rows is not None:
            layout = self._last_rows
        else:
            layout = self.layout_rows(constraints)
            self._last_layout, self._last_rows = key, layout
        mass = terms.mass_matrix
        eom_rhs = self._eom_rhs
        np.subtract(external, terms.bias, out=eom_rhs)
        if m:
            layout.rhs_forces[...] = constraints.force_map.T
        minv = np.asarray(eigenpy.LLT(mass).solve(layout.rhs_solve))
        a0, a_s, a_g = minv[:, 0], minv[:, 1 : 1 + na], minv[:, 1 + na :]
        x_p, Z0 = layout.x_p, layout.Z0
        kp, kd = self.baumgarte
        target = constraints.desired_acceleration(kp, kd)
        contact_range = None
        if m:
            jac = constraints.jacobian
            delassus = jac @ a_g
            drhs = layout.drhs
            np.subtract(target, jac @ a0, out=layout.drhs_target)
            np.matmul(jac, a_s, out=layout.drhs_torques)
            np.negative(layout.drhs_torques, out=layout.drhs_torques)
            # The same decision and forces as the simulator (dynamics.solve_delassus): with
            # dependent rows (3D feet) the minimum-norm forces; the inconsistent part of the
            # Baumgarte targets of dependent rows is dropped. A regular system is solved by
            # pivoted QR, the more accurate on ill-conditioned levels.
            symmetric = constraints.force_map is jac or np.array_equal(constraints.force_map, jac)
            dependent = False
            if not (symmetric and regular_cholesky(delassus) is not None):
                try:
                    sol, inconsistent, dependent, contact_range = dependent_solve(delassus, drhs)
                except np.linalg.LinAlgError as exc:
                    raise QPError(f"contact rows: {exc}", level="hard") from None
            if dependent:
                target = target - inconsistent[:, 0]
            else:
                sol = np.asarray(eigenpy.ColPivHouseholderQR(delassus).solve(drhs)).reshape(
                    m, 1 + na
                )
            forces_p, forces_z = sol[:, 0], sol[:, 1:]
            np.add(a0, a_g @ forces_p, out=layout.x_p_motion)
            np.add(a_s, a_g @ forces_z, out=layout.Z0_motion)
            layout.x_p_forces[...] = forces_p
            layout.Z0_forces[...] = forces_z
        else:
            layout.x_p_motion[...] = a0
            layout.Z0_motion[...] = a_s
        l_in, u_in = layout.l_in, layout.u_in
        np.copyto(l_in, layout.lower)
        np.copyto(u_in, layout.upper)
        if self._affine is not None:
            np.take(state.q, space.actuated_q, out=self._z_q)
            np.take(state.v, space.actuated_v, out=self._z_v)
            self._affine.evaluate(self._z, self._affine_lower, self._affine_upper)
            l_in[self._affine_rows] = self._affine_lower
            u_in[self._affine_rows] = self._affine_upper
        for limit, sl in self._updated:
            limit.update_bounds(state, l_in[sl], u_in[sl])
        if self._pair_a.size:
            a, b = self._pair_a, self._pair_b
            lo, hi = np.maximum(l_in[a], l_in[b]), np.minimum(u_in[a], u_in[b])
            crossed = lo > hi
            if crossed.any():
                mid = 0.5 * (lo[crossed] + hi[crossed])
                for rows in (a[crossed], b[crossed]):
                    l_in[rows] = mid
                    u_in[rows] = mid
        A_in, C, offset, norms = layout.matrix, layout.C, layout.offset, layout.norms
        np.matmul(A_in, Z0, out=C)
        np.matmul(A_in, x_p, out=offset)
        # Scale each row once per tick (the levels inherit it): the solution does not change,
        # the conditioning of every level's QP does.
        if na == 2:
            np.hypot(layout.C_columns[0], layout.C_columns[1], out=norms)
        else:
            np.sqrt((C * C).sum(axis=1), out=norms)
        norms[norms < 1e-12] = 1.0
        np.divide(C, layout.norms_column, out=C)
        lower, upper = layout.scaled_lower, layout.scaled_upper
        np.subtract(l_in, offset, out=lower)
        np.divide(lower, norms, out=lower)
        np.subtract(u_in, offset, out=upper)
        np.divide(upper, norms, out=upper)
        # Every level's (T, t) is a view into one stack: T = [J; W Z0], t = [b - J x_p; -W x_p],
        # with b = xddot_d - Jdot v of each task (its TaskEquation.target).
        if self.task_rows:
            jac = np.concatenate([eq.jacobian for eq in equations], out=self._task_jacobian)
            b = np.concatenate(
                [eq.desired_acceleration for eq in equations], out=self._task_desired
            )
            drift = np.concatenate([eq.drift for eq in equations], out=self._task_drift)
            np.subtract(b, drift, out=b)
            np.matmul(jac, layout.Z0_motion, out=self._T_tasks)
            np.subtract(b, jac @ layout.x_p_motion, out=self._t_tasks)
        np.multiply(self._reg_column, Z0, out=self._T_reg)
        np.multiply(self._reg_negative, x_p, out=self._t_reg)
        blocks = self._blocks
        return WholeBodyProblem(
            x_p=x_p,
            Z0=Z0,
            C=C,
            lower=lower,
            upper=upper,
            row_names=layout.names,
            physical_rows=layout.physical,
            blocks=blocks,
            A_in=A_in,
            l_in=l_in,
            u_in=u_in,
            constraints=constraints,
            equations=equations,
            row_scale=norms,
            contact_range=contact_range,
            mass_matrix=mass,
            eom_rhs=eom_rhs,
            selection=self.selection,
            contact_target=target,
            m_max=m_max,
            stacked=self._stacked,
        )


def check_problem(problem: WholeBodyProblem) -> None:
    """Validate the tick's QP data once (finite, l <= u); every level derives from it.

    The task blocks are products of Z0 and x_p with the task equations (finite Jacobians of a
    finite state; references validated before), and C = A_in Z0 / scale: checking Z0 and x_p
    covers every level.

    Raises:
        QPError: NaN or inf in the data (e.g. from a NaN state or reference), or a row with
            l > u (the message names the row).
    """
    if not np.isfinite(float(problem.Z0.sum()) + float(problem.x_p.sum())):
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
