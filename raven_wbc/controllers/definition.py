"""Controller definitions: TOML files in ``controllers/`` and the controllers they build.

A definition names the controller kind, the task stack in priority order with gains, and the
solver settings and limits (HQP) or damping and recursion (null-space). Example::

    name = "hqp"
    kind = "hqp"

    [solver]
    backend = "proxqp"          # proxqp | qpsolvers:daqp | ... | daqp-native | weighted
    eps_abs = 1e-9
    max_iter = 200
    on_infeasible = "relax"     # or "raise"

    [[tasks]]                   # highest priority first
    name = "pitch"
    type = "pitch"
    kp = 400.0
    kd = 40.0

    [[tasks]]
    name = "along"
    type = "com"                # CoM along a direction ...
    direction = "takeoff"       # ... the scenario's take-off direction
    kp = 400.0
    kd = 40.0

    [limits]
    torque = true
    friction = true

Task types: ``pitch``; ``com`` (``axes`` or ``direction``: ``"takeoff"``,
``"takeoff_normal"`` or ``[x, y, z]``); ``frame_position`` (``frame``, ``axes``);
``orientation`` (``frame``, ``angles``: subset of roll, pitch, yaw);
``posture`` (``joints``, or ``"actuated"``); ``angular_momentum`` (``axes``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from raven_wbc.config import check_keys, get_number, get_numbers, read_toml
from raven_wbc.controllers.hold import JointHold
from raven_wbc.controllers.hqp import (
    BACKENDS,
    MAX_EPS_ABS,
    MIN_EPS_ABS,
    POLICIES,
    HQPController,
    Limits,
    Regularization,
)
from raven_wbc.controllers.nullspace import RECURSIONS, NullSpaceController
from raven_wbc.core.contact import ContactState
from raven_wbc.core.dynamics import static_torques
from raven_wbc.core.forces import ExternalForceModel
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import ConfigError, FrameNotFoundError, UnknownNameError
from raven_wbc.resources import resolve
from raven_wbc.tasks import (
    MAX_GAINS,
    AngularMomentumTask,
    ComTask,
    FramePositionTask,
    OrientationTask,
    PitchTask,
    PostureTask,
    Task,
)

KINDS = ("hqp", "nullspace", "hold")
TASK_TYPES = ("pitch", "com", "frame_position", "orientation", "posture", "angular_momentum")
_TASK_KEYS = {
    "pitch": {"name", "type", "kp", "kd"},
    "com": {"name", "type", "kp", "kd", "axes", "direction"},
    "frame_position": {"name", "type", "kp", "kd", "frame", "axes"},
    "orientation": {"name", "type", "kp", "kd", "frame", "angles"},
    "posture": {"name", "type", "kp", "kd", "joints"},
    "angular_momentum": {"name", "type", "kd", "axes"},
}
_LIMIT_KEYS = {
    "torque",
    "unilateral",
    "friction",
    "joint_position",
    "joint_speed",
    "min_normal_force",
    "horizon",
    "speed_horizon",
    "torque_scale",
    "friction_scale",
    "torque_rate",
}


TABLE_KEYS = {
    "solver": frozenset(
        {
            "backend",
            "eps_abs",
            "max_iter",
            "on_infeasible",
            "weights",
            "verify",
            "release_pulling",
            "plan_resting_stops",
        }
    ),
    "limits": frozenset(_LIMIT_KEYS),
    "regularization": frozenset({"qddot", "torque", "force", "epsilon"}),
    "nullspace": frozenset({"damping", "recursion", "flight_hold", "diagnostics"}),
    "hold": frozenset({"kp", "kd", "feedforward"}),
}
"""The keys of a definition's tables (besides ``[[tasks]]``, whose keys are per type)."""
TASK_KEYS = {kind: frozenset(keys) for kind, keys in _TASK_KEYS.items()}
"""The keys of a task table, per task type."""


