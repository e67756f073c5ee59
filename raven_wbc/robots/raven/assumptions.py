"""docs/ASSUMPTIONS.md: every assumed value of the shipped robots, generated from their modules.

``python -m raven_wbc.robots.raven.assumptions`` rewrites the file; a test fails when it is
stale. This module imports the parameters (never the other way round).
"""

from __future__ import annotations

import math

from raven_wbc.robots.erd import robot_assumptions
from raven_wbc.robots.raven.params import RavenParams, parameter_table


def assumptions_markdown(params: RavenParams | None = None) -> str:
    """The assumption rows as a Markdown table (used for docs/ASSUMPTIONS.md)."""
    lines = ["| parameter | value | unit | rationale |", "|---|---|---|---|"]
    for row in parameter_table(params):
        if row.origin != "assumption":
            continue
        value = row.value
        if isinstance(value, float) and "rad" in row.unit and "/" not in row.unit:
            value = f"{value:.6g} ({math.degrees(value):.4g} deg)"
        elif isinstance(value, tuple) and "rad" in row.unit:
            value = "(" + ", ".join(f"{math.degrees(v):.4g} deg" for v in value) + ")"
        lines.append(f"| `{row.name}` | {value} | {row.unit} | {row.note} |")
    return "\n".join(lines) + "\n"


ASSUMPTIONS_HEADER = (
    "# Model assumptions\n\n"
    "Every physical value the paper (Shin et al., *Fast ground-to-air transition with "
    "avian-inspired multifunctional legs*) does not give, with its rationale. Generated from "
    "`raven_wbc/robots/raven/params.py` by `python -m raven_wbc.robots.raven.assumptions`; "
    "`tests/test_docs.py` fails if this file is stale. Paper values are in the same module, "
    "each citing its source.\n\n"
)


def robots_assumptions_markdown() -> str:
    """The assumed values of the example-robot-data robots (:mod:`raven_wbc.robots`)."""
    lines = [
        "## Other robots (example-robot-data)\n",
        "Values example-robot-data does not give (or gives as placeholders), from "
        "`raven_wbc/robots/erd.py`. Contact geometry: solo12's feet are their frames (the 16 mm "
        "spheres' centres, on the ground plane); talos_legs' soles are heel-toe lines "
        "through the sole frame, 0.21 m long (talos_reduced_box.urdf's sole box).\n",
        "| parameter | value | unit | rationale |",
        "|---|---|---|---|",
    ]
    for name, value, unit, note in robot_assumptions():
        lines.append(f"| `{name}` | {value} | {unit} | {note} |")
    return "\n".join(lines) + "\n"


def assumptions_document(params: RavenParams | None = None) -> str:
    """The text of docs/ASSUMPTIONS.md."""
    return ASSUMPTIONS_HEADER + assumptions_markdown(params) + "\n" + robots_assumptions_markdown()


if __name__ == "__main__":
    import pathlib

    from raven_wbc.io import write_text_atomic

    target = pathlib.Path(__file__).resolve().parents[3] / "docs" / "ASSUMPTIONS.md"
    write_text_atomic(target, assumptions_document())
    print(f"wrote {target}")
