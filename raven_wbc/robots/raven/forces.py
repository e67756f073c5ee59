"""Generalized forces other than the motors: springs, thrust, wing, tail and leg aerodynamics.

Every function returns a generalized force in R^nv (N or N m per coordinate) that enters the
equation of motion on the right-hand side,

.. math:: M(q)\\ddot q + h(q, \\dot q) = S^T \\tau + J_c^T f_c + f_{ext},

and the simulator and both controllers use the same functions. Point forces are mapped with
the linear rows of the frame Jacobian in the world-aligned frame, ``f_gen = J_p^T F_world``.
Functions that take ``data`` expect ``pin.computeJointJacobians`` (or ``computeAllTerms``) and
``updateFramePlacements`` to have been called for the current (q, v).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from raven_wbc.core.forces import (
    WORLD,
    ExternalForceModel,
    ExternalForces,
    point_force_to_generalized,
)
from raven_wbc.exceptions import ModelError, StateError
from raven_wbc.robots.raven.model import RavenFoot, RavenModel


class RavenForceParts(NamedTuple):
    """RAVEN's non-motor generalized forces at one state, part by part.

    Attributes:
        total: sum of the generalized forces below (nv,).
        spring: ankle and toe springs (nv,).
        thrust: propeller (nv,).
        aero: wing plus tail plus the legs' drag (nv,).
        thrust_world: propeller force in the world frame (3,), N.
        wing_world: wing lift + drag in the world frame (3,), N.
        tail_world: tail lift + drag in the world frame (3,), N.
        legs_world: the legs' drag, summed over the segments of every leg, in the world
            frame (3,), N.
    """

    total: np.ndarray
    spring: np.ndarray
    thrust: np.ndarray
    aero: np.ndarray
    thrust_world: np.ndarray
    wing_world: np.ndarray
    tail_world: np.ndarray
    legs_world: np.ndarray


def spring_torques(robot: RavenModel, q: np.ndarray) -> np.ndarray:
    """Ankle and toe spring torques as a generalized force (N m).

    tau_ankle = -k_a (q_ankle - q_ankle_rest), tau_toe = -k_t q_toe (deflection from rest),
    times :attr:`RobotModel.leg_multiplicity` (the planar leg carries both legs' springs).
    """
    leg = robot.params.leg
    out = np.zeros(robot.nv)
    n = robot.leg_multiplicity
    ankle_q, ankle_v, toe_q, toe_v = robot.spring_indices
    out[ankle_v] = (-n * leg.ankle_spring_stiffness) * (q[ankle_q] - leg.ankle_spring_rest)
    out[toe_v] = (-n * leg.toe_spring_stiffness) * q[toe_q]
    return out


def toe_spring_energy(robot: RavenModel, q: np.ndarray, foot: RavenFoot) -> float:
    """Elastic energy (J) in one modelled foot's toe spring (both legs' in the planar model)."""
    return 0.5 * robot.leg_multiplicity * robot.params.leg.toe_spring_stiffness * q[foot.toe_q] ** 2


def spring_energy(robot: RavenModel, q: np.ndarray) -> float:
    """Elastic energy stored in the ankle and toe springs (J)."""
    leg = robot.params.leg
    n = robot.leg_multiplicity
    energy = 0.0
    for foot in robot.feet:
        energy += (
            0.5 * n * leg.ankle_spring_stiffness * (q[foot.ankle_q] - leg.ankle_spring_rest) ** 2
        )
        energy += toe_spring_energy(robot, q, foot)
    return energy


def spring_energy_series(robot: RavenModel, configurations: np.ndarray) -> np.ndarray:
    """:func:`spring_energy` of every row of ``configurations`` (N, nq) at once (J)."""
    leg = robot.params.leg
    n = robot.leg_multiplicity
    q = np.asarray(configurations, dtype=float).reshape(-1, robot.nq)
    energy = np.zeros(q.shape[0])
    for foot in robot.feet:
        energy += (
            0.5 * n * leg.ankle_spring_stiffness * (q[:, foot.ankle_q] - leg.ankle_spring_rest) ** 2
        )
        energy += 0.5 * n * leg.toe_spring_stiffness * q[:, foot.toe_q] ** 2
    return energy


def thrust_magnitude(robot: RavenModel, throttle: float) -> float:
    """Propeller thrust (N) at ``throttle`` in [0, 1]: T_max * throttle ** thrust_exponent."""
    if not 0.0 <= throttle <= 1.0 or not math.isfinite(throttle):
        raise StateError("throttle", f"{throttle!r} is outside [0, 1]")
    a = robot.params.aero
    return a.max_thrust * throttle**a.thrust_exponent


def thrust_force(
    robot: RavenModel, data: pin.Data, throttle: float
) -> tuple[np.ndarray, np.ndarray]:
    """Propeller force: (generalized force (nv,), world force (3,) in N).

    The thrust acts at the thrust point along the body's forward axis turned nose-up by the
    thrust angle offset.
    """
    fid = robot.frame_id("thrust_point")
    return _thrust_force(robot, data, data.oMf, throttle, fid, _thrust_direction(robot))


def _thrust_direction(robot: RavenModel) -> np.ndarray:
    """The thrust's unit direction in the thrust point's frame (3,)."""
    offset = robot.params.aero.thrust_angle_offset
    return np.array([math.cos(offset), 0.0, math.sin(offset)])


def _thrust_force(
    robot: RavenModel,
    data: pin.Data,
    placements: pin.StdVec_SE3,
    throttle: float,
    fid: int,
    direction: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`thrust_force` with its inputs looked up once.

    Args:
        robot: the RAVEN model.
        data: its data, holding the kinematics of (q, v).
        placements: the frames' world placements (``data.oMf``).
        throttle: the propeller command in [0, 1].
        fid: the thrust point's frame id.
        direction: the thrust's unit direction in that frame (3,).
    """
    magnitude = thrust_magnitude(robot, throttle)
    force = placements[fid].rotation @ (magnitude * direction)
    return point_force_to_generalized(robot.model, data, fid, force), force


