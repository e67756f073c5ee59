"""Foot contacts: elements, phases, constraint rows, normal/tangential split, friction pyramid.

Each foot has unilateral *contact elements* (:mod:`raven_wbc.core.feet`):

* ``JOINT_POINT``: the toe joint point touching the ground;
* ``TIP``: the toe tip touching the ground;
* ``STOP``: the toe deflection at its stop (``q_toe = toe_stop``), the stop pushing it back;
* on a foot of three or more points (a flat sole's corners), one :class:`SolePoint` per point.

A foot's *phase* is the set of its active elements; the paper's three are FLAT = {joint point,
tip}, PIVOT = {tip, stop} and FLIGHT = {}. Other sets (TIP, HEEL, ...) occur in passive runs
and at touchdown and are named too (:class:`Phase`). A many-point foot's phase is FLAT (all
its points), FLIGHT (none) or ``POINTS_<i>_<j>...`` (the active points' indices), with
``_STOP`` appended while its stop is engaged (:func:`phase_name`).

Each active set gives its constraint rows: a point gives its x (y in 3D) and z rows, except
that with both points of a rigid toe on the ground the tip gives only its z (and y) row -- its
x row would repeat the joint point's (in 3D the tip drops the horizontal world axis closest
to the heel-toe line: x for a foot pointing forward, y for one turned sideways). The stop
gives one row on the toe coordinate.

A many-point foot is rigid: its active points give at most six independent rows, never
3 N dependent ones. One active point gives x, y, z; collinear active points (an edge of the
sole) give the rows of a line foot on the segment's two end points (5 rows); three or more
non-collinear ones give the rows of a *support triangle* of them (:attr:`FootContact.support`):
its first point x, y, z, the second z and the horizontal axis across the first two, the third
z -- six rows that hold the sole. The other active points carry no row: their force is zero
in this split, one of the many splits of the sole's load among its points (statically
indeterminate). Unilaterality is the sole's, not each row's: a *support row* per edge of the
convex hull of the active points (:attr:`ContactConstraints.support`, ``support @ f >= 0``)
keeps the centre of pressure inside that polygon; the simulator moves the triangle to one
containing the centre of pressure when a triangle point would pull
(:func:`support_switches`) and releases the point farthest inside an edge the load would
tip over (:func:`support_reactions`). So every logged point force is a push, and the foot's
total force and centre of pressure are the exact ones.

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

import itertools
import math
from dataclasses import dataclass, field
from enum import Enum
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from raven_wbc.core.feet import ContactElement, Element, Foot, JointStop, SolePoint
from raven_wbc.core.model import RobotModel
from raven_wbc.core.terrain import Terrain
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
POINTS_PREFIX = "POINTS_"
"""Prefix of a many-point foot's partial phases: ``POINTS_0_2`` = points 0 and 2 down."""


def phase_name(active: frozenset[ContactElement]) -> str:
    """The name of a foot's active set: a :class:`Phase`'s, or a many-point foot's.

    A many-point foot's set reads ``FLAT`` (all its points), ``FLIGHT`` (none: a
    :class:`Phase` name) or ``POINTS_<i>_<j>...`` (the active points' indices in order),
    each with ``_STOP`` appended while the foot's stop is engaged.
    """
    points = sorted(e for e in active if isinstance(e, SolePoint))
    if not points:
        return Phase.of(frozenset(e for e in active if isinstance(e, Element))).value
    suffix = "_STOP" if S_ in active else ""
    if len(points) == points[0].count:
        return "FLAT" + suffix
    return POINTS_PREFIX + "_".join(str(p.index) for p in points) + suffix


