"""Sweeps: designs, parameter paths, one row per run, local pool = Dask, resume, failures."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from raven_wbc.exceptions import ConfigError, OutputError
from raven_wbc.experiments.sweep import (
    ResultStore,
    SweepDefinition,
    apply_case,
    jobs,
    run_sweep,
)

MINI = """\
name = "mini"
scenario = "solo12_stand"
[design]
kind = "grid"
[[parameter]]
path = "scenario.sim.duration_s"
values = [0.05, 0.1, 0.15]
[[parameter]]
path = "controller.tasks.com.kp"
values = [100.0, 400.0]
"""
TIMING = ("wall_s", "control_step_us.")
ONE_PAIR_FAILS = MINI.replace(
    'path = "scenario.sim.duration_s"\nvalues = [0.05, 0.1, 0.15]',
    'path = "scenario.sim.dt"\nvalues = [5e-4, 1e-3]',
).replace(
    'path = "controller.tasks.com.kp"\nvalues = [100.0, 400.0]',
    'path = "scenario.sim.control_period"\nvalues = [1e-3, 1.5e-3]',
)
"""A grid whose values each load in the first run, but whose (1 ms, 1.5 ms) pair does not:
the control period is no whole multiple of the step."""


def definition(tmp_path: Path, text: str = MINI) -> SweepDefinition:
    path = tmp_path / "sweep.toml"
    path.write_text(text)
    return SweepDefinition.load(path)


def comparable(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if not k.startswith(TIMING)} for r in rows]


def test_a_grid_is_the_product_of_its_values_and_paths_reach_their_tables(tmp_path):
    d = definition(tmp_path)
    cases = list(d.cases())
    assert len(cases) == 6 and cases[0] == {
        "scenario.sim.duration_s": 0.05,
        "controller.tasks.com.kp": 100.0,
    }
    scenario, controller = apply_case(d, cases[-1])
    assert scenario["sim"]["duration_s"] == 0.15
    assert next(t for t in controller["tasks"] if t["name"] == "com")["kp"] == 400.0
    assert len({j.run_id for j in jobs(d)}) == 6  # one id per run


def test_the_local_pool_and_a_dask_cluster_give_the_same_rows(tmp_path):
    d = definition(tmp_path)
    local = run_sweep(d, tmp_path / "local", workers=2)
    dask = run_sweep(d, tmp_path / "dask", workers=2, dask="local:2")
    assert len(local.rows) == 6 and local.ran == 6 and not local.failed
    assert comparable(local.rows) == comparable(dask.rows)
    assert local.rows[0]["metrics.max_com_deviation_m"] < 1e-6
    assert {r["param:scenario.sim.duration_s"] for r in local.rows} == {0.05, 0.1, 0.15}
    again = run_sweep(d, tmp_path / "local", workers=2)  # everything already done
    assert (
        again.ran == 0 and again.skipped == 6 and comparable(again.rows) == comparable(local.rows)
    )


def test_a_killed_sweep_resumes_without_redoing_its_rows(tmp_path):
    d = definition(tmp_path, MINI.replace("[0.05, 0.1, 0.15]", "[0.3, 0.4, 0.5]"))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "raven_wbc.cli",
            "sweep",
            str(d.source),
            "--out",
            str(out),
            "--quiet",
        ],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    rows = out / "rows"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list(rows.glob("part-*.parquet")):
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its workers, mid-run
    proc.wait()
    before = {p.name: p.read_bytes() for p in rows.glob("part-*.parquet")}
    done = len(ResultStore(out, d).read())
    assert 1 <= done < 6, "the sweep should have been killed part-way"
    result = run_sweep(d, out)
    assert result.skipped == done and result.ran == 6 - done
    assert sorted(r["index"] for r in result.rows) == list(range(6))  # no duplicate
    for name, data in before.items():  # the first run's rows are untouched
        assert (rows / name).read_bytes() == data


def test_a_run_that_raises_is_a_failed_row_not_a_stopped_sweep(tmp_path):
    """Each value loads in the first run (checked at load), but one pair does not: the
    control period 1.5 ms is no whole multiple of the 1 ms step."""
    result = run_sweep(definition(tmp_path, ONE_PAIR_FAILS), tmp_path / "out")
    statuses = sorted(r["status"] for r in result.rows)
    assert statuses == ["failed", "ok", "ok", "ok"]
    assert all("multiple of dt" in r["error"] for r in result.failed)


def test_every_value_is_checked_before_the_sweep_runs(tmp_path):
    """A bad value that is not the first run's is refused at load, naming it (it used to
    start the sweep and end as a failed row)."""
    with pytest.raises(ConfigError, match=r"scenario.sim.dt = 0.5 makes a run's inputs invalid"):
        definition(
            tmp_path,
            MINI.replace(
                'path = "scenario.sim.duration_s"\nvalues = [0.05, 0.1, 0.15]',
                'path = "scenario.sim.dt"\nvalues = [5e-4, 0.5]',
            ),
        )
    with pytest.raises(ConfigError, match="controller.tasks.com.kp = 'x'"):
        definition(tmp_path, MINI.replace("values = [100.0, 400.0]", 'values = [100.0, "x"]'))


@pytest.mark.parametrize(
    "change, word",
    [
        (("values = [100.0, 400.0]", "low = 1.0\nhigh = 2.0\nsteps = 1000000000"), "steps"),
        (('x = "P"', 'x = ["scenario.sim.duration_s"]'), r"\[plot\] x must be"),
    ],
)
def test_sizes_and_plot_types_are_checked(tmp_path, change, word):
    text = MINI + '[plot]\nx = "P"\n' if 'x = "P"' in change[0] else MINI
    with pytest.raises(ConfigError, match=word):
        definition(tmp_path, text.replace(*change))


def test_an_element_of_a_robot_parameter_is_checked_before_an_op_reads_it(tmp_path):
    base = MINI.replace('scenario = "solo12_stand"', 'scenario = "jumping_takeoff"').replace(
        'path = "controller.tasks.com.kp"\nvalues = [100.0, 400.0]',
        'path = "robot.body.com_from_hip[PATH]"\nvalues = [1.0, 1.1]\nop = "scale"',
    )
    for index, word in (("7", r"elements: \[0\] to \[2\]"), ("x", "no such element")):
        with pytest.raises(ConfigError, match=word):
            definition(tmp_path, base.replace("PATH", index))
    with pytest.raises(ConfigError, match="a single value"):
        definition(tmp_path, base.replace("body.com_from_hip[PATH]", "body.mass[0]"))


def test_a_bad_dask_address_leaves_no_folder(tmp_path):
    for address in ("bogus value", "local:0", "local:x"):
        with pytest.raises(ConfigError, match="dask"):
            run_sweep(definition(tmp_path), tmp_path / "out", dask=address)
        assert not (tmp_path / "out").exists()


def test_an_unknown_path_lists_the_valid_ones(tmp_path):
    with pytest.raises(ConfigError) as err:
        definition(tmp_path, MINI.replace("controller.tasks.com.kp", "controller.tasks.cm.kp"))
    message = str(err.value)
    assert "controller.tasks.cm.kp" in message and "controller.tasks.com.kp" in message
    with pytest.raises(ConfigError, match="robot.actuator.gear_ratio"):  # RAVEN's parameters
        definition(
            tmp_path,
            MINI.replace('scenario = "solo12_stand"', 'scenario = "jumping_takeoff"').replace(
                "controller.tasks.com.kp", "robot.actuator.gear_rati"
            ),
        )


@pytest.mark.parametrize(
    "change, word",
    [
        (('kind = "grid"', 'kind = "sobol"'), "sobol"),
        (('path = "scenario.sim.duration_s"', 'path = "world.gravity"'), "path must start"),
        (("values = [100.0, 400.0]", "values = 5"), "values must be a list"),
        (('kind = "grid"', 'kind = "random"\nruns = -1'), "runs"),
        (("values = [100.0, 400.0]", "low = 1.0"), "low <= high"),
    ],
)
def test_bad_sweep_definitions(tmp_path, change, word):
    with pytest.raises(ConfigError, match=word):
        definition(tmp_path, MINI.replace(*change))


def test_random_designs_draw_in_declaration_order_and_lhs_fills_every_stratum():
    robustness = SweepDefinition.load("robustness")
    first = next(robustness.cases())
    rng = np.random.default_rng([0, 0])
    assert first["truth.body.mass"] == rng.uniform(0.8, 1.2)
    assert first["truth.body.com_from_hip[0]"] == rng.uniform(-0.01, 0.01)
    assert first["truth.body.com_from_hip[2]"] == rng.uniform(-0.01, 0.01)
    assert first["truth.friction"] == rng.uniform(0.3, 1.0)
    assert first["scenario.thrust.throttle"] == (0.9 if rng.random() < 0.5 else 0.0)
    scenario, _ = apply_case(robustness, first)
    assert scenario["contact"]["friction"] == scenario["truth"]["friction"]  # told the truth
    assert scenario["truth"]["params"]["body.mass"] == pytest.approx(0.5 * first["truth.body.mass"])
    lhs = SweepDefinition.from_dict(
        {
            "name": "lhs",
            "scenario": "solo12_stand",
            "design": {"kind": "lhs", "runs": 8, "seed": 1},
            "parameter": [{"path": "scenario.sim.duration_s", "low": 0.1, "high": 0.9}],
        }
    )
    values = sorted(c["scenario.sim.duration_s"] for c in lhs.cases())
    strata = [int((v - 0.1) / 0.1) for v in values]
    assert strata == list(range(8))  # one run in each eighth of the range


def test_a_folder_with_other_files_or_another_sweep_is_refused(tmp_path):
    d = definition(tmp_path)
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="other files"):
        ResultStore(other, d).prepare()
    out = tmp_path / "sweep"
    ResultStore(out, d).prepare()
    changed = definition(tmp_path, MINI.replace("400.0", "300.0"))
    with pytest.raises(OutputError, match="another sweep definition"):
        ResultStore(out, changed).prepare()


def test_the_shipped_studies_load():
    for name, runs in (("gear_ratio", 12), ("springs", 12), ("robustness", 100)):
        d = SweepDefinition.load(name)
        assert len(jobs(d)) == runs
    assert SweepDefinition.load("robustness", runs=7).runs == 7


def test_a_worker_builds_a_setups_robot_once_and_reuses_it():
    from raven_wbc.experiments.scenario import RobotCache, Scenario

    cache = RobotCache()
    setup = Scenario.load("solo12_stand").setup
    first = cache(setup, None)
    assert cache(setup, None) is first  # the same setup: the same robot
    assert cache(setup, 0.5) is not first  # another friction: another robot
    same_value = Scenario.load("solo12_stand").setup  # an equal setup from another load
    assert cache(same_value, None) is first


def test_ops_start_from_the_runs_own_values_and_truth_scalars_only_set(tmp_path):
    text = (
        'name = "ops"\nscenario = "jumping_takeoff"\n[design]\nkind = "grid"\n'
        '[[parameter]]\npath = "robot.body.mass"\nvalues = [1.0]\n'
        '[[parameter]]\npath = "truth.body.mass"\nop = "scale"\nvalues = [1.1]\n'
    )
    d = definition(tmp_path, text)
    scenario, controller = apply_case(d, next(d.cases()))
    assert scenario["robot"]["params"]["body.mass"] == 1.0
    assert scenario["truth"]["params"]["body.mass"] == pytest.approx(1.1)  # 10 % of 1.0
    assert controller["name"] == "hqp"  # the scenario's own definition
    bad = text.replace(
        'path = "truth.body.mass"\nop = "scale"', 'path = "truth.friction"\nop = "scale"'
    )
    with pytest.raises(ConfigError, match="use set"):
        definition(tmp_path, bad)


@pytest.mark.parametrize(
    "kwargs, word",
    [({"workers": 0}, "workers"), ({"dask": "local:0"}, "N >= 1"), ({"dask": "nonsense"}, "Dask")],
)
def test_bad_executors_are_config_errors(tmp_path, kwargs, word):
    with pytest.raises(ConfigError, match=word):
        run_sweep(definition(tmp_path), tmp_path / "out", **kwargs)


def test_more_bad_definitions_are_refused_at_load(tmp_path):
    seed_grid = MINI + '[[parameter]]\npath = "truth.noise_seed"\nkind = "seed"\n'
    with pytest.raises(ConfigError, match="seed parameter"):
        definition(tmp_path, seed_grid)
    with pytest.raises(ConfigError, match=r"\[plot\] x must be a swept"):
        definition(tmp_path, MINI + '[plot]\nx = "scenario.sim.dt"\ny = ["a"]\n')
    with pytest.raises(ConfigError, match=r"\[plot\] y"):
        definition(tmp_path, MINI + "[plot]\ny = 5\n")
    with pytest.raises(ConfigError, match="first run's inputs"):
        definition(tmp_path, MINI.replace("values = [0.05, 0.1, 0.15]", 'values = ["long"]'))
    with pytest.raises(OutputError, match="under the file"):
        (tmp_path / "afile").write_text("x")
        run_sweep(definition(tmp_path), tmp_path / "afile" / "sub")


def test_failed_rows_are_retried_and_a_random_sweep_can_grow(tmp_path):
    out = tmp_path / "out"
    first = run_sweep(definition(tmp_path, ONE_PAIR_FAILS), out)
    again = run_sweep(definition(tmp_path, ONE_PAIR_FAILS), out)
    assert len(first.failed) == 1 and again.ran == 1 and len(again.rows) == 4  # no duplicates
    grow = (
        'name = "grow"\nscenario = "solo12_stand"\n[design]\nkind = "random"\nruns = 2\n'
        '[[parameter]]\npath = "scenario.sim.duration_s"\nlow = 0.02\nhigh = 0.05\n'
    )
    path = tmp_path / "grow.toml"
    path.write_text(grow)
    run_sweep(SweepDefinition.load(path), tmp_path / "grow")
    more = run_sweep(SweepDefinition.load(path, runs=3), tmp_path / "grow")
    assert more.skipped == 2 and more.ran == 1 and len(more.rows) == 3


def test_mixed_parameter_values_keep_one_column_type(tmp_path):
    text = (
        'name = "mixed"\nscenario = "jumping_takeoff_3d"\n[design]\nkind = "grid"\n'
        '[[parameter]]\npath = "scenario.contact.ground_height"\nvalues = [[0.01, 0.0], 0.0]\n'
        '[[parameter]]\npath = "scenario.sim.duration_s"\nvalues = [0.02]\n'
    )
    result = run_sweep(definition(tmp_path, text), tmp_path / "out", chunk=1)
    cells = [r["param:scenario.contact.ground_height"] for r in result.rows]
    assert cells == ["[0.01, 0.0]", "0.0"] and len(result.rows) == 2


def test_two_processes_cannot_write_one_sweep(tmp_path):
    from raven_wbc.io import OutputLock

    out = tmp_path / "out"
    with OutputLock(out, check=False), pytest.raises(OutputError, match="another run"):
        run_sweep(definition(tmp_path), out)


def test_runs_for_a_grid_and_a_seed_on_another_path_are_refused(tmp_path):
    path = tmp_path / "sweep.toml"
    path.write_text(MINI)
    with pytest.raises(ConfigError, match="given for a grid"):
        SweepDefinition.load(path, runs=3)  # a grid's runs are its values' product
    with pytest.raises(ConfigError, match="given for a grid"):
        definition(tmp_path, MINI.replace('kind = "grid"', 'kind = "grid"\nruns = 50'))
    seeded = (
        MINI.replace('kind = "grid"', 'kind = "random"\nruns = 2').replace(
            "values = [0.05, 0.1, 0.15]", "low = 0.05\nhigh = 0.1"
        )
        + '[[parameter]]\npath = "scenario.sim.dt"\nkind = "seed"\n'
    )
    with pytest.raises(ConfigError, match="for a seed's path"):
        definition(tmp_path, seeded)


def test_an_unreachable_scheduler_leaves_no_folder(tmp_path, monkeypatch):
    """A well-formed address with no scheduler behind it (a closed local port) is refused
    before the folder is created: the workers are reached first (tried for 1 s here)."""
    import socket

    import raven_wbc.experiments.sweep as sweep

    monkeypatch.setattr(sweep, "SCHEDULER_TIMEOUT_S", 1.0)
    with socket.socket() as probe:  # a port nothing listens on once it is closed
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    with pytest.raises(ConfigError, match="cannot reach the Dask scheduler"):
        run_sweep(definition(tmp_path), tmp_path / "out", dask=f"tcp://127.0.0.1:{port}")
    assert not (tmp_path / "out").exists()
