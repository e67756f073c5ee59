"""RAVEN's jumping take-off as a behaviour (``behaviour = "takeoff"``).

Its options are the scenario's ``[takeoff]`` table::

    [takeoff]
    speed_mps = 2.5                 # commanded take-off speed of the CoM
    angle_deg = 30.0                # direction above the horizontal
    push_distance_m = 0.17          # CoM travel over which the push would reach the speed
    legs = "push"                   # or "hold" (falling and standing take-offs)
    flight_posture = "stretch_back" # or "hold"
    stretch_back_deg = [160.0, 120.0]

The reference is :class:`~raven_wbc.robots.raven.takeoff.TakeoffReference`; the summary's
section is :class:`~raven_wbc.robots.raven.summary.TakeoffMetrics`; the plot is the paper's
Extended Data Fig. 5 layout (:func:`~raven_wbc.robots.raven.plots.plot_takeoff`).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from raven_wbc.config import check_keys, get_number, get_numbers
from raven_wbc.core.forces import ExternalForceModel
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import ConfigError
from raven_wbc.experiments.behaviour import Behaviour
from raven_wbc.robots.raven.landing import LandingSpec
from raven_wbc.robots.raven.landing_summary import LandingMetrics, landing_metrics
from raven_wbc.robots.raven.model import RavenModel
from raven_wbc.robots.raven.stand import (
    STAND_TASKS,
    StanceReference,
    StandMetrics,
    StandSpec,
    design_robot,
    stand_metrics,
)
from raven_wbc.robots.raven.summary import TakeoffMetrics, takeoff_metrics
from raven_wbc.robots.raven.takeoff import (
    TAKEOFF_TASKS,
    TakeoffReference,
    TakeoffSpec,
    check_push_distance,
)
from raven_wbc.sim.log import SimLog

if TYPE_CHECKING:
    from raven_wbc.experiments.run import RecordingController, Run

MAX_TAKEOFF_SPEED = 100.0
"""Largest commanded take-off speed accepted (m/s; RAVEN's is 2.5): beyond, a typo."""
TAKEOFF_KEYS = frozenset(
    {
        "speed_mps",
        "angle_deg",
        "push_distance_m",
        "legs",
        "flight_posture",
        "stretch_back_deg",
        "release_brake_s",
        "release_unload_s",
        "push_bounce_s",
    }
)
"""Keys of the ``[takeoff]`` table."""


def _check_push(
    robot: RobotModel, spec: TakeoffSpec, q0: np.ndarray, section: str, source: str | None
) -> None:
    """:func:`check_push_distance` with its error naming the scenario's table."""
    assert isinstance(robot, RavenModel)  # checked by the behaviour's check()
    try:
        check_push_distance(robot, spec, q0)
    except ConfigError as exc:
        raise ConfigError(f"[{section}] {exc}", source=source) from None


def parse_takeoff(
    table: Mapping[str, Any], source: str | None, section: str = "takeoff"
) -> TakeoffSpec:
    """The take-off's keys of a ``[takeoff]`` or ``[hop]`` table as a :class:`TakeoffSpec`.

    ``section`` names the table in the errors (its keys are checked by the caller).
    """
    kwargs: dict[str, Any] = {}
    if "speed_mps" in table:
        kwargs["speed"] = get_number(
            table, "speed_mps", 2.5, section, source, minimum=0, maximum=MAX_TAKEOFF_SPEED
        )
    if "angle_deg" in table:
        kwargs["angle_deg"] = get_number(table, "angle_deg", 15.0, section, source)
    if "push_distance_m" in table:
        kwargs["push_distance"] = get_number(
            table, "push_distance_m", 0.15, section, source, minimum=1e-6
        )
    for key in ("release_brake_s", "release_unload_s", "push_bounce_s"):
        if key in table:
            kwargs[key] = get_number(table, key, 0.0, section, source, minimum=0)
    for key in ("legs", "flight_posture"):
        if key in table:
            kwargs[key] = str(table[key])
    if "stretch_back_deg" in table:
        sb = get_numbers(table, "stretch_back_deg", (), section, source, length=2)
        kwargs["stretch_back"] = (math.radians(sb[0]), math.radians(sb[1]))
    try:
        return TakeoffSpec(**kwargs)
    except ConfigError as exc:
        raise ConfigError(str(exc), source=source) from None


class Takeoff(Behaviour):
    """The jumping take-off: push off along a direction, release, fly."""

    name = "takeoff"
    section = "takeoff"
    slow_motion = 10.0

    def parse(self, table: Mapping[str, Any], source: str | None = None) -> TakeoffSpec:
        """The ``[takeoff]`` table as a :class:`TakeoffSpec`."""
        check_keys(table, TAKEOFF_KEYS, "takeoff", source)
        return parse_takeoff(table, source, "takeoff")

    def check(self, robot: RobotModel, spec: Any, source: str | None = None) -> None:
        """The take-off needs RAVEN's legs (hip, ankle, passive spring toe)."""
        if not isinstance(robot, RavenModel):
            raise ConfigError(
                f"behaviour 'takeoff' is RAVEN's jumping take-off; robot {robot.name!r} "
                "cannot perform it (use balance or jump)",
                source=source,
            )

    def check_start(
        self, robot: RobotModel, spec: Any, q0: np.ndarray, source: str | None = None
    ) -> None:
        """A push no longer than the hip can travel along its direction from ``q0``."""
        _check_push(robot, spec, q0, "takeoff", source)

    def reference(
        self,
        robot: RobotModel,
        spec: Any,
        q0: np.ndarray,
        *,
        forces: ExternalForceModel,
        tasks: Collection[str],
    ) -> TakeoffReference:
        """The take-off state machine, serving the tasks of :data:`TAKEOFF_TASKS` asked."""
        assert isinstance(robot, RavenModel)  # checked by check()
        return TakeoffReference(
            robot, spec, q0, forces=forces, tasks=sorted(set(tasks) & set(TAKEOFF_TASKS))
        )

    def directions(self, spec: Any) -> Mapping[str, np.ndarray]:
        """``takeoff`` (the commanded direction) and ``takeoff_normal`` (cross-track)."""
        return {"takeoff": spec.direction, "takeoff_normal": spec.normal}

    def metrics(
        self, robot: RobotModel, log: SimLog, spec: Any, recorder: RecordingController
    ) -> TakeoffMetrics:
        """The take-off metrics (commanded direction reported beside the achieved one)."""
        assert isinstance(robot, RavenModel)
        return takeoff_metrics(
            robot, log, commanded_direction_deg=spec.angle_deg if spec.legs == "push" else None
        )

    def key_instants(self, log: SimLog, metrics: Any) -> dict[str, int]:
        """Initial, take-off, apex, final (when they exist)."""
        out = {"initial": 0}
        if metrics.takeoff_time_s is not None:
            i_off = int(np.searchsorted(log.t, metrics.takeoff_time_s))
            out["takeoff"] = min(i_off, len(log) - 1)
            after = log.com[out["takeoff"] :, 2]
            if after.size:
                out["apex"] = out["takeoff"] + int(np.argmax(after))
        out["final"] = len(log) - 1
        return out

    def plot(self, run: Run, path: Path) -> Path:
        """The take-off figure (joint angles, torques, forces, energies)."""
        from raven_wbc.robots.raven.plots import plot_takeoff

        return plot_takeoff(run, path.with_name("takeoff.png"))


TAKEOFF = Takeoff()
"""The ``takeoff`` behaviour (registered under the ``raven_wbc.behaviours`` entry points)."""

LANDING_KEYS = frozenset({"settle_s", "rest_height_m", "landing_posture_deg", "rest_speed_mps"})
"""Keys of the ``[hop]`` table besides the take-off's (:data:`TAKEOFF_KEYS`)."""


@dataclass(frozen=True)
class HopSpec:
    """A hop: a take-off, a flight, a landing.

    Attributes:
        takeoff: the push-off and the flight posture.
        landing: how the robot lands.
    """

    takeoff: TakeoffSpec
    landing: LandingSpec

    @property
    def direction(self) -> np.ndarray:
        """The take-off direction d (3,)."""
        return self.takeoff.direction

    @property
    def normal(self) -> np.ndarray:
        """The cross-track direction n (3,)."""
        return self.takeoff.normal


@dataclass
class HopMetrics:
    """The hop section of a run's summary: its take-off and its landing."""

    takeoff: TakeoffMetrics
    landing: LandingMetrics


class Hop(Behaviour):
    """A hop or a jump that lands: the take-off's push, a flight, a landing at rest.

    Its options are the scenario's ``[hop]`` table: the take-off's keys (see
    :class:`Takeoff`) and the landing's::

        settle_s = 0.1                    # time constant of the CoM's path to rest (s)
        rest_height_m = 0.083             # CoM height at rest above the ground (default:
                                          #   the initial crouch's)
        landing_posture_deg = [215, 90]   # (hip, ankle) the legs reach for the ground with;
                                          #   default: each foot flat at the capture
                                          #   point, v_x sqrt(h / g) ahead of the CoM
                                          #   (landing.placement_posture)
        rest_speed_mps = 0.05             # CoM speed counted as at rest
    """

    name = "hop"
    section = "hop"
    slow_motion = 10.0

    def parse(self, table: Mapping[str, Any], source: str | None = None) -> HopSpec:
        """The ``[hop]`` table as a :class:`HopSpec`."""
        check_keys(table, TAKEOFF_KEYS | LANDING_KEYS, "hop", source)
        takeoff = parse_takeoff(
            {k: v for k, v in table.items() if k in TAKEOFF_KEYS}, source, "hop"
        )
        kwargs: dict[str, Any] = {}
        if "settle_s" in table:
            kwargs["settle_s"] = get_number(table, "settle_s", 0.1, "hop", source, minimum=0)
        if "rest_height_m" in table:
            kwargs["rest_height"] = get_number(
                table, "rest_height_m", 0.08, "hop", source, minimum=0
            )
        if "rest_speed_mps" in table:
            kwargs["rest_speed"] = get_number(
                table, "rest_speed_mps", 0.05, "hop", source, minimum=0
            )
        if "landing_posture_deg" in table:
            angles = get_numbers(table, "landing_posture_deg", (), "hop", source, length=2)
            kwargs["posture"] = (math.radians(angles[0]), math.radians(angles[1]))
        try:
            landing = LandingSpec(**kwargs)
        except ConfigError as exc:
            raise ConfigError(str(exc), source=source) from None
        return HopSpec(takeoff, landing)

    def check(self, robot: RobotModel, spec: Any, source: str | None = None) -> None:
        """A hop needs RAVEN's legs, and legs that push."""
        if not isinstance(robot, RavenModel):
            raise ConfigError(
                f"behaviour 'hop' is RAVEN's; robot {robot.name!r} cannot perform it (use jump)",
                source=source,
            )
        if spec.takeoff.legs != "push":
            raise ConfigError("[hop] legs must be 'push': a hop pushes off", source=source)
        if spec.landing.posture is not None:
            foot = robot.feet[0]
            lower, upper = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
            for angle, index, joint in zip(
                spec.landing.posture, (foot.hip_q, foot.ankle_q), ("hip", "ankle"), strict=True
            ):
                if not lower[index] <= angle <= upper[index]:
                    raise ConfigError(
                        f"[hop] landing_posture_deg: the {joint} angle {math.degrees(angle):g} "
                        f"deg is outside the joint's range [{math.degrees(lower[index]):g}, "
                        f"{math.degrees(upper[index]):g}] deg",
                        source=source,
                    )

    def check_start(
        self, robot: RobotModel, spec: Any, q0: np.ndarray, source: str | None = None
    ) -> None:
        """The take-off's push no longer than the hip can travel from ``q0``."""
        _check_push(robot, spec.takeoff, q0, "hop", source)

    def reference(
        self,
        robot: RobotModel,
        spec: Any,
        q0: np.ndarray,
        *,
        forces: ExternalForceModel,
        tasks: Collection[str],
    ) -> TakeoffReference:
        """The take-off state machine with its landing."""
        assert isinstance(robot, RavenModel)  # checked by check()
        return TakeoffReference(
            robot,
            spec.takeoff,
            q0,
            forces=forces,
            tasks=sorted(set(tasks) & set(TAKEOFF_TASKS)),
            landing=spec.landing,
        )

    def directions(self, spec: Any) -> Mapping[str, np.ndarray]:
        """``takeoff`` (the commanded direction) and ``takeoff_normal`` (cross-track)."""
        return TAKEOFF.directions(spec.takeoff)

    def metrics(
        self, robot: RobotModel, log: SimLog, spec: Any, recorder: RecordingController
    ) -> HopMetrics:
        """The take-off's metrics and the landing's."""
        assert isinstance(robot, RavenModel)
        takeoff = takeoff_metrics(robot, log, commanded_direction_deg=spec.takeoff.angle_deg)
        return HopMetrics(
            takeoff, landing_metrics(robot, log, takeoff.takeoff_time_s, spec.landing.rest_speed)
        )

    def key_instants(self, log: SimLog, metrics: Any) -> dict[str, int]:
        """Initial, take-off, apex, touchdown, final (when they exist)."""
        out = TAKEOFF.key_instants(log, metrics.takeoff)
        if metrics.landing.touchdown_time_s is not None:
            i_td = int(np.searchsorted(log.t, metrics.landing.touchdown_time_s))
            out["touchdown"] = min(i_td, len(log) - 1)
            if "apex" in out:
                off = out["takeoff"]
                out["apex"] = off + int(np.argmax(log.com[off : out["touchdown"] + 1, 2]))
        out["final"] = len(log) - 1
        return dict(sorted(out.items(), key=lambda kv: kv[1]))

    def plot(self, run: Run, path: Path) -> Path:
        """The take-off figure of the hop (joint angles, torques, forces, energies)."""
        from raven_wbc.robots.raven.plots import plot_takeoff

        return plot_takeoff(run, path.with_name("hop.png"), run.summary.metrics.takeoff)


HOP = Hop()
"""The ``hop`` behaviour (registered under the ``raven_wbc.behaviours`` entry points)."""

STAND_KEYS = frozenset(
    {
        "support_fraction",
        "rest_pitch_deg",
        "state_weights",
        "input_weight",
        "pitch_weight",
        "rest_speed_mps",
        "balance",
    }
)
"""Keys of the ``[stand]`` table."""


class Stand(Behaviour):
    """Stand on the passive toes, the stance LQR feeding the HQP's posture task.

    Its options are the scenario's ``[stand]`` table (all optional)::

        support_fraction = 0.8                          # CoM at rest along the foot (0 toe
                                                        #   joint point, 1 toe tip)
        rest_pitch_deg = 5.0                            # body pitch at rest
        state_weights = [100, 100, 100, 1, 1, 1]        # LQR Q diagonal (hip, ankle, toe,
                                                        #   then their rates)
        input_weight = 0.01                             # LQR R = r I
        pitch_weight = 1000.0                           # the pitch error's weight in Q
        rest_speed_mps = 0.01                           # CoM speed counted as at rest
        balance = "lqr"                                 # or "hold": the rest's angles held
                                                        #   (the baseline)

    See :mod:`raven_wbc.robots.raven.stand` and :mod:`raven_wbc.robots.raven.stance_lqr`.
    """

    name = "stand"
    section = "stand"

    def parse(self, table: Mapping[str, Any], source: str | None = None) -> StandSpec:
        """The ``[stand]`` table as a :class:`StandSpec`."""
        check_keys(table, STAND_KEYS, "stand", source)
        kwargs: dict[str, Any] = {}
        if "support_fraction" in table:
            kwargs["support_fraction"] = get_number(
                table, "support_fraction", 0.8, "stand", source, minimum=0, maximum=1
            )
        if "rest_pitch_deg" in table:
            kwargs["rest_pitch"] = math.radians(
                get_number(table, "rest_pitch_deg", 0.0, "stand", source)
            )
        if "state_weights" in table:
            kwargs["state_weights"] = tuple(
                get_numbers(table, "state_weights", (), "stand", source, length=6)
            )
        if "input_weight" in table:
            kwargs["input_weight"] = get_number(
                table, "input_weight", 0.01, "stand", source, minimum=0
            )
        if "pitch_weight" in table:
            kwargs["pitch_weight"] = get_number(
                table, "pitch_weight", 1000.0, "stand", source, minimum=0
            )
        if "rest_speed_mps" in table:
            kwargs["rest_speed"] = get_number(
                table, "rest_speed_mps", 0.01, "stand", source, minimum=0
            )
        if "balance" in table:
            kwargs["balance"] = str(table["balance"])
        try:
            return StandSpec(**kwargs)
        except ConfigError as exc:
            raise ConfigError(str(exc), source=source) from None

    def check(self, robot: RobotModel, spec: Any, source: str | None = None) -> None:
        """RAVEN standing on its passive toes: planar, or 3D on its feet's footprints."""
        if not isinstance(robot, RavenModel):
            raise ConfigError(
                f"behaviour 'stand' is RAVEN's (robot raven_planar, or raven_3d with [robot] "
                f"footprint = true); got {robot.name!r}",
                source=source,
            )
        try:
            design_robot(robot)
        except ConfigError as exc:
            raise ConfigError(f"behaviour 'stand': {exc}", source=source) from None

    def reference(
        self,
        robot: RobotModel,
        spec: Any,
        q0: np.ndarray,
        *,
        forces: ExternalForceModel,
        tasks: Collection[str],
    ) -> StanceReference:
        """The stance LQR's reference, serving the tasks of :data:`STAND_TASKS` asked."""
        assert isinstance(robot, RavenModel)  # checked by check()
        return StanceReference(
            robot, spec, q0, forces=forces, tasks=sorted(set(tasks) & set(STAND_TASKS))
        )

    def metrics(
        self, robot: RobotModel, log: SimLog, spec: Any, recorder: RecordingController
    ) -> StandMetrics:
        """The stand's metrics (rest, deviation, flat foot, limits)."""
        assert isinstance(robot, RavenModel)
        return stand_metrics(robot, log, spec)

    def key_instants(self, log: SimLog, metrics: Any) -> dict[str, int]:
        """Initial, the largest deviation from the rest, final."""
        largest = min(int(np.searchsorted(log.t, metrics.largest_deviation_time_s)), len(log) - 1)
        return {"initial": 0, "largest deviation": largest, "final": len(log) - 1}


STAND = Stand()
"""The ``stand`` behaviour (registered under the ``raven_wbc.behaviours`` entry points)."""