def phase_elements(foot: Foot, phase: str | Phase) -> frozenset[ContactElement]:
    """The active set of ``foot`` that a phase name says (the inverse of :func:`phase_name`).

    Raises:
        UnknownNameError: not a phase of this foot; the message lists the valid ones.
    """
    if not foot.many_points:
        ph = Phase.from_name(phase)
        missing = ph.elements - foot.elements
        if missing:
            raise UnknownNameError(
                f"phase of foot {foot.name!r} (it has no {sorted(e.value for e in missing)})",
                ph.value,
                [p.value for p in Phase if p.elements <= foot.elements],
            )
        return frozenset(ph.elements)
    n = len(foot.points)
    name = str(phase.value if isinstance(phase, Phase) else phase).upper()
    stop = name.endswith("_STOP")
    base = name[: -len("_STOP")] if stop else name
    valid = ["FLAT", "FLIGHT", f"{POINTS_PREFIX}<i>_<j>... (point indices 0 .. {n - 1})"]
    if foot.stop is not None:
        valid += ["FLAT_STOP", "FLIGHT_STOP", f"{POINTS_PREFIX}<i>..._STOP"]
    indices: list[int] | None = None
    if base == "FLAT":
        indices = list(range(n))
    elif base == "FLIGHT":
        indices = []
    elif base.startswith(POINTS_PREFIX):
        parts = base[len(POINTS_PREFIX) :].split("_")
        if all(p.isdigit() for p in parts):
            indices = sorted({int(p) for p in parts})
            if not indices or indices[-1] >= n:
                indices = None
    if indices is None or (stop and foot.stop is None):
        raise UnknownNameError(f"phase of foot {foot.name!r} ({n} points)", str(name), valid)
    elements: set[ContactElement] = {SolePoint(k, n) for k in indices}
    return frozenset(elements | ({S_} if stop else set()))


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
        support: a many-point foot's support triangle (three of its active points, the
            carriers of its rows); empty, or not a valid triangle of the active points,
            for the default one (the largest). Kept while its points stay active.
    """

    active: frozenset[ContactElement] = frozenset()
    anchors: dict[ContactElement, np.ndarray] = field(default_factory=dict)
    ground_height: float = 0.0
    friction_direction: np.ndarray | None = None
    support: tuple[SolePoint, ...] = ()

    @property
    def sliding(self) -> bool:
        """True while the foot slides."""
        return self.friction_direction is not None

    @property
    def touching(self) -> bool:
        """True if a point of this foot touches the ground (its stop alone does not)."""
        return any(e is not S_ for e in self.active)

    @property
    def phase(self) -> Phase:
        """The named phase of this foot.

        Raises:
            StateError: a many-point foot on some of its points (``POINTS_...``), which is no
                :class:`Phase`: use :attr:`phase_name`.
        """
        try:
            return Phase(self.phase_name)
        except ValueError:
            raise StateError(
                "phase", f"{self.phase_name} is not a named Phase: use FootContact.phase_name"
            ) from None

    @property
    def phase_name(self) -> str:
        """The name of this foot's phase (:func:`phase_name`): ``FLAT``, ``POINTS_0_2``..."""
        return phase_name(self.active)

    def with_active(
        self, active: frozenset[ContactElement], anchors: dict[ContactElement, np.ndarray]
    ) -> FootContact:
        """A copy with another active set; anchors kept for elements still active."""
        kept = {e: p for e, p in self.anchors.items() if e in active}
        kept.update({e: p for e, p in anchors.items() if e in active})
        direction = self.friction_direction if any(e is not S_ for e in active) else None
        support = self.support if all(p in active for p in self.support) else ()
        return FootContact(frozenset(active), kept, self.ground_height, direction, support)

    def sticking(self, anchors: dict[ContactElement, np.ndarray]) -> FootContact:
        """A copy that sticks, its points anchored at ``anchors``."""
        return FootContact(
            self.active, {**self.anchors, **anchors}, self.ground_height, None, self.support
        )

    def sliding_along(self, friction_direction: np.ndarray) -> FootContact:
        """A copy that slides, friction force along the unit vector ``friction_direction``."""
        return FootContact(
            self.active,
            self.anchors,
            self.ground_height,
            np.asarray(friction_direction, dtype=float),
            self.support,
        )

    def supported_by(self, support: tuple[SolePoint, ...]) -> FootContact:
        """A copy whose rows are carried by the support triangle ``support``."""
        return FootContact(
            self.active, self.anchors, self.ground_height, self.friction_direction, support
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
        """Phase of each foot (see :attr:`phase_names` for many-point feet)."""
        return tuple(f.phase for f in self.feet)

    @property
    def phase_names(self) -> tuple[str, ...]:
        """Phase name of each foot (:func:`phase_name`)."""
        return tuple(f.phase_name for f in self.feet)

    @property
    def in_contact(self) -> bool:
        """True if any point of any foot touches the ground."""
        return any(f.touching for f in self.feet)


class RowKind(NamedTuple):
    """What one constraint row is: foot index, element, and axis (``x``, ``y``, ``z``, ``stop``)."""

    foot: int
    element: ContactElement
    axis: str


class SupportKind(NamedTuple):
    """What one support row is: a many-point foot's hull edge.

    Attributes:
        foot: the foot's index.
        edge: the indices of the edge's two points (counter-clockwise in the sole's plane).
        farthest: the active point farthest inside the edge: the first to lift when the load
            would tip the sole over the edge.
        active: the indices of the foot's active points (the polygon's).
    """

    foot: int
    edge: tuple[int, int]
    farthest: SolePoint
    active: tuple[int, ...]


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
        support: S (k, m), the support rows of the many-point feet on three or more
            non-collinear points: ``S f >= f_min`` says that the sole's load can be split
            among its active points with each pushing at least ``f_min`` (N); row e is the
            load's normal force weighted by its depth inside hull edge e, divided by the
            active points' summed depth inside that edge. Their triangle's z rows are not
            in ``normal_rows``. None (no rows) from code written before many-point feet.
        support_kinds: the :class:`SupportKind` of each support row.
    """

    jacobian: np.ndarray
    drift: np.ndarray
    velocity: np.ndarray
    error: np.ndarray
    kinds: tuple[RowKind, ...]
    normal_rows: np.ndarray
    friction: np.ndarray
    force_map: np.ndarray
    support: np.ndarray | None = None
    support_kinds: tuple[SupportKind, ...] = ()

    @property
    def size(self) -> int:
        """Number of rows."""
        return len(self.kinds)

    @property
    def layout(self) -> tuple:
        """A key of the rows' layout: the row kinds, and the support polygons if any."""
        return (self.kinds, self.support_kinds) if self.support_kinds else self.kinds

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
    friction-pyramid and normal-row indices per row layout between calls, and the support
    polygons of many-point feet per active set.
    """
    mu = robot.friction_coefficient if mu is None else mu
    blocks: list[np.ndarray] = []
    gblocks: list[np.ndarray] = []
    drift: list[np.ndarray] = []
    err: list[np.ndarray] = []
    # The row layout, one (group index, element, axes) per block: the key of the cached row
    # kinds, normal rows, pyramid and support rows (RowKinds are made only for a new layout).
    layout: list[tuple[int, ContactElement, tuple[str, ...]]] = []
    sliding_rows = False  # some G rows differ from J's (else G is J)
    planar = robot.kind == "planar"
    model = robot.model
    placements = data.oMf
    polygons: list[tuple[int, SolePolygon, tuple[int, ...]]] = []
    for i, (foot, fc) in enumerate(zip(_groups(robot, state), state.feet, strict=True)):
        sliding = fc.friction_direction is not None
        rows: tuple[tuple[ContactElement, int], ...] = foot.points
        carriers: tuple[int, ...] = ()
        if foot.many_points:
            rows, carriers, polygon = _sole_rows(foot, fc, cache, i)
            if polygon is not None:
                polygons.append((i, polygon, carriers))
        for rank, (element, fid) in enumerate(rows):
            if element not in fc.active:
                continue
            sel: _Selection
            if sliding:
                sel = _Z  # a sliding foot has no tangential rows
            elif carriers:
                # A sole: its first carrier x, y, z; the second z and the axis across the line
                # from the first; the third z (the sole's six rows).
                if rank == 0:
                    sel = _XYZ
                elif rank == 1:
                    sel = _across(placements, rows[0][1], fid)
                else:
                    sel = _Z
            elif element is T_ and J_ in fc.active:
                # The tip's motion along the heel-toe line repeats the joint point's: drop the
                # world axis closest to that line (x for a foot pointing forward).
                sel = _Z if planar else _line_selection(placements, foot)
            else:
                sel = _XZ if planar else _XYZ
            # Every selection picks among the linear rows 0..2 of the 6-row Jacobian.
            jac = pin.getFrameJacobian(model, data, fid, WORLD)
            acc = pin.getFrameClassicalAcceleration(model, data, fid, WORLD).linear
            pos = placements[fid].translation
            target = fc.anchors.get(element, pos).copy()
            target[2] = fc.ground_height
            rows_of, axes_of = sel
            blocks.append(jac[rows_of])
            if sliding:
                linear = jac[:3]
                gblocks.append((linear[2] + mu * (fc.friction_direction @ linear))[None, :])
                sliding_rows = True
            else:
                gblocks.append(blocks[-1])
            drift.append(acc[rows_of])
            err.append((pos - target)[rows_of])
            layout.append((i, element, axes_of))
        if S_ in fc.active and foot.stop is not None:
            _append_stop(robot, foot.stop, q, blocks, gblocks, drift, err)
            layout.append((i, S_, _STOP_AXES))
    for i in sorted(state.limits):
        _append_stop(robot, robot.joint_stops[i], q, blocks, gblocks, drift, err)
        layout.append((i, Element.LIMIT, _LIMIT_AXES))
    if not layout:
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
            np.zeros((0, 0)),
        )
    jacobian = np.concatenate(blocks)
    # Without a sliding foot G = J: the same array, so that callers can test ``is``.
    force_map = np.concatenate(gblocks) if sliding_rows else jacobian
    drift_v = np.concatenate(drift)
    err_v = np.concatenate(err)
    key = (_LAYOUT_KEY, tuple(layout), mu, tuple((i, poly.active) for i, poly, _ in polygons))
    cached = cache.get(key) if cache is not None else None
    if cached is None:
        cached = _layout_rows(layout, mu, len(state.feet), polygons)
        if cache is not None:
            cache[key] = cached
    return ContactConstraints(
        jacobian,
        drift_v,
        jacobian @ v,
        err_v,
        cached[0],
        cached[1],
        cached[2],
        force_map,
        cached[3],
        cached[4],
    )


_LAYOUT_KEY = "rows"
"""First item of the cache keys of :func:`contact_constraints`' row layouts."""
_STOP_AXES = ("stop",)
_LIMIT_AXES = ("limit",)


def _layout_rows(
    layout: list[tuple[int, ContactElement, tuple[str, ...]]],
    mu: float,
    n_groups: int,
    polygons: list[tuple[int, SolePolygon, tuple[int, ...]]],
) -> tuple[tuple[RowKind, ...], np.ndarray, np.ndarray, np.ndarray, tuple[SupportKind, ...]]:
    """What depends only on a row layout, computed once per layout.

    Returns (row kinds, normal rows, friction pyramid, support rows, support kinds).

    Args:
        layout: one (group index, element, axes) per block of rows, in row order.
        mu: the friction coefficient of the pyramid.
        n_groups: the number of contact groups of the state.
        polygons: the support polygons of the soles on three or more points.
    """
    kinds = tuple(RowKind(i, element, ax) for i, element, axes in layout for ax in axes)
    soles = {i for i, _, _ in polygons}
    normal = np.array(
        [
            k
            for k, r in enumerate(kinds)
            if r.axis in ("z", "stop", "limit") and not (r.foot in soles and r.axis == "z")
        ],
        dtype=int,
    )
    pyramid = friction_pyramid(kinds, mu, n_groups)
    support, support_kinds = _support_rows(kinds, polygons)
    return kinds, normal, pyramid, support, support_kinds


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


def with_body_contacts(
    robot: RobotModel, state: ContactState, q: np.ndarray, terrain: Terrain | None = None
) -> ContactState:
    """``state`` (feet only) extended with the body contacts, checked against ``q``.

    A body point within :data:`GROUND_TOLERANCE` of the ground at ``q`` starts resting on it
    (the tail of a robot standing on its tail). On flat ground (``terrain`` None or without
    pieces) each foot's ground is its ``ground_height`` and the body's the lowest of them; on
    terrain with pieces every point's ground is the surface under it, and a touching foot's
    ``ground_height`` must be that surface.

    Raises:
        StateError: a point of the robot is under the ground, a foot said to touch the
            ground is above it, or a touching foot's ground is not the terrain under it: a
            start no real robot can be in.
    """
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    pieces = terrain is not None and not terrain.flat
    for foot, fc in zip(robot.feet, state.feet[: len(robot.feet)], strict=True):
        for element, fid in foot.points:
            position = data.oMf[fid].translation
            ground = fc.ground_height
            if terrain is not None and pieces:
                ground = terrain.height_at(position[0], position[1])
                if element in fc.active and abs(ground - fc.ground_height) > GROUND_TOLERANCE:
                    raise StateError(
                        "q0",
                        f"foot {foot.name!r} {element.value} stands on ground at "
                        f"{fc.ground_height:.4g} m, but the terrain under it is "
                        f"{terrain.surface_name(position[0], position[1])!r} at {ground:.4g} m "
                        "(start the robot beside the terrain's pieces: the start puts its "
                        "feet on the plane z = 0)",
                    )
            z = float(position[2]) - ground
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
                    f"foot {foot.name!r} {element.value} is in contact ({fc.phase_name}) but "
                    f"{z:.4g} m above its ground: use phase FLIGHT or height 0",
                )
    if len(state.feet) == len(robot.contact_groups):
        return state
    lowest = min((f.ground_height for f in state.feet), default=0.0)
    body = []
    for group in robot.body_contacts:
        fid = group.points[0][1]
        position = data.oMf[fid].translation.copy()
        ground = (
            terrain.height_at(position[0], position[1])
            if terrain is not None and pieces
            else lowest
        )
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


