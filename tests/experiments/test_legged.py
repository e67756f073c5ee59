"""Legged scenarios: solo12 jump and stance, talos_legs push recovery.

Each shipped scenario is simulated once (module fixtures) and its log checked against
physics: a synchronous four-foot take-off at the asked speed, a ballistic flight, a landing,
Coulomb friction and unilateral contact in every step, torques inside the envelope, the CoM's
return after a push, and the momentum balance against the logged forces.

The controller's own commands are recorded by a wrapper patched in for the runs, that adds
the commanded contact forces and their row layout to each tick's info (the package's
RecordingController keeps only ``command.info``).
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack

import raven_wbc.experiments.run as pipeline
from raven_wbc.controllers.definition import ControllerDefinition
from raven_wbc.core.contact import contact_constraints
from raven_wbc.core.dynamics import compute_terms
from raven_wbc.exceptions import ConfigError, RavenError
from raven_wbc.experiments.run import RecordingController, write_outputs
from raven_wbc.experiments.run import Run as LeggedRun
from raven_wbc.experiments.run import run as run_scenario
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.io import RUN_MARKER
from raven_wbc.sim.log import SimLog

G = 9.81
FLIGHT_PHASES = ("FLIGHT", "FLIGHT_STOP")
SHIPPED = ("solo12_jump", "solo12_stand", "talos_legs_push")


class CommandRecorder(RecordingController):
    """RecordingController that also keeps each tick's commanded forces and their rows."""

    def __init__(self, controller) -> None:
        super().__init__(controller)
        self._data = controller.robot.model.createData()

    def compute(self, state, t):
        command = super().compute(state, t)
        ctrl = self.controller
        plan = ctrl.reference.contact_plan(t, state)
        contact = state.contact if plan is None else plan
        compute_terms(ctrl.robot, self._data, state.q, state.v)
        cons = contact_constraints(ctrl.robot, self._data, state.q, state.v, contact, ctrl.mu)
        command.info.update(
            test_tau=command.tau.copy(),
            test_forces=command.forces.copy(),
            test_kinds=cons.kinds,
            test_pyramid=cons.friction,
            test_mu=ctrl.mu,  # the coefficient it plans with (friction_scale x mu)
            test_phase=getattr(ctrl.reference, "phase", None),
        )
        return command


def simulate(name: str) -> LeggedRun:
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(pipeline, "RecordingController", CommandRecorder)
        return run_scenario(name, verify=True)


@pytest.fixture(scope="module")
def jump() -> LeggedRun:
    return simulate("solo12_jump")


@pytest.fixture(scope="module")
def stand() -> LeggedRun:
    return simulate("solo12_stand")


@pytest.fixture(scope="module")
def talos() -> LeggedRun:
    return simulate("talos_legs_push")


@pytest.fixture(params=SHIPPED)
def any_run(request, jump, stand, talos) -> LeggedRun:
    return {"solo12_jump": jump, "solo12_stand": stand, "talos_legs_push": talos}[request.param]


def forces_by_foot(run: LeggedRun) -> np.ndarray:
    """log.contact_forces as (N, n_feet, 7)."""
    return run.log.contact_forces.reshape(len(run.log), len(run.robot.feet), 7)


def dt_of(run: LeggedRun) -> float:
    return float(run.log.meta["dt"])


def on_ground(run: LeggedRun) -> np.ndarray:
    """(N, n_feet): the foot has a point on the ground."""
    flight = [run.log.phase_names.index(p) for p in FLIGHT_PHASES]
    return ~np.isin(run.log.phase_codes, flight)


def foot_position(run: LeggedRun, q: np.ndarray, foot: int) -> np.ndarray:
    data = run.robot.model.createData()
    pin.framesForwardKinematics(run.robot.model, data, q)
    return data.oMf[run.robot.feet[foot].points[0][1]].translation.copy()


