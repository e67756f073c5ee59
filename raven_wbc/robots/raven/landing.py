"""Landing after a hop or a jump: reach for the ground, absorb the touchdown, come to rest.

The landing continues the take-off's state machine
(:class:`~raven_wbc.robots.raven.takeoff.TakeoffReference`) after its ``FLIGHT``:

``FLIGHT`` (with a landing)
    While the CoM rises the legs hold the take-off's flight posture (retracted: clear of the
    ground); once it falls they reach for the ground with the landing posture: by default
    each foot flat (its toe at its spring's rest) and its middle at the capture point,
    v_x sqrt(h / g) ahead of the CoM (:func:`placement_posture`), where v_x is the CoM's
    forward speed and h its height above the foot: the point over which an inverted
    pendulum of height h comes to rest. The path to rest below is planned with its own time
    constant tau (``settle_s``); with tau = sqrt(h / g) (about 0.14 s for RAVEN's crouch) the
    path to the foot is a plain decay, with a longer tau the planned CoM passes the foot
    before it returns (the deceleration v_x / tau is smaller than the pendulum's), which
    the foot's forces bound. After a bounce (every foot off the ground again) the same:
    the flight posture while the CoM rises, reaching once it falls.
``LANDING``
    From the first touchdown on, the controller plans with the measured contacts. The CoM
    is brought from its touchdown position c_0 and velocity v_0 to rest at the rest point c*
    along the critically damped path of time constant tau (:func:`settle_profile`), the
    pitch back to its initial value: horizontally c* is the middle of the landed foot (the
    toe joint and toe tip: the support the planar robot balances on), vertically the rest
    height above that ground.

The impact itself is the simulator's (plastic, like every touchdown); the controller's
limits (torque envelope, unilateral contact, friction) bound how hard the path can be
followed: a path too fast for them is followed as closely as they allow, task by task.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from raven_wbc.core.values import GRAVITY, finite_number
from raven_wbc.exceptions import ConfigError

if TYPE_CHECKING:
    import pinocchio as pin

    from raven_wbc.robots.raven.model import RavenModel

MIN_SETTLE_S = 0.01
"""Shortest settling time constant accepted (s): ten control periods."""
MAX_SETTLE_S = 2.0
"""Longest settling time constant accepted (s)."""


@dataclass(frozen=True)
class LandingSpec:
    """How the robot lands.

    Attributes:
        settle_s: tau, the time constant of the CoM's path to rest (s). The path's largest
            deceleration is (2 |v_0| + |e_0| / tau) / tau: 0.1 s brings 1.5 m/s to rest at
            about 30 m/s^2, 3 times the weight, within the motors' envelope.
        rest_height: CoM height above the landed foot's ground at rest (m); None: the
            initial crouch's (the paper's pose, a known balance).
        posture: (hip, ankle) joint angles the legs reach for the ground with (rad); None:
            the feet placed by :func:`placement_posture` (flat, at the capture point).
        rest_speed: the CoM speed below which the robot counts as at rest (m/s), for the
            summary's time to rest.
    """

    settle_s: float = 0.1
    rest_height: float | None = None
    posture: tuple[float, float] | None = None
    rest_speed: float = 0.05

    def __post_init__(self) -> None:
        if not (finite_number(self.settle_s) and MIN_SETTLE_S <= self.settle_s <= MAX_SETTLE_S):
            raise ConfigError(
                f"landing settle_s must be in [{MIN_SETTLE_S}, {MAX_SETTLE_S}] s, got "
                f"{self.settle_s}"
            )
        if self.rest_height is not None and not (
            finite_number(self.rest_height) and self.rest_height > 0
        ):
            raise ConfigError(f"landing rest_height_m must be > 0, got {self.rest_height}")
        if self.posture is not None and (
            not isinstance(self.posture, tuple | list)
            or len(self.posture) != 2
            or not all(finite_number(a) for a in self.posture)
        ):
            raise ConfigError(f"landing posture must be two finite angles, got {self.posture}")

        if not (finite_number(self.rest_speed) and self.rest_speed > 0):
            raise ConfigError(f"landing rest_speed_mps must be > 0, got {self.rest_speed}")


def settle_profile(
    error0: np.ndarray, velocity0: np.ndarray, tau: float, s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The critically damped path from (e_0, v_0) to rest at 0, at time ``s`` after its start.

    .. math::

        e(s) = (e_0 + b s) e^{-s/\\tau}, \\quad b = v_0 + e_0 / \\tau,

    so e(0) = e_0, e'(0) = v_0, and e, e' and e'' decay to 0 without oscillating (e crosses
    0 at most once).

    Args:
        error0: e_0, the start's offset from the rest point (m), any shape.
        velocity0: v_0, the start's velocity (m/s), the shape of ``error0``.
        tau: the time constant (s), > 0.
        s: time since the start (s), >= 0.

    Returns:
        (e, e', e'') at ``s`` (m, m/s, m/s^2).
    """
    b = velocity0 + error0 / tau
    decay = math.exp(-s / tau)
    error = (error0 + b * s) * decay
    velocity = (velocity0 - b * s / tau) * decay
    acceleration = (b * s / tau - b - velocity0) / tau * decay
    return error, velocity, acceleration


