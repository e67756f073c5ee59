"""The 3D model on both feet: sagittal pushes are rejected, sideways ones are not (yet).

Each foot touches the ground along its sagittal line only (toe joint point and toe tip), so
on both feet the body keeps a passive sideways sway: the two legs and the ground form a
parallelogram, and no hip roll motor holds it. The footprint (``[robot] footprint = true``:
toe tips spread sideways, ``test_footprint.py``) gives the lateral support the paper's foot
has; these tests keep the paper's line.
"""

from __future__ import annotations

import pytest

from raven_wbc.experiments.run import run
from raven_wbc.experiments.scenario import Scenario


def pushed(force_n):
    return Scenario.from_dict(
        {
            "name": "raven_3d_pushed",
            "robot": "raven_3d",
            "behaviour": "balance",
            "controller": "hqp_legged",
            "initial": {"pose": "paper", "phase": "FLAT"},
            "push": [{"frame": "body_com", "force_n": force_n, "start_s": 0.2, "duration_s": 0.1}],
            "sim": {"duration_s": 1.2, "dt": 5e-4, "control_period": 1e-3, "aero": False},
        },
        source="lateral support (test)",
    )


def both_feet_stayed_flat(result):
    return all(set(result.log.phases(k)) == {"FLAT"} for k in range(2))


def test_a_small_forward_push_is_rejected_on_both_feet():
    result = run(pushed([0.1, 0.0, 0.0]))
    assert both_feet_stayed_flat(result)
    assert result.summary.metrics.final_com_error_m < 2e-3


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,
    reason="the paper's line feet: their contact lines leave a passive sideways sway; a "
    "0.1 N (0.01 N s) lateral push lifts a foot and the robot ends on its side (the "
    "footprint carries ten times it: test_footprint.py)",
)
def test_a_small_lateral_push_is_rejected_on_both_feet():
    result = run(pushed([0.0, 0.1, 0.0]))
    assert both_feet_stayed_flat(result)