# ---------------------------------------------------------------------- solo12 jump
def test_jump_all_feet_leave_together(jump: LeggedRun) -> None:
    log, s = jump.log, jump.summary.metrics
    assert s.takeoff_time_s is not None and 0.15 < s.takeoff_time_s < 0.4
    # recomputed from the events: each foot's lift-off into FLIGHT before the take-off
    offs = {
        e.foot: e.time_s
        for e in log.events
        if e.kind == "liftoff" and e.phase_after == "FLIGHT" and e.time_s <= s.takeoff_time_s
    }
    assert set(offs) == {"FL", "FR", "HL", "HR"}
    assert max(offs.values()) - min(offs.values()) < 1e-3
    assert max(offs.values()) == pytest.approx(s.takeoff_time_s, abs=1e-12)
    assert s.feet_liftoff_s == pytest.approx(offs, abs=1e-12)
    assert s.liftoff_spread_s is not None and s.liftoff_spread_s < 1e-3
    # before the take-off every foot is down, just after it none is
    i = int(np.searchsorted(log.t, s.takeoff_time_s))
    ground = on_ground(jump)
    assert ground[: i - 1].all()
    assert not ground[i + 1].any()
    assert len(log.events_of("takeoff")) == 1


def test_jump_take_off_speed(jump: LeggedRun) -> None:
    s = jump.summary.metrics
    v = np.asarray(s.takeoff_com_velocity_mps)
    assert v[2] == pytest.approx(jump.scenario.spec.speed, rel=0.05)
    assert np.hypot(v[0], v[1]) < 0.01  # straight up
    i = int(np.searchsorted(jump.log.t, s.takeoff_time_s))
    np.testing.assert_allclose(jump.log.com_velocity[i], v, atol=1e-12)


def test_jump_flight_is_ballistic(jump: LeggedRun) -> None:
    log, s = jump.log, jump.summary.metrics
    t_off = s.takeoff_time_s
    t_down = min(e.time_s for e in log.events_of("touchdown"))
    i, j = int(np.searchsorted(log.t, t_off)) + 1, int(np.searchsorted(log.t, t_down)) - 1
    assert j - i > 50
    dt = dt_of(jump)
    acc = np.diff(log.com_velocity[i : j + 1], axis=0) / dt
    # the CoM falls at g; semi-implicit Euler on q, v (not on the CoM) leaves an O(dt) error
    # while the legs swing back to their posture (measured 0.013 m/s^2 at dt = 0.5 ms)
    np.testing.assert_allclose(acc[:, 2], -G, atol=0.05)
    np.testing.assert_allclose(acc[:, :2], 0.0, atol=1e-3)
    mean = (log.com_velocity[j, 2] - log.com_velocity[i, 2]) / (log.t[j] - log.t[i])
    assert mean == pytest.approx(-G, rel=2e-3)
    assert not log.contact_forces[i:j].any()  # nothing touches the ground
    # apex: the rise after take-off is the ballistic v^2 / (2 g) of the take-off speed
    vz = s.takeoff_com_velocity_mps[2]
    k_off = int(np.searchsorted(log.t, t_off))
    k_apex = int(np.argmax(log.com[:, 2]))
    rise = log.com[k_apex, 2] - log.com[k_off, 2]
    assert rise == pytest.approx(vz**2 / (2 * G), rel=0.15)
    assert log.t[k_apex] - t_off == pytest.approx(vz / G, rel=0.15)
    assert s.apex_height_gain_m == pytest.approx(log.com[k_apex, 2] - log.com[0, 2], abs=1e-12)
    # the gain includes the push's rise: at least h, well below h + 2 v^2 / (2 g)
    h = jump.scenario.spec.push_height
    assert h < s.apex_height_gain_m < h + 2 * vz**2 / (2 * G)


