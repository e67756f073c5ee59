"""The summary of a run: generic metrics for every robot plus the behaviour's own section.

:class:`Summary` holds what every run has (events, limits, contact forces, energy, step
times, whether the robot fell) and :attr:`Summary.metrics`, the behaviour's section (a
dataclass: take-off speed and direction, apex, recovery...). Helpers shared by behaviours
(take-off instant, lift-offs, step-time statistics) live here too.

The fall verdict (:func:`fall_verdict`): the robot fell if its base frame went below the
ground it started on (the lowest under its contacts at t = 0), or if it ends the run on the
ground (its last step touching it) with its base lower than :data:`FALL_HEIGHT_FRACTION` of
its standing height or tilted more than :data:`FALL_TILT_DEG` from its standing orientation
(those of the start, or of the nominal pose for a run that starts in the air).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from raven_wbc.core.model import RobotModel
from raven_wbc.core.terrain import FLAT_GROUND, Terrain
from raven_wbc.io import json_ready
from raven_wbc.sim.log import SimLog

if TYPE_CHECKING:
    from raven_wbc.experiments.run import RecordingController

FALL_HEIGHT_FRACTION = 0.5
"""A base below this fraction of its nominal height above the ground, at the end, fell."""
FALL_TILT_DEG = 45.0
"""A base tilted more than this from its nominal orientation (deg), at the end, fell."""
FLIGHT_PHASES = ("FLIGHT", "FLIGHT_STOP")


@dataclass
class Summary:
    """Outcome of one run (SI units; ``_deg`` names in degrees).

    Generic metrics cover the whole run. ``metrics`` is the behaviour's section, with its
    own definitions (a take-off's limits count up to the take-off instant).

    Attributes:
        scenario, robot, controller, behaviour: what ran.
        duration_s: simulated time (s).
        fell: the robot fell (:func:`fall_verdict`); fall_reason says why (None: it did not).
        min_base_height_m: lowest height of the base frame above the ground the run started
            on (the lowest ground under its contacts at t = 0).
        max_base_tilt_deg: largest roll or pitch of the base (planar: |pitch|).
        max_friction_ratio: largest |f_t| / f_n of a foot on the ground (a sliding foot sits
            on the cone: exactly mu).
        friction_coefficient: mu of the run.
        min_normal_force_N: smallest normal force of one (modelled) foot on the ground; None
            if no foot ever touched it.
        torque_limit_excess_Nm: largest commanded torque beyond the envelope, per motor (a
            joint lumping ``leg_multiplicity`` legs' motors counts its share).
        slip_events: feet starting to slide.
        joint_stop_events: joints reaching one of their stops.
        relaxed_ticks: control ticks whose hard constraints had to be relaxed.
        energy_in_J: electrical energy drawn by the joints and the force actuators.
        control_step_us: min, median and p95 of the controller's step time (us).
        controller_diagnostics: aggregates of the controller's per-tick diagnostics.
        task_residuals: per task level, how often it gave way on the ground and its worst
            acceleration residual.
        feet_final_surface: per foot, the terrain surface under it at the end (``ground``,
            or a box's or gap's name: :mod:`raven_wbc.core.terrain`).
        gaps_cleared: per gap of the terrain, True if every foot started before it (in x)
            and ends beyond it, on a surface (not in the gap).
        events: the contact events.
        metrics: the behaviour's section.
    """

    scenario: str
    robot: str
    controller: str
    behaviour: str
    duration_s: float
    fell: bool
    fall_reason: str | None
    min_base_height_m: float
    max_base_tilt_deg: float
    max_friction_ratio: float
    friction_coefficient: float
    min_normal_force_N: float | None
    torque_limit_excess_Nm: float
    slip_events: int
    joint_stop_events: int
    relaxed_ticks: int
    energy_in_J: float
    control_step_us: dict[str, float]
    controller_diagnostics: dict[str, float] = field(default_factory=dict)
    task_residuals: dict[str, dict[str, float]] = field(default_factory=dict)
    feet_final_surface: dict[str, str] = field(default_factory=dict)
    gaps_cleared: dict[str, bool] = field(default_factory=dict)
    events: list[dict[str, Any]] = field(default_factory=list)
    metrics: Any = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict, the behaviour's section under ``metrics`` (NaN becomes null)."""
        out = asdict(self)
        return json_ready(out)


def base_tilts(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """Roll and pitch of the base (rad) at every row of ``q`` (N, 2); planar: (0, pitch)."""
    q = np.atleast_2d(q)
    if robot.kind == "planar":
        return np.column_stack([np.zeros(len(q)), q[:, 2]])
    if robot.free_flyer:
        return np.array(
            [
                pin.rpy.matrixToRpy(pin.Quaternion(x[3:7]).normalized().toRotationMatrix())[:2]
                for x in q
            ]
        )
    return np.zeros((len(q), 2))


def base_heights(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """Height (m) of the base frame at every row of ``q``."""
    model, data = robot.model, robot.model.createData()
    fid = robot.frame_id(robot.base_frame)
    out = np.empty(len(q))
    for k, x in enumerate(q):
        pin.framesForwardKinematics(model, data, x)
        out[k] = data.oMf[fid].translation[2]
    return out


def fall_verdict(
    robot: RobotModel, log: SimLog, heights: np.ndarray, tilts: np.ndarray
) -> str | None:
    """Why the robot fell (None: it did not). See the module docstring.

    The end state judged is the last logged step with something on the ground (a run that
    ends in the air is judged where it last touched); the standing height and orientation are
    the run's start if it started on the ground, else the robot's nominal pose.
    """
    below = np.flatnonzero(heights < 0.0)
    if below.size:
        i = int(below[0])
        return f"the base went {-heights[i]:.3g} m below the ground at t = {log.t[i]:.3f} s"
    flight = [log.phase_names.index(p) for p in FLIGHT_PHASES]
    touching = np.asarray(
        ~np.isin(log.phase_codes, flight).all(axis=1) | log.body_forces.any(axis=1), dtype=bool
    )
    if not touching.any():
        return None  # never on the ground: nothing to fall from
    last = int(np.flatnonzero(touching)[-1])
    start = log.q[0] if touching[0] else robot.q0
    standing = float(heights[0]) if touching[0] else float(base_heights(robot, start[None])[0])
    if standing > 0 and heights[last] < FALL_HEIGHT_FRACTION * standing:
        return (
            f"the base is at {heights[last]:.3g} m at t = {log.t[last]:.3f} s, below "
            f"{FALL_HEIGHT_FRACTION:g} x its standing height {standing:.3g} m"
        )
    difference = tilts[last] - base_tilts(robot, start)[0]
    tilt = float(np.degrees(np.abs(np.angle(np.exp(1j * difference))).max()))  # wrapped
    if tilt > FALL_TILT_DEG:
        return (
            f"the base is tilted {tilt:.0f} deg from its standing orientation at "
            f"t = {log.t[last]:.3f} s"
        )
    return None


def summarize(
    robot: RobotModel,
    log: SimLog,
    *,
    scenario: str,
    behaviour: str,
    controller: str,
    recorder: RecordingController,
    metrics: Any,
    terrain: Terrain | None = None,
    ground_height: float = 0.0,
) -> Summary:
    """The summary of a run (generic metrics) with the behaviour's ``metrics``.

    ``terrain``: the ground the run had (default the plane z = 0). ``ground_height``: the
    ground the run started on (m; the lowest under its contacts at t = 0): base heights, and
    the fall verdict, are measured from it.
    """
    heights = base_heights(robot, log.q) - ground_height
    tilts = base_tilts(robot, log.q)
    reason = fall_verdict(robot, log, heights, tilts)
    normal, tangential = log.foot_forces()
    flight = {log.phase_names.index(p) for p in FLIGHT_PHASES}
    on_ground = ~np.isin(log.phase_codes, list(flight))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(normal > 1e-9, tangential / normal, 0.0)
    excess = np.maximum(
        0.0, np.maximum(log.tau_command - log.torque_upper, log.torque_lower - log.tau_command)
    )
    dt = np.diff(log.t, prepend=log.t[0])
    power = log.power_in
    surfaces, cleared = terrain_outcome(robot, log, terrain or FLAT_GROUND)
    return Summary(
        scenario=scenario,
        robot=robot.name,
        controller=controller,
        behaviour=behaviour,
        duration_s=float(log.t[-1]),
        fell=reason is not None,
        fall_reason=reason,
        min_base_height_m=float(heights.min()),
        max_base_tilt_deg=float(np.degrees(np.abs(tilts).max())),
        max_friction_ratio=float(ratio[on_ground].max(initial=0.0)),
        friction_coefficient=float(log.meta.get("friction", robot.friction_coefficient)),
        min_normal_force_N=float(normal[on_ground].min()) if on_ground.any() else None,
        torque_limit_excess_Nm=float(excess.max(initial=0.0)) / robot.leg_multiplicity,
        slip_events=len(log.events_of("slip")),
        joint_stop_events=len(log.events_of("limit_engaged")),
        relaxed_ticks=int(sum(bool(i.get("relaxed")) for _, i in recorder.ticks)),
        energy_in_J=float(np.sum(power * dt)),
        control_step_us=step_time_stats(log.meta.get("control_step_us", [])),
        controller_diagnostics=recorder.diagnostics(),
        task_residuals=recorder.task_residuals(),
        feet_final_surface=surfaces,
        gaps_cleared=cleared,
        events=[e.as_dict() for e in log.events],
        metrics=metrics,
    )


def terrain_outcome(
    robot: RobotModel, log: SimLog, terrain: Terrain
) -> tuple[dict[str, str], dict[str, bool]]:
    """Where the feet end on ``terrain``, and which of its gaps they crossed.

    Returns (the surface under each foot's points at the end, by foot: a foot over two
    surfaces gets both names joined by ``+``; per gap, True if every point of every foot
    was before its x range at the start and is beyond it at the end). The feet's points
    are their contact points.
    """
    data = robot.model.createData()

    def points(q: np.ndarray) -> dict[str, np.ndarray]:
        pin.framesForwardKinematics(robot.model, data, q)
        return {
            foot.name: np.array([data.oMf[fid].translation for _, fid in foot.points])
            for foot in robot.feet
        }

    start, end = points(log.q[0]), points(log.q[-1])
    surfaces = {
        name: "+".join(dict.fromkeys(terrain.surface_name(p[0], p[1]) for p in pts))
        for name, pts in end.items()
    }
    first = np.concatenate(list(start.values()))
    last = np.concatenate(list(end.values()))
    cleared = {
        gap.name: bool(
            np.all(first[:, 0] < gap.x_range[0])
            and np.all(last[:, 0] > gap.x_range[1])
            and all(gap.name not in s.split("+") for s in surfaces.values())
        )
        for gap in terrain.pieces
        if gap.kind == "gap"
    }
    return surfaces, cleared


def interpolate(t: np.ndarray, values: np.ndarray, at: float) -> np.ndarray:
    """``values`` (N, ...) linearly interpolated at the time ``at`` (s) of the times ``t``."""
    i = int(np.searchsorted(t, at, side="right")) - 1
    i = min(max(i, 0), len(t) - 1)
    if i == len(t) - 1 or t[i + 1] == t[i]:
        return values[i]
    w = (at - t[i]) / (t[i + 1] - t[i])
    return (1 - w) * values[i] + w * values[i + 1]


def step_time_stats(samples: list[float] | np.ndarray) -> dict[str, float]:
    """min, median and 95th percentile of control-step times (us); NaN when there are none."""
    arr = np.asarray(samples, dtype=float)
    if arr.size == 0:
        return {"min": float("nan"), "median": float("nan"), "p95": float("nan")}
    return {
        "min": float(arr.min()),
        "median": float(np.median(arr)),
        "p95": float(np.percentile(arr, 95)),
    }


def started_on_the_ground(log: SimLog) -> bool:
    """True if a foot touched the ground at the first logged instant."""
    return bool(len(log) and feet_on_ground(log)[0])


def feet_on_ground(log: SimLog) -> np.ndarray:
    """At each logged instant, True if any foot touches the ground (len(log),) bool."""
    flight = [log.phase_names.index(p) for p in FLIGHT_PHASES]
    return np.asarray(~np.isin(log.phase_codes, flight).all(axis=1))


def takeoff_instant(log: SimLog, min_flight: float = 0.02) -> float | None:
    """The take-off instant, or None.

    The first lift-off of all feet that is not followed by a touchdown within ``min_flight``
    seconds (a shorter flight is a bounce of the light toe, not the take-off). "Followed" is
    the order of the log's events: a touchdown in the same integration step as the lift-off
    (a toe-stop impact lifting the tip as it crosses the ground again) carries the earlier
    time of its crossing within the step, and is a bounce too. A run that starts in the air
    has no take-off: its bounces are landings.
    """
    if not started_on_the_ground(log):
        return None
    events = log.events
    for k, event in enumerate(events):
        if event.kind != "takeoff":
            continue
        later = next((e for e in events[k + 1 :] if e.kind == "touchdown"), None)
        if later is None or later.time_s - event.time_s >= min_flight:
            return event.time_s
    return None


def feet_liftoff_times(log: SimLog, takeoff: float | None) -> dict[str, float | None]:
    """When each foot last left the ground before the take-off instant (s; None: never).

    A foot leaves when its last point lifts off; the latest such lift-off at or before the
    take-off instant counts (earlier bounces of the toe are superseded).
    """
    feet = [str(f) for f in log.meta.get("feet", [])]
    out: dict[str, float | None] = {f: None for f in feet}
    if takeoff is None:
        return out
    for e in log.events:
        if (
            e.kind == "liftoff"
            and e.time_s <= takeoff + 1e-12
            and e.phase_after
            in (
                "FLIGHT",
                "FLIGHT_STOP",
            )
        ):
            out[e.foot] = e.time_s
    return out


def first_foot_off(liftoffs: dict[str, float | None]) -> str | None:
    """The foot that left first (``"both"`` within 1 ms of each other, None if none left).

    One foot returns its own name (the planar model's merged ``leg``).
    """
    times = {f: t for f, t in liftoffs.items() if t is not None}
    if not times:
        return None
    if len(times) == 1:
        return next(iter(times))
    ordered = sorted(times.items(), key=lambda kv: kv[1])
    if ordered[1][1] - ordered[0][1] < 1e-3:
        return "both"
    return ordered[0][0]
