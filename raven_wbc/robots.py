"""Any legged robot as a :class:`~raven_wbc.model.RobotModel`, and example-robot-data robots.

The controllers and the simulator need a Pinocchio model, its feet (named contact frames,
optionally with an offset) and its actuated joints. :func:`legged_robot` builds that from any
free-flyer ``pin.Model``; :func:`load_robot` does it for the robots of example-robot-data
(``example_robot_data.load``) listed in :data:`ROBOTS`, with their meshes for meshcat.

>>> from raven_wbc.robots import load_robot
>>> solo = load_robot("solo12")        # doctest: +SKIP
>>> [f.name for f in solo.feet]        # doctest: +SKIP
['FL', 'FR', 'HL', 'HR']

Contact points are frames fixed to the feet. A point foot (solo12) is its foot frame, the
*centre* of the foot's 16 mm sphere: the model stands with the sphere centres on the ground
plane, i.e. the ground is taken 16 mm higher than the meshes show (rolling of the sphere is
neglected). A flat sole (talos_legs) is its heel-toe line through the sole's centre: two
points, ``JOINT_POINT`` (heel) and ``TIP`` (toe), like RAVEN's toe. A line foot carries no
moment about its own line, so one foot alone cannot balance sideways; with both feet down the
support polygon is the rectangle of both lines. Values example-robot-data does not give
(solo12's real torque limits) are assumptions, in :data:`ROBOTS` with their rationale.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
import pinocchio as pin

from raven_wbc.exceptions import FrameNotFoundError, ModelError, UnknownNameError
from raven_wbc.feet import Element, Foot
from raven_wbc.model import RobotModel
from raven_wbc.params import assumed

POINT_ELEMENTS = (Element.TIP, Element.JOINT_POINT)
"""Elements of a foot's points in order: a point foot's one point is its TIP."""


@dataclass(frozen=True)
class ContactPoint:
    """A ground-contact point: a frame and an offset (m) in that frame."""

    frame: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)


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
        feet: {foot name: one point (point foot) or two (heel then toe: a line foot)}; a
            point is a frame name or a :class:`ContactPoint`.
        name: robot name.
        actuated: actuated joint names, or ``"all"`` (every 1-DoF joint).
        q0: nominal configuration; default the model's ``neutral``. It is shifted vertically
            so that the lowest contact point is at z = 0.
        friction_coefficient: Coulomb friction of the feet.
        torque_limit: per actuated joint (or one value, N m); default the model's
            ``effortLimit``. The envelope is a box (no speed droop).
        speed_limit: per actuated joint (or one value, rad/s); default ``velocityLimit``.
        torque_scale: weakened actuators {joint: fraction in (0, 1]}.
        visual_model: visual meshes for meshcat.
        base_frame: the base's frame (orientation tasks, pushes).

    Raises:
        ModelError: not a free flyer, a foot with no or more than two points, bad limits.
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
        if not 1 <= len(points) <= 2:
            raise ModelError(
                f"{name}: foot {foot_name!r} has {len(points)} contact points; a foot has one "
                "(point foot) or two (heel and toe)"
            )
        pts = []
        elements = POINT_ELEMENTS[:1] if len(points) == 1 else (Element.JOINT_POINT, Element.TIP)
        for k, (element, point) in enumerate(zip(elements, points, strict=True)):
            spec = point if isinstance(point, ContactPoint) else ContactPoint(str(point))
            if spec.frame not in frame_names:
                raise FrameNotFoundError(spec.frame, frame_names)
            fid = model.getFrameId(spec.frame)
            if any(spec.offset):
                parent = model.frames[fid]
                placement = parent.placement * pin.SE3(np.eye(3), np.array(spec.offset))
                fid = model.addFrame(
                    pin.Frame(
                        f"{foot_name}_point{k}",
                        parent.parentJoint,
                        fid,
                        placement,
                        pin.FrameType.OP_FRAME,
                    ),
                    False,  # no inertia to append
                )
            pts.append((element, fid))
        built.append(Foot(name=foot_name, points=tuple(pts)))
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


@dataclass(frozen=True)
class RobotSpec:
    """How to build one example-robot-data robot (values ERD does not give are assumptions).

    Attributes:
        loader: the name for ``example_robot_data.load``.
        configuration: the reference configuration used as q0.
        base_frame: the base frame (orientation task, pushes).
        feet: {foot: its contact points}.
        friction_coefficient: Coulomb friction of the feet.
        torque_limit: per-joint torque limit (N m) replacing ERD's, or None to keep ERD's.
        speed_limit: per-joint speed limit (rad/s) replacing ERD's, or None to keep ERD's.
    """

    loader: str
    configuration: str
    base_frame: str
    feet: dict[str, tuple[ContactPoint, ...]]
    friction_coefficient: float = assumed(
        0.8, "rubber foot on a dry floor; the same value as RAVEN's toes"
    )
    torque_limit: float | None = None
    speed_limit: float | None = None


_SOLO_FEET = {leg: (ContactPoint(f"{leg}_FOOT"),) for leg in ("FL", "FR", "HL", "HR")}
_HALF_SOLE = 0.105  # m: half the 0.21 m sole of talos_reduced_box.urdf


@dataclass(frozen=True)
class Solo12Spec(RobotSpec):
    """solo12 (ODRI quadruped, 2.5 kg): point feet; ERD's limits are 1000 placeholders."""

    loader: str = "solo12"
    configuration: str = "standing"
    base_frame: str = "base_link"
    feet: dict[str, tuple[ContactPoint, ...]] = field(default_factory=lambda: dict(_SOLO_FEET))
    torque_limit: float | None = assumed(
        2.7,
        "ERD's effortLimit is a 1000 N m placeholder; 2.7 N m = ODRI actuator module, torque "
        "constant 0.025 N m/A x 12 A x gear ratio 9",
        "N m",
    )
    speed_limit: float | None = assumed(
        30.0,
        "ERD's velocityLimit is a 1000 rad/s placeholder; 30 rad/s is a conservative joint "
        "speed for the ODRI module (motor no-load speed / 9 is higher)",
        "rad/s",
    )


