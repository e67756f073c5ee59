"""The ``raven-wbc`` command: a thin layer over :mod:`raven_wbc.experiments.run`.

Subcommands: ``run NAME_OR_PATH`` runs any scenario (any robot, any behaviour) and writes its
outputs; ``takeoff`` (``--scenario``, default the jumping take-off) and ``legged`` are aliases
of it; ``poses`` (chosen instants), ``compare`` (scenarios x controllers), ``demo`` (the
jumping take-off with the HQP and the null-space cascade) and ``info`` (a robot's model).

Errors: every argument is checked before any simulation (the output folder is a writable
folder and is locked against a concurrent run, ``--at`` instants are known names or finite
times, ``compare`` lists are non-empty and every name loads). A foreseen error (any
:class:`~raven_wbc.exceptions.RavenError`) prints one line on stderr and exits 2; an
unforeseen one prints one line and exits 1 (``--debug`` shows the traceback); Ctrl-C exits
130 with one line. A run's outputs are written as one set (a temporary folder renamed into
place), so an output folder holds one complete run.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from raven_wbc.exceptions import ConfigError, RavenError

METRIC_ROWS = (
    ("took_off", "took off", "{}"),
    ("takeoff_time_s", "take-off time (s)", "{:.4f}"),
    ("takeoff_speed_mps", "take-off speed (m/s)", "{:.3f}"),
    ("takeoff_velocity_mps", "CoM velocity [vx, vz] (m/s)", "{}"),
    ("takeoff_com_velocity_mps", "CoM velocity at take-off (m/s)", "{}"),
    ("takeoff_direction_deg", "direction achieved (deg)", "{:.2f}"),
    ("commanded_direction_deg", "direction commanded (deg)", "{}"),
    ("push_com_travel_m", "CoM travel to take-off (m)", "{:.4f}"),
    ("takeoff_pitch_deg", "pitch at take-off (deg)", "{:.2f}"),
    ("takeoff_pitch_rate_radps", "pitch rate at take-off (rad/s)", "{:.3f}"),
    ("takeoff_roll_rate_radps", "roll rate at take-off (rad/s)", "{:.3f}"),
    ("takeoff_yaw_rate_radps", "yaw rate at take-off (rad/s)", "{:.3f}"),
    ("first_foot_off", "first foot off", "{}"),
    ("feet_liftoff_s", "feet lift-off (s)", "{}"),
    ("liftoff_spread_s", "lift-off spread (s)", "{:.2e}"),
    ("takeoff_height_m", "CoM height gain (m)", "{:.4f}"),
    ("apex_height_gain_m", "CoM apex gain (m)", "{:.4f}"),
    ("landed", "landed", "{}"),
    ("max_com_deviation_m", "max horizontal CoM deviation (m)", "{:.4f}"),
    ("final_com_error_m", "final horizontal CoM error (m)", "{:.2e}"),
    ("torque_limit_excess_Nm", "torque envelope excess (N m)", "{:.4f}"),
    ("joint_limit_excess_deg", "joint limit excess (deg)", "{:.3f}"),
    ("min_normal_force_N", "min normal force (N)", "{:.3f}"),
    ("max_friction_ratio", "max |f_t|/f_n", "{:.3f}"),
    ("energy_out_J", "energy out (J)", "{:.3f}"),
    ("energy_in_J", "energy in (J)", "{:.3f}"),
    ("efficiency", "efficiency", "{:.4f}"),
)
"""Rows of a behaviour's metrics that :func:`print_summary` shows, when the section has them."""
LANDING_ROWS = (
    ("touchdown_time_s", "touchdown (s)", "{:.4f}"),
    ("apex_height_m", "CoM apex above the start (m)", "{:.4f}"),
    ("hop_distance_m", "hop distance (m)", "{:.4f}"),
    ("time_to_rest_s", "time to rest (s)", "{:.3f}"),
    ("at_rest", "at rest at the end", "{}"),
    ("final_pitch_deg", "final pitch (deg)", "{:.1f}"),
    ("max_torque_ratio", "max |tau| / envelope, landing", "{:.3f}"),
)
"""Rows of a landing section (``metrics.landing``: a hop's) that :func:`print_summary` shows."""
GENERIC_ROWS = (
    ("fell", "fell", "{}"),
    ("max_base_tilt_deg", "max base roll/pitch (deg)", "{:.3f}"),
    ("min_base_height_m", "min base height (m)", "{:.4f}"),
    ("max_friction_ratio", "max |f_t|/f_n (whole run)", "{:.3f}"),
    ("torque_limit_excess_Nm", "torque excess (whole run, N m)", "{:.4f}"),
    ("slip_events", "slip events", "{}"),
    ("relaxed_ticks", "relaxed ticks", "{}"),
)
"""Rows of the generic metrics :func:`print_summary` shows."""


