"""Any URDF with its feet named in the scenario: the ``urdf`` robot plugin.

::

    [robot]
    name = "urdf"
    urdf = "my_robot.urdf"          # relative to the scenario file
    feet = { left = ["l_foot"], right = [{ frame = "r_sole", offset = [0.1, 0.0, 0.0] }] }
    base_frame = "base_link"        # default root_joint
    torque_limit_nm = 20.0          # one value or one per actuated joint (required if the
    speed_limit_radps = 15.0        # URDF's limits are placeholders)
    friction = 0.8                  # optional, default 0.8 (or [contact] friction)

The model gets a free-flyer root; its meshes are loaded for the pages when they resolve
(``package://`` paths relative to the URDF's folder), else the pages show no geometry.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from raven_wbc.config import check_keys
from raven_wbc.core.contact import ContactState
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import ConfigError, ModelError
from raven_wbc.robots.erd import InitialPose, parse_initial_pose, parse_torque_scale
from raven_wbc.robots.legged import ContactPoint, legged_robot
from raven_wbc.robots.registry import RobotPlugin, RobotSetup, robot_options
from raven_wbc.robots.stance import legged_initial_state

OPTIONS = frozenset(
    {
        "urdf",
        "feet",
        "base_frame",
        "torque_limit_nm",
        "speed_limit_radps",
        "friction",
        "torque_scale",
    }
)
"""Keys of the ``urdf`` robot's ``[robot]`` table (besides ``name``)."""


def _limit(value: Any, label: str, source: str | None) -> float | tuple[float, ...] | None:
    if value is None:
        return None
    items = value if isinstance(value, list) else [value]
    if not items or not all(
        isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) and x > 0
        for x in items
    ):
        raise ConfigError(
            f"[robot] {label} must be a positive number or a list of them, got {value!r}",
            source=source,
        )
    return tuple(float(x) for x in items) if isinstance(value, list) else float(value)


def _feet(value: Any, source: str | None) -> dict[str, tuple[ContactPoint, ...]]:
    if not isinstance(value, Mapping) or not value:
        raise ConfigError(
            '[robot] feet must name each foot\'s contact frames, e.g. feet = { left = ["l_foot"] '
            f"}}, got {value!r}",
            source=source,
        )
    feet: dict[str, tuple[ContactPoint, ...]] = {}
    for foot, points in value.items():
        if not isinstance(points, list) or not points:
            raise ConfigError(
                f"[robot] feet.{foot} must list its points (frame names or "
                f"{{ frame, offset }} tables), got {points!r}",
                source=source,
            )
        parsed = []
        for point in points:
            if isinstance(point, str):
                parsed.append(ContactPoint(point))
                continue
            if not isinstance(point, Mapping) or set(point) - {"frame", "offset"}:
                raise ConfigError(
                    f"[robot] feet.{foot}: a point is a frame name or {{ frame, offset }}, "
                    f"got {point!r}",
                    source=source,
                )
            offset = point.get("offset", [0.0, 0.0, 0.0])
            if not (
                isinstance(offset, list)
                and len(offset) == 3
                and all(isinstance(x, int | float) and not isinstance(x, bool) for x in offset)
            ):
                raise ConfigError(
                    f"[robot] feet.{foot}: offset must be 3 numbers (m), got {offset!r}",
                    source=source,
                )
            parsed.append(
                ContactPoint(str(point.get("frame", "")), (offset[0], offset[1], offset[2]))
            )
        feet[str(foot)] = tuple(parsed)
    return feet


