"""The README's examples run: the five-line API and the new behaviour."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from raven_wbc.exceptions import ConfigError
from raven_wbc.experiments import behaviour as behaviours
from raven_wbc.experiments.run import run
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.robots.erd import load_robot

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README, re.S)


def test_the_readme_has_its_examples():
    blocks = python_blocks()
    assert any("write_outputs(result" in b for b in blocks)
    assert any("class Squat(Behaviour)" in b for b in blocks)


def test_the_five_line_api_runs(tmp_path):
    code = next(b for b in python_blocks() if "write_outputs(result" in b)
    code = code.replace('"out/mine"', repr(str(tmp_path / "mine")))
    namespace: dict = {}
    exec(compile(code, "README", "exec"), namespace)  # noqa: S102 - the README's own code
    assert (tmp_path / "mine" / "summary.json").is_file()
    assert namespace["result"].summary.metrics.took_off


def test_your_own_robot_in_python_runs():
    code = next(b for b in python_blocks() if "legged_robot(model" in b)
    namespace: dict = {}
    exec(compile(code, "README", "exec"), namespace)  # noqa: S102
    result = namespace["result"]
    assert result.robot.name == "bolt" and result.summary.fell is False
    assert result.summary.duration_s == pytest.approx(1.0)


def test_a_new_behaviour_plugs_in(monkeypatch):
    code = next(b for b in python_blocks() if "class Squat(Behaviour)" in b)
    namespace: dict = {}
    exec(compile(code, "README", "exec"), namespace)  # noqa: S102
    squat = namespace["Squat"]()
    solo = load_robot("solo12", visuals=False)
    result = run(Scenario.of(solo, squat, duration_s=0.2))  # as the README says
    assert result.summary.behaviour == "squat" and not result.summary.fell
    assert result.summary.metrics.lowest_com_m == pytest.approx(result.log.com[:, 2].min())
    lowest = result.summary.metrics.lowest_com_m
    assert result.summary.to_dict()["metrics"] == {"lowest_com_m": lowest}
    # by name in a scenario table once registered (what the entry point does)
    table = {"name": "squat", "robot": "solo12", "behaviour": "squat", "sim": {"duration_s": 0.2}}
    with pytest.raises(ConfigError, match="squat"):  # not registered yet
        Scenario.from_dict(table)
    known = behaviours.behaviours()
    monkeypatch.setattr(behaviours, "behaviours", lambda: {**known, "squat": squat})
    assert run(Scenario.from_dict(table)).summary.metrics.lowest_com_m == pytest.approx(lowest)
