"""Semi-implicit Euler simulation with foot-contact switching.

Each integration step of length ``dt``:

1. M, h, Jacobians at (q, v); the external forces (:mod:`raven_wbc.core.forces`: springs,
   propulsion, aerodynamics, as the robot's force model has them);
2. the held command (zero-order hold over the control period) saturated by the actuator
   envelope -- the simulator never trusts the controller to respect it;
3. constrained dynamics with the active contact elements; an element whose reaction would
   pull (negative normal force or stop torque) is released and the event time interpolated
   between this step and the last (the *take-off instant* is the release of the last point);
   a sole of three or more points releases, one by one, the corners its load would tip it
   away from (its centre of pressure leaving the polygon of its active points,
   :mod:`raven_wbc.core.contact`);
4. ``v+ = v + dt qddot``, ``q+ = integrate(q, dt v+)``;
5. activation: a point that crossed the ground moving down (touchdown) or a toe that crossed
   its stop moving up engages, with the plastic impact map applied to v+.

The ground is a :class:`~raven_wbc.core.terrain.Terrain`: the plane z = 0 by default, or
boxes and gaps over it. A point touches down on the surface under it; a point that reaches a
piece's wall (under a surface it was already below) or a foot across an edge ends the run with
a :class:`~raven_wbc.exceptions.TerrainCollisionError`; a sliding point that leaves the
surface its foot stands on over lower ground lifts off (``liftoff``, rule "slid off ...").

Drift of a holding contact is kept small with Baumgarte terms on the constraint acceleration.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from raven_wbc.controllers.base import ControlCommand, Controller, RobotState
from raven_wbc.core.actuators import ActuatorModel, TorqueBounds
from raven_wbc.core.contact import (
    ContactElement,
    ContactState,
    Element,
    FootContact,
    Phase,
    RowKind,
    contact_constraints,
    feet_in_contact,
    foot_tangential_force,
    support_reactions,
    with_body_contacts,
)
from raven_wbc.core.dynamics import (
    ConstrainedDynamics,
    compute_terms,
    impact_map,
    unilateral_dynamics,
)
from raven_wbc.core.feet import point_slot
from raven_wbc.core.forces import ExternalForceModel, ExternalForces, check_force_model
from raven_wbc.core.model import RobotModel
from raven_wbc.core.terrain import FLAT_GROUND, Terrain, TerrainPiece
from raven_wbc.core.values import GRAVITY
from raven_wbc.exceptions import SimulationError, StateError, TerrainCollisionError
from raven_wbc.sim.log import Event, SimLog

WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
PHASE_NAMES = tuple(p.value for p in Phase)
"""The log's first phase names (their codes); a many-point foot's phases follow as they occur."""
MAX_STEPS = 10_000_000
"""Most integration steps a run may take (about an hour at this simulator's speed)."""
STICK_SPEED = 1e-4
"""Tangential speed (m/s) below which a sliding foot sticks again."""
WALL_TOLERANCE = 1e-6
"""Height difference (m) below which two surfaces, or a point and a surface, are level: a
point that moves from over lower ground to over a surface while this far under it met the
surface's wall."""


def force_slots(robot: RobotModel) -> tuple[int, dict[tuple[int, ContactElement, str], int]]:
    """The layout of the log's ``contact_forces``: slots per foot and each row's slot.

    Each foot has ``3 P + 1`` slots, P = max(2, most points of a foot): x, y, z of each point
    (``JOINT_POINT`` first, ``TIP`` second, a sole's points in order, a point foot's one
    point in the second triple), then the stop's reaction. Feet of one or two points keep
    the 7-slot layout (joint point x, y, z, tip x, y, z, stop).

    Returns:
        (slots per foot, {(foot, element, axis): index into one step's contact_forces}).
    """
    points = max([2, *(len(f.points) for f in robot.feet)])
    width = 3 * points + 1
    slots: dict[tuple[int, ContactElement, str], int] = {}
    for i, foot in enumerate(robot.feet):
        for element, _ in foot.points:
            for a, axis in enumerate("xyz"):
                slots[(i, element, axis)] = width * i + 3 * point_slot(element) + a
        slots[(i, Element.STOP, "stop")] = width * i + 3 * points
    return width, slots


@dataclass(frozen=True)
class SimSettings:
    """Integrator settings.

    Attributes:
        dt: integration step (s).
        control_period: controller period (s); a multiple of ``dt``; torques are held between
            ticks.
        duration: simulated time (s).
        baumgarte: (kp, kd) of the contact drift correction (1/s^2, 1/s).
        friction: friction coefficient; None uses the robot's parameters.
        stop_after_takeoff: end the run once the robot has been in flight this long (s) since
            its latest lift-off; None runs the whole duration.
        log_every: save one integration step in this many in the log file (the in-memory
            log, and every summary computed from it, keep every step: thinning never hides
            an extreme).
        progress: print a progress bar on stderr.
        joint_stops: the joints' position limits are physical stops (unilateral constraints
            with a plastic impact, :attr:`RobotModel.joint_stops`); False lets joints pass
            them (only for studying the integrator on conservative motions).
    """

    dt: float = 5e-4
    control_period: float = 1e-3
    duration: float = 1.0
    baumgarte: tuple[float, float] = (400.0, 40.0)
    friction: float | None = None
    stop_after_takeoff: float | None = None
    log_every: int = 1
    progress: bool = False
    joint_stops: bool = True

    def __post_init__(self) -> None:
        for name in ("dt", "control_period", "duration"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise SimulationError(f"{name} must be a positive finite number, got {value!r}")
        ratio = self.control_period / self.dt
        if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise SimulationError(
                f"control_period ({self.control_period}) must be a whole multiple of dt ({self.dt})"
            )

        def number(x: object) -> bool:
            return isinstance(x, int | float) and not isinstance(x, bool)

        if not (
            isinstance(self.baumgarte, tuple | list)
            and len(self.baumgarte) == 2
            and all(number(x) for x in self.baumgarte)
        ):
            raise SimulationError(f"baumgarte must be (kp, kd) numbers, got {self.baumgarte!r}")
        kp, kd = self.baumgarte
        if kp < 0 or kd < 0 or not (math.isfinite(kp) and math.isfinite(kd)):
            raise SimulationError(f"baumgarte gains must be finite and >= 0, got {self.baumgarte}")
        if self.friction is not None and not (number(self.friction) and self.friction >= 0):
            raise SimulationError(f"friction must be a number >= 0, got {self.friction!r}")
        if self.stop_after_takeoff is not None and not (
            number(self.stop_after_takeoff) and self.stop_after_takeoff >= 0
        ):
            raise SimulationError(
                f"stop_after_takeoff must be >= 0 or None, got {self.stop_after_takeoff}"
            )
        if (
            not isinstance(self.log_every, int)
            or isinstance(self.log_every, bool)
            or self.log_every < 1
        ):
            raise SimulationError(f"log_every must be an integer >= 1, got {self.log_every!r}")
        if self.duration < self.dt:
            raise SimulationError(
                f"duration ({self.duration} s) is shorter than one step dt ({self.dt} s)"
            )
        if self.control_period > self.duration + 1e-12:
            raise SimulationError(
                f"control_period ({self.control_period} s) must not exceed the run's duration "
                f"({self.duration} s): the controller would act once, at t = 0"
            )
        steps = self.duration / self.dt
        if steps > MAX_STEPS:
            raise SimulationError(
                f"duration / dt = {steps:.3g} steps; at most {MAX_STEPS:.0e} are allowed "
                f"(dt = {self.dt} s is far below the default 5e-4 s)"
            )
        # The contact drift correction e'' + kd e' + kp e = 0 is integrated explicitly with
        # the dynamics: the step must resolve its time scales 1/kd and 1/sqrt(kp).
        limits = [0.1 / kd] if kd > 0 else []
        limits += [0.1 / math.sqrt(kp)] if kp > 0 else []
        if limits and self.dt > min(limits):
            raise SimulationError(
                f"dt = {self.dt} s is too coarse for the contact drift correction "
                f"(kp {kp:g}, kd {kd:g}): dt must be <= 0.1 / kd and <= 0.1 / sqrt(kp), "
                f"here {min(limits):.3g} s (the default is 5e-4 s)"
            )

    @property
    def steps_per_tick(self) -> int:
        """Integration steps per control tick."""
        return int(round(self.control_period / self.dt))


MAX_PUSH_WEIGHTS = 1000.0
"""Largest push accepted, in robot weights (m g): a thousand times the weight on the whole
robot is no disturbance a controller meets but a typo (1e30 N used to end the run in the
contact solve's KKT check)."""


def check_push_axes(robot: RobotModel, pushes: Sequence[ExternalPush]) -> None:
    """Each push's force only along world axes its frame can move along, and not absurd.

    Raises:
        SimulationError: a force component along an axis the frame's Jacobian has no row
            for (the planar models' y): its generalized force would be zero, the push lost;
            or a force above :data:`MAX_PUSH_WEIGHTS` times the robot's weight.
    """
    if not pushes:
        return
    data = robot.model.createData()
    weight = robot.total_mass * GRAVITY
    for push in pushes:
        magnitude = float(np.linalg.norm(push.force_world))
        if magnitude > MAX_PUSH_WEIGHTS * weight:
            raise SimulationError(
                f"push on {push.frame!r}: its force of {magnitude:g} N is "
                f"{magnitude / weight:.3g} times the robot's weight ({weight:.3g} N); at most "
                f"{MAX_PUSH_WEIGHTS:g} times it is accepted"
            )
        jacobian = pin.computeFrameJacobian(
            robot.model,
            data,
            robot.q0,
            robot.frame_id(push.frame),
            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
        )[:3]
        for axis, name in enumerate("xyz"):
            if push.force_world[axis] != 0.0 and not np.abs(jacobian[axis]).any():
                raise SimulationError(
                    f"push on {push.frame!r}: its force has {push.force_world[axis]:g} N along "
                    f"{name}, an axis the robot {robot.name!r} ({robot.kind}) cannot move along "
                    "(a planar model moves in x-z): it would do nothing; give 0 there or use a "
                    "3D model"
                )


@dataclass(frozen=True)
class ExternalPush:
    """A force on one frame that the controller does not know about: a push, a gust.

    The force acts at the frame's origin, constant in the world, from ``start`` for
    ``duration`` seconds; its generalized force is ``J_frame^T F`` (linear rows of the
    world-aligned frame Jacobian).

    Attributes:
        frame: frame name (e.g. ``body_com``, ``base_link``).
        force_world: force (3,) in the world frame (N).
        start: onset (s).
        duration: how long it lasts (s).
    """

    frame: str
    force_world: tuple[float, float, float]
    start: float
    duration: float

    def __post_init__(self) -> None:
        force = np.asarray(self.force_world, dtype=float)
        if force.shape != (3,) or not np.isfinite(force).all():
            raise SimulationError(
                f"push force_world must be 3 finite numbers, got {self.force_world!r}"
            )
        for name in ("start", "duration"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise SimulationError(f"push {name} must be a finite number >= 0, got {value!r}")

    def force_at(self, t: float) -> np.ndarray:
        """The world force (3,) at time ``t`` (N): the force while active, else zero.

        Active on [start, start + duration), with a 1e-9 s tolerance on both ends so that
        integration steps at k dt land on the side they are meant to (0.2 + 0.1 > 0.3).
        """
        if self.start - 1e-9 <= t < self.start + self.duration - 1e-9:
            return np.asarray(self.force_world, dtype=float)
        return np.zeros(3)


class _AppliedForces(NamedTuple):
    """The non-contact forces of one step."""

    generalized: np.ndarray
    tau: np.ndarray
    bounds: TorqueBounds
    external: ExternalForces
    push_world: np.ndarray


class _LogRows:
    """The per-step series of a run, written in place into preallocated arrays.

    The arrays start with :attr:`CHUNK` rows (fewer if the run cannot write as many) and
    double, up to the run's rows, when full; new rows are zero-filled, so a step writes only
    its nonzero contact forces. :meth:`arrays` truncates them to the rows written (a run can
    stop after its take-off). A foot's phase code is looked up once per active set (its
    phase name depends on that set only), not named again at every step.

    Args:
        shapes: each series' shape of one row (``()`` for a number).
        rows: the most rows the run can write.
    """

    CHUNK = 4096
    """Rows allocated at first; the arrays double (up to ``rows``) when full."""

    def __init__(self, shapes: dict[str, tuple[int, ...]], rows: int) -> None:
        self.rows = rows
        self.size = 0
        self.capacity = min(rows, self.CHUNK)
        self.series = {
            name: np.zeros((self.capacity, *shape), dtype=int if name == "phase_codes" else float)
            for name, shape in shapes.items()
        }
        self.phase_codes = {name: k for k, name in enumerate(PHASE_NAMES)}
        self._codes: dict[frozenset[ContactElement], int] = {}

    def next_row(self) -> int:
        """The index of the next row (all zeros), growing the arrays when full.

        Raises:
            SimulationError: the run already wrote its ``rows`` rows.
        """
        k = self.size
        if k == self.capacity:
            if k >= self.rows:
                raise SimulationError(f"the log has room for {self.rows} rows only")
            self.capacity = min(self.rows, 2 * self.capacity)
            for name, old in self.series.items():
                grown = np.zeros((self.capacity, *old.shape[1:]), dtype=old.dtype)
                grown[:k] = old
                self.series[name] = grown
        self.size = k + 1
        return k

    def phase_code(self, fc: FootContact) -> int:
        """The code of a foot's phase (a new name gets the next code, in order of occurrence)."""
        code = self._codes.get(fc.active)
        if code is None:
            code = self.phase_codes.setdefault(fc.phase_name, len(self.phase_codes))
            self._codes[fc.active] = code
        return code

    def arrays(self) -> dict[str, np.ndarray]:
        """Every series, one row per step written."""
        n = self.size
        return {name: arr if n == len(arr) else arr[:n].copy() for name, arr in self.series.items()}


_Points = tuple[tuple[int, ContactElement, int], ...]
"""Points of a contact group: (index among all the points, element, frame id) of each."""


class _RowSlots(NamedTuple):
    """Where the constraint rows of one layout go in a log row.

    Attributes:
        series: (series name, rows, slots): the force of row ``rows[n]`` goes into slot
            ``slots[n]`` of that series (``contact_forces``, ``limit_forces`` or
            ``body_forces``; only those with rows).
        normals: per contact group with normal (z) rows: (group index, its series, its z
            rows, the x slots and the y slots of their points): where a sliding group's
            friction goes.
    """

    series: tuple[tuple[str, np.ndarray, np.ndarray], ...]
    normals: tuple[tuple[int, str, np.ndarray, np.ndarray, np.ndarray], ...]


def _indices(values: list[int]) -> np.ndarray:
    """An index array (int, possibly empty)."""
    return np.array(values, dtype=int)


class Simulator:
    """Simulate a robot with a controller.

    Args:
        robot: the robot model.
        settings: integrator settings.
        controller: torque controller; None applies zero torque.
        forces: the true external forces (:class:`~raven_wbc.core.forces.ExternalForceModel`);
            default the robot's own (:attr:`RobotModel.forces`).
        actuator: actuator model (envelope used to saturate); default the robot's.
        torque_disturbance: optional function t -> generalized force (nv,) added to the
            dynamics (pushes and gusts the controller does not know about).
        pushes: forces on frames the controller does not know about (:class:`ExternalPush`).
        terrain: the ground (default the plane z = 0). A foot's ``ground_height`` in the
            contact state must then be the surface under its touching points at the start;
            it becomes, at each touchdown of a foot in the air, the surface it lands on.

    Raises:
        FrameNotFoundError: a push names a frame the robot does not have.
        SimulationError: ``terrain`` is not a :class:`~raven_wbc.core.terrain.Terrain`.
    """

    def __init__(
        self,
        robot: RobotModel,
        settings: SimSettings | None = None,
        controller: Controller | None = None,
        forces: ExternalForceModel | None = None,
        actuator: ActuatorModel | None = None,
        torque_disturbance: Callable[[float], np.ndarray] | None = None,
        pushes: tuple[ExternalPush, ...] | list[ExternalPush] = (),
        terrain: Terrain | None = None,
    ) -> None:
        self.robot = robot
        if terrain is not None and not isinstance(terrain, Terrain):
            raise SimulationError(
                f"terrain must be a raven_wbc.core.terrain.Terrain, got {type(terrain).__name__}"
            )
        self.terrain = terrain or FLAT_GROUND
        self.settings = settings or SimSettings()
        if controller is not None and not (
            callable(getattr(controller, "compute", None))
            and callable(getattr(controller, "reset", None))
        ):
            raise SimulationError(
                f"controller {controller!r} is not a controller: it needs compute(state, t) "
                "and reset() (raven_wbc.controllers.Controller)"
            )
        self.controller = controller
        self.forces = check_force_model(forces, robot.nv) or robot.forces
        self.actuator = actuator or ActuatorModel(robot)
        self.disturbance = torque_disturbance
        self.pushes = tuple(pushes)
        self._push_frames = [robot.frame_id(p.frame) for p in self.pushes]
        check_push_axes(robot, self.pushes)
        self.data = robot.model.createData()
        self._row_cache: dict = {}
        # Per contact group, (index among all the points, element, frame id) of each point.
        points: list[_Points] = []
        self._n_points = 0
        for group in robot.contact_groups:
            start = self._n_points
            points.append(tuple((start + k, e, fid) for k, (e, fid) in enumerate(group.points)))
            self._n_points += len(group.points)
        self._points = tuple(points)
        self._landing: tuple[ContactState | None, tuple[_Points, ...]] = (None, ())
        # Step start: the terrain piece under each inactive point (None: the base ground).
        self._surfaces: list[TerrainPiece | None] = [None] * self._n_points
        self._slot_width, self._slots = force_slots(robot)
        self._log_slots: dict[tuple[RowKind, ...], _RowSlots] = {}
        self.mu = (
            robot.friction_coefficient if self.settings.friction is None else self.settings.friction
        )

    # ------------------------------------------------------------------ helpers
    def _landing_points(self, state: ContactState) -> tuple[_Points, ...]:
        """Per contact group, its points not active in ``state`` (those that may touch down).

        Each point as (index among all the points, element, frame id); kept for the latest
        state (a state lasts many steps).
        """
        if state is not self._landing[0]:
            self._landing = (
                state,
                tuple(
                    tuple(p for p in points if p[1] not in fc.active)
                    for points, fc in zip(self._points, state.feet, strict=True)
                ),
            )
        return self._landing[1]

    def _ground_heights(self, state: ContactState, heights: list[float]) -> None:
        """Write the height (m) of every inactive point into ``heights``.

        Above its foot's ground on flat terrain; on terrain with pieces the world z, and the
        terrain piece under it into ``self._surfaces`` (it changes as the point
        moves: :meth:`_activate` compares the two ends of the step). ``heights`` is indexed
        by the point's index among all the points; the active points' entries are left as
        they are. Needs the placements in ``data``.
        """
        oMf = self.data.oMf
        terrain = self.terrain
        groups = zip(state.feet, self._landing_points(state), strict=True)
        if terrain.flat:
            for fc, points in groups:
                for p, _, fid in points:
                    heights[p] = oMf[fid].translation[2] - fc.ground_height
            return
        for _, points in groups:
            for p, _, fid in points:
                pos = oMf[fid].translation
                heights[p] = pos[2]
                self._surfaces[p] = terrain.piece_at(pos[0], pos[1])

    def _wall(
        self, point: str, surface: str, t: float, depth: float, came_from: str = ""
    ) -> TerrainCollisionError:
        """The error for a point that reached a surface's wall ``depth`` (m) under its top.

        ``came_from``: the surface it was over before (a gap's name for its far wall).
        """
        where = f" from over {came_from!r}" if came_from else ""
        return TerrainCollisionError(
            f"moved{where} into the side of {surface!r}, {depth:.3g} m under its top: the "
            "contact model has surfaces, not walls (start farther from the piece, jump higher "
            "or farther)",
            time_s=t,
            point=point,
            surface=surface,
        )

    def _update_sliding(
        self, v: np.ndarray, state: ContactState, t: float, events: list[Event]
    ) -> ContactState:
        """Sliding feet: turn friction against the sliding velocity; re-stick when it stops.

        On terrain with pieces, a sliding point that has left its foot's surface lifts off
        over lower ground (a ``liftoff`` event at ``t``) and raises
        :class:`TerrainCollisionError` over higher ground (it slid into a wall). Needs the
        kinematics of (q, v) in ``data``; returns ``state`` itself when no foot slides.
        """
        feet: list[FootContact] | None = None
        for i, fc in enumerate(state.feet):
            if not fc.sliding:
                continue
            foot = self.robot.contact_groups[i]
            if not self.terrain.flat:
                off = self._slid_off(i, fc, t)
                if off:
                    feet = list(state.feet) if feet is None else feet
                    feet[i] = fc.with_active(fc.active - set(off), {})
                    for element, surface in off.items():
                        events.append(
                            Event(
                                t,
                                "liftoff",
                                foot.name,
                                element.value,
                                f"slid off the edge of {surface!r}",
                                fc.phase_name,
                                feet[i].phase_name,
                            )
                        )
                    fc = feet[i]
                    if not fc.touching:
                        continue
            fid = next(f for e, f in foot.points if e in fc.active)
            vel = pin.getFrameVelocity(self.robot.model, self.data, fid, WORLD).linear.copy()
            vel[2] = 0.0
            speed = float(np.linalg.norm(vel))
            assert fc.friction_direction is not None
            feet = list(state.feet) if feet is None else feet
            if speed < STICK_SPEED or float(vel @ fc.friction_direction) > 0.0:
                anchors = {
                    e: self.data.oMf[f].translation.copy() for e, f in foot.points if e in fc.active
                }
                feet[i] = fc.sticking(anchors)
            else:
                feet[i] = fc.sliding_along(-vel / speed)
        return state if feet is None else state.with_feet(feet)

    def _slid_off(self, i: int, fc: FootContact, t: float) -> dict[ContactElement, str]:
        """The active points of sliding group ``i`` now over ground lower than its own.

        Each with the name of the surface it left. Needs the placements in ``data``.

        Raises:
            TerrainCollisionError: a point over higher ground (it slid into a wall).
        """
        group = self.robot.contact_groups[i]
        off: dict[ContactElement, str] = {}
        for element, fid in group.points:
            if element not in fc.active:
                continue
            pos = self.data.oMf[fid].translation
            piece = self.terrain.piece_at(pos[0], pos[1])
            ground = self.terrain.base_height if piece is None else piece.height
            if ground > fc.ground_height + WALL_TOLERANCE:
                name = "ground" if piece is None else piece.name
                depth = ground - fc.ground_height
                raise self._wall(f"{group.name} {element.value}", name, t, depth)
            if ground < fc.ground_height - WALL_TOLERANCE:
                # The surface it left: the one under the point where it touched down.
                anchor = fc.anchors.get(element, pos)
                off[element] = self.terrain.surface_name(anchor[0], anchor[1])
        return off

    def _activate(
        self,
        q: np.ndarray,
        v: np.ndarray,
        state: ContactState,
        t: float,
        prev: list[float],
        events: list[Event],
        q_prev: np.ndarray,
    ) -> tuple[np.ndarray, ContactState]:
        """Engage points that crossed the ground and stops that were crossed; impact map.

        ``prev`` holds the heights (m) at ``q_prev`` of the points inactive in ``state``
        (:meth:`_ground_heights`). On terrain with pieces a point lands on the surface under
        it, and a foot in the air takes that surface's height as its ground. A joint that
        crossed one of its position limits moving outward engages that joint stop
        (:attr:`RobotModel.joint_stops`) the same way: a plastic impact stops it. A joint
        engaging a stop (a joint limit or a toe's stop) is also put back onto it: ``q`` is
        changed in place, so that no step ends beyond a limit. Returns ``(v, state)``
        themselves when nothing engages.

        Raises:
            TerrainCollisionError: a point under a surface it was already below at the step's
                start (it met the piece's wall), or a foot whose points touch down on two
                surfaces (across an edge).
        """
        robot, model, data = self.robot, self.robot.model, self.data
        pin.forwardKinematics(model, data, q, v)
        pin.updateFramePlacements(model, data)
        oMf = data.oMf
        engaged: dict[int, tuple[set[ContactElement], dict[ContactElement, np.ndarray]]] = {}
        grounds: dict[int, float] = {}  # on terrain with pieces: the surface a group lands on
        fired: list[Event] = []
        dt = self.settings.dt
        terrain = None if self.terrain.flat else self.terrain
        groups = zip(robot.contact_groups, state.feet, self._landing_points(state), strict=True)
        for i, (foot, fc, points) in enumerate(groups):
            for p, element, fid in points:
                pos = oMf[fid].translation
                ground = fc.ground_height if terrain is None else terrain.height_at(pos[0], pos[1])
                z = pos[2] - ground
                if z >= 0.0:
                    continue
                z_prev = prev[p] if terrain is None else prev[p] - ground
                if terrain is not None:
                    name = f"{foot.name} {element.value}"
                    surface = terrain.surface_name(pos[0], pos[1])
                    was_over = self._surfaces[p]
                    came_from = terrain.base_height if was_over is None else was_over.height
                    if came_from < ground - WALL_TOLERANCE and z_prev < -WALL_TOLERANCE:
                        origin = "ground" if was_over is None else was_over.name
                        raise self._wall(name, surface, t, -z_prev, origin)
                    foot_ground = grounds.get(i, fc.ground_height if fc.touching else ground)
                    if abs(foot_ground - ground) > WALL_TOLERANCE:
                        raise TerrainCollisionError(
                            f"touches down on {surface!r} at {ground:.4g} m while its foot "
                            f"stands at {foot_ground:.4g} m: a foot across an edge (the model "
                            "has one surface per foot)",
                            time_s=t,
                            point=name,
                            surface=surface,
                        )
                if pin.getFrameVelocity(model, data, fid, WORLD).linear[2] < 0.0:
                    frac = min(max(z_prev / (z_prev - z), 0.0), 1.0) if z_prev > z else 1.0
                    add, anchors = engaged.setdefault(i, (set(), {}))
                    add.add(element)
                    grounds[i] = ground
                    anchor = pos.copy()
                    anchor[2] = ground
                    anchors[element] = anchor
                    fired.append(
                        Event(
                            t - dt + frac * dt,
                            "touchdown",
                            foot.name,
                            element.value,
                            "point crossed the ground moving down",
                        )
                    )
            stop = foot.stop
            if stop is None or Element.STOP in fc.active:
                continue
            toe = q[stop.q] - stop.position
            if toe > 0.0 and v[stop.v] > 0.0:
                toe_prev = q_prev[stop.q] - stop.position
                frac = min(max(toe_prev / (toe_prev - toe), 0.0), 1.0) if toe_prev < 0 else 1.0
                engaged.setdefault(i, (set(), {}))[0].add(Element.STOP)
                q[stop.q] = stop.position  # project onto the stop, like a joint limit
                fired.append(
                    Event(
                        float(t - dt + frac * dt),
                        "stop_engaged",
                        foot.name,
                        "stop",
                        "toe deflection reached its stop",
                    )
                )
        limits = set(state.limits)
        limit_events: list[Event] = []
        for j, stop in enumerate(robot.joint_stops if self.settings.joint_stops else ()):
            beyond = stop.excess(q[stop.q])
            if j in limits or beyond <= 0.0 or stop.side * v[stop.v] <= 0.0:
                continue
            before = stop.excess(q_prev[stop.q])
            frac = min(max(-before / (beyond - before), 0.0), 1.0) if before < 0 else 1.0
            limits.add(j)
            q[stop.q] = stop.position  # project onto the stop: no run passes a limit
            limit_events.append(
                Event(
                    float(t - dt + frac * dt),
                    "limit_engaged",
                    "",
                    stop.name,
                    "joint crossed its position limit moving outward",
                )
            )
        if not fired and not limit_events:
            return v, state
        new_feet = list(state.feet)
        for i, (add, anchors) in engaged.items():
            fc = state.feet[i]
            if i in grounds and grounds[i] != fc.ground_height:  # a foot lands on a piece
                fc = replace(fc, ground_height=grounds[i])
            new_feet[i] = fc.with_active(fc.active | add, anchors)
        new_state = ContactState(tuple(new_feet), frozenset(limits))
        released: list[tuple[int, ContactElement]] = []  # elements the impact lifts
        # Plastic impact with the new active set. First let a foot slide if sticking needs a
        # tangential impulse outside the friction cone (a sliding toe that touches down must
        # not be dropped for the pull its sticking impact would need), then release elements
        # whose normal impulse still pulls.
        for _ in range(4 * (len(new_state.feet) + len(new_state.limits)) + 4):
            terms = compute_terms(robot, data, q, v)
            cons = contact_constraints(robot, data, q, v, new_state, self.mu, self._row_cache)
            vplus, impulses = impact_map(terms, cons, v)
            feet = list(new_state.feet)
            changed = False
            for i, fc in enumerate(feet):
                if fc.sliding or not fc.touching:
                    continue
                fn, ft = foot_tangential_force(cons, impulses, i)
                norm = float(np.linalg.norm(ft))
                if norm > self.mu * max(fn, 0.0) * (1.0 + 1e-9) + 1e-15:
                    feet[i] = fc.sliding_along(ft / norm)
                    changed = True
            if changed:
                new_state = new_state.with_feet(feet)
                continue
            pulling = [
                (impulses[k], cons.kinds[k]) for k in cons.normal_rows if impulses[k] < -1e-12
            ]
            if cons.support_kinds:  # a sole's impulse tipping it over a hull edge
                pulling += [
                    (value, RowKind(foot, point, "z"))
                    for (foot, point), value in support_reactions(cons, impulses).items()
                    if value < -1e-12
                ]
            if not pulling:
                break
            _, kind = min(pulling, key=lambda p: p[0])
            if kind.element is Element.LIMIT:
                new_state = ContactState(new_state.feet, new_state.limits - {kind.foot})
                stop = robot.joint_stops[kind.foot]
                limit_events.append(
                    Event(t, "limit_released", "", stop.name, "impact impulse would pull")
                )
                continue
            fc = new_state.feet[kind.foot]
            feet = list(new_state.feet)
            feet[kind.foot] = fc.with_active(fc.active - {kind.element}, {})
            new_state = new_state.with_feet(feet)
            if kind.element in state.feet[kind.foot].active:  # was on before this impact
                released.append((kind.foot, kind.element))
        else:
            raise SimulationError("impact active set did not settle")
        events.extend(limit_events)
        for i, element in released:
            name = robot.contact_groups[i].name
            kind_name = "stop_released" if element is Element.STOP else "liftoff"
            fired.append(Event(t, kind_name, name, element.value, "impact impulse would pull"))
        for ev in fired:
            foot_index = [f.name for f in robot.contact_groups].index(ev.foot)
            events.append(
                Event(
                    ev.time_s,
                    ev.kind,
                    ev.foot,
                    ev.element,
                    ev.rule,
                    state.feet[foot_index].phase_name,
                    new_state.feet[foot_index].phase_name,
                )
            )
        return vplus, new_state

    # ------------------------------------------------------------------ main loop
    def run(self, q0: np.ndarray, v0: np.ndarray, contact0: ContactState) -> SimLog:
        """Simulate from (q0, v0) with the feet in ``contact0``; return the log.

        Raises:
            StateError: q0 or v0 malformed (shape, NaN, limits).
            SimulationError: bad settings, or the state became non-finite.
        """
        robot, s = self.robot, self.settings
        q = robot.check_configuration(q0, name="q0").copy()
        v = robot.check_velocity(v0, name="v0").copy()
        if len(contact0.feet) != len(robot.feet):
            raise SimulationError(
                f"contact state has {len(contact0.feet)} feet, the robot has {len(robot.feet)}"
            )
        if self.controller is not None:
            self.controller.reset()
        state = with_body_contacts(robot, contact0, q, self.terrain)  # checks it, adds the body
        n_feet = len(robot.feet)
        n_steps = int(round(s.duration / s.dt))
        dt, steps_per_tick = s.dt, s.steps_per_tick
        events: list[Event] = []
        log = self._log_rows(n_steps + 1)
        tau_cmd = np.zeros(len(robot.actuated_v))
        command = ControlCommand(tau_cmd)
        prev_result: ConstrainedDynamics | None = None  # its reactions date this step's releases
        heights = [0.0] * self._n_points  # at the step's start, of the points that may land
        takeoff_time: float | None = None
        in_contact = feet_in_contact(robot, state)  # kept up to date with ``state``
        control_us: list[float] = []
        started = time.perf_counter()
        for k in range(n_steps + 1):
            t = k * dt
            if not math.isfinite(float(q.sum()) + float(v.sum())):  # NaN or inf anywhere
                raise SimulationError(f"state became non-finite at t = {t:.6f} s")
            if k % steps_per_tick == 0:
                if self.controller is not None:
                    tic = time.perf_counter()
                    command = self.controller.compute(
                        RobotState(q, v, state.for_controller(n_feet)), t
                    )
                    control_us.append((time.perf_counter() - tic) * 1e6)
                    tau_cmd = robot.check_torque(command.tau, name="controller tau")
            terms = compute_terms(robot, self.data, q, v)  # finite, shape, unit quaternion
            step = self._applied_forces(q, v, t, tau_cmd)
            n_events = len(events)  # this step's lift-offs (slide-offs, releases) follow
            was_in_contact = in_contact  # includes last step's touchdowns
            previous = state
            before = self._update_sliding(v, state, t, events)
            result, state, released = unilateral_dynamics(
                robot,
                self.data,
                q,
                v,
                terms,
                before,
                step.generalized,
                baumgarte=s.baumgarte,
                mu=self.mu,
                cache=self._row_cache,
            )
            in_contact = was_in_contact if state is previous else feet_in_contact(robot, state)
            if released:
                self._release_events(events, released, prev_result, before, state, t)
            prev_result = result
            if was_in_contact and not in_contact:
                lifts = [e.time_s for e in events[n_events:] if e.kind == "liftoff"]
                t_release = max(lifts) if lifts else t  # a toe-stop release is not ground
                events.append(Event(t_release, "takeoff", "", "", "last ground contact released"))
                takeoff_time = t_release  # the latest lift-off: bounces restart the count
            if state is not before:
                self._slip_events(events, before, state, t)
            # Every step is logged: log_every thins only the saved file (SimLog.save).
            self._log_step(log, t, q, v, tau_cmd, step, result, state)
            if k == n_steps:
                break
            if (
                takeoff_time is not None
                and s.stop_after_takeoff is not None
                and not in_contact
                and t >= takeoff_time + s.stop_after_takeoff
            ):
                break
            self._ground_heights(state, heights)  # data still holds the placements at q
            v = v + dt * result.acceleration
            q_prev = q
            q = pin.integrate(robot.model, q, dt * v)
            feet_down = in_contact
            v, after = self._activate(q, v, state, t + dt, heights, events, q_prev)
            if after is not state:
                state, in_contact = after, feet_in_contact(robot, after)
            if feet_down and not in_contact:  # an impact lifted the feet
                events.append(Event(t + dt, "takeoff", "", "", "last ground contact released"))
                takeoff_time = t + dt
            if s.progress and k % max(1, n_steps // 50) == 0:
                _progress(k / n_steps, time.perf_counter() - started)
        if s.progress:
            _progress(1.0, time.perf_counter() - started)
            sys.stderr.write("\n")
        wall = time.perf_counter() - started
        return self._finish_log(log, events, control_us, wall, takeoff_time)

    # ------------------------------------------------------------------ stepping
    def _applied_forces(
        self, q: np.ndarray, v: np.ndarray, t: float, tau_cmd: np.ndarray
    ) -> _AppliedForces:
        """Every force on the robot at (q, v, t) but the contacts'.

        The motors' torques saturated by their envelope, the external-force model, a
        disturbance and the pushes. Needs ``compute_terms`` (the kinematics of q, v in
        ``self.data``) first.
        """
        robot = self.robot
        ext = self.forces.compute(self.data, q, t)
        bounds = self.actuator.bounds(v)
        tau = np.minimum(np.maximum(tau_cmd, bounds.lower), bounds.upper)
        gen = robot.selection.T @ tau + ext.total
        if self.disturbance is not None:
            gen = gen + robot.check_velocity(self.disturbance(t), name="torque_disturbance")
        push_world = np.zeros(3)
        for push, fid in zip(self.pushes, self._push_frames, strict=True):
            force = push.force_at(t)
            if force.any():
                jac = pin.getFrameJacobian(robot.model, self.data, fid, WORLD)[:3]
                gen = gen + jac.T @ force
                push_world = push_world + force
        return _AppliedForces(gen, tau, bounds, ext, push_world)

    # ------------------------------------------------------------------ events
    def _release_events(
        self,
        events: list[Event],
        released: Sequence[tuple[int, ContactElement, float]],
        prev_result: ConstrainedDynamics | None,
        state: ContactState,
        new_state: ContactState,
        t: float,
    ) -> None:
        """Record the elements released this step.

        Each at the instant its force crossed zero, interpolated between the last step
        (its dynamics ``prev_result``, None at the first step) and this one, and never before
        the event that engaged it.
        """
        robot, s = self.robot, self.settings
        prev_force = _element_forces(prev_result)
        for foot_i, element, reaction in released:
            f_prev = prev_force.get((foot_i, element), 0.0)
            frac = min(max(f_prev / (f_prev - reaction), 0.0), 1.0) if f_prev > 0.0 else 0.0
            if element is Element.LIMIT:
                stop = robot.joint_stops[foot_i]
                engaged = max((e.time_s for e in events if e.element == stop.name), default=0.0)
                events.append(
                    Event(
                        max(t - s.dt + frac * s.dt, engaged, 0.0),
                        "limit_released",
                        "",
                        stop.name,
                        "joint stop reaction crossed zero",
                    )
                )
                continue
            kind = "stop_released" if element is Element.STOP else "liftoff"
            rule = (
                "stop torque crossed zero"
                if element is Element.STOP
                else "normal force crossed zero"
            )
            # Never before the event that engaged the element (same or previous step).
            foot_name = robot.contact_groups[foot_i].name
            latest = max((e.time_s for e in events if e.foot == foot_name), default=-np.inf)
            t_event = max(t - s.dt + frac * s.dt, latest, 0.0)  # not before the start
            events.append(
                Event(
                    t_event,
                    kind,
                    robot.contact_groups[foot_i].name,
                    element.value,
                    rule,
                    state.feet[foot_i].phase_name,
                    new_state.feet[foot_i].phase_name,
                )
            )

    def _slip_events(
        self,
        events: list[Event],
        before: ContactState,
        state: ContactState,
        t: float,
    ) -> None:
        """Record the feet that started to slide this step (from ``before`` to ``state``)."""
        robot = self.robot
        for i, fc in enumerate(state.feet):
            if fc.sliding and not before.feet[i].sliding:
                events.append(
                    Event(
                        t,
                        "slip",
                        robot.contact_groups[i].name,
                        "",
                        "tangential force needed to stick left the friction cone",
                        fc.phase_name,
                        fc.phase_name,
                    )
                )

    # ------------------------------------------------------------------ logging
    def _log_rows(self, rows: int) -> _LogRows:
        """An empty log of at most ``rows`` steps for this robot and force model."""
        robot = self.robot
        nq, nv, n_act = robot.nq, robot.nv, len(robot.actuated_v)
        shapes: dict[str, tuple[int, ...]] = {
            "t": (),
            "q": (nq,),
            "v": (nv,),
            "a": (nv,),
            "tau_command": (n_act,),
            "tau_applied": (n_act,),
            "contact_forces": (self._slot_width * len(robot.feet),),
            "limit_forces": (len(robot.joint_stops),),
            "body_forces": (3 * len(robot.body_contacts),),
            "phase_codes": (len(robot.feet),),
            "kinetic_energy": (),
            "potential_energy": (),
            "com": (3,),
            "com_velocity": (3,),
            "point_forces": (len(self.forces.point_names), 3),
            "generalized_external": (nv,),
            "push_world": (3,),
            "torque_lower": (n_act,),
            "torque_upper": (n_act,),
        }
        return _LogRows(shapes, rows)

    def _row_slots(self, kinds: tuple[RowKind, ...]) -> _RowSlots:
        """Where each constraint row of a layout goes in a log row (cached per layout)."""
        cached = self._log_slots.get(kinds)
        if cached is not None:
            return cached
        n_feet = len(self.robot.feet)
        series: dict[str, tuple[list[int], list[int]]] = {
            name: ([], []) for name in ("contact_forces", "limit_forces", "body_forces")
        }
        normals: dict[int, tuple[list[int], list[int], list[int]]] = {}
        for j, kd in enumerate(kinds):
            if kd.element is Element.LIMIT:
                name, slot = "limit_forces", kd.foot
            elif kd.foot >= n_feet:  # a body contact: world x, y, z
                name, slot = "body_forces", 3 * (kd.foot - n_feet) + "xyz".index(kd.axis)
            else:
                name, slot = "contact_forces", self._slots[(kd.foot, kd.element, kd.axis)]
            series[name][0].append(j)
            series[name][1].append(slot)
            if kd.axis != "z":
                continue
            rows, xs, ys = normals.setdefault(kd.foot, ([], [], []))
            rows.append(j)
            if kd.foot >= n_feet:
                xs.append(3 * (kd.foot - n_feet))
                ys.append(3 * (kd.foot - n_feet) + 1)
            else:
                xs.append(self._slots[(kd.foot, kd.element, "x")])
                ys.append(self._slots[(kd.foot, kd.element, "y")])
        slots = _RowSlots(
            tuple(
                (name, _indices(rows), _indices(where))
                for name, (rows, where) in series.items()
                if rows
            ),
            tuple(
                (
                    foot,
                    "body_forces" if foot >= n_feet else "contact_forces",
                    _indices(rows),
                    _indices(xs),
                    _indices(ys),
                )
                for foot, (rows, xs, ys) in normals.items()
            ),
        )
        self._log_slots[kinds] = slots
        return slots

    def _log_step(
        self,
        log: _LogRows,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        tau_cmd: np.ndarray,
        step: _AppliedForces,
        result: ConstrainedDynamics,
        state: ContactState,
    ) -> None:
        """Write one step's row: state, torques, every contact force in its slot, energies.

        A sliding point's x, y slots (a body contact's x, y) hold its friction, mu f_n along
        the foot's friction direction.
        """
        k = log.next_row()
        row = log.series
        row["t"][k] = t
        row["q"][k] = q
        row["v"][k] = v
        row["a"][k] = result.acceleration
        row["tau_command"][k] = tau_cmd
        row["tau_applied"][k] = step.tau
        forces = result.forces
        slots = self._row_slots(result.constraints.kinds)
        for name, rows, where in slots.series:
            row[name][k][where] = forces[rows]
        for foot, name, rows, xs, ys in slots.normals:
            direction = state.feet[foot].friction_direction
            if direction is not None:  # a sliding group's friction
                friction = self.mu * forces[rows]
                target = row[name][k]
                target[xs] = friction * direction[0]
                target[ys] = friction * direction[1]
        codes = row["phase_codes"][k]
        for i in range(len(codes)):
            codes[i] = log.phase_code(state.feet[i])
        data = self.data
        row["kinetic_energy"][k] = data.kinetic_energy
        row["potential_energy"][k] = data.potential_energy
        row["com"][k] = data.com[0]
        row["com_velocity"][k] = data.vcom[0]
        row["point_forces"][k] = step.external.points_world
        row["generalized_external"][k] = step.external.total
        row["push_world"][k] = step.push_world
        row["torque_lower"][k] = step.bounds.lower
        row["torque_upper"][k] = step.bounds.upper

    def _finish_log(
        self,
        log: _LogRows,
        events: list[Event],
        control_us: list[float],
        wall: float,
        takeoff_time: float | None,
    ) -> SimLog:
        """The run's :class:`SimLog`.

        The rows, the per-step quantities computed at once (power, spring energy), the events
        (step by step, within a step in the order resolved: see :attr:`SimLog.events`) and the
        run's metadata.
        """
        robot, s = self.robot, self.settings
        arrays = log.arrays()
        # Per-step quantities that need no state of the loop are computed once, vectorized.
        arrays["power_legs"] = self.actuator.electrical_power_series(
            arrays["tau_applied"], arrays["v"]
        )
        arrays["spring_energy"] = self.forces.stored_energy_series(arrays["q"])
        arrays["power_external"] = self.forces.power_series(arrays["t"])
        return SimLog(
            **arrays,
            events=list(events),  # step by step; within a step in the order resolved
            phase_names=tuple(log.phase_codes),
            point_force_names=tuple(self.forces.point_names),
            meta={
                "robot": robot.kind,
                "dt": s.dt,
                "control_period": s.control_period,
                "duration": s.duration,
                "baumgarte": list(s.baumgarte),
                "friction": self.mu,
                "wall_time_s": wall,
                "feet": [f.name for f in robot.feet],
                "actuated": robot.actuated_names,
                "control_step_us": control_us,
                "log_every": s.log_every,
                "takeoff_time_s": takeoff_time,
            },
        )


def _element_forces(result: ConstrainedDynamics | None) -> dict[tuple[int, ContactElement], float]:
    """The unilateral reaction (N, N m) of each element of a step's dynamics; {} for None.

    A point's normal force, a stop's reaction; a sole's point that would be released on its
    support row's value (:func:`~raven_wbc.core.contact.support_reactions`) has that value.
    """
    if result is None:
        return {}
    cons = result.constraints
    forces = {
        (kd.foot, kd.element): float(result.forces[j])
        for j, kd in enumerate(cons.kinds)
        if kd.axis in ("z", "stop", "limit")
    }
    if cons.support_kinds:
        forces.update(support_reactions(cons, result.forces))
    return forces


def _progress(fraction: float, elapsed: float) -> None:
    width = 30
    filled = int(width * fraction)
    sys.stderr.write(
        f"\r[{'#' * filled}{'.' * (width - filled)}] {100 * fraction:5.1f}% {elapsed:6.1f} s"
    )
    sys.stderr.flush()


def foot_contact(
    phase: str | Phase,
    anchors: dict[ContactElement, np.ndarray] | None = None,
    ground_height: float = 0.0,
) -> FootContact:
    """A foot contact in ``phase`` (validated name) of a one- or two-point foot."""
    ph = Phase.from_name(phase)
    if anchors is None and ph.elements & {Element.JOINT_POINT, Element.TIP}:
        raise StateError("anchors", f"phase {ph.value} needs anchor positions of its points")
    return FootContact(frozenset(ph.elements), dict(anchors or {}), ground_height)