RESTING_STOP_ANGLE = 1e-4
"""How close to its stop (rad) a joint counts as resting on it, for :func:`with_resting_stops`."""
RESTING_STOP_SPEED = 0.1
"""How fast (rad/s) a joint may be leaving its stop and still count as resting on it."""


def with_resting_stops(
    robot: RobotModel,
    q: np.ndarray,
    v: np.ndarray,
    state: ContactState,
    angle: float = RESTING_STOP_ANGLE,
    speed: float = RESTING_STOP_SPEED,
) -> ContactState:
    """``state`` with the stop of every touching foot engaged where its joint rests on it.

    A stop rests when its joint is within ``angle`` (rad) of it and leaves it no faster than
    ``speed`` (rad/s). For a controller's plan: the simulator releases a stop in the step
    its reaction crosses zero, so a plan that keeps the reaction near zero leaves the joint
    a few 1e-5 rad off the stop at the next tick, leaving it at 0.02-0.06 rad/s; planned
    without the stop, that tick's command drives the toe back onto it, the next tick's plan
    has the stop again, and so on: a stop engaged and released every tick (measured on the
    planar take-off with 30 % weaker motors than the controller knows: 8 cycles in 16 ms,
    and take-off speeds 5-6 % over the commanded). Planned as engaged, the stop's reaction
    is bounded >= 0 like any contact element's: the plan keeps the toe on its stop (the
    tasks give way) unless the hard set becomes infeasible, in which case the HQP's
    ``release_pulling`` plans it released. A toe that bounces off its stop is not
    resting: with 1e-3 rad and 0.5 rad/s the nominal take-off's toe, which touches its
    stop for 0.1 ms and rebounds, was held on it, and left at 2.56 m/s instead of 2.48.
    """
    feet: list[FootContact] | None = None
    for i, (foot, fc) in enumerate(zip(robot.feet, state.feet[: len(robot.feet)], strict=True)):
        stop = foot.stop
        if stop is None or Element.STOP in fc.active or not fc.touching:
            continue
        if stop.excess(q[stop.q]) >= -angle and stop.side * v[stop.v] >= -speed:
            feet = list(state.feet) if feet is None else feet
            feet[i] = fc.with_active(fc.active | {Element.STOP}, {})
    return state if feet is None else state.with_feet(feet)


