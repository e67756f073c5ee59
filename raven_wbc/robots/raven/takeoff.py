"""Take-off references shared by both controllers.

The jumping take-off (paper: take off at 2.5 m/s with zero angular velocity from 10 deg pitch)
is a small state machine evaluated at every control tick:

``PUSH``
    The CoM accelerates along the take-off direction d (angle ``angle_deg`` above the
    horizontal) with the constant acceleration a = v*^2 / (2 L) that would reach the take-off
    speed v* after the push distance L; the cross-track CoM coordinate is held; the pitch is
    held at its initial value with zero rate. Nothing fixes *when* the push ends: the limits do.
``RELEASE``
    Entered when the speed the robot would leave with if the push ended now reaches v* (or
    the push distance is used up, or the leg is straight); see
    :meth:`TakeoffReference.predicted_takeoff_speed`. First the ground is *unloaded*: for
    ``release_unload_s`` the controller still plans with the measured contact (so the
    unilateral and friction limits hold) while the CoM acceleration it asks for ramps from
    the push's reference to the free-flight acceleration, g + (thrust + aerodynamic forces) /
    m, so the ground force it plans falls inside the friction cone (to zero where the pitch
    task above it allows); the feedback of a push lagging its reference stops at once. Then
    its contact plan becomes FLIGHT. From the release on the legs are braked to a stop
    (``release_brake_s``; during the unloading the contact plan leaves the posture task
    little to do), so the toe joints rise with the body; the feet leave once the passive toes
    are back at rest -- the take-off instant is recorded by the simulator. A brake that has
    stopped the legs (5 tau after the unloading) holds them where they stopped.
``FLIGHT``
    No foot on the ground: the legs go to and hold the flight posture (held where they are, or
    stretched back along the body).
``LANDING``
    Only with a :class:`~raven_wbc.robots.raven.landing.LandingSpec` (the ``hop`` behaviour):
    the legs reach for the ground once the CoM falls, and from the first touchdown on the CoM
    is brought to rest above the landed feet (see :mod:`raven_wbc.robots.raven.landing`).

References are given for the task names of :data:`TAKEOFF_TASKS`; a controller definition may
use any subset (e.g. ``com_x`` / ``com_z`` for the paper's horizontal and vertical tasks). In 3D,
``lateral`` is the whole-body CoM's y (hold it where it started; a CoM task on axis y) and
``roll_yaw`` the body's initial roll and yaw (an ``orientation`` task on ``base``). ``lateral``
was the base frame's y until 2026-12-15: a definition that still pairs it with a
``frame_position`` task on ``base`` now gets the CoM's y as that frame's target.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from raven_wbc.controllers.base import RobotState
from raven_wbc.core.contact import ContactState, FootContact
from raven_wbc.core.feet import Element
from raven_wbc.core.forces import ExternalForceModel
from raven_wbc.core.model_pass import ModelPass
from raven_wbc.core.values import GRAVITY
from raven_wbc.exceptions import ConfigError, UnknownNameError
from raven_wbc.references.base import Reference
from raven_wbc.robots.raven.forces import toe_spring_energy
from raven_wbc.robots.raven.landing import LandingSpec, placement_posture, settle_profile
from raven_wbc.robots.raven.model import RavenModel
from raven_wbc.robots.raven.push_bound import push_reach
from raven_wbc.tasks.base import TaskReference, constant_reference

TAKEOFF_TASKS = (
    "pitch",
    "along",
    "cross",
    "com_x",
    "com_z",
    "posture",
    "hip_x",
    "hip_z",
    "angular_momentum",
    "lateral",
    "roll_yaw",
)
"""Task names a take-off reference provides references for."""
PHASES = ("PUSH", "RELEASE", "FLIGHT", "LANDING")
MAX_RELEASE_TIME_S = 0.1
"""Longest release unloading or brake time constant accepted (s): the push takes 0.14 s."""
MAX_PUSH_BOUNCE_S = 0.02
"""Longest push bounce accepted (s): the summaries take a flight of 20 ms for the take-off
(:func:`raven_wbc.experiments.summary.takeoff_instant`)."""
MAX_RELEASE_DELAY_S = 0.05
"""Longest wait for the feet to leave after a release (s); a slower one is no take-off."""
MIN_BRAKE_S = 5e-4
"""Shortest brake time constant accepted (s): the simulator's step."""
FLIGHT_POSTURES = ("hold", "stretch_back")