def _fmt(fmt: str, value: object) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, list):
        return "[" + ", ".join(f"{v:.3f}" for v in value) + "]"
    if isinstance(value, dict):
        return ", ".join(f"{k} {_fmt('{:.4f}', v)}" for k, v in value.items())
    return fmt.format(value)


def print_summary(summary: dict, stream=None) -> None:  # noqa: ANN001
    """A short table of one run's summary (on ``stream``, default stdout)."""
    stream = sys.stdout if stream is None else stream
    print(
        f"{summary['scenario']} / {summary['controller']} ({summary['robot']}, "
        f"{summary['behaviour']})",
        file=stream,
    )
    metrics = summary.get("metrics") or {}
    sections = [metrics.get("takeoff") or {}, metrics] if "landing" in metrics else [metrics]
    for section in sections:
        for key, label, fmt in METRIC_ROWS:
            if key in section:
                print(f"  {label:34s} {_fmt(fmt, section[key])}", file=stream)
    for key, label, fmt in LANDING_ROWS:
        landing = metrics.get("landing") or {}
        if key in landing:
            print(f"  {label:34s} {_fmt(fmt, landing[key])}", file=stream)
    for key, label, fmt in GENERIC_ROWS:
        print(f"  {label:34s} {_fmt(fmt, summary.get(key))}", file=stream)
    surfaces = summary.get("feet_final_surface") or {}
    if summary.get("gaps_cleared") or any(s != "ground" for s in surfaces.values()):
        ends = ", ".join(f"{foot} on {where}" for foot, where in surfaces.items())
        print(f"  {'feet at the end':34s} {ends}", file=stream)
        for gap, cleared in (summary.get("gaps_cleared") or {}).items():
            print(f"  {'gap ' + repr(gap) + ' cleared':34s} {cleared}", file=stream)
    if summary.get("fall_reason"):
        print(f"  {'fall':34s} {summary['fall_reason']}", file=stream)
    steps = summary.get("control_step_us", {})
    print(
        f"  {'control step (us) min/median/p95':34s} "
        f"{_fmt('{:.0f}', steps.get('min'))} / {_fmt('{:.0f}', steps.get('median'))} / "
        f"{_fmt('{:.0f}', steps.get('p95'))}",
        file=stream,
    )
    diag = summary.get("controller_diagnostics", {})
    for key in (
        "consistency_gap_max",
        "commanded_min_normal_force_N",
        "commanded_max_friction_ratio",
        "commanded_torque_excess_Nm",
        "relaxed_ticks",
    ):
        if key in diag:
            print(f"  {key:34s} {_fmt('{:.3f}', diag[key])}", file=stream)
    given = {
        name: r["gave_way_share"]
        for name, r in summary.get("task_residuals", {}).items()
        if r["gave_way_share"] > 0
    }
    if given:
        shares = ", ".join(f"{name} {100 * share:.0f} %" for name, share in given.items())
        print(f"  {'tasks gave way (contact ticks)':34s} {shares}", file=stream)
    stops = summary.get("joint_stop_events")
    if stops:
        print(f"  {'joint stops hit':34s} {stops}", file=stream)


def _run(scenario, controller: str | None, quiet: bool):  # noqa: ANN001, ANN202
    from raven_wbc.experiments.run import run

    return run(scenario, controller, progress=not quiet)


def _out_folder(args: argparse.Namespace, default: str) -> Path:
    """The output folder, checked and locked before any work (released at exit)."""
    from raven_wbc.io import OutputLock

    out = Path(args.out) if args.out else Path(default)
    lock = OutputLock(out).acquire()
    args._locks.append(lock)
    return out


def _load_scenario(name: str):  # noqa: ANN202
    from raven_wbc.experiments.scenario import Scenario

    return Scenario.load(name)


def _check_controller(name: str | None) -> None:
    if name is not None:
        from raven_wbc.controllers.definition import ControllerDefinition

        ControllerDefinition.load(name)


def _check_slow_motion(value: float | None) -> None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise ConfigError(
            f"--slow-motion must be a positive factor (1 = real time, 10 = ten times slower), "
            f"got {value:g}"
        )


