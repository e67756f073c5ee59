"""Run a take-off scenario end to end and write its outputs.

>>> from raven_wbc.experiments.run import run_takeoff
>>> run = run_takeoff("jumping_takeoff", controller="hqp")   # doctest: +SKIP
>>> run.summary.takeoff_speed_mps                           # doctest: +SKIP
"""

from __future__ import annotations

from contextlib import nullcontext
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from raven_wbc.controllers.base import ControlCommand, RobotState
from raven_wbc.controllers.definition import ControllerDefinition, build_controller
from raven_wbc.core.contact import ContactState
from raven_wbc.io import OutputLock, output_folder, write_json_atomic
from raven_wbc.robots.raven.model import RavenModel
from raven_wbc.robots.raven.scenario import Scenario
from raven_wbc.robots.raven.summary import TakeoffSummary, summarize
from raven_wbc.robots.raven.takeoff import TAKEOFF_TASKS, TakeoffReference
from raven_wbc.sim.log import SimLog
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
            out["max_hard_violation"] = float(
                max(i.get("hard_violation", 0.0) for _, i in self.ticks if "levels" in i)
            )
            eom = [i["eom_residual"] for _, i in self.ticks if "eom_residual" in i]
            if eom:  # only a verifying controller measures it
                out["max_eom_residual"] = float(max(eom))
        return out


@dataclass
class TakeoffRun:
    """A finished run: scenario, robot, the log and its summary."""

    scenario: Scenario
    robot: RavenModel
    controller_name: str
    log: SimLog
    summary: TakeoffSummary
    ticks: list[tuple[float, dict[str, Any]]] = field(default_factory=list)


def make_controller(
    scenario: Scenario,
    robot: RavenModel,
    controller: str | Path | ControllerDefinition | None,
    q0: np.ndarray,
    contact0: ContactState,
    *,
    verify: bool | None = None,
):
    """The scenario's controller and its reference (definition by name, path or object).

    ``verify`` overrides the definition's (HQP: re-check every solution).
    """
    definition = (
        controller
        if isinstance(controller, ControllerDefinition)
        else ControllerDefinition.load(controller or scenario.controller)
    )
    if verify is not None:
        definition = replace(definition, verify=verify)
    # The reference serves the definition's tasks, and the posture the null-space cascade
    # flies with in flight.
    served = {str(task["name"]) for task in definition.tasks} | {"posture"}
    forces = scenario.forces(robot)
    reference = TakeoffReference(
        robot,
        scenario.takeoff,
        q0,
        forces=forces,
        tasks=sorted(served & set(TAKEOFF_TASKS)) if definition.kind != "hold" else (),
    )
    directions = {"takeoff": scenario.takeoff.direction, "takeoff_normal": scenario.takeoff.normal}
    built = build_controller(
        definition,
        robot,
        reference,
        forces=forces,
        directions=directions,
        baumgarte=scenario.settings.baumgarte,
        friction=scenario.friction,
        initial_state=(q0, contact0),
    )
    return definition, built


def run_takeoff(
    scenario: str | Path | Scenario,
    controller: str | Path | ControllerDefinition | None = None,
    *,
    progress: bool = False,
    verify: bool | None = None,
) -> TakeoffRun:
    """Simulate a scenario with a controller (default: the scenario's) and summarize it.

    ``verify`` overrides the definition's: an HQP then re-checks every solution against the
    unreduced problem and the summary reports the largest equation-of-motion residual.
    """
    sc = scenario if isinstance(scenario, Scenario) else Scenario.load(scenario)
    robot = sc.robot()
    q0, v0, contact0 = sc.initial_state(robot)
    definition, built = make_controller(sc, robot, controller, q0, contact0, verify=verify)
    recorder = RecordingController(built)
    settings = sc.settings
    if progress != settings.progress:
        settings = replace(settings, progress=progress)
    if sc.friction is not None:
        settings = replace(settings, friction=sc.friction)
    sim = Simulator(robot, settings, controller=recorder, forces=sc.forces(robot), pushes=sc.pushes)
    log = sim.run(q0, v0, contact0)
    log.meta.update({"scenario": sc.name, "controller": definition.name})
    summary = summarize(
        robot,
        log,
        scenario=sc.name,
        controller=definition.name,
        diagnostics=recorder.diagnostics(),
        commanded_direction_deg=sc.takeoff.angle_deg if sc.takeoff.legs == "push" else None,
        task_residuals=recorder.task_residuals(),
    )
    return TakeoffRun(sc, robot, definition.name, log, summary, recorder.ticks)


def write_outputs(
    run: TakeoffRun,
    out_dir: str | Path,
    *,
    html: bool = True,
    plots: bool = True,
    lock: bool = True,
) -> dict[str, Path]:
    """Write summary.json, log.npz, plots (PNG) and meshcat pages into ``out_dir``.

    The outputs are a set: they are written into a temporary folder beside ``out_dir`` that
    then replaces it (:func:`raven_wbc.io.output_folder`), under the folder's lock
    (:class:`raven_wbc.io.OutputLock`: another process writing the same folder is refused).
    ``out_dir`` holds one complete run, the previous one or this one, never a mix.

    Returns:
        {kind: final path} of every file written.

    Raises:
        OutputError: ``out_dir`` is not a folder, not writable, or in use by another run.
    """
    out = Path(out_dir)
    with OutputLock(out) if lock else nullcontext(), output_folder(out) as tmp:
        names: dict[str, str] = {}
        names["log"] = run.log.save(tmp / "log.npz").name
        if plots:
            from raven_wbc.robots.raven.plots import plot_takeoff

            names["plot"] = plot_takeoff(run, tmp / "takeoff.png").name
        if html:
            from raven_wbc.viz import animation_html, pose_html

            instants = key_instants(run)
            title = f"{run.scenario.name} / {run.controller_name}"
            names["poses"] = pose_html(
                run.robot,
                {k: run.log.q[i] for k, i in instants.items()},
                tmp / "poses.html",
                title=title,
            ).name
            names["animation"] = animation_html(
                run.robot, run.log.t, run.log.q, tmp / "animation.html", title=title
            ).name
        names["summary"] = write_json_atomic(tmp / "summary.json", run.summary.to_dict()).name
    return {kind: out / name for kind, name in names.items()}


def key_instants(run: TakeoffRun) -> dict[str, int]:
    """Log indices of the named instants: initial, takeoff, apex, final (when they exist)."""
    log = run.log
    out = {"initial": 0}
    if run.summary.takeoff_time_s is not None:
        i_off = int(np.searchsorted(log.t, run.summary.takeoff_time_s))
        out["takeoff"] = min(i_off, len(log) - 1)
        after = log.com[out["takeoff"] :, 2]
        if after.size:
            out["apex"] = out["takeoff"] + int(np.argmax(after))
    out["final"] = len(log) - 1
    return out
