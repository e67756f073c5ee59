r"""Physical bounds on what a controller can do: a take-off push's friction, a sideways push.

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

A standing bound too: the largest sideways push the 3D model's flat soles carry
(:func:`lateral_push_bound`, feet on their footprints).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from raven_wbc.core.values import GRAVITY
from raven_wbc.exceptions import ModelError, StateError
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


def _checked_vector(name: str, value: np.ndarray) -> np.ndarray:
    """``value`` as a finite world vector (3,), else StateError naming it."""
    try:
        vector = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        vector = np.empty(0)
    if vector.shape != (3,) or not np.isfinite(vector).all():
        raise StateError(name, f"must be 3 finite numbers (a world vector), got {value!r}")
    return vector


def _sagittal_direction(direction: np.ndarray) -> np.ndarray:
    """The unit sagittal (x, z) part of a world ``direction``, else StateError."""
    d = _sagittal(_checked_vector("direction", direction))
    norm = float(np.linalg.norm(d))
    if norm < 1e-12:
        raise StateError("direction", f"has no sagittal (x, z) part, got {direction!r}")
    return d / norm


def push_reach(robot: RavenModel, q0: np.ndarray, direction: np.ndarray) -> float:
    """Hip travel (m) along the world ``direction`` (3,) from ``q0`` until a leg is straight.

    Each foot's toe joint point stays; the hip may be anywhere within the straight leg's
    length of it (the leg's distance from the hip to the toe joint with the ankle at its
    straight stop). With several legs (3D) the shortest reach: the first leg to straighten
    ends the push (on a step the lower foot's).
    """
    q0 = robot.check_configuration(q0, name="q0", limits=False)
    d = _sagittal_direction(direction)
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q0)
    base = robot.frame_id("base")
    hip = _sagittal(data.oMf[base].translation)
    offsets = [hip - _sagittal(data.oMf[foot.toe_joint_frame].translation) for foot in robot.feet]
    straight = q0.copy()
    for foot in robot.feet:
        straight[foot.ankle_q] = model.lowerPositionLimit[foot.ankle_q]
    pin.framesForwardKinematics(model, data, straight)
    reaches = []
    for foot, offset in zip(robot.feet, offsets, strict=True):
        radius = float(
            np.linalg.norm(
                _sagittal(data.oMf[foot.toe_joint_frame].translation - data.oMf[base].translation)
            )
        )
        along = float(offset @ d)
        reaches.append(-along + math.sqrt(max(along**2 - float(offset @ offset) + radius**2, 0.0)))
    return min(reaches)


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

    Raises:
        StateError: q0 malformed, a direction without a sagittal part, a speed not > 0, a
            thrust that is not a finite (3,) vector, or a start whose leg is already straight
            along the direction (no reach).
    """
    number = isinstance(speed, int | float) and not isinstance(speed, bool)
    if not (number and math.isfinite(speed) and speed > 0):
        raise StateError("speed", f"must be a take-off speed > 0 in m/s, got {speed!r}")
    thrust_world = _checked_vector("thrust_world", thrust_world)
    reach = push_reach(robot, q0, direction)
    if not reach > 0.0:
        raise StateError("q0", f"leaves no reach along the direction ({reach:.3g} m)")
    accel = speed**2 / (2.0 * reach)
    d = _sagittal_direction(direction)
    mass = robot.total_mass
    ground = mass * accel * d + np.array([0.0, mass * GRAVITY]) - _sagittal(thrust_world)
    ratio = abs(ground[0]) / ground[1] if ground[1] > 0.0 else math.inf
    return PushBound(reach, accel, float(ratio))


class LateralPushBound(NamedTuple):
    """The largest steady sideways push (N) at a frame that flat soles carry (at rest).

    Attributes:
        fixed_loads: each foot's normal load and the forward place of its centre of pressure
            kept (what the legs' torques fix: see :func:`lateral_push_bound`).
        hull: the whole load free to move within the hull of every sole's points (a
            controller that also moves normal load from one foot to the other).
        height: the push's height above the ground (m).
    """

    fixed_loads: float
    hull: float
    height: float


def _upper_edge(points: np.ndarray, x: float) -> float:
    """The largest y (m) of the convex hull of the 2D ``points`` at abscissa ``x``."""
    best = -math.inf
    for a in points:
        for b in points:
            if a[0] <= x <= b[0] and b[0] > a[0]:
                best = max(best, float(a[1] + (b[1] - a[1]) * (x - a[0]) / (b[0] - a[0])))
    return best


def lateral_push_bound(
    robot: RavenModel,
    q: np.ndarray,
    point_forces: np.ndarray,
    frame: str = "body_com",
    side: int = 1,
    ground_height: float = 0.0,
) -> LateralPushBound:
    r"""The largest steady sideways push (N) at ``frame`` that the feet's soles carry.

    For the 3D model standing on its footprints (``footprint=True``), at rest at ``q`` with
    the ground's forces on each foot's points ``point_forces`` (n_feet, P, 3; N, world; e.g.
    a log's :meth:`~raven_wbc.sim.log.SimLog.foot_point_forces` at one step), for a push
    along +y (``side = 1``) or -y (``side = -1``), the soles on the ground at
    ``ground_height`` (m). Both soles flat lock the robot sideways,
    so a push F at height h moves nothing until the contact forces can no longer balance
    its roll moment F h. The ground's horizontal forces act at the ground and carry none of
    it; the normal forces carry it by moving their centres of pressure sideways. Each leg's
    joints turn about the lateral axis, so its torques fix its foot's sagittal load: the
    normal force :math:`f_i` and its centre of pressure's forward place :math:`x_i`. With
    those kept (for +y),

    .. math:: F_{fixed} = \frac{1}{h} \sum_i f_i \, (y^{edge}_i(x_i) - y_i),

    :math:`y^{edge}_i(x)` the +y edge of foot i's hull at x and :math:`y_i` its centre of
    pressure, h the frame's height above the soles. With the load free between the feet (a
    controller that pushes harder with one leg) the bound is the hull of both soles':
    :math:`F_{hull} = \frac{1}{h} \sum_i f_i \, (y^{edge}(x) - y)`, x, y the whole load's
    centre of pressure.

    Raises:
        ModelError: a foot without a footprint (its line has no lateral extent).
        StateError: ``q`` malformed; ``point_forces`` not (n_feet, >= 4, 3) finite forces;
            a point pulling, a foot not loaded, a sole point off the ground (the soles must
            be flat on it, to 0.1 mm), or ``frame`` not at least 1 mm above the soles;
            ``side`` not the integer +1 or -1.
    """
    if not all(f.many_points for f in robot.feet):
        raise ModelError(
            "lateral_push_bound needs the feet's footprints (load_raven('3d', footprint=True)): "
            "a two-point foot's line carries no roll moment"
        )
    if isinstance(side, bool) or not isinstance(side, int) or side not in (1, -1):
        raise StateError("side", f"must be +1 (push along +y) or -1 (along -y), got {side!r}")
    q = robot.check_configuration(q)
    n_points = max(len(f.points) for f in robot.feet)
    try:
        forces = np.asarray(point_forces, dtype=float)
    except (TypeError, ValueError):
        message = f"must be an array of forces, got {point_forces!r}"
        raise StateError("point_forces", message) from None
    if forces.ndim != 3 or forces.shape[0] != len(robot.feet) or forces.shape[1] < n_points:
        raise StateError(
            "point_forces",
            f"must be (n_feet = {len(robot.feet)}, >= {n_points}, 3) N, got {forces.shape}",
        )
    if forces.shape[2] != 3 or not np.isfinite(forces).all():
        raise StateError("point_forces", "must be finite world forces (x, y, z) per point")
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    mirror = np.array([1.0, float(side)])  # a -y push is a +y push of the mirrored soles
    ground_points: list[np.ndarray] = []
    loads: list[float] = []
    cops: list[np.ndarray] = []
    heights: list[float] = []
    fixed = 0.0
    for i, foot in enumerate(robot.feet):
        placed = np.array([data.oMf[fid].translation for _, fid in foot.points])
        pts = placed[:, :2] * mirror
        fz = forces[i, : len(pts), 2]
        if fz.min() < -1e-9 or fz.sum() <= 0.0:
            raise StateError(
                "point_forces",
                f"foot {foot.name!r}: its normal forces {fz.tolist()} N must push and carry "
                "a load (the robot standing on both soles)",
            )
        if np.abs(placed[:, 2] - ground_height).max() > 1e-4:
            raise StateError(
                "q",
                f"foot {foot.name!r}: its sole is not flat on the ground at {ground_height} m "
                f"(heights {placed[:, 2].round(5).tolist()} m)",
            )
        heights.extend(float(z) for z in placed[:, 2])
        cop = fz @ pts / fz.sum()
        fixed += float(fz.sum()) * (_upper_edge(pts, float(cop[0])) - float(cop[1]))
        ground_points.append(pts)
        loads.append(float(fz.sum()))
        cops.append(cop)
    total = sum(loads)
    cop = np.asarray(loads) @ np.vstack(cops) / total
    whole = total * (_upper_edge(np.vstack(ground_points), float(cop[0])) - float(cop[1]))
    height = float(data.oMf[robot.frame_id(frame)].translation[2] - np.mean(heights))
    if height < 1e-3:
        raise StateError(
            "frame", f"{frame!r} is {height:.4g} m above the soles: it must be 1 mm above or more"
        )
    return LateralPushBound(fixed / height, whole / height, height)
