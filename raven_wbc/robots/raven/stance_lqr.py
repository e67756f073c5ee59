"""Balance on the passive toe: an LQR of RAVEN's linearized flat-foot stance (planar model).

With the toe flat on the ground (both of its points held) the planar robot keeps 3 degrees
of freedom, its joint angles s = (hip, ankle, toe deflection): the base follows from the
held toe. Two of them are motors; the toe is passive, held by its light spring only, and the
ground force's centre of pressure along the foot is set by that spring's deflection. Any two
of pitch, CoM height and CoM forward position can be tracked tick by tick, the third is then
left to the dynamics (an inverted pendulum on a weak spring: it falls). This module plans
for all three at once:

* the **rest stance** (:func:`rest_stance`): the joint angles at which the robot is a static
  equilibrium with its pitch given and its CoM over a chosen point of the foot
  (``support_fraction``: 0 at the toe joint point, 1 at the toe tip), found by Newton's
  method on the passive toe's equation of motion;
* the **linearization** (:func:`linearize_stance`) about it, with the actuated joints'
  accelerations as inputs (collocated partial feedback linearization: given u = (hip'',
  ankle''), the toe's acceleration follows from the dynamics with the foot held)

  .. math::

      x = (s - s^*, \\dot s), \\quad \\dot x = A x + B u,

  by central differences of :func:`held_stance_accelerations`;
* the **gain** (:func:`stance_lqr`): u = -K x from :func:`raven_wbc.core.lqr.lqr`.

A controller follows u as the actuated joints' desired accelerations (the HQP's posture task,
:class:`~raven_wbc.robots.raven.stand.StanceReference`): it then produces the LQR's torques
through the true dynamics, within its torque, contact and friction limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from raven_wbc.core.contact import ContactState, contact_constraints, initial_contact
from raven_wbc.core.dynamics import compute_terms
from raven_wbc.core.forces import ExternalForceModel
from raven_wbc.core.lqr import LqrGain, lqr
from raven_wbc.core.values import finite_number
from raven_wbc.exceptions import ConfigError, ControlDesignError, DynamicsError
from raven_wbc.robots.raven.model import RavenModel

STATE_WEIGHTS = (100.0, 100.0, 100.0, 1.0, 1.0, 1.0)
"""Default Q diagonal: (hip, ankle, toe) angle errors (1/rad^2), then their rates (s^2/rad^2)."""
PITCH_WEIGHT = 1000.0
"""Default weight of the body pitch's error in Q (1/rad^2): with the foot held the pitch is a
constant minus the joint angles' sum, so Q gets ``PITCH_WEIGHT c c^T``, c = d pitch / d s."""
FLAT_TOLERANCE = 1e-6
"""m: the toe joint point and the toe tip at the same height within this count as a flat
foot."""
INPUT_WEIGHT = 0.01
"""Default R = r I on the actuated joints' accelerations (s^4/rad^2)."""
REST_TOLERANCE = 1e-11
"""Newton stops when the rest equations' residual (rad/s^2, rad, m) is below this."""
LINEARIZATION_STEP = 1e-6
"""Central-difference step of :func:`linearize_stance` (rad, rad/s)."""


