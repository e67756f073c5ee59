r"""The friction a take-off push needs at the least: a physical bound on what a controller can do.

From the crouch the hip can travel along a direction d until the leg is straight: the push's
*reach* (:func:`push_reach`). Reaching the take-off speed v within that travel needs at least
the constant acceleration a = v^2 / (2 L). Seen as a point mass m with the propeller's force T,
the ground must then supply

.. math:: F = m a d + m g \hat z - T,

and Coulomb friction allows it only if :math:`|F_x| \le \mu F_z`. While the ground pushes
forward (:math:`m a d_x \ge T_x`) and the thrust does not carry the weight
(:math:`T_z < m g`), the ratio grows with a, and any push reaching v within the reach has a
moment at which its acceleration is at least a: :func:`push_friction_bound` is then a lower
bound on the peak friction ratio any push along d to v needs. If it exceeds the ground's mu,
v along d is out of reach whatever the controller does (the bound ignores the pitch balance,
which only adds to the need).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from raven_wbc.core.values import GRAVITY
from raven_wbc.robots.raven.model import RavenModel


class PushBound(NamedTuple):
    """The least friction a push needs (see the module docstring).

    Attributes:
        reach: hip travel along d from the start before the leg is straight (m).
        acceleration: the least constant acceleration reaching the speed in it (m/s^2).
        friction_ratio: |F_x| / F_z of the point-mass ground force at that acceleration.
    """

    reach: float
    acceleration: float
    friction_ratio: float


def _sagittal(vector: np.ndarray) -> np.ndarray:
    return np.array([vector[0], vector[2]])


def push_reach(robot: RavenModel, q0: np.ndarray, direction: np.ndarray) -> float:
    """Hip travel (m) along the world ``direction`` (3,) from ``q0`` until the leg is straight.

    The toe joint point stays; the hip may be anywhere within the straight leg's length of it
    (the leg's distance from the hip to the toe joint with the ankle at its straight stop).
    """
    model = robot.model
    foot = robot.feet[0]
    data = model.createData()
    pin.framesForwardKinematics(model, data, q0)
    hip = _sagittal(data.oMf[robot.frame_id("base")].translation)
    offset = hip - _sagittal(data.oMf[foot.toe_joint_frame].translation)
    straight = q0.copy()
    straight[foot.ankle_q] = model.lowerPositionLimit[foot.ankle_q]
    pin.framesForwardKinematics(model, data, straight)
    radius = float(
        np.linalg.norm(
            _sagittal(
                data.oMf[foot.toe_joint_frame].translation
                - data.oMf[robot.frame_id("base")].translation
            )
        )
    )
    d = _sagittal(np.asarray(direction, dtype=float))
    d = d / np.linalg.norm(d)
    along = float(offset @ d)
    return -along + math.sqrt(max(along**2 - float(offset @ offset) + radius**2, 0.0))


def push_friction_bound(
    robot: RavenModel,
    q0: np.ndarray,
    direction: np.ndarray,
    speed: float,
    thrust_world: np.ndarray,
) -> PushBound:
    """The least friction ratio a push along ``direction`` to ``speed`` needs (see above).

    Args:
        robot: RAVEN.
        q0: the start (feet on the ground).
        direction: the take-off direction in the world (3,).
        speed: the take-off speed (m/s).
        thrust_world: the propeller's world force during the push (3,), N.
    """
    reach = push_reach(robot, q0, direction)
    accel = speed**2 / (2.0 * reach)
    d = _sagittal(np.asarray(direction, dtype=float))
    d = d / np.linalg.norm(d)
    mass = robot.total_mass
    ground = mass * accel * d + np.array([0.0, mass * GRAVITY]) - _sagittal(thrust_world)
    ratio = abs(ground[0]) / ground[1] if ground[1] > 0.0 else math.inf
    return PushBound(reach, accel, float(ratio))