def lift_drag_coefficients(
    alpha: float, aspect_ratio: float, cd0: float, oswald: float, stall: float, blend: float
) -> tuple[float, float]:
    """Lift and drag coefficients with a smooth stall.

    Attached flow: C_L = a alpha with the finite-wing slope a = 2 pi / (1 + 2 / AR),
    C_D = C_D0 + C_L^2 / (pi e AR). Separated flow (flat plate): C_L = sin 2alpha,
    C_D = C_D0 + 2 sin^2 alpha. A logistic blend of width ``blend`` centred on ``stall``
    (in |alpha|) joins the two.
    """
    slope = 2.0 * math.pi / (1.0 + 2.0 / aspect_ratio)
    cl_att = slope * alpha
    cd_att = cd0 + cl_att**2 / (math.pi * oswald * aspect_ratio)
    cl_sep = math.sin(2.0 * alpha)
    cd_sep = cd0 + 2.0 * math.sin(alpha) ** 2
    x = (abs(alpha) - stall) / blend
    sigma = 1.0 / (1.0 + math.exp(-max(min(x, 50.0), -50.0)))
    return (1.0 - sigma) * cl_att + sigma * cl_sep, (1.0 - sigma) * cd_att + sigma * cd_sep


def _surface_force(
    robot: RavenModel,
    data: pin.Data,
    placements: pin.StdVec_SE3,
    frame_id: int,
    area: float,
    incidence: float,
    aspect_ratio: float,
    cd0: float,
    wind_world: np.ndarray | None,
) -> np.ndarray:
    """Lift + drag (world, N) of one surface whose centre of pressure is ``frame_id``.

    ``placements`` are the frames' world placements (``data.oMf``).
    """
    a = robot.params.aero
    vel = pin.getFrameVelocity(robot.model, data, frame_id, WORLD).linear
    rotation = placements[frame_id].rotation
    air = vel if wind_world is None else vel - wind_world
    bx, _, bz = (air @ rotation).tolist()  # air-relative velocity in the body frame
    airspeed = math.hypot(bx, bz)
    if airspeed < a.min_airspeed:
        return np.zeros(3)
    alpha = math.atan2(-bz, bx) + incidence
    cl, cd = lift_drag_coefficients(
        alpha, aspect_ratio, cd0, a.wing_oswald, a.stall_angle, a.stall_blend
    )
    # Lift along the airflow direction u turned +90 deg in x-z, drag against u (body frame).
    k = 0.5 * a.air_density * airspeed * area  # dynamic pressure x area / airspeed
    ux, uz = bx, bz  # u * airspeed
    force_body = np.array([k * (-cl * uz - cd * ux), 0.0, k * (cl * ux - cd * uz)])
    return rotation @ force_body