@dataclass(frozen=True)
class HeldStance:
    """RAVEN's planar model with its foot held flat where it is at ``q``.

    Attributes:
        robot: the planar RAVEN.
        forces: the springs (and any other external force) of the equation of motion.
        contact: the flat foot's contact, anchored at ``q``'s toe points.
        anchor: the toe tip's placement in the world at ``q``, which every stance keeps.
    """

    robot: RavenModel
    forces: ExternalForceModel
    contact: ContactState
    anchor: pin.SE3

    @classmethod
    def at(cls, robot: RavenModel, forces: ExternalForceModel, q: np.ndarray) -> HeldStance:
        """The stance whose foot is held where it is at ``q`` (planar RAVEN only).

        Raises:
            ConfigError: a 3D model (the stance LQR is the planar model's), or a foot that
                is not flat at ``q`` (its toe joint point and tip at different heights).
        """
        if robot.kind != "planar":
            raise ConfigError(
                f"the stance LQR uses the planar model; got RAVEN's {robot.kind} model"
            )
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, q)
        foot = robot.feet[0]
        anchor = data.oMf[foot.toe_tip_frame].copy()
        tilt = anchor.translation[2] - data.oMf[foot.toe_joint_frame].translation[2]
        if abs(tilt) > FLAT_TOLERANCE:
            raise ConfigError(
                f"the stance is held with the foot flat: at this q the toe tip is "
                f"{tilt * 1e3:+.2f} mm above the toe joint point (see flat_foot_configuration)"
            )
        return cls(robot, forces, initial_contact(robot, q, "FLAT"), anchor)

    @property
    def joints(self) -> np.ndarray:
        """Indices of s = (hip, ankle, toe) in q (and v: the planar model's q is v-shaped)."""
        f = self.robot.feet[0]
        return np.array([f.hip_q, f.ankle_q, f.toe_q], dtype=np.intp)

    def configuration(self, data: pin.Data, s: np.ndarray) -> np.ndarray:
        """The q with joint angles ``s`` (3,), the base placed so the toe tip keeps its anchor.

        The toe is one rigid body: its tip's placement fixes it, so the toe joint point stays
        on the ground too.
        """
        q = np.zeros(self.robot.nq)
        q[self.joints] = s
        pin.framesForwardKinematics(self.robot.model, data, q)
        base = self.anchor * data.oMf[self.robot.feet[0].toe_tip_frame].inverse()
        rotation = base.rotation
        q[0], q[1] = base.translation[0], base.translation[2]
        q[2] = math.atan2(rotation[2, 0], rotation[0, 0])  # nose-up pitch: about -y
        return q

    def velocity(self, data: pin.Data, q: np.ndarray, sdot: np.ndarray) -> np.ndarray:
        """The v with joint rates ``sdot`` (3,) and the base's rates that keep the foot still."""
        v = np.zeros(self.robot.nv)
        compute_terms(self.robot, data, q, v, checked=True)
        jac = contact_constraints(self.robot, data, q, v, self.contact).jacobian
        joints = self.joints
        base = np.setdiff1d(np.arange(self.robot.nv), joints)
        v[joints] = sdot
        v[base] = -np.linalg.lstsq(jac[:, base], jac[:, joints] @ sdot, rcond=None)[0]
        return v


