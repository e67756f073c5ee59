"""Take-off summary: the numbers the paper compares, computed from a run's log.

Per-joint figures (torques, speeds) are per leg motor: in the planar model a joint torque is
the sum of both legs' motors, so it is divided by two. Forces are for the whole robot (both
feet). Energies follow the paper: E_out = 1/2 m v^2 + m g h at the take-off instant (m the
robot's mass, v the CoM speed, h the CoM height gain), E_in the electrical energy of the leg
motors and the propeller up to take-off (models in :mod:`raven_wbc.core.actuators` and
:func:`raven_wbc.robots.raven.forces.propeller_power`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from raven_wbc.core.values import GRAVITY
from raven_wbc.experiments.summary import (
    feet_liftoff_times,
    first_foot_off,
    interpolate,
    started_on_the_ground,
    takeoff_instant,
)
from raven_wbc.robots.raven.model import RavenModel
from raven_wbc.sim.log import SimLog


@dataclass
class TakeoffMetrics:
    """The take-off section of a run's summary (SI units; ``_deg`` names in degrees).

    Rates at take-off are the body's world angular velocity: pitch nose-up positive (about
    -y), roll about x, yaw about z (0 in the planar model). ``feet_liftoff_s`` is when each
    foot last left the ground before the take-off instant and ``first_foot_off`` the foot
    that left first (``both`` within 1 ms). Excesses (torque envelope, joint limits) count up
    to the take-off; ``joint_limit_excess_run_deg`` over the whole run, flight included (the
    simulator's joint stops keep both at the level of their drift correction).
    ``min_normal_force_N`` is the smallest total normal force of the feet on the ground up
    to the take-off, None if no foot touched it.

    A run that does not take off (it never leaves the ground, or it starts in the air: the
    bounces of a drop are landings) reports ``took_off = false``, every take-off quantity
    (velocity, speed, direction, pitch and rates, height, energy out, efficiency, average
    acceleration) as null and the reason in ``no_takeoff_reason``; the extremes and the
    energy in then cover the whole run.
    """

    took_off: bool
    takeoff_time_s: float | None
    takeoff_velocity_mps: list[float] | None
    takeoff_speed_mps: float | None
    takeoff_direction_deg: float | None
    commanded_direction_deg: float | None
    push_com_travel_m: float | None
    takeoff_pitch_deg: float | None
    takeoff_pitch_rate_radps: float | None
    takeoff_roll_rate_radps: float | None
    takeoff_yaw_rate_radps: float | None
    takeoff_roll_deg: float | None
    feet_liftoff_s: dict[str, float | None]
    first_foot_off: str | None
    takeoff_height_m: float | None
    max_joint_speed_degps: dict[str, float]
    max_abs_torque_Nm: dict[str, float]
    torque_limit_excess_Nm: float
    joint_limit_excess_deg: float
    joint_limit_excess_run_deg: float
    min_normal_force_N: float | None
    max_friction_ratio: float
    energy_out_J: float | None
    energy_in_J: float
    efficiency: float | None
    average_acceleration_mps2: float | None
    no_takeoff_reason: str | None = None


def limit_excesses(robot: RavenModel, log: SimLog) -> tuple[np.ndarray, np.ndarray]:
    """Per logged step, how far each actuated joint is beyond its limits.

    Returns:
        (torque, angle): the commanded torque beyond the envelope (N, n_act), N m, and the
        joint angle beyond its position limits (N, n_act), deg; zero inside.
    """
    torque = np.maximum(
        0.0, np.maximum(log.tau_command - log.torque_upper, log.torque_lower - log.tau_command)
    )
    act_q = robot.actuated_q
    lo = robot.model.lowerPositionLimit[act_q]
    hi = robot.model.upperPositionLimit[act_q]
    qa = log.q[:, act_q]
    angle = np.degrees(np.maximum(0.0, np.maximum(qa - hi, lo - qa)))
    return torque, angle


def takeoff_metrics(
    robot: RavenModel,
    log: SimLog,
    *,
    min_flight: float = 0.02,
    commanded_direction_deg: float | None = None,
) -> TakeoffMetrics:
    """Compute the take-off section of a run's summary.

    The take-off instant is :func:`takeoff_instant`: lift-offs followed by a touchdown within
    ``min_flight`` seconds are bounces, not the take-off. ``takeoff_direction_deg`` is the
    achieved direction of the CoM velocity above the horizontal, reported beside the
    commanded one (None for a take-off without a push); ``push_com_travel_m`` is how far the
    CoM moved from t = 0 to the take-off.
    """
    t = log.t
    t_off_event = takeoff_instant(log, min_flight)
    took_off = t_off_event is not None
    t_off = t_off_event if t_off_event is not None else float(t[-1])
    upto = t <= t_off + 1e-12
    if not upto.any():
        upto[0] = True
    vcom = interpolate(t, log.com_velocity, t_off)
    com = interpolate(t, log.com, t_off)
    q_off = interpolate(t, log.q, t_off)
    v_off = interpolate(t, log.v, t_off)
    n = robot.leg_multiplicity
    roll = roll_rate = yaw_rate = 0.0
    if robot.kind == "planar":
        pitch, pitch_rate = float(q_off[2]), float(v_off[2])
    else:
        import pinocchio as pin

        rot = pin.Quaternion(q_off[3:7] / np.linalg.norm(q_off[3:7])).toRotationMatrix()
        pitch = math.atan2(rot[2, 0], rot[0, 0])
        omega = rot @ v_off[3:6]  # world angular velocity of the body (rad/s)
        pitch_rate = float(-omega[1])
        roll_rate, yaw_rate = float(omega[0]), float(omega[2])
        roll = math.atan2(rot[2, 1], rot[2, 2])
    liftoffs = feet_liftoff_times(log, t_off if took_off else None)
    height = float(com[2] - log.com[0][2])
    speed = float(math.hypot(vcom[0], vcom[2]))
    mass = robot.total_mass
    names = robot.actuated_names
    joint_keys = ["hip", "ankle"] if robot.kind == "planar" else names
    act_v = robot.actuated_v
    speeds = np.abs(log.v[upto][:, act_v]).max(axis=0) if upto.any() else np.zeros(len(act_v))
    torques = np.abs(log.tau_command[upto]).max(axis=0) / n
    excess_all, beyond = limit_excesses(robot, log)
    excess = float(excess_all[upto].max(initial=0.0)) / n
    limit_excess = float(beyond[upto].max(initial=0.0))  # up to the take-off, like the torque
    limit_excess_run = float(beyond.max(initial=0.0))  # the whole run (flight included)
    normal, tangential = log.foot_forces()
    codes = log.phase_codes
    flight_codes = {log.phase_names.index(p) for p in ("FLIGHT", "FLIGHT_STOP")}
    in_contact = ~np.isin(codes, list(flight_codes))
    contact_rows = in_contact.any(axis=1) & upto
    min_normal = float(normal.sum(axis=1)[contact_rows].min()) if contact_rows.any() else None
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(normal > 1e-9, tangential / normal, 0.0)
    max_ratio = float(ratio[in_contact & upto[:, None]].max(initial=0.0))
    dt = np.diff(t, prepend=t[0])
    power = log.power_in
    e_in = float(np.sum(power[upto] * dt[upto]))
    e_out = 0.5 * mass * speed**2 + mass * GRAVITY * height
    accel = speed / t_off if took_off and t_off > 0 else float("nan")
    reason = None
    if not took_off:
        reason = (
            "started in the air (its bounces are landings)"
            if not started_on_the_ground(log)
            else f"never left the ground for more than {1000 * min_flight:g} ms"
        )

    def at_takeoff(value: Any) -> Any:
        return value if took_off else None

    return TakeoffMetrics(
        took_off=took_off,
        takeoff_time_s=float(t_off) if took_off else None,
        takeoff_velocity_mps=at_takeoff([float(vcom[0]), float(vcom[2])]),
        takeoff_speed_mps=at_takeoff(speed),
        takeoff_direction_deg=at_takeoff(math.degrees(math.atan2(vcom[2], vcom[0]))),
        commanded_direction_deg=commanded_direction_deg,
        push_com_travel_m=at_takeoff(float(np.linalg.norm(com - log.com[0]))),
        takeoff_pitch_deg=at_takeoff(math.degrees(pitch)),
        takeoff_pitch_rate_radps=at_takeoff(pitch_rate),
        takeoff_roll_rate_radps=at_takeoff(roll_rate),
        takeoff_yaw_rate_radps=at_takeoff(yaw_rate),
        takeoff_roll_deg=at_takeoff(math.degrees(roll)),
        feet_liftoff_s=liftoffs,
        first_foot_off=first_foot_off(liftoffs),
        takeoff_height_m=at_takeoff(height),
        max_joint_speed_degps={
            k: float(np.degrees(s)) for k, s in zip(joint_keys, speeds, strict=True)
        },
        max_abs_torque_Nm={k: float(x) for k, x in zip(joint_keys, torques, strict=True)},
        torque_limit_excess_Nm=excess,
        joint_limit_excess_deg=limit_excess,
        joint_limit_excess_run_deg=limit_excess_run,
        min_normal_force_N=min_normal,
        max_friction_ratio=max_ratio,
        energy_out_J=at_takeoff(float(e_out)),
        energy_in_J=e_in,
        efficiency=at_takeoff(float(e_out / e_in) if e_in > 0 else float("nan")),
        average_acceleration_mps2=at_takeoff(accel),
        no_takeoff_reason=reason,
    )