def flight_com_acceleration_error(run: LeggedRun) -> float:
    """Largest |a_z + g| of the CoM (finite differences of the log) between take-off and the
    first touchdown (or the end)."""
    log = run.log
    i = int(np.searchsorted(log.t, run.summary.metrics.takeoff_time_s)) + 1
    downs = [e.time_s for e in log.events_of("touchdown")]
    j = int(np.searchsorted(log.t, min(downs))) - 1 if downs else len(log) - 1
    acc = np.diff(log.com_velocity[i : j + 1, 2]) / dt_of(run)
    return float(np.abs(acc + G).max())


def test_jump_flight_error_is_first_order_in_dt(jump: LeggedRun) -> None:
    """Halving dt halves the flight's CoM acceleration error: it is the integrator's."""
    full = flight_com_acceleration_error(jump)
    t_down = min(e.time_s for e in jump.log.events_of("touchdown"))
    settings = jump.scenario.settings
    half = run_scenario(
        replace(
            jump.scenario,
            settings=replace(settings, dt=settings.dt / 2, duration=t_down - 0.005),
        )
    )
    assert half.summary.metrics.takeoff_time_s == pytest.approx(
        jump.summary.metrics.takeoff_time_s, abs=2e-3
    )
    ratio = flight_com_acceleration_error(half) / full
    assert 0.4 < ratio < 0.6


def test_jump_lands(jump: LeggedRun) -> None:
    log, s, summary = jump.log, jump.summary.metrics, jump.summary
    assert s.landed
    downs = [e for e in log.events_of("touchdown") if e.time_s > s.takeoff_time_s]
    assert {e.foot for e in downs} == {"FL", "FR", "HL", "HR"}
    assert on_ground(jump)[-1].all()
    assert s.final_com_speed_mps < 0.05
    assert summary.slip_events == 0
    assert summary.relaxed_ticks == 0
    phases = [i["test_phase"] for _, i in jump.ticks]
    firsts = [p for k, p in enumerate(phases) if k == 0 or phases[k - 1] != p]
    assert firsts == ["STAND", "PUSH", "RELEASE", "FLIGHT", "LANDING"]


def test_jump_release_plans_no_force(jump: LeggedRun) -> None:
    release = [i for _, i in jump.ticks if i["test_phase"] == "RELEASE"]
    assert release
    for info in release:
        assert info["test_forces"].size == 0 and not info["test_kinds"]


# ---------------------------------------------------------------------- solo12 stand
def test_stand_is_still_and_shares_the_weight(stand: LeggedRun) -> None:
    log, s, summary = stand.log, stand.summary.metrics, stand.summary
    assert s.max_com_deviation_m < 1e-9
    assert np.abs(log.com - log.com[0]).max() < 1e-9
    assert s.final_com_speed_mps < 1e-6
    assert not log.events
    weight = stand.robot.total_mass * G
    normal = forces_by_foot(stand)[:, :, 5]  # a point foot's one point is its tip
    np.testing.assert_allclose(normal.sum(axis=1), weight, rtol=1e-6)
    np.testing.assert_allclose(normal, weight / 4, rtol=0.01)
    assert summary.min_normal_force_N == pytest.approx(normal.min(), rel=1e-12)
    assert summary.min_normal_force_N == pytest.approx(weight / 4, rel=0.01)
    assert 0.1 < summary.max_friction_ratio < 0.72  # splayed legs push outwards, inside the cone


# ---------------------------------------------------------------------- talos push
def test_talos_recovers_from_the_push(talos: LeggedRun) -> None:
    log, s, summary = talos.log, talos.summary.metrics, talos.summary
    assert s.final_com_error_m < 1e-3
    assert 1e-3 < s.max_com_deviation_m < 0.02  # the push is felt, and rejected
    k = int(np.argmax(np.linalg.norm(log.com[:, :2] - log.com[0, :2], axis=1)))
    assert log.com[k, 1] > log.com[0, 1]  # displaced along the push (+y)
    assert log.t[k] > 0.2
    assert s.final_com_speed_mps < 1e-3
    assert summary.max_base_tilt_deg < 5.0
    assert summary.relaxed_ticks == 0