def held_stance_accelerations(
    stance: HeldStance, data: pin.Data, q: np.ndarray, v: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """qddot, motor torques and contact forces with the foot held and actuated accelerations u.

    Solves, for (qddot, tau, f),

    .. math::

        M \\ddot q + h = S^T \\tau + J_c^T f + f_{ext}, \\quad
        J_c \\ddot q + \\dot J_c \\dot q = 0, \\quad S \\ddot q = u

    in the least-squares sense (the flat foot's two points give 4 rows of rank 3: f is the
    minimum-norm split, qddot and tau are unique).

    Raises:
        DynamicsError: the system has no exact solution (residual above 1e-8).
    """
    robot = stance.robot
    nv = robot.nv
    sel = robot.selection
    na = sel.shape[0]
    terms = compute_terms(robot, data, q, v, checked=True)
    cons = contact_constraints(robot, data, q, v, stance.contact)
    jac = cons.jacobian
    nc = jac.shape[0]
    external = stance.forces.spring_torques(q)
    kkt = np.zeros((nv + nc + na, nv + na + nc))
    kkt[:nv, :nv] = terms.mass_matrix
    kkt[:nv, nv : nv + na] = -sel.T
    kkt[:nv, nv + na :] = -jac.T
    kkt[nv : nv + nc, :nv] = jac
    kkt[nv + nc :, :nv] = sel
    rhs = np.concatenate([external - terms.bias, -cons.drift, u])
    sol = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
    residual = float(np.abs(kkt @ sol - rhs).max())
    if not math.isfinite(residual) or residual > 1e-8 * max(1.0, float(np.abs(rhs).max())):
        raise DynamicsError(
            f"held-stance dynamics have no exact solution (residual {residual:.2e})",
            residual=residual,
        )
    return sol[:nv], sol[nv : nv + na], sol[nv + na :]


def _state_derivative(
    stance: HeldStance, data: pin.Data, rest: np.ndarray, x: np.ndarray, u: np.ndarray
) -> np.ndarray:
    """The state's derivative (sdot, sddot) at x = (s - s*, sdot) and u."""
    q = stance.configuration(data, rest + x[:3])
    v = stance.velocity(data, q, x[3:])
    qdd, _, _ = held_stance_accelerations(stance, data, q, v, u)
    return np.concatenate([x[3:], qdd[stance.joints]])


def rest_stance(
    robot: RavenModel,
    forces: ExternalForceModel,
    q: np.ndarray,
    support_fraction: float,
    pitch: float | None = None,
    iterations: int = 50,
) -> np.ndarray:
    """The static stance with ``q``'s foot, a pitch and the CoM over a point of the foot.

    Solves for s = (hip, ankle, toe) with Newton's method (numerical Jacobian) the three
    equations: the passive toe's acceleration is zero at rest with the motors holding (u =
    0); the pitch is ``pitch`` (default ``q``'s); the whole-body CoM's x is
    ``support_fraction`` of the way from the toe joint point to the toe tip. At such a rest
    the ground's centre of pressure lies under the CoM, where the toe spring's deflection
    puts it.

    Args:
        robot: planar RAVEN.
        forces: its external forces (the springs).
        q: a configuration with the foot flat on the ground (the start).
        support_fraction: where the CoM rests along the foot, in [0.05, 0.95].
        pitch: the body pitch at rest (rad, nose up); None: ``q``'s.
        iterations: Newton's iteration limit.

    Returns:
        q at rest (nq,).

    Raises:
        ConfigError: ``support_fraction`` outside [0.05, 0.95], or a 3D model.
        ControlDesignError: Newton does not converge, or the rest has a body point under
            the ground or a joint outside its limits.
    """
    if not (math.isfinite(support_fraction) and 0.05 <= support_fraction <= 0.95):
        raise ConfigError(f"support_fraction must be in [0.05, 0.95], got {support_fraction}")
    stance = HeldStance.at(robot, forces, q)
    data = robot.model.createData()
    foot = robot.feet[0]
    pin.framesForwardKinematics(robot.model, data, q)
    joint_x = data.oMf[foot.toe_joint_frame].translation[0]
    tip_x = data.oMf[foot.toe_tip_frame].translation[0]
    target_x = joint_x + support_fraction * (tip_x - joint_x)
    pitch = float(q[2]) if pitch is None else float(pitch)
    if not math.isfinite(pitch):
        raise ConfigError(f"the rest pitch must be finite, got {pitch}")
    zero_u = np.zeros(len(robot.actuated_v))

    def residual(s: np.ndarray) -> np.ndarray:
        qs = stance.configuration(data, s)
        qdd, _, _ = held_stance_accelerations(stance, data, qs, np.zeros(robot.nv), zero_u)
        com = pin.centerOfMass(robot.model, data, qs)
        return np.array([qdd[foot.toe_v], qs[2] - pitch, com[0] - target_x])

    s = q[stance.joints].astype(float).copy()
    worst = math.inf
    try:
        for _ in range(iterations + 1):
            r = residual(s)
            worst = float(np.abs(r).max())
            if worst < REST_TOLERANCE:
                break
            jac = np.zeros((3, 3))
            for k in range(3):
                step = np.zeros(3)
                step[k] = 1e-7
                jac[:, k] = (residual(s + step) - residual(s - step)) / 2e-7
            s = s - np.linalg.lstsq(jac, r, rcond=None)[0]
    except (DynamicsError, np.linalg.LinAlgError) as exc:
        raise ControlDesignError(
            f"no rest stance with the CoM at {support_fraction} of the foot: {exc}"
        ) from None
    if not worst < REST_TOLERANCE:
        raise ControlDesignError(
            f"no rest stance with the CoM at {support_fraction} of the foot: Newton did not "
            f"converge in {iterations} steps (residual {worst:.2e})"
        )
    rest = stance.configuration(data, s)
    _check_rest(robot, data, rest, support_fraction)
    return rest


def _check_rest(robot: RavenModel, data: pin.Data, q: np.ndarray, fraction: float) -> None:
    """A rest inside the joint limits with every body point above the ground."""
    from raven_wbc.robots.raven.model import BODY_CONTACTS

    low, high = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    outside = [
        robot.model.names[int(j)]
        for j in range(1, robot.model.njoints)
        if any(
            not (low[i] - 1e-9 <= q[i] <= high[i] + 1e-9)
            for i in range(
                robot.model.joints[j].idx_q,
                robot.model.joints[j].idx_q + robot.model.joints[j].nq,
            )
        )
    ]
    if outside:
        raise ControlDesignError(
            f"the rest stance with the CoM at {fraction} of the foot puts joints {outside} "
            "beyond their limits"
        )
    pin.framesForwardKinematics(robot.model, data, q)
    for name in BODY_CONTACTS:
        height = data.oMf[robot.frame_id(name)].translation[2]
        if height < 0.0:
            raise ControlDesignError(
                f"the rest stance with the CoM at {fraction} of the foot puts the body point "
                f"{name!r} {-height * 1e3:.1f} mm under the ground: choose a support fraction "
                "nearer the toe tip"
            )


@dataclass(frozen=True)
class StanceLinearization:
    """The flat-foot stance linearized about a rest (x = (s - s*, sdot), u = actuated sddot).

    Attributes:
        rest: q at rest (nq,).
        joints: indices of s = (hip, ankle, toe) in q and v.
        state_matrix: A (6, 6).
        input_matrix: B (6, 2).
    """

    rest: np.ndarray
    joints: np.ndarray
    state_matrix: np.ndarray
    input_matrix: np.ndarray


def linearize_stance(
    robot: RavenModel, forces: ExternalForceModel, rest: np.ndarray
) -> StanceLinearization:
    """A and B of the flat-foot stance about ``rest`` (central differences).

    Raises:
        ControlDesignError: ``rest`` is not an equilibrium (its x' is not zero at u = 0).
    """
    stance = HeldStance.at(robot, forces, rest)
    data = robot.model.createData()
    s_rest = rest[stance.joints].astype(float)
    na = len(robot.actuated_v)
    at_rest = _state_derivative(stance, data, s_rest, np.zeros(6), np.zeros(na))
    if float(np.abs(at_rest).max()) > 1e-6:
        raise ControlDesignError(
            f"the stance is not at rest (x' = {np.round(at_rest, 8).tolist()}): linearize "
            "about rest_stance()"
        )
    eps = LINEARIZATION_STEP
    a = np.zeros((6, 6))
    b = np.zeros((6, na))
    for k in range(6):
        dx = np.zeros(6)
        dx[k] = eps
        plus = _state_derivative(stance, data, s_rest, dx, np.zeros(na))
        minus = _state_derivative(stance, data, s_rest, -dx, np.zeros(na))
        a[:, k] = (plus - minus) / (2 * eps)
    for k in range(na):
        du = np.zeros(na)
        du[k] = eps
        plus = _state_derivative(stance, data, s_rest, np.zeros(6), du)
        minus = _state_derivative(stance, data, s_rest, np.zeros(6), -du)
        b[:, k] = (plus - minus) / (2 * eps)
    return StanceLinearization(rest.copy(), stance.joints, a, b)


def check_state_weights(weights: tuple[float, ...] | list[float]) -> None:
    """Check the LQR's six state weights.

    The three angles' must be > 0 (else the rest is not returned to), the rates' >= 0.

    Raises:
        ConfigError: otherwise, naming the rule.
    """
    ok = (
        isinstance(weights, tuple | list)
        and len(weights) == 6
        and all(finite_number(w) for w in weights)
    )
    if not ok or not (all(w > 0 for w in weights[:3]) and all(w >= 0 for w in weights[3:])):
        raise ConfigError(
            "state_weights must be 6 finite numbers: the hip, ankle and toe angles' > 0, "
            f"their rates' >= 0; got {weights!r}"
        )


def flat_foot_configuration(robot: RavenModel, q: np.ndarray) -> np.ndarray:
    """The configuration ``q`` with its toe deflected so the foot is flat, on the ground.

    The toe lies flat when the chain of absolute angles closes, pitch + hip + ankle + theta3
    + toe = 360 deg (the paper's Table 2 reading); the robot is then moved vertically so its
    toe joint point is at height 0. A drop's start (its toe at any deflection in the air)
    thus gives the stance it lands into.

    Raises:
        ConfigError: a 3D model.
    """
    if robot.kind != "planar":
        raise ConfigError(f"the stance LQR uses the planar model; got RAVEN's {robot.kind} model")
    foot = robot.feet[0]
    out = np.array(q, dtype=float)
    closure = 2.0 * math.pi - robot.params.leg.theta3 - out[2] - out[foot.hip_q] - out[foot.ankle_q]
    out[foot.toe_q] = math.remainder(closure, 2.0 * math.pi)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, out)
    out[1] -= data.oMf[foot.toe_joint_frame].translation[2]
    return out