def aero_forces(
    robot: RavenModel, data: pin.Data, wind_world: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Wing and tail lift and drag: (generalized force (nv,), wing world (3,), tail world (3,)).

    Needs ``pin.forwardKinematics(model, data, q, v)`` (velocities) in addition to the
    Jacobians. Wind is a uniform world-frame air velocity (m/s), default still air.
    """
    wing_id, tail_id = robot.frame_id("wing_force_point"), robot.frame_id("tail_force_point")
    return _aero_forces(robot, data, data.oMf, wind_world, wing_id, tail_id)


def _aero_forces(
    robot: RavenModel,
    data: pin.Data,
    placements: pin.StdVec_SE3,
    wind_world: np.ndarray | None,
    wing_id: int,
    tail_id: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`aero_forces` with the frames' placements (``data.oMf``) and ids given."""
    a = robot.params.aero
    wind = None if wind_world is None else np.asarray(wind_world, dtype=float)
    wing = _surface_force(
        robot,
        data,
        placements,
        wing_id,
        a.wing_area,
        a.wing_angle_offset,
        a.wing_aspect_ratio,
        a.wing_cd0,
        wind,
    )
    tail = _surface_force(
        robot,
        data,
        placements,
        tail_id,
        a.tail_area,
        a.tail_angle_offset,
        a.tail_aspect_ratio,
        a.tail_cd0,
        wind,
    )
    gen = point_force_to_generalized(robot.model, data, wing_id, wing)
    gen += point_force_to_generalized(robot.model, data, tail_id, tail)
    return gen, wing, tail


QUADRATURE_PIECES = 4
"""Each leg segment is cut into this many equal pieces, each integrated at its two
Gauss-Legendre points: exact where the cross-flow velocity keeps its direction and sign
along a piece (the integrand |u_perp| u_perp is then a quadratic), and second-order accurate
across the piece where it passes through zero (a limb swinging about a point of itself)."""


def _quadrature(pieces: int) -> tuple[np.ndarray, np.ndarray]:
    """Abscissae s in (0, 1) and weights (summing to 1) of the composite 2-point Gauss rule."""
    offsets = (0.5 - 0.5 / math.sqrt(3.0), 0.5 + 0.5 / math.sqrt(3.0))
    points = np.array([(k + o) / pieces for k in range(pieces) for o in offsets])
    return points, np.full(points.shape, 1.0 / (2 * pieces))


QUADRATURE = _quadrature(QUADRATURE_PIECES)
"""(abscissae, weights) of :data:`QUADRATURE_PIECES` pieces' Gauss points along a segment."""


def _leg_drag(
    robot: RavenModel,
    data: pin.Data,
    placements: pin.StdVec_SE3,
    wind_world: np.ndarray | None,
    chains: tuple[tuple[int, ...], ...],
) -> tuple[np.ndarray, np.ndarray]:
    """The legs' drag: (generalized force (nv,), world total (3,)).

    Each leg is the chain of frames hip, ankle, toe joint, toe tip; each of its three
    segments (upper limb; lower limb with its palm, as the chord from the ankle to the toe
    joint; toe) is a cylinder of width D = 2 ``limb_radius`` in cross flow: at the point s of
    the segment, the air's velocity u(s) relative to it (affine in s between the segment's
    end points) has its component across the axis, u_perp, resisted by
    dF = -1/2 rho C_d D |u_perp| u_perp ds; the axial component is not. The force is not
    antiparallel to u, but its power u . dF = -1/2 rho C_d D |u_perp|^3 ds only takes energy
    out. The integral is taken with :data:`QUADRATURE`, each point's force split between the
    segment's end points in proportion to its distance from the other end: the end points
    are joint origins (and the toe tip), whose linear velocities and Jacobians are the same
    whether read on the parent or the child body (a revolute joint does not move its
    origin), so the split is exact for the linear rows of the segment's rigid body. The
    planar model's lumped leg counts twice (:attr:`RobotModel.leg_multiplicity`).
    """
    a = robot.params.aero
    width = 2.0 * robot.params.leg.limb_radius
    coefficient = 0.5 * a.air_density * a.leg_drag_coefficient * width * robot.leg_multiplicity
    model = robot.model
    frames = [f for chain in chains for f in chain]
    firsts = np.cumsum([0, *(len(chain) for chain in chains[:-1])])
    starts = np.array(
        [i + k for i, chain in zip(firsts, chains, strict=True) for k in range(len(chain) - 1)]
    )
    ends = starts + 1
    position = np.array([placements[f].translation for f in frames])
    velocity = np.array([pin.getFrameVelocity(model, data, f, WORLD).linear for f in frames])
    if wind_world is not None:
        velocity = velocity - wind_world
    s, w = QUADRATURE
    axis = position[ends] - position[starts]  # (segments, 3)
    length = np.sqrt((axis * axis).sum(axis=1))
    axis = axis / np.maximum(length, 1e-12)[:, None]
    # The cross-flow velocity is affine along a segment: u_perp(s) = A + s (B - A), with A and
    # B its values at the segment's ends; at the quadrature points: (segments, points, 3).
    at_start = velocity[starts] - (velocity[starts] * axis).sum(axis=1)[:, None] * axis
    at_end = velocity[ends] - (velocity[ends] * axis).sum(axis=1)[:, None] * axis
    across = at_start[:, None, :] + s[None, :, None] * (at_end - at_start)[:, None, :]
    speed = np.sqrt((across * across).sum(axis=2))
    force = (-coefficient * length[:, None] * w[None, :] * speed)[:, :, None] * across
    at_frames = np.zeros((len(frames), 3))
    at_frames[starts] += ((1.0 - s)[None, :, None] * force).sum(axis=1)  # unique indices
    at_frames[ends] += (s[None, :, None] * force).sum(axis=1)
    gen = np.zeros(robot.nv)
    for f, force_at in zip(frames, at_frames, strict=True):
        gen += pin.getFrameJacobian(model, data, f, WORLD)[:3].T @ force_at
    return gen, at_frames.sum(axis=0)


def leg_drag(
    robot: RavenModel, data: pin.Data, wind_world: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The legs' drag: (generalized force (nv,), world total (3,), N).

    Needs ``pin.forwardKinematics(model, data, q, v)`` (velocities) in addition to the
    Jacobians and the frame placements. See :func:`_leg_drag` for the model.
    """
    wind = None if wind_world is None else np.asarray(wind_world, dtype=float)
    return _leg_drag(robot, data, data.oMf, wind, _RavenFrames.of(robot).leg_chains)


def force_parts(
    robot: RavenModel,
    data: pin.Data,
    q: np.ndarray,
    throttle: float,
    *,
    aero: bool = True,
    wind_world: np.ndarray | None = None,
) -> RavenForceParts:
    """RAVEN's springs, thrust and aerodynamics at (q, v) (``data`` holds their kinematics)."""
    return _force_parts(robot, data, q, throttle, aero, wind_world, _RavenFrames.of(robot))


class _RavenFrames(NamedTuple):
    """The frames of RAVEN's point forces and its legs' segments.

    Also the thrust's direction in its frame (3,); each leg is its chain of frames (hip,
    ankle, toe joint, toe tip), whose consecutive pairs are its segments.
    """

    thrust: int
    wing: int
    tail: int
    thrust_direction: np.ndarray
    leg_chains: tuple[tuple[int, ...], ...]

    @classmethod
    def of(cls, robot: RavenModel) -> _RavenFrames:
        """The frames of ``robot``."""
        chains = []
        for foot in robot.feet:
            prefix = "" if robot.kind == "planar" else f"{foot.name}_"
            ends = [robot.frame_id(prefix + n) for n in ("hip", "ankle", "toe")]
            chains.append((*ends, foot.toe_tip_frame))
        return cls(
            robot.frame_id("thrust_point"),
            robot.frame_id("wing_force_point"),
            robot.frame_id("tail_force_point"),
            _thrust_direction(robot),
            tuple(chains),
        )


def _force_parts(
    robot: RavenModel,
    data: pin.Data,
    q: np.ndarray,
    throttle: float,
    aero: bool,
    wind_world: np.ndarray | None,
    frames: _RavenFrames,
) -> RavenForceParts:
    """:func:`force_parts` with the force points' frames given (each placement read once)."""
    spring = spring_torques(robot, q)
    placements = data.oMf
    if throttle > 0.0:
        thrust, thrust_w = _thrust_force(
            robot, data, placements, throttle, frames.thrust, frames.thrust_direction
        )
    else:
        thrust, thrust_w = np.zeros(robot.nv), np.zeros(3)
    if aero:
        aero_gen, wing_w, tail_w = _aero_forces(
            robot, data, placements, wind_world, frames.wing, frames.tail
        )
        legs_gen, legs_w = _leg_drag(robot, data, placements, wind_world, frames.leg_chains)
        aero_gen = aero_gen + legs_gen
    else:
        aero_gen, wing_w, tail_w = np.zeros(robot.nv), np.zeros(3), np.zeros(3)
        legs_w = np.zeros(3)
    return RavenForceParts(
        spring + thrust + aero_gen, spring, thrust, aero_gen, thrust_w, wing_w, tail_w, legs_w
    )


ThrottleSchedule = Callable[[float], float]
"""A propeller command as a function of time, t (s) -> throttle in [0, 1]."""
WindSchedule = Callable[[float], np.ndarray]
"""A uniform world-frame wind as a function of time, t (s) -> air velocity (3,), m/s."""


def constant_throttle(value: float, start: float = 0.0) -> ThrottleSchedule:
    """A throttle schedule: 0 before ``start`` (s), ``value`` in [0, 1] after."""
    if not (isinstance(value, int | float) and 0.0 <= value <= 1.0):
        raise StateError("throttle", f"{value!r} is outside [0, 1]")
    level = float(value)
    return lambda t: level if t >= start else 0.0


class RavenForces(ExternalForceModel):
    """RAVEN's external-force model: springs, propeller thrust, wing, tail and leg aerodynamics.

    Args:
        robot: the RAVEN model.
        throttle: the propeller command, a constant in [0, 1] or a schedule t -> [0, 1].
        aero: include the wing and tail lift and drag and the legs' drag.
        wind: uniform world wind (m/s), a (3,) vector or a schedule t -> (3,); None: still air.

    Point forces (logged): ``thrust``, ``wing``, ``tail``, ``legs`` (the legs' drag summed
    over their segments) (world, N).
    """

    point_names = ("thrust", "wing", "tail", "legs")

    def __init__(
        self,
        robot: RavenModel,
        *,
        throttle: float | ThrottleSchedule = 0.0,
        aero: bool = True,
        wind: np.ndarray | WindSchedule | None = None,
    ) -> None:
        super().__init__(robot.nv)
        self.robot = robot
        self.throttle: ThrottleSchedule = (
            throttle if callable(throttle) else constant_throttle(throttle)
        )
        if not isinstance(aero, bool | np.bool_):
            raise ModelError(f"aero must be True or False, got {aero!r}")
        self.aero = bool(aero)
        self.wind = wind
        self._frames = _RavenFrames.of(robot)

    def _wind(self, t: float) -> np.ndarray | None:
        if self.wind is None:
            return None
        wind = self.wind(t) if callable(self.wind) else self.wind
        try:
            wind = np.asarray(wind, dtype=float)
        except (TypeError, ValueError):
            raise StateError("wind", f"is not a numeric 3-vector: {wind!r}") from None
        if wind.shape != (3,) or not np.isfinite(wind).all():
            raise StateError("wind", f"must be a finite (3,) vector, got {wind!r}")
        return wind

    def parts(self, data: pin.Data, q: np.ndarray, t: float) -> RavenForceParts:
        """The forces at (q, v, t) part by part (:class:`RavenForceParts`)."""
        return _force_parts(
            self.robot,
            data,
            q,
            float(self.throttle(t)),
            self.aero,
            self._wind(t),
            self._frames,
        )

    def compute(self, data: pin.Data, q: np.ndarray, t: float) -> ExternalForces:
        """Springs + thrust + aerodynamics at (q, v, t) as one generalized force."""
        p = self.parts(data, q, t)
        return ExternalForces(
            p.total,
            p.spring,
            np.array((p.thrust_world, p.wing_world, p.tail_world, p.legs_world)),
        )

    def spring_torques(self, q: np.ndarray) -> np.ndarray:
        """Ankle and toe spring torques (nv,), N m."""
        return spring_torques(self.robot, q)

    def stored_energy_series(self, configurations: np.ndarray) -> np.ndarray:
        """Spring energy (J) of every row of ``configurations``."""
        return spring_energy_series(self.robot, configurations)

    def power_series(self, t: np.ndarray) -> np.ndarray:
        """Propeller electrical power (W) at the times ``t``."""
        out = np.zeros(np.asarray(t).shape[0])
        for k, tk in enumerate(np.asarray(t, dtype=float)):
            thrust = thrust_magnitude(self.robot, float(self.throttle(float(tk))))
            out[k] = propeller_power(self.robot, thrust) if thrust > 0 else 0.0
        return out

    def __repr__(self) -> str:
        return f"RavenForces(kind={self.robot.kind!r}, aero={self.aero})"


def propeller_power(robot: RavenModel, thrust: float) -> float:
    """Electrical power (W) drawn by the propeller at static thrust ``thrust`` (N).

    Momentum theory: P_ideal = T^1.5 / sqrt(2 rho A); divided by the figure of merit and the
    motor + ESC efficiency (both assumptions).
    """
    a = robot.params.aero
    disc = math.pi * (a.propeller_diameter / 2) ** 2
    ideal = thrust**1.5 / math.sqrt(2.0 * a.air_density * disc)
    return ideal / (a.propeller_figure_of_merit * a.propulsion_motor_efficiency)
