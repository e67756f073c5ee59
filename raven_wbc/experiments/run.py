"""One run for every scenario: robot, behaviour, controller, simulator, summary, outputs.

>>> from raven_wbc.experiments.run import run, write_outputs
>>> result = run("jumping_takeoff")                      # doctest: +SKIP
>>> result.summary.metrics.takeoff_speed_mps             # doctest: +SKIP
>>> write_outputs(result, "out/jumping_takeoff")         # doctest: +SKIP

The same :func:`run` takes any robot a scenario can name (the shipped bird-inspired drone,
example-robot-data robots, a URDF with its feet) and any behaviour (balance, jump, take-off):
the scenario's robot plugin builds the robot, its initial state and its external forces, the
behaviour builds the reference and its section of the summary.
"""

from __future__ import annotations

from contextlib import nullcontext
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from raven_wbc.controllers.base import ControlCommand, RobotState
from raven_wbc.controllers.definition import ControllerDefinition, build_controller
from raven_wbc.core.actuators import ActuatorModel
from raven_wbc.core.contact import ContactState, with_body_contacts
from raven_wbc.core.model import RobotModel
from raven_wbc.core.terrain import Terrain
from raven_wbc.experiments.scenario import RobotBuilder, RobotCache, Scenario
from raven_wbc.experiments.summary import Summary, summarize
from raven_wbc.io import OutputLock, output_folder, write_json_atomic
from raven_wbc.robots.stance import check_balanced
from raven_wbc.sim.log import SimLog
from raven_wbc.sim.sensors import NoisySensors
from raven_wbc.sim.simulator import Simulator

GAVE_WAY = 0.1
"""Task-acceleration residual (m/s^2 or rad/s^2) above which a task level gave way."""


class RecordingController:
    """Wraps a controller and keeps the diagnostics of every tick (for summaries)."""

    def __init__(self, controller: Any) -> None:
        self.controller = controller
        self.ticks: list[tuple[float, dict[str, Any]]] = []
        self._task_residuals: dict[str, list[float]] = {}

    def reset(self) -> None:
        """Reset the wrapped controller and forget the recorded ticks."""
        self.controller.reset()
        self.ticks = []
        self._task_residuals = {}

    def compute(self, state: RobotState, t: float) -> ControlCommand:
        """Delegate and record."""
        command = self.controller.compute(state, t)
        self.ticks.append((t, command.info))
        levels = command.info.get("levels")
        if levels and state.contact.in_contact:
            for level in levels:
                if level.name == "regularization":
                    continue
                worst = self._task_residuals.setdefault(level.name, [0, 0, 0.0])
                worst[0] += 1
                worst[1] += int(level.residual > GAVE_WAY)
                worst[2] = max(worst[2], float(level.residual))
        return command

    def task_residuals(self) -> dict[str, dict[str, float]]:
        """Per task level, how often it gave way while a foot was on the ground.

        Over the control ticks with a foot on the ground: the share of ticks whose
        task-acceleration residual exceeded :data:`GAVE_WAY` (the task gave way to the levels
        above it or to a hard limit) and the largest residual.
        """
        return {
            name: {"gave_way_share": given / ticks, "max_residual": worst}
            for name, (ticks, given, worst) in self._task_residuals.items()
        }

    def diagnostics(self) -> dict[str, float]:
        """Aggregates over the recorded ticks (NaN-free; absent keys are skipped)."""
        out: dict[str, float] = {}
        gaps = [i["consistency_gap"] for _, i in self.ticks if "consistency_gap" in i]
        if gaps:
            out["consistency_gap_max"] = float(np.max(gaps))
            out["consistency_gap_median"] = float(np.median(gaps))
        acc = [i["acceleration_gap"] for _, i in self.ticks if "acceleration_gap" in i]
        if acc:
            out["acceleration_gap_median"] = float(np.median(acc))
        normals = [min(i["normal_forces"]) for _, i in self.ticks if i.get("normal_forces")]
        if normals:
            out["commanded_min_normal_force_N"] = float(np.min(normals))
        points = [
            min(i["point_normal_forces"]) for _, i in self.ticks if i.get("point_normal_forces")
        ]
        if points:
            out["commanded_min_point_normal_force_N"] = float(np.min(points))
        ratios = [i["friction_ratio"] for _, i in self.ticks if "friction_ratio" in i]
        if ratios:
            finite = [r for r in ratios if np.isfinite(r)]
            out["commanded_max_friction_ratio"] = float(np.max(finite)) if finite else 0.0
        excess = [i["torque_excess"] for _, i in self.ticks if "torque_excess" in i]
        if excess:
            out["commanded_torque_excess_Nm"] = float(np.max(excess))
        relaxed = [i.get("relaxed", False) for _, i in self.ticks if "levels" in i]
        if relaxed:
            out["relaxed_ticks"] = float(np.sum(relaxed))
            first = [t for t, i in self.ticks if i.get("relaxed")]
            if first:
                out["first_relaxed_t_s"] = float(first[0])
            out["max_hard_violation"] = float(
                max(i.get("hard_violation", 0.0) for _, i in self.ticks if "levels" in i)
            )
            eom = [i["eom_residual"] for _, i in self.ticks if "eom_residual" in i]
            if eom:  # only a verifying controller measures it
                out["max_eom_residual"] = float(max(eom))
        return out


