"""The jumping take-off end to end: summary keys and units, limits, outputs, atomicity."""

import dataclasses
import json
import math

import numpy as np
import pytest
from takeoff_keys import TAKEOFF_SUMMARY_KEYS  # tests/robots/raven/takeoff_keys.py

from raven_wbc.core.values import GRAVITY
from raven_wbc.experiments.run import run as run_scenario
from raven_wbc.experiments.run import write_outputs
from raven_wbc.experiments.summary import takeoff_instant
from raven_wbc.io import atomic_path, write_json_atomic

REQUIRED_KEYS = TAKEOFF_SUMMARY_KEYS


@pytest.fixture(scope="module")
def hqp_run():
    return run_scenario("jumping_takeoff", "hqp", verify=True)


@pytest.fixture(scope="module")
def nullspace_run():
    return run_scenario("jumping_takeoff", "nullspace")


def test_summary_has_the_documented_keys_and_consistent_units(hqp_run):
    s = hqp_run.summary.to_dict()
    assert REQUIRED_KEYS <= set(s) | set(s["metrics"]), REQUIRED_KEYS - set(s) - set(s["metrics"])
    json.dumps(s)  # JSON-ready
    assert isinstance(s["metrics"]["took_off"], bool)
    vx, vz = s["metrics"]["takeoff_velocity_mps"]
    assert s["metrics"]["takeoff_speed_mps"] == pytest.approx(math.hypot(vx, vz))
    m = hqp_run.robot.total_mass
    expected = (
        0.5 * m * s["metrics"]["takeoff_speed_mps"] ** 2
        + m * GRAVITY * s["metrics"]["takeoff_height_m"]
    )
    assert s["metrics"]["energy_out_J"] == pytest.approx(expected)
    assert s["metrics"]["efficiency"] == pytest.approx(
        s["metrics"]["energy_out_J"] / s["metrics"]["energy_in_J"]
    )
    assert set(s["metrics"]["max_joint_speed_degps"]) == {"hip", "ankle"}
    assert set(s["control_step_us"]) == {"min", "median", "p95"}
    kinds = {e["kind"] for e in s["events"]}
    assert "takeoff" in kinds and "liftoff" in kinds


def test_takeoff_state_matches_the_log(hqp_run):
    log, s = hqp_run.log, hqp_run.summary
    assert s.metrics.took_off
    i = int(np.searchsorted(log.t, s.metrics.takeoff_time_s))
    # The CoM velocity at the take-off instant lies between the logged neighbours.
    lo = np.minimum(log.com_velocity[i - 1], log.com_velocity[i])
    hi = np.maximum(log.com_velocity[i - 1], log.com_velocity[i])
    v = np.array([s.metrics.takeoff_velocity_mps[0], 0.0, s.metrics.takeoff_velocity_mps[1]])
    assert np.all(v >= lo - 1e-12) and np.all(v <= hi + 1e-12)
    # After the take-off instant no foot touches the ground for at least 20 ms.
    later = [e.time_s for e in log.events_of("touchdown") if e.time_s > s.metrics.takeoff_time_s]
    assert not later or min(later) - s.metrics.takeoff_time_s >= 0.02


def test_hqp_takeoff_respects_every_limit(hqp_run):
    s = hqp_run.summary
    robot = hqp_run.robot
    assert s.metrics.took_off
    assert abs(s.metrics.takeoff_pitch_rate_radps) <= 0.1
    assert s.torque_limit_excess_Nm == pytest.approx(0.0, abs=1e-9)
    assert s.min_normal_force_N >= 0.0
    assert s.max_friction_ratio <= s.friction_coefficient + 1e-9
    limit = math.degrees(robot.params.actuator.joint_speed_limit)
    assert max(s.metrics.max_joint_speed_degps.values()) <= limit
    diag = s.controller_diagnostics
    assert diag["max_eom_residual"] <= 1e-8
    assert diag["relaxed_ticks"] == 0


def test_hqp_takeoff_speed_within_two_percent_of_commanded(hqp_run):
    """From the paper's crouch the push reaches the commanded 2.5 m/s within every limit."""
    s = hqp_run.summary
    assert s.metrics.takeoff_speed_mps == pytest.approx(2.5, rel=0.02)
    assert abs(s.metrics.takeoff_pitch_rate_radps) <= 0.05
    assert s.torque_limit_excess_Nm == pytest.approx(0.0, abs=1e-9)
    assert s.metrics.joint_limit_excess_deg == pytest.approx(0.0, abs=1e-9)
    lift = min(v for v in s.metrics.feet_liftoff_s.values() if v is not None)
    assert not [e for e in hqp_run.log.events_of("slip") if e.time_s < lift]
    assert s.metrics.commanded_direction_deg == pytest.approx(30.0)
    assert abs(s.metrics.takeoff_direction_deg - s.metrics.commanded_direction_deg) < 5.0
    assert s.metrics.push_com_travel_m > 0.15


