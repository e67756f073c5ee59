"""Shared helpers of the benchmark scripts: machine info, statistics, tables, JSON results,
the controllers compared, a recording wrapper and a simulation runner.

Timing on a small, noisy machine: every script compares controllers *within one run* (as
ratios) and reports min / median / p95 over many samples, never a single number.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import gc
import math
import os
import platform
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from raven_wbc.controllers.base import ControlCommand, RobotState
from raven_wbc.controllers.definition import ControllerDefinition
from raven_wbc.core.actuators import ActuatorModel
from raven_wbc.core.contact import ContactState, contact_constraints, foot_force_summary
from raven_wbc.core.dynamics import compute_terms, constrained_dynamics
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import RavenError
from raven_wbc.experiments.run import build as make_controller
from raven_wbc.io import write_json_atomic
from raven_wbc.robots.raven.forces import force_parts
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.robots.raven.params import RavenParams
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.robots.raven.summary import TakeoffSummary, summarize
from raven_wbc.sim import Simulator
from raven_wbc.sim.log import SimLog

BENCH_DIR = Path(__file__).resolve().parent
RESULTS_DIR = BENCH_DIR / "results"

# ---------------------------------------------------------------------------- machine


def machine_info() -> dict[str, Any]:
    """Platform, CPU count and the versions that matter for the timings."""
    from importlib import metadata

    def version(module: str, dist: str) -> str | None:
        try:
            value = getattr(__import__(module), "__version__", None)
        except ImportError:
            value = None
        if value is None:
            with contextlib.suppress(metadata.PackageNotFoundError):
                value = metadata.version(dist)
        return None if value is None else str(value)

    cpu_model = None
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu_model = line.split(":", 1)[1].strip()
                break
    return {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu_model": cpu_model,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": version("numpy", "numpy"),
        "pinocchio": version("pinocchio", "pin"),
        "proxsuite": version("proxsuite", "proxsuite"),
        "qpsolvers": version("qpsolvers", "qpsolvers"),
        "daqp": version("daqp", "daqp"),
        "eigenpy": version("eigenpy", "eigenpy"),
    }


def now_iso() -> str:
    """The date and time, ISO 8601, UTC."""
    return _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()


# ---------------------------------------------------------------------------- statistics


def stats(samples: Sequence[float] | np.ndarray) -> dict[str, float | int | None]:
    """min / median / p95 / max / mean and the sample count (None when there is no sample)."""
    arr = np.asarray(samples, dtype=float)
    arr = arr[np.isfinite(arr)]
    if arr.size == 0:
        return {"n": 0, "min": None, "median": None, "p95": None, "max": None, "mean": None}
    return {
        "n": int(arr.size),
        "min": float(arr.min()),
        "median": float(np.median(arr)),
        "p95": float(np.percentile(arr, 95)),
        "max": float(arr.max()),
        "mean": float(arr.mean()),
    }


def ratio_stats(a: dict[str, Any], b: dict[str, Any]) -> dict[str, float | None]:
    """Ratio a / b of min, median and p95 (None when either is missing)."""
    out: dict[str, float | None] = {}
    for key in ("min", "median", "p95"):
        x, y = a.get(key), b.get(key)
        out[key] = float(x / y) if x is not None and y not in (None, 0.0) else None
    return out


def rms(errors: Sequence[np.ndarray]) -> float | None:
    """sqrt(mean ||e||^2) over samples of a (possibly vector) error; None without samples."""
    if not errors:
        return None
    return float(math.sqrt(np.mean([float(np.dot(e, e)) for e in errors])))


# ---------------------------------------------------------------------------- output


def jsonable(obj: Any) -> Any:
    """Numpy scalars and arrays to Python, NaN and inf to None, tuples to lists."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        value = float(obj)
        return value if math.isfinite(value) else None
    return obj


def write_result(name: str, payload: dict[str, Any]) -> Path:
    """Write ``results/<name>.json`` atomically, with machine info and the date first."""
    doc = {"benchmark": name, "date": now_iso(), "machine": machine_info()}
    doc.update(payload)
    return write_json_atomic(RESULTS_DIR / f"{name}.json", jsonable(doc))