def cmd_run(args: argparse.Namespace) -> int:
    """Simulate any scenario, print its summary, write its outputs."""
    from raven_wbc.experiments.run import write_outputs

    sc = _load_scenario(args.scenario)
    _check_controller(args.controller)
    _check_slow_motion(args.slow_motion)
    out = _out_folder(args, f"out/{sc.name}")
    run = _run(sc, args.controller, args.quiet)
    paths = write_outputs(
        run,
        out,
        html=not args.no_html,
        plots=not args.no_plots,
        lock=False,
        slow_motion=args.slow_motion,
    )
    print_summary(run.summary.to_dict())
    for kind, path in paths.items():
        print(f"  wrote {kind:10s} {path}")
    return 0


INSTANTS = ("initial", "takeoff", "apex", "final")


def _parse_instants(text: str, duration: float) -> list[str | float]:
    """``--at``: named instants and finite times in [0, duration] s, checked before the run."""
    wanted: list[str | float] = []
    for w in (w.strip() for w in text.split(",")):
        if not w:
            continue
        if w in INSTANTS:
            wanted.append(w)
            continue
        try:
            t = float(w)
        except ValueError:
            raise ConfigError(
                f"--at: unknown instant {w!r}; valid: {', '.join(INSTANTS)} or a time in seconds"
            ) from None
        if not (math.isfinite(t) and 0.0 <= t <= duration):
            raise ConfigError(
                f"--at: time {w!r} is outside the run, which lasts at most {duration:g} s; "
                f"give a time in [0, {duration:g}] s"
            )
        wanted.append(t)
    if not wanted:
        raise ConfigError(f"--at: no instant given; valid: {', '.join(INSTANTS)} or times (s)")
    return wanted


def cmd_poses(args: argparse.Namespace) -> int:
    """Meshcat pages of chosen instants and an animation of the run."""
    import numpy as np

    from raven_wbc.experiments.run import animation_pace, key_instants
    from raven_wbc.io import output_folder
    from raven_wbc.viz import animation_html, pose_html

    sc = _load_scenario(args.scenario)
    _check_controller(args.controller)
    _check_slow_motion(args.slow_motion)
    wanted = None if args.at is None else _parse_instants(args.at, sc.settings.duration)
    out = _out_folder(args, f"out/{sc.name}-poses")
    run = _run(sc, args.controller, args.quiet)
    instants = key_instants(run)
    chosen: dict[str, np.ndarray] = {}
    for w in list(instants) if wanted is None else wanted:
        if isinstance(w, str):
            if w not in instants:
                raise RavenError(
                    f"--at: the run has no {w!r} instant (it did not take off or fly); it has "
                    f"{', '.join(instants)}"
                )
            chosen[w] = run.log.q[instants[w]]
            continue
        if w > run.log.t[-1]:
            raise RavenError(
                f"--at: the run ended at {run.log.t[-1]:g} s (it stops after the take-off), "
                f"before t = {w:g} s"
            )
        i = min(int(np.searchsorted(run.log.t, w)), len(run.log) - 1)
        chosen[f"t={run.log.t[i]:g}s"] = run.log.q[i]
    title = f"{run.scenario.name} / {run.controller_name}"
    with output_folder(out) as tmp:
        page = pose_html(run.robot, chosen, tmp / "poses.html", title=title).name
        slow = animation_pace(sc, args.slow_motion)
        anim = animation_html(
            run.robot,
            run.log.t,
            run.log.q,
            tmp / "animation.html",
            slow_motion=slow,
            title=title,
            terrain=run.scenario.terrain,
        )
    print(f"wrote {out / page}\nwrote {out / anim.name}")
    return 0


def _names(text: str, what: str) -> list[str]:
    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise ConfigError(f"--{what}: give at least one name (comma-separated)")
    return names


