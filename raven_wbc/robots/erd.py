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

import numpy as np

from raven_wbc.config import check_keys, get_number
from raven_wbc.core.contact import ContactState
from raven_wbc.core.model import RobotModel
from raven_wbc.core.values import assumed
from raven_wbc.exceptions import ConfigError, ModelError, UnknownNameError
from raven_wbc.robots.legged import ContactPoint, legged_robot
from raven_wbc.robots.registry import RobotPlugin, RobotSetup, robot_options
from raven_wbc.robots.stance import POSES, legged_initial_state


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


_HALF_SOLE_WIDTH = 0.065  # m: half the 0.13 m sole width of talos_reduced_box.urdf


@dataclass(frozen=True)
class TalosLegsSoleSpec(TalosLegsSpec):
    """talos_legs with flat soles: each sole its four corners (one foot can stand alone).

    The corners (+-0.105, +-0.065) m in the sole frame are the ankle link's 0.21 x 0.13 m
    collision box of talos_reduced_box.urdf; the box's bottom lies 3 mm below the sole frame,
    neglected (as for the heel-toe lines of ``talos_legs``).
    """

    feet: dict[str, tuple[ContactPoint, ...]] = field(
        default_factory=lambda: {
            side: tuple(
                ContactPoint(f"{side}_sole_link", (x, y, 0.0))
                for x, y in (
                    (-_HALF_SOLE, -_HALF_SOLE_WIDTH),
                    (_HALF_SOLE, -_HALF_SOLE_WIDTH),
                    (_HALF_SOLE, _HALF_SOLE_WIDTH),
                    (-_HALF_SOLE, _HALF_SOLE_WIDTH),
                )
            )
            for side in ("left", "right")
        }
    )


_ODRI_TORQUE = (
    "ERD's effortLimit is a 1000 N m placeholder; 2.7 N m = ODRI actuator module, torque "
    "constant 0.025 N m/A x 12 A x gear ratio 9"
)
_ODRI_SPEED = (
    "ERD's velocityLimit is a 1000 rad/s placeholder; 30 rad/s is a conservative joint "
    "speed for the ODRI module (motor no-load speed / 9 is higher)"
)


@dataclass(frozen=True)
class BoltSpec(RobotSpec):
    """bolt (ODRI biped, 1.25 kg): two point feet; ERD's limits are 1000 placeholders.

    Two point feet support the robot along a line only: it stands in an unstable
    equilibrium (an inverted pendulum about that line) from a pose with its CoM above it.
    """

    loader: str = "bolt"
    configuration: str = "standing"
    base_frame: str = "base_link"
    feet: dict[str, tuple[ContactPoint, ...]] = field(
        default_factory=lambda: {leg: (ContactPoint(f"{leg}_FOOT"),) for leg in ("FL", "FR")}
    )
    torque_limit: float | None = assumed(2.7, _ODRI_TORQUE, "N m")
    speed_limit: float | None = assumed(30.0, _ODRI_SPEED, "rad/s")


@dataclass(frozen=True)
class AnymalSpec(RobotSpec):
    """anymal (ANYbotics ANYmal B, 30.5 kg): point feet; ERD's limits (80 N m, 15 rad/s)."""

    loader: str = "anymal"
    configuration: str = "standing"
    base_frame: str = "base"
    feet: dict[str, tuple[ContactPoint, ...]] = field(
        default_factory=lambda: {
            leg: (ContactPoint(f"{leg}_FOOT"),) for leg in ("LF", "RF", "LH", "RH")
        }
    )


@dataclass(frozen=True)
class Go1Spec(RobotSpec):
    """go1 (Unitree Go1, 13.1 kg): point feet; ERD's limits (23.7-35.6 N m, 20-30 rad/s)."""

    loader: str = "go1"
    configuration: str = "standing"
    base_frame: str = "trunk"
    feet: dict[str, tuple[ContactPoint, ...]] = field(
        default_factory=lambda: {
            leg: (ContactPoint(f"{leg}_foot"),) for leg in ("FL", "FR", "RL", "RR")
        }
    )


ROBOTS: Mapping[str, RobotSpec] = MappingProxyType(
    {
        "anymal": AnymalSpec(),
        "bolt": BoltSpec(),
        "go1": Go1Spec(),
        "solo12": Solo12Spec(),
        "talos_legs": TalosLegsSpec(),
        "talos_legs_sole": TalosLegsSoleSpec(),
    }
)
"""The example-robot-data robots :func:`load_robot` knows."""


def load_robot(
    name: str,
    *,
    friction_coefficient: float | None = None,
    torque_scale: dict[str, float] | None = None,
    visuals: bool = True,
    configuration: str | None = None,
) -> RobotModel:
    """Load an example-robot-data robot of :data:`ROBOTS` as a :class:`RobotModel`.

    Args:
        name: a key of :data:`ROBOTS` (``solo12``, ``talos_legs``, ``bolt``, ``anymal``,
            ``go1``).
        friction_coefficient: overrides the spec's.
        torque_scale: weakened actuators {joint: fraction}.
        visuals: keep ERD's visual meshes (for meshcat).
        configuration: the reference configuration used as q0 (default the spec's).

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
    chosen = configuration or spec.configuration
    if chosen not in configs:
        raise UnknownNameError(f"{name} reference configuration", chosen, configs)
    return legged_robot(
        model,
        spec.feet,
        name=name,
        q0=configs[chosen],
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


INITIAL_KEYS = frozenset({"pose", "configuration", "stance", "lift_m"})
"""Keys of an example-robot-data or URDF robot's ``[initial]`` table."""