def fmt(value: Any, digits: int = 3) -> str:
    """A table cell: floats to ``digits`` significant digits, None as '-'."""
    if value is None:
        return "-"
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        value = float(value)
        if not math.isfinite(value):
            return "inf" if value > 0 else ("-inf" if value < 0 else "nan")
        if value == 0.0:
            return "0"
        if 10**digits <= abs(value) < 1e9:
            return f"{value:.0f}"
        if abs(value) >= 1e9 or abs(value) < 10 ** -(digits - 1):
            return f"{value:.{max(digits - 1, 1)}e}"
        return f"{value:.{digits}g}"
    return str(value)


def format_table(
    headers: Sequence[str], rows: Sequence[Sequence[Any]], title: str | None = None
) -> str:
    """A plain-text table (left-aligned first column, right-aligned numbers)."""
    cells = [[fmt(c) for c in row] for row in rows]
    widths = [max([len(h)] + [len(r[i]) for r in cells]) for i, h in enumerate(headers)]

    def line(parts: Sequence[str]) -> str:
        return "  ".join(
            p.ljust(w) if i == 0 else p.rjust(w)
            for i, (p, w) in enumerate(zip(parts, widths, strict=True))
        )

    out = []
    if title:
        out.append(title)
    out.append(line(headers))
    out.append("  ".join("-" * w for w in widths))
    out.extend(line(r) for r in cells)
    return "\n".join(out)


class Progress:
    """A progress bar on stderr (nothing when stderr is not a terminal and quiet=True)."""

    def __init__(self, total: int, label: str = "", quiet: bool = False) -> None:
        self.total = max(int(total), 1)
        self.label = label
        self.done = 0
        self.quiet = quiet
        self.started = time.perf_counter()

    def update(self, n: int = 1, note: str = "") -> None:
        self.done += n
        if self.quiet:
            return
        width = 30
        frac = min(self.done / self.total, 1.0)
        filled = int(width * frac)
        elapsed = time.perf_counter() - self.started
        eta = elapsed / frac - elapsed if frac > 0 else float("nan")
        bar = "#" * filled + "." * (width - filled)
        sys.stderr.write(
            f"\r{self.label} [{bar}] {self.done}/{self.total} {elapsed:6.1f} s "
            f"(eta {eta:5.0f} s) {note:20.20s}"
        )
        sys.stderr.flush()

    def close(self) -> None:
        if not self.quiet:
            sys.stderr.write("\n")
            sys.stderr.flush()