def feet_in_contact(robot: RobotModel, state: ContactState) -> bool:
    """True if a foot (not the body) touches the ground."""
    return any(f.touching for f in state.feet[: len(robot.feet)])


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


def _line_selection(placements: pin.StdVec_SE3, foot: Foot) -> _Selection:
    """Rows of a two-point foot's second point: z and the horizontal world axis across the line.

    Args:
        placements: the frames' world placements (``data.oMf``).
        foot: the two-point foot.
    """
    line = placements[foot.frame(T_)].translation - placements[foot.frame(J_)].translation
    return _YZ if abs(line[0]) >= abs(line[1]) else _XZ


def _across(placements: pin.StdVec_SE3, first: int, second: int) -> _Selection:
    """Rows of a sole's second carrier: z and the horizontal world axis across the line.

    Args:
        placements: the frames' world placements (``data.oMf``).
        first: the frame id of the first carrier.
        second: the frame id of the second carrier.
    """
    line = placements[second].translation - placements[first].translation
    return _YZ if abs(line[0]) >= abs(line[1]) else _XZ


# ------------------------------------------------------------------ many-point feet (soles)
COLLINEAR_TOLERANCE = 1e-6
"""Distance (m) from their line below which a sole's active points count as collinear."""


class SolePolygon(NamedTuple):
    """The support polygon of a many-point foot's active points (in the sole's plane).

    Attributes:
        active: the active points' indices, ascending.
        carriers: the default carriers of the rows: the one point, the segment's two end
            points (collinear points), or the largest triangle.
        collinear: the active points lie on one line (or are one point): no polygon.
        edges: the convex hull's edges (k, 2) as point indices, counter-clockwise.
        depth: (k, n_active) each active point's distance (m) inside each edge.
    """

    active: tuple[int, ...]
    carriers: tuple[int, ...]
    collinear: bool
    edges: tuple[tuple[int, int], ...]
    depth: np.ndarray