def test_talos_feet_never_leave(talos: LeggedRun) -> None:
    log, s, summary = talos.log, talos.summary.metrics, talos.summary
    assert not log.events_of("liftoff") and not log.events_of("takeoff")
    assert s.takeoff_time_s is None
    flat = log.phase_names.index("FLAT")
    assert (log.phase_codes == flat).all()
    assert summary.min_normal_force_N >= 10.0  # per foot
    assert summary.max_friction_ratio <= 0.8 * (1 + 1e-9)  # a sliding foot sits on the cone
    assert summary.slip_events <= 5


def test_talos_feet_stay_in_place(talos: LeggedRun) -> None:
    """The pushed-towards (left) foot sticks; the unloaded right foot slips a little."""
    q0, q1 = talos.log.q[0], talos.log.q[-1]
    left = foot_position(talos, q1, 0) - foot_position(talos, q0, 0)
    right = foot_position(talos, q1, 1) - foot_position(talos, q0, 1)
    assert np.linalg.norm(left) < 1e-5
    assert np.linalg.norm(right[:2]) < 0.05
    assert abs(right[2]) < 1e-6
    assert all(e.foot == "right" for e in talos.log.events_of("slip"))


# ---------------------------------------------------------------------- contact physics
def test_logged_forces_are_unilateral_and_inside_the_friction_cone(any_run: LeggedRun) -> None:
    """Each sticking foot on the ground: |f_t| <= mu f_n (sliding feet log no f_t)."""
    mu = float(any_run.log.meta["friction"])
    assert mu == any_run.robot.friction_coefficient == 0.8
    f = forces_by_foot(any_run)
    normal_points = f[:, :, [2, 5]]
    assert normal_points.min() >= -1e-9
    fn = f[:, :, 2] + f[:, :, 5]
    ft = np.hypot(f[:, :, 0] + f[:, :, 3], f[:, :, 1] + f[:, :, 4])
    ground = on_ground(any_run)
    assert np.all(ft[ground] <= mu * fn[ground] * (1 + 1e-9) + 1e-12)
    assert not f[~ground].any()  # a foot in the air carries nothing
    assert np.all(fn[ground] > 0.0)
    ratio = np.where(ground & (fn > 0), ft / np.where(fn > 0, fn, 1.0), 0.0)
    assert any_run.summary.max_friction_ratio == pytest.approx(ratio.max(), rel=1e-12)
    assert any_run.summary.max_friction_ratio <= mu * (1 + 1e-9)  # sliding: on the cone


def test_commanded_forces_are_feasible(any_run: LeggedRun) -> None:
    """The controller's forces: normal >= its floor, inside its (tightened) pyramid."""
    definition = ControllerDefinition.load(any_run.scenario.controller)
    floor = definition.limits.min_normal_force
    assert floor == (10.0 if any_run.robot.name == "talos_legs" else 0.0)
    n_feet = len(any_run.robot.feet)
    for _, info in any_run.ticks:
        f, kinds, mu = info["test_forces"], info["test_kinds"], info["test_mu"]
        assert mu == pytest.approx(0.8 * 0.9)
        assert f.shape == (len(kinds),)
        normals = np.array([f[k] for k, kind in enumerate(kinds) if kind.axis == "z"])
        assert np.all(normals >= floor - 1e-6)
        if info["test_pyramid"].size:
            assert (info["test_pyramid"] @ f).max() <= 1e-6
        for foot in range(n_feet):
            fn = sum(f[k] for k, kind in enumerate(kinds) if kind.foot == foot and kind.axis == "z")
            fxy = [
                sum(f[k] for k, kind in enumerate(kinds) if kind.foot == foot and kind.axis == a)
                for a in ("x", "y")
            ]
            assert np.hypot(*fxy) <= mu * fn * (1 + 1e-6) + 1e-6


