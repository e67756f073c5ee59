"""The generic summary's figures are the robot's, wherever its ground is."""

from __future__ import annotations

import pytest

from raven_wbc.config import read_toml
from raven_wbc.experiments.run import run
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.resources import resolve


def short_takeoff(ground_height: float):
    table = read_toml(resolve("sim", "jumping_takeoff"))
    table["sim"] = {**table["sim"], "duration_s": 0.05}
    table["contact"] = {**table.get("contact", {}), "ground_height": ground_height}
    return run(Scenario.from_dict(table, source="test_summary"))


def test_a_lower_ground_is_not_a_fall_and_heights_are_measured_from_it():
    """The same push 0.2 m lower: no fall at t = 0, the same base height above the ground
    (it used to be judged against z = 0: 'the base went 0.146 m below the ground')."""
    level, lower = short_takeoff(0.0).summary, short_takeoff(-0.2).summary
    assert not lower.fell, lower.fall_reason
    assert lower.min_base_height_m == pytest.approx(level.min_base_height_m, abs=1e-9)
    assert lower.min_base_height_m > 0.0


def test_a_run_that_never_touches_the_ground_has_no_normal_force():
    table = read_toml(resolve("sim", "jumping_takeoff"))
    table["sim"] = {**table["sim"], "duration_s": 0.02}
    table["initial"] = {**table["initial"], "phase": "FLIGHT", "height": 0.3}
    summary = run(Scenario.from_dict(table, source="test_summary")).summary
    assert summary.min_normal_force_N is None
    assert summary.metrics.min_normal_force_N is None
    assert summary.to_dict()["metrics"]["min_normal_force_N"] is None
