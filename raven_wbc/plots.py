"""Figures that compare runs (any robot): bar charts of their metrics.

Every figure is written atomically (rendered to a temporary file, then renamed).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from raven_wbc.io import atomic_path  # noqa: E402

COMPARE_KEYS = (
    ("takeoff_speed_mps", "take-off speed (m/s)"),
    ("takeoff_time_s", "time (s)"),
    ("average_acceleration_mps2", "mean acceleration (m/s^2)"),
    ("energy_out_J", "energy out (J)"),
    ("efficiency", "efficiency"),
)
"""The metrics :func:`plot_compare` draws by default (a take-off's)."""


def save_figure(fig: Any, path: str | Path) -> Path:
    """Write ``fig`` to ``path`` atomically (format from the suffix) and close it."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format=path.suffix.lstrip(".") or "png")
    plt.close(fig)
    return path


def plot_compare(
    rows: Sequence[dict[str, Any]],
    path: str | Path,
    keys: Sequence[tuple[str, str]] = COMPARE_KEYS,
) -> Path:
    """Bar charts of chosen metrics (``keys``: (metric, title)), one bar per row.

    A row is {scenario, controller, metric: value...}; a metric a row lacks is left empty.
    """
    labels = [f"{r['scenario']}\n{r['controller']}" for r in rows]
    fig, axes = plt.subplots(1, len(keys), figsize=(4 * len(keys), 4.5))
    for ax, (key, title) in zip(axes, keys, strict=True):
        values = [r.get(key) if r.get(key) is not None else np.nan for r in rows]
        ax.bar(range(len(rows)), values, color=[f"C{i % 10}" for i in range(len(rows))])
        ax.set_xticks(range(len(rows)), labels, rotation=60, ha="right", fontsize=7)
        ax.set_title(title)
    fig.tight_layout()
    return save_figure(fig, path)