def test_torques_inside_the_envelope(any_run: LeggedRun) -> None:
    log, robot = any_run.log, any_run.robot
    assert any_run.summary.torque_limit_excess_Nm == 0.0
    np.testing.assert_array_equal(
        log.torque_upper, np.broadcast_to(robot.torque_limit, log.torque_upper.shape)
    )
    np.testing.assert_array_equal(log.torque_lower, -log.torque_upper)
    assert np.all(log.tau_command <= log.torque_upper) and np.all(
        log.tau_command >= log.torque_lower
    )
    np.testing.assert_array_equal(log.tau_applied, log.tau_command)  # nothing saturated
    speeds = np.abs(log.v[:, robot.actuated_v])
    assert np.all(speeds <= robot.speed_limit)
    assert np.all(log.power_legs >= 0.0)


# ---------------------------------------------------------------------- momentum
def lateral_balance(run: LeggedRun, t0: float, t1: float) -> tuple[float, float, float]:
    """(m dv_y of the CoM, push impulse, ground impulse) over [t0, t1) (N s)."""
    log, dt = run.log, dt_of(run)
    i, j = int(np.searchsorted(log.t, t0 - 1e-12)), int(np.searchsorted(log.t, t1 - 1e-12))
    f = forces_by_foot(run)
    ground_y = f[:, :, 1].sum(axis=1) + f[:, :, 4].sum(axis=1)
    dp = run.robot.total_mass * (log.com_velocity[j, 1] - log.com_velocity[i, 1])
    return dp, dt * log.push_world[i:j, 1].sum(), dt * ground_y[i:j].sum()


def test_vertical_momentum_matches_the_logged_forces(talos: LeggedRun) -> None:
    log, dt, m = talos.log, dt_of(talos), talos.robot.total_mass
    fz = forces_by_foot(talos)[:, :, [2, 5]].sum(axis=(1, 2))
    dp = m * (log.com_velocity[-1, 2] - log.com_velocity[0, 2])
    impulse = dt * (fz[:-1] - m * G).sum()
    assert abs(dp - impulse) < 1e-3  # of 717 N s of weight over the run


def test_lateral_momentum_before_any_slip(talos: LeggedRun) -> None:
    """From the push's onset to the first slip: m dv_y = push + ground impulses."""
    push = talos.scenario.pushes[0]
    slips = talos.log.events_of("slip")
    t1 = min([e.time_s for e in slips], default=push.start + push.duration)
    assert t1 - push.start > 0.02
    dp, j_push, j_ground = lateral_balance(talos, push.start, t1)
    assert j_push == pytest.approx(60.0 * (t1 - push.start), rel=0.02)
    assert abs(dp - (j_push + j_ground)) < 0.01 * j_push
    assert j_ground < 0.0 < dp  # the ground resists the push, the CoM still speeds up


def test_push_starts_on_time_and_is_constant(talos: LeggedRun) -> None:
    log = talos.log
    active = np.flatnonzero(log.push_world[:, 1] != 0.0)
    assert log.t[active[0]] == pytest.approx(0.2, abs=1e-12)
    np.testing.assert_array_equal(log.push_world[active], [[0.0, 60.0, 0.0]] * len(active))
    assert not log.push_world[:, [0, 2]].any()


def test_push_impulse_is_force_times_duration(talos: LeggedRun) -> None:
    log = talos.log
    impulse = dt_of(talos) * log.push_world[:, 1].sum()
    assert impulse == pytest.approx(60.0 * 0.1, rel=1e-9)


def test_lateral_momentum_over_the_whole_run(talos: LeggedRun) -> None:
    """m dv_y = 6 N s of push + the ground's lateral impulse, over the run."""
    dp, j_push, j_ground = lateral_balance(talos, 0.0, talos.log.t[-1])
    assert abs(dp) < 0.01  # at rest again
    assert abs(dp - (j_push + j_ground)) < 0.01 * 6.0


