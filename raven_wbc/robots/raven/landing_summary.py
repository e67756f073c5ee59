"""The landing section of a hop's summary, computed from the run's log.

Heights are the CoM's (m above its height at t = 0), distances are horizontal along x. A
foot's *middle* is the midpoint of its toe joint point and toe tip, the support the planar
robot balances on; a foot's landing position is its middle at the end of the run. Limits
(torque envelope, joint limits) and slips count from the take-off to the end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from raven_wbc.core.values import GRAVITY
from raven_wbc.experiments.summary import base_tilts, feet_on_ground, started_on_the_ground
from raven_wbc.robots.raven.model import RavenModel
from raven_wbc.robots.raven.summary import limit_excesses
from raven_wbc.sim.log import SimLog


@dataclass
class LandingMetrics:
    """How a hop or a jump landed (SI units; ``_deg`` names in degrees).

    Attributes:
        landed: a foot touched the ground after the take-off (or, for a run that starts in
            the air, at all).
        touchdown_time_s: the first touchdown of a foot after the take-off (s), a graze
            included; the flight time, the time to rest and the slips count from it. The
            capture figures below are read at the landing's touchdown instead (the first a
            foot stays down from).
        flight_time_s: from the take-off (or the start of a drop) to that touchdown (s).
        touchdown_feet_ahead_m: how far the feet's middles are ahead of the CoM at the
            landing's touchdown (m): the first touchdown after the take-off that a foot
            stays down from for :data:`LASTING_TOUCHDOWN_S` (a graze that lifts off sooner
            is skipped), read in the last logged state before it (the flight's end).
        capture_point_ahead_m: where they would have had to be: the capture point's
            distance ahead of the CoM at that instant, v_x sqrt(h / g), with v_x the CoM's
            forward speed and h its height above the feet's middles (m). The CoM of an
            inverted pendulum of height h on a foot this far ahead comes to rest above it;
            on a foot nearer the CoM passes over it. Both None without such a touchdown,
            this one also with the CoM not above the feet (h <= 0).
        apex_height_m: the CoM's highest point after the take-off, above its start (m).
        hop_distance_m: how far the feet moved forward, middle to middle, from the start
            to the end (m); per foot in ``feet_displacement_m``.
        feet_displacement_m: each foot's forward displacement (m).
        feet_final_x_m: each foot's toe joint point and toe tip x at the end (m), for the
            terrain's checks (a gap cleared, a box reached).
        time_to_rest_s: from the touchdown until the CoM speed stays below the rest speed
            to the end of the run (s); None if it never comes to rest.
        at_rest: the run ends at rest.
        final_com_speed_mps: the CoM speed at the end (m/s).
        rest_com_offset_m: the CoM's horizontal offset from the middle of the landed feet
            at the end (m; > 0 ahead): how well it balances above its support.
        final_pitch_deg: the body's pitch at the end.
        max_pitch_change_deg: the largest pitch change from the touchdown on.
        body_touched: a body contact (fuselage, nose, tail) touched the ground after the
            touchdown.
        torque_limit_excess_Nm: largest commanded torque beyond the envelope, per motor,
            from the take-off on.
        max_torque_ratio: largest |commanded torque| / envelope from the touchdown on.
        joint_limit_excess_deg: largest excess over a joint limit from the take-off on.
        slip_events: feet starting to slide from the touchdown on.
    """

    landed: bool
    touchdown_time_s: float | None
    flight_time_s: float | None
    touchdown_feet_ahead_m: float | None
    capture_point_ahead_m: float | None
    apex_height_m: float | None
    hop_distance_m: float
    feet_displacement_m: dict[str, float]
    feet_final_x_m: dict[str, list[float]]
    time_to_rest_s: float | None
    at_rest: bool
    final_com_speed_mps: float
    rest_com_offset_m: float
    final_pitch_deg: float
    max_pitch_change_deg: float | None
    body_touched: bool
    torque_limit_excess_Nm: float
    max_torque_ratio: float
    joint_limit_excess_deg: float
    slip_events: int


LASTING_TOUCHDOWN_S = 0.01
"""How long a foot must stay down after a touchdown for it to count as the landing's (s):
the box jump's first touchdown is a 2 ms graze of a toe tip, its landing 36 ms later."""


def foot_points(robot: RavenModel, q: np.ndarray) -> dict[str, np.ndarray]:
    """Each foot's toe joint point and toe tip in the world at ``q`` ((2, 3) per foot, m)."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return {
        f.name: np.array(
            [data.oMf[f.points[0][1]].translation, data.oMf[f.toe_tip_frame].translation]
        )
        for f in robot.feet
    }


def foot_points_x(robot: RavenModel, q: np.ndarray) -> dict[str, list[float]]:
    """Each foot's toe joint point and toe tip x at ``q`` (m)."""
    return {name: [float(x) for x in p[:, 0]] for name, p in foot_points(robot, q).items()}


def feet_middle(robot: RavenModel, q: np.ndarray) -> np.ndarray:
    """The mean of the feet's middles (toe joint point and toe tip) at ``q`` (3,) (m)."""
    return np.mean([p.mean(axis=0) for p in foot_points(robot, q).values()], axis=0)


def landing_metrics(
    robot: RavenModel, log: SimLog, takeoff_time: float | None, rest_speed: float
) -> LandingMetrics:
    """The landing section of a hop's summary.

    Args:
        robot: the simulated robot.
        log: the run's log.
        takeoff_time: the take-off instant (s); None when the robot never took off: a run
            that starts in the air (a drop) lands at its first touchdown, one that never
            leaves the ground does not land.
        rest_speed: the CoM speed below which the robot is at rest (m/s).
    """
    t = log.t
    start_x = foot_points_x(robot, log.q[0])
    end_x = foot_points_x(robot, log.q[-1])
    displacement = {k: float(np.mean(end_x[k]) - np.mean(start_x[k])) for k in end_x}
    airborne_from = takeoff_time
    if airborne_from is None and not started_on_the_ground(log):
        airborne_from = float(t[0])  # a drop: its first touchdown is the landing
    after_off = t >= (airborne_from if airborne_from is not None else math.inf)
    touchdowns = [
        e.time_s
        for e in log.events_of("touchdown")
        if airborne_from is not None and e.time_s > airborne_from and e.foot in end_x
    ]
    t_td = min(touchdowns) if touchdowns else None
    after_td = t >= (t_td if t_td is not None else math.inf)
    time_to_rest = None if t_td is None else log.time_to_rest(t_td, rest_speed)
    final_speed = float(np.linalg.norm(log.com_velocity[-1]))
    middles = float(feet_middle(robot, log.q[-1])[0])
    pitch = base_tilts(robot, log.q)[:, 1]
    body_rows = np.linalg.norm(log.body_forces.reshape(len(t), -1, 3), axis=2).max(
        axis=1, initial=0.0
    )
    envelope = np.where(log.tau_command >= 0, log.torque_upper, -log.torque_lower)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(envelope > 0, np.abs(log.tau_command) / envelope, 0.0)
    excess, beyond = limit_excesses(robot, log)
    apex = float(log.com[after_off, 2].max() - log.com[0, 2]) if after_off.any() else None
    feet_ahead = capture_ahead = None
    k = _landing_touchdown(log, after_off) if t_td is not None else None
    if k is not None:
        feet, com = feet_middle(robot, log.q[k]), log.com[k]
        height = float(com[2] - feet[2])
        feet_ahead = float(feet[0] - com[0])
        if height > 0:
            capture_ahead = float(log.com_velocity[k, 0]) * math.sqrt(height / GRAVITY)
    return LandingMetrics(
        landed=t_td is not None,
        touchdown_time_s=t_td,
        flight_time_s=None if t_td is None or airborne_from is None else t_td - airborne_from,
        touchdown_feet_ahead_m=feet_ahead,
        capture_point_ahead_m=capture_ahead,
        apex_height_m=apex,
        hop_distance_m=float(np.mean(list(displacement.values()))),
        feet_displacement_m=displacement,
        feet_final_x_m=end_x,
        time_to_rest_s=time_to_rest,
        at_rest=bool(final_speed < rest_speed),
        final_com_speed_mps=final_speed,
        rest_com_offset_m=float(log.com[-1, 0] - middles),
        final_pitch_deg=float(math.degrees(pitch[-1])),
        max_pitch_change_deg=None
        if t_td is None
        else float(np.degrees(np.abs(pitch[after_td] - pitch[after_td][0]).max())),
        body_touched=bool((body_rows[after_td] > 0).any()),
        torque_limit_excess_Nm=float(excess[after_off].max(initial=0.0)) / robot.leg_multiplicity,
        max_torque_ratio=float(ratio[after_td].max(initial=0.0)),
        joint_limit_excess_deg=float(beyond[after_off].max(initial=0.0)),
        slip_events=sum(1 for e in log.events_of("slip") if t_td is not None and e.time_s >= t_td),
    )


def _landing_touchdown(log: SimLog, airborne: np.ndarray) -> int | None:
    """The last logged index before the landing's touchdown, or None.

    The landing's touchdown is defined in :attr:`LandingMetrics.touchdown_feet_ahead_m`;
    a foot still down at the run's end counts as lasting. ``airborne``: the instants from
    the take-off on (bool, len(log)).
    """
    t, down = log.t, feet_on_ground(log)
    starts = np.flatnonzero(down[1:] & ~down[:-1] & airborne[1:]) + 1
    for i in starts:
        j = int(np.searchsorted(t, t[i] + LASTING_TOUCHDOWN_S))
        if down[i:j].all():
            return int(i) - 1
    return None
