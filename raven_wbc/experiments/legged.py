"""Legged-robot scenarios (example-robot-data robots): load, simulate, summarize, write.

A legged scenario is a TOML file in ``sim/`` with a ``robot`` key (``sim/solo12_jump.toml``)::

    name = "solo12_jump"
    robot = "solo12"              # raven_wbc.robots.ROBOTS
    controller = "hqp_legged"     # controllers/hqp_legged.toml
    behaviour = "jump"            # or "balance"

    [jump]                        # behaviour = "jump" only
    stand_s = 0.1
    speed_mps = 0.6
    push_height_m = 0.05

    [[push]]                      # optional, unknown to the controller
    frame = "base_link"
    force_n = [0.0, 60.0, 0.0]
    start_s = 0.2
    duration_s = 0.1

    [contact]
    friction = 0.8

    [sim]
    duration_s = 0.8

>>> from raven_wbc.experiments.legged import run_legged
>>> run = run_legged("solo12_jump")             # doctest: +SKIP
>>> run.summary.liftoff_spread_s                # doctest: +SKIP
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from contextlib import nullcontext
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from raven_wbc.config import check_keys, get_number, read_toml
from raven_wbc.controllers.definition import ControllerDefinition, build_controller
from raven_wbc.core.contact import ContactState, initial_contact
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import ConfigError, RavenError, UnknownNameError
from raven_wbc.experiments.run import RecordingController
from raven_wbc.experiments.summary import feet_liftoff_times, step_time_stats
from raven_wbc.io import OutputLock, json_ready, output_folder, write_json_atomic
from raven_wbc.references.balance import BalanceReference, JumpSpec, VerticalJumpReference
from raven_wbc.resources import resolve
from raven_wbc.robots.erd import ROBOTS, load_robot
from raven_wbc.sim.log import SimLog
from raven_wbc.sim.scenario import parse_friction, parse_pushes, parse_settings
from raven_wbc.sim.simulator import ExternalPush, SimSettings, Simulator

BEHAVIOURS = ("balance", "jump")
_TOP = {"name", "description", "robot", "controller", "behaviour", "jump", "push", "contact", "sim"}
_JUMP = {"stand_s", "speed_mps", "push_height_m"}
_CONTACT = {"friction"}


@dataclass(frozen=True)
class LeggedScenario:
    """A validated legged-robot scenario.

    Attributes:
        name, description: as in the file.
        robot: the example-robot-data robot (a key of :data:`raven_wbc.robots.ROBOTS`).
        controller: default controller definition.
        behaviour: ``balance`` or ``jump``.
        jump: the jump (``behaviour = "jump"``).
        pushes: external forces the controller does not know about.
        friction: friction coefficient (None: the robot's).
        settings: integrator settings (aerodynamics off).
        source: file it came from.
    """

    name: str
    robot: str
    description: str = ""
    controller: str = "hqp_legged"
    behaviour: str = "balance"
    jump: JumpSpec = field(default_factory=JumpSpec)
    pushes: tuple[ExternalPush, ...] = ()
    friction: float | None = None
    settings: SimSettings = field(default_factory=SimSettings)
    source: str | None = None

    @classmethod
    def from_dict(cls, table: Mapping[str, Any], source: str | None = None) -> LeggedScenario:
        """Validate a parsed scenario table."""
        if not isinstance(table.get("robot"), str):
            raise ConfigError(
                'not a legged-robot scenario (it has no robot = "solo12" or similar): a '
                "take-off scenario runs with raven-wbc takeoff --scenario",
                source=source,
            )
        check_keys(table, _TOP, "top level", source, required=("name", "robot"))
        robot = str(table["robot"])
        if robot not in ROBOTS:
            raise ConfigError(str(UnknownNameError("robot", robot, ROBOTS)), source=source)
        behaviour = str(table.get("behaviour", "balance"))
        if behaviour not in BEHAVIOURS:
            raise ConfigError(
                str(UnknownNameError("behaviour", behaviour, BEHAVIOURS)), source=source
            )
        jump = table.get("jump", {})
        if jump and behaviour != "jump":
            raise ConfigError(
                f'a [jump] table needs behaviour = "jump", got {behaviour!r}', source=source
            )
        check_keys(jump, _JUMP, "jump", source)
        defaults = JumpSpec()
        try:
            spec = JumpSpec(
                stand=get_number(jump, "stand_s", defaults.stand, "jump", source, minimum=0.0),
                speed=get_number(jump, "speed_mps", defaults.speed, "jump", source, minimum=0.0),
                push_height=get_number(
                    jump, "push_height_m", defaults.push_height, "jump", source, minimum=0.0
                ),
            )
        except ConfigError as exc:
            raise ConfigError(str(exc), source=source) from None
        contact = table.get("contact", {})
        check_keys(contact, _CONTACT, "contact", source)
        friction = parse_friction(contact, source)
        settings = parse_settings(table.get("sim", {}), source)
        base = ROBOTS[robot].base_frame
        pushes = parse_pushes(table.get("push", []), source, default_frame=base)
        if pushes:  # frames are checked against the model at load, not at the first run
            model = load_robot(robot, visuals=False)
            for push in pushes:
                try:
                    model.frame_id(push.frame)
                except RavenError as exc:
                    raise ConfigError(str(exc), source=source) from None
        return cls(
            name=str(table["name"]),
            robot=robot,
            description=str(table.get("description", "")),
            controller=str(table.get("controller", "hqp_legged")),
            behaviour=behaviour,
            jump=spec,
            pushes=pushes,
            friction=friction,
            settings=settings,
            source=source,
        )

    @classmethod
    def load(cls, name_or_path: str | Path) -> LeggedScenario:
        """Load a shipped scenario by name (``solo12_jump``...) or a TOML path."""
        path = resolve("sim", name_or_path)
        return cls.from_dict(read_toml(path), source=str(path))

    def build_robot(self) -> RobotModel:
        """The robot, its pushes' frames checked."""
        robot = load_robot(self.robot, friction_coefficient=self.friction)
        try:
            for push in self.pushes:
                robot.frame_id(push.frame)
        except RavenError as exc:
            raise ConfigError(str(exc), source=self.source) from None
        return robot

    def initial_state(self, robot: RobotModel) -> tuple[np.ndarray, np.ndarray, ContactState]:
        """(q0, v0, contact0): the robot's reference configuration, every point on the ground.

        Point feet start in TIP (their one point down), line feet in FLAT (heel and toe).
        """
        phase = "TIP" if all(len(f.points) == 1 for f in robot.feet) else "FLAT"
        return robot.q0.copy(), np.zeros(robot.nv), initial_contact(robot, robot.q0, phase)

    def reference(self, robot: RobotModel, q0: np.ndarray) -> BalanceReference:
        """The behaviour's reference source."""
        if self.behaviour == "jump":
            return VerticalJumpReference(robot, q0, self.jump)
        return BalanceReference(robot, q0)


def is_legged_scenario(name_or_path: str | Path) -> bool:
    """True if the scenario file names a ``robot`` (a legged scenario, not a RAVEN one)."""
    return isinstance(read_toml(resolve("sim", name_or_path)).get("robot"), str)


@dataclass
class LeggedSummary:
    """Outcome of one legged run (SI units; ``_deg`` in degrees).

    Attributes:
        feet_liftoff_s: when each foot last left the ground before the flight (jump).
        liftoff_spread_s: latest minus earliest of those (0: all feet left together).
        takeoff_com_velocity_mps: CoM velocity at the take-off instant (jump).
        apex_height_gain_m: highest CoM minus its initial height.
        landed: a touchdown followed the flight.
        max_com_deviation_m: largest horizontal CoM distance from its start (balance).
        final_com_error_m: horizontal CoM distance from its start at the end.
        final_com_speed_mps: CoM speed at the end.
        max_base_tilt_deg: largest roll or pitch of the base.
        max_friction_ratio: largest |f_t| / f_n of a foot on the ground in the simulation
            (a sliding foot sits on the cone: exactly mu).
        min_normal_force_N: smallest normal force of a foot on the ground.
        torque_limit_excess_Nm: largest commanded torque beyond the envelope.
        relaxed_ticks: control ticks whose hard constraints had to be relaxed.
    """

    scenario: str
    robot: str
    controller: str
    behaviour: str
    feet_liftoff_s: dict[str, float | None]
    liftoff_spread_s: float | None
    takeoff_time_s: float | None
    takeoff_com_velocity_mps: list[float] | None
    apex_height_gain_m: float
    landed: bool
    max_com_deviation_m: float
    final_com_error_m: float
    final_com_speed_mps: float
    max_base_tilt_deg: float
    max_friction_ratio: float
    friction_coefficient: float
    min_normal_force_N: float
    torque_limit_excess_Nm: float
    slip_events: int
    relaxed_ticks: int
    control_step_us: dict[str, float]
    events: list[dict[str, Any]]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (NaN becomes null)."""
        return json_ready(asdict(self))


def summarize_legged(
    robot: RobotModel,
    log: SimLog,
    *,
    scenario: LeggedScenario,
    controller: str,
    ticks: list[tuple[float, dict[str, Any]]],
) -> LeggedSummary:
    """The summary of a legged run."""
    takeoffs = log.events_of("takeoff")
    t_off = takeoffs[0].time_s if takeoffs else None
    liftoffs = feet_liftoff_times(log, t_off)
    times = [t for t in liftoffs.values() if t is not None]
    spread = (max(times) - min(times)) if t_off is not None and times else None
    v_off = None
    if t_off is not None:
        i = min(int(np.searchsorted(log.t, t_off)), len(log) - 1)
        v_off = [float(x) for x in log.com_velocity[i]]
    landed = t_off is not None and any(e.time_s > t_off for e in log.events_of("touchdown"))
    horizontal = np.linalg.norm(log.com[:, :2] - log.com[0, :2], axis=1)
    rpy = np.array(
        [pin.rpy.matrixToRpy(pin.Quaternion(q[3:7]).normalized().toRotationMatrix()) for q in log.q]
    )
    normal, tangential = log.foot_forces()
    codes = log.phase_codes
    flight = {log.phase_names.index(p) for p in ("FLIGHT", "FLIGHT_STOP")}
    on_ground = ~np.isin(codes, list(flight))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(normal > 1e-9, tangential / normal, 0.0)
    excess = np.maximum(
        0.0, np.maximum(log.tau_command - log.torque_upper, log.torque_lower - log.tau_command)
    )
    return LeggedSummary(
        scenario=scenario.name,
        robot=robot.name,
        controller=controller,
        behaviour=scenario.behaviour,
        feet_liftoff_s=liftoffs,
        liftoff_spread_s=spread,
        takeoff_time_s=t_off,
        takeoff_com_velocity_mps=v_off,
        apex_height_gain_m=float(log.com[:, 2].max() - log.com[0, 2]),
        landed=landed,
        max_com_deviation_m=float(horizontal.max()),
        final_com_error_m=float(horizontal[-1]),
        final_com_speed_mps=float(np.linalg.norm(log.com_velocity[-1])),
        max_base_tilt_deg=float(np.degrees(np.abs(rpy[:, :2]).max())),
        max_friction_ratio=float(ratio[on_ground].max(initial=0.0)),
        friction_coefficient=float(log.meta.get("friction", robot.friction_coefficient)),
        min_normal_force_N=float(normal[on_ground].min(initial=math.inf)),
        torque_limit_excess_Nm=float(excess.max(initial=0.0)),
        slip_events=len(log.events_of("slip")),
        relaxed_ticks=int(sum(bool(i.get("relaxed")) for _, i in ticks)),
        control_step_us=step_time_stats(log.meta.get("control_step_us", [])),
        events=[e.as_dict() for e in log.events],
    )


@dataclass
class LeggedRun:
    """A finished legged run."""

    scenario: LeggedScenario
    robot: RobotModel
    controller_name: str
    log: SimLog
    summary: LeggedSummary
    ticks: list[tuple[float, dict[str, Any]]] = field(default_factory=list)


def run_legged(
    scenario: str | Path | LeggedScenario,
    controller: str | Path | ControllerDefinition | None = None,
    *,
    progress: bool = False,
    verify: bool | None = None,
) -> LeggedRun:
    """Simulate a legged scenario with a controller (default: the scenario's).

    ``verify`` overrides the definition's: an HQP then re-checks every solution against the
    unreduced problem (see :class:`~raven_wbc.controllers.hqp.HQPController`).
    """
    sc = scenario if isinstance(scenario, LeggedScenario) else LeggedScenario.load(scenario)
    robot = sc.build_robot()
    q0, v0, contact0 = sc.initial_state(robot)
    definition = (
        controller
        if isinstance(controller, ControllerDefinition)
        else ControllerDefinition.load(controller or sc.controller)
    )
    if verify is not None:
        definition = replace(definition, verify=verify)
    built = build_controller(
        definition,
        robot,
        sc.reference(robot, q0),
        baumgarte=sc.settings.baumgarte,
        friction=sc.friction,
        initial_state=(q0, contact0),
    )
    recorder = RecordingController(built)
    settings = replace(sc.settings, progress=progress)
    if sc.friction is not None:
        settings = replace(settings, friction=sc.friction)
    log = Simulator(robot, settings, controller=recorder, pushes=sc.pushes).run(q0, v0, contact0)
    log.meta.update({"scenario": sc.name, "controller": definition.name})
    summary = summarize_legged(
        robot, log, scenario=sc, controller=definition.name, ticks=recorder.ticks
    )
    return LeggedRun(sc, robot, definition.name, log, summary, recorder.ticks)


def write_legged_outputs(
    run: LeggedRun, out_dir: str | Path, *, html: bool = True, lock: bool = True
) -> dict:
    """Write summary.json, log.npz and meshcat pages (poses, animation) as one set.

    Like :func:`raven_wbc.experiments.run.write_outputs`: written into a temporary folder that
    replaces ``out_dir``, under its lock (``lock=False`` when the caller holds it).
    """
    from raven_wbc.viz import animation_html, pose_html

    out = Path(out_dir)
    with OutputLock(out) if lock else nullcontext(), output_folder(out) as tmp:
        names: dict[str, str] = {"log": run.log.save(tmp / "log.npz").name}
        if html:
            log = run.log
            instants = {"initial": 0}
            if run.summary.takeoff_time_s is not None:
                instants["takeoff"] = min(
                    int(np.searchsorted(log.t, run.summary.takeoff_time_s)), len(log) - 1
                )
                instants["apex"] = int(np.argmax(log.com[:, 2]))
            else:
                instants["largest deviation"] = int(
                    np.argmax(np.linalg.norm(log.com[:, :2] - log.com[0, :2], axis=1))
                )
            instants["final"] = len(log) - 1
            title = f"{run.scenario.name} / {run.controller_name}"
            names["poses"] = pose_html(
                run.robot,
                {k: log.q[i] for k, i in instants.items()},
                tmp / "poses.html",
                title=title,
            ).name
            names["animation"] = animation_html(
                run.robot, log.t, log.q, tmp / "animation.html", title=title
            ).name
        names["summary"] = write_json_atomic(tmp / "summary.json", run.summary.to_dict()).name
    return {kind: out / name for kind, name in names.items()}