# ---------------------------------------------------------------------- outputs
def test_write_outputs(jump: LeggedRun, tmp_path: Path) -> None:
    paths = write_outputs(jump, tmp_path / "out")
    out = tmp_path / "out"
    assert sorted(p.name for p in out.iterdir()) == [
        RUN_MARKER,
        "animation.html",
        "log.npz",
        "poses.html",
        "summary.json",
    ]  # no temporary files left
    assert {k: p.name for k, p in paths.items()} == {
        "log": "log.npz",
        "poses": "poses.html",
        "animation": "animation.html",
        "summary": "summary.json",
    }
    summary = json.loads((out / "summary.json").read_text())
    assert summary == json.loads(json.dumps(jump.summary.to_dict()))
    assert summary["metrics"]["landed"] is True and summary["robot"] == "solo12"
    loaded = SimLog.load(out / "log.npz")
    np.testing.assert_array_equal(loaded.q, jump.log.q)
    np.testing.assert_array_equal(loaded.contact_forces, jump.log.contact_forces)
    assert loaded.events == jump.log.events
    for page in ("poses", "animation"):
        html = (out / f"{page}.html").read_text()
        assert len(html.encode()) > 100_000
        commands = meshcat_commands(html)
        meshes = [
            g
            for c in commands
            if c.get("type") == "set_object"
            for g in c["object"].get("geometries", [])
            if g.get("type") == "_meshfile"
        ]
        assert meshes and all(len(mesh_bytes(g)) > 1000 for g in meshes)
        if page == "animation":
            assert any(c.get("type") == "set_animation" for c in commands)
        else:
            paths_drawn = " ".join(c.get("path", "") for c in commands)
            for instant in ("initial", "takeoff", "apex", "final"):
                assert instant in paths_drawn


def meshcat_commands(html: str) -> list[dict]:
    import base64
    import re

    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def mesh_bytes(geometry: dict) -> bytes:
    data = geometry["data"]
    return data.data if isinstance(data, umsgpack.Ext) else bytes(data)


