"""Entry-point plugins: what is registered loads, a broken or wrong one is a clear error."""

from __future__ import annotations

from importlib.metadata import EntryPoint

import pytest

import raven_wbc.plugins as plugins
from raven_wbc.exceptions import ConfigError
from raven_wbc.experiments.behaviour import Behaviour, behaviours
from raven_wbc.robots.registry import RobotPlugin, robot_plugins


def fake(monkeypatch: pytest.MonkeyPatch, *entries: EntryPoint) -> None:
    monkeypatch.setattr(plugins, "entry_points", lambda group: list(entries))


def test_the_installed_package_registers_its_robot_and_behaviour():
    assert {"raven_planar", "raven_3d", "solo12", "urdf"} <= set(robot_plugins())
    assert {"takeoff", "balance", "jump"} <= set(behaviours())
    assert all(isinstance(p, RobotPlugin) for p in robot_plugins().values())


def test_a_broken_or_wrong_entry_point_is_named(monkeypatch):
    fake(monkeypatch, EntryPoint("broken", "no_such_package_xyz:THING", "g"))
    with pytest.raises(ConfigError, match="'broken'.*cannot be loaded.*ModuleNotFoundError"):
        plugins.registered("g", Behaviour)
    fake(monkeypatch, EntryPoint("wrong", "math:pi", "g"))
    with pytest.raises(ConfigError, match="'wrong'.*not a Behaviour"):
        plugins.registered("g", Behaviour)
    fake(monkeypatch)
    assert plugins.registered("g", Behaviour) == []