@dataclass(frozen=True)
class InitialPose:
    """A legged robot's ``[initial]`` table.

    Attributes:
        pose: ``reference`` (the configuration as given) or ``standing`` (moved to stand).
        configuration: a reference configuration's name (None: the robot's default).
        stance: the feet on the ground (None: all); the others start lifted (``standing``).
        lift: height of the lifted feet (m).
    """

    pose: str = "reference"
    configuration: str | None = None
    stance: tuple[str, ...] | None = None
    lift: float = 0.05


def parse_initial_pose(scenario: Mapping[str, Any], source: str | None) -> InitialPose:
    """A legged robot's ``[initial]`` table, validated."""
    pose, configuration = parse_initial(scenario, source)
    initial = scenario.get("initial", {})
    stance = initial.get("stance")
    if stance is not None and not (
        isinstance(stance, list) and stance and all(isinstance(x, str) for x in stance)
    ):
        raise ConfigError(
            f'[initial] stance must list the feet on the ground, e.g. ["left"], got {stance!r}',
            source=source,
        )
    if stance is not None and pose != "standing":
        raise ConfigError('[initial] stance needs pose = "standing"', source=source)
    lift = get_number(initial, "lift_m", 0.05, "initial", source, minimum=0.0)
    return InitialPose(pose, configuration, None if stance is None else tuple(stance), lift)


def parse_initial(scenario: Mapping[str, Any], source: str | None) -> tuple[str, str | None]:
    """(pose, configuration name or None) of a legged robot's ``[initial]`` table."""
    initial = scenario.get("initial", {})
    check_keys(initial, INITIAL_KEYS, "initial", source)
    pose = initial.get("pose", "reference")
    if pose not in POSES:
        raise ConfigError(str(UnknownNameError("initial pose", str(pose), POSES)), source=source)
    configuration = initial.get("configuration")
    if configuration is not None and not isinstance(configuration, str):
        raise ConfigError(
            f"[initial] configuration must be a reference configuration's name, got "
            f"{configuration!r}",
            source=source,
        )
    return str(pose), configuration


def parse_torque_scale(options: Mapping[str, Any], source: str | None) -> dict[str, float]:
    """The ``[robot] torque_scale`` table {joint: fraction} (values checked by the model)."""
    scale = options.get("torque_scale", {})
    if not isinstance(scale, Mapping) or any(
        isinstance(x, bool) or not isinstance(x, int | float) for x in scale.values()
    ):
        raise ConfigError(
            f"[robot] torque_scale must be a table {{joint = fraction in (0, 1]}}, got {scale!r}",
            source=source,
        )
    return {str(k): float(v) for k, v in scale.items()}


@dataclass(frozen=True)
class ErdSetup(RobotSetup):
    """An example-robot-data robot as a scenario configures it."""

    name: str = "solo12"
    initial: InitialPose = field(default_factory=InitialPose)
    torque_scale: tuple[tuple[str, float], ...] = ()
    default_controller: str = "hqp_legged"
    default_push_frame: str = "base_link"

    def build(self, friction: float | None) -> RobotModel:
        """The robot (example-robot-data meshes kept for the pages)."""
        return load_robot(
            self.name,
            friction_coefficient=friction,
            torque_scale=dict(self.torque_scale),
            configuration=self.initial.configuration,
        )

    def initial_state(self, robot: RobotModel) -> tuple[np.ndarray, np.ndarray, ContactState]:
        """Its configuration (standing if asked), at rest, the stance feet down."""
        i = self.initial
        return legged_initial_state(robot, i.pose, stance=i.stance, lift=i.lift)


class ErdPlugin(RobotPlugin):
    """The example-robot-data robots of :data:`ROBOTS`.

    Options: ``[robot] torque_scale`` (weakened motors); ``[initial] pose`` (``reference``
    or ``standing``), ``configuration`` (one of the model's reference configurations),
    ``stance`` (the feet on the ground, e.g. ``["left"]``; needs ``standing``) and ``lift_m``
    (height of the others, default 0.05 m).
    """

    names = tuple(ROBOTS)
    options = frozenset({"torque_scale"})
    sections = frozenset({"initial"})

    def parse(self, name: str, scenario: Mapping[str, Any], source: str | None = None) -> ErdSetup:
        """The robot's setup."""
        options = robot_options(scenario)
        check_keys(options, self.options, "robot", source)
        return ErdSetup(
            name=name,
            initial=parse_initial_pose(scenario, source),
            torque_scale=tuple(parse_torque_scale(options, source).items()),
            default_push_frame=ROBOTS[name].base_frame,
        )


ERD_PLUGIN = ErdPlugin()
"""The plugin of the example-robot-data robots."""