@contextlib.contextmanager
def quiet_c_stdout() -> Iterator[None]:
    """Silence the C-level stdout (OSQP prints 'Polishing not needed...' per solve)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            try:
                yield
            finally:
                sys.stdout.flush()
                os.dup2(saved, 1)
    finally:
        os.close(saved)


@contextlib.contextmanager
def gc_paused() -> Iterator[None]:
    """Collect, then keep the garbage collector off (as timeit does) for a timed block."""
    gc.collect()
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


# ---------------------------------------------------------------------------- controllers


@dataclass(frozen=True)
class ControllerSpec:
    """A controller variant of the benchmarks: a definition plus the HQP shortcut flag.

    Attributes:
        label: name in tables and JSON.
        definition: the controller definition.
        shortcut: HQP only: skip the solver when a level's unconstrained optimum is feasible
            (None keeps the controller's default, which is on).
        note: what differs from the shipped definition.
        diagnostics: null-space only: run its diagnostic forward dynamics of the command
            inside compute() (None keeps the default, which is on).
    """

    label: str
    definition: ControllerDefinition
    shortcut: bool | None = None
    note: str = ""
    diagnostics: bool | None = None


def _with_backend(base: str, label: str, backend: str, note: str, **changes: Any) -> ControllerSpec:
    d = ControllerDefinition.load(base)
    return ControllerSpec(
        label, dataclasses.replace(d, backend=backend, name=label, **changes), note=note
    )


def controller_spec(label: str) -> ControllerSpec:
    """The controller variants the benchmarks know, by label."""
    if label == "nullspace":
        return ControllerSpec(
            label,
            ControllerDefinition.load("nullspace"),
            note="paper cascade, standard recursion (N_{i-1})",
        )
    if label == "nullspace_printed":
        return ControllerSpec(
            label,
            ControllerDefinition.load("nullspace_printed"),
            note="paper cascade, recursion as printed (N_i)",
        )
    if label in ("nullspace_nodiag", "nullspace_printed_nodiag"):
        base = label[: -len("_nodiag")]
        return ControllerSpec(
            label,
            dataclasses.replace(ControllerDefinition.load(base), name=label),
            note=f"{base} with diagnostics=False (no forward dynamics of its command)",
            diagnostics=False,
        )
    if label == "hqp_proxqp":
        return ControllerSpec(
            label,
            dataclasses.replace(ControllerDefinition.load("hqp"), name=label),
            shortcut=True,
            note="controllers/hqp.toml, shortcut on (default)",
        )
    if label == "hqp_proxqp_noshortcut":
        return ControllerSpec(
            label,
            dataclasses.replace(ControllerDefinition.load("hqp"), name=label),
            shortcut=False,
            note="controllers/hqp.toml, every level through ProxQP",
        )
    if label == "hqp_daqp_native":
        return ControllerSpec(
            label,
            dataclasses.replace(ControllerDefinition.load("hqp_daqp_native"), name=label),
            note="DAQP hierarchical",
        )
    if label == "hqp_weighted":
        return ControllerSpec(
            label,
            dataclasses.replace(ControllerDefinition.load("hqp_weighted"), name=label),
            note="one weighted QP (ProxQP), not strict",
        )
    if label == "hqp_paper_order":
        return ControllerSpec(
            label,
            dataclasses.replace(ControllerDefinition.load("hqp_paper_order"), name=label),
            note="HQP with the paper's tasks pitch > com_x > com_z (+ posture)",
        )
    if label.startswith("hqp_qpsolvers_"):
        rest = label[len("hqp_qpsolvers_") :]
        if rest == "daqp_eps1e-6":
            d = ControllerDefinition.load("hqp")
            return ControllerSpec(
                label,
                dataclasses.replace(
                    d,
                    backend="qpsolvers:daqp",
                    name=label,
                    regularization=dataclasses.replace(d.regularization, epsilon=1e-6),
                ),
                note="qpsolvers daqp with the Tikhonov epsilon raised 1e-10 -> 1e-6",
            )
        return _with_backend(
            "hqp", label, f"qpsolvers:{rest}", f"controllers/hqp.toml, backend qpsolvers:{rest}"
        )
    raise KeyError(f"unknown benchmark controller {label!r}")


def build(
    spec: ControllerSpec,
    scenario: Scenario,
    robot: RobotModel,
    q0: np.ndarray,
    contact0: ContactState,
) -> Any:
    """The controller of ``spec`` for ``scenario`` on ``robot`` (the model it believes)."""
    _, controller = make_controller(scenario, robot, spec.definition, q0, contact0)
    if spec.shortcut is not None and hasattr(controller, "shortcut"):
        controller.shortcut = spec.shortcut
    if spec.diagnostics is not None:
        if not hasattr(controller, "diagnostics"):
            raise KeyError(f"{spec.label}: this controller has no 'diagnostics' switch")
        controller.diagnostics = spec.diagnostics
    return controller


def is_hqp(controller: Any) -> bool:
    """True for the HQP controller (it reports levels and contact forces)."""
    return hasattr(controller, "levels") and hasattr(controller, "shortcut")


# ---------------------------------------------------------------------------- recording


@dataclass
class Tick:
    """What the recorder keeps of one control tick."""

    t: float
    wall_us: float
    info_step_us: float | None
    phase: str | None
    in_contact: bool
    task_errors: dict[str, np.ndarray] = field(default_factory=dict)
    commanded: dict[str, float] = field(default_factory=dict)
    timing_us: dict[str, Any] | None = None
    level_status: list[str] | None = None
    relaxed: bool = False
    hard_violation: float = 0.0
    failed_levels: tuple[str, ...] = ()


def _consistency_gap(
    mass: np.ndarray,
    bias: np.ndarray,
    external: np.ndarray,
    selection: np.ndarray,
    jacobian: np.ndarray,
    qddot: np.ndarray,
    tau: np.ndarray,
) -> float:
    """|| S_u Q^T (S^T tau - (M qddot + h - f_ext)) ||: the null-space controller's measure.

    S_u Q^T spans the motions the contact leaves free (QR of J_c^T), so contact forces drop
    out; evaluated on any controller's own (qddot, tau).
    """
    m = jacobian.shape[0]
    required = mass @ qddot + bias - external
    if m:
        q_mat, r_mat = np.linalg.qr(jacobian.T, mode="complete")
        rank = int(np.sum(np.abs(np.diag(r_mat[:m, :m])) > 1e-10))
        s_u = q_mat[:, rank:].T
    else:
        s_u = np.eye(mass.shape[0])
    return float(np.linalg.norm(s_u @ (selection.T @ tau - required)))


class BenchRecorder:
    """Wraps a controller: times ``compute`` and keeps what the benchmarks report.

    Args:
        controller: the wrapped controller.
        robot: the model the controller believes (for the diagnostics of its outputs).
        noise: (sigma_q, sigma_v): Gaussian noise added to the q and v the controller sees
            (seeded by ``seed``); the recorded truths stay noise-free.
        record_states: keep every RobotState the controller saw (for replays).
        evaluate: (tasks, reference): extra tasks evaluated on the true state with their own
            reference object (same task errors for every controller).
        diagnostics: compute the commanded normal forces, friction ratio, torque excess and
            dynamic-consistency gap of the HQP from its outputs (outside the timed part).
    """

    def __init__(
        self,
        controller: Any,
        robot: RobotModel,
        *,
        noise: tuple[float, float] | None = None,
        seed: int = 0,
        record_states: bool = False,
        evaluate: tuple[list, Any] | None = None,
        diagnostics: bool = True,
    ) -> None:
        self.controller = controller
        self.robot = robot
        self.noise = noise
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.record_states = record_states
        self.evaluate = evaluate
        self.diagnostics_on = diagnostics
        self.data = robot.model.createData()
        self.ticks: list[Tick] = []
        self.states: list[tuple[float, RobotState]] = []
        self.hqp = is_hqp(controller)

    def reset(self) -> None:
        self.controller.reset()
        self.ticks = []
        self.states = []
        self.rng = np.random.default_rng(self.seed)
        if self.evaluate is not None:
            reset = getattr(self.evaluate[1], "reset", None)
            if reset is not None:
                reset()

    def compute(self, state: RobotState, t: float) -> ControlCommand:
        seen = state
        if self.noise is not None:
            sq, sv = self.noise
            import pinocchio as pin

            dq = self.rng.normal(0.0, sq, self.robot.nv)
            dv = self.rng.normal(0.0, sv, self.robot.nv)
            seen = RobotState(
                pin.integrate(self.robot.model, state.q, dq), state.v + dv, state.contact
            )
        if self.record_states:
            self.states.append((t, RobotState(seen.q.copy(), seen.v.copy(), seen.contact)))
        tic = time.perf_counter()
        command = self.controller.compute(seen, t)
        wall = (time.perf_counter() - tic) * 1e6
        info = command.info
        reference = getattr(self.controller, "reference", None)  # a hold has none
        phase = None if reference is None else reference.phase
        tick = Tick(
            t,
            wall,
            info.get("step_us"),
            phase,
            bool(state.contact.in_contact),
            task_errors={
                k: np.asarray(v, dtype=float).copy() for k, v in info.get("task_errors", {}).items()
            },
        )
        if "timing_us" in info:
            tick.timing_us = info["timing_us"]
            tick.level_status = [lr.status for lr in info.get("levels", [])]
            tick.relaxed = bool(info.get("relaxed", False))
            tick.hard_violation = float(info.get("hard_violation", 0.0))
            tick.failed_levels = tuple(info.get("failed_levels", ()))
        if self.diagnostics_on:
            tick.commanded = self._commanded(seen, t, command)
        if self.evaluate is not None:
            tasks, ref = self.evaluate
            refs = ref(t, state)
            compute_terms(self.robot, self.data, state.q, state.v)
            for task in tasks:
                eq = task.compute_equation(self.robot, self.data, state.q, state.v, refs[task.name])
                tick.task_errors[f"common:{task.name}"] = eq.error.copy()
        self.ticks.append(tick)
        return command

    def _commanded(self, seen: RobotState, t: float, command: ControlCommand) -> dict[str, float]:
        """Commanded normal force, friction ratio, torque excess and consistency gap."""
        info = command.info
        out: dict[str, float] = {}
        ctrl = self.controller
        actuator = getattr(ctrl, "actuator", None)
        if actuator is not None:
            out["torque_excess"] = float(actuator.excess(command.tau, seen.v).max(initial=0.0))
        if not self.hqp:
            if "consistency_gap" in info:
                out["consistency_gap"] = float(info["consistency_gap"])
            if "acceleration_gap" in info:
                out["acceleration_gap"] = float(info["acceleration_gap"])
            if info.get("normal_forces"):
                out["min_normal_force"] = float(min(info["normal_forces"]))
            if "friction_ratio" in info:
                out["friction_ratio"] = float(info["friction_ratio"])
            if "consistency_gap" in info:  # stance: the per-point forces its torques produce
                out.update(self._realized_point_forces(seen, t, command))
            return out
        # HQP: from its own outputs (qddot, tau, f) on the contact it planned with.
        robot, data = self.robot, self.data
        plan = getattr(getattr(ctrl, "reference", None), "contact_plan", None)
        planned = plan(t, seen) if plan is not None else None
        contact = planned if planned is not None else seen.contact
        if command.qddot is None or command.forces is None:
            return out
        terms = compute_terms(robot, data, seen.q, seen.v)
        ext = force_parts(robot, data, seen.q, float(ctrl.throttle(t)), aero=ctrl.aero)
        cons = contact_constraints(robot, data, seen.q, seen.v, contact, ctrl.mu)
        f = np.asarray(command.forces, dtype=float)
        if f.shape[0] != cons.size:  # contact changed under us: skip the force figures
            return out
        residual = (
            terms.mass_matrix @ command.qddot
            + terms.bias
            - robot.selection.T @ command.tau
            - cons.force_map.T @ f
            - ext.total
        )
        out["eom_residual"] = float(np.linalg.norm(residual))
        if cons.size:
            out["consistency_gap"] = _consistency_gap(
                terms.mass_matrix,
                terms.bias,
                ext.total,
                robot.selection,
                cons.jacobian,
                command.qddot,
                command.tau,
            )
            normals = [
                foot_force_summary(cons, f, i, contact, ctrl.mu)
                for i in range(len(robot.feet))
                if any(k.foot == i and k.axis == "z" for k in cons.kinds)
            ]
            z_rows = [j for j, k in enumerate(cons.kinds) if k.axis == "z"]
            if z_rows:
                out["min_point_normal_force"] = float(f[z_rows].min())
            if normals:
                out["min_normal_force"] = float(min(fn for fn, _ in normals))
                out["friction_ratio"] = float(
                    max(
                        (ft / fn if fn > 1e-9 else (math.inf if ft > 1e-9 else 0.0))
                        for fn, ft in normals
                    )
                )
        return out

    def _realized_point_forces(
        self, seen: RobotState, t: float, command: ControlCommand
    ) -> dict[str, float]:
        """Null-space: the per-point normal forces its torques produce under the contact."""
        ctrl, robot, data = self.controller, self.robot, self.data
        plan = getattr(getattr(ctrl, "reference", None), "contact_plan", None)
        planned = plan(t, seen) if plan is not None else None
        contact = planned if planned is not None else seen.contact
        terms = compute_terms(robot, data, seen.q, seen.v)
        ext = force_parts(robot, data, seen.q, float(ctrl.throttle(t)), aero=ctrl.aero)
        cons = contact_constraints(robot, data, seen.q, seen.v, contact)
        z_rows = [j for j, k in enumerate(cons.kinds) if k.axis == "z"]
        if not z_rows:
            return {}
        try:
            real = constrained_dynamics(
                robot,
                terms,
                cons,
                robot.selection.T @ command.tau + ext.total,
                baumgarte=ctrl.baumgarte,
            )
        except RavenError:
            return {}
        return {"min_point_normal_force": float(np.asarray(real.forces)[z_rows].min())}

    # -------------------------------------------------------------- aggregates
    def push_off(self, takeoff_time: float | None) -> list[Tick]:
        """Ticks of the push-off: reference phase PUSH, in contact, before take-off."""
        t_end = math.inf if takeoff_time is None else takeoff_time
        return [k for k in self.ticks if k.in_contact and k.t < t_end and k.phase in (None, "PUSH")]

    def diagnostics(self) -> dict[str, float]:
        """Worst commanded figures over the contact ticks (for the run summary)."""
        out: dict[str, float] = {}
        contact = [k for k in self.ticks if k.in_contact]
        for key, agg, name in (
            ("min_normal_force", min, "commanded_min_normal_force_N"),
            ("min_point_normal_force", min, "commanded_min_point_normal_force_N"),
            ("friction_ratio", max, "commanded_max_friction_ratio"),
            ("torque_excess", max, "commanded_torque_excess_Nm"),
            ("consistency_gap", max, "consistency_gap_max"),
            ("eom_residual", max, "eom_residual_max"),
        ):
            values = [k.commanded[key] for k in contact if key in k.commanded]
            values = (
                [v for v in values if not (isinstance(v, float) and math.isinf(v))]
                if key == "friction_ratio"
                else values
            )
            if values:
                out[name] = float(agg(values))
        gaps = [k.commanded["consistency_gap"] for k in contact if "consistency_gap" in k.commanded]
        if gaps:
            out["consistency_gap_median"] = float(np.median(gaps))
        if self.hqp:
            out["relaxed_ticks"] = float(sum(k.relaxed for k in self.ticks))
            out["max_hard_violation"] = float(
                max((k.hard_violation for k in self.ticks), default=0.0)
            )
            out["failed_level_ticks"] = float(sum(bool(k.failed_levels) for k in self.ticks))
            relaxed = [k.t for k in self.ticks if k.relaxed]
            if relaxed:
                out["first_relaxed_t_s"] = float(relaxed[0])
        return out


# ---------------------------------------------------------------------------- simulation


@dataclass
class BenchRun:
    """One simulated run of a benchmark."""

    label: str
    summary: TakeoffSummary | None
    recorder: BenchRecorder
    log: SimLog | None
    error: str | None
    wall_s: float


def simulate(
    scenario: Scenario,
    spec: ControllerSpec,
    *,
    sim_params: RavenParams | None = None,
    torque_scale: float = 1.0,
    noise: tuple[float, float] | None = None,
    seed: int = 0,
    record_states: bool = False,
    evaluate: tuple[list, Any] | None = None,
    sim_friction: float | None = None,
) -> BenchRun:
    """Simulate ``scenario`` with ``spec``'s controller built on the nominal model.

    ``sim_params`` builds the *simulated* robot from other parameters (model errors the
    controller does not know); ``torque_scale`` shrinks the simulator's torque envelope only;
    ``sim_friction`` is the ground's friction when it differs from the one the controller is
    told (``scenario.friction``). The run starts from the nominal initial state (the paper's
    pose).
    """
    nominal = scenario.setup.build(None)
    q0, v0, contact0 = scenario.setup.initial_state(nominal)
    sim_robot = load_raven(scenario.setup.model, sim_params) if sim_params is not None else nominal
    controller = build(spec, scenario, nominal, q0, contact0)
    recorder = BenchRecorder(
        controller, nominal, noise=noise, seed=seed, record_states=record_states, evaluate=evaluate
    )
    settings = dataclasses.replace(scenario.settings, progress=False)
    ground = scenario.friction if sim_friction is None else sim_friction
    if ground is not None:
        settings = dataclasses.replace(settings, friction=ground)
    sim = Simulator(
        sim_robot,
        settings,
        controller=recorder,
        throttle=scenario.setup.throttle_schedule(),
        actuator=ActuatorModel(sim_robot, torque_scale=torque_scale),
    )
    tic = time.perf_counter()
    error = None
    log = summary = None
    try:
        log = sim.run(q0, v0, contact0)
    except (RavenError, np.linalg.LinAlgError, FloatingPointError) as exc:
        last = recorder.ticks[-1].t if recorder.ticks else 0.0
        error = f"{type(exc).__name__} at t = {last:.3f} s: {exc}"
    wall = time.perf_counter() - tic
    if log is not None:
        summary = summarize(
            sim_robot,
            log,
            scenario=scenario.name,
            controller=spec.label,
            diagnostics=recorder.diagnostics(),
            commanded_direction_deg=scenario.spec.angle_deg,
        )
    return BenchRun(spec.label, summary, recorder, log, error, wall)
