"""Design and robustness studies: one scenario run many times with parameters changed by path.

A sweep definition (TOML in ``sweeps/``) names a base scenario and controller, the
parameters to vary (each addressed by a dotted path) and a design::

    name = "gear_ratio"
    scenario = "jumping_takeoff"
    controller = "hqp"                     # optional: the scenario's

    [design]
    kind = "grid"                          # grid, random (seeded) or lhs (Latin hypercube)
    runs = 100                             # random and lhs
    seed = 0

    [[parameter]]
    path = "robot.actuator.gear_ratio"     # see below
    values = [10.0, 15.0, 19.13, 25.0, 30.0]   # grid; or low/high (+ steps for a grid)

    [plot]
    x = "robot.actuator.gear_ratio"
    y = ["metrics.takeoff_speed_mps", "metrics.max_joint_speed_degps.hip"]

Parameter paths:

* ``robot.<group>.<name>`` -- a robot parameter (the scenario's ``[robot] params``): both the
  controller's model and the simulated robot change (a design change);
* ``truth.<group>.<name>`` -- a parameter of the simulated robot only (``[truth] params``:
  a model error the controller does not know); ``truth.friction``, ``truth.torque_scale``,
  ``truth.sensor_noise_q``, ``truth.sensor_noise_v``, ``truth.noise_seed`` (``[truth]``);
* ``scenario.<table>.<key>`` -- any key of the scenario file (``scenario.takeoff.speed_mps``,
  ``scenario.contact.friction``, ``scenario.sim.duration_s``);
* ``controller.<table>.<key>`` -- any key of the controller definition
  (``controller.limits.friction_scale``); ``controller.tasks.<task>.<key>`` a task's
  (``controller.tasks.pitch.kp``).

A tuple element is ``name[i]`` (``truth.body.com_from_hip[0]``). A parameter may ``scale``
or ``add`` to the base value instead of setting it (``op``), and set further paths to the
same value (``also``: the ground friction the controller is told and the true one).
Parameters of a random design are drawn per run from ``numpy.random.default_rng([seed,
index])`` in the order they are declared: ``low``/``high`` uniform, ``values`` with
``probability`` (the first with that probability, else the second), ``kind = "seed"`` an
integer in [0, 2^31).

Each run is one row: the run's index and inputs, its status (``ok`` or ``failed`` with the
error's text) and every scalar of its summary. :func:`run_sweep` runs the rows through a
``concurrent.futures`` executor -- a local process pool (spawned, one BLAS thread per worker)
or a Dask cluster (``dask="tcp://host:8786"`` or ``dask="local:N"``) -- and appends them to a
Parquet dataset as they finish; running the same sweep into the same folder again skips the
finished rows.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import itertools
import json
import math
import os
import re
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from raven_wbc.config import check_keys, read_toml
from raven_wbc.exceptions import ConfigError, OutputError, RavenError, UnknownNameError
from raven_wbc.experiments.scenario import RobotCache, default_build
from raven_wbc.io import OutputLock, write_json_atomic
from raven_wbc.resources import resolve

DESIGNS = ("grid", "random", "lhs")
MAX_RUNS = 1_000_000
"""The most runs a sweep may have (and a grid parameter steps): a bound that keeps a typo
(steps = 1000000000) from allocating gigabytes before anything runs."""
OPS = ("set", "scale", "add")
NAMESPACES = ("robot", "truth", "scenario", "controller")
TRUTH_SCALARS = ("friction", "torque_scale", "sensor_noise_q", "sensor_noise_v", "noise_seed")
PARAMETER_KEYS = frozenset(
    {"path", "values", "low", "high", "steps", "probability", "kind", "op", "also"}
)
TOP_KEYS = frozenset(
    {"name", "description", "scenario", "controller", "design", "parameter", "plot"}
)
DESIGN_KEYS = frozenset({"kind", "runs", "seed"})
PLOT_KEYS = frozenset({"x", "y", "color"})
MARKER = ".raven-wbc-sweep"
"""File that marks a folder as a sweep's (its rows may be resumed)."""


# ------------------------------------------------------------------------------- definition
@dataclass(frozen=True)
class SweepParameter:
    """One varied parameter.

    Attributes:
        path: where it goes (see the module docstring).
        values: the values (grid), or two values chosen with ``probability`` (random).
        low, high: a uniform range (random, lhs) or the ends of a grid's ``steps`` values.
        steps: grid values between ``low`` and ``high`` (inclusive).
        probability: chance of ``values[0]`` in a random design.
        kind: ``"value"`` (default) or ``"seed"`` (a random integer).
        op: ``set``, ``scale`` (times the base value) or ``add`` (to it).
        also: further paths set to the same value.
    """

    path: str
    values: tuple[Any, ...] = ()
    low: float | None = None
    high: float | None = None
    steps: int | None = None
    probability: float | None = None
    kind: str = "value"
    op: str = "set"
    also: tuple[str, ...] = ()

    @property
    def paths(self) -> tuple[str, ...]:
        """Every path the parameter sets."""
        return (self.path, *self.also)


