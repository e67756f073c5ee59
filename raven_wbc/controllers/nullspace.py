"""The paper's prioritized task-space controller (damped null-space cascade), eq. 12-22.

For tasks i = 1..n in priority order with J_i qddot = b_i (b_i = xddot_i,d - Jdot_i v):

* augmented Jacobian J_A,i = [J_1; ...; J_i], null-space projector N_i = I - J_A,i^+ J_A,i,
  N_0 = I;
* damped least squares A^+ = A^T (lambda I + A A^T)^-1;
* recursion, as printed in the paper (``recursion="printed"``):

  .. math:: \\ddot q_i = \\ddot q_{i-1} + N_i (J_i N_{i-1})^+ (b_i - J_i \\ddot q_{i-1}),

  or the usual form (``recursion="standard"``), which multiplies by N_{i-1} instead of N_i.
  **What the printed form changes:** N_i annihilates the row space of J_A,i, which contains
  the range of (J_i N_{i-1})^+. With an exact pseudo-inverse every update is zero; with
  damping the update survives only scaled by about lambda / (lambda + sigma^2), so the printed
  cascade tracks its tasks far more weakly than the standard one. Both are provided so that
  the benchmark can show the difference.

* torques under the non-slip constraint: J_c^T = Q [R; 0] (QR), S_u selects the rows of Q^T
  that span the unconstrained space (rank of J_c rows dropped), and
  tau = (S_u Q^T S^T)^+ S_u Q^T (M qddot_d + h - f_ext).

With two motors and a passive toe the last system is over-determined (the leg is
underactuated), so the torques do not realize qddot_d. :meth:`NullSpaceController.compute`
reports that *dynamic-consistency gap* and the accelerations, contact forces and limit
violations that the torques actually produce (constrained forward dynamics), without clipping
anything: the simulator saturates what the motors cannot deliver.

In flight the paper holds the leg joints at a fixed position: a joint PD.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import eigenpy
import numpy as np

from raven_wbc.controllers.base import ControlCommand, RobotState, checked_state
from raven_wbc.controllers.diagnostics import StepDiagnostics, contact_force_figures
from raven_wbc.core.actuators import ActuatorModel
from raven_wbc.core.contact import contact_constraints
from raven_wbc.core.dynamics import DynamicsError, constrained_dynamics
from raven_wbc.core.forces import ExternalForceModel, check_force_model
from raven_wbc.core.model import RobotModel
from raven_wbc.core.model_pass import compute_model_pass
from raven_wbc.exceptions import ConfigError, StateError
from raven_wbc.references.base import Reference, as_reference
from raven_wbc.tasks.base import Task, TaskEquation, TaskReference, check_references

ReferenceSource = Reference | Callable[[float, RobotState], dict[str, TaskReference]]
RECURSIONS = ("printed", "standard")


def damped_pinv(matrix: np.ndarray, damping: float) -> np.ndarray:
    """Damped least-squares inverse A^T (lambda I + A A^T)^-1 (paper eq. 17).

    The Gram matrix lambda I + A A^T is symmetric positive definite: one Cholesky solve.
    """
    rows, cols = matrix.shape
    if rows > cols:  # equivalent form (A^T A + lambda I)^-1 A^T, better conditioned when tall
        gram = matrix.T @ matrix
        gram.flat[:: cols + 1] += damping
        return np.asarray(eigenpy.LLT(gram).solve(matrix.T)).reshape(cols, rows)
    gram = matrix @ matrix.T
    gram.flat[:: rows + 1] += damping
    return np.asarray(eigenpy.LLT(gram).solve(matrix)).reshape(matrix.shape).T


def cascade_accelerations(
    equations: Sequence[TaskEquation], nv: int, damping: float, recursion: str = "printed"
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Run the recursion of eq. 18-20 and return (qddot_d, [qddot_1, ..., qddot_n]).

    Args:
        equations: task equations in priority order.
        nv: number of velocity coordinates.
        damping: lambda > 0 of the damped pseudo-inverse.
        recursion: ``"printed"`` (N_i, as in the paper) or ``"standard"`` (N_{i-1}).
    """
    if recursion not in RECURSIONS:
        raise ConfigError(f"recursion must be one of {RECURSIONS}, got {recursion!r}")
    qddot = np.zeros(nv)
    history = []
    n_prev = np.eye(nv)
    stacked: list[np.ndarray] = []
    for eq in equations:
        stacked.append(eq.jacobian)
        j_aug = np.vstack(stacked)
        n_i = np.eye(nv) - damped_pinv(j_aug, damping) @ j_aug
        update = damped_pinv(eq.jacobian @ n_prev, damping) @ (eq.target - eq.jacobian @ qddot)
        qddot = qddot + (n_i if recursion == "printed" else n_prev) @ update
        history.append(qddot.copy())
        n_prev = n_i
    return qddot, history


