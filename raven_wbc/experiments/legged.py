"""The behaviours any legged robot can perform: ``balance`` and ``jump``.

``balance`` holds the initial CoM, base orientation and posture
(:class:`~raven_wbc.references.balance.BalanceReference`); pushes are the scenario's, unknown
to the controller. ``jump`` is a vertical jump
(:class:`~raven_wbc.references.balance.VerticalJumpReference`) with the options of its
``[jump]`` table::

    [jump]
    stand_s = 0.1          # standing before the push (s)
    speed_mps = 0.6        # vertical take-off speed of the CoM (m/s)
    push_height_m = 0.05   # CoM rise over which the push reaches it (m)

Their section of the summary is :class:`LeggedMetrics`.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from raven_wbc.config import check_keys, get_number
from raven_wbc.core.forces import ExternalForceModel
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import ConfigError
from raven_wbc.experiments.behaviour import Behaviour
from raven_wbc.experiments.summary import feet_liftoff_times, takeoff_instant
from raven_wbc.references.balance import BalanceReference
from raven_wbc.references.jump import JumpSpec, VerticalJumpReference
from raven_wbc.sim.log import SimLog

if TYPE_CHECKING:
    from raven_wbc.experiments.run import RecordingController

JUMP_KEYS = frozenset({"stand_s", "speed_mps", "push_height_m"})
"""Keys of the ``[jump]`` table."""


@dataclass
class LeggedMetrics:
    """The balance and jump section of a summary (SI units).

    Attributes:
        feet_liftoff_s: when each foot last left the ground before the flight (jump).
        liftoff_spread_s: latest minus earliest of those (0: all feet left together).
        takeoff_time_s: the take-off instant (None: no flight).
        takeoff_com_velocity_mps: CoM velocity at the take-off instant (jump).
        apex_height_gain_m: highest CoM minus its initial height.
        landed: a touchdown followed the flight.
        max_com_deviation_m: largest horizontal CoM distance from its start (balance).
        final_com_error_m: horizontal CoM distance from its start at the end.
        final_com_speed_mps: CoM speed at the end.
    """

    feet_liftoff_s: dict[str, float | None]
    liftoff_spread_s: float | None
    takeoff_time_s: float | None
    takeoff_com_velocity_mps: list[float] | None
    apex_height_gain_m: float
    landed: bool
    max_com_deviation_m: float
    final_com_error_m: float
    final_com_speed_mps: float


def legged_metrics(log: SimLog) -> LeggedMetrics:
    """The :class:`LeggedMetrics` of a log."""
    t_off = takeoff_instant(log)  # lift-offs followed by a touchdown within 20 ms: bounces
    liftoffs = feet_liftoff_times(log, t_off)
    times = [t for t in liftoffs.values() if t is not None]
    spread = (max(times) - min(times)) if t_off is not None and times else None
    v_off = None
    if t_off is not None:
        i = min(int(np.searchsorted(log.t, t_off)), len(log) - 1)
        v_off = [float(x) for x in log.com_velocity[i]]
    landed = t_off is not None and any(e.time_s > t_off for e in log.events_of("touchdown"))
    horizontal = np.linalg.norm(log.com[:, :2] - log.com[0, :2], axis=1)
    return LeggedMetrics(
        feet_liftoff_s=liftoffs,
        liftoff_spread_s=spread,
        takeoff_time_s=t_off,
        takeoff_com_velocity_mps=v_off,
        apex_height_gain_m=float(log.com[:, 2].max() - log.com[0, 2]),
        landed=landed,
        max_com_deviation_m=float(horizontal.max()),
        final_com_error_m=float(horizontal[-1]),
        final_com_speed_mps=float(np.linalg.norm(log.com_velocity[-1])),
    )


class Balance(Behaviour):
    """Stand: hold the initial CoM, base orientation and posture."""

    name = "balance"

    def check(self, robot: RobotModel, spec: Any, source: str | None = None) -> None:
        """Balance needs a free-flyer base (an orientation to hold)."""
        if not robot.free_flyer:
            raise ConfigError(
                f"behaviour {self.name!r} needs a free-flyer robot; {robot.name!r} is {robot.kind}",
                source=source,
            )

    def reference(
        self,
        robot: RobotModel,
        spec: Any,
        q0: np.ndarray,
        *,
        forces: ExternalForceModel,
        tasks: Collection[str],
    ) -> BalanceReference:
        """The balance reference (the tasks of ``references.balance.LEGGED_TASKS``)."""
        return BalanceReference(robot, q0)

    def metrics(
        self, robot: RobotModel, log: SimLog, spec: Any, recorder: RecordingController
    ) -> LeggedMetrics:
        """The balance and jump metrics."""
        return legged_metrics(log)

    def key_instants(self, log: SimLog, metrics: Any) -> dict[str, int]:
        """Initial, take-off and apex (a flight) or the largest deviation, final."""
        instants = {"initial": 0}
        if metrics.takeoff_time_s is not None:
            instants["takeoff"] = min(
                int(np.searchsorted(log.t, metrics.takeoff_time_s)), len(log) - 1
            )
            instants["apex"] = int(np.argmax(log.com[:, 2]))
        else:
            instants["largest deviation"] = int(
                np.argmax(np.linalg.norm(log.com[:, :2] - log.com[0, :2], axis=1))
            )
        instants["final"] = len(log) - 1
        return instants


class Jump(Balance):
    """A vertical jump: stand, push up, fly, land."""

    name = "jump"
    slow_motion = 10.0
    section = "jump"

    def parse(self, table: Mapping[str, Any], source: str | None = None) -> JumpSpec:
        """The ``[jump]`` table as a :class:`JumpSpec`."""
        check_keys(table, JUMP_KEYS, "jump", source)
        defaults = JumpSpec()
        try:
            return JumpSpec(
                stand=get_number(table, "stand_s", defaults.stand, "jump", source, minimum=0.0),
                speed=get_number(table, "speed_mps", defaults.speed, "jump", source, minimum=0.0),
                push_height=get_number(
                    table, "push_height_m", defaults.push_height, "jump", source, minimum=0.0
                ),
            )
        except ConfigError as exc:
            if exc.source:
                raise
            raise ConfigError(str(exc), source=source) from None

    def reference(
        self,
        robot: RobotModel,
        spec: Any,
        q0: np.ndarray,
        *,
        forces: ExternalForceModel,
        tasks: Collection[str],
    ) -> VerticalJumpReference:
        """The vertical-jump state machine."""
        return VerticalJumpReference(robot, q0, spec)


BALANCE = Balance()
"""The ``balance`` behaviour."""
JUMP = Jump()
"""The ``jump`` behaviour."""