def test_nullspace_runs_and_reports_what_it_violates(nullspace_run):
    s = nullspace_run.summary
    diag = s.controller_diagnostics
    # Nothing is hidden: the cascade's own commanded contact forces are reported, and they
    # pull on the ground (negative normal force) or leave the friction cone.
    assert "commanded_min_normal_force_N" in diag
    assert "consistency_gap_max" in diag and diag["consistency_gap_max"] > 1.0
    assert (
        diag["commanded_min_normal_force_N"] < 0.0
        or diag["commanded_max_friction_ratio"] > s.friction_coefficient
    )
    assert len(nullspace_run.log) > 100


def test_takeoff_instant_ignores_bounces():
    class FakeLog:
        phase_names = ("FLAT", "PIVOT", "TIP", "FLIGHT", "FLIGHT_STOP")

        def __init__(self, events, start="FLAT"):
            self._events = events
            self.phase_codes = np.array([[self.phase_names.index(start)]])

        def __len__(self):
            return 1

        @property
        def events(self):
            return self._events

        def events_of(self, kind):
            return [e for e in self._events if e.kind == kind]

    class E:
        def __init__(self, t, kind):
            self.time_s, self.kind = t, kind

    log = FakeLog([E(0.10, "takeoff"), E(0.105, "touchdown"), E(0.2, "takeoff")])
    assert takeoff_instant(log, 0.02) == 0.2
    assert takeoff_instant(log, 0.001) == 0.10
    assert takeoff_instant(FakeLog([E(0.1, "touchdown")]), 0.02) is None
    # starting in the air, a bounce after the landing is no take-off
    bounced = [E(0.1, "touchdown"), E(0.12, "takeoff"), E(0.2, "touchdown")]
    assert takeoff_instant(FakeLog(bounced, start="FLIGHT"), 0.02) is None
    assert takeoff_instant(FakeLog(bounced, start="FLAT"), 0.02) == 0.12
    # a toe-stop impact lifts the tip as it crosses the ground again, in one step: the
    # touchdown's crossing time within the step comes before the lift-off's, yet it follows
    same_step = [E(0.2015, "takeoff"), E(0.20148, "touchdown"), E(0.2218, "takeoff")]
    assert takeoff_instant(FakeLog(same_step), 0.02) == 0.2218


def test_a_run_that_does_not_take_off_reports_no_takeoff_quantities():
    """The shipped passive drop starts in the air and lands: no take-off, no speed, no
    efficiency, and the summary says why (it used to report a take-off at the last
    bounce and an efficiency of -0.18)."""
    s = run_scenario("passive_drop", "hold").summary.to_dict()
    assert s["metrics"]["took_off"] is False
    assert "started in the air" in s["metrics"]["no_takeoff_reason"]
    for key in (
        "takeoff_time_s",
        "takeoff_speed_mps",
        "takeoff_velocity_mps",
        "takeoff_pitch_rate_radps",
        "takeoff_height_m",
        "energy_out_J",
        "efficiency",
        "average_acceleration_mps2",
    ):
        assert s["metrics"][key] is None, key
    m = s["metrics"]
    assert m["energy_in_J"] >= 0.0 and m["min_normal_force_N"] > 0.0  # whole-run figures


def test_write_outputs_writes_every_file(hqp_run, tmp_path):
    paths = write_outputs(hqp_run, tmp_path / "o", html=False)
    assert set(paths) == {"log", "plot", "summary"}
    for path in paths.values():
        assert path.is_file() and path.stat().st_size > 100
    data = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert data["metrics"]["takeoff_speed_mps"] == pytest.approx(
        hqp_run.summary.metrics.takeoff_speed_mps
    )
    assert not list((tmp_path / "o").glob("*.part"))


def test_takeoff_animation_plays_ten_times_slower_unless_asked(hqp_run, tmp_path):
    """A take-off's push lasts 0.14 s: its animation plays x10 slow by default."""
    paths = write_outputs(hqp_run, tmp_path / "slow", plots=False)
    page = paths["animation"].read_text()
    assert "(x10 slow motion)</title>" in page and "500 per simulated second" in page
    paths = write_outputs(hqp_run, tmp_path / "real", plots=False, slow_motion=1.0)
    assert "played in real time" in paths["animation"].read_text()


