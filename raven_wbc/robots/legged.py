"""Any legged robot as a :class:`~raven_wbc.core.model.RobotModel`: :func:`legged_robot`.

The controllers and the simulator need a Pinocchio model, its feet (named contact frames,
optionally with an offset) and its actuated joints. :func:`legged_robot` builds that from any
free-flyer ``pin.Model``; :mod:`raven_wbc.robots.erd` uses it for example-robot-data robots.

Contact points are frames fixed to the feet: one point (a point foot), two (a line foot:
``JOINT_POINT`` = heel, ``TIP`` = toe) or more (a flat sole given as its corners, each a
:class:`~raven_wbc.core.feet.SolePoint`; they must be fixed to one body and lie in one plane).

>>> import example_robot_data                                      # doctest: +SKIP
>>> talos = example_robot_data.load("talos_legs")                  # doctest: +SKIP
>>> corners = [(x, y, 0.0) for x in (-0.105, 0.105) for y in (-0.065, 0.065)]
>>> feet = {side: [ContactPoint(f"{side}_sole_link", c) for c in corners]
...         for side in ("left", "right")}
>>> robot = legged_robot(talos.model, feet, name="talos_soles",
...                      q0=talos.model.referenceConfigurations["half_sitting"])  # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from raven_wbc.core.feet import ContactElement, Element, Foot, SolePoint
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import FrameNotFoundError, ModelError

PLACEHOLDER_LIMIT = 1000.0
"""A model torque (N m) or speed (rad/s) limit this large is a placeholder, not a limit."""

POINT_ELEMENTS = (Element.TIP, Element.JOINT_POINT)
"""Elements of a foot's points in order: a point foot's one point is its TIP."""


@dataclass(frozen=True)
class ContactPoint:
    """A ground-contact point: a frame and an offset (m) in that frame.

    Raises:
        ModelError: the offset is not three finite numbers.
    """

    frame: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        try:
            offset = np.asarray(self.offset, dtype=float)
        except (TypeError, ValueError):
            offset = np.zeros(0)
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise ModelError(
                f"contact point on {self.frame!r}: offset must be 3 finite numbers (m), "
                f"got {self.offset!r}"
            )


def point_elements(count: int) -> tuple[ContactElement, ...]:
    """The contact elements of a foot's ``count`` points, in order.

    One point is a ``TIP``, two are ``JOINT_POINT`` (heel) and ``TIP`` (toe), more are
    ``SolePoint(0, count)`` ... ``SolePoint(count - 1, count)``.
    """
    if count == 1:
        return POINT_ELEMENTS[:1]
    if count == 2:
        return (Element.JOINT_POINT, Element.TIP)
    return tuple(SolePoint(k, count) for k in range(count))


def legged_robot(
    model: pin.Model,
    feet: Mapping[str, Sequence[str | ContactPoint]],
    *,
    name: str,
    actuated: Sequence[str] | str = "all",
    q0: np.ndarray | None = None,
    friction_coefficient: float = 0.8,
    torque_limit: np.ndarray | float | None = None,
    speed_limit: np.ndarray | float | None = None,
    torque_scale: dict[str, float] | None = None,
    visual_model: pin.GeometryModel | None = None,
    base_frame: str = "root_joint",
) -> RobotModel:
    """A :class:`RobotModel` of any free-flyer Pinocchio model with named contact frames.

    Args:
        model: the model (free-flyer root); it is copied, and points with an offset are
            added to the copy as frames named ``<foot>_point<k>``.
        feet: {foot name: its points}: one (a point foot), two (heel then toe: a line foot)
            or more (a flat sole: e.g. its four corners; fixed to one body, in one plane);
            a point is a frame name or a :class:`ContactPoint`.
        name: robot name.
        actuated: actuated joint names, or ``"all"`` (every 1-DoF joint).
        q0: nominal configuration; default the model's ``neutral``. It is shifted vertically
            so that the lowest contact point is at z = 0.
        friction_coefficient: Coulomb friction of the feet.
        torque_limit: per actuated joint (or one value, N m); default the model's
            ``effortLimit``, refused when it is a placeholder (>= :data:`PLACEHOLDER_LIMIT`,
            as example-robot-data's 1000 N m): "no torque excess" would mean nothing. The
            envelope is a box (no speed droop).
        speed_limit: per actuated joint (or one value, rad/s); default ``velocityLimit``,
            refused when it is a placeholder (>= :data:`PLACEHOLDER_LIMIT` rad/s).
        torque_scale: weakened actuators {joint: fraction in (0, 1]}.
        visual_model: visual meshes for meshcat.
        base_frame: the base's frame (orientation tasks, pushes).

    Raises:
        ModelError: not a free flyer, a foot with no points, a sole whose points are not on
            one body or not in one plane or coincide, bad limits.
        FrameNotFoundError: a contact frame the model does not have (the message lists them).
    """
    if not isinstance(model, pin.Model):
        raise ModelError(f"{name}: model must be a pinocchio.Model, got {type(model).__name__}")
    if model.njoints < 2 or model.joints[1].shortname() != "JointModelFreeFlyer":
        raise ModelError(f"{name}: the model's root joint must be a free flyer")
    if not isinstance(feet, Mapping):
        raise ModelError(
            f"{name}: feet must map foot names to their points, e.g. {{'left': ['l_sole']}}, "
            f"got {type(feet).__name__}"
        )
    if not feet:
        raise ModelError(f"{name}: a legged robot needs at least one foot")
    if q0 is not None:
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (model.nq,) or not np.all(np.isfinite(q0)):
            raise ModelError(
                f"{name}: q0 must be {model.nq} finite numbers, got shape {q0.shape}"
                + ("" if q0.shape != (model.nq,) else " with NaN or inf")
            )
    model = pin.Model(model)  # a copy: the contact frames are added to it, not to the caller's
    frame_names = [f.name for f in model.frames]
    built: list[Foot] = []
    for foot_name, points in feet.items():
        if isinstance(points, str | ContactPoint):
            raise ModelError(
                f"{name}: foot {foot_name!r} must list its points, e.g. [{points!r}], "
                f"got {points!r}"
            )
        if len(points) < 1:
            raise ModelError(
                f"{name}: foot {foot_name!r} has no contact point; a foot has one (point "
                "foot), two (heel and toe) or more (a sole's corners)"
            )
        pts: list[tuple[ContactElement, int]] = []
        elements = point_elements(len(points))
        for k, (element, point) in enumerate(zip(elements, points, strict=True)):
            if not isinstance(point, str | ContactPoint):
                raise ModelError(
                    f"{name}: foot {foot_name!r} point {k} must be a frame name or a "
                    f"ContactPoint, got {point!r}"
                )
            spec = point if isinstance(point, ContactPoint) else ContactPoint(str(point))
            if spec.frame not in frame_names:
                raise FrameNotFoundError(spec.frame, frame_names)
            fid = model.getFrameId(spec.frame)
            if any(spec.offset):
                parent = model.frames[fid]
                placement = parent.placement * pin.SE3(np.eye(3), np.array(spec.offset))
                label = f"{foot_name}_point{k}"
                if model.existFrame(label):
                    # addFrame would return that frame, wherever it is: reuse it only if it
                    # is this point (a model that went through legged_robot before).
                    old = model.frames[model.getFrameId(label)]
                    if old.parentJoint != parent.parentJoint or not old.placement.isApprox(
                        placement, 1e-12
                    ):
                        raise ModelError(
                            f"{name}: the model already has a frame {label!r} elsewhere: "
                            "rename the foot or build from the original model"
                        )
                fid = model.addFrame(
                    pin.Frame(label, parent.parentJoint, fid, placement, pin.FrameType.OP_FRAME),
                    False,  # no inertia to append
                )
            pts.append((element, fid))
        try:
            built.append(Foot(name=foot_name, points=tuple(pts)))
        except ModelError as exc:
            raise ModelError(f"{name}: {exc}") from None
    if actuated == "all":
        actuated = [
            model.names[j]
            for j in range(2, model.njoints)
            if model.nvs[j] == 1 and model.joints[j].shortname() != "JointModelFreeFlyer"
        ]
    q = pin.neutral(model) if q0 is None else np.asarray(q0, dtype=float).copy()
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    lowest = min(float(data.oMf[fid].translation[2]) for f in built for _, fid in f.points)
    q[2] -= lowest
    for given, limits, label, unit in (
        (torque_limit, model.effortLimit, "torque_limit", "N m"),
        (speed_limit, model.velocityLimit, "speed_limit", "rad/s"),
    ):
        if given is not None or not all(model.existJointName(j) for j in actuated):
            continue  # given limits (or unknown joints, refused by RobotModel)
        values = np.array([limits[model.idx_vs[model.getJointId(j)]] for j in actuated])
        bad = [j for j, x in zip(actuated, values, strict=True) if not x < PLACEHOLDER_LIMIT]
        if bad:
            raise ModelError(
                f"{name}: the model's {label} of {bad[:3]}{' ...' if len(bad) > 3 else ''} is "
                f"{values.max():g} {unit}, a placeholder (>= {PLACEHOLDER_LIMIT:g}); give "
                f"{label}= (the real actuators' limits) so that the limits mean something"
            )
    return RobotModel(
        model,
        built,
        list(actuated),
        q,
        name=name,
        kind="3d",
        friction_coefficient=friction_coefficient,
        torque_limit=None if torque_limit is None else np.asarray(torque_limit, dtype=float),
        speed_limit=None if speed_limit is None else np.asarray(speed_limit, dtype=float),
        speed_droop=False,
        torque_scale=torque_scale,
        visual_model=visual_model,
        base_frame=base_frame,
    )
