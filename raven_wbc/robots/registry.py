"""The robots a scenario can name, behind one interface: :class:`RobotPlugin`.

A scenario's ``robot`` is a name (``robot = "solo12"``) or a ``[robot]`` table whose ``name``
picks the plugin and whose other keys are that plugin's options. A plugin reads its options
(and any scenario tables it owns) into a :class:`RobotSetup`, which builds the
:class:`~raven_wbc.core.model.RobotModel`, its initial state and the external forces of the run.

Built in: the example-robot-data robots of :data:`raven_wbc.robots.erd.ROBOTS` and ``urdf``
(any URDF with its feet named in the scenario). Robot packages register further plugins under
the ``raven_wbc.robots`` entry-point group (``pyproject.toml``), each entry a
:class:`RobotPlugin` instance; a user package does the same for its own robot.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from raven_wbc.core.contact import ContactState
from raven_wbc.core.forces import ExternalForceModel
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import ConfigError, UnknownNameError
from raven_wbc.plugins import registered

ENTRY_POINT_GROUP = "raven_wbc.robots"
"""Entry-point group under which robot packages register their :class:`RobotPlugin`."""


class RobotSetup:
    """A robot as a scenario configures it: build it, start it, and its external forces.

    Subclasses implement :meth:`build` and :meth:`initial_state`; :meth:`forces` defaults
    to the robot's own.

    Attributes:
        name: the robot's name as the scenario gave it.
        default_controller: the controller definition used when the scenario names none.
        default_push_frame: the frame a ``[[push]]`` without a frame acts on.
    """

    name: str = ""
    default_controller: str = "hqp_legged"
    default_push_frame: str = "root_joint"

    def build(self, friction: float | None) -> RobotModel:
        """The robot model (``friction``: the scenario's coefficient, None for the robot's)."""
        raise NotImplementedError

    def initial_state(self, robot: RobotModel) -> tuple[np.ndarray, np.ndarray, ContactState]:
        """(q0, v0, contact0) at t = 0."""
        raise NotImplementedError

    def forces(self, robot: RobotModel) -> ExternalForceModel:
        """The run's external forces (the controllers know them; pushes they do not)."""
        return robot.forces

    def truth(self, params: Mapping[str, Any], source: str | None = None) -> RobotSetup:
        """The simulated robot's setup, ``params`` changed (``[truth] params``, by name).

        The simulated robot may differ from the controllers' model; this base robot declares
        no parameters.

        Raises:
            ConfigError: a parameter the robot does not have.
        """
        if params:
            raise ConfigError(
                f"[truth] params: robot {self.name!r} declares no parameters to change "
                f"(got {sorted(params)})",
                source=source,
            )
        return self


class ModelSetup(RobotSetup):
    """A robot model built in Python (e.g. by :func:`~raven_wbc.robots.legged.legged_robot`).

    Args:
        robot: the model.
        pose: ``"reference"`` (its ``q0``) or ``"standing"`` (moved to stand,
            :func:`~raven_wbc.robots.stance.standing_configuration`).
        forces: its external forces (default the robot's own).
        default_controller: the definition used when the scenario names none.
    """

    def __init__(
        self,
        robot: RobotModel,
        *,
        pose: str = "reference",
        forces: ExternalForceModel | None = None,
        default_controller: str = "hqp_legged",
    ) -> None:
        from raven_wbc.robots.stance import POSES

        if not isinstance(robot, RobotModel):
            raise ConfigError(f"a robot model is a RobotModel, got {type(robot).__name__}")
        if pose not in POSES:
            raise ConfigError(str(UnknownNameError("initial pose", str(pose), POSES)))
        self.robot = robot
        self.name = robot.name
        self.pose = pose
        self._forces = forces
        self.default_controller = default_controller
        self.default_push_frame = robot.base_frame

    def build(self, friction: float | None) -> RobotModel:
        """The model itself (``friction`` applies to the simulator and the controllers)."""
        return self.robot

    def initial_state(self, robot: RobotModel) -> tuple[np.ndarray, np.ndarray, ContactState]:
        """Its configuration (standing if asked), at rest, every foot point down."""
        from raven_wbc.robots.stance import legged_initial_state

        return legged_initial_state(robot, self.pose)

    def forces(self, robot: RobotModel) -> ExternalForceModel:
        """The forces it was given, else the robot's own."""
        return self._forces if self._forces is not None else robot.forces

    def __repr__(self) -> str:
        return f"ModelSetup({self.robot!r}, pose={self.pose!r})"