def _check_task_types(task: Mapping[str, Any], where: str, source: str | None) -> None:
    """The types of a task table's values (the keys were checked already)."""

    def fail(key: str, expected: str) -> None:
        raise ConfigError(f"[{where}] {key} must be {expected}, got {task[key]!r}", source=source)

    if not (isinstance(task["name"], str) and task["name"]):
        fail("name", "a non-empty string")
    for key in ("axes", "frame"):
        if key in task and not (isinstance(task[key], str) and task[key]):
            fail(key, 'a non-empty string (e.g. axes = "xz")')
    if "direction" in task:
        d = task["direction"]
        ok = isinstance(d, str) or (
            isinstance(d, list)
            and len(d) == 3
            and all(isinstance(x, int | float) and not isinstance(x, bool) for x in d)
        )
        if not ok:
            fail("direction", 'a named direction ("takeoff", "takeoff_normal") or [x, y, z]')
    for key in ("joints", "angles"):
        if key in task:
            value = task[key]
            if not (
                (key == "joints" and value == "actuated")
                or (isinstance(value, list) and value and all(isinstance(x, str) for x in value))
            ):
                fail(
                    key, "a non-empty list of names" + (' or "actuated"' if key == "joints" else "")
                )


_HQP_ONLY = frozenset({"solver", "limits", "regularization", "phase_stacks"})
"""The sections only the strict-priority QP reads."""


