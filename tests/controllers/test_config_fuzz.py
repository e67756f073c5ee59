"""Every value of every shipped TOML file replaced by a value of another type: loading (and,
for scenarios, building the robot and the initial state) either works or raises a RavenError
that names the key, never a raw TypeError, ValueError, KeyError or AttributeError."""

from collections.abc import Iterator
from copy import deepcopy
from pathlib import Path
from typing import Any

import pytest

from raven_wbc.config import read_toml
from raven_wbc.controllers.definition import ControllerDefinition
from raven_wbc.exceptions import RavenError
from raven_wbc.experiments.scenario import Scenario

ROOT = Path(__file__).resolve().parents[2]
WRONG = ("x", ["x"], True, {"k": 1}, -1e300, [1.0, "x"])


def leaves(table: Any, path: tuple = ()) -> Iterator[tuple]:
    """Paths to every leaf value of a parsed TOML document (lists of tables included)."""
    if isinstance(table, dict):
        for key, value in table.items():
            yield from leaves(value, (*path, key))
    elif isinstance(table, list) and table and all(isinstance(x, dict) for x in table):
        for i, value in enumerate(table):
            yield from leaves(value, (*path, i))
    else:
        yield path


def replaced(table: dict, path: tuple, value: Any) -> dict:
    out = deepcopy(table)
    node = out
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return out


def cases(folder: str) -> list:
    out = []
    for file in sorted((ROOT / folder).glob("*.toml")):
        table = read_toml(file)
        for path in leaves(table):
            if path in (("name",), ("description",)):
                continue  # free text
            out.append(pytest.param(file, path, id=f"{file.stem}:{'.'.join(map(str, path))}"))
    return out


def load_scenario(table: dict, source: str) -> None:
    if isinstance(table.get("robot"), str):
        Scenario.from_dict(table, source=source)
        return
    sc = Scenario.from_dict(table, source=source)
    robot = sc.setup.build(None)
    sc.setup.initial_state(robot)


@pytest.mark.parametrize(("file", "path"), cases("sim"))
def test_a_scenario_value_of_another_type_is_a_named_error(file, path):
    table = read_toml(file)
    for value in WRONG:
        try:
            load_scenario(replaced(table, path, value), str(file))
        except RavenError as exc:
            assert str(path[-1]) in str(exc) or str(path[0]) in str(exc), (path, value, str(exc))
        except Exception as exc:  # noqa: BLE001 - what the test is about
            pytest.fail(f"{file.name} {path} = {value!r}: raw {type(exc).__name__}: {exc}")


@pytest.mark.parametrize(("file", "path"), cases("controllers"))
def test_a_controller_value_of_another_type_is_a_named_error(file, path):
    table = read_toml(file)
    for value in WRONG:
        try:
            ControllerDefinition.from_dict(replaced(table, path, value), source=str(file))
        except RavenError as exc:
            assert str(path[-1]) in str(exc) or str(path[0]) in str(exc), (path, value, str(exc))
        except Exception as exc:  # noqa: BLE001 - what the test is about
            pytest.fail(f"{file.name} {path} = {value!r}: raw {type(exc).__name__}: {exc}")
