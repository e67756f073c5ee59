"""Hierarchical QP whole-body controller (strict priorities) on ProxQP.

Modules: :mod:`.space` (the decision layout), :mod:`.limits` (the hard limits, one class
each), :mod:`.problem` (the reduced problem and its compiled workspace), :mod:`.solve` (the
level solves per back-end), :mod:`.relaxation`, :mod:`.verification` and :mod:`.controller`.

Decision variables ``x = (qddot, tau, f)`` with ``f`` padded to the largest contact-row count,
so that every QP keeps its size across contact phases.

**Hard level** (never traded against a task):

* equations of motion ``M qddot - S^T tau - G^T f = f_ext - h`` (f_ext: the external-force
  model's springs, propulsion, aerodynamics);
* contact acceleration ``J_c qddot = -Jdot_c v - K_d J_c v - K_p e`` (the simulator's
  Baumgarte correction), padded force slots ``f_k = 0``;
* torque-speed envelope ``tau_min(v) <= tau <= tau_max(v)``, at the tick's speed and on the
  motor line at the speed reached after one control period, ``v + T qddot`` (so that the
  held torque stays inside the envelope while the joint accelerates);
* unilateral contact ``f_n >= f_min`` (and stop torque >= 0), for a sole on three or more
  points its support polygon ``S f >= f_min`` (the centre of pressure inside the hull of
  its active points); friction pyramid ``F f <= 0``;
* joint position and speed limits as acceleration bounds on the actuated joints;
* optionally (``[limits] torque_rate``) the command's slew from the last tick,
  ``|tau - tau_last| <= r (t - t_last)``.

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

Verification: cheap invariants (finite data, l <= u, solver status, the scaled hard rows at
the solution) run every tick; ``verify=True`` also re-checks the unreduced problem.
"""

from raven_wbc.controllers.hqp.controller import (
    MAX_EPS_ABS,
    MIN_EPS_ABS,
    HQPController,
    Regularization,
)
from raven_wbc.controllers.hqp.limits import (
    EndOfPeriodEnvelope,
    FrictionPyramid,
    HardLimit,
    JointPositionLimit,
    JointSpeedLimit,
    LimitRows,
    Limits,
    SupportPolygon,
    TorqueEnvelope,
    TorqueRate,
    UnilateralContact,
)
from raven_wbc.controllers.hqp.problem import ProblemWorkspace, WholeBodyProblem
from raven_wbc.controllers.hqp.solve import BACKENDS, POLICIES, LevelResult, nullspace
from raven_wbc.controllers.hqp.space import DecisionSpace
from raven_wbc.controllers.hqp.verification import Verification

__all__ = [
    "BACKENDS",
    "MAX_EPS_ABS",
    "MIN_EPS_ABS",
    "POLICIES",
    "DecisionSpace",
    "EndOfPeriodEnvelope",
    "FrictionPyramid",
    "HQPController",
    "HardLimit",
    "JointPositionLimit",
    "JointSpeedLimit",
    "LevelResult",
    "LimitRows",
    "Limits",
    "ProblemWorkspace",
    "Regularization",
    "SupportPolygon",
    "TorqueEnvelope",
    "TorqueRate",
    "UnilateralContact",
    "Verification",
    "WholeBodyProblem",
    "nullspace",
]