def test_interrupted_output_leaves_no_partial_summary(hqp_run, tmp_path, monkeypatch):
    import raven_wbc.robots.raven.plots

    def boom(*args, **kwargs):
        raise RuntimeError("interrupted")

    monkeypatch.setattr(raven_wbc.robots.raven.plots, "plot_takeoff", boom)
    with pytest.raises(RuntimeError):
        write_outputs(hqp_run, tmp_path / "o", html=False)
    assert not (tmp_path / "o" / "summary.json").exists()
    assert not list((tmp_path / "o").glob("*.part"))


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path):
    target = tmp_path / "summary.json"
    write_json_atomic(target, {"old": 1})
    with pytest.raises(ZeroDivisionError):
        with atomic_path(target) as tmp:
            tmp.write_text('{"new": ')
            1 / 0  # noqa: B018 - the interruption
    assert json.loads(target.read_text()) == {"old": 1}
    assert not list(tmp_path.glob("*.part"))
    assert oct(target.stat().st_mode & 0o777) == "0o644"


def test_summary_says_which_tasks_gave_way(hqp_run):
    """With a foot on the ground the planar robot moves with 3 degrees of freedom and 2 motors:
    the HQP holds pitch (top) and, mostly, the push along d; the cross-track task below them
    has no freedom left and gives way on every contact tick, and the summary says so."""
    residuals = hqp_run.summary.task_residuals
    assert set(residuals) == {"pitch", "along", "cross", "posture"}
    assert residuals["pitch"]["gave_way_share"] == 0.0
    assert residuals["along"]["gave_way_share"] < 0.5
    assert residuals["cross"]["gave_way_share"] > 0.9


def test_log_every_thins_the_file_not_the_summary(hqp_run, tmp_path):
    """[sim] log_every = 10 gives the summary of every step (it used to report the min
    normal force and the friction ratio of the thinned log) and saves one row in ten."""
    from dataclasses import replace

    from raven_wbc.experiments.scenario import Scenario
    from raven_wbc.sim.log import SimLog

    sc = Scenario.load("jumping_takeoff")
    thinned = replace(sc, settings=replace(sc.settings, log_every=10))
    run = run_scenario(thinned, "hqp")
    a, b = hqp_run.summary.metrics, run.summary.metrics
    for key in ("min_normal_force_N", "max_friction_ratio", "takeoff_speed_mps", "energy_in_J"):
        assert getattr(b, key) == pytest.approx(getattr(a, key), rel=1e-9, abs=1e-12), key
    path = write_outputs(run, tmp_path / "thin", html=False, plots=False)["log"]
    saved = SimLog.load(path)
    assert len(saved) == pytest.approx(len(run.log) / 10, abs=2)
    assert saved.t[-1] == run.log.t[-1]


def test_a_push_longer_than_the_leg_can_travel_is_refused_before_the_run():
    """The hip reaches 0.197 m along 30 deg from the crouch before the leg is straight; a
    push planned over more would ask an acceleration the stroke cannot give."""
    from raven_wbc.config import read_toml
    from raven_wbc.exceptions import ConfigError
    from raven_wbc.experiments.run import run
    from raven_wbc.experiments.scenario import Scenario
    from raven_wbc.resources import resolve

    table = read_toml(resolve("sim", "jumping_takeoff"))
    table["takeoff"]["push_distance_m"] = 0.25
    with pytest.raises(ConfigError, match=r"\[takeoff\] push_distance_m 0.25 .* 0.197 m"):
        Scenario.from_dict(table, source="test")  # at load: the start is known there
    hop = read_toml(resolve("sim", "height_jump"))
    hop["hop"]["push_distance_m"] = 0.3
    with pytest.raises(ConfigError, match=r"\[hop\] push_distance_m 0.3 exceeds"):
        Scenario.from_dict(hop, source="test")
    # A scenario object built without the load's checks still fails before the run.
    good = Scenario.from_dict(read_toml(resolve("sim", "jumping_takeoff")), source="test")
    spec = dataclasses.replace(good.spec, push_distance=0.25)
    with pytest.raises(ConfigError, match=r"the hip reaches 0.197 m"):
        run(dataclasses.replace(good, spec=spec))


def test_a_sweep_over_the_push_distance_refuses_a_value_beyond_the_stroke(tmp_path):
    """Every value of a sweep loads before any run, and the load now checks the push against
    the start: 0.5 m is refused, naming the parameter, before the folder is made."""
    from raven_wbc.exceptions import ConfigError
    from raven_wbc.experiments.sweep import SweepDefinition

    path = tmp_path / "sweep.toml"
    path.write_text(
        'name = "push"\nscenario = "jumping_takeoff"\n[design]\nkind = "grid"\n'
        '[[parameter]]\npath = "scenario.takeoff.push_distance_m"\nvalues = [0.15, 0.5]\n'
    )
    with pytest.raises(ConfigError, match=r"push_distance_m = 0.5 makes .* 0.197 m"):
        SweepDefinition.load(path)
