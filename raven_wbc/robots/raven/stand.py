"""Standing on the passive toes (``behaviour = "stand"``): the stance LQR feeding the HQP.

:class:`StanceReference` serves the tasks ``posture`` (the hip and ankle) and ``pitch`` (and
the rest's CoM, ``com_x`` and ``com_z``, which the cascade stands with). With the foot flat
on the ground the posture's reference is the stance LQR's
(:mod:`raven_wbc.robots.raven.stance_lqr`): position and velocity the measured ones (so the
task's PD adds nothing) and, as its feed-forward acceleration, u = -K x. At the top of the
HQP's stack the posture task then uses both motors, and the HQP turns u into torques through
the true dynamics within its limits; where a limit binds (a toe point's normal force at
zero, friction, torque) the task is followed as closely as the limits allow. With the foot
not flat (a toe point lifted) the posture is held at the rest's angles by the task's own PD
and the LQR takes over again once the foot is back down.

:class:`StandMetrics` is the summary's section: how far the CoM strayed from the rest, how
the run ended, whether the foot stayed flat, and the limits.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from raven_wbc.controllers.base import RobotState
from raven_wbc.core.contact import ContactState, Phase
from raven_wbc.core.forces import ExternalForceModel
from raven_wbc.core.values import finite_number
from raven_wbc.exceptions import ConfigError, ModelError
from raven_wbc.references.base import Reference
from raven_wbc.robots.raven.model import RavenModel, planar_twin
from raven_wbc.robots.raven.stance_lqr import (
    INPUT_WEIGHT,
    PITCH_WEIGHT,
    STATE_WEIGHTS,
    StanceLqr,
    check_state_weights,
    flat_foot_configuration,
    rest_stance,
    stance_lqr,
)
from raven_wbc.robots.raven.summary import limit_excesses
from raven_wbc.sim.log import SimLog
from raven_wbc.tasks.base import TaskReference, constant_reference

STAND_TASKS = ("posture", "pitch", "com_x", "com_z")
"""Task names :class:`StanceReference` provides references for: ``com_x`` and ``com_z`` hold
the rest's CoM (the cascade's tasks: it stands its own way, with no LQR)."""
BALANCE_MODES = ("lqr", "hold")
"""What :class:`StanceReference` feeds the posture task with (see :class:`StandSpec`)."""


@dataclass(frozen=True)
class StandSpec:
    """How RAVEN stands.

    Attributes:
        support_fraction: where the CoM rests along the foot, 0 at the toe joint point, 1 at
            the toe tip. The paper's crouch has it at 0.89: so near the tip that a forward
            push of a few hundredths of a m/s tips it over the tip; 0.8 (the default) is the
            smallest the tail tip clears the ground with at the paper's 10 deg pitch (0.7
            puts it 3.5 mm under).
        rest_pitch: the body pitch at rest (rad, nose up); None: the start's. Nose up lowers
            the tail: at the paper's 10 deg and a support fraction of 0.8 the tail tip clears
            the ground by 1.1 mm, so the slightest nose-up sway sets it down; the default 5
            deg gives it 2.1 cm.
        state_weights: the LQR's Q diagonal: the hip, ankle and toe angle errors (1/rad^2,
            each > 0), then their rates (s^2/rad^2, each >= 0).
        input_weight: the LQR's R = r I on the actuated accelerations (s^4/rad^2).
        pitch_weight: the pitch error's weight added to Q (1/rad^2).
        rest_speed: the CoM speed below which the robot counts as at rest (m/s).
        balance: ``"lqr"`` (the stance LQR's accelerations on a flat foot) or ``"hold"``
            (the rest's joint angles held by the posture task's PD throughout: the baseline
            the LQR is compared with).
    """

    support_fraction: float = 0.8
    rest_pitch: float | None = math.radians(5.0)
    state_weights: tuple[float, ...] = STATE_WEIGHTS
    input_weight: float = INPUT_WEIGHT
    pitch_weight: float = PITCH_WEIGHT
    rest_speed: float = 0.01
    balance: str = "lqr"

    def __post_init__(self) -> None:
        if self.balance not in BALANCE_MODES:
            raise ConfigError(
                f"[stand] balance must be one of {list(BALANCE_MODES)}, got {self.balance!r}"
            )
        if not (finite_number(self.support_fraction) and 0.05 <= self.support_fraction <= 0.95):
            raise ConfigError(
                f"[stand] support_fraction must be in [0.05, 0.95], got {self.support_fraction}"
            )
        if self.rest_pitch is not None and not (
            finite_number(self.rest_pitch) and abs(self.rest_pitch) < math.pi / 2
        ):
            raise ConfigError(
                "[stand] rest_pitch_deg must be within +-90 deg, got "
                + (
                    f"{math.degrees(self.rest_pitch)}"
                    if isinstance(self.rest_pitch, float | int)
                    else repr(self.rest_pitch)
                )
            )
        try:
            check_state_weights(self.state_weights)
        except ConfigError as exc:
            raise ConfigError(f"[stand] {exc}") from None
        if not (finite_number(self.input_weight) and self.input_weight > 0):
            raise ConfigError(f"[stand] input_weight must be > 0, got {self.input_weight}")
        if not (finite_number(self.pitch_weight) and self.pitch_weight >= 0):
            raise ConfigError(f"[stand] pitch_weight must be >= 0, got {self.pitch_weight}")
        if not (finite_number(self.rest_speed) and self.rest_speed > 0):
            raise ConfigError(f"[stand] rest_speed_mps must be > 0, got {self.rest_speed}")


class StanceReference(Reference):
    """The stance LQR's accelerations as the posture task's reference (see the module).

    Args:
        robot: planar RAVEN, or 3D RAVEN on its footprints.
        spec: the stand's options.
        q0: the start: the rest keeps its foot's place, laid flat on the ground below
            (:func:`~raven_wbc.robots.raven.stance_lqr.flat_foot_configuration`), and, if
            the spec gives no rest pitch, its pitch.
        forces: the external forces (springs) the LQR is designed with.
        tasks: the task names asked for (a subset of :data:`STAND_TASKS`).

    The 3D model stands the same way on its footprints (``footprint=True``): the stance
    is designed on the planar model of the same parameters (both legs alike: the planar
    model's merged leg), and each leg follows the LQR with its own hip, ankle and toe state;
    both soles flat lock the sideways motion. On the paper's line feet the 3D model sways
    sideways with nothing to hold it: refused.

    Raises:
        ConfigError: a 3D model on line feet or with its CoM off the centre line, or a task
            this reference does not serve.
        StateError: ``q0`` malformed.
        ControlDesignError: no rest stance or no stabilizing gain.
    """

    phase = "STAND"
    phases = ("STAND",)

    def __init__(
        self,
        robot: RavenModel,
        spec: StandSpec,
        q0: np.ndarray,
        *,
        forces: ExternalForceModel,
        tasks: Collection[str] = STAND_TASKS,
    ) -> None:
        unknown = sorted(set(tasks) - set(STAND_TASKS))
        if unknown:
            raise ConfigError(
                f"the stand reference serves the tasks {list(STAND_TASKS)}; not {unknown}"
            )
        self.robot = robot
        self.spec = spec
        self.design_robot = design_robot(robot)
        q0 = robot.check_configuration(q0, name="q0")
        if self.design_robot is not robot:
            # The design reads the springs alone: the planar model's, of the same parameters.
            forces = self.design_robot.external_force_model()
            q0 = sagittal_configuration(robot, q0)
        # The rest keeps the start's foot where it is over the ground, flat (a drop's start
        # lands into it: the rest's joint angles do not depend on where the foot is).
        planar = self.design_robot
        start = flat_foot_configuration(planar, q0)
        self.rest = rest_stance(planar, forces, start, spec.support_fraction, spec.rest_pitch)
        self.lqr: StanceLqr = stance_lqr(
            planar, forces, self.rest, spec.state_weights, spec.input_weight, spec.pitch_weight
        )
        self.tasks = tuple(tasks)
        self._act_q = robot.actuated_q
        self._act_v = robot.actuated_v
        # Each leg's (hip, ankle, toe) in q and v: the LQR's joints, leg by leg; its
        # accelerations go to the posture task's joints in the feet's order.
        self._legs = [
            (np.array([f.hip_q, f.ankle_q, f.toe_q]), np.array([f.hip_v, f.ankle_v, f.toe_v]))
            for f in robot.feet
        ]
        legs_v = [i for f in robot.feet for i in (f.hip_v, f.ankle_v)]
        if list(self._act_v) != legs_v:
            raise ModelError(
                f"the actuated joints' rates {list(self._act_v)} are not the feet's hip and "
                f"ankle in order {legs_v}: the LQR's accelerations would go to other joints"
            )
        com = pin.centerOfMass(planar.model, planar.model.createData(), self.rest)
        self._hold = {
            "posture": constant_reference(np.tile(self.rest[3:5], len(robot.feet))),
            "pitch": constant_reference(float(self.rest[2])),
            "com_x": constant_reference(float(com[0])),
            "com_z": constant_reference(float(com[2])),
        }

    def __call__(self, t: float, state: RobotState) -> dict[str, TaskReference]:
        """The posture's LQR acceleration on a flat foot, the rest's angles otherwise."""
        out = {name: self._hold[name] for name in self.tasks}
        # FLAT only: on FLAT_STOP the toe rests on its stop, not the free toe of the LQR's
        # model (the rest's 22 deg is far from the 50 deg stop); the angles are held there.
        flat = all(fc.phase_name == Phase.FLAT.value for fc in state.contact.feet)
        if "posture" in out and flat and self.spec.balance == "lqr":
            q, v = state.q, state.v
            out["posture"] = TaskReference(
                q[self._act_q].copy(), v[self._act_v].copy(), self.acceleration(q, v)
            )
        return out

    def acceleration(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The LQR's hip and ankle accelerations (rad/s^2), each leg on its own state."""
        if self.design_robot is self.robot:
            return self.lqr.acceleration(q, v)
        q_leg, v_leg = self.rest.copy(), np.zeros(self.design_robot.nv)
        out = []
        for iq, iv in self._legs:
            q_leg[3:6], v_leg[3:6] = q[iq], v[iv]
            out.append(self.lqr.acceleration(q_leg, v_leg))
        return np.concatenate(out)

    def contact_plan(self, t: float, state: RobotState) -> ContactState | None:
        """Plan with the measured contact."""
        return None


def design_robot(robot: RavenModel) -> RavenModel:
    """The model a stance is designed on: the planar one (of the 3D model's parameters).

    Raises:
        ConfigError: the 3D model on the paper's line feet (a sideways sway nothing holds),
            or with its body's CoM off the centre line (the legs' loads no longer alike).
    """
    if robot.kind == "planar":
        return robot
    if not robot.footprint:
        raise ConfigError(
            "the 3D model stands on its feet's footprints only ([robot] footprint = true): "
            "on the paper's line feet it sways sideways with nothing to hold it"
        )
    lateral = robot.params.body.com_from_hip[1]
    if lateral != 0.0:
        raise ConfigError(
            f"the 3D stance is designed on the planar model, both legs alike: the body's CoM "
            f"must be on the centre line, got {lateral} m sideways (measured: 1 mm already "
            "lifts the outer toes, the legs' loads no longer alike)"
        )
    return planar_twin(robot)


def sagittal_configuration(robot: RavenModel, q: np.ndarray) -> np.ndarray:
    """The planar configuration (x, z, pitch, hip, ankle, toe) of a 3D one.

    The base's sagittal pose and the first leg's angles (a planar one is returned as it is).
    """
    if robot.kind == "planar":
        return np.asarray(q, dtype=float).copy()
    rotation = pin.Quaternion(np.asarray(q[3:7], dtype=float)).toRotationMatrix()
    pitch = math.atan2(rotation[2, 0], math.hypot(rotation[0, 0], rotation[1, 0]))  # any yaw
    foot = robot.feet[0]
    return np.array([q[0], q[2], pitch, q[foot.hip_q], q[foot.ankle_q], q[foot.toe_q]])


@dataclass
class StandMetrics:
    """The stand section of a summary (SI units; CoM offsets horizontal, along x).

    Attributes:
        rest_com_x_m: the rest stance's CoM x (m).
        closed_loop_poles: the LQR's closed-loop poles, [real, imaginary] (1/s).
        largest_deviation_time_s: when that largest distance was reached (s).
        max_com_deviation_m: largest distance of the CoM from its rest place over the foot,
            |(CoM x - toe tip x) - (the same at rest)|, over the run (a foot that slides or
            lands elsewhere carries the rest place with it).
        final_com_error_m: the same at the end.
        final_com_speed_mps: CoM speed at the end.
        at_rest: the run ends with the CoM speed below the rest speed.
        disturbed_until_s: the end of the last disturbance (:func:`disturbance_end`): the
            last push's end or the landing, whichever is later (0: neither; inf: a run that
            ends in the air).
        time_to_rest_s: from then until the CoM speed stays below the rest speed to the end
            (s), for at least :data:`REST_HOLD_S`; None if it never does. Without a push or
            a landing it counts from the start (the move to the rest itself).
        foot_stayed_flat: every foot's points on the ground at every step (FLAT, or FLAT_STOP:
            the toe on its stop).
        ground_left: some step had no foot point on the ground.
        body_touched: a body point (tail, nose, fin) touched the ground.
        final_pitch_deg: body pitch at the end (nose up positive).
        torque_limit_excess_Nm: largest commanded torque beyond the envelope.
        joint_limit_excess_deg: largest joint angle beyond its limits.
    """

    rest_com_x_m: float
    closed_loop_poles: list[list[float]]
    largest_deviation_time_s: float
    max_com_deviation_m: float
    final_com_error_m: float
    final_com_speed_mps: float
    at_rest: bool
    disturbed_until_s: float
    time_to_rest_s: float | None
    foot_stayed_flat: bool
    ground_left: bool
    body_touched: bool
    final_pitch_deg: float
    torque_limit_excess_Nm: float
    joint_limit_excess_deg: float


REST_HOLD_S = 0.1
"""s: a run counts as come to rest only if it stays below the rest speed this long, to its
end."""


def airborne_steps(log: SimLog) -> np.ndarray:
    """Per logged step, True where no foot point touches the ground (every foot FLIGHT)."""
    flying = [np.array([p.startswith("FLIGHT") for p in log.phases(k)]) for k in range(log.n_feet)]
    return np.logical_and.reduce(flying)


def disturbance_end(log: SimLog) -> float:
    """The end of a stand's last disturbance (s): its last push, or its landing.

    The landing is the first touchdown after the last step with no foot point on the ground
    (:func:`airborne_steps`; later touchdowns, such as the toe joint point as the foot rolls
    flat, are part of it);
    a push ends at the logged instant after the last one it acts on. 0 for neither.
    """
    pushed = np.nonzero(np.abs(log.push_world).max(axis=1) > 0.0)[0]
    last_push = 0.0
    if pushed.size:  # the next logged instant (a thinned log's rows are further apart)
        last_push = float(log.t[min(pushed[-1] + 1, len(log) - 1)])
    airborne = np.nonzero(airborne_steps(log))[0]
    landing = 0.0
    if airborne.size:
        after = float(log.t[airborne[-1]])
        later = [e.time_s for e in log.events_of("touchdown") if e.time_s >= after]
        landing = min(later) if later else math.inf
    return max(last_push, landing)


def stand_metrics(robot: RavenModel, log: SimLog, spec: StandSpec) -> StandMetrics:
    """The :class:`StandMetrics` of a stand's log.

    The rest and the gain are designed again from the log's start (the springs alone: what
    :class:`StanceReference` designs with), so the section needs nothing but the log.
    """
    reference = StanceReference(robot, spec, log.q[0], forces=robot.external_force_model())
    rest, planar = reference.rest, reference.design_robot
    poles = [[float(p.real), float(p.imag)] for p in reference.lqr.design.closed_loop_poles]
    design = planar.model.createData()  # the rest is the planar model's (3D: both legs so)
    rest_x = float(pin.centerOfMass(planar.model, design, rest)[0])
    pin.framesForwardKinematics(planar.model, design, rest)
    rest_tip = float(design.oMf[planar.feet[0].toe_tip_frame].translation[0])
    rest_ahead = rest_x - rest_tip  # CoM ahead of the tip
    data = robot.model.createData()
    tip_frame = robot.feet[0].toe_tip_frame
    tips = np.empty(len(log))
    for i, q in enumerate(log.q):
        pin.framesForwardKinematics(robot.model, data, q)
        tips[i] = data.oMf[tip_frame].translation[0]
    deviation = np.abs(log.com[:, 0] - tips - rest_ahead)
    feet = range(len(robot.feet))
    speed = float(np.linalg.norm(log.com_velocity[-1]))
    disturbed = disturbance_end(log)
    # At rest for good: still below the rest speed for REST_HOLD_S to the end of the run.
    to_rest = log.time_to_rest(disturbed, spec.rest_speed, REST_HOLD_S)
    body = np.abs(log.body_forces).max(initial=0.0)
    excess, beyond = limit_excesses(robot, log)
    return StandMetrics(
        rest_com_x_m=rest_x,
        closed_loop_poles=poles,
        largest_deviation_time_s=float(log.t[int(np.argmax(deviation))]),
        max_com_deviation_m=float(deviation.max()),
        final_com_error_m=float(deviation[-1]),
        final_com_speed_mps=speed,
        at_rest=speed < spec.rest_speed,
        disturbed_until_s=disturbed,
        time_to_rest_s=to_rest,
        foot_stayed_flat=all(
            p in (Phase.FLAT.value, Phase.FLAT_STOP.value) for k in feet for p in log.phases(k)
        ),
        ground_left=bool(airborne_steps(log).any()),
        body_touched=bool(body > 0.0),
        final_pitch_deg=float(math.degrees(sagittal_configuration(robot, log.q[-1])[2])),
        torque_limit_excess_Nm=float(excess.max(initial=0.0)),
        joint_limit_excess_deg=float(beyond.max(initial=0.0)),
    )