PLACEMENT_ANKLE_RANGE = (math.radians(10.0), math.radians(130.0))
"""Ankle flexions (rad) :func:`placement_posture` chooses from: over this range, with the toe
flat, the foot's middle moves monotonically from 0 to about 16 cm ahead of the CoM (at 10
deg of pitch); nearer the straight leg no stroke is left, deeper the foot comes back under
the body."""


def placement_posture(
    robot: RavenModel, data: pin.Data, q: np.ndarray, speed: float, iterations: int = 12
) -> tuple[float, float]:
    """The (hip, ankle) that lay the feet flat at the capture point of the CoM's forward speed.

    The CoM over a foot that holds the pitch moves like an inverted pendulum of height h
    about the foot's centre of pressure: it comes to rest above the foot when the foot lands
    a distance v_x / omega ahead of the CoM, omega = sqrt(g / h) (the capture point; h the
    CoM's height above the foot in the landing posture). At the body pitch of ``q`` the toe
    at its spring's rest lies flat when the chain of absolute angles closes, pitch + hip +
    ankle + theta3 = 360 deg (the paper's Table 2 chain with toe = 0), which leaves the
    ankle free: it is found by bisection over :data:`PLACEMENT_ANKLE_RANGE` so that the mean
    of the feet's middles (toe joint point and toe tip) is that distance ahead of the whole
    robot's CoM, clipped to what the range reaches. h is updated from the posture found and
    the search repeated twice. Both legs get the same angles (3D: sagittal placement).

    Args:
        robot: RAVEN.
        data: a scratch ``pin.Data`` of ``robot.model`` (overwritten).
        q: the configuration now (the base's pitch is kept).
        speed: v_x, the CoM's forward speed (m/s).
        iterations: bisection steps (12: 0.03 deg).

    Returns:
        (hip, ankle) in rad.
    """
    import pinocchio as pin

    theta3 = robot.params.leg.theta3
    if robot.kind == "planar":
        pitch = float(q[2])
    else:
        rot = pin.Quaternion(q[3:7] / np.linalg.norm(q[3:7])).toRotationMatrix()
        pitch = math.atan2(rot[2, 0], rot[0, 0])
    closure = 2.0 * math.pi - theta3 - pitch
    trial = q.copy()

    def geometry(ankle: float) -> tuple[float, float]:
        """(foot middles ahead of the CoM, CoM height above them) at this ankle (m)."""
        for f in robot.feet:
            trial[f.hip_q], trial[f.ankle_q], trial[f.toe_q] = closure - ankle, ankle, 0.0
        pin.centerOfMass(robot.model, data, trial)
        pin.updateFramePlacements(robot.model, data)
        middles = (
            np.mean(
                [
                    data.oMf[f.points[0][1]].translation + data.oMf[f.toe_tip_frame].translation
                    for f in robot.feet
                ],
                axis=0,
            )
            / 2.0
        )
        com = data.com[0]
        return float(middles[0] - com[0]), float(com[2] - middles[2])

    lo0, hi0 = PLACEMENT_ANKLE_RANGE  # the offset decreases with the flexion
    ankle = 0.5 * (lo0 + hi0)
    for _ in range(3):
        height = max(geometry(ankle)[1], 1e-3)
        ahead = speed * math.sqrt(height / GRAVITY)
        lo, hi = lo0, hi0
        if ahead >= geometry(lo)[0]:
            ankle = lo
        elif ahead <= geometry(hi)[0]:
            ankle = hi
        else:
            for _ in range(iterations):
                mid = 0.5 * (lo + hi)
                if geometry(mid)[0] > ahead:
                    lo = mid
                else:
                    hi = mid
            ankle = 0.5 * (lo + hi)
    return closure - ankle, ankle