@dataclass(frozen=True)
class ControllerDefinition:
    """A validated controller definition.

    Attributes:
        name: definition name.
        kind: ``hqp`` or ``nullspace``.
        tasks: task tables in priority order (validated).
        backend, eps_abs, max_iter, on_infeasible, weights: HQP solver settings.
        verify: HQP re-checks every solution against the unreduced problem (slower; the
            tests and the benchmarks' correctness passes turn it on).
        release_pulling: HQP, when relaxed, re-plans with the contact elements its plan makes
            pull released (:class:`~raven_wbc.controllers.hqp.HQPController`); default true.
        plan_resting_stops: HQP plans a toe resting on its just-released stop as on it
            (``[solver] plan_resting_stops``); default true.
        limits, regularization: HQP hard level and last level.
        phase_stacks: HQP, per phase of the reference, another priority order of the tasks:
            (phase, levels) pairs, each level a tuple of task names (``[phase_stacks]``).
        damping, recursion, flight_hold: null-space settings (flight_hold is the PD of
            the ``hold`` kind too).
        diagnostics: null-space: evaluate what each command really does (a constrained
            forward dynamics per tick, outside the timed step).
        hold_feedforward: ``hold`` kind adds the static torques of the initial state.
        source: the file it came from, if any.
    """

    name: str
    kind: str
    tasks: tuple[dict[str, Any], ...]
    backend: str = "proxqp"
    eps_abs: float = 1e-9
    max_iter: int = 200
    on_infeasible: str = "relax"
    weights: tuple[float, ...] | None = None
    verify: bool = False
    release_pulling: bool = True
    plan_resting_stops: bool = True
    limits: Limits = field(default_factory=Limits)
    regularization: Regularization = field(default_factory=Regularization)
    phase_stacks: tuple[tuple[str, tuple[tuple[str, ...], ...]], ...] = ()
    damping: float = 1e-4
    recursion: str = "standard"
    flight_hold: tuple[float, float] = (5.0, 0.1)
    diagnostics: bool = False
    hold_feedforward: bool = True
    source: str | None = None

    @classmethod
    def from_dict(cls, table: Mapping[str, Any], source: str | None = None) -> ControllerDefinition:
        """Validate a parsed definition."""
        check_keys(
            table,
            {
                "name",
                "kind",
                "description",
                "tasks",
                "solver",
                "limits",
                "regularization",
                "nullspace",
                "hold",
                "phase_stacks",
            },
            "top level",
            source,
            required=("name", "kind"),
        )
        kind = table["kind"]
        if not isinstance(kind, str) or kind not in KINDS:
            raise UnknownNameError("controller kind", str(kind), KINDS)
        ignored = sorted(_HQP_ONLY & table.keys() if kind != "hqp" else set())
        ignored += ["nullspace"] if kind != "nullspace" and "nullspace" in table else []
        ignored += ["hold"] if kind != "hold" and "hold" in table else []
        if ignored:
            owner = "hqp" if ignored[0] in _HQP_ONLY else ignored[0]
            raise ConfigError(
                f"[{ignored[0]}] does not apply to a {kind!r} controller (it would be ignored; "
                f"it is for kind = {owner!r}"
                + (", the cascade keeping the paper's order" if kind == "nullspace" else "")
                + f"): remove it; a {kind!r} controller reads "
                + (
                    "[hold]"
                    if kind == "hold"
                    else "[[tasks]] and [nullspace]"
                    if kind == "nullspace"
                    else "[[tasks]], [solver], [limits], [regularization], [phase_stacks]"
                ),
                source=source,
            )
        if kind == "hold":
            if "tasks" in table:
                raise ConfigError(
                    "a 'hold' controller (joint PD) has no task stack: remove [[tasks]] or "
                    'use kind = "hqp" or "nullspace"',
                    source=source,
                )
            hold = table.get("hold", {})
            check_keys(hold, TABLE_KEYS["hold"], "hold", source)
            feedforward = hold.get("feedforward", "static")
            if feedforward not in ("static", "none"):
                raise ConfigError("[hold] feedforward must be 'static' or 'none'", source=source)
            return cls(
                name=str(table["name"]),
                kind=kind,
                tasks=(),
                source=source,
                flight_hold=(
                    get_number(hold, "kp", 20.0, "hold", source, minimum=0.0),
                    get_number(hold, "kd", 0.05, "hold", source, minimum=0.0),
                ),
                hold_feedforward=feedforward == "static",
            )
        if "tasks" not in table:
            raise ConfigError("missing key(s) ['tasks'] in [top level]", source=source)
        tasks = table["tasks"]
        if not isinstance(tasks, list) or not tasks:
            raise ConfigError("[[tasks]] must list at least one task", source=source)
        names = set()
        for i, task in enumerate(tasks):
            where = f"tasks #{i + 1}"
            if not isinstance(task, dict) or "type" not in task or "name" not in task:
                raise ConfigError(f"[{where}] needs a name and a type", source=source)
            if task["type"] not in TASK_TYPES:
                raise UnknownNameError("task type", str(task["type"]), TASK_TYPES)
            check_keys(task, _TASK_KEYS[task["type"]], where, source)
            _check_task_types(task, where, source)
            if task["name"] in names:
                raise ConfigError(f"duplicate task name {task['name']!r}", source=source)
            names.add(task["name"])
            for gain in ("kp", "kd"):
                if gain in task:
                    get_number(task, gain, 0.0, where, source, minimum=0.0, maximum=MAX_GAINS[gain])
        kwargs: dict[str, Any] = {}
        solver = table.get("solver", {})
        check_keys(solver, TABLE_KEYS["solver"], "solver", source)
        for flag in ("verify", "release_pulling", "plan_resting_stops"):
            if flag in solver:
                if not isinstance(solver[flag], bool):
                    raise ConfigError(
                        f"[solver] {flag} must be true or false, got {solver[flag]!r}",
                        source=source,
                    )
                kwargs[flag] = solver[flag]
        if "backend" in solver:
            if solver["backend"] not in BACKENDS:
                raise UnknownNameError("QP back-end", str(solver["backend"]), BACKENDS)
            kwargs["backend"] = solver["backend"]
        if "eps_abs" in solver:
            kwargs["eps_abs"] = get_number(
                solver, "eps_abs", 1e-9, "solver", source, minimum=MIN_EPS_ABS, maximum=MAX_EPS_ABS
            )
        if "max_iter" in solver:
            max_iter = solver["max_iter"]
            if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
                raise ConfigError(
                    f"[solver] max_iter must be an integer >= 1, got {max_iter!r}", source=source
                )
            kwargs["max_iter"] = max_iter
        if "on_infeasible" in solver:
            if solver["on_infeasible"] not in POLICIES:
                raise UnknownNameError(
                    "[solver] on_infeasible policy", str(solver["on_infeasible"]), POLICIES
                )
            kwargs["on_infeasible"] = solver["on_infeasible"]
        if "weights" in solver:
            kwargs["weights"] = get_numbers(solver, "weights", (), "solver", source, minimum=0.0)
        limits = table.get("limits", {})
        check_keys(limits, TABLE_KEYS["limits"], "limits", source)
        lim_kwargs: dict[str, Any] = {}
        for key, value in limits.items():
            if key in ("torque", "unilateral", "friction", "joint_position", "joint_speed"):
                if not isinstance(value, bool):
                    raise ConfigError(f"[limits] {key} must be true or false", source=source)
                lim_kwargs[key] = value
            else:
                lim_kwargs[key] = get_number(limits, key, 0.0, "limits", source, minimum=0.0)
        try:
            kwargs["limits"] = Limits(**lim_kwargs)
        except ConfigError as exc:
            raise ConfigError(str(exc), source=source) from None
        reg = table.get("regularization", {})
        check_keys(reg, TABLE_KEYS["regularization"], "regularization", source)
        kwargs["regularization"] = Regularization(
            **{k: get_number(reg, k, 0.0, "regularization", source, minimum=0.0) for k in reg}
        )
        stacks = table.get("phase_stacks", {})
        if stacks:  # an HQP's (checked above)
            kwargs["phase_stacks"] = _phase_stacks(stacks, names, source)
        ns = table.get("nullspace", {})
        check_keys(ns, TABLE_KEYS["nullspace"], "nullspace", source)
        if "diagnostics" in ns:
            if not isinstance(ns["diagnostics"], bool):
                raise ConfigError(
                    f"[nullspace] diagnostics must be true or false, got {ns['diagnostics']!r}",
                    source=source,
                )
            kwargs["diagnostics"] = ns["diagnostics"]
        if "damping" in ns:
            kwargs["damping"] = get_number(ns, "damping", 1e-4, "nullspace", source, minimum=1e-14)
        if "recursion" in ns:
            if ns["recursion"] not in RECURSIONS:
                raise UnknownNameError("recursion", str(ns["recursion"]), RECURSIONS)
            kwargs["recursion"] = ns["recursion"]
        if "flight_hold" in ns:
            kp, kd = get_numbers(ns, "flight_hold", (), "nullspace", source, length=2, minimum=0.0)
            kwargs["flight_hold"] = (kp, kd)
        return cls(
            name=str(table["name"]),
            kind=kind,
            tasks=tuple(dict(t) for t in tasks),
            source=source,
            **kwargs,
        )

    @classmethod
    def load(cls, name_or_path: str | Path) -> ControllerDefinition:
        """Load a shipped definition by name (``hqp``, ``nullspace``...) or a TOML path."""
        path = resolve("controllers", name_or_path)
        return cls.from_dict(read_toml(path), source=str(path))