@dataclass(frozen=True)
class TalosLegsSpec(RobotSpec):
    """talos_legs (PAL TALOS's legs and pelvis, 48.7 kg): soles as heel-toe lines."""

    loader: str = "talos_legs"
    configuration: str = "half_sitting"
    base_frame: str = "base_link"
    feet: dict[str, tuple[ContactPoint, ...]] = field(
        default_factory=lambda: {
            side: (
                ContactPoint(f"{side}_sole_link", (-_HALF_SOLE, 0.0, 0.0)),
                ContactPoint(f"{side}_sole_link", (_HALF_SOLE, 0.0, 0.0)),
            )
            for side in ("left", "right")
        }
    )


ROBOTS: Mapping[str, RobotSpec] = MappingProxyType(
    {"solo12": Solo12Spec(), "talos_legs": TalosLegsSpec()}
)
"""The example-robot-data robots :func:`load_robot` knows."""


def load_robot(
    name: str,
    *,
    friction_coefficient: float | None = None,
    torque_scale: dict[str, float] | None = None,
    visuals: bool = True,
) -> RobotModel:
    """Load an example-robot-data robot of :data:`ROBOTS` as a :class:`RobotModel`.

    Args:
        name: ``solo12`` or ``talos_legs``.
        friction_coefficient: overrides the spec's.
        torque_scale: weakened actuators {joint: fraction}.
        visuals: keep ERD's visual meshes (for meshcat).

    Raises:
        UnknownNameError: not a known robot (the message lists them).
        ModelError: example-robot-data cannot load it.
    """
    spec = ROBOTS.get(name)
    if spec is None:
        raise UnknownNameError("robot", name, ROBOTS)
    try:
        import example_robot_data

        wrapper = example_robot_data.load(spec.loader)
    except Exception as exc:  # ERD raises plain errors (missing package data, bad URDF)
        raise ModelError(f"example-robot-data cannot load {spec.loader!r}: {exc}") from exc
    model = wrapper.model
    configs = {k.key(): k.data() for k in model.referenceConfigurations}
    if spec.configuration not in configs:
        raise ModelError(f"{name}: no reference configuration {spec.configuration!r}")
    return legged_robot(
        model,
        spec.feet,
        name=name,
        q0=configs[spec.configuration],
        friction_coefficient=spec.friction_coefficient
        if friction_coefficient is None
        else friction_coefficient,
        torque_limit=spec.torque_limit,
        speed_limit=spec.speed_limit,
        torque_scale=torque_scale,
        visual_model=wrapper.visual_model if visuals else None,
        base_frame=spec.base_frame,
    )


def robot_assumptions() -> list[tuple[str, Any, str, str]]:
    """(name, value, unit, rationale) of every assumed value of the example robots."""
    rows = []
    for robot, spec in ROBOTS.items():
        for f in dataclasses.fields(spec):
            if f.metadata.get("origin") == "assumption":
                rows.append(
                    (
                        f"{robot}.{f.name}",
                        getattr(spec, f.name),
                        f.metadata.get("unit", ""),
                        f.metadata.get("note", ""),
                    )
                )
    return rows