@dataclass(frozen=True)
class SweepDefinition:
    """A validated sweep definition.

    Attributes:
        name, description: as in the file.
        scenario: the base scenario's parsed table; scenario_source: its file.
        controller: the base controller definition's table (None: the scenario's).
        design, runs, seed: the design.
        parameters: the varied parameters, in order.
        plot: (x path, y metrics, color path or None).
        text: the canonical JSON of the definition (hashed into :attr:`digest`).
        source: the file it came from.
    """

    name: str
    scenario: dict[str, Any]
    scenario_source: str | None
    controller: dict[str, Any] | None
    design: str
    runs: int
    seed: int
    parameters: tuple[SweepParameter, ...]
    plot: tuple[str | None, tuple[str, ...], str | None] = (None, (), None)
    description: str = ""
    source: str | None = None
    text: str = ""
    default_controller: dict[str, Any] | None = None

    @property
    def digest(self) -> str:
        """A short hash of what defines the rows: rows of another sweep are never mixed in.

        The base scenario, the controller (the scenario's own when the sweep names none), the
        design and the parameters; not the description, the plot, nor the number of runs of a
        random design (its runs are keyed by index: more runs extend the same sweep).
        """
        return hashlib.sha256(self.text.encode()).hexdigest()[:16]

    @property
    def controller_table(self) -> dict[str, Any]:
        """The controller definition's table the runs start from."""
        table = self.controller if self.controller is not None else self.default_controller
        assert table is not None
        return table

    @classmethod
    def load(cls, name_or_path: str | Path, *, runs: int | None = None) -> SweepDefinition:
        """Load a shipped sweep by name (``gear_ratio``...) or a TOML path.

        ``runs`` overrides a random or Latin-hypercube design's number of runs.
        """
        path = resolve("sweeps", name_or_path)
        table = read_toml(path)
        if runs is not None:
            table = {**table, "design": {**table.get("design", {}), "runs": runs}}
        return cls.from_dict(table, source=str(path))

    @classmethod
    def from_dict(cls, table: Mapping[str, Any], source: str | None = None) -> SweepDefinition:
        """Validate a parsed sweep table: keys, design, every parameter path and value."""
        check_keys(table, TOP_KEYS, "top level", source, required=("name", "scenario"))
        scenario_path = resolve("sim", str(table["scenario"]))
        scenario = read_toml(scenario_path)
        controller = None
        if "controller" in table:
            from raven_wbc.controllers.definition import ControllerDefinition

            cpath = resolve("controllers", str(table["controller"]))
            controller = read_toml(cpath)
            ControllerDefinition.from_dict(controller, source=str(cpath))
        design = table.get("design", {})
        check_keys(design, DESIGN_KEYS, "design", source)
        kind = design.get("kind", "grid")
        if kind not in DESIGNS:
            raise ConfigError(str(UnknownNameError("design", str(kind), DESIGNS)), source=source)
        if kind == "grid" and "runs" in design:
            raise ConfigError(
                f"[design] runs = {design['runs']!r} given for a grid (or --runs): a grid's "
                "runs are the product of its parameters' values (runs is for a random or lhs "
                "design)",
                source=source,
            )
        runs = design.get("runs", 1)
        seed = design.get("seed", 0)
        for key, value in (("runs", runs), ("seed", seed)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ConfigError(
                    f"[design] {key} must be an integer >= 0, got {value!r}", source=source
                )
        if runs > MAX_RUNS:
            raise ConfigError(f"[design] runs must be <= {MAX_RUNS}, got {runs}", source=source)
        raw = table.get("parameter", [])
        if not isinstance(raw, list) or not raw:
            raise ConfigError("a sweep varies at least one [[parameter]]", source=source)
        parameters = tuple(_parameter(p, i, kind, source) for i, p in enumerate(raw))
        if kind == "grid":
            size = math.prod(len(p.values) or (p.steps or 1) for p in parameters)
            if size > MAX_RUNS:
                raise ConfigError(
                    f"the grid has {size} runs (the product of its parameters' values), more "
                    f"than {MAX_RUNS}: give fewer values or steps",
                    source=source,
                )
        plot = table.get("plot", {})
        check_keys(plot, PLOT_KEYS, "plot", source)
        ys = plot.get("y", [])
        ys = [ys] if isinstance(ys, str) else ys
        if not isinstance(ys, list) or not all(isinstance(y, str) for y in ys):
            raise ConfigError(f"[plot] y must be metric names, got {ys!r}", source=source)
        swept = {p.path for p in parameters}
        for key in ("x", "color"):
            if key in plot and (not isinstance(plot[key], str) or plot[key] not in swept):
                raise ConfigError(
                    f"[plot] {key} must be a swept parameter's path ({', '.join(sorted(swept))}), "
                    f"got {plot[key]!r}",
                    source=source,
                )
        from raven_wbc.experiments.scenario import Scenario

        base = Scenario.from_dict(scenario, source=str(scenario_path))
        default_controller = controller or _controller_table(base.controller)
        defining = {
            "scenario": scenario,
            "controller": default_controller,
            "design": {
                "kind": kind,
                "seed": seed,
                **({} if kind == "random" else {"runs": runs}),
            },
            "parameter": raw,
        }
        definition = cls(
            name=str(table["name"]),
            description=str(table.get("description", "")),
            scenario=scenario,
            scenario_source=str(scenario_path),
            controller=controller,
            design=kind,
            runs=int(runs),
            seed=int(seed),
            parameters=parameters,
            plot=(plot.get("x"), tuple(str(y) for y in ys), plot.get("color")),
            source=source,
            text=json.dumps(defining, sort_keys=True, default=str),
            default_controller=default_controller,
        )
        valid = valid_paths(definition)
        for p in parameters:
            for path in p.paths:
                if path_key(path) not in valid:
                    raise ConfigError(
                        str(UnknownNameError("parameter path", path, sorted(valid))),
                        source=source,
                    )
        definition.check_values()
        return definition

    def check_values(self) -> None:
        """Every value a parameter takes loads, before any run: each in the first run.

        A grid's values, a list's, and a range's two ends, each put into the first run's
        case in turn (its scenario and controller parsed and checked as a run would), so
        that a bad value is found before the sweep starts, not as a failed row; a ``seed``
        parameter's draws are integers and are not tried.

        Raises:
            ConfigError: naming the parameter, the value and what is wrong with it.
        """
        from raven_wbc.controllers.definition import ControllerDefinition
        from raven_wbc.experiments.scenario import Scenario

        first = next(self.cases(), None)
        if first is None:
            return
        robots = RobotCache()
        tried = [(None, None)] + [
            (p, value)
            for p in self.parameters
            if p.kind != "seed"
            for value in (
                _grid(p)
                if self.design == "grid"
                else [*p.values, *(() if p.low is None else (p.low, p.high))]
            )
        ]
        for p, value in tried:
            case = first if p is None else {**first, p.path: value}
            try:
                scenario, controller = apply_case(self, case, robots)
                Scenario.from_dict(scenario, source=self.scenario_source, robot_builder=robots)
                ControllerDefinition.from_dict(controller or {}, source=self.source)
            except RavenError as exc:
                what = (
                    "the first run's inputs are invalid"
                    if p is None
                    else f"parameter {p.path} = {value!r} makes a run's inputs invalid"
                )
                raise ConfigError(f"{what}: {exc}", source=self.source) from None

    def cases(self) -> Iterator[dict[str, Any]]:
        """The design's runs, each {path: value} (values before ``op``), in order."""
        params = self.parameters
        if self.design == "grid":
            grids = [_grid(p) for p in params]
            for combo in itertools.product(*grids):
                yield {p.path: v for p, v in zip(params, combo, strict=True)}
            return
        if self.design == "random":
            for index in range(self.runs):
                rng = np.random.default_rng([self.seed, index])
                yield {p.path: _draw(p, rng) for p in params}
            return
        rng = np.random.default_rng(self.seed)  # Latin hypercube: one stratum per run
        columns = []
        for p in params:
            if p.low is None or p.high is None:
                columns.append([_draw(p, rng) for _ in range(self.runs)])
                continue
            strata = (rng.permutation(self.runs) + rng.random(self.runs)) / max(self.runs, 1)
            columns.append([float(p.low + u * (p.high - p.low)) for u in strata])
        for index in range(self.runs):
            yield {p.path: columns[k][index] for k, p in enumerate(params)}


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _parameter(raw: Any, index: int, design: str, source: str | None) -> SweepParameter:
    where = f"parameter {index}"
    check_keys(raw, PARAMETER_KEYS, where, source, required=("path",))
    path = raw["path"]
    if not isinstance(path, str) or path.split(".")[0] not in NAMESPACES:
        raise ConfigError(
            f"[{where}] path must start with one of {', '.join(NAMESPACES)}, got {path!r}",
            source=source,
        )
    values = raw.get("values", [])
    if not isinstance(values, list):
        raise ConfigError(f"[{where}] values must be a list, got {values!r}", source=source)
    low, high, steps = raw.get("low"), raw.get("high"), raw.get("steps")
    for key, value in (("low", low), ("high", high)):
        if value is not None and not _number(value):
            raise ConfigError(f"[{where}] {key} must be a number, got {value!r}", source=source)
    if (low is None) != (high is None) or (low is not None and high < low):
        raise ConfigError(f"[{where}] give low <= high together", source=source)
    kind = raw.get("kind", "value")
    if kind not in ("value", "seed"):
        raise ConfigError(f"[{where}] kind must be 'value' or 'seed', got {kind!r}", source=source)
    op = raw.get("op", "set")
    if op not in OPS:
        raise ConfigError(str(UnknownNameError("op", str(op), OPS)), source=source)
    probability = raw.get("probability")
    if probability is not None and not (_number(probability) and 0 <= probability <= 1):
        raise ConfigError(f"[{where}] probability must be in [0, 1]", source=source)
    if probability is not None and len(values) != 2:
        raise ConfigError(f"[{where}] probability chooses between two values", source=source)
    if design == "grid" and kind != "seed" and not values and (low is None or steps is None):
        raise ConfigError(f"[{where}] a grid needs values, or low, high and steps", source=source)
    if design != "grid" and kind != "seed" and not values and low is None:
        raise ConfigError(
            f"[{where}] a {design} design needs low and high, or values", source=source
        )
    if kind == "seed" and not path_key(path).endswith("seed"):
        raise ConfigError(
            f"[{where}] a seed parameter draws random integers for a seed's path (e.g. "
            f"truth.noise_seed), got {path!r}",
            source=source,
        )
    if kind == "seed" and (design == "grid" or low is not None or values):
        raise ConfigError(
            f"[{where}] a seed parameter is drawn by a random or lhs design (no values, low, high)",
            source=source,
        )
    if steps is not None and (
        isinstance(steps, bool) or not isinstance(steps, int) or not 1 <= steps <= MAX_RUNS
    ):
        raise ConfigError(
            f"[{where}] steps must be an integer in [1, {MAX_RUNS}], got {steps!r}", source=source
        )
    also = raw.get("also", [])
    if isinstance(also, str):
        also = [also]
    if not isinstance(also, list) or not all(isinstance(a, str) for a in also):
        raise ConfigError(f"[{where}] also must list paths, got {also!r}", source=source)
    return SweepParameter(
        path=path,
        values=tuple(values),
        low=None if low is None else float(low),
        high=None if high is None else float(high),
        steps=steps,
        probability=None if probability is None else float(probability),
        kind=kind,
        op=op,
        also=tuple(also),
    )


def _grid(p: SweepParameter) -> list[Any]:
    if p.values:
        return list(p.values)
    assert p.low is not None and p.high is not None and p.steps is not None
    return [float(x) for x in np.linspace(p.low, p.high, p.steps)]


def _draw(p: SweepParameter, rng: np.random.Generator) -> Any:
    if p.kind == "seed":
        return int(rng.integers(2**31))
    if p.probability is not None:
        return p.values[0] if rng.random() < p.probability else p.values[1]
    if p.low is not None and p.high is not None:
        return float(rng.uniform(p.low, p.high))
    return p.values[int(rng.integers(len(p.values)))]


# ------------------------------------------------------------------------------- paths
def path_key(path: str) -> str:
    """A path without its element index (``truth.body.com_from_hip[0]`` -> ``...hip``)."""
    return path.split("[")[0]


def _leaves(table: Any, prefix: str) -> Iterator[str]:
    if isinstance(table, Mapping):
        for key, value in table.items():
            yield from _leaves(value, f"{prefix}.{key}")
        return
    yield prefix


def valid_paths(definition: SweepDefinition) -> set[str]:
    """Every path a parameter of this sweep may take (element indices aside)."""
    from raven_wbc.experiments.scenario import Scenario

    robots = RobotCache()  # the load's checks and the parameter list share one robot
    scenario = Scenario.from_dict(
        definition.scenario, source=definition.scenario_source, robot_builder=robots
    )
    robot = robots(scenario.setup, scenario.friction)
    names = [row.name for row in robot.parameters()]
    paths = {f"robot.{n}" for n in names} | {f"truth.{n}" for n in names}
    paths |= {f"truth.{k}" for k in TRUTH_SCALARS}
    paths |= set(_leaves(definition.scenario, "scenario"))
    from raven_wbc.robots.registry import robot_plugin
    from raven_wbc.sim.scenario import SIM_KEYS

    plugin = robot_plugin(scenario.robot)
    for table, keys in (
        ("contact", {"friction", *plugin.contact_keys}),
        ("sim", {*SIM_KEYS, *plugin.sim_keys}),
    ):
        paths |= {f"scenario.{table}.{k}" for k in keys}
    from raven_wbc.controllers.definition import TABLE_KEYS, TASK_KEYS

    controller = definition.controller or _controller_table(scenario.controller)
    for key, value in controller.items():
        if key == "tasks" and isinstance(value, list):
            for task in value:
                task_keys = TASK_KEYS.get(str(task.get("type")), frozenset()) | set(task)
                paths |= {f"controller.tasks.{task.get('name')}.{k}" for k in task_keys}
            continue
        paths |= set(_leaves(value, f"controller.{key}"))
    for table, table_keys in TABLE_KEYS.items():
        paths |= {f"controller.{table}.{k}" for k in table_keys}
    return paths


def _controller_table(name: str) -> dict[str, Any]:
    return read_toml(resolve("controllers", name))


def _set(table: dict[str, Any], keys: Sequence[str], value: Any) -> None:
    for key in keys[:-1]:
        child = table.get(key)
        if not isinstance(child, dict):
            child = {"name": child} if key == "robot" and isinstance(child, str) else {}
            table[key] = child
        table = child
    table[keys[-1]] = value


def _get(table: Mapping[str, Any], keys: Sequence[str]) -> Any:
    for key in keys:
        if not isinstance(table, Mapping) or key not in table:
            return None
        table = table[key]
    return table


def _combine(op: str, base: Any, value: Any, path: str) -> Any:
    if op == "set":
        return value
    if not (_number(base) and _number(value)):
        raise ConfigError(
            f"{path}: op {op!r} needs a number and a numeric base value, got {base!r}"
        )
    return base * value if op == "scale" else base + value


def apply_case(
    definition: SweepDefinition,
    case: Mapping[str, Any],
    robots: RobotCache | None = None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The (scenario table, controller table) of one run of the sweep.

    A ``scale`` or ``add`` of a robot parameter starts from the value this run's robot has so
    far: for ``truth.*`` the true robot's (the base ``[truth] params``, then this case's
    ``robot.*``, then the model's), for ``robot.*`` the model's. ``robots`` builds the base
    robot once for every case.

    Raises:
        ConfigError: an ``op`` on a value that is not a number, or on a ``[truth]`` scalar.
    """
    from raven_wbc.experiments.scenario import Scenario

    scenario = copy.deepcopy(definition.scenario)
    controller = copy.deepcopy(definition.controller_table)
    base_robot = None
    for p in definition.parameters:
        value = case[p.path]
        for path in p.paths:
            space, *rest = path.split(".")
            if space == "truth" and rest[0] in TRUTH_SCALARS:
                if p.op != "set":
                    raise ConfigError(f"{path}: op {p.op!r} is for robot parameters; use set")
                _set(scenario, ("truth", rest[0]), value)
                continue
            if space in ("robot", "truth"):
                name = ".".join(rest)
                base = None
                if p.op != "set":
                    chain = [_get(scenario, ("robot", "params")) or {}]
                    if space == "truth":
                        chain.insert(0, _get(scenario, ("truth", "params")) or {})
                    known = [table[name] for table in chain if name in table]
                    if known:
                        base = known[0]
                    else:
                        if base_robot is None:
                            parsed = Scenario.from_dict(
                                definition.scenario,
                                source=definition.scenario_source,
                                robot_builder=robots,
                            )
                            base_robot = (robots or default_build)(parsed.setup, None)
                        base = _robot_value(base_robot, name)
                table = "robot" if space == "robot" else "truth"
                params = _get(scenario, (table, "params")) or {}
                params = {**params, name: _combine(p.op, base, value, path)}
                _set(scenario, (table, "params"), params)
                continue
            if space == "scenario":
                _set(scenario, rest, _combine(p.op, _get(scenario, rest), value, path))
                continue
            if rest[0] == "tasks" and len(rest) == 3:
                task = next(t for t in controller["tasks"] if t.get("name") == rest[1])
                task[rest[2]] = _combine(p.op, task.get(rest[2]), value, path)
                continue
            _set(controller, rest, _combine(p.op, _get(controller, rest), value, path))
    return scenario, controller


def _robot_value(robot: Any, name: str) -> Any:
    """The robot's parameter ``name`` (``group.field`` or ``group.field[i]``).

    Raises:
        ConfigError: an unknown name, or an element index that is not an integer in range
            of a tuple parameter.
    """
    base, bracket, index = name.partition("[")
    rows = {row.name: row.value for row in robot.parameters()}
    if base not in rows:
        raise ConfigError(str(UnknownNameError("robot parameter", base, sorted(rows))))
    value = rows[base]
    if not bracket:
        return value
    count = len(value) if isinstance(value, tuple) else 0
    if not (index.endswith("]") and index[:-1].isdigit() and int(index[:-1]) < count):
        valid = f"[0] to [{count - 1}]" if count else "none: it is a single value"
        raise ConfigError(f"robot parameter {name!r}: no such element (its elements: {valid})")
    return value[int(index[:-1])]


# ------------------------------------------------------------------------------- one run
@dataclass(frozen=True)
class Job:
    """One run of a sweep: what a worker needs (picklable)."""

    index: int
    run_id: str
    case: dict[str, Any]
    scenario: dict[str, Any]
    scenario_source: str | None
    controller: dict[str, Any] | None
    cells: dict[str, Any] = field(default_factory=dict)
    """The case's values as Parquet cells (``param:<path>`` columns)."""


def flatten(value: Any, prefix: str = "") -> dict[str, Any]:
    """The scalars of a (nested) summary dict as ``a.b.c`` columns; lists and None skipped."""
    out: dict[str, Any] = {}
    if isinstance(value, Mapping):
        for key, item in value.items():
            if key == "events":
                continue
            out.update(flatten(item, f"{prefix}.{key}" if prefix else str(key)))
    elif isinstance(value, bool | int | float | str) and prefix:
        out[prefix] = value
    return out


def run_jobs(jobs: Sequence[Job]) -> list[dict[str, Any]]:
    """Run a chunk of jobs in one worker, reusing robots between them; their rows."""
    cache = RobotCache()
    return [run_job(job, cache) for job in jobs]


def run_job(job: Job, robot_builder: Callable[..., Any] | None = None) -> dict[str, Any]:
    """Run one job; its row. A run that raises is a ``failed`` row with the error's text."""
    from raven_wbc.controllers.definition import ControllerDefinition
    from raven_wbc.experiments.run import run
    from raven_wbc.experiments.scenario import Scenario

    row: dict[str, Any] = {"index": job.index, "run_id": job.run_id}
    row.update(job.cells)
    tic = time.perf_counter()
    try:
        scenario = Scenario.from_dict(
            job.scenario, source=job.scenario_source, robot_builder=robot_builder
        )
        definition = (
            None if job.controller is None else ControllerDefinition.from_dict(job.controller)
        )
        summary = run(scenario, definition, robot_builder=robot_builder).summary.to_dict()
        row.update(status="ok", error="")
        row.update(flatten(summary))
        events: dict[str, int] = {}
        for event in summary["events"]:
            events[event["kind"]] = events.get(event["kind"], 0) + 1
        row.update({f"events.{k}": v for k, v in events.items()})
    except (RavenError, ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}")
    except Exception as exc:  # noqa: BLE001 - a failed row, never a stopped sweep
        last = traceback.format_exc().strip().splitlines()[-1]
        row.update(status="failed", error=f"unforeseen {type(exc).__name__}: {exc} ({last})")
    row["wall_s"] = time.perf_counter() - tic
    return row


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _cells(cases: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Every case's values as Parquet cells, one type per column.

    A parameter whose values are all numbers is a float column, any other a JSON-text column.
    """
    paths = list(cases[0]) if cases else []
    numeric = {p: all(_is_number(c[p]) for c in cases) for p in paths}
    return [
        {f"param:{p}": float(c[p]) if numeric[p] else json.dumps(c[p]) for p in paths}
        for c in cases
    ]


def jobs(definition: SweepDefinition) -> list[Job]:
    """Every run of the sweep as a :class:`Job` (its id: the definition's digest and the case)."""
    out = []
    robots = RobotCache()
    cases = list(definition.cases())
    for index, (case, cells) in enumerate(zip(cases, _cells(cases), strict=True)):
        scenario, controller = apply_case(definition, case, robots)
        key = json.dumps([definition.digest, index, case], sort_keys=True, default=str)
        out.append(
            Job(
                index=index,
                run_id=hashlib.sha256(key.encode()).hexdigest()[:20],
                case=dict(case),
                scenario=scenario,
                scenario_source=definition.scenario_source,
                controller=controller,
                cells=cells,
            )
        )
    return out


# ------------------------------------------------------------------------------- results
class ResultStore:
    """The sweep's rows in a Parquet dataset under ``folder/rows`` (one file per batch).

    Each batch is written to a temporary file and renamed into place, so a killed sweep
    leaves only complete files; :meth:`finished` lists the runs already recorded.
    """

    def __init__(self, folder: Path, definition: SweepDefinition) -> None:
        self.folder = folder
        self.rows_folder = folder / "rows"
        self.definition = definition

    def check(self) -> None:
        """Refuse a folder this sweep cannot write into, without touching it.

        Raises:
            OutputError: the folder is a file, holds something else, or another sweep's rows.
        """
        folder = self.folder
        if folder.exists() and not folder.is_dir():
            raise OutputError(str(folder), "is a file, not a folder")
        if folder.exists() and any(folder.iterdir()) and not (folder / MARKER).exists():
            raise OutputError(
                str(folder), "holds other files, not a sweep's rows: choose another folder"
            )
        meta = folder / "sweep.json"
        if meta.exists():
            old = json.loads(meta.read_text())
            if old.get("digest") != self.definition.digest:
                raise OutputError(
                    str(folder),
                    f"holds the rows of another sweep definition (digest {old.get('digest')}, "
                    f"this one {self.definition.digest}); choose another folder or remove it",
                )

    def prepare(self) -> None:
        """Create the folder (or accept the same sweep's), write the definition beside it.

        Raises:
            OutputError: the folder holds something else, or another sweep's rows, or cannot
                be created.
        """
        self.check()
        folder = self.folder
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(str(folder), f"cannot be created ({exc.strerror})") from None
        meta = folder / "sweep.json"
        self.rows_folder.mkdir(exist_ok=True)
        (folder / MARKER).write_text(self.definition.digest + "\n")
        write_json_atomic(
            meta,
            {
                "name": self.definition.name,
                "digest": self.definition.digest,
                "definition": json.loads(self.definition.text),
            },
        )

    def finished(self) -> set[str]:
        """The run ids already recorded as ``ok`` (a failed run is tried again)."""
        return {row["run_id"] for row in self.read() if row["status"] == "ok"}

    def append(self, rows: Sequence[dict[str, Any]]) -> None:
        """Write a batch of rows as one Parquet file, atomically."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        if not rows:
            return
        table = pa.Table.from_pylist([dict(r) for r in rows])
        name = f"part-{time.time_ns()}-{os.getpid()}.parquet"
        tmp = self.rows_folder / f".{name}.tmp"
        pq.write_table(table, tmp)
        os.replace(tmp, self.rows_folder / name)

    def read(self) -> list[dict[str, Any]]:
        """Every recorded row (sorted by run index)."""
        import pyarrow.parquet as pq

        if not self.rows_folder.is_dir():
            return []
        best: dict[str, dict[str, Any]] = {}
        for part in sorted(self.rows_folder.glob("part-*.parquet")):  # in the order written
            for row in pq.read_table(part).to_pylist():  # parts may differ in their columns
                row = {k: v for k, v in row.items() if v is not None}
                old = best.get(row["run_id"])
                if old is None or old["status"] != "ok":  # a later retry replaces a failure
                    best[row["run_id"]] = row
        return sorted(best.values(), key=lambda r: r["index"])


# ------------------------------------------------------------------------------- executors
@contextlib.contextmanager
def one_thread_per_worker() -> Iterator[None]:
    """Worker processes started inside get one BLAS/OpenMP thread each."""
    keys = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    before = {k: os.environ.get(k) for k in keys}
    os.environ.update({k: "1" for k in keys})
    try:
        yield
    finally:
        for k, v in before.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


SCHEDULER_ADDRESS = re.compile(
    r"^([a-z][a-z0-9+.-]*://)?(\[[0-9a-f:.]+\]|[^\s:/\[\]]+)(:\d+)?$", re.IGNORECASE
)
"""A Dask scheduler address: ``tcp://host:8786``, ``host:8786``, ``tcp://[::1]:8786`` (a
URL's scheme optional)."""


def check_executor(workers: int = 1, dask: str | None = None) -> int | None:
    """Check :func:`executor`'s arguments without starting anything.

    Returns:
        The worker count of ``dask="local"`` / ``"local:N"``, else None.

    Raises:
        ConfigError: a worker count that is not an integer >= 1, a ``local:N`` without a
            positive integer N, or an address that is not a scheduler's (it is not reached:
            only its form is checked).
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"workers must be an integer >= 1, got {workers!r}")
    if dask is None:
        return None
    if not isinstance(dask, str) or not dask:
        raise ConfigError(f"dask must be a scheduler address or local:N, got {dask!r}")
    if dask == "local" or dask.startswith("local:"):
        n = workers if dask == "local" else dask.partition(":")[2]
        try:
            count = int(n)
        except ValueError:
            raise ConfigError(f"--dask local:N needs an integer N, got {dask!r}") from None
        if count < 1:
            raise ConfigError(f"--dask local:N needs N >= 1 workers, got {dask!r}")
        return count
    if not SCHEDULER_ADDRESS.match(dask):
        raise ConfigError(
            f"--dask must be a scheduler address (tcp://host:8786, host:8786) or local:N, "
            f"got {dask!r}"
        )
    return None


SCHEDULER_TIMEOUT_S = 10.0
"""How long a sweep tries to reach a Dask scheduler before it gives up (s)."""


@contextlib.contextmanager
def executor(workers: int = 1, dask: str | None = None) -> Iterator[Executor]:
    """A ``concurrent.futures`` executor: a spawned local pool, or a Dask cluster's.

    Args:
        workers: local worker processes (>= 1), or the workers of ``dask="local"``.
        dask: None (local pool), ``"local"`` / ``"local:N"`` (start a ``LocalCluster`` of N
            single-threaded worker processes) or a scheduler address (``tcp://host:8786``).

    Raises:
        ConfigError: a bad worker count or address.
    """
    count = check_executor(workers, dask)
    if dask is None:
        with one_thread_per_worker():
            pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"))
        with pool:
            yield pool
        return
    from distributed import Client, LocalCluster

    if count is not None:
        with one_thread_per_worker():
            cluster = LocalCluster(
                n_workers=count, threads_per_worker=1, processes=True, dashboard_address=None
            )
        with cluster, Client(cluster) as client:
            yield client.get_executor()
        return
    try:
        client = Client(dask, timeout=SCHEDULER_TIMEOUT_S)
    except (OSError, ValueError, TypeError) as exc:
        raise ConfigError(
            f"cannot reach the Dask scheduler at {dask!r} (an address like tcp://host:8786, "
            f"or local:N): {exc}"
        ) from exc
    with client:
        yield client.get_executor()


# ------------------------------------------------------------------------------- the sweep
@dataclass
class SweepResult:
    """A finished (or resumed) sweep: its rows and where they are."""

    definition: SweepDefinition
    folder: Path
    rows: list[dict[str, Any]]
    ran: int
    skipped: int
    wall_s: float
    failed: list[dict[str, Any]] = field(default_factory=list)


def run_sweep(
    definition: SweepDefinition,
    out: str | Path,
    *,
    workers: int = 1,
    dask: str | None = None,
    progress: bool = False,
    chunk: int | None = None,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> SweepResult:
    """Run a sweep's unfinished rows into ``out`` (resuming a previous run of it there).

    Args:
        definition: the sweep.
        out: its folder (rows under ``rows/``, the definition in ``sweep.json``).
        workers: local worker processes (or the size of ``dask="local"``).
        dask: a Dask scheduler address or ``local:N`` (see :func:`executor`).
        progress: a progress bar with rate and ETA on stderr.
        chunk: runs per task sent to a worker (it reuses their robots; its rows are written
            as one Parquet file when it finishes); default about a quarter of each worker's
            share, at most 8.
        on_row: called with every finished row (in the order they finish).

    Raises:
        OutputError: ``out`` holds something else, or another sweep's rows.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"workers must be an integer >= 1, got {workers!r}")
    if chunk is not None and (isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1):
        raise ConfigError(f"chunk must be an integer >= 1, got {chunk!r}")
    check_executor(workers, dask)  # before the folder is touched
    folder = Path(out)
    store = ResultStore(folder, definition)
    tic = time.perf_counter()
    existing = next(p for p in (folder, *folder.absolute().parents) if p.exists())
    if not existing.is_dir():
        where = "is a file" if existing == folder else f"is under the file {existing}"
        raise OutputError(str(folder), f"{where}, not a folder")
    with OutputLock(folder, check=False):  # one process writes a sweep's rows at a time
        store.check()
        every = jobs(definition)
        done = store.finished()
        todo = [j for j in every if j.run_id not in done]
        if not todo:
            store.prepare()
        else:
            # The workers first: an unreachable scheduler leaves the folder untouched.
            with executor(workers, dask) as pool:
                store.prepare()
                slots = _worker_count(pool, workers)
                size = chunk or max(1, min(8, math.ceil(len(todo) / (4 * slots))))
                chunks = [todo[i : i + size] for i in range(0, len(todo), size)]
                futures: list[Future] = [pool.submit(run_jobs, c) for c in chunks]
                try:
                    count = 0
                    for future in as_completed(futures):
                        rows = future.result()
                        store.append(rows)  # as each chunk finishes: a crash loses one chunk
                        count += len(rows)
                        for row in rows:
                            if on_row is not None:
                                on_row(row)
                        if progress:
                            _progress(count, len(todo), time.perf_counter() - tic)
                except BaseException:  # Ctrl-C: stop at once, keep what is written
                    for future in futures:
                        future.cancel()
                    if isinstance(pool, ProcessPoolExecutor):
                        pool.shutdown(wait=False, cancel_futures=True)
                    raise
            if progress:
                sys.stderr.write("\n")
        rows = store.read()
    return SweepResult(
        definition,
        folder,
        rows,
        ran=len(todo),
        skipped=len(every) - len(todo),
        wall_s=time.perf_counter() - tic,
        failed=[r for r in rows if r["status"] != "ok"],
    )


def _worker_count(pool: Executor, default: int) -> int:
    """How many workers ``pool`` has (a Dask cluster's, else ``default``)."""
    client = getattr(pool, "_client", None)
    if client is None:
        return default
    try:
        return max(1, len(client.scheduler_info()["workers"]))
    except Exception:  # noqa: BLE001 - a scheduler that does not say: the given count
        return default


def _progress(done: int, total: int, elapsed: float) -> None:
    rate = done / elapsed if elapsed > 0 else 0.0
    eta = (total - done) / rate if rate > 0 else math.inf
    width = 30
    filled = int(width * done / total)
    sys.stderr.write(
        f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} runs, "
        f"{rate:.2f} runs/s, ETA {eta:5.0f} s"
    )
    sys.stderr.flush()


def outcome_table(result: SweepResult, metrics: Sequence[str] = ()) -> str:
    """A text table: runs ok and failed, and min / median / max of chosen metrics."""
    rows = result.rows
    ok = [r for r in rows if r["status"] == "ok"]
    lines = [
        f"{result.definition.name}: {len(rows)} runs ({len(ok)} ok, {len(rows) - len(ok)} "
        f"failed); ran {result.ran} now, {result.skipped} already done, {result.wall_s:.1f} s"
    ]
    for metric in metrics:
        values = [float(r[metric]) for r in ok if isinstance(r.get(metric), int | float)]
        if values:
            lines.append(
                f"  {metric:44s} min {min(values):10.4g}  median {float(np.median(values)):10.4g}"
                f"  max {max(values):10.4g}"
            )
    for r in result.failed[:5]:
        lines.append(f"  failed run {r['index']}: {r['error'][:100]}")
    return "\n".join(lines)


def plot_sweep(result: SweepResult, path: str | Path) -> Path | None:
    """The sweep's plot (``[plot]``): each y metric against x, coloured by ``color``."""
    x, ys, color = result.definition.plot
    if x is None or not ys:
        return None
    import matplotlib.pyplot as plt

    from raven_wbc.plots import save_figure

    ok = [r for r in result.rows if r["status"] == "ok"]
    fig, axes = plt.subplots(1, len(ys), figsize=(5 * len(ys), 4), squeeze=False)
    xs = np.array([r.get(f"param:{x}", np.nan) for r in ok], dtype=float)
    for ax, y in zip(axes[0], ys, strict=True):
        values = np.array([r.get(y, np.nan) for r in ok], dtype=float)
        if color is not None:
            c = np.array([r.get(f"param:{color}", np.nan) for r in ok], dtype=float)
            points = ax.scatter(xs, values, c=c, cmap="viridis", s=18)
            fig.colorbar(points, ax=ax, label=color)
        else:
            order = np.argsort(xs)
            ax.plot(xs[order], values[order], "o-", ms=4)
        ax.set(xlabel=x, ylabel=y)
        ax.ticklabel_format(axis="y", useOffset=False)
        finite = values[np.isfinite(values)]
        if finite.size and np.ptp(finite) <= 1e-6 * max(abs(finite).max(), 1e-12):
            middle = float(finite.mean())  # a constant: show it as one, not its round-off
            ax.set_ylim(middle - 0.05 * abs(middle) - 1e-9, middle + 0.05 * abs(middle) + 1e-9)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{result.definition.name}: {len(ok)} runs")
    fig.tight_layout()
    return save_figure(fig, path)