def cmd_compare(args: argparse.Namespace) -> int:
    """Run scenarios x controllers and tabulate them."""
    from raven_wbc.io import output_folder, write_json_atomic
    from raven_wbc.plots import plot_compare

    scenarios = _names(args.scenarios, "scenarios")
    controllers = _names(args.controllers, "controllers")
    for sc in scenarios:  # every name before the first run
        _load_scenario(sc)
    for ctrl in controllers:
        if ctrl != "scenario":
            _check_controller(ctrl)
    out = _out_folder(args, "out/compare")
    rows = []
    for sc in scenarios:
        for ctrl in controllers:
            summary = _run(sc, None if ctrl == "scenario" else ctrl, args.quiet).summary
            row = summary.to_dict()
            rows.append({"scenario": row["scenario"], "controller": row["controller"]})
            rows[-1].update(row["metrics"] or {})
    rows.sort(key=lambda r: -(r.get("takeoff_speed_mps") or 0.0))
    header = (
        f"{'scenario':18s} {'controller':18s} {'took off':8s} {'speed':>7s} {'time':>7s} "
        f"{'accel':>7s} {'E_out':>7s} {'E_in':>8s} {'eff.':>7s}"
    )
    print(header)
    for r in rows:
        print(
            f"{r['scenario']:18s} {r['controller']:18s} {str(r.get('took_off')):8s} "
            f"{_fmt('{:7.3f}', r.get('takeoff_speed_mps'))} "
            f"{_fmt('{:7.3f}', r.get('takeoff_time_s'))} "
            f"{_fmt('{:7.2f}', r.get('average_acceleration_mps2'))} "
            f"{_fmt('{:7.3f}', r.get('energy_out_J'))} {_fmt('{:8.3f}', r.get('energy_in_J'))} "
            f"{_fmt('{:7.4f}', r.get('efficiency'))}"
        )
    with output_folder(out) as tmp:
        write_json_atomic(tmp / "compare.json", rows)
        plot_compare(rows, tmp / "compare.png")
    print(f"wrote {out / 'compare.json'}\nwrote {out / 'compare.png'}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """The jumping take-off with the HQP and with the paper's null-space cascade."""
    from raven_wbc.experiments.run import write_outputs

    base = Path(args.out)
    outs = {}
    for controller in ("hqp", "nullspace"):
        args.out = str(base / "jumping_takeoff" / controller)
        outs[controller] = _out_folder(args, args.out)
    for controller in ("hqp", "nullspace"):
        run = _run("jumping_takeoff", controller, args.quiet)
        paths = write_outputs(run, outs[controller], lock=False)
        print_summary(run.summary.to_dict())
        print(
            f"  outputs in {paths['summary'].parent}/ (summary.json, log.npz, takeoff.png, "
            "poses.html, animation.html)\n"
        )
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    """Model summary: masses, frames, initial contact heights, M at q0; parameters."""
    import numpy as np
    import pinocchio as pin

    from raven_wbc.core.dynamics import compute_terms
    from raven_wbc.robots.registry import robot_plugin

    setup = robot_plugin(args.robot).parse(args.robot, {"robot": args.robot})
    robot = setup.build(None)
    data = robot.model.createData()
    terms = compute_terms(robot, data, robot.q0, np.zeros(robot.nv))
    print(robot)
    print(f"total mass {robot.total_mass:.4f} kg; joints: {list(robot.model.names)[1:]}")
    print("q0:", np.array2string(robot.q0, precision=4))
    for name in robot.contact_frames:
        fid = robot.frame_id(name)
        print(f"  {name:24s} z = {data.oMf[fid].translation[2]: .2e} m")
    print("M(q0) =")
    print(np.array2string(terms.mass_matrix, precision=5, suppress_small=True))
    frames = sorted({f.name for f in robot.model.frames if f.type != pin.FrameType.JOINT})
    print("frames:", ", ".join(frames))
    if args.parameters:
        for row in robot.parameters():
            print(f"  {row.origin:10s} {row.name:36s} {row.value!r} {row.unit}")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    """Run a sweep (resuming it in its folder), print its outcome, write its plot."""
    from raven_wbc.experiments.sweep import SweepDefinition, outcome_table, plot_sweep, run_sweep
    from raven_wbc.io import write_json_atomic

    definition = SweepDefinition.load(args.sweep, runs=args.runs)
    out = Path(args.out) if args.out else Path("out") / "sweeps" / definition.name
    result = run_sweep(
        definition, out, workers=args.workers, dask=args.dask, progress=not args.quiet
    )
    metrics = definition.plot[1]
    print(outcome_table(result, metrics))
    figure = plot_sweep(result, out / "sweep.png")
    ok = [r for r in result.rows if r["status"] == "ok"]
    write_json_atomic(
        out / "outcome.json",
        {
            "name": definition.name,
            "digest": definition.digest,
            "runs": len(result.rows),
            "ok": len(ok),
            "failed": len(result.rows) - len(ok),
            "wall_s": result.wall_s,
            "workers": args.workers,
            "dask": args.dask,
        },
    )
    print(f"  rows in {out / 'rows'} (Parquet), definition in {out / 'sweep.json'}")
    if figure is not None:
        print(f"  wrote plot       {figure}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``raven-wbc``."""
    parser = argparse.ArgumentParser(
        prog="raven-wbc",
        description=(
            "Whole-body control of legged robots that jump into flight: simulate scenarios "
            "with the strict-priority HQP or the null-space cascade, summarize, plot and "
            "visualize."
        ),
    )
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = parser.add_subparsers(dest="command", required=True)

    def common(p: argparse.ArgumentParser, scenario: bool = True) -> None:
        if scenario:
            p.add_argument(
                "--scenario",
                default="jumping_takeoff",
                help="shipped scenario name (sim/*.toml) or a TOML path",
            )
            p.add_argument(
                "--controller",
                default=None,
                help="controller definition: hqp, nullspace, ... or a TOML path "
                "(default: the scenario's)",
            )
        p.add_argument("--out", default=None, help="output folder")
        p.add_argument("--quiet", action="store_true", help="no progress bar")

    def slow(p: argparse.ArgumentParser) -> None:
        p.add_argument(
            "--slow-motion",
            type=float,
            default=None,
            metavar="X",
            help="play the animation X times slower than real time (default: the "
            "behaviour's, 10 for a take-off or a jump, 1 for standing)",
        )

    def outputs(p: argparse.ArgumentParser) -> None:
        p.add_argument("--no-html", action="store_true", help="skip the meshcat pages")
        p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
        slow(p)
        p.set_defaults(func=cmd_run)

    def run_verb(name: str, help_text: str) -> None:
        p = sub.add_parser(name, help=help_text)
        p.add_argument("scenario", help="shipped scenario name (sim/*.toml) or a TOML path")
        p.add_argument(
            "--controller", default=None, help="controller definition (default: the scenario's)"
        )
        p.add_argument("--out", default=None, help="output folder (default: out/<scenario>)")
        p.add_argument("--quiet", action="store_true", help="no progress bar")
        outputs(p)

    run_verb("run", "simulate any scenario and write summary, log, plots, HTML")
    p = sub.add_parser("takeoff", help="alias of run, with --scenario (default jumping_takeoff)")
    common(p)
    outputs(p)
    p = sub.add_parser("poses", help="meshcat static HTML of chosen instants and an animation")
    common(p)
    p.add_argument(
        "--at",
        default=None,
        help="comma-separated instants: initial, takeoff, apex, final or times (s); "
        "default: every named instant the run has",
    )
    slow(p)
    p.set_defaults(func=cmd_poses)
    p = sub.add_parser("compare", help="table and plot of scenarios x controllers")
    common(p, scenario=False)
    p.add_argument(
        "--scenarios", default="jumping_takeoff,jumping_only,falling_takeoff,standing_takeoff"
    )
    p.add_argument(
        "--controllers",
        default="scenario",
        help="comma-separated controller definitions; 'scenario' = each scenario's own (default)",
    )
    p.set_defaults(func=cmd_compare)
    p = sub.add_parser("demo", help="jumping take-off with the HQP and the null-space cascade")
    p.add_argument("--out", default="out", help="output folder (default: out)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_demo)
    run_verb("legged", "alias of run (solo12_jump, talos_legs_push, ...)")
    p = sub.add_parser("sweep", help="a study: many runs with parameters changed by path")
    p.add_argument("sweep", help="shipped sweep name (sweeps/*.toml) or a TOML path")
    p.add_argument("--workers", type=int, default=1, help="local worker processes (default 1)")
    p.add_argument(
        "--dask",
        default=None,
        help="a Dask scheduler address (tcp://host:8786) or local:N for a LocalCluster",
    )
    p.add_argument("--runs", type=int, default=None, help="runs of a random or lhs design")
    p.add_argument("--out", default=None, help="folder (default out/sweeps/<name>)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)
    p = sub.add_parser("info", help="a robot's model summary")
    p.add_argument("robot", help="a robot's name (as a scenario names it)")
    p.add_argument("--parameters", action="store_true", help="also list every parameter")
    p.set_defaults(func=cmd_info)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``raven-wbc``; returns the exit status."""
    debug = False
    args = None
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        debug = args.debug
        args._locks = []
        return int(args.func(args))
    except RavenError as exc:
        if debug:
            raise
        print(f"raven-wbc: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("raven-wbc: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into e.g. `head`
        sys.stderr.close()
        return 0
    except OSError as exc:
        if debug:
            raise
        print(f"raven-wbc: error: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 - the CLI never shows a traceback by default
        if debug:
            raise
        print(
            f"raven-wbc: internal error: {type(exc).__name__}: {exc} (run with --debug for "
            "the traceback)",
            file=sys.stderr,
        )
        return 1
    finally:
        for lock in getattr(args, "_locks", ()):
            lock.release()


if __name__ == "__main__":
    raise SystemExit(main())