def sole_polygon(foot: Foot, active: tuple[int, ...]) -> SolePolygon:
    """The support polygon of the points ``active`` (indices) of a many-point foot."""
    coords = np.asarray(foot.sole, dtype=float)[list(active)]
    n = len(active)
    if n == 1:
        return SolePolygon(active, active, True, (), np.zeros((0, 1)))
    centred = coords - coords.mean(axis=0)
    _, _, vt = np.linalg.svd(centred)
    along = centred @ vt[0]
    if n == 2 or float(np.abs(centred @ vt[1]).max()) < COLLINEAR_TOLERANCE:
        ends = tuple(sorted((active[int(np.argmin(along))], active[int(np.argmax(along))])))
        return SolePolygon(active, ends, True, (), np.zeros((0, n)))
    hull = _convex_hull(coords)
    edges = tuple((active[a], active[b]) for a, b in zip(hull, hull[1:] + hull[:1], strict=True))
    depth = np.zeros((len(hull), n))
    for k, (a, b) in enumerate(zip(hull, hull[1:] + hull[:1], strict=True)):
        d = coords[b] - coords[a]
        inward = np.array([-d[1], d[0]]) / math.hypot(d[0], d[1])
        depth[k] = (coords - coords[a]) @ inward
    best = max(itertools.combinations(range(n), 3), key=lambda t: round(_area(coords[list(t)]), 12))
    return SolePolygon(active, tuple(active[j] for j in best), False, edges, depth)