def _phase_stacks(
    table: Any, names: set[str], source: str | None
) -> tuple[tuple[str, tuple[tuple[str, ...], ...]], ...]:
    """The ``[phase_stacks]`` table: {phase: [task name or [names of one level], ...]}."""
    if not isinstance(table, Mapping):
        raise ConfigError(
            f"[phase_stacks] must be a table of phase = [task names], got {table!r}",
            source=source,
        )
    out = []
    for phase, order in table.items():
        where = f"[phase_stacks] {phase}"
        if not isinstance(order, list) or not order:
            raise ConfigError(
                f"{where} must list task names in priority order, got {order!r}", source=source
            )
        levels = []
        for item in order:
            group = [item] if isinstance(item, str) else item
            if (
                not isinstance(group, list)
                or not group
                or not all(isinstance(n, str) for n in group)
            ):
                raise ConfigError(
                    f"{where}: each level is a task name or a list of names, got {item!r}",
                    source=source,
                )
            for name in group:
                if name not in names:
                    raise ConfigError(
                        f"{where}: {name!r} is not the name of a [[tasks]] entry; valid names: "
                        f"{', '.join(sorted(names))}",
                        source=source,
                    )
            levels.append(tuple(group))
        listed = [n for level in levels for n in level]
        if len(set(listed)) != len(listed):
            raise ConfigError(f"{where} names a task twice: {listed}", source=source)
        out.append((str(phase), tuple(levels)))
    return tuple(out)


