"""Scenarios: one TOML schema for every robot and behaviour (``sim/*.toml``).

::

    name = "solo12_jump"
    description = "..."
    robot = "solo12"            # or a [robot] table: name = "...", plus the robot's options
    behaviour = "jump"          # balance, jump, takeoff, ... (raven_wbc.experiments.behaviour)
    controller = "hqp_legged"   # default controller definition (controllers/*.toml)

    [jump]                      # the behaviour's options (its section), if it has any

    [[push]]                    # forces on frames the controller does not know about
    frame = "base_link"         # default: the robot's push frame
    force_n = [0.0, 60.0, 0.0]  # world frame, N
    start_s = 0.2
    duration_s = 0.1

    [contact]
    friction = 0.8              # optional: the robot's by default

    [[terrain]]                 # optional: boxes and gaps over the plane z = 0
    kind = "box"                # raven_wbc.sim.scenario.parse_terrain
    x_m = [0.45, 0.85]
    height_m = 0.26

    [sim]                       # integrator settings (raven_wbc.sim.simulator.SimSettings)
    duration_s = 0.8

The robot's plugin (:mod:`raven_wbc.robots.registry`) reads the ``[robot]`` options and the
tables it owns (e.g. ``[initial]``); the behaviour reads its section. Every key is checked:
an unknown one is an error naming the valid ones, before any simulation starts.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from raven_wbc.config import check_keys, get_number, read_toml
from raven_wbc.controllers.definition import BASE
from raven_wbc.core.model import MEASURED_LIMIT_TOLERANCE, RobotModel
from raven_wbc.core.terrain import FLAT_GROUND, Terrain
from raven_wbc.exceptions import ConfigError, RavenError, SimulationError, StateError
from raven_wbc.experiments.behaviour import Behaviour, behaviour
from raven_wbc.experiments.behaviour import behaviour as behaviour_named
from raven_wbc.resources import resolve
from raven_wbc.robots.registry import ModelSetup, RobotSetup, robot_name, robot_plugin
from raven_wbc.sim.scenario import parse_friction, parse_pushes, parse_settings, parse_terrain
from raven_wbc.sim.simulator import ExternalPush, SimSettings, check_push_axes

TOP_KEYS = frozenset(
    {
        "name",
        "description",
        "robot",
        "behaviour",
        "controller",
        "push",
        "contact",
        "sim",
        "truth",
        "terrain",
    }
)
"""Top-level keys every scenario may have (robots and behaviours add their tables)."""


TRUTH_KEYS = frozenset(
    {"params", "friction", "torque_scale", "sensor_noise_q", "sensor_noise_v", "noise_seed"}
)
"""Keys of the ``[truth]`` table."""


@dataclass(frozen=True)
class Truth:
    """How the simulated world differs from what the controller knows (``[truth]``).

    Attributes:
        params: robot parameters of the simulated robot only, by name (the controller keeps
            the scenario's model), as (name, value) pairs.
        friction: the ground's friction coefficient (None: the one the controller is told,
            ``[contact] friction`` or the robot's).
        torque_scale: the simulated motors' torque envelope as a fraction of the model's.
        sensor_noise_q, sensor_noise_v: standard deviations of the Gaussian noise on the q
            (m, rad; at most a tenth of
            :data:`~raven_wbc.core.model.MEASURED_LIMIT_TOLERANCE`, so that a joint on its
            stop is not measured beyond what a controller accepts) and v (m/s, rad/s) the
            controller sees.
        noise_seed: the seed of that noise.
    """

    params: tuple[tuple[str, Any], ...] = ()
    friction: float | None = None
    torque_scale: float = 1.0
    sensor_noise_q: float = 0.0
    sensor_noise_v: float = 0.0
    noise_seed: int = 0

    @property
    def noisy(self) -> bool:
        """True if the controller's measurements are noisy."""
        return self.sensor_noise_q > 0 or self.sensor_noise_v > 0


def parse_truth(table: Mapping[str, Any], source: str | None) -> Truth:
    """The ``[truth]`` table, validated (its ``params`` by the robot's setup, later)."""
    check_keys(table, TRUTH_KEYS, "truth", source)
    params = table.get("params", {})
    if not isinstance(params, Mapping):
        raise ConfigError(
            f'[truth] params must be a table {{"group.name" = value}}, got {params!r}',
            source=source,
        )
    friction = table.get("friction")
    scale = get_number(table, "torque_scale", 1.0, "truth", source, minimum=0.0, maximum=1.0)
    if scale <= 0.0:
        raise ConfigError("[truth] torque_scale must be in (0, 1], got 0", source=source)
    seed = table.get("noise_seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(
            f"[truth] noise_seed must be an integer >= 0, got {seed!r}", source=source
        )
    return Truth(
        params=tuple(params.items()),
        friction=None
        if friction is None
        else get_number(table, "friction", 0.0, "truth", source, minimum=0.0),
        torque_scale=scale,
        sensor_noise_q=get_number(
            table,
            "sensor_noise_q",
            0.0,
            "truth",
            source,
            minimum=0.0,
            maximum=MEASURED_LIMIT_TOLERANCE / 10.0,
        ),
        sensor_noise_v=get_number(table, "sensor_noise_v", 0.0, "truth", source, minimum=0.0),
        noise_seed=seed,
    )


RobotBuilder = Callable[[RobotSetup, "float | None"], RobotModel]
"""Builds a setup's robot: ``build(setup, friction) -> RobotModel``."""


def default_build(setup: RobotSetup, friction: float | None) -> RobotModel:
    """A new robot from its setup (``setup.build(friction)``)."""
    return setup.build(friction)


class RobotCache:
    """Robots built once per setup and reused by the next runs of the same worker.

    Building a robot can cost as much as simulating it (example-robot-data parses its URDF
    and meshes: 0.37 s for solo12); a scenario's checks and its run, and the runs of a sweep,
    mostly share a setup. A robot is only read by a run (controllers and the simulator make
    their own Pinocchio data). Use it as a ``robot_builder``.
    """

    def __init__(self) -> None:
        self._robots: dict[str, Any] = {}

    def __call__(self, setup: Any, friction: float | None) -> Any:
        """The robot of ``setup`` (built on first use)."""
        if not hasattr(type(setup), "__dataclass_fields__"):
            return setup.build(friction)  # no value identity: build each time
        key = json.dumps([type(setup).__name__, repr(setup), friction])
        if key not in self._robots:
            self._robots[key] = setup.build(friction)
        return self._robots[key]


def _check_start(
    act: Behaviour, robot: RobotModel, setup: RobotSetup, spec: Any, source: str | None
) -> None:
    """The behaviour's :meth:`~Behaviour.check_start` on the scenario's initial configuration.

    Only for a behaviour that checks its start (the initial state is not computed for the
    others); a start that cannot stand is left to the run (its StateError).
    """
    if type(act).check_start is Behaviour.check_start:
        return
    try:
        q0 = setup.initial_state(robot)[0]
    except StateError:
        return
    act.check_start(robot, spec, q0, source)


def _check_truth_ranges(robot: RobotModel, truth: RobotModel, source: str | None) -> None:
    """Refuse a simulated robot whose joints reach further than the controller's model's.

    Its stops would let a joint lie beyond the model's range by more than a controller
    accepts of a measured pose (:data:`~raven_wbc.core.model.MEASURED_LIMIT_TOLERANCE`).

    Raises:
        ConfigError: naming the joint and both ranges.
    """
    tolerance = MEASURED_LIMIT_TOLERANCE
    lower, upper = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    t_lower, t_upper = truth.model.lowerPositionLimit, truth.model.upperPositionLimit
    first = 7 if robot.free_flyer else 0  # the base has no range
    beyond = np.flatnonzero((t_lower < lower - tolerance) | (t_upper > upper + tolerance))
    beyond = beyond[beyond >= first]
    if beyond.size:
        i = int(beyond[0])
        raise ConfigError(
            f"[truth] params: joint {robot.joint_name_of_q(i, robot.model)!r} reaches "
            f"[{t_lower[i]:.6g}, {t_upper[i]:.6g}] in the simulated robot, more than "
            f"{tolerance:g} beyond the controller's model's [{lower[i]:.6g}, {upper[i]:.6g}]: "
            "the controllers refuse such a measured pose; give the model ([robot] params) "
            "that range too",
            source=source,
        )


def resolve_push_frames(
    robot: RobotModel, pushes: Sequence[ExternalPush]
) -> tuple[ExternalPush, ...]:
    """The pushes with ``@base`` resolved to the robot's base frame, every frame checked.

    Raises:
        FrameNotFoundError: a push on a frame the robot does not have.
        ConfigError: a push along a world axis its frame cannot move along (the planar
            models' y): its generalized force would be zero, the push silently lost.
    """
    out = []
    for push in pushes:
        frame = robot.base_frame if push.frame == BASE else push.frame
        robot.frame_id(frame)
        out.append(replace(push, frame=frame))
    try:
        check_push_axes(robot, out)
    except SimulationError as exc:
        raise ConfigError(str(exc)) from None
    return tuple(out)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario.

    Attributes:
        name, description: as in the file.
        robot: the robot's name.
        behaviour: the behaviour's name.
        behaviour_given: the behaviour object given to :meth:`of` (None: looked up by name).
        controller: default controller definition (name or path).
        setup: the robot as configured (:class:`~raven_wbc.robots.registry.RobotSetup`).
        spec: the behaviour's options (its own type; None when it has none).
        pushes: external forces the controller does not know about.
        friction: friction coefficient (None: the robot's).
        settings: integrator settings.
        truth: how the simulated world differs from the controller's knowledge.
        terrain: the ground: the plane z = 0, or boxes and gaps over it.
        source: the file it came from.
    """

    name: str
    robot: str
    behaviour: str
    setup: RobotSetup
    spec: Any = None
    description: str = ""
    controller: str = "hqp_legged"
    pushes: tuple[ExternalPush, ...] = ()
    friction: float | None = None
    settings: SimSettings = field(default_factory=SimSettings)
    truth: Truth = field(default_factory=Truth)
    source: str | None = None
    behaviour_given: Behaviour | None = None
    terrain: Terrain = FLAT_GROUND

    @property
    def behaviour_object(self) -> Behaviour:
        """The scenario's :class:`~raven_wbc.experiments.behaviour.Behaviour` (given or named)."""
        if self.behaviour_given is not None:
            return self.behaviour_given
        return behaviour(self.behaviour, self.source)

    @classmethod
    def from_dict(
        cls,
        table: Mapping[str, Any],
        source: str | None = None,
        *,
        robot_builder: RobotBuilder | None = None,
    ) -> Scenario:
        """Validate a parsed scenario table (robot, behaviour, every key and frame).

        ``robot_builder(setup, friction)`` builds the robot the checks use (default
        ``setup.build(friction)``); a sweep passes one that reuses robots across runs.
        """
        if not isinstance(table, Mapping):
            raise ConfigError(f"a scenario is a table, got {type(table).__name__}", source=source)
        name = robot_name(table, source)
        plugin = robot_plugin(name, source)
        act = table.get("behaviour")
        if not isinstance(act, str):
            raise ConfigError(
                f'a scenario names its behaviour, e.g. behaviour = "balance", got {act!r}',
                source=source,
            )
        for key in ("name", "description"):
            if key in table and not isinstance(table[key], str):
                raise ConfigError(f"{key} must be a string, got {table[key]!r}", source=source)
        chosen = behaviour(act, source)
        own = {chosen.section} if chosen.section else set()
        check_keys(table, TOP_KEYS | plugin.sections | own, "top level", source, required=("name",))
        contact = table.get("contact", {})
        check_keys(contact, {"friction"} | plugin.contact_keys, "contact", source)
        sim = table.get("sim", {})
        settings = parse_settings(sim, source, extra_keys=tuple(plugin.sim_keys))
        setup = plugin.parse(name, table, source)
        spec = chosen.parse(table.get(chosen.section, {}) if chosen.section else {}, source)
        pushes = parse_pushes(table.get("push", []), source, default_frame=setup.default_push_frame)
        truth = parse_truth(table.get("truth", {}), source)
        terrain = parse_terrain(table.get("terrain", []), source)
        if not terrain.flat and "ground_height" in contact:
            raise ConfigError(
                "[contact] ground_height and [[terrain]] both set the ground: give one (a "
                "terrain's feet start on the surface under them)",
                source=source,
            )
        scenario = cls(
            name=str(table["name"]),
            robot=name,
            behaviour=act,
            setup=setup,
            spec=spec,
            description=str(table.get("description", "")),
            controller=str(table.get("controller", setup.default_controller)),
            pushes=pushes,
            friction=parse_friction(contact, source),
            settings=settings,
            truth=truth,
            source=source,
            terrain=terrain,
        )
        truth_setup = setup.truth(dict(truth.params), source) if truth.params else None
        try:  # the robot is built once here: frames, options and behaviour checked now
            robot = (robot_builder or default_build)(setup, scenario.friction)
            scenario = replace(scenario, pushes=resolve_push_frames(robot, pushes))
            chosen.check(robot, spec, source)
            _check_start(chosen, robot, setup, spec, source)
            if truth_setup is not None:
                truth_robot = (robot_builder or default_build)(truth_setup, scenario.friction)
                _check_truth_ranges(robot, truth_robot, source)
        except ConfigError:
            raise
        except RavenError as exc:
            raise ConfigError(str(exc), source=source) from None
        return scenario

    @classmethod
    def of(
        cls,
        robot: RobotModel,
        behaviour: str | Behaviour = "balance",
        *,
        name: str | None = None,
        options: Mapping[str, Any] | None = None,
        controller: str = "hqp_legged",
        pose: str = "standing",
        duration_s: float = 1.0,
        pushes: Sequence[ExternalPush] = (),
        friction: float | None = None,
        settings: SimSettings | None = None,
        terrain: Terrain | None = None,
    ) -> Scenario:
        """A scenario of a robot model built in Python, validated like a file's.

        Args:
            robot: the model (e.g. from :func:`~raven_wbc.robots.legged.legged_robot`).
            behaviour: what it should do: a registered behaviour's name (``balance``,
                ``jump``, ...) or a :class:`Behaviour` object of your own.
            name: the scenario's name (default ``<robot>_<behaviour>``).
            options: the behaviour's options, as its table would give them.
            controller: the controller definition.
            pose: ``"standing"`` (feet down, CoM over them) or ``"reference"`` (its q0).
            duration_s: simulated time (s), unless ``settings`` are given.
            pushes: forces the controller does not know about.
            friction: friction coefficient (None: the robot's).
            settings: integrator settings (default: ``SimSettings(duration=duration_s)``).
            terrain: the ground (default the plane z = 0).

        Raises:
            ConfigError: an unknown behaviour or option, an argument of the wrong type, a push
                frame the robot lacks.
        """
        if not isinstance(controller, str | Path):
            raise ConfigError(f"controller must be a definition's name or path, got {controller!r}")
        if options is not None and not isinstance(options, Mapping):
            raise ConfigError(
                f"options must be a table (a dict) of the behaviour's, got {options!r}"
            )
        if not all(isinstance(p, ExternalPush) for p in pushes):
            raise ConfigError(f"pushes must be ExternalPush objects, got {list(pushes)!r}")
        if friction is not None and not (
            isinstance(friction, int | float) and not isinstance(friction, bool) and friction >= 0
        ):
            raise ConfigError(f"friction must be a number >= 0, got {friction!r}")
        if terrain is not None and not isinstance(terrain, Terrain):
            raise ConfigError(f"terrain must be a Terrain, got {type(terrain).__name__}")
        if settings is not None and not isinstance(settings, SimSettings):
            raise ConfigError(f"settings must be SimSettings, got {type(settings).__name__}")
        if not (isinstance(duration_s, int | float) and not isinstance(duration_s, bool)):
            raise ConfigError(f"duration_s must be a number (s), got {duration_s!r}")
        setup = ModelSetup(robot, pose=pose, default_controller=str(controller))
        act = behaviour if isinstance(behaviour, Behaviour) else behaviour_named(behaviour)
        spec = act.parse(dict(options or {}), None)
        try:
            chosen_settings = settings or SimSettings(duration=float(duration_s))
        except RavenError as exc:
            raise ConfigError(str(exc)) from None
        scenario = cls(
            name=name or f"{robot.name}_{act.name}",
            robot=robot.name,
            behaviour=act.name,
            setup=setup,
            spec=spec,
            controller=str(controller),
            pushes=tuple(pushes),
            friction=None if friction is None else float(friction),
            settings=chosen_settings,
            behaviour_given=act if isinstance(behaviour, Behaviour) else None,
            terrain=terrain or FLAT_GROUND,
        )
        try:
            scenario = replace(scenario, pushes=resolve_push_frames(robot, scenario.pushes))
            act.check(robot, spec)
            _check_start(act, robot, setup, spec, None)
        except ConfigError:
            raise
        except RavenError as exc:
            raise ConfigError(str(exc)) from None
        return scenario

    @classmethod
    def load(
        cls, name_or_path: str | Path, *, robot_builder: RobotBuilder | None = None
    ) -> Scenario:
        """Load a shipped scenario by name (``jumping_takeoff``...) or a TOML path."""
        path = resolve("sim", name_or_path)
        return cls.from_dict(read_toml(path), source=str(path), robot_builder=robot_builder)
