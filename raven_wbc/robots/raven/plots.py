"""Figures of a take-off run (the layout of the paper's Extended Data Fig. 5) and comparisons.

Every figure is written atomically (rendered to a temporary file, then renamed).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from raven_wbc.exceptions import ModelError  # noqa: E402
from raven_wbc.io import atomic_path  # noqa: E402
from raven_wbc.robots.raven.model import RavenModel  # noqa: E402

if TYPE_CHECKING:  # pragma: no cover
    from raven_wbc.experiments.run import Run
    from raven_wbc.robots.raven.summary import TakeoffMetrics


def _save(fig: Any, path: str | Path) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format=path.suffix.lstrip(".") or "png")
    plt.close(fig)
    return path


def plot_takeoff(run: Run, path: str | Path, metrics: TakeoffMetrics | None = None) -> Path:
    """Plot a take-off run (paper's Extended Data Fig. 5 layout).

    Panels: CoM trajectory, CoM velocity and speed, pitch, joint angles and rates, torques
    against their limits, contact forces and energies, with the take-off instant marked.
    ``metrics``: the run's take-off metrics (default: the summary's section, a take-off's).
    """
    log, robot = run.log, run.robot
    summary = metrics if metrics is not None else run.summary.metrics
    if not isinstance(robot, RavenModel):
        raise ModelError(f"plot_takeoff draws RAVEN's take-off, not robot {robot.name!r}")
    t = log.t
    n = robot.leg_multiplicity
    t_off = summary.takeoff_time_s
    fig, axes = plt.subplots(4, 2, figsize=(12, 13))
    ax = axes[0, 0]
    ax.plot(log.com[:, 0], log.com[:, 2], "k-")
    if t_off is not None:
        i = min(int(np.searchsorted(t, t_off)), len(t) - 1)
        ax.plot(log.com[i, 0], log.com[i, 2], "ro", label="take-off")
        ax.legend()
    ax.set(xlabel="CoM x (m)", ylabel="CoM z (m)", title="CoM trajectory")
    ax.axis("equal")
    ax = axes[0, 1]
    ax.plot(t, log.com_velocity[:, 0], label="v_x")
    ax.plot(t, log.com_velocity[:, 2], label="v_z")
    ax.plot(t, np.hypot(log.com_velocity[:, 0], log.com_velocity[:, 2]), "k", label="speed")
    ax.set(xlabel="t (s)", ylabel="m/s", title="CoM velocity")
    ax.legend()
    pitch_index = 2 if robot.kind == "planar" else None
    ax = axes[1, 0]
    if pitch_index is not None:
        ax.plot(t, np.degrees(log.q[:, 2]), label="pitch (deg)")
        ax2 = ax.twinx()
        ax2.plot(t, log.v[:, 2], "C1", label="pitch rate (rad/s)")
        ax2.set_ylabel("rad/s")
    ax.set(xlabel="t (s)", ylabel="deg", title="Pitch and pitch rate")
    act_q = list(robot.actuated_q)
    toe_q = [f.toe_q for f in robot.feet]
    ax = axes[1, 1]
    for name, i in zip(robot.actuated_names, act_q, strict=True):
        ax.plot(t, np.degrees(log.q[:, i]), label=name)
    for f, i in zip(robot.feet, toe_q, strict=True):
        ax.plot(t, np.degrees(log.q[:, i]), "--", label=f"{f.name} toe")
    ax.axhline(math.degrees(robot.params.leg.toe_stop), color="grey", lw=0.8, ls=":")
    ax.set(xlabel="t (s)", ylabel="deg", title="Joint angles (toe stop dotted)")
    ax.legend(fontsize=8)
    ax = axes[2, 0]
    for j, name in enumerate(robot.actuated_names):
        ax.plot(t, np.degrees(log.v[:, robot.actuated_v[j]]), label=name)
    limit = math.degrees(robot.params.actuator.joint_speed_limit)
    ax.axhline(limit, color="r", lw=0.8, ls="--")
    ax.axhline(-limit, color="r", lw=0.8, ls="--")
    ax.set(xlabel="t (s)", ylabel="deg/s", title="Joint speeds (gear limit dashed)")
    ax.legend(fontsize=8)
    ax = axes[2, 1]
    for j, name in enumerate(robot.actuated_names):
        line = ax.plot(t, log.tau_command[:, j] / n, label=f"{name} commanded")[0]
        ax.plot(t, log.tau_applied[:, j] / n, ":", color=line.get_color())
        ax.fill_between(
            t,
            log.torque_lower[:, j] / n,
            log.torque_upper[:, j] / n,
            color=line.get_color(),
            alpha=0.08,
        )
    ax.set(xlabel="t (s)", ylabel="N m per motor", title="Torques (dotted applied; band: envelope)")
    ax.legend(fontsize=8)
    ax = axes[3, 0]
    forces = log.foot_point_forces()  # (steps, feet, points, 3): any foot layout
    ax.plot(t, forces[:, :, 0, 2].sum(axis=1), label="f_z toe joint")
    tips = "f_z toe tips" if forces.shape[2] > 2 else "f_z toe tip"
    ax.plot(t, forces[:, :, 1:, 2].sum(axis=(1, 2)), label=tips)
    ax.plot(t, forces[:, :, :, 0].sum(axis=(1, 2)), label="f_x (total)")
    ax.set(xlabel="t (s)", ylabel="N", title="Contact forces (both feet)")
    ax.legend(fontsize=8)
    ax = axes[3, 1]
    ax.plot(t, log.kinetic_energy, label="kinetic")
    ax.plot(t, log.potential_energy - log.potential_energy[0], label="potential (rel.)")
    ax.plot(t, log.spring_energy, label="springs")
    ax.set(xlabel="t (s)", ylabel="J", title="Energies")
    ax.legend(fontsize=8)
    for a in axes.flat[1:]:
        if t_off is not None:
            a.axvline(t_off, color="r", lw=0.8)
    outcome = (
        f"take-off {summary.takeoff_speed_mps:.2f} m/s at {t_off:.3f} s"
        if summary.took_off and summary.takeoff_speed_mps is not None and t_off is not None
        else f"no take-off ({summary.no_takeoff_reason})"
    )
    fig.suptitle(f"{run.scenario.name} / {run.controller_name}: {outcome}")
    fig.tight_layout()
    return _save(fig, path)


def plot_gaits(runs: Sequence[Run], path: str | Path) -> Path:
    """The paper's Fig. 3 d-f panels for several runs (gaits, controllers).

    Panels: the CoM trajectories (x, z) over each run's terrain (boxes filled, gaps dark),
    the horizontal CoM speed against time, and the electrical energy drawn (legs and force
    actuators, J) against time; one line per run, labelled scenario / controller.

    Raises:
        ModelError: no run to plot.
    """
    if not runs:
        raise ModelError("plot_gaits needs at least one run")
    fig, (ax_path, ax_speed, ax_energy) = plt.subplots(1, 3, figsize=(16, 4.8))
    drawn: set[tuple[str, str, float, float]] = set()
    for k, run in enumerate(runs):
        log, colour = run.log, f"C{k % 10}"
        label = f"{run.scenario.name} / {run.controller_name}"
        ax_path.plot(log.com[:, 0], log.com[:, 2], color=colour, label=label)
        ax_speed.plot(log.t, log.com_velocity[:, 0], color=colour, label=label)
        ax_energy.plot(log.t, log.energy_in, color=colour, label=label)
        for piece in run.scenario.terrain.pieces:
            key = (piece.name, piece.kind, *piece.x_range)
            if key in drawn:
                continue
            drawn.add(key)
            x0, x1 = piece.x_range
            bottom, top = sorted((run.scenario.terrain.base_height, piece.height))
            ax_path.fill_between(
                [x0, x1],
                [bottom, bottom],
                [top, top],
                color="0.15" if piece.kind == "gap" else "tan",
                alpha=0.6,
                label=f"{piece.kind} {piece.name!r} ({run.scenario.name})",
            )
    ax_path.axhline(0.0, color="0.4", lw=0.8)
    ax_path.set(xlabel="CoM x (m)", ylabel="CoM z (m)", title="CoM trajectories")
    ax_path.set_aspect("equal", adjustable="datalim")
    ax_speed.set(xlabel="t (s)", ylabel="CoM v_x (m/s)", title="Horizontal CoM speed")
    ax_energy.set(xlabel="t (s)", ylabel="E_in (J)", title="Electrical energy drawn")
    for ax in (ax_path, ax_speed, ax_energy):
        ax.grid(True, alpha=0.3)
    ax_path.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return _save(fig, path)
