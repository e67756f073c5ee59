"""Starting poses that can stand: feet on the ground, CoM over the support polygon.

:func:`standing_configuration` is a small inverse-kinematics solve (damped Gauss-Newton,
minimum-norm steps from the given pose): every contact point of the feet at the ground height
and the CoM's horizontal position at the centroid of those points.
:func:`support_margin` measures how far the CoM's ground projection lies inside the support
polygon (the convex hull of the points touching the ground); :func:`check_balanced` raises
when it lies outside, naming the offset. A planar (x-z) model's polygon is the segment of its
points' x.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import StateError

WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
LINE_TOLERANCE = 1e-3
"""m: a CoM this close to a degenerate (line or point) support counts as over it."""


def _contact_frames(robot: RobotModel) -> list[int]:
    return [fid for foot in robot.feet for _, fid in foot.points]


def _horizontal(robot: RobotModel) -> tuple[int, ...]:
    return (0,) if robot.kind == "planar" else (0, 1)


def standing_configuration(
    robot: RobotModel,
    q: np.ndarray | None = None,
    *,
    ground_height: float = 0.0,
    max_iterations: int = 100,
    tolerance: float = 1e-10,
) -> np.ndarray:
    """A configuration near ``q`` with every foot point on the ground, CoM over their centroid.

    Args:
        robot: the robot.
        q: starting configuration (default ``robot.q0``).
        ground_height: height of the ground (m).
        max_iterations: Gauss-Newton iterations at most.
        tolerance: largest residual accepted (m).

    Returns:
        The configuration (joint limits respected).

    Raises:
        StateError: the solve did not converge (the feet cannot all reach the ground with the
            CoM over them from this pose); the message gives the residual.
    """
    model = robot.model
    data = model.createData()
    q = robot.check_configuration(robot.q0 if q is None else q, limits=False).copy()
    frames = _contact_frames(robot)
    axes = _horizontal(robot)
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    first = 7 if robot.free_flyer else 0
    residual = math.inf
    for _ in range(max_iterations):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        com = pin.centerOfMass(model, data, q)
        com_jac = pin.jacobianCenterOfMass(model, data, q)
        points = np.array([data.oMf[f].translation for f in frames])
        jacs = [pin.getFrameJacobian(model, data, f, WORLD)[:3] for f in frames]
        centroid = points.mean(axis=0)
        centroid_jac = sum(jacs) / len(jacs)
        error = np.concatenate([points[:, 2] - ground_height, [com[a] - centroid[a] for a in axes]])
        jac = np.vstack(
            [np.array([j[2] for j in jacs]), com_jac[list(axes)] - centroid_jac[list(axes)]]
        )
        residual = float(np.abs(error).max())
        if residual <= tolerance:
            return q
        step = -np.linalg.lstsq(jac, error, rcond=1e-10)[0]
        q = pin.integrate(model, q, step)
        q[first:] = np.clip(q[first:], lo[first:], hi[first:])
    raise StateError(
        "starting pose",
        f"cannot put every foot point on the ground with the CoM over them near this pose "
        f"(residual {residual:.3g} m after {max_iterations} iterations)",
    )


def support_margin(
    robot: RobotModel, q: np.ndarray, points_world: Sequence[np.ndarray] | None = None
) -> float:
    """Signed distance (m) of the CoM's ground projection inside the support polygon.

    Positive inside (the distance to the nearest edge), negative outside (minus the distance
    to the polygon). Collinear points (two point feet, a line foot) or a single point give a
    degenerate polygon: the distance to it, negated (0 on it).

    Args:
        robot: the robot.
        q: configuration.
        points_world: the points touching the ground (world, m); default every foot point.
    """
    data = robot.model.createData()
    com = pin.centerOfMass(robot.model, data, q)
    if points_world is None:
        pin.framesForwardKinematics(robot.model, data, q)
        points_world = [data.oMf[f].translation for f in _contact_frames(robot)]
    pts = np.array(points_world, dtype=float)
    if robot.kind == "planar":
        x, lo, hi = com[0], pts[:, 0].min(), pts[:, 0].max()
        return float(min(x - lo, hi - x)) if hi > lo else -abs(float(x - lo))
    return _polygon_margin(com[:2], pts[:, :2])


def _hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (counter-clockwise, Andrew's monotone chain) of 2D points."""
    pts = sorted({(float(x), float(y)) for x, y in points})
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o: tuple, a: tuple, b: tuple) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 1e-12:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 1e-12:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    d = b - a
    t = 0.0 if not d.any() else float(np.clip((p - a) @ d / (d @ d), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * d)))


def _polygon_margin(p: np.ndarray, points: np.ndarray) -> float:
    hull = _hull(points)
    if len(hull) == 1:
        return -float(np.linalg.norm(p - hull[0]))
    if len(hull) == 2:
        return -_segment_distance(p, hull[0], hull[1])
    edges = list(zip(hull, np.roll(hull, -1, axis=0), strict=True))
    inside = all(
        (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) >= 0 for a, b in edges
    )
    distance = min(_segment_distance(p, a, b) for a, b in edges)
    return distance if inside else -distance


def check_balanced(
    robot: RobotModel,
    q: np.ndarray,
    points_world: Sequence[np.ndarray] | None = None,
    *,
    tolerance: float = LINE_TOLERANCE,
) -> float:
    """:func:`support_margin`, or :class:`StateError` when the CoM is outside by > ``tolerance``.

    Raises:
        StateError: an unbalanced start, naming how far the CoM is outside.
    """
    margin = support_margin(robot, q, points_world)
    if margin < -tolerance:
        raise StateError(
            "starting pose",
            f"cannot stand: the CoM's ground projection is {1000 * -margin:.1f} mm outside the "
            "support polygon of the points on the ground; start from "
            "raven_wbc.robots.stance.standing_configuration(robot, q) or a pose with the CoM "
            "over the feet",
        )
    return margin