def free_motion_rows(contact_jacobian: np.ndarray, nv: int) -> np.ndarray:
    """S_u Q^T of eq. 21: orthonormal rows spanning the motions the contact leaves free.

    With J_c^T = Q [R; 0] (QR), the rows of Q^T beyond the rank of J_c; from the SVD when
    the contact rows are dependent. No contact row: the identity (nv, nv).
    """
    m = contact_jacobian.shape[0]
    if not m:
        return np.eye(nv)
    q_mat, r_mat = np.linalg.qr(contact_jacobian.T, mode="complete")
    rank = int(np.sum(np.abs(np.diag(r_mat[:m, :m])) > 1e-10))
    if rank == m:
        return q_mat[:, m:].T  # rows of Q^T spanning the unconstrained space (paper)
    # Dependent rows: an unpivoted QR's trailing columns need not span null(J_c); take it
    # from the SVD. tau is unchanged by the choice of orthonormal basis.
    _, sv, vt = np.linalg.svd(contact_jacobian)
    rank = int(np.sum(sv > 1e-10 * max(1.0, float(sv[0]))))
    return vt[rank:]


def consistency_gap(
    contact_map: np.ndarray, selection: np.ndarray, tau: np.ndarray, required: np.ndarray
) -> float:
    """|| S_u Q^T (S^T tau - required) ||: the dynamic-consistency gap of any command.

    ``required`` = M qddot + h - f_ext for the command's accelerations; S_u Q^T spans the
    complement of the contact forces' directions, the rows of ``contact_map`` (the force map
    G of :class:`~raven_wbc.core.contact.ContactConstraints`: the contact Jacobian, plus the
    friction of sliding feet). The gap is the part of the generalized force the accelerations
    need that neither the torques nor the contact can produce (N or N m); the cascade's
    :func:`constrained_torques` reports it for its own contact model (the Jacobian).
    """
    s_u = free_motion_rows(contact_map, selection.shape[1])
    return float(np.linalg.norm(s_u @ (selection.T @ tau - required)))


def constrained_torques(
    mass: np.ndarray,
    bias: np.ndarray,
    external: np.ndarray,
    selection: np.ndarray,
    contact_jacobian: np.ndarray,
    qddot_d: np.ndarray,
    damping: float,
) -> tuple[np.ndarray, float]:
    """Torques by the QR projection of eq. 21-22, and the residual they leave.

    Returns:
        (tau, gap) where gap = || S_u Q^T (S^T tau - (M qddot_d + h - f_ext)) ||, the part of
        the required generalized force the motors cannot produce (N or N m).
    """
    required = mass @ qddot_d + bias - external
    s_u = free_motion_rows(contact_jacobian, mass.shape[0])
    a_mat = s_u @ selection.T
    tau = damped_pinv(a_mat, damping) @ (s_u @ required)
    gap = float(np.linalg.norm(a_mat @ tau - s_u @ required))
    return tau, gap