def _area(tri: np.ndarray) -> float:
    """Area (m^2) of a triangle (3, 2)."""
    u, w = tri[1] - tri[0], tri[2] - tri[0]
    return 0.5 * abs(float(u[0] * w[1] - u[1] * w[0]))


def _convex_hull(points: np.ndarray) -> list[int]:
    """Indices of the convex hull's vertices (counter-clockwise, no collinear ones)."""
    order = sorted(range(len(points)), key=lambda k: (points[k][0], points[k][1]))

    def cross(o: int, a: int, b: int) -> float:
        u, w = points[a] - points[o], points[b] - points[o]
        return float(u[0] * w[1] - u[1] * w[0])

    lower: list[int] = []
    upper: list[int] = []
    for k in order:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], k) <= 1e-15:
            lower.pop()
        lower.append(k)
    for k in reversed(order):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], k) <= 1e-15:
            upper.pop()
        upper.append(k)
    return lower[:-1] + upper[:-1]


def _sole_rows(
    foot: Foot, fc: FootContact, cache: dict | None, index: int
) -> tuple[tuple[tuple[ContactElement, int], ...], tuple[int, ...], SolePolygon | None]:
    """A many-point foot's row carriers: (element, frame) in row order, their indices, polygon.

    The polygon is None while the active points are collinear (their rows are a line
    foot's, each z row a unilateral normal force).
    """
    active = tuple(sorted(e.index for e in fc.active if isinstance(e, SolePoint)))
    if not active:
        return (), (), None
    key = ("sole", index, active)
    polygon = cache.get(key) if cache is not None else None
    if polygon is None:
        polygon = sole_polygon(foot, active)
        if cache is not None:
            cache[key] = polygon
    carriers = polygon.carriers
    chosen = tuple(p.index for p in fc.support)
    if (
        not polygon.collinear
        and len(chosen) == 3
        and set(chosen) <= set(active)
        and _area(np.asarray(foot.sole, dtype=float)[list(chosen)]) > COLLINEAR_TOLERANCE**2
    ):
        carriers = chosen
    rows = tuple(foot.points[k] for k in carriers)
    return rows, (carriers if len(carriers) > 1 else ()), (None if polygon.collinear else polygon)