@dataclass
class Run:
    """A finished run: scenario, robot, the log and its summary.

    Attributes:
        scenario: the scenario.
        robot: the robot model simulated.
        controller_name: the controller definition's name.
        log: the simulation log.
        summary: the summary (generic metrics and the behaviour's section).
        ticks: (t, diagnostics) of every control tick.
    """

    scenario: Scenario
    robot: RobotModel
    controller_name: str
    log: SimLog
    summary: Summary
    ticks: list[tuple[float, Any]] = field(default_factory=list)


def check_start(
    robot: RobotModel, q0: np.ndarray, contact0: ContactState, terrain: Terrain | None = None
) -> None:
    """Refuse a start that cannot stand: a robot on the ground with its CoM off its support.

    The support is every point touching the ground at t = 0 (feet and body contacts).

    Raises:
        StateError: the CoM's ground projection is outside the support polygon, a point is
            under the ground (``terrain``'s surface under it), or a touching foot is not on it.
    """
    contact = with_body_contacts(robot, contact0, q0, terrain)
    points = [
        anchor
        for fc in contact.feet
        for element, anchor in fc.anchors.items()
        if element in fc.active
    ]
    if points:
        check_balanced(robot, q0, points)


def build(
    scenario: Scenario,
    robot: RobotModel,
    controller: str | Path | ControllerDefinition | None,
    q0: np.ndarray,
    contact0: ContactState,
    *,
    verify: bool | None = None,
) -> tuple[ControllerDefinition, Any]:
    """The scenario's controller definition and the controller built from it.

    ``controller``: a definition by name, path or object (default the scenario's);
    ``verify`` overrides the definition's (HQP: re-check every solution).
    """
    definition = (
        controller
        if isinstance(controller, ControllerDefinition)
        else ControllerDefinition.load(controller or scenario.controller)
    )
    if verify is not None:
        definition = replace(definition, verify=verify)
    act = scenario.behaviour_object
    forces = scenario.setup.forces(robot)
    # The reference serves the definition's tasks, and the posture the null-space cascade
    # flies with in flight; a joint hold serves none.
    served = (
        {str(task["name"]) for task in definition.tasks} | {"posture"}
        if definition.kind != "hold"
        else set()
    )
    reference = act.reference(robot, scenario.spec, q0, forces=forces, tasks=served)
    built = build_controller(
        definition,
        robot,
        reference,
        forces=forces,
        directions=act.directions(scenario.spec),
        baumgarte=scenario.settings.baumgarte,
        friction=scenario.friction,
        initial_state=(q0, contact0),
    )
    return definition, built