class RobotPlugin:
    """A kind of robot a scenario can name.

    Attributes:
        names: the robot names it answers to.
        options: keys of the ``[robot]`` table it reads (besides ``name``).
        sections: further top-level scenario tables it reads (e.g. ``initial``).
        sim_keys: keys it reads in the ``[sim]`` table.
        contact_keys: keys it reads in the ``[contact]`` table (besides ``friction``).
    """

    names: tuple[str, ...] = ()
    options: frozenset[str] = frozenset()
    sections: frozenset[str] = frozenset()
    sim_keys: frozenset[str] = frozenset()
    contact_keys: frozenset[str] = frozenset()

    def parse(
        self, name: str, scenario: Mapping[str, Any], source: str | None = None
    ) -> RobotSetup:
        """Validate the robot's options and tables of a parsed scenario into a setup.

        ``scenario`` is the whole scenario table; the ``[robot]`` options are
        :func:`robot_options` of it.

        Raises:
            ConfigError: a bad option, naming the file.
        """
        raise NotImplementedError


def robot_options(scenario: Mapping[str, Any]) -> dict[str, Any]:
    """The ``[robot]`` table of a scenario without its ``name`` ({} for ``robot = "name"``)."""
    robot = scenario.get("robot")
    if isinstance(robot, Mapping):
        return {k: v for k, v in robot.items() if k != "name"}
    return {}


def robot_name(scenario: Mapping[str, Any], source: str | None = None) -> str:
    """The robot a scenario names: ``robot = "name"`` or ``[robot] name = "name"``.

    Raises:
        ConfigError: no robot, or not a name.
    """
    robot = scenario.get("robot")
    name = robot.get("name") if isinstance(robot, Mapping) else robot
    if not isinstance(name, str) or not name:
        raise ConfigError(
            'a scenario names its robot: robot = "solo12", or a [robot] table with '
            f'name = "..." and the robot\'s options; got robot = {robot!r}',
            source=source,
        )
    return name


def robot_plugins() -> dict[str, RobotPlugin]:
    """{robot name: plugin} of every robot a scenario can name (built in and registered).

    Raises:
        ConfigError: a registered entry point is not a :class:`RobotPlugin`.
    """
    from raven_wbc.robots.erd import ERD_PLUGIN
    from raven_wbc.robots.urdf import URDF_PLUGIN

    plugins: dict[str, RobotPlugin] = {}
    found: list[RobotPlugin] = [ERD_PLUGIN, URDF_PLUGIN]
    found += registered(ENTRY_POINT_GROUP, RobotPlugin)
    for plugin in found:
        for name in plugin.names:
            if name in plugins and plugins[name] is not plugin:
                raise ConfigError(
                    f"two robot plugins answer to {name!r}: {plugins[name]!r} and {plugin!r}"
                )
            plugins[name] = plugin
    return plugins


def robot_plugin(name: str, source: str | None = None) -> RobotPlugin:
    """The plugin of the robot called ``name``.

    Raises:
        ConfigError: no such robot; the message lists the valid names.
    """
    plugins = robot_plugins()
    plugin = plugins.get(name)
    if plugin is None:
        raise ConfigError(
            str(UnknownNameError("robot", name, sorted(plugins)))
            + f" (robot packages register under the {ENTRY_POINT_GROUP!r} entry points)",
            source=source,
        )
    return plugin