def _support_rows(
    kinds: tuple[RowKind, ...], polygons: list[tuple[int, SolePolygon, tuple[int, ...]]]
) -> tuple[np.ndarray, tuple[SupportKind, ...]]:
    """The support rows S (k, m) of the soles on a polygon, and their kinds.

    Row e of a sole: sum over its carriers' normal forces of their depth inside hull edge e,
    divided by the summed depth of all its active points (so that S f >= f_min says that a
    split with every active point pushing at least f_min exists).
    """
    rows: list[np.ndarray] = []
    out: list[SupportKind] = []
    for i, polygon, _ in polygons:
        columns = {
            k.element.index: r
            for r, k in enumerate(kinds)
            if k.foot == i and k.axis == "z" and isinstance(k.element, SolePoint)
        }
        count = next(
            k.element.count for k in kinds if k.foot == i and isinstance(k.element, SolePoint)
        )
        for e, edge in enumerate(polygon.edges):
            depth = polygon.depth[e]
            row = np.zeros(len(kinds))
            for j, point in enumerate(polygon.active):
                if point in columns:
                    row[columns[point]] = depth[j]
            rows.append(row / float(depth.sum()))
            farthest = SolePoint(polygon.active[int(np.argmax(depth))], count)
            out.append(SupportKind(i, edge, farthest, polygon.active))
    return np.array(rows).reshape(len(rows), len(kinds)), tuple(out)


def support_reactions(
    cons: ContactConstraints, forces: np.ndarray
) -> dict[tuple[int, ContactElement], float]:
    """For each sole on a polygon, its most violated support row's value (N) at ``forces``.

    Keyed by (foot, the point to release if the value is negative: the active point farthest
    inside that edge, which the load would tip the sole away from).
    """
    worst: dict[int, tuple[float, SolePoint]] = {}
    if cons.support is None or not cons.support_kinds:
        return {}
    for value, kind in zip(cons.support @ forces, cons.support_kinds, strict=True):
        if kind.foot not in worst or float(value) < worst[kind.foot][0]:
            worst[kind.foot] = (float(value), kind.farthest)
    return {(foot, point): value for foot, (value, point) in worst.items()}


def support_switches(
    robot: RobotModel,
    cons: ContactConstraints,
    forces: np.ndarray,
    state: ContactState,
    tolerance: float = 1e-9,
) -> dict[int, tuple[SolePoint, ...]]:
    """Soles whose support triangle should move: {foot: the triangle containing the CoP}.

    A sole whose load is inside its polygon but outside its triangle has a pulling triangle
    point; the triangle of its active points that contains the centre of pressure best
    (largest smallest barycentric coordinate) carries the same load with every force >= 0.
    """
    out: dict[int, tuple[SolePoint, ...]] = {}
    groups = _groups(robot, state)
    for foot_index in sorted({k.foot for k in cons.support_kinds}):
        rows = [
            (r, k.element)
            for r, k in enumerate(cons.kinds)
            if k.foot == foot_index and k.axis == "z" and isinstance(k.element, SolePoint)
        ]
        normals = np.array([forces[r] for r, _ in rows])
        total = float(normals.sum())
        if total <= tolerance or normals.min() >= -tolerance - 1e-9 * total:
            continue
        foot = groups[foot_index]
        coords = np.asarray(foot.sole, dtype=float)
        points = [e for _, e in rows if isinstance(e, SolePoint)]
        cop = normals @ coords[[p.index for p in points]] / total
        active = next(k.active for k in cons.support_kinds if k.foot == foot_index)
        current = _barycentric_margin(coords[[p.index for p in points]], cop)
        best, margin = None, current
        for tri in itertools.combinations(active, 3):
            if _area(coords[list(tri)]) <= COLLINEAR_TOLERANCE**2:
                continue
            m = _barycentric_margin(coords[list(tri)], cop)
            if m > margin + 1e-12:
                best, margin = tri, m
        if best is not None and margin >= -1e-9:
            n = len(foot.points)
            out[foot_index] = tuple(SolePoint(k, n) for k in best)
    return out


def _barycentric_margin(tri: np.ndarray, point: np.ndarray) -> float:
    """The smallest barycentric coordinate of ``point`` in the triangle ``tri`` (3, 2)."""
    u, w = tri[1] - tri[0], tri[2] - tri[0]
    det = float(u[0] * w[1] - u[1] * w[0])
    d = point - tri[0]
    b1 = float(d[0] * w[1] - d[1] * w[0]) / det
    b2 = float(u[0] * d[1] - u[1] * d[0]) / det
    return min(1.0 - b1 - b2, b1, b2)


