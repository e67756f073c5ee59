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

Drift of a holding contact is kept small with Baumgarte terms on the constraint acceleration.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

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
from raven_wbc.core.dynamics import compute_terms, impact_map, unilateral_dynamics
from raven_wbc.core.feet import point_slot
from raven_wbc.core.forces import ExternalForceModel, ExternalForces, check_force_model
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import SimulationError, StateError
from raven_wbc.sim.log import Event, SimLog

WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
PHASE_NAMES = tuple(p.value for p in Phase)
"""The log's first phase names (their codes); a many-point foot's phases follow as they occur."""
MAX_STEPS = 10_000_000
"""Most integration steps a run may take (about an hour at this simulator's speed)."""
STICK_SPEED = 1e-4
"""Tangential speed (m/s) below which a sliding foot sticks again."""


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


@dataclass
class _Buffers:
    rows: dict[str, list[np.ndarray | float]] = field(default_factory=dict)

    def add(self, **values: np.ndarray | float) -> None:
        for k, val in values.items():
            self.rows.setdefault(k, []).append(val)

    def array(self, name: str) -> np.ndarray:
        return np.array(self.rows[name])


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

    Raises:
        FrameNotFoundError: a push names a frame the robot does not have.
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
    ) -> None:
        self.robot = robot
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
        self.data = robot.model.createData()
        self._row_cache: dict = {}
        self._points = tuple(
            (i, element, fid)
            for i, group in enumerate(robot.contact_groups)
            for element, fid in group.points
        )
        self._slot_width, self._slots = force_slots(robot)
        self.mu = (
            robot.friction_coefficient if self.settings.friction is None else self.settings.friction
        )

    # ------------------------------------------------------------------ helpers
    def _point_heights(self, state: ContactState) -> dict[tuple[int, ContactElement], float]:
        """Height above the ground (m) of every point (needs the placements in data)."""
        oMf, feet = self.data.oMf, state.feet
        return {
            (i, element): oMf[fid].translation[2] - feet[i].ground_height
            for i, element, fid in self._points
        }

    def _update_sliding(self, v: np.ndarray, state: ContactState) -> ContactState:
        """Sliding feet: turn friction against the sliding velocity; re-stick when it stops.

        Needs the kinematics of (q, v) in ``data``.
        """
        feet = list(state.feet)
        changed = False
        for i, (foot, fc) in enumerate(zip(self.robot.contact_groups, state.feet, strict=True)):
            if not fc.sliding:
                continue
            fid = next(f for e, f in foot.points if e in fc.active)
            vel = pin.getFrameVelocity(self.robot.model, self.data, fid, WORLD).linear.copy()
            vel[2] = 0.0
            speed = float(np.linalg.norm(vel))
            assert fc.friction_direction is not None
            if speed < STICK_SPEED or float(vel @ fc.friction_direction) > 0.0:
                anchors = {
                    e: self.data.oMf[f].translation.copy() for e, f in foot.points if e in fc.active
                }
                feet[i] = fc.sticking(anchors)
            else:
                feet[i] = fc.sliding_along(-vel / speed)
            changed = True
        return state.with_feet(feet) if changed else state

    def _activate(
        self,
        q: np.ndarray,
        v: np.ndarray,
        state: ContactState,
        t: float,
        prev: dict[tuple[int, ContactElement], float],
        prev_toe: list[float],
        events: list[Event],
        q_prev: np.ndarray,
    ) -> tuple[np.ndarray, ContactState]:
        """Engage points that crossed the ground and stops that were crossed; impact map.

        A joint that crossed one of its position limits moving outward engages that joint
        stop (:attr:`RobotModel.joint_stops`) the same way: a plastic impact stops it. A joint
        engaging a stop (a joint limit or a toe's stop) is also put back onto it: ``q`` is
        changed in place, so that no step ends beyond a limit.
        """
        robot, model, data = self.robot, self.robot.model, self.data
        pin.forwardKinematics(model, data, q, v)
        pin.updateFramePlacements(model, data)
        now = self._point_heights(state)
        new_feet = list(state.feet)
        fired: list[Event] = []
        dt = self.settings.dt
        for i, (foot, fc) in enumerate(zip(robot.contact_groups, state.feet, strict=True)):
            add: set[ContactElement] = set()
            anchors: dict[ContactElement, np.ndarray] = {}
            for element, fid in foot.points:
                if element in fc.active:
                    continue
                z = now[(i, element)]
                if z < 0.0 and pin.getFrameVelocity(model, data, fid, WORLD).linear[2] < 0.0:
                    z_prev = prev[(i, element)]
                    frac = min(max(z_prev / (z_prev - z), 0.0), 1.0) if z_prev > z else 1.0
                    add.add(element)
                    pos = data.oMf[fid].translation.copy()
                    pos[2] = fc.ground_height
                    anchors[element] = pos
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
            toe = 0.0 if stop is None else q[stop.q] - stop.position
            if stop is not None and Element.STOP not in fc.active and toe > 0.0 and v[stop.v] > 0.0:
                toe_prev = prev_toe[i]
                frac = min(max(toe_prev / (toe_prev - toe), 0.0), 1.0) if toe_prev < 0 else 1.0
                add.add(Element.STOP)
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
            if add:
                new_feet[i] = fc.with_active(fc.active | add, anchors)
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
        state = with_body_contacts(robot, contact0, q)  # checks the start, adds the body
        n_feet = len(robot.feet)
        n_steps = int(round(s.duration / s.dt))
        events: list[Event] = []
        buf = _Buffers()
        tau_cmd = np.zeros(len(robot.actuated_v))
        command = ControlCommand(tau_cmd)
        prev_force: dict[tuple[int, ContactElement], float] = {}
        phase_codes = {name: k for k, name in enumerate(PHASE_NAMES)}
        takeoff_time: float | None = None
        was_in_contact = feet_in_contact(robot, state)
        control_us: list[float] = []
        started = time.perf_counter()
        for k in range(n_steps + 1):
            t = k * s.dt
            if not math.isfinite(float(q.sum()) + float(v.sum())):  # NaN or inf anywhere
                raise SimulationError(f"state became non-finite at t = {t:.6f} s")
            if k % s.steps_per_tick == 0:
                if self.controller is not None:
                    tic = time.perf_counter()
                    command = self.controller.compute(
                        RobotState(q, v, state.for_controller(n_feet)), t
                    )
                    control_us.append((time.perf_counter() - tic) * 1e6)
                    tau_cmd = robot.check_torque(command.tau, name="controller tau")
            terms = compute_terms(robot, self.data, q, v, checked=True)  # checked above
            step = self._applied_forces(q, v, t, tau_cmd)
            state = self._update_sliding(v, state)
            heights = self._point_heights(state)
            prev_toe = [
                0.0 if f.stop is None else q[f.stop.q] - f.stop.position for f in robot.feet
            ]
            sliding_before = [f.sliding for f in state.feet]
            was_in_contact = feet_in_contact(robot, state)  # includes last step's touchdowns
            result, new_state, released = unilateral_dynamics(
                robot,
                self.data,
                q,
                v,
                terms,
                state,
                step.generalized,
                baumgarte=s.baumgarte,
                mu=self.mu,
                cache=self._row_cache,
            )
            self._release_events(events, released, prev_force, state, new_state, t)
            state = new_state
            cons = result.constraints
            prev_force = {
                (kd.foot, kd.element): float(result.forces[j])
                for j, kd in enumerate(cons.kinds)
                if kd.axis in ("z", "stop", "limit")
            }
            if cons.support_kinds:  # a sole's point is released on its support row's value
                prev_force.update(support_reactions(cons, result.forces))
            if was_in_contact and not feet_in_contact(robot, state):
                lifts = [e.time_s for e in events[-len(released) :] if e.kind == "liftoff"]
                t_release = max(lifts) if lifts else t  # a toe-stop release is not ground
                events.append(Event(t_release, "takeoff", "", "", "last ground contact released"))
                takeoff_time = t_release  # the latest lift-off: bounces restart the count
            self._slip_events(events, state, sliding_before, t)
            # Every step is logged: log_every thins only the saved file (SimLog.save).
            self._log_step(buf, t, q, v, tau_cmd, step, result, state, phase_codes)
            if k == n_steps:
                break
            if (
                takeoff_time is not None
                and s.stop_after_takeoff is not None
                and not feet_in_contact(robot, state)
                and t >= takeoff_time + s.stop_after_takeoff
            ):
                break
            v = v + s.dt * result.acceleration
            q_prev = q
            q = pin.integrate(robot.model, q, s.dt * v)
            feet_down = feet_in_contact(robot, state)
            v, state = self._activate(q, v, state, t + s.dt, heights, prev_toe, events, q_prev)
            if feet_down and not feet_in_contact(robot, state):  # an impact lifted the feet
                events.append(Event(t + s.dt, "takeoff", "", "", "last ground contact released"))
                takeoff_time = t + s.dt
            if s.progress and k % max(1, n_steps // 50) == 0:
                _progress(k / n_steps, time.perf_counter() - started)
        if s.progress:
            _progress(1.0, time.perf_counter() - started)
            sys.stderr.write("\n")
        wall = time.perf_counter() - started
        return self._finish_log(buf, events, phase_codes, control_us, wall, takeoff_time)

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
        prev_force: dict[tuple[int, ContactElement], float],
        state: ContactState,
        new_state: ContactState,
        t: float,
    ) -> None:
        """Record the elements released this step.

        Each at the instant its force crossed zero, interpolated between the last step and
        this one, and never before the event that engaged it.
        """
        robot, s = self.robot, self.settings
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
        state: ContactState,
        sliding_before: Sequence[bool],
        t: float,
    ) -> None:
        """Record the feet that started to slide this step."""
        robot = self.robot
        for i, fc in enumerate(state.feet):
            if fc.sliding and not sliding_before[i]:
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
    def _log_step(
        self,
        buf: _Buffers,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        tau_cmd: np.ndarray,
        step: _AppliedForces,
        result: Any,
        state: ContactState,
        phase_codes: dict[str, int],
    ) -> None:
        """Append one step's row: state, torques, every contact force in its slot, energies."""
        robot = self.robot
        n_feet = len(robot.feet)
        width, slots = self._slot_width, self._slots
        cons = result.constraints
        forces = np.zeros(width * n_feet)
        limit_forces = np.zeros(len(robot.joint_stops))
        body_forces = np.zeros(3 * len(robot.body_contacts))
        for j, kd in enumerate(cons.kinds):
            if kd.element is Element.LIMIT:
                limit_forces[kd.foot] = result.forces[j]
                continue
            if kd.foot >= n_feet:  # a body contact: world x, y, z
                axis = "xyz".index(kd.axis)
                body_forces[3 * (kd.foot - n_feet) + axis] = result.forces[j]
                direction = state.feet[kd.foot].friction_direction
                if kd.axis == "z" and direction is not None:
                    for a in (0, 1):
                        body_forces[3 * (kd.foot - n_feet) + a] = (
                            self.mu * result.forces[j] * direction[a]
                        )
                continue
            forces[slots[(kd.foot, kd.element, kd.axis)]] = result.forces[j]
            direction = state.feet[kd.foot].friction_direction
            if kd.axis == "z" and direction is not None:  # a sliding point's friction
                for axis in (0, 1):
                    slot = slots[(kd.foot, kd.element, "xy"[axis])]
                    forces[slot] = self.mu * result.forces[j] * direction[axis]
        buf.add(
            t=t,
            q=q.copy(),
            v=v.copy(),
            a=result.acceleration,
            tau_command=tau_cmd.copy(),
            tau_applied=step.tau,
            contact_forces=forces,
            limit_forces=limit_forces,
            body_forces=body_forces,
            phase_codes=np.array(
                [
                    phase_codes.setdefault(f.phase_name, len(phase_codes))
                    for f in state.feet[:n_feet]
                ]
            ),
            kinetic_energy=float(self.data.kinetic_energy),
            potential_energy=float(self.data.potential_energy),
            com=self.data.com[0].copy(),
            com_velocity=self.data.vcom[0].copy(),
            point_forces=step.external.points_world,
            generalized_external=step.external.total,
            push_world=step.push_world,
            torque_lower=step.bounds.lower,
            torque_upper=step.bounds.upper,
        )

    def _finish_log(
        self,
        buf: _Buffers,
        events: list[Event],
        phase_codes: dict[str, int],
        control_us: list[float],
        wall: float,
        takeoff_time: float | None,
    ) -> SimLog:
        """The run's :class:`SimLog`.

        The rows, the per-step quantities computed at once (power, spring energy), the events
        in time order and the run's metadata.
        """
        robot, s = self.robot, self.settings
        arrays = {name: buf.array(name) for name in buf.rows}
        # Per-step quantities that need no state of the loop are computed once, vectorized.
        arrays["power_legs"] = self.actuator.electrical_power_series(
            arrays["tau_applied"], arrays["v"]
        )
        arrays["spring_energy"] = self.forces.stored_energy_series(arrays["q"])
        arrays["power_external"] = self.forces.power_series(arrays["t"])
        arrays["point_forces"] = arrays["point_forces"].reshape(
            len(arrays["t"]), len(self.forces.point_names), 3
        )
        log = SimLog(
            **arrays,
            events=sorted(events, key=lambda e: e.time_s),
            phase_names=tuple(phase_codes),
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
        return log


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