def test_write_legged_outputs_without_html(talos: LeggedRun, tmp_path: Path) -> None:
    write_outputs(talos, tmp_path, html=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == [RUN_MARKER, "log.npz", "summary.json"]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["metrics"]["takeoff_time_s"] is None
    assert summary["metrics"]["liftoff_spread_s"] is None
    assert summary["min_normal_force_N"] >= 10.0


def test_write_legged_outputs_failure_leaves_the_previous_run(
    stand: LeggedRun, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A failure while writing leaves the folder exactly as the previous run left it: no
    new file beside the old ones, no temporary folder, no lock."""
    import raven_wbc.viz

    def broken(*args, **kwargs):
        raise RuntimeError("viewer down")

    monkeypatch.setattr(raven_wbc.viz, "pose_html", broken)
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text('{"old": true}')
    with pytest.raises(RuntimeError, match="viewer down"):
        write_outputs(stand, out)
    assert sorted(p.name for p in out.iterdir()) == ["summary.json"]
    assert json.loads((out / "summary.json").read_text()) == {"old": True}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no .part folder, no lock
    paths = write_outputs(stand, out, html=False)  # and the next write succeeds
    assert sorted(p.name for p in out.iterdir()) == [RUN_MARKER, "log.npz", "summary.json"]
    SimLog.load(paths["log"])


# ---------------------------------------------------------------------- scenario files
def test_shipped_scenarios_load() -> None:
    for name in SHIPPED:
        sc = Scenario.load(name)
        assert sc.behaviour in ("balance", "jump")
        assert sc.name == name and sc.source and sc.source.endswith(f"{name}.toml")
    push = Scenario.load("talos_legs_push")
    assert push.controller == "hqp_talos" and push.behaviour == "balance"
    assert len(push.pushes) == 1
    p = push.pushes[0]
    assert (p.frame, p.force_world, p.start, p.duration) == (
        "base_link",
        (0.0, 60.0, 0.0),
        0.2,
        0.1,
    )
    jump = Scenario.load("solo12_jump")
    assert jump.behaviour == "jump" and jump.robot == "solo12"
    assert (jump.spec.stand, jump.spec.speed, jump.spec.push_height) == (0.1, 0.6, 0.05)
    assert Scenario.load("jumping_takeoff").behaviour == "takeoff"
    assert Scenario.load("passive_stand").robot == "raven_planar"


BASE = """\
name = "bad"
robot = "solo12"
behaviour = "jump"

[jump]
stand_s = 0.1
speed_mps = 0.6
push_height_m = 0.05

[sim]
duration_s = 0.1
"""


def write(tmp_path: Path, text: str, name: str = "bad.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "old, new, words",
    [
        ('behaviour = "jump"', 'behaviour = "jump"\ncolour = "red"', ["colour", "valid keys"]),
        ('robot = "solo12"', 'robot = "atlas"', ["atlas", "solo12", "talos_legs"]),
        ('behaviour = "jump"', 'behaviour = "dance"', ["dance", "balance", "jump"]),
        ("speed_mps = 0.6", "speed_mps = 0.0", ["speed"]),
        ("push_height_m = 0.05", "push_height_m = -0.05", ["push_height_m"]),
        ("stand_s = 0.1", 'stand_s = "soon"', ["stand_s", "number"]),
        ("stand_s = 0.1", "stand_s = 0.1\nheight_m = 0.3", ["height_m"]),
        ('robot = "solo12"\n', "", ["robot"]),
        ("[sim]", "[contact]\nfriction = -1.0\n[sim]", ["friction"]),
    ],
)
def test_bad_scenario_files(tmp_path: Path, old: str, new: str, words: list[str]) -> None:
    assert old in BASE
    path = write(tmp_path, BASE.replace(old, new))
    Scenario.load(write(tmp_path, BASE, "good.toml"))  # the base itself is valid
    with pytest.raises(ConfigError) as err:
        Scenario.load(path)
    message = str(err.value)
    assert str(path) in message and err.value.source == str(path)
    for word in words:
        assert word in message


def test_push_on_an_unknown_frame_names_the_file(tmp_path: Path) -> None:
    text = BASE + '\n[[push]]\nframe = "pelvis"\nforce_n = [0.0, 10.0, 0.0]\nduration_s = 0.1\n'
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as err:  # checked at load, not at the first run
        Scenario.load(path)
    message = str(err.value)
    assert str(path) in message and "pelvis" in message and "base_link" in message
    with pytest.raises(ConfigError, match="pelvis"):
        run_scenario(path)


def test_the_takeoff_behaviour_needs_its_robot(tmp_path: Path) -> None:
    """One schema for every robot: a behaviour the robot cannot perform is refused at load."""
    path = write(tmp_path, BASE.replace('behaviour = "jump"', 'behaviour = "takeoff"'))
    path.write_text(
        path.read_text().replace(
            "[jump]\nstand_s = 0.1\nspeed_mps = 0.6\npush_height_m = 0.05\n", ""
        )
    )
    with pytest.raises(ConfigError, match="cannot perform") as err:
        Scenario.load(path)
    assert isinstance(err.value, RavenError) and err.value.source == str(path)


def test_jump_table_needs_the_jump_behaviour(tmp_path: Path) -> None:
    path = write(tmp_path, BASE.replace('behaviour = "jump"', 'behaviour = "balance"'))
    with pytest.raises(ConfigError, match="behaviour"):
        Scenario.load(path)


def test_a_planar_robot_cannot_balance(tmp_path: Path) -> None:
    text = BASE.replace('robot = "solo12"', 'robot = "raven_planar"').replace(
        'behaviour = "jump"', 'behaviour = "balance"'
    )
    text = text.replace("[jump]\nstand_s = 0.1\nspeed_mps = 0.6\npush_height_m = 0.05\n", "")
    with pytest.raises(ConfigError, match="free-flyer"):
        Scenario.load(write(tmp_path, text))
