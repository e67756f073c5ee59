"""Starting poses that can stand: feet on the ground, CoM over the support polygon.

:func:`standing_configuration` is a small inverse-kinematics solve (Gauss-Newton with
minimum-norm least-squares steps from the given pose): every contact point of the stance feet
at the ground height, the others lifted, and the CoM's horizontal position at the centroid of
the stance points. :func:`legged_initial_state` builds a run's start from it.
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

from raven_wbc.core.contact import ContactState, initial_contact
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import StateError, UnknownNameError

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
    stance: Sequence[str] | None = None,
    lift: float = 0.05,
    ground_height: float = 0.0,
    max_iterations: int = 100,
    tolerance: float = 1e-10,
) -> np.ndarray:
    """A configuration near ``q`` with the stance feet on the ground, CoM over their centroid.

    Args:
        robot: the robot.
        q: starting configuration (default ``robot.q0``).
        stance: the feet on the ground (default every foot); the others are lifted.
        lift: height (m) of the lifted feet's points above the ground.
        ground_height: height of the ground (m).
        max_iterations: Gauss-Newton iterations at most.
        tolerance: largest residual accepted (m).

    Returns:
        The configuration (joint limits respected).

    Raises:
        UnknownNameError: a stance foot the robot does not have.
        StateError: the solve did not converge (the feet cannot all reach the ground with the
            CoM over them from this pose); the message gives the residual.
    """
    model = robot.model
    data = model.createData()
    q = robot.check_configuration(robot.q0 if q is None else q, limits=False).copy()
    names = [f.name for f in robot.feet]
    chosen = names if stance is None else list(stance)
    for name in chosen:
        if name not in names:
            raise UnknownNameError("foot", name, names)
    if not chosen:
        raise StateError("stance", "names no foot: a robot stands on at least one")
    frames = [fid for f in robot.feet if f.name in chosen for _, fid in f.points]
    lifted = [fid for f in robot.feet if f.name not in chosen for _, fid in f.points]
    axes = list(_horizontal(robot))
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    first = 7 if robot.free_flyer else 0
    residual = math.inf
    for _ in range(max_iterations):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        com = pin.centerOfMass(model, data, q)
        com_jac = pin.jacobianCenterOfMass(model, data, q)
        down = np.array([data.oMf[f].translation for f in frames])
        down_jac = [pin.getFrameJacobian(model, data, f, WORLD)[:3] for f in frames]
        up = np.array([data.oMf[f].translation[2] for f in lifted])
        up_jac = [pin.getFrameJacobian(model, data, f, WORLD)[2] for f in lifted]
        centroid = down.mean(axis=0)
        centroid_jac = np.sum(down_jac, axis=0) / len(down_jac)
        error = np.concatenate(
            [down[:, 2] - ground_height, up - ground_height - lift, com[axes] - centroid[axes]]
        )
        jac = np.vstack(
            [
                np.array([j[2] for j in down_jac]),
                np.array(up_jac).reshape(len(lifted), model.nv),
                com_jac[axes] - centroid_jac[axes],
            ]
        )
        residual = float(np.abs(error).max())
        if residual <= tolerance:
            return q
        step = -np.linalg.lstsq(jac, error, rcond=1e-10)[0]
        q = pin.integrate(model, q, step)
        q[first:] = np.clip(q[first:], lo[first:], hi[first:])
    raise StateError(
        "starting pose",
        f"cannot put the stance feet on the ground with the CoM over them near this pose "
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
            "support polygon of the points on the ground; start from a pose with the CoM over "
            'the feet ([initial] pose = "standing" in a scenario, '
            "raven_wbc.robots.stance.standing_configuration(robot, q) in Python)",
        )
    return margin


POSES = ("reference", "standing")
"""``[initial] pose``: the configuration as given, or moved to stand
(:func:`~raven_wbc.robots.stance.standing_configuration`)."""


def legged_initial_state(
    robot: RobotModel,
    pose: str,
    q: np.ndarray | None = None,
    *,
    stance: Sequence[str] | None = None,
    lift: float = 0.05,
) -> tuple[np.ndarray, np.ndarray, ContactState]:
    """(q0, v0, contact0): the configuration (or its standing version), stance points down.

    A point foot on the ground starts in TIP (its one point down), any other in FLAT (all its
    points); a foot not in ``stance`` (default: every foot) starts in FLIGHT, ``lift`` above.

    Raises:
        UnknownNameError: a stance foot the robot does not have.
    """
    q0 = robot.q0.copy() if q is None else np.asarray(q, dtype=float).copy()
    names = [f.name for f in robot.feet]
    down = names if stance is None else list(stance)
    if pose == "standing":
        q0 = standing_configuration(robot, q0, stance=down, lift=lift)
    for name in down:
        if name not in names:
            raise UnknownNameError("foot", name, names)
    phases = tuple(
        ("TIP" if len(f.points) == 1 else "FLAT") if f.name in down else "FLIGHT"
        for f in robot.feet
    )
    return q0, np.zeros(robot.nv), initial_contact(robot, q0, phases)