@dataclass(frozen=True)
class TakeoffSpec:
    """What the take-off should achieve.

    Attributes:
        speed: commanded take-off speed of the CoM (m/s); paper: 2.5.
        angle_deg: direction of the take-off velocity above the horizontal (deg). Default
            30: forward speed for the wings (2.2 m/s of the 2.5) with a climb of 1.25 m/s.
            From the crouch the hip can travel 0.197 m along 30 deg before the leg is
            straight (its distance to the toe joint grows from 0.065 m to 0.257 m).
        push_distance: L, the CoM travel over which the push would reach the speed (m).
            Default 0.17: 86 % of that stroke, the rest left for the release (the legs
            must still be bent when the feet unload). Measured on the planar model with the
            HQP: 0.16 m pushes harder and leaves faster than commanded (the toe springs'
            final kick, a slip), 0.18 m runs into the friction limit in the toe-tip phase.
        legs: ``"push"`` (jump), or ``"hold"`` (legs keep their posture: falling and
            standing take-offs).
        flight_posture: ``"hold"`` or ``"stretch_back"`` (legs folded along the body).
        stretch_back: (hip, ankle) angles of the stretched-back posture (rad).
        straight_ankle_margin: the push also ends when the ankle's flexion is this close to
            its lower limit, the straight leg (rad).
        release_unload_s: how long the release plans with the contact to unload it (s), its
            CoM acceleration ramping from the push's to free flight. A step (the 2 ms used
            until 2026-12-17) jolted the loaded toe tip: an 18 N spike and a slip.
        release_brake_s: from the release on, the legs are braked to a stop with the time
            constant tau (s): the posture reference is the joints' current angles at zero
            speed with the feed-forward acceleration -v / tau (with the posture task's kd the
            speed decays at 1 / tau + kd: 373 1/s, 2.7 ms, for 3 ms and kd = 40); 5 tau
            after the unloading the legs are held where they stopped, and the flight
            posture follows once the feet are off. Measured on the planar take-off under the
            robustness study's perturbations: driven straight to the flight posture, the
            legs kept extending on the ground for 20-30 ms while the controller planned
            flight, and the ankle springs' remaining 0.2-0.5 J went into the body
            (overshoots to 2.9 m/s, 43 of 100 runs within 5 %); braked, 60 of 100 with the
            push ending as it did. 0: no brake.
        push_bounce_s: a loss of the ground during the push that lasts less than this (s)
            is a bounce, not the take-off: the push goes on (its legs still extending bring
            the feet back down). When the toe reaches its stop the impact can lift the toe
            tip for one integration step; taken for the take-off, that step switched the
            legs to the flight posture with the tip back on the ground, and the push was
            lost (robustness study: take-offs at 2.0-2.1 m/s with good friction and full
            motors). After the release, and with ``legs = "hold"``, the feet leaving is the
            take-off at once. 0: every loss of the ground is the take-off. At most
            :data:`MAX_PUSH_BOUNCE_S`. A bounce that lasts is the flight from its start
            (:attr:`TakeoffReference.phase_times`).
    """

    speed: float = 2.5
    angle_deg: float = 30.0
    push_distance: float = 0.17
    legs: str = "push"
    flight_posture: str = "stretch_back"
    stretch_back: tuple[float, float] = (math.radians(160.0), math.radians(120.0))
    straight_ankle_margin: float = math.radians(1.0)
    release_unload_s: float = 0.005
    release_brake_s: float = 0.003
    push_bounce_s: float = 0.005

    def __post_init__(self) -> None:
        if not (self.speed >= 0 and math.isfinite(self.speed)):
            raise ConfigError(f"takeoff speed must be >= 0, got {self.speed}")
        if not -90.0 < self.angle_deg < 90.0:
            raise ConfigError(f"takeoff angle_deg must be in (-90, 90), got {self.angle_deg}")
        if not self.push_distance > 0:
            raise ConfigError(f"push_distance must be > 0, got {self.push_distance}")
        if self.legs not in ("push", "hold"):
            raise ConfigError(f"legs must be 'push' or 'hold', got {self.legs!r}")
        if not (
            math.isfinite(self.push_bounce_s) and 0.0 <= self.push_bounce_s <= MAX_PUSH_BOUNCE_S
        ):
            raise ConfigError(
                f"push_bounce_s must be in [0, {MAX_PUSH_BOUNCE_S}] s (0: none; a longer loss "
                f"of the ground is a take-off), got {self.push_bounce_s}"
            )
        for name in ("release_unload_s", "release_brake_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= MAX_RELEASE_TIME_S):
                raise ConfigError(
                    f"{name} must be in [0, {MAX_RELEASE_TIME_S}] s (0: none), got {value}"
                )
        if 0.0 < self.release_brake_s < MIN_BRAKE_S:
            raise ConfigError(
                f"release_brake_s must be 0 (no brake) or >= {MIN_BRAKE_S} s, got "
                f"{self.release_brake_s}: shorter asks the legs for an acceleration no motor gives"
            )
        if self.flight_posture not in FLIGHT_POSTURES:
            raise ConfigError(
                f"flight_posture must be one of {FLIGHT_POSTURES}, got {self.flight_posture!r}"
            )

    @property
    def direction(self) -> np.ndarray:
        """Unit take-off direction d in the world (3,)."""
        a = math.radians(self.angle_deg)
        return np.array([math.cos(a), 0.0, math.sin(a)])

    @property
    def normal(self) -> np.ndarray:
        """Unit cross-track direction n (d turned +90 deg in x-z) (3,)."""
        a = math.radians(self.angle_deg)
        return np.array([-math.sin(a), 0.0, math.cos(a)])

    @property
    def acceleration(self) -> float:
        """Push acceleration v*^2 / (2 L) (m/s^2)."""
        return self.speed**2 / (2.0 * self.push_distance)


class TakeoffReference(Reference):
    """The take-off state machine as a reference source, ``reference(t, state)``.

    Args:
        robot: the robot.
        spec: the take-off specification.
        q0: the initial configuration (holds are taken relative to it).
        forces: the external forces the controller knows (for the free-flight acceleration
            the release unloads to: thrust, wing and tail); default the robot's own.
        tasks: the task names to serve (a subset of :data:`TAKEOFF_TASKS`; default all).
        landing: land after the flight (None: fly on, the take-off alone).
    """

    phase: str = "PUSH"
    phases = PHASES

    def __init__(
        self,
        robot: RavenModel,
        spec: TakeoffSpec,
        q0: np.ndarray,
        *,
        forces: ExternalForceModel | None = None,
        tasks: Collection[str] | None = None,
        landing: LandingSpec | None = None,
    ) -> None:
        self.robot = robot
        self.spec = spec
        self.landing = landing
        self.forces = forces if forces is not None else robot.forces
        self.data = robot.model.createData()
        pin.centerOfMass(robot.model, self.data, q0)
        self.com0 = self.data.com[0].copy()
        pin.framesForwardKinematics(robot.model, self.data, q0)
        self.hip0 = self.data.oMf[robot.frame_id("base")].translation.copy()
        self.pitch0 = (
            float(q0[2])
            if robot.kind == "planar"
            else float(
                math.atan2(
                    self.data.oMf[robot.frame_id("base")].rotation[2, 0],
                    self.data.oMf[robot.frame_id("base")].rotation[0, 0],
                )
            )
        )
        rpy0 = pin.rpy.matrixToRpy(self.data.oMf[robot.frame_id("base")].rotation)
        self.roll_yaw0 = np.array([rpy0[0], rpy0[2]])
        self._act_q = robot.actuated_q
        self._act_v = robot.actuated_v
        self.posture0 = q0[self._act_q].copy()
        self.phase = "PUSH"
        self.phase_times: dict[str, float] = {"PUSH": 0.0}
        self._flight_hold: TaskReference | None = None
        self._brake_hold: TaskReference | None = None
        self._touchdown: _Touchdown | None = None
        self.touchdown_times: list[float] = []  # each landing touchdown (s): bounces land again
        self._airborne_since: float | None = None  # a push's loss of the ground (s)
        self._grounded = False  # the push has had a foot on the ground
        names = TAKEOFF_TASKS if tasks is None else tuple(tasks)
        unknown = [name for name in names if name not in TAKEOFF_TASKS]
        if unknown:
            raise UnknownNameError("take-off reference task", unknown[0], TAKEOFF_TASKS)
        self.tasks = frozenset(names)
        self._base_id = robot.frame_id("base")
        check_push_distance(robot, spec, q0)
        self._direction = spec.direction
        self._normal = spec.normal
        self._s0 = float(self._direction @ self.com0)
        self._n0 = float(self._normal @ self.com0)
        self._posture0 = constant_reference(self.posture0)
        self._landing_posture = self._posture0
        self._mass = robot.total_mass  # the model's (kg): read on every tick
        self._gravity = np.array([0.0, 0.0, -GRAVITY])  # m/s^2
        self._gravity.setflags(write=False)
        # References that never change (the 3D ones hold the initial lateral CoM, roll, yaw).
        self._on_track = _scalar_reference(self._n0, 0.0, 0.0)  # the push's cross-track
        self._fixed = {
            "pitch": constant_reference(self.pitch0),
            "angular_momentum": constant_reference(0.0),
            "lateral": constant_reference(self.com0[1]),
            "roll_yaw": constant_reference(self.roll_yaw0),
        }
        for ref in (self._posture0, self._on_track, *self._fixed.values()):
            for part in ref:
                part.setflags(write=False)  # shared by every tick's references
        if landing is not None:
            self._placement_data = robot.model.createData()
            tips = [self.data.oMf[f.toe_tip_frame].translation[2] for f in robot.feet]
            self._rest_height = (
                landing.rest_height
                if landing.rest_height is not None
                else float(self.com0[2] - np.mean(tips))
            )

    def reset(self) -> None:
        """Back to PUSH."""
        self.phase = "PUSH"
        self.phase_times = {"PUSH": 0.0}
        self._flight_hold = None
        self._brake_hold = None
        self._touchdown = None
        self._landing_posture = self._posture0
        self.touchdown_times = []
        self._airborne_since = None
        self._grounded = False

    # ------------------------------------------------------------------ phases
    def _kinematics(self, state: RobotState, model: ModelPass | None) -> pin.Data:
        """Data holding the kinematics of ``state`` (CoM position, velocity, frames).

        The controller's model pass when it is of this robot, else this reference's own.
        """
        if model is not None and model.serves(self.robot):
            return model.data
        pin.centerOfMass(self.robot.model, self.data, state.q, state.v)
        pin.updateFramePlacements(self.robot.model, self.data)
        return self.data

    def _com_velocity(self, state: RobotState, model: ModelPass | None = None) -> np.ndarray:
        """The CoM velocity (3,) at ``state`` (m/s), from ``model`` when it serves."""
        return self._kinematics(state, model).vcom[0].copy()

    def update_phase(self, t: float, state: RobotState, model: ModelPass | None = None) -> str:
        """Advance the state machine (PUSH -> RELEASE -> FLIGHT [-> LANDING]).

        The take-off's phases never go back; with a landing, a bounce (every foot off the
        ground in LANDING) returns to FLIGHT and the next touchdown to LANDING.
        :attr:`phase_times` keeps each phase's first entry (the take-off's FLIGHT, the first
        landing), :attr:`touchdown_times` every landing touchdown.

        ``model``: the controller's model pass at ``state`` (None: evaluate the model here).
        """
        spec = self.spec
        if self.phase == "FLIGHT":
            if self.landing is not None and self._supported(state):
                self._land(t, state, model)
        elif self.phase == "LANDING":
            if not state.contact.in_contact:  # a bounce: fly, and reach again once falling
                self.phase = "FLIGHT"
        elif not state.contact.in_contact:
            if not self._bouncing(t):  # a bounce that lasted: the flight began with it
                since = self._airborne_since if self.phase == "PUSH" else None
                self._enter("FLIGHT", t if since is None else since)
        elif self.phase == "PUSH" and spec.legs == "push":
            self._airborne_since, self._grounded = None, True
            data = self._kinematics(state, model)
            com, vcom = data.com[0].copy(), data.vcom[0].copy()
            travelled = float(spec.direction @ (com - self.com0))
            straight_leg = self.robot.model.lowerPositionLimit[self.robot.feet[0].ankle_q]
            straight = any(
                state.q[f.ankle_q] <= straight_leg + spec.straight_ankle_margin
                for f in self.robot.feet
            )
            if (
                travelled >= spec.push_distance
                or straight
                or self._predicted_speed(t, state, vcom, model) >= spec.speed
            ):
                self._enter("RELEASE", t)
        return self.phase

    def predicted_takeoff_speed(
        self, t: float, state: RobotState, model: ModelPass | None = None
    ) -> float:
        """The CoM speed the robot will leave with if the push ends now (m/s).

        At the release the legs stop extending, but the passive toes cannot: a toe spring
        still deflected by the ground keeps its tip down until the toe is back at rest, and
        releases its energy E through the tip into the body on the way (measured: 2.46 ->
        2.64 m/s with the toes at their stop). Until then, for the time T the braked legs take
        to lift the toe joints by the toe's remaining deflection (:meth:`release_delay`), the
        CoM flies free with the acceleration a_free (gravity, thrust, wing and tail), so

        .. math:: v_{to} = \\sqrt{|v + a_{free} T|^2 + 2 E / m}.

        0 when the CoM rises too slowly for the feet to leave (:meth:`release_delay`).
        ``model``: the controller's model pass at ``state`` (None: evaluate the model here).
        """
        return self._predicted_speed(t, state, self._com_velocity(state, model), model)

    def _predicted_speed(
        self, t: float, state: RobotState, vcom: np.ndarray, model: ModelPass | None
    ) -> float:
        """:meth:`predicted_takeoff_speed` with the CoM velocity ``vcom`` (3,) known."""
        delay = self.release_delay(state, vcom)
        if delay is None:
            return 0.0
        v = vcom + self.free_flight_acceleration(t, state, model) * delay
        return math.sqrt(float(v @ v) + self._toe_term(state))

    def _toe_term(self, state: RobotState) -> float:
        """2 E / m of the toe springs of the feet on the ground (m^2/s^2)."""
        energy = sum(
            toe_spring_energy(self.robot, state.q, f)
            for f, fc in zip(self.robot.feet, state.contact.feet, strict=True)
            if fc.active
        )
        return 2.0 * energy / self._mass

    def release_delay(self, state: RobotState, vcom: np.ndarray) -> float | None:
        """Time (s) from the release to the feet leaving, with the legs braked at once.

        A toe tip on the ground leaves when its toe is back at its spring's rest: the toe
        joint must first rise by the height h by which the tip of the toe at rest would lie
        below the tip now. With the legs braked it rises with the CoM's vertical speed v_z, so
        T = h / v_z: 0 when no tip is down, None when it would exceed
        :data:`MAX_RELEASE_DELAY_S` (the CoM rising too slowly, or not at all, for the feet
        to leave). The speed is taken constant: the tip leaves before its toe is fully back
        at rest (measured on the nominal take-off: 11 ms after the release, 16 ms predicted),
        which more than offsets the deceleration under gravity.
        """
        rest = state.q.copy()
        down = [f for f, fc in zip(self.robot.feet, state.contact.feet, strict=True) if fc.active]
        if not down:
            return 0.0
        model, data = self.robot.model, self.data
        pin.framesForwardKinematics(model, data, state.q)
        now = [data.oMf[f.toe_tip_frame].translation[2] for f in down]
        for f in down:
            rest[f.toe_q] = 0.0
        pin.framesForwardKinematics(model, data, rest)
        height = max(
            z - data.oMf[f.toe_tip_frame].translation[2] for f, z in zip(down, now, strict=True)
        )
        if height <= 0.0:
            return 0.0
        rise = float(vcom[2])
        if rise * MAX_RELEASE_DELAY_S <= height:
            return None  # too slow to be a take-off: the push must go on
        return height / rise

    def _bouncing(self, t: float) -> bool:
        """True while a push's loss of the ground at ``t`` is a bounce (see push_bounce_s).

        Only a push that has had a foot on the ground bounces: a run that starts in the air
        flies at once.
        """
        if (
            self.phase != "PUSH"
            or self.spec.legs != "push"
            or self.spec.push_bounce_s <= 0
            or not self._grounded
        ):
            return False
        if self._airborne_since is None:
            self._airborne_since = t
        return t - self._airborne_since < self.spec.push_bounce_s - 1e-9

    def _enter(self, phase: str, t: float) -> None:
        self.phase = phase
        self.phase_times.setdefault(phase, t)

    def _supported(self, state: RobotState) -> bool:
        """True when a foot can carry the body: its toe joint point down, or its toe stopped.

        A toe tip alone on the ground is held by the light toe's spring only (a few N): the
        legs keep reaching until the foot is down.
        """
        return any(
            foot.toe_joint_element in fc.active or Element.STOP in fc.active
            for foot, fc in zip(self.robot.feet, state.contact.feet, strict=True)
        )

    def _land(self, t: float, state: RobotState, model: ModelPass | None) -> None:
        """Enter LANDING at a touchdown: the CoM's path to rest starts here.

        A later touchdown (after a bounce) starts the path again from there.
        """
        self.touchdown_times.append(t)
        data = self._kinematics(state, model)
        feet = list(zip(self.robot.feet, state.contact.feet, strict=True))
        # The feet on the ground (a foot on its toe stop alone keeps the ground it left).
        down = [p for p in feet if p[1].touching] or [p for p in feet if p[1].active]
        middles = [
            0.5 * (data.oMf[f.points[0][1]].translation + data.oMf[f.toe_tip_frame].translation)
            for f, _ in down
        ]
        rest = np.mean(middles, axis=0)
        rest[2] = float(np.mean([fc.ground_height for _, fc in down])) + self._rest_height
        com = data.com[0].copy()
        self._touchdown = _Touchdown(
            t, com - rest, data.vcom[0].copy(), rest, data.oMf[self._base_id].translation - com
        )
        self._enter("LANDING", t)

    def _unloading_acceleration(
        self, t: float, state: RobotState, model: ModelPass | None
    ) -> np.ndarray:
        """The CoM acceleration the release asks for (3,) (m/s^2).

        During the unloading a ramp from the push's acceleration to free flight, then none
        (the CoM flies).
        """
        if not self._unloading(t):
            return np.zeros(3)
        free = self.free_flight_acceleration(t, state, model)
        if self.spec.legs != "push" or self.spec.release_unload_s <= 0:
            return free
        start = self.phase_times["RELEASE"]
        left = 1.0 - (t - start) / self.spec.release_unload_s
        push = self._direction * self._push_profile(start)[2]
        return free + (push - free) * max(left, 0.0)

    def _push_profile(self, t: float) -> tuple[float, float, float]:
        """(travel (m), speed (m/s), acceleration (m/s^2)) of the push's reference along d.

        The constant acceleration a = v*^2 / (2 L) until v*, then v* held.
        """
        spec = self.spec
        a = spec.acceleration
        t_end = spec.speed / a if a > 0 else 0.0
        tt = min(t, t_end)
        return 0.5 * a * tt**2 + spec.speed * (t - tt), a * tt, a if t < t_end else 0.0

    def _unloading(self, t: float) -> bool:
        """True during the release's first part, while the ground is being unloaded."""
        start = self.phase_times.get("RELEASE")
        return (
            self.phase == "RELEASE"
            and start is not None
            and t < start + self.spec.release_unload_s - 1e-9
        )

    def contact_plan(self, t: float, state: RobotState) -> ContactState | None:
        """The contact state the controller should plan with (None: the measured one)."""
        if self.phase == "RELEASE" and not self._unloading(t):
            return ContactState(tuple(FootContact() for _ in state.contact.feet))
        return None

    def free_flight_acceleration(
        self, t: float, state: RobotState, model: ModelPass | None = None
    ) -> np.ndarray:
        """CoM acceleration (3,) with no ground force: g + (the point forces) / m (m/s^2).

        The point forces: thrust, wing, tail and the legs' drag (the force model's named
        point forces).

        The point forces are read from ``model`` (the controller's model pass at ``state``)
        when it evaluated this reference's force model, else evaluated here.
        """
        if model is not None and model.serves(self.robot, self.forces):
            points = model.external.points_world
        else:
            pin_model, data = self.robot.model, self.data
            pin.forwardKinematics(pin_model, data, state.q, state.v)
            pin.computeJointJacobians(pin_model, data, state.q)
            pin.updateFramePlacements(pin_model, data)
            points = self.forces.compute(data, state.q, t).points_world
        return self._gravity + points.sum(axis=0) / self._mass

    # ------------------------------------------------------------------ references
    def _flight_posture(self, state: RobotState) -> TaskReference:
        """The posture reference in flight: stretched back, or held where the flight began."""
        if self._flight_hold is None:
            target = (
                np.tile(np.array(self.spec.stretch_back), len(self.robot.feet))
                if self.spec.flight_posture == "stretch_back"
                else state.q[self._act_q].copy()
            )
            self._flight_hold = constant_reference(target)
        return self._flight_hold

    def __call__(self, t: float, state: RobotState) -> dict[str, TaskReference]:
        """References at ``t`` for the tasks of :data:`TAKEOFF_TASKS` this reference serves.

        Only the tasks named in ``tasks`` (all of :data:`TAKEOFF_TASKS` by default) get a
        reference.
        """
        return self.references(t, state, None)

    def references(
        self, t: float, state: RobotState, model: ModelPass | None = None
    ) -> dict[str, TaskReference]:
        """:meth:`__call__` reading the controller's model pass ``model`` at ``state``.

        The CoM, frame placements and external forces come from the pass instead of a new
        evaluation of the model (None: evaluated here).
        """
        phase = self.update_phase(t, state, model)
        spec = self.spec
        d, n = self._direction, self._normal
        wanted = self.tasks
        refs: dict[str, TaskReference] = {}
        fixed = self._fixed
        for name in fixed.keys() & wanted:
            refs[name] = fixed[name]
        if phase == "LANDING":
            self._landing_references(refs, t)
        elif phase == "PUSH" and spec.legs == "push":
            self._moving(refs, *self._push_profile(t))
            if "posture" in wanted:
                refs["posture"] = self._posture0
        elif phase == "PUSH":  # legs hold: keep the initial CoM and posture
            self._moving(refs, 0.0, 0.0, 0.0)
            if "posture" in wanted:
                refs["posture"] = self._posture0
        else:  # RELEASE and FLIGHT: the CoM flies free; legs held, then to flight posture
            data = self._kinematics(state, model) if wanted & _MOVING_TASKS else self.data
            if wanted & _COM_TASKS:
                com, vcom = data.com[0].copy(), data.vcom[0].copy()
                free = self._unloading_acceleration(t, state, model)
                values = {
                    "along": (d @ com, d @ vcom, d @ free),
                    "cross": (n @ com, n @ vcom, n @ free),
                    "com_x": (com[0], vcom[0], free[0]),
                    "com_z": (com[2], vcom[2], free[2]),
                }
                for name in values.keys() & wanted:
                    refs[name] = _scalar_reference(*values[name])
            if wanted & _HIP_TASKS:
                hip = data.oMf[self._base_id].translation
                if "hip_x" in wanted:
                    refs["hip_x"] = _scalar_reference(hip[0], 0.0, 0.0)
                if "hip_z" in wanted:
                    refs["hip_z"] = _scalar_reference(hip[2], 0.0, 0.0)
            if "posture" in wanted:
                # After a bounce as after the take-off: the flight posture while the CoM
                # rises, the legs reaching once it falls (reaching at once, tried, flipped
                # the height jump onto its back: 163 deg against 72 deg of pitch change).
                if phase == "FLIGHT" and self.landing is not None and self._falling(state, model):
                    refs["posture"] = self._reaching_posture(state, model)
                else:
                    refs["posture"] = self._release_posture(t, phase, state)
        return refs

    def _reaching_posture(self, state: RobotState, model: ModelPass | None) -> TaskReference:
        """The legs' reference while they reach for the ground (the landing's posture)."""
        landing = self.landing
        assert landing is not None
        if landing.posture is not None:
            legs = landing.posture
        else:
            speed = float(self._kinematics(state, model).vcom[0][0])
            legs = placement_posture(self.robot, self._placement_data, state.q, speed)
        self._landing_posture = constant_reference(np.tile(np.array(legs), len(self.robot.feet)))
        return self._landing_posture

    def _falling(self, state: RobotState, model: ModelPass | None) -> bool:
        """True once the CoM moves down (the legs then reach for the ground)."""
        return float(self._kinematics(state, model).vcom[0][2]) < 0.0

    def _landing_references(self, refs: dict[str, TaskReference], t: float) -> None:
        """References after the touchdown: the CoM's path to rest, the landing posture."""
        td = self._touchdown
        assert td is not None and self.landing is not None
        e, de, dde = settle_profile(td.offset, td.velocity, self.landing.settle_s, t - td.t)
        com = td.rest + e
        d, n, wanted = self._direction, self._normal, self.tasks
        values = {
            "along": (d @ com, d @ de, d @ dde),
            "cross": (n @ com, n @ de, n @ dde),
            "com_x": (com[0], de[0], dde[0]),
            "com_z": (com[2], de[2], dde[2]),
            "hip_x": (com[0] + td.hip_offset[0], de[0], dde[0]),
            "hip_z": (com[2] + td.hip_offset[2], de[2], dde[2]),
        }
        for name in values.keys() & wanted:
            refs[name] = _scalar_reference(*values[name])
        if "lateral" in wanted:
            refs["lateral"] = _scalar_reference(com[1], de[1], dde[1])
        if "posture" in wanted:
            refs["posture"] = self._landing_posture

    def _release_posture(self, t: float, phase: str, state: RobotState) -> TaskReference:
        """The posture reference once the push is over: brake the legs, then fly."""
        spec = self.spec
        if spec.legs != "push":
            return self._posture0
        if phase == "RELEASE" and spec.release_brake_s > 0:
            start = self.phase_times["RELEASE"]
            if t >= start + spec.release_unload_s + 5.0 * spec.release_brake_s:
                if self._brake_hold is None:  # stopped: hold the legs where they are
                    self._brake_hold = constant_reference(state.q[self._act_q].copy())
                return self._brake_hold
            speed = state.v[self._act_v]
            return TaskReference(
                state.q[self._act_q].copy(), np.zeros_like(speed), -speed / spec.release_brake_s
            )
        return self._flight_posture(state)

    def _moving(
        self, refs: dict[str, TaskReference], travel: float, vel: float, acc: float
    ) -> None:
        """CoM and hip references displaced by ``travel`` (m) along d, with its rates."""
        d, wanted = self._direction, self.tasks
        if "along" in wanted:
            refs["along"] = _scalar_reference(self._s0 + travel, vel, acc)
        if "cross" in wanted:
            refs["cross"] = self._on_track
        for name, start, axis in (
            ("com_x", self.com0, 0),
            ("com_z", self.com0, 2),
            ("hip_x", self.hip0, 0),
            ("hip_z", self.hip0, 2),
        ):
            if name in wanted:
                refs[name] = _scalar_reference(
                    start[axis] + d[axis] * travel, d[axis] * vel, d[axis] * acc
                )


def check_push_distance(robot: RavenModel, spec: TakeoffSpec, q0: np.ndarray) -> None:
    """Refuse a push longer than the hip can travel along its direction from ``q0``.

    Raises:
        ConfigError: ``spec.push_distance`` exceeds :func:`push_reach` (legs that push only).
    """
    if spec.legs != "push":
        return
    reach = push_reach(robot, q0, spec.direction)
    if spec.push_distance > reach:
        raise ConfigError(
            f"push_distance_m {spec.push_distance:g} exceeds what the leg can travel along "
            f"{spec.angle_deg:g} deg from this start: the hip reaches {reach:.3f} m before "
            "the leg is straight"
        )


@dataclass(frozen=True)
class _Touchdown:
    """Where the landing's path to rest starts (world frame).

    Attributes:
        t: touchdown time (s).
        offset: the CoM's offset from the rest point (m).
        velocity: the CoM's velocity (m/s).
        rest: the rest point (m).
        hip_offset: the hip from the CoM (m), kept on the way to rest.
    """

    t: float
    offset: np.ndarray
    velocity: np.ndarray
    rest: np.ndarray
    hip_offset: np.ndarray


_COM_TASKS = frozenset({"along", "cross", "com_x", "com_z"})
_HIP_TASKS = frozenset({"hip_x", "hip_z"})
_MOVING_TASKS = _COM_TASKS | _HIP_TASKS


def _scalar_reference(position: float, velocity: float, acceleration: float) -> TaskReference:
    """A one-dimensional reference (m, m/s, m/s^2 or rad, rad/s, rad/s^2)."""
    return TaskReference(
        np.array([position], dtype=float),
        np.array([velocity], dtype=float),
        np.array([acceleration], dtype=float),
    )
