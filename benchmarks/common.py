"""Shared helpers of the benchmarks: machine info, statistics, tables, JSON results, timing
guards and replays, and the table of controller variants. Everything about the controllers
comes from the package (runs, the StepDiagnostics each tick reports, RecordingController and
Summary aggregates). Timing on a small, noisy machine: compare within one run (ratios) and
report min / median / p95 over many samples, never a single number.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import gc
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from raven_wbc.controllers.base import ControlCommand, RobotState
from raven_wbc.exceptions import RavenError
from raven_wbc.experiments.run import RecordingController, build
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.io import write_json_atomic
from raven_wbc.sim import Simulator

BENCH_DIR = Path(__file__).resolve().parent
RESULTS_DIR = BENCH_DIR / "results"

# ---------------------------------------------------------------------------- machine


def machine_info() -> dict[str, Any]:
    """Platform, CPU model and count, and the versions that matter for the timings."""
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

    cpu = ""
    with contextlib.suppress(OSError):
        cpu = Path("/proc/cpuinfo").read_text()
    models = [x.split(":", 1)[1].strip() for x in cpu.splitlines() if x.startswith("model name")]
    modules = ("numpy", "pinocchio", "proxsuite", "qpsolvers", "daqp", "eigenpy")
    return {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu_model": models[0] if models else None,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        **{m: version(m, "pin" if m == "pinocchio" else m) for m in modules},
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
    if isinstance(obj, list | tuple | np.ndarray):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else None
    return obj


def write_result(name: str, payload: dict[str, Any]) -> Path:
    """Write ``results/<name>.json`` atomically, with machine info and the date first."""
    doc = {"benchmark": name, "date": now_iso(), "machine": machine_info(), **payload}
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

    body = [line(headers), "  ".join("-" * w for w in widths), *(line(r) for r in cells)]
    return "\n".join(([title] if title else []) + body)


class Progress:
    """A progress bar on stderr (nothing with quiet=True)."""

    def __init__(self, total: int, label: str = "", quiet: bool = False) -> None:
        self.total, self.label, self.quiet = max(int(total), 1), label, quiet
        self.done, self.started = 0, time.perf_counter()

    def update(self, n: int = 1, note: str = "") -> None:
        self.done += n
        if self.quiet:
            return
        frac = min(self.done / self.total, 1.0)
        elapsed = time.perf_counter() - self.started
        eta = elapsed / frac - elapsed if frac > 0 else float("nan")
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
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


# ---------------------------------------------------------------------------- replays


def push_off(ticks: Sequence[tuple[float, Any]]) -> list[int]:
    """Indices of the push-off ticks: the reference in its PUSH phase (feet on the ground)."""
    return [k for k, (_, info) in enumerate(ticks) if info.reference_phase == "PUSH"]


class StateRecorder(RecordingController):
    """A :class:`RecordingController` that also keeps every state the controller saw."""

    def __init__(self, controller: Any) -> None:
        super().__init__(controller)
        self.states: list[tuple[float, RobotState]] = []

    def reset(self) -> None:
        super().reset()
        self.states = []

    def compute(self, state: RobotState, t: float) -> ControlCommand:
        self.states.append((t, RobotState(state.q.copy(), state.v.copy(), state.contact)))
        return super().compute(state, t)


def record_states(scenario: Scenario, controller: Any = None) -> tuple[StateRecorder, Any]:
    """Simulate ``scenario`` with a controller definition (default the scenario's): the
    recorder (states seen, ticks) and the behaviour's metrics of the run."""
    robot = scenario.setup.build(scenario.friction)
    q0, v0, contact0 = scenario.setup.initial_state(robot)
    recorder = StateRecorder(build(scenario, robot, controller, q0, contact0)[1])
    settings = scenario.settings
    if scenario.friction is not None:
        settings = replace(settings, friction=scenario.friction)
    forces, pushes = scenario.setup.forces(robot), scenario.pushes
    log = Simulator(robot, settings, recorder, forces, pushes=pushes).run(q0, v0, contact0)
    act = scenario.behaviour_object
    return recorder, act.metrics(robot, log, scenario.spec, recorder)


def time_pass(
    ctrl: Any, states: Sequence[tuple[float, RobotState]], failures: dict[str, Any] | None = None
) -> list[tuple[float, Any]]:
    """One timed replay of ``states`` (reset first, gc paused): (wall us, info) per tick.

    With ``failures`` given, a tick whose compute() raises is counted there (with the first
    message) and skipped; without it the error propagates.
    """
    rows = []
    ctrl.reset()
    with gc_paused():
        for t, state in states:
            tic = time.perf_counter()
            try:
                command = ctrl.compute(state, t)
            except RavenError as exc:
                if failures is None:
                    raise
                failures["failed_ticks"] = failures.get("failed_ticks", 0) + 1
                failures.setdefault("first_error", f"t = {t:.3f} s: {type(exc).__name__}: {exc}")
                continue
            rows.append(((time.perf_counter() - tic) * 1e6, command.info))
    return rows


def bisect_largest(
    case: Callable[[float], dict[str, Any]],
    bracket: tuple[float, float],
    steps: int,
    key: str = "kept_flat",
) -> dict[str, Any]:
    """Bisection on a push's size: the largest that ``case(size)[key]`` holds for, and after.

    Tries both ends of ``bracket`` (N), then ``steps`` midpoints between the largest success
    and the smallest failure. Returns ``largest_kept_N`` (None: even the lower end fails),
    ``smallest_lost_N`` (None: even the upper end holds) and every case run.
    """
    lo, hi = bracket
    cases = [case(lo), case(hi)]
    if not cases[0][key]:
        return {"largest_kept_N": None, "smallest_lost_N": lo, "cases": cases}
    if cases[1][key]:
        return {"largest_kept_N": hi, "smallest_lost_N": None, "cases": cases}
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        cases.append(case(mid))
        lo, hi = (mid, hi) if cases[-1][key] else (lo, mid)
    return {"largest_kept_N": lo, "smallest_lost_N": hi, "cases": cases}