def load_urdf_robot(
    path: str | Path,
    feet: Mapping[str, Sequence[str | ContactPoint]],
    *,
    name: str | None = None,
    base_frame: str = "root_joint",
    torque_limit: float | Sequence[float] | None = None,
    speed_limit: float | Sequence[float] | None = None,
    friction_coefficient: float = 0.8,
    torque_scale: dict[str, float] | None = None,
) -> RobotModel:
    """A legged robot from a URDF file (free-flyer root) and its feet.

    Raises:
        ModelError: the file is missing or not a valid URDF; placeholder limits.
        FrameNotFoundError: a foot names a frame the model does not have.
    """
    path = Path(path).expanduser().resolve()
    if not path.is_file():
        raise ModelError(f"URDF file not found: {path}")
    try:
        model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    except Exception as exc:  # Pinocchio raises plain RuntimeError / ValueError
        raise ModelError(f"cannot build a Pinocchio model from {path}: {exc}") from exc
    try:
        visual = pin.buildGeomFromUrdf(  # package:// paths: a parent folder holds the package
            model,
            str(path),
            pin.GeometryType.VISUAL,
            package_dirs=[str(p) for p in path.parents],
        )
    except Exception:  # meshes that do not resolve: a robot without pictures
        visual = None
    return legged_robot(
        model,
        feet,
        name=name or path.stem,
        friction_coefficient=friction_coefficient,
        torque_limit=None if torque_limit is None else np.asarray(torque_limit, dtype=float),
        speed_limit=None if speed_limit is None else np.asarray(speed_limit, dtype=float),
        torque_scale=torque_scale,
        visual_model=visual,
        base_frame=base_frame,
    )


@dataclass(frozen=True)
class UrdfSetup(RobotSetup):
    """A URDF robot as a scenario configures it."""

    name: str = "urdf"
    path: str = ""
    feet: tuple[tuple[str, tuple[ContactPoint, ...]], ...] = ()
    base_frame: str = "root_joint"
    torque_limit: float | tuple[float, ...] | None = None
    speed_limit: float | tuple[float, ...] | None = None
    friction: float = 0.8
    torque_scale: tuple[tuple[str, float], ...] = ()
    initial: InitialPose = field(default_factory=InitialPose)
    default_controller: str = "hqp_legged"
    default_push_frame: str = "root_joint"

    def build(self, friction: float | None) -> RobotModel:
        """The robot from its URDF."""
        return load_urdf_robot(
            self.path,
            dict(self.feet),
            base_frame=self.base_frame,
            torque_limit=self.torque_limit,
            speed_limit=self.speed_limit,
            friction_coefficient=self.friction if friction is None else friction,
            torque_scale=dict(self.torque_scale),
        )

    def initial_state(self, robot: RobotModel) -> tuple[np.ndarray, np.ndarray, ContactState]:
        """Its neutral configuration (standing if asked), at rest, the stance feet down."""
        i = self.initial
        return legged_initial_state(robot, i.pose, stance=i.stance, lift=i.lift)


class UrdfPlugin(RobotPlugin):
    """The ``urdf`` robot: any URDF file with its feet named in the scenario."""

    names = ("urdf",)
    options = OPTIONS
    sections = frozenset({"initial"})

    def parse(self, name: str, scenario: Mapping[str, Any], source: str | None = None) -> UrdfSetup:
        """The robot's setup (the URDF path is relative to the scenario file)."""
        options = robot_options(scenario)
        check_keys(options, OPTIONS, "robot", source, required=("urdf", "feet"))
        urdf = options["urdf"]
        if not isinstance(urdf, str):
            raise ConfigError(f"[robot] urdf must be a path, got {urdf!r}", source=source)
        path = Path(urdf).expanduser()
        if not path.is_absolute() and source is not None:
            path = Path(source).parent / path
        path = path.resolve()
        if not path.is_file():
            raise ConfigError(f"[robot] urdf: file not found: {path}", source=source)
        friction = options.get("friction", 0.8)
        if isinstance(friction, bool) or not isinstance(friction, int | float) or friction < 0:
            raise ConfigError(f"[robot] friction must be >= 0, got {friction!r}", source=source)
        initial = parse_initial_pose(scenario, source)
        if initial.configuration is not None:
            raise ConfigError(
                "[initial] configuration: a URDF has no reference configurations", source=source
            )
        base = options.get("base_frame", "root_joint")
        return UrdfSetup(
            name=path.stem,
            path=str(path),
            feet=tuple(_feet(options["feet"], source).items()),
            base_frame=str(base),
            torque_limit=_limit(options.get("torque_limit_nm"), "torque_limit_nm", source),
            speed_limit=_limit(options.get("speed_limit_radps"), "speed_limit_radps", source),
            friction=float(friction),
            torque_scale=tuple(parse_torque_scale(options, source).items()),
            initial=initial,
            default_push_frame=str(base),
        )


URDF_PLUGIN = UrdfPlugin()
"""The plugin of the ``urdf`` robot."""
