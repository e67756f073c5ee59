"""example-robot-data robots as :class:`~raven_wbc.core.model.RobotModel` (:func:`load_robot`).

:func:`load_robot` builds the robots of example-robot-data (``example_robot_data.load``)
listed in :data:`ROBOTS` with :func:`~raven_wbc.robots.legged.legged_robot`, with their
meshes for meshcat.

>>> from raven_wbc.robots.erd import load_robot
>>> solo = load_robot("solo12")        # doctest: +SKIP
>>> [f.name for f in solo.feet]        # doctest: +SKIP
['FL', 'FR', 'HL', 'HR']

A point foot (solo12) is its foot frame, the *centre* of the foot's 16 mm sphere: the model
stands with the sphere centres on the ground plane, i.e. the ground is taken 16 mm higher than
the meshes show (rolling of the sphere is neglected). A flat sole (talos_legs) is its heel-toe
line through the sole's centre: two points, ``JOINT_POINT`` (heel) and ``TIP`` (toe). A line
foot carries no moment about its own line, so one foot alone cannot balance sideways; with both
feet down the support polygon is the rectangle of both lines. Values example-robot-data does
not give (solo12's real torque limits) are assumptions, in :data:`ROBOTS` with their rationale.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from raven_wbc.core.model import RobotModel
from raven_wbc.core.values import assumed
from raven_wbc.exceptions import ModelError, UnknownNameError
from raven_wbc.robots.legged import ContactPoint, legged_robot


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
        0.8, "rubber foot on a dry floor; a common value for rubber on concrete or wood"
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
