"""SimLog files: .npz round trip, CSV, malformed files, atomic saves."""

from __future__ import annotations

import json

import numpy as np
import pytest

from raven_wbc import SimulationError, initial_contact
from raven_wbc.controllers import JointHold
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.sim import Event, SimLog, SimSettings, Simulator
from raven_wbc.sim.log import SERIES


@pytest.fixture(scope="module")
def log() -> SimLog:
    """A short drop with a touchdown (events, contact forces, phases all non-trivial)."""
    robot = load_raven("planar")
    q0 = robot.q0.copy()
    q0[1] += 0.005
    v0 = robot.velocity(q0, 0.1, -0.5, 0.0, 0.0, 0.0, 0.0)
    settings = SimSettings(dt=5e-4, control_period=1e-3, duration=0.05)
    out = Simulator(robot, settings, controller=JointHold(robot, 20.0, 0.05)).run(
        q0, v0, initial_contact(robot, q0, "FLIGHT")
    )
    assert out.events_of("touchdown") and np.abs(out.contact_forces).max() > 0.1
    return out


def assert_same_log(a: SimLog, b: SimLog) -> None:
    for name in SERIES:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape and x.dtype == y.dtype, name
        assert np.array_equal(x, y), name
    assert a.events == b.events
    assert a.phase_names == b.phase_names
    assert a.meta == b.meta


def test_npz_round_trip_is_exact(log, tmp_path):
    path = log.save(tmp_path / "run.npz")
    assert path == tmp_path / "run.npz" and path.is_file()
    back = SimLog.load(path)
    assert_same_log(log, back)
    assert [e.kind for e in back.events] == [e.kind for e in log.events]
    assert all(isinstance(e, Event) for e in back.events)
    np.testing.assert_array_equal(back.total_energy, log.total_energy)
    assert back.phases() == log.phases()
    # numpy.load alone reads it (the documented one-liner), events as JSON.
    with np.load(path) as raw:
        np.testing.assert_array_equal(raw["q"], log.q)
        events = json.loads(str(raw["events_json"]))
    assert events[0]["kind"] == log.events[0].kind
    assert events[0]["time_s"] == log.events[0].time_s


def test_csv_has_a_header_and_one_row_per_step(log, tmp_path):
    path = log.to_csv(tmp_path / "run.csv")
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    assert len(lines) == len(log) + 1
    assert header[:3] == ["t", "q_0", "q_1"] and "contact_forces_6" in header
    energies = ["kinetic_energy", "potential_energy", "spring_energy", "power_external"]
    points = [f"{p}_world_{a}" for p in log.point_force_names for a in "xyz"]
    assert log.point_force_names == ("thrust", "wing", "tail", "legs")  # RAVEN's force model
    assert header[-16:] == energies + points
    width = 1 + 3 * 6 + 2 * 2 + 7 + 3 + 3 + 4 + 12
    assert len(header) == width
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    assert table.shape == (len(log), width)
    np.testing.assert_allclose(table[:, 0], log.t, rtol=1e-9, atol=1e-12)
    column = header.index("contact_forces_5")
    np.testing.assert_allclose(table[:, column], log.contact_forces[:, 5], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(
        table[:, header.index("kinetic_energy")], log.kinetic_energy, rtol=1e-9, atol=1e-15
    )


def test_loading_a_file_that_is_not_a_log_raises(tmp_path):
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(SimulationError, match="is not a raven_wbc log: missing"):
        SimLog.load(tmp_path / "other.npz")
    with pytest.raises(SimulationError, match="not found"):
        SimLog.load(tmp_path / "missing.npz")


@pytest.mark.parametrize("case", ["garbage", "truncated", "no-events"])
def test_loading_a_corrupt_log_raises_simulation_error(log, tmp_path, case):
    path = tmp_path / "bad.npz"
    if case == "garbage":
        path.write_text("this is not an npz archive\n")
    elif case == "truncated":
        good = log.save(tmp_path / "good.npz")
        path.write_bytes(good.read_bytes()[:300])
    else:
        arrays = {name: getattr(log, name) for name in SERIES}
        np.savez(path, **arrays)  # the series without events_json / meta_json / phase_names
    with pytest.raises(SimulationError, match="bad.npz"):
        SimLog.load(path)


def test_save_is_atomic(log, tmp_path, monkeypatch):
    """A failure in the middle of np.savez_compressed leaves no file, no partial file, and an
    existing file untouched."""
    target = tmp_path / "run.npz"

    def half_write(stream, **arrays):
        stream.write(b"PK\x03\x04 half an archive")
        raise OSError("disk full (simulated)")

    # 1. No previous file: nothing at all is left behind.
    monkeypatch.setattr(np, "savez_compressed", half_write)
    with pytest.raises(OSError, match="disk full"):
        log.save(target)
    assert list(tmp_path.iterdir()) == []
    monkeypatch.undo()
    # 2. A previous file stays byte-identical and loadable.
    log.save(target)
    before = target.read_bytes()
    monkeypatch.setattr(np, "savez_compressed", half_write)
    with pytest.raises(OSError, match="disk full"):
        log.save(target)
    monkeypatch.undo()
    assert [p.name for p in tmp_path.iterdir()] == ["run.npz"]
    assert target.read_bytes() == before
    assert_same_log(log, SimLog.load(target))


def test_csv_write_is_atomic(log, tmp_path, monkeypatch):
    import raven_wbc.io as rio

    target = tmp_path / "run.csv"
    log.to_csv(target)
    before = target.read_text()

    def failing_fsync(fd):
        raise OSError("I/O error (simulated)")

    monkeypatch.setattr(rio.os, "fsync", failing_fsync)
    with pytest.raises(OSError, match="simulated"):
        log.to_csv(target)
    monkeypatch.undo()
    assert [p.name for p in tmp_path.iterdir()] == ["run.csv"]
    assert target.read_text() == before


def test_a_thinned_log_is_not_thinned_again_when_saved_again(tmp_path):
    import dataclasses

    from raven_wbc.experiments.run import run as run_scenario
    from raven_wbc.experiments.scenario import Scenario

    sc = Scenario.load("passive_drop")
    sc = dataclasses.replace(sc, settings=dataclasses.replace(sc.settings, log_every=10))
    log = run_scenario(sc, "hold").log
    first = SimLog.load(log.save(tmp_path / "a.npz"))
    second = SimLog.load(first.save(tmp_path / "b.npz"))
    assert len(second) == len(first) == pytest.approx(len(log) / 10, abs=2)
    assert first.meta["saved_every"] == 10


def test_energy_in_is_the_running_integral_of_the_power_drawn():
    """On a run: it starts at 0, each step adds that step's power times its length, and
    the last value is the summary's energy drawn."""
    from raven_wbc.experiments.run import run

    result = run("passive_drop")
    log = result.log
    np.testing.assert_allclose(log.power_in, log.power_legs + log.power_external)
    assert log.energy_in[0] == 0.0
    assert log.energy_in[-1] == pytest.approx(result.summary.energy_in_J, rel=1e-12)
    steps = np.diff(log.energy_in)
    np.testing.assert_allclose(steps, log.power_in[1:] * np.diff(log.t), rtol=1e-9, atol=1e-15)