class NullSpaceController:
    """The paper's cascade as a controller.

    Args:
        robot: the robot.
        tasks: tasks in priority order (paper: pitch, horizontal, vertical).
        reference: t, state -> {task name: TaskReference}.
        damping: lambda of the damped pseudo-inverse (paper eq. 17).
        recursion: ``"printed"`` or ``"standard"``; see the module docstring.
        forces: the external forces the controller knows
            (:class:`~raven_wbc.core.forces.ExternalForceModel`); default the robot's own.
        flight_hold: (kp, kd) of the joint hold in flight (N m/rad, N m s/rad).
        baumgarte: (kp, kd) used to evaluate the constrained dynamics of its own command.
        diagnostics: after computing the torques (outside ``info["step_us"]``), evaluate what
            they really do: constrained forward dynamics, contact forces, friction ratio. Off
            by default (it costs a second constrained solve per tick); the shipped
            definitions ask for it (``[nullspace] diagnostics = true``) so that their runs
            report what the cascade violates.
    """

    def __init__(
        self,
        robot: RobotModel,
        tasks: Sequence[Task],
        reference: ReferenceSource,
        *,
        damping: float = 1e-4,
        recursion: str = "printed",
        forces: ExternalForceModel | None = None,
        flight_hold: tuple[float, float] = (5.0, 0.1),
        baumgarte: tuple[float, float] = (400.0, 40.0),
        diagnostics: bool = False,
    ) -> None:
        if not damping > 0:
            raise ConfigError(f"damping (lambda) must be > 0, got {damping}")
        if recursion not in RECURSIONS:
            raise ConfigError(f"recursion must be one of {RECURSIONS}, got {recursion!r}")
        self.robot = robot
        self.tasks = list(tasks)
        self.reference = as_reference(reference)
        self.damping = damping
        self.recursion = recursion
        self.forces = check_force_model(forces, robot.nv) or robot.forces
        self.flight_hold = flight_hold
        self.baumgarte = baumgarte
        self.diagnostics = diagnostics
        self.actuator = ActuatorModel(robot)
        self.data = robot.model.createData()
        self._q_index = robot.actuated_q
        self._hold_target: np.ndarray | None = None
        self._row_cache: dict = {}

    def reset(self) -> None:
        """Forget the flight hold target and reset the reference."""
        self._hold_target = None
        self.reference.reset()

    def compute(self, state: RobotState, t: float) -> ControlCommand:
        """Torques for ``state`` at ``t``; ``info`` reports consistency gap and violations."""
        tic = time.perf_counter()
        robot, data = self.robot, self.data
        state = checked_state(robot, state, t, arrays=False)  # q, v: by the model pass
        model = compute_model_pass(robot, data, self.forces, state.q, state.v, t)
        q, v, terms, ext = model.q, model.v, model.terms, model.external
        state = RobotState(q, v, state.contact)
        raw_refs = self.reference.references(t, state, model)
        refs = check_references(self.tasks, raw_refs)
        planned = self.reference.contact_plan(t, state)
        if planned is not None:
            state = RobotState(q, v, planned)
        if not state.contact.in_contact:
            return self._flight(state, tic, raw_refs)
        self._hold_target = None
        equations = [
            task.compute_equation(robot, data, q, v, refs[task.name], checked=True)
            for task in self.tasks
        ]
        qddot_d, _ = cascade_accelerations(equations, robot.nv, self.damping, self.recursion)
        cons = contact_constraints(robot, data, q, v, state.contact, cache=self._row_cache)
        tau, gap = constrained_torques(
            terms.mass_matrix,
            terms.bias,
            ext.total,
            robot.selection,
            cons.jacobian,
            qddot_d,
            self.damping,
        )
        elapsed = (time.perf_counter() - tic) * 1e6
        info = StepDiagnostics(
            step_us=elapsed,
            consistency_gap=gap,
            qddot_desired=qddot_d,
            task_errors={eq.name: eq.error.copy() for eq in equations},
            torque_excess=float(self.actuator.excess(tau, v).max(initial=0.0)),
            reference_phase=self.reference.phase,
        )
        if not self.diagnostics:
            return ControlCommand(tau, qddot_d, None, info)
        # What the command really does (diagnostics, outside the timed part).
        try:
            real = constrained_dynamics(
                robot, terms, cons, robot.selection.T @ tau + ext.total, baumgarte=self.baumgarte
            )
            info.qddot_realized = real.acceleration
            info.acceleration_gap = float(np.linalg.norm(real.acceleration - qddot_d))
            info.normal_forces, info.friction_ratio, info.point_normal_forces = (
                contact_force_figures(cons, real.forces, range(len(robot.feet)))
            )
        except DynamicsError as exc:
            info.dynamics_error = str(exc)
        return ControlCommand(tau, qddot_d, None, info)

    def _flight(
        self, state: RobotState, tic: float, refs: dict[str, TaskReference]
    ) -> ControlCommand:
        """Joint PD in flight: toward the ``posture`` reference if given, else hold."""
        q_act = state.q[self._q_index]
        posture = refs.get("posture")
        if posture is not None:
            target = np.broadcast_to(np.asarray(posture.position, dtype=float), q_act.shape)
            if not np.isfinite(target).all():
                raise StateError("reference of task 'posture'", "position is not finite")
            self._hold_target = target.copy()
        elif self._hold_target is None:
            self._hold_target = q_act.copy()
        kp, kd = self.flight_hold
        tau = kp * (self._hold_target - q_act) - kd * state.v[self.robot.actuated_v]
        return ControlCommand(
            tau,
            None,
            None,
            StepDiagnostics(
                step_us=(time.perf_counter() - tic) * 1e6,
                phase="flight",
                reference_phase=self.reference.phase,
            ),
        )
