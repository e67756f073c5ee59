"""Foot contacts: elements, phases, constraint rows, normal/tangential split, friction pyramid.

Each foot has three unilateral *contact elements*:

* ``JOINT_POINT``: the toe joint point touching the ground;
* ``TIP``: the toe tip touching the ground;
* ``STOP``: the toe deflection at its stop (``q_toe = toe_stop``), the stop pushing it back.

A foot's *phase* is the set of its active elements; the paper's three are FLAT = {joint point,
tip}, PIVOT = {tip, stop} and FLIGHT = {}. Other sets (TIP, HEEL, ...) occur in passive runs
and at touchdown and are named too (:class:`Phase`).

Each active set gives its constraint rows: a point gives its x (y in 3D) and z rows, except
that with both points of a rigid toe on the ground the tip gives only its z (and y) row -- its
x row would repeat the joint point's (in 3D the tip drops the horizontal world axis closest
to the heel-toe line: x for a foot pointing forward, y for one turned sideways). The stop
gives one row on the toe coordinate.

One foot's rows are independent. With both feet of the 3D model down they are not: each leg
moves in its own sagittal plane, so the feet's lateral spacing is rigid and a squeeze between
them (and, at symmetric states, a yaw twist) is statically indeterminate. The dynamics
(:func:`raven_wbc.core.dynamics.solve_kkt`) and the HQP both take the *minimum-norm* forces, which
are unique, symmetric for a symmetric robot, and linear in the torques.

Forces follow the ground-reaction convention: the generalized force on the robot is
``J^T f``, a point's z row carries its normal force (>= 0) and the stop row carries the
stop's reaction (>= 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from raven_wbc.core.feet import Element, Foot, JointStop
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import StateError, UnknownNameError

WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class Phase(str, Enum):
    """Named contact phases of one foot (its set of active elements)."""

    FLAT = "FLAT"
    FLAT_STOP = "FLAT_STOP"
    PIVOT = "PIVOT"
    TIP = "TIP"
    HEEL = "HEEL"
    HEEL_STOP = "HEEL_STOP"
    FLIGHT = "FLIGHT"
    FLIGHT_STOP = "FLIGHT_STOP"

    @property
    def elements(self) -> frozenset[Element]:
        """The active elements of this phase."""
        return _PHASE_ELEMENTS[self]

    @classmethod
    def from_name(cls, name: str | Phase) -> Phase:
        """Parse a phase name (case-insensitive).

        Raises:
            UnknownNameError: not a phase; the message lists the valid ones.
        """
        if isinstance(name, Phase):
            return name
        try:
            return cls(str(name).upper())
        except ValueError:
            raise UnknownNameError("phase", str(name), [p.value for p in cls]) from None

    @classmethod
    def of(cls, elements: frozenset[Element]) -> Phase:
        """The phase whose active set is ``elements``."""
        return _ELEMENTS_PHASE[frozenset(elements)]


J_, T_, S_ = Element.JOINT_POINT, Element.TIP, Element.STOP
_PHASE_ELEMENTS = {
    Phase.FLAT: frozenset({J_, T_}),
    Phase.FLAT_STOP: frozenset({J_, T_, S_}),
    Phase.PIVOT: frozenset({T_, S_}),
    Phase.TIP: frozenset({T_}),
    Phase.HEEL: frozenset({J_}),
    Phase.HEEL_STOP: frozenset({J_, S_}),
    Phase.FLIGHT: frozenset(),
    Phase.FLIGHT_STOP: frozenset({S_}),
}
_ELEMENTS_PHASE = {v: k for k, v in _PHASE_ELEMENTS.items()}


@dataclass(frozen=True)
class FootContact:
    """Contact state of one foot.

    Attributes:
        active: the active elements.
        anchors: world position (3,) where each active point element touched down; the
            tangential rows hold the point there (drift correction).
        ground_height: height of the ground under this foot (m).
        friction_direction: None while the foot sticks; while it slides, the unit world
            direction (3,) of the friction force (opposite the sliding velocity). A sliding
            foot has no tangential rows: each normal force f_n comes with mu f_n along it.
    """

    active: frozenset[Element] = frozenset()
    anchors: dict[Element, np.ndarray] = field(default_factory=dict)
    ground_height: float = 0.0
    friction_direction: np.ndarray | None = None

    @property
    def sliding(self) -> bool:
        """True while the foot slides."""
        return self.friction_direction is not None

    @property
    def phase(self) -> Phase:
        """The named phase of this foot."""
        return Phase.of(self.active)

    def with_active(
        self, active: frozenset[Element], anchors: dict[Element, np.ndarray]
    ) -> FootContact:
        """A copy with another active set; anchors kept for elements still active."""
        kept = {e: p for e, p in self.anchors.items() if e in active}
        kept.update({e: p for e, p in anchors.items() if e in active})
        direction = self.friction_direction if active & {Element.JOINT_POINT, Element.TIP} else None
        return FootContact(frozenset(active), kept, self.ground_height, direction)

    def sticking(self, anchors: dict[Element, np.ndarray]) -> FootContact:
        """A copy that sticks, its points anchored at ``anchors``."""
        return FootContact(self.active, {**self.anchors, **anchors}, self.ground_height, None)

    def sliding_along(self, friction_direction: np.ndarray) -> FootContact:
        """A copy that slides, friction force along the unit vector ``friction_direction``."""
        return FootContact(
            self.active,
            self.anchors,
            self.ground_height,
            np.asarray(friction_direction, dtype=float),
        )


class ContactState(NamedTuple):
    """Contact state of all feet (one entry per :attr:`RobotModel.feet`) and the joint stops.

    Attributes:
        feet: each foot's contact.
        limits: indices into :attr:`RobotModel.joint_stops` of the joint limits the joints
            rest against (each a unilateral constraint row, like a foot's stop). The
            simulator engages them; controllers plan without them (they bound the joint
            accelerations themselves).
    """

    feet: tuple[FootContact, ...]
    limits: frozenset[int] = frozenset()

    def with_feet(self, feet: tuple[FootContact, ...] | list[FootContact]) -> ContactState:
        """A copy with other foot contacts (the joint stops kept)."""
        return ContactState(tuple(feet), self.limits)

    def for_controller(self, n_feet: int) -> ContactState:
        """The feet's contact alone (what a controller plans with): no joint stops, no body."""
        if not self.limits and len(self.feet) == n_feet:
            return self
        return ContactState(self.feet[:n_feet])

    @property
    def phases(self) -> tuple[Phase, ...]:
        """Phase of each foot."""
        return tuple(f.phase for f in self.feet)

    @property
    def in_contact(self) -> bool:
        """True if any point of any foot touches the ground."""
        return any(f.active & {J_, T_} for f in self.feet)


class RowKind(NamedTuple):
    """What one constraint row is: foot index, element, and axis (``x``, ``y``, ``z``, ``stop``)."""

    foot: int
    element: Element
    axis: str


class ContactConstraints(NamedTuple):
    """The constraint rows of a contact state at one (q, v).

    Attributes:
        jacobian: J (m, nv); the constraint is J qddot + drift = desired.
        drift: Jdot v (m,), m/s^2 (rad/s^2 for the stop row).
        velocity: J v (m,).
        error: position error (m,): point minus anchor/ground, or stop violation.
        kinds: the :class:`RowKind` of each row.
        normal_rows: indices of the rows whose force must be >= 0 (normal and stop rows).
        friction: F (p, m); the friction pyramid is F f <= 0 for the forces f of these rows.
        force_map: G (m, nv); the generalized contact force is G^T f. Equal to the Jacobian
            except on the normal rows of sliding feet, where it adds mu times the friction
            direction's rows.
    """

    jacobian: np.ndarray
    drift: np.ndarray
    velocity: np.ndarray
    error: np.ndarray
    kinds: tuple[RowKind, ...]
    normal_rows: np.ndarray
    friction: np.ndarray
    force_map: np.ndarray

    @property
    def size(self) -> int:
        """Number of rows."""
        return len(self.kinds)

    def desired_acceleration(self, kp: float, kd: float) -> np.ndarray:
        """Right-hand side of J qddot = rhs with Baumgarte stabilization (gains in 1/s^2, 1/s).

        rhs = -Jdot v - kd (J v) - kp e, so that e'' + kd e' + kp e = 0.
        """
        return -self.drift - kd * self.velocity - kp * self.error


def _axes(robot: RobotModel) -> tuple[int, ...]:
    return (0, 2) if robot.kind == "planar" else (0, 1, 2)


AXIS_NAMES = ("x", "y", "z")


def contact_constraints(
    robot: RobotModel,
    data: pin.Data,
    q: np.ndarray,
    v: np.ndarray,
    state: ContactState,
    mu: float | None = None,
    cache: dict | None = None,
) -> ContactConstraints:
    """Constraint rows of ``state`` at (q, v).

    ``mu`` is the friction coefficient of the pyramid and of sliding feet (mu f_n).

    ``data`` must hold the kinematics of (q, v) with zero acceleration: call
    :func:`raven_wbc.core.dynamics.compute_terms` (or ``pin.computeAllTerms`` and
    ``pin.updateFramePlacements``) first. ``cache`` (a dict the caller owns) keeps the
    friction-pyramid and normal-row indices per row layout between calls.
    """
    mu = robot.friction_coefficient if mu is None else mu
    blocks: list[np.ndarray] = []
    gblocks: list[np.ndarray] = []
    drift: list[np.ndarray] = []
    err: list[np.ndarray] = []
    kinds: list[RowKind] = []
    planar = robot.kind == "planar"
    model = robot.model
    for i, (foot, fc) in enumerate(zip(_groups(robot, state), state.feet, strict=True)):
        sliding = fc.friction_direction is not None
        for element, fid in foot.points:
            if element not in fc.active:
                continue
            sel: _Selection
            if sliding:
                sel = _Z  # a sliding foot has no tangential rows
            elif element is T_ and J_ in fc.active:
                # The tip's motion along the heel-toe line repeats the joint point's: drop the
                # world axis closest to that line (x for a foot pointing forward).
                sel = _Z if planar else _line_selection(data, foot)
            else:
                sel = _XZ if planar else _XYZ
            jac = pin.getFrameJacobian(model, data, fid, WORLD)[:3]
            acc = pin.getFrameClassicalAcceleration(model, data, fid, WORLD).linear
            pos = data.oMf[fid].translation
            target = fc.anchors.get(element, pos).copy()
            target[2] = fc.ground_height
            rows_of, axes_of = sel
            blocks.append(jac[rows_of])
            if sliding:
                gblocks.append((jac[2] + mu * (fc.friction_direction @ jac))[None, :])
            else:
                gblocks.append(blocks[-1])
            drift.append(acc[rows_of])
            err.append((pos - target)[rows_of])
            kinds.extend(RowKind(i, element, ax) for ax in axes_of)
        if S_ in fc.active and foot.stop is not None:
            _append_stop(robot, foot.stop, q, blocks, gblocks, drift, err)
            kinds.append(RowKind(i, S_, "stop"))
    for i in sorted(state.limits):
        _append_stop(robot, robot.joint_stops[i], q, blocks, gblocks, drift, err)
        kinds.append(RowKind(i, Element.LIMIT, "limit"))
    m = len(kinds)
    if m == 0:
        empty = np.zeros((0, robot.nv))
        return ContactConstraints(
            empty,
            np.zeros(0),
            np.zeros(0),
            np.zeros(0),
            (),
            np.zeros(0, dtype=int),
            np.zeros((0, 0)),
            empty,
        )
    jacobian = np.concatenate(blocks)
    # Without a sliding foot G = J: the same array, so that callers can test ``is``.
    force_map = (
        jacobian
        if all(g is b for g, b in zip(gblocks, blocks, strict=True))
        else np.concatenate(gblocks)
    )
    drift_v = np.concatenate(drift)
    err_v = np.concatenate(err)
    key = (tuple(kinds), mu)
    cached = cache.get(key) if cache is not None else None
    if cached is None:
        normal = np.array(
            [k for k, r in enumerate(kinds) if r.axis in ("z", "stop", "limit")], dtype=int
        )
        pyramid = friction_pyramid(kinds, mu, len(state.feet))
        cached = (key[0], normal, pyramid)
        if cache is not None:
            cache[key] = cached
    return ContactConstraints(
        jacobian, drift_v, jacobian @ v, err_v, cached[0], cached[1], cached[2], force_map
    )


def _groups(robot: RobotModel, state: ContactState) -> tuple[Foot, ...]:
    """The contact groups ``state`` describes: the feet, or the feet and the body contacts."""
    n = len(state.feet)
    if n == len(robot.feet):
        return tuple(robot.feet)
    if n == len(robot.contact_groups):
        return robot.contact_groups
    raise UnknownNameError(
        "contact state size",
        str(n),
        [str(len(robot.feet)), str(len(robot.contact_groups))],
    )


GROUND_TOLERANCE = 1e-4
"""How far (m) a point may be from the ground and still count as on it at the start."""


def with_body_contacts(robot: RobotModel, state: ContactState, q: np.ndarray) -> ContactState:
    """``state`` (feet only) extended with the body contacts, checked against ``q``.

    A body point within :data:`GROUND_TOLERANCE` of the ground at ``q`` starts resting on it
    (the tail of a robot standing on its tail); the body's ground is the lowest of the
    feet's grounds.

    Raises:
        StateError: a point of the robot is under the ground, or a foot said to touch the
            ground is above it: a start no real robot can be in.
    """
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    for foot, fc in zip(robot.feet, state.feet[: len(robot.feet)], strict=True):
        for element, fid in foot.points:
            z = float(data.oMf[fid].translation[2]) - fc.ground_height
            if z < -GROUND_TOLERANCE:
                raise StateError(
                    "q0",
                    f"foot {foot.name!r} {element.value} is {-z:.4g} m under its ground: "
                    "an impossible start (put the feet on the ground, e.g. [initial] height "
                    ">= 0)",
                )
            if element in fc.active and z > GROUND_TOLERANCE:
                raise StateError(
                    "q0",
                    f"foot {foot.name!r} {element.value} is in contact ({fc.phase.value}) but "
                    f"{z:.4g} m above its ground: use phase FLIGHT or height 0",
                )
    if len(state.feet) == len(robot.contact_groups):
        return state
    ground = min((f.ground_height for f in state.feet), default=0.0)
    body = []
    for group in robot.body_contacts:
        fid = group.points[0][1]
        position = data.oMf[fid].translation.copy()
        z = float(position[2]) - ground
        if z < -GROUND_TOLERANCE:
            raise StateError(
                "q0",
                f"body point {group.name!r} is {-z:.4g} m under the ground: an impossible "
                "start (lower the pitch, raise the robot, or let the body rest on the ground)",
            )
        if z <= GROUND_TOLERANCE:
            position[2] = ground
            body.append(FootContact(frozenset({T_}), {T_: position}, ground))
        else:
            body.append(FootContact(ground_height=ground))
    return ContactState((*state.feet, *body), state.limits)


def feet_in_contact(robot: RobotModel, state: ContactState) -> bool:
    """True if a foot (not the body) touches the ground."""
    return any(f.active & {J_, T_} for f in state.feet[: len(robot.feet)])


def _append_stop(
    robot: RobotModel,
    stop: JointStop,
    q: np.ndarray,
    blocks: list[np.ndarray],
    gblocks: list[np.ndarray],
    drift: list[np.ndarray],
    err: list[np.ndarray],
) -> None:
    """One row holding a joint at its stop; its force (>= 0) pushes the joint back inside."""
    row = np.zeros((1, robot.nv))
    row[0, stop.v] = -float(stop.side)
    blocks.append(row)
    gblocks.append(row)
    drift.append(np.zeros(1))
    err.append(np.array([-stop.excess(q[stop.q])]))


def _line_selection(data: pin.Data, foot: Foot) -> _Selection:
    """Rows of a two-point foot's second point: z and the horizontal world axis across the line."""
    line = data.oMf[foot.frame(T_)].translation - data.oMf[foot.frame(J_)].translation
    return _YZ if abs(line[0]) >= abs(line[1]) else _XZ


# Row selections as slices (cheaper than fancy indexing) and the axes they keep.
_Selection = tuple[slice, tuple[str, ...]]
_Z: _Selection = (slice(2, 3), ("z",))
_XZ: _Selection = (slice(0, 3, 2), ("x", "z"))
_YZ: _Selection = (slice(1, 3), ("y", "z"))
_XYZ: _Selection = (slice(0, 3), ("x", "y", "z"))


PYRAMID_FACES = 8
"""Faces of the friction pyramid of a foot with two tangential axes (3D)."""


def friction_pyramid(
    kinds: tuple[RowKind, ...] | list[RowKind], mu: float, n_feet: int
) -> np.ndarray:
    """Rows F with F f <= 0 approximating |sum f_t| <= mu sum f_n for every foot.

    With one tangential axis (planar) the two rows are exact. With two (3D) the pyramid has
    :data:`PYRAMID_FACES` faces *inscribed* in the Coulomb cone that the simulator applies
    (radius mu cos(pi / N)), so that every pyramid-feasible force sticks; a foot's two
    tangential axes give N rows, one axis 2 rows.
    """
    normals: dict[int, list[int]] = {}
    tangents: dict[tuple[int, str], list[int]] = {}
    for k, kind in enumerate(kinds):
        if kind.axis == "z":
            normals.setdefault(kind.foot, []).append(k)
        elif kind.axis in ("x", "y"):
            tangents.setdefault((kind.foot, kind.axis), []).append(k)
    out: list[np.ndarray] = []
    for foot in sorted(normals):
        axes = [a for a in ("x", "y") if (foot, a) in tangents]
        if not axes:
            continue
        normal = np.zeros(len(kinds))
        normal[normals[foot]] = 1.0
        cols = {a: tangents[(foot, a)] for a in axes}
        if len(axes) == 1:
            for sign in (1.0, -1.0):
                row = -mu * normal
                row[cols[axes[0]]] += sign
                out.append(row)
            continue
        radius = mu * math.cos(math.pi / PYRAMID_FACES)
        for face in range(PYRAMID_FACES):
            angle = 2.0 * math.pi * face / PYRAMID_FACES
            row = -radius * normal
            row[cols["x"]] += math.cos(angle)
            row[cols["y"]] += math.sin(angle)
            out.append(row)
    return np.array(out).reshape(len(out), len(kinds))


def max_friction_rows(robot: RobotModel) -> int:
    """Largest number of friction rows any contact state gives (fixed-size QPs)."""
    return (PYRAMID_FACES if robot.kind == "3d" else 2) * len(robot.feet)


def foot_tangential_force(
    constraints: ContactConstraints, forces: np.ndarray, foot: int
) -> tuple[float, np.ndarray]:
    """Total normal force (N) and tangential force vector (3,) of one sticking foot's rows."""
    fn = 0.0
    ft = np.zeros(3)
    for f, k in zip(forces, constraints.kinds, strict=True):
        if k.foot != foot:
            continue
        if k.axis == "z":
            fn += float(f)
        elif k.axis in ("x", "y"):
            ft[AXIS_NAMES.index(k.axis)] += float(f)
    return fn, ft


def foot_force_summary(
    constraints: ContactConstraints,
    forces: np.ndarray,
    foot: int,
    state: ContactState | None = None,
    mu: float = 0.0,
) -> tuple[float, float]:
    """Total (normal, tangential magnitude) force of one foot (N) from the row forces.

    For a sliding foot (``state`` given) the tangential force is mu f_n.
    """
    fn, ft = foot_tangential_force(constraints, forces, foot)
    if state is not None and state.feet[foot].sliding:
        return fn, mu * fn
    return fn, float(np.linalg.norm(ft))


def initial_contact(
    robot: RobotModel,
    q: np.ndarray,
    phase: str | Phase = Phase.FLAT,
    ground_height: float | tuple[float, ...] = 0.0,
) -> ContactState:
    """Contact state with every foot in ``phase``, anchored where the points are at ``q``."""
    q = robot.check_configuration(q, limits=False)
    phase = Phase.from_name(phase)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    heights = (
        ground_height if isinstance(ground_height, tuple) else (ground_height,) * len(robot.feet)
    )
    feet = []
    for foot, h in zip(robot.feet, heights, strict=True):
        missing = phase.elements - foot.elements
        if missing:
            raise UnknownNameError(
                f"phase of foot {foot.name!r} (it has no {sorted(e.value for e in missing)})",
                phase.value,
                [p.value for p in Phase if p.elements <= foot.elements],
            )
        anchors = {e: data.oMf[fid].translation.copy() for e, fid in foot.points}
        feet.append(
            FootContact(
                phase.elements, {e: p for e, p in anchors.items() if e in phase.elements}, h
            )
        )
    return ContactState(tuple(feet))


def max_constraint_rows(robot: RobotModel) -> int:
    """Largest number of rows any contact state gives (for fixed-size QPs).

    A foot's first point gives one row per axis (2 planar, 3 in 3D), a second point one row
    fewer (its x repeats the first's), the stop one row.
    """
    per_point = len(_axes(robot))
    rows = 0
    for foot in robot.feet:
        n = len(foot.points)
        rows += per_point * n - max(n - 1, 0) + (1 if foot.stop is not None else 0)
    return rows