# Row selections as slices (cheaper than fancy indexing) and the axes they keep.
_Selection = tuple[slice, tuple[str, ...]]
_Z: _Selection = (slice(2, 3), ("z",))
_XZ: _Selection = (slice(0, 3, 2), ("x", "z"))
_YZ: _Selection = (slice(1, 3), ("y", "z"))
_XYZ: _Selection = (slice(0, 3), ("x", "y", "z"))


PYRAMID_FACES = 8
"""Faces of the friction pyramid of a foot with two tangential axes (3D); a multiple of 4,
so that vertices lie on both tangential axes."""
assert PYRAMID_FACES % 4 == 0


def friction_pyramid(
    kinds: tuple[RowKind, ...] | list[RowKind], mu: float, n_feet: int
) -> np.ndarray:
    """Rows F with F f <= 0 approximating |sum f_t| <= mu sum f_n for every foot.

    With one tangential axis (planar) the two rows are exact. With two (3D) the pyramid has
    :data:`PYRAMID_FACES` faces *inscribed* in the Coulomb cone that the simulator applies,
    so that every pyramid-feasible force sticks. Its vertices lie on the cone along the
    tangential axes x and y (face normals at angles (2k + 1) pi / N): a sagittal or lateral
    force gets all of mu, and between vertices the radius falls to mu cos(pi / N) (7.6 % less
    at N = 8). With the faces turned the other way (normals on the axes) a sagittal push was
    planned 7.6 % tighter than the planar model's exact cone, which slowed a friction-limited
    3D take-off by 1 % against the planar one. A foot's two tangential axes give N rows, one
    axis 2 rows.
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
            angle = math.pi * (2 * face + 1) / PYRAMID_FACES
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
    phase: str | Phase | tuple[str | Phase, ...] = Phase.FLAT,
    ground_height: float | tuple[float, ...] = 0.0,
) -> ContactState:
    """Contact state with every foot in ``phase``, anchored where the points are at ``q``.

    ``phase`` is a :class:`Phase` name, or one per foot (e.g. ``("FLAT", "FLIGHT")``: a
    single stance); a many-point foot takes ``FLAT``, ``FLIGHT`` or ``POINTS_<i>_<j>...``
    (:func:`phase_elements`).

    Raises:
        UnknownNameError: a phase that some foot does not have (the message lists its own).
        StateError: a tuple of phases that does not have one per foot.
    """
    q = robot.check_configuration(q, limits=False)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    heights = (
        ground_height if isinstance(ground_height, tuple) else (ground_height,) * len(robot.feet)
    )
    phases = phase if isinstance(phase, tuple) else (phase,) * len(robot.feet)
    if len(phases) != len(robot.feet):
        raise StateError(
            "phase", f"gives {len(phases)} phases for {len(robot.feet)} feet (one per foot)"
        )
    feet = []
    for foot, h, foot_phase in zip(robot.feet, heights, phases, strict=True):
        elements = phase_elements(foot, foot_phase)
        anchors = {e: data.oMf[fid].translation.copy() for e, fid in foot.points}
        feet.append(FootContact(elements, {e: p for e, p in anchors.items() if e in elements}, h))
    return ContactState(tuple(feet))


def max_constraint_rows(robot: RobotModel) -> int:
    """Largest number of rows any contact state gives (for fixed-size QPs).

    A foot's first point gives one row per axis (2 planar, 3 in 3D), a second point one row
    fewer (its x repeats the first's), the stop one row; a many-point foot at most six (five
    if its points are collinear).
    """
    per_point = len(_axes(robot))
    rows = 0
    for foot in robot.feet:
        n = len(foot.points)
        if foot.many_points:
            line = sole_polygon(foot, tuple(range(n))).collinear
            rows += (5 if line else 6) + (1 if foot.stop is not None else 0)
            continue
        rows += per_point * n - max(n - 1, 0) + (1 if foot.stop is not None else 0)
    return rows


def max_support_rows(robot: RobotModel) -> int:
    """Largest number of support rows any contact state gives: one per point of each sole."""
    return sum(
        len(f.points)
        for f in robot.feet
        if f.many_points and not sole_polygon(f, tuple(range(len(f.points)))).collinear
    )