def run(
    scenario: str | Path | Scenario,
    controller: str | Path | ControllerDefinition | None = None,
    *,
    progress: bool = False,
    verify: bool | None = None,
    robot_builder: RobotBuilder | None = None,
) -> Run:
    """Simulate a scenario with a controller (default: the scenario's) and summarize it.

    Args:
        scenario: a shipped scenario's name, a TOML path, or a :class:`Scenario`.
        controller: a controller definition's name, path or object.
        progress: show a progress bar on stderr.
        verify: override the definition's: an HQP then re-checks every solution against the
            unreduced problem and the summary reports the largest equation-of-motion residual.
        robot_builder: ``robot_builder(setup, friction) -> RobotModel`` for the controller's
            model and the simulated robot (default a new one from the setup; a sweep reuses
            robots across runs).

    Raises:
        ConfigError: a bad scenario or definition (before any simulation).
        StateError: a start that cannot stand.
        SimulationError: the simulation met an impossible state.
    """
    make = robot_builder or RobotCache()  # the load's checks and the run share one robot
    sc = scenario if isinstance(scenario, Scenario) else Scenario.load(scenario, robot_builder=make)
    robot = make(sc.setup, sc.friction)
    q0, v0, contact0 = sc.setup.initial_state(robot)
    check_start(robot, q0, contact0, sc.terrain)
    definition, built = build(sc, robot, controller, q0, contact0, verify=verify)
    truth = sc.truth
    measured = (
        NoisySensors(
            built,
            robot,
            std_q=truth.sensor_noise_q,
            std_v=truth.sensor_noise_v,
            seed=truth.noise_seed,
        )
        if truth.noisy
        else built
    )
    recorder = RecordingController(measured)
    # The simulated world: the controller's model unless [truth] says otherwise.
    sim_setup = sc.setup.truth(dict(truth.params), sc.source) if truth.params else sc.setup
    sim_robot = robot if sim_setup is sc.setup else make(sim_setup, sc.friction)
    settings = replace(sc.settings, progress=progress)
    ground = truth.friction if truth.friction is not None else sc.friction
    if ground is not None:
        settings = replace(settings, friction=ground)
    sim = Simulator(
        sim_robot,
        settings,
        controller=recorder,
        forces=sim_setup.forces(sim_robot),
        pushes=sc.pushes,
        terrain=sc.terrain,
        actuator=ActuatorModel(sim_robot, torque_scale=truth.torque_scale),
    )
    log = sim.run(q0, v0, contact0)
    log.meta.update({"scenario": sc.name, "controller": definition.name})
    act = sc.behaviour_object
    summary = summarize(
        sim_robot,
        log,
        scenario=sc.name,
        behaviour=sc.behaviour,
        controller=definition.name,
        recorder=recorder,
        metrics=act.metrics(sim_robot, log, sc.spec, recorder),
        terrain=sc.terrain,
        ground_height=min((fc.ground_height for fc in contact0.feet), default=0.0),
    )
    return Run(sc, sim_robot, definition.name, log, summary, recorder.ticks)


def write_outputs(
    result: Run,
    out_dir: str | Path,
    *,
    html: bool = True,
    plots: bool = True,
    lock: bool = True,
    slow_motion: float | None = None,
) -> dict[str, Path]:
    """Write summary.json, log.npz, the behaviour's plot (PNG) and meshcat pages.

    The outputs are a set: they are written into a temporary folder beside ``out_dir`` that
    then replaces it (:func:`raven_wbc.io.output_folder`), under the folder's lock
    (:class:`raven_wbc.io.OutputLock`: another process writing the same folder is refused;
    ``lock=False`` when the caller holds it). ``out_dir`` holds one complete run, the
    previous one or this one, never a mix. The animation plays ``slow_motion`` times slower
    than real time (default the behaviour's
    :attr:`~raven_wbc.experiments.behaviour.Behaviour.slow_motion`).

    Returns:
        {kind: final path} of every file written.

    Raises:
        OutputError: ``out_dir`` is not a folder, not writable, or in use by another run.
    """
    out = Path(out_dir)
    act = result.scenario.behaviour_object
    with OutputLock(out) if lock else nullcontext(), output_folder(out) as tmp:
        names: dict[str, str] = {}
        names["log"] = result.log.save(tmp / "log.npz").name
        if plots:
            figure = act.plot(result, tmp / "plot.png")
            if figure is not None:
                names["plot"] = figure.name
        if html:
            from raven_wbc.viz import animation_html, pose_html

            instants = key_instants(result)
            title = f"{result.scenario.name} / {result.controller_name}"
            names["poses"] = pose_html(
                result.robot,
                {k: result.log.q[i] for k, i in instants.items()},
                tmp / "poses.html",
                title=title,
            ).name
            names["animation"] = animation_html(
                result.robot,
                result.log.t,
                result.log.q,
                tmp / "animation.html",
                slow_motion=animation_pace(result.scenario, slow_motion),
                title=title,
                terrain=result.scenario.terrain,
            ).name
        names["summary"] = write_json_atomic(tmp / "summary.json", result.summary.to_dict()).name
    return {kind: out / name for kind, name in names.items()}


def animation_pace(scenario: Scenario, slow_motion: float | None = None) -> float:
    """The slow-motion factor of a scenario's animation.

    ``slow_motion``, else its behaviour's
    (:attr:`~raven_wbc.experiments.behaviour.Behaviour.slow_motion`).
    """
    return scenario.behaviour_object.slow_motion if slow_motion is None else slow_motion


def key_instants(result: Run) -> dict[str, int]:
    """Log indices of the behaviour's named instants (initial, take-off, apex, final...)."""
    act = result.scenario.behaviour_object
    return act.key_instants(result.log, result.summary.metrics)