def build_task(
    spec: Mapping[str, Any], robot: RobotModel, directions: Mapping[str, np.ndarray] | None = None
) -> Task:
    """One task from its table; ``directions`` resolves named directions (``takeoff``)."""
    kind = spec["type"]
    kp = spec.get("kp", 100.0)
    kd = spec.get("kd", 20.0)
    name = spec["name"]
    if kind == "pitch":
        return PitchTask(name, kp, kd)
    if kind == "com":
        direction = spec.get("direction")
        if isinstance(direction, str):
            directions = directions or {}
            if not directions:
                raise ConfigError(
                    f"task {name!r} asks for the named direction {direction!r}, which only a "
                    "take-off behaviour provides; give a vector [x, y, z] "
                    "or axes instead"
                )
            if direction not in directions:
                raise UnknownNameError("direction", direction, directions)
            return ComTask(name, kp=kp, kd=kd, direction=directions[direction])
        if direction is not None:
            return ComTask(name, kp=kp, kd=kd, direction=direction)
        return ComTask(name, spec.get("axes", "xz"), kp, kd)
    if kind == "frame_position":
        frame = resolve_frame(robot, spec.get("frame", ""), name)
        return FramePositionTask(name, frame, spec.get("axes", "xz"), kp, kd)
    if kind == "orientation":
        frame = resolve_frame(robot, spec.get("frame", BASE), name)
        return OrientationTask(name, frame, spec.get("angles", ["roll", "yaw"]), kp, kd)
    if kind == "posture":
        joints = spec.get("joints", "actuated")
        if joints == "actuated":
            joints = robot.actuated_names
        valid = [
            n for n in robot.model.names[1:] if robot.model.nvs[robot.model.getJointId(n)] == 1
        ]
        for joint in joints:
            if joint not in valid:
                raise UnknownNameError("posture joint", str(joint), valid)
        return PostureTask(name, joints, kp, kd)
    return AngularMomentumTask(name, spec.get("axes", "y"), kd=kd)


BASE = "@base"
"""A task's ``frame = "@base"`` is the robot's base frame, whatever its name."""


def resolve_frame(robot: RobotModel, frame: str, task: str) -> str:
    """The frame a task names: ``@base`` is the robot's base frame, else the name itself.

    Raises:
        FrameNotFoundError: the robot has no such frame; the message names the task, the
            symbolic ``@base`` and the robot's frames.
    """
    name = robot.base_frame if frame == BASE else frame
    try:
        robot.frame_id(name)
    except FrameNotFoundError as exc:
        raise FrameNotFoundError(
            name,
            exc.valid,
            context=(
                f"controller task {task!r} names a frame robot {robot.name!r} does not have "
                f'(use "{BASE}" for its base frame {robot.base_frame!r})'
            ),
        ) from None
    return name


def build_controller(
    definition: ControllerDefinition,
    robot: RobotModel,
    reference: Callable,
    *,
    forces: ExternalForceModel | None = None,
    directions: Mapping[str, np.ndarray] | None = None,
    baumgarte: tuple[float, float] = (400.0, 40.0),
    friction: float | None = None,
    limits: Limits | None = None,
    initial_state: tuple[np.ndarray, ContactState] | None = None,
) -> HQPController | NullSpaceController | JointHold:
    """The controller a definition describes, for ``robot`` and ``reference``.

    ``forces`` are the external forces the controller knows (default the robot's own);
    ``initial_state`` (q0, contact0) is needed by the ``hold`` kind's static feed-forward.
    """
    if definition.kind == "hold":
        feedforward = None
        if definition.hold_feedforward:
            if initial_state is None:
                raise ConfigError(
                    "a 'hold' controller with static feed-forward needs the initial state"
                )
            q0, contact0 = initial_state
            data = robot.model.createData()
            springs = (forces or robot.forces).spring_torques(q0)
            feedforward, _, _ = static_torques(robot, data, q0, contact0, springs)
        kp, kd = definition.flight_hold
        return JointHold(robot, kp=kp, kd=kd, feedforward=feedforward)
    tasks = [build_task(spec, robot, directions) for spec in definition.tasks]
    if definition.kind == "hqp":
        return HQPController(
            robot,
            tasks,
            reference,
            backend=definition.backend,
            limits=limits or definition.limits,
            regularization=definition.regularization,
            weights=definition.weights,
            eps_abs=definition.eps_abs,
            max_iter=definition.max_iter,
            on_infeasible=definition.on_infeasible,
            forces=forces,
            baumgarte=baumgarte,
            friction=friction,
            verify=definition.verify,
            release_pulling=definition.release_pulling,
            plan_resting_stops=definition.plan_resting_stops,
            phase_stacks={
                phase: [list(level) for level in levels]
                for phase, levels in definition.phase_stacks
            },
        )
    return NullSpaceController(
        robot,
        tasks,
        reference,
        damping=definition.damping,
        recursion=definition.recursion,
        forces=forces,
        flight_hold=definition.flight_hold,
        baumgarte=baumgarte,
        diagnostics=definition.diagnostics,
    )