def pitch_gradient(robot: RavenModel, forces: ExternalForceModel, q: np.ndarray) -> np.ndarray:
    """The gradient d pitch / d s (3,), the foot held where it is at ``q`` (central differences)."""
    stance = HeldStance.at(robot, forces, q)
    data = robot.model.createData()
    s = q[stance.joints].astype(float)
    grad = np.zeros(3)
    for k in range(3):
        step = np.zeros(3)
        step[k] = LINEARIZATION_STEP
        plus = stance.configuration(data, s + step)[2]
        minus = stance.configuration(data, s - step)[2]
        grad[k] = (plus - minus) / (2 * LINEARIZATION_STEP)
    return grad


@dataclass(frozen=True)
class StanceLqr:
    """The stance's LQR: u = -K (s - s*, sdot), the actuated joints' desired accelerations.

    Attributes:
        linearization: the linear model it was designed on.
        design: gain, Riccati solution, closed-loop poles.
    """

    linearization: StanceLinearization
    design: LqrGain

    def state(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The LQR's state x = (s - s*, sdot) (6,) at (q, v)."""
        j = self.linearization.joints
        return np.concatenate([q[j] - self.linearization.rest[j], v[j]])

    def acceleration(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The LQR's u = -K x: the hip's and ankle's desired accelerations (rad/s^2)."""
        return -self.design.gain @ self.state(q, v)


def stance_lqr(
    robot: RavenModel,
    forces: ExternalForceModel,
    rest: np.ndarray,
    state_weights: tuple[float, ...] = STATE_WEIGHTS,
    input_weight: float = INPUT_WEIGHT,
    pitch_weight: float = PITCH_WEIGHT,
) -> StanceLqr:
    """The LQR of the flat-foot stance about ``rest`` (see the module's docstring).

    Args:
        robot: planar RAVEN.
        forces: its external forces (the springs).
        rest: the rest stance (:func:`rest_stance`).
        state_weights: Q's diagonal: (hip, ankle, toe) angle errors (1/rad^2), each > 0,
            then their rates (s^2/rad^2), each >= 0.
        input_weight: r of R = r I on the actuated accelerations (s^4/rad^2), > 0.
        pitch_weight: the pitch error's weight added to Q (1/rad^2), >= 0.

    Raises:
        ConfigError: weights of the wrong count or sign.
        ControlDesignError: ``rest`` not an equilibrium, or no stabilizing gain.
    """
    check_state_weights(state_weights)
    if not (math.isfinite(input_weight) and input_weight > 0):
        raise ConfigError(f"input_weight must be > 0, got {input_weight}")
    if not (math.isfinite(pitch_weight) and pitch_weight >= 0):
        raise ConfigError(f"pitch_weight must be >= 0, got {pitch_weight}")
    lin = linearize_stance(robot, forces, rest)
    na = lin.input_matrix.shape[1]
    weights = np.diag(np.asarray(state_weights, dtype=float))
    pitch_row = np.concatenate([pitch_gradient(robot, forces, rest), np.zeros(3)])
    weights += pitch_weight * np.outer(pitch_row, pitch_row)
    design = lqr(lin.state_matrix, lin.input_matrix, weights, input_weight * np.eye(na))
    return StanceLqr(lin, design)
