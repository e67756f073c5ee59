"""The simulator: integration accuracy, conservation laws, contact holding, release and impact.

The reference values are independent of the simulator's own bookkeeping: CoM and momentum come
from Pinocchio at the logged (q, v, a); the semi-implicit Euler recurrences are written out
here; contact points are recomputed by forward kinematics. Runs are short (the simulator costs
0.3-0.6 ms per step); shared runs are module-scoped fixtures.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from raven_wbc import RavenError, SimulationError, StateError, UnknownNameError, initial_contact
from raven_wbc.controllers import JointHold, ZeroTorque
from raven_wbc.controllers.base import ControlCommand
from raven_wbc.core.contact import ContactState, Element, Phase, contact_constraints
from raven_wbc.core.dynamics import compute_terms, static_torques
from raven_wbc.experiments.summary import interpolate as _interp
from raven_wbc.robots.raven.forces import spring_torques
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.sim import SimLog, SimSettings, Simulator
from raven_wbc.sim.simulator import foot_contact

WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
G = 9.81
JOINT_Z, TIP_X, TIP_Z, JOINT_X = 2, 3, 5, 0  # slots of log.contact_forces (planar: one foot)


@pytest.fixture(scope="module")
def robot():
    return load_raven("planar")


@pytest.fixture(scope="module")
def stance(robot):
    """(contact0, tau0, f0, G0): FLAT contact at q0, its static torques and forces, and the
    generalized force J^T f0 of those forces."""
    data = robot.model.createData()
    contact0 = initial_contact(robot, robot.q0, "FLAT")
    tau0, f0, residual = static_torques(
        robot, data, robot.q0, contact0, spring_torques(robot, robot.q0)
    )
    assert residual < 1e-3  # q0 is (nearly) an equilibrium of the passive toe
    compute_terms(robot, data, robot.q0, np.zeros(robot.nv))
    cons = contact_constraints(robot, data, robot.q0, np.zeros(robot.nv), contact0)
    assert [(k.element, k.axis) for k in cons.kinds] == [
        (Element.JOINT_POINT, "x"),
        (Element.JOINT_POINT, "z"),
        (Element.TIP, "z"),
    ]
    return contact0, tau0, f0, cons.jacobian.T @ f0


def point_states(robot, log, element):
    """World position (N, 3) and velocity (N, 3) of a foot point at every logged step."""
    data = robot.model.createData()
    foot = robot.feet[0]
    fid = foot.toe_joint_frame if element is Element.JOINT_POINT else foot.toe_tip_frame
    pos, vel = [], []
    for q, v in zip(log.q, log.v, strict=True):
        pin.forwardKinematics(robot.model, data, q, v)
        pin.updateFramePlacements(robot.model, data)
        pos.append(data.oMf[fid].translation.copy())
        vel.append(pin.getFrameVelocity(robot.model, data, fid, WORLD).linear.copy())
    return np.array(pos), np.array(vel)


def com_acceleration(robot, log):
    """CoM acceleration (N, 3) from Pinocchio at the logged (q, v, a)."""
    data = robot.model.createData()
    out = []
    for q, v, a in zip(log.q, log.v, log.a, strict=True):
        pin.centerOfMass(robot.model, data, q, v, a)
        out.append(data.acom[0].copy())
    return np.array(out)


def flight_start(robot, height=1.0):
    """A nearly straight leg (ankle flexed 35 deg, lower limb vertical, toe flat), its toe
    ``height`` above the ground: the springs hold about as much energy as in a gentle swing
    (the crouch q0 stores 16 times more in the ankle spring and swings the legs violently)."""
    p = robot.params.initial
    q = robot.configuration(0.0, 0.0, p.pitch, math.radians(225.0), math.radians(35.0), 0.0)
    q[5] = math.radians(45.0)  # toe flat: 10 + 225 + 35 + 45 + 45 = 360 deg
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    q[1] += height - data.oMf[robot.feet[0].toe_joint_frame].translation[2]
    return q, initial_contact(robot, q, "FLIGHT")


# --------------------------------------------------------------------------- 1. ballistic
def test_rigid_ballistic_flight_is_the_exact_semi_implicit_euler_parabola(robot):
    """Springs at rest, joints still, no pitch rate: a free-falling rigid body. Semi-implicit
    Euler (v first, then q) gives com_k = com_0 + k dt vcom_0 - g dt^2 k (k + 1) / 2 exactly;
    explicit Euler would give k (k - 1) / 2 (a 3e-4 m difference here)."""
    p = robot.params
    q0 = robot.configuration(0.0, 1.0, p.initial.pitch, p.initial.hip, p.leg.ankle_spring_rest, 0.0)
    v0 = robot.velocity(q0, 0.8, 1.5, 0.0, 0.0, 0.0, 0.0)
    dt = 1e-3
    log = Simulator(  # the ankle rests at its spring rest, which is its straight-leg stop
        robot,
        SimSettings(dt=dt, control_period=dt, duration=0.3, joint_stops=False),
        controller=ZeroTorque(robot),
        forces=robot.external_force_model(aero=False),
    ).run(q0, v0, initial_contact(robot, q0, "FLIGHT"))
    k = np.arange(len(log))
    up = np.array([0.0, 0.0, 1.0])
    expected_com = (
        log.com[0]
        + np.outer(k * dt, log.com_velocity[0])
        - 0.5 * G * dt**2 * np.outer(k * (k + 1), up)
    )
    expected_vcom = log.com_velocity[0] - G * dt * np.outer(k, up)
    assert len(log) == 301 and not log.events
    np.testing.assert_allclose(log.t, k * dt, rtol=0, atol=1e-12)
    np.testing.assert_allclose(log.com, expected_com, rtol=0, atol=1e-12)
    np.testing.assert_allclose(log.com_velocity, expected_vcom, rtol=0, atol=1e-12)
    np.testing.assert_allclose(log.com_velocity[0], [0.8, 0.0, 1.5], atol=1e-12)
    # Linear momentum per step: horizontal constant, vertical -m g dt (relative 1e-9).
    momentum = robot.total_mass * log.com_velocity
    step = np.diff(momentum, axis=0)
    np.testing.assert_allclose(step[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(step[:, 2], -robot.total_mass * G * dt, rtol=1e-9)
    assert np.abs(log.a[:, 2:]).max() < 1e-10  # the joints do not move in free fall


@pytest.fixture(scope="module")
def swinging_flights(robot):
    """Flight from q0 + 1 m with the legs swinging on their springs (zero torque, no aero),
    0.2 s at three steps."""
    q0, contact0 = flight_start(robot)
    v0 = robot.velocity(q0, 0.8, 1.5, 0.0, 0.0, 0.0, 0.0)
    logs = {}
    for dt in (2e-4, 1e-4, 5e-5):
        # The integrator on a conservative motion: the swing passes the ankle's straight-leg
        # stop, whose plastic impact would dissipate energy, so the stops are off here.
        settings = SimSettings(dt=dt, control_period=20 * dt, duration=0.2, joint_stops=False)
        logs[dt] = Simulator(
            robot,
            settings,
            controller=ZeroTorque(robot),
            forces=robot.external_force_model(aero=False),
        ).run(q0, v0, contact0)
    return logs


def test_swinging_flight_keeps_the_centroidal_momentum_identity(robot, swinging_flights):
    """m a_com = m g at every logged (q, v, a) (Pinocchio, independent of the integrator), and
    the CoM follows the parabola to O(dt)."""
    errors = {}
    for dt, log in swinging_flights.items():
        assert not log.events and set(log.phases()) == {"FLIGHT"}
        assert np.ptp(log.q[:, 4]) > 1.0  # the ankle really swings (> 57 deg)
        acom = com_acceleration(robot, log)
        np.testing.assert_allclose(acom, np.tile([0.0, 0.0, -G], (len(log), 1)), atol=1e-9 * G)
        parabola = (
            log.com[0]
            + np.outer(log.t, log.com_velocity[0])
            + 0.5 * np.outer(log.t**2, [0.0, 0.0, -G])
        )
        errors[dt] = float(np.abs(log.com - parabola).max())
        assert errors[dt] < 2.5 * dt  # measured 1.7 dt (0.62 dt before the crouched pose)
        # One-step momentum differences: exact in the mean, O(dt) per step (vcom_k+1 uses
        # J_com(q_k+1), the update used J_com(q_k): semi-implicit Euler is not momentum-exact
        # for a multibody whose CoM Jacobian changes).
        step = np.diff(robot.total_mass * log.com_velocity, axis=0)
        weight_step = robot.total_mass * G * dt
        assert np.abs(step[:, 2] + weight_step).max() < 1500 * dt * weight_step  # 1230 dt measured
        assert np.abs(step[:, 0]).max() < 700 * dt * weight_step  # 560 dt measured
        total = robot.total_mass * (log.com_velocity[-1] - log.com_velocity[0])
        np.testing.assert_allclose(total[2], -robot.total_mass * G * log.t[-1], rtol=50 * dt)
    assert 1.6 < errors[2e-4] / errors[1e-4] < 2.5
    assert 1.6 < errors[1e-4] / errors[5e-5] < 2.5


# --------------------------------------------------------------------------- 2. energy
def test_energy_drift_of_a_conservative_flight_shrinks_linearly_with_dt(swinging_flights):
    """Springs + gravity only, no contact: |E(T) - E(0)| ~ dt (semi-implicit Euler with a
    q-dependent M is first order in energy)."""
    drift = {
        dt: abs(float(log.total_energy[-1] - log.total_energy[0]))
        for dt, log in swinging_flights.items()
    }
    energy_scale = float(swinging_flights[5e-5].kinetic_energy.max())
    assert drift[5e-5] > 1e-6 * energy_scale  # a real drift, not round-off
    assert drift[2e-4] < 0.02 * energy_scale  # 0.3 % of the peak kinetic energy measured
    assert 1.6 < drift[2e-4] / drift[1e-4] < 2.5
    assert 1.6 < drift[1e-4] / drift[5e-5] < 2.5
    worst = {
        dt: float(np.abs(log.total_energy - log.total_energy[0]).max())
        for dt, log in swinging_flights.items()
    }
    assert 1.6 < worst[2e-4] / worst[1e-4] < 2.5


# --------------------------------------------------------------------------- 3. contact hold
@pytest.fixture(scope="module")
def standing(robot, stance):
    contact0, tau0, _, _ = stance
    settings = SimSettings(dt=5e-4, control_period=1e-3, duration=1.0)
    controller = JointHold(robot, kp=20.0, kd=0.05, feedforward=tau0)
    return Simulator(
        robot, settings, controller=controller, forces=robot.external_force_model(aero=False)
    ).run(robot.q0, np.zeros(robot.nv), contact0)


def test_standing_contact_holds_the_feet_in_place(robot, stance, standing):
    contact0 = stance[0]
    log = standing
    assert log.t[-1] == pytest.approx(1.0)
    assert set(log.phases()) == {"FLAT"} and not log.events  # no tipping in 1 s
    anchors = contact0.feet[0].anchors
    for element in (Element.JOINT_POINT, Element.TIP):
        pos, vel = point_states(robot, log, element)
        error = np.linalg.norm(pos - anchors[element], axis=1)
        assert error.max() < 1e-6, element  # measured 4.4e-10 m
        assert np.abs(vel).max() < 1e-6, element
    normal = log.contact_forces[:, [JOINT_Z, TIP_Z]]
    assert normal.min() > 0.1  # both points carry load
    # The ground carries the weight: m a_com = f + m g with tiny a_com.
    weight = robot.total_mass * G
    np.testing.assert_allclose(normal.sum(axis=1), weight, rtol=2e-3)
    acom = com_acceleration(robot, log)
    force = (
        log.contact_forces[:, [JOINT_X, JOINT_Z]]
        + np.c_[log.contact_forces[:, TIP_X], log.contact_forces[:, TIP_Z]]
    )
    np.testing.assert_allclose(
        robot.total_mass * acom[:, [0, 2]], force + [0.0, -weight], atol=1e-9 * weight
    )
    # The body barely moves (the passive toe's static residual lets it creep).
    assert np.abs(log.q - robot.q0).max() < 5e-3  # 3.3e-3 rad of pitch measured


# --------------------------------------------------------------------------- 4. take-off
@pytest.mark.parametrize("dt", [2.5e-4, 1e-3])
def test_unloading_pull_releases_the_contact_exactly_when_the_normal_force_crosses_zero(
    robot, stance, dt
):
    """Pull p(t) = (t / T) J^T f0 (the static ground reaction, applied at the contact points
    as an upward pull growing linearly): the exact solution stays at q0 with contact forces
    (1 - t / T) f0, so the first point is released at t = T."""
    contact0, tau0, f0, pull = stance
    T = 0.05
    settings = SimSettings(dt=dt, control_period=1e-3, duration=T + 0.015)
    log = Simulator(
        robot,
        settings,
        controller=JointHold(robot, 20.0, 0.05, feedforward=tau0),
        torque_disturbance=lambda t: (t / T) * pull,
        forces=robot.external_force_model(aero=False),
    ).run(robot.q0, np.zeros(robot.nv), contact0)
    liftoffs = log.events_of("liftoff")
    assert liftoffs, "the pull never released the contact"
    first = liftoffs[0]
    assert abs(first.time_s - T) <= dt  # measured 0.03 dt (dt = 2.5e-4), 0.008 dt (1e-3)
    assert first.rule == "normal force crossed zero" and first.phase_before == "FLAT"
    before = log.t < T - dt
    assert set(np.array(log.phases())[before]) == {"FLAT"}
    forces = log.contact_forces[before][:, [JOINT_X, JOINT_Z, TIP_Z]]
    assert forces[:, 1:].min() > 0.0
    expected = np.outer(1.0 - log.t[before] / T, f0)
    np.testing.assert_allclose(forces, expected, rtol=0, atol=5e-3)  # 1.4e-3 N measured
    assert not [e for e in log.events if e.time_s < T - dt]
    # Take-off = the last point's release, later (the foot pivots on its remaining point).
    takeoff = log.events_of("takeoff")
    assert takeoff and takeoff[0].time_s == liftoffs[-1].time_s
    assert T - dt <= takeoff[0].time_s < T + 0.01  # 4.5 ms after T measured
    assert log.contact_forces[:, [JOINT_Z, TIP_Z]].min() >= 0.0
    assert log.phases()[-1] == "FLIGHT"


def test_hip_push_releases_only_at_zero_crossings_and_balances_momentum(robot, stance):
    """A vertical push on the z coordinate (the hip) growing linearly from 0. At q0 this push
    has no static answer (the passive toe lets the body pivot), so the check is the release
    rule itself: every logged normal force of an active point is >= 0, every point that goes
    inactive between two logged steps has a liftoff event (rule: force crossed zero) in that
    interval, and the contact forces balance the momentum, m a_com = f + F e_z + m g."""
    contact0, tau0, _, _ = stance
    weight = robot.total_mass * G
    rate = weight / 0.05
    dt = 2.5e-4

    def push(t):
        out = np.zeros(robot.nv)
        out[1] = rate * t
        return out

    settings = SimSettings(dt=dt, control_period=1e-3, duration=0.03)
    log = Simulator(
        robot,
        settings,
        controller=JointHold(robot, 20.0, 0.05, feedforward=tau0),
        torque_disturbance=push,
        forces=robot.external_force_model(aero=False),
    ).run(robot.q0, np.zeros(robot.nv), contact0)
    phases = [Phase(p) for p in log.phases()]
    first = log.events[0]
    assert first.kind == "liftoff" and first.rule == "normal force crossed zero"
    assert all(p is Phase.FLAT for p, t in zip(phases, log.t, strict=True) if t < first.time_s)
    slots = {Element.JOINT_POINT: JOINT_Z, Element.TIP: TIP_Z}
    for k, phase in enumerate(phases):
        for element, slot in slots.items():
            if element in phase.elements:
                assert log.contact_forces[k, slot] >= 0.0
            else:
                assert log.contact_forces[k, slot] == 0.0
        if k == 0:
            continue
        for element in phases[k - 1].elements - phase.elements:
            assert [
                e
                for e in log.events_of("liftoff")
                if e.element == element.value
                and log.t[k - 1] - 1e-12 <= e.time_s <= log.t[k] + 1e-12
            ], (k, element)
    acom = com_acceleration(robot, log)
    fx = log.contact_forces[:, JOINT_X] + log.contact_forces[:, TIP_X]
    fz = log.contact_forces[:, JOINT_Z] + log.contact_forces[:, TIP_Z]
    np.testing.assert_allclose(robot.total_mass * acom[:, 0], fx, atol=1e-9 * weight)
    np.testing.assert_allclose(
        robot.total_mass * acom[:, 2], fz + rate * log.t - weight, atol=1e-9 * weight
    )


# --------------------------------------------------------------------------- 5. touchdown
@pytest.fixture(scope="module")
def small_drop(robot):
    """Limp legs, feet 5 mm above the ground moving down at 0.5 m/s."""
    q0, contact0 = flight_start(robot, 0.005)
    v0 = robot.velocity(q0, 0.0, -0.5, 0.0, 0.0, 0.0, 0.0)
    settings = SimSettings(dt=2.5e-4, control_period=1e-3, duration=0.06)
    return Simulator(
        robot, settings, controller=ZeroTorque(robot), forces=robot.external_force_model(aero=False)
    ).run(q0, v0, contact0)


def test_touchdown_is_a_plastic_impact(robot, small_drop):
    log, dt = small_drop, 2.5e-4
    touchdown = log.events_of("touchdown")[0]
    assert touchdown.rule == "point crossed the ground moving down"
    assert touchdown.phase_before == "FLIGHT"
    element = Element(touchdown.element)
    assert element in Phase(touchdown.phase_after).elements
    k1 = int(np.searchsorted(log.t, touchdown.time_s))  # first logged step after the impact
    k0 = k1 - 1
    assert log.t[k0] <= touchdown.time_s <= log.t[k1]
    # The event time is the linear interpolation of the point's height across the step.
    pos, vel = point_states(robot, log, element)
    z0, z1 = pos[k0, 2], pos[k1, 2]
    assert z0 > 0.0 >= z1 and vel[k0, 2] < -0.4
    assert touchdown.time_s == pytest.approx(log.t[k0] + dt * z0 / (z0 - z1), abs=1e-12)
    # After the impact the point is at rest (the impact map sets J v+ = 0).
    assert np.abs(vel[k1]).max() < 1e-9
    # Reconstruct the pre-impact velocity of that step (semi-implicit Euler) and check the
    # impact: same q, kinetic energy not increased, impulse M (v+ - v-) in range(J^T).
    v_minus = log.v[k0] + dt * log.a[k0]
    q1 = pin.integrate(robot.model, log.q[k0], dt * v_minus)
    np.testing.assert_allclose(log.q[k1], q1, atol=1e-14)
    data = robot.model.createData()
    terms = compute_terms(robot, data, q1, log.v[k1])
    mass = terms.mass_matrix
    ke_minus = 0.5 * v_minus @ mass @ v_minus
    ke_plus = 0.5 * log.v[k1] @ mass @ log.v[k1]
    assert ke_plus == pytest.approx(log.kinetic_energy[k1], rel=1e-12)
    assert ke_plus < ke_minus - 1e-3  # 0.101 J -> 0.076 J measured
    assert log.kinetic_energy[k1] < log.kinetic_energy[k0]
    assert log.total_energy[k1] < log.total_energy[k0] - 1e-3
    state = initial_contact(robot, q1, touchdown.phase_after)
    jac = contact_constraints(robot, data, q1, log.v[k1], state).jacobian
    null = np.linalg.svd(jac)[2][jac.shape[0] :]
    impulse = mass @ (log.v[k1] - v_minus)
    assert np.abs(null @ impulse).max() < 1e-12 * np.abs(impulse).max()


def phase_chain_breaks(events, dt):
    """Events whose phase_before is not the previous event's phase_after (same foot).

    Two events of one impact (both points touching down in the same step) share the step's
    (before, after) pair; the second of such a pair is not a break.
    """
    breaks = []
    last: dict[str, tuple[float, str, str]] = {}
    for e in events:
        if not e.foot:
            continue
        if e.foot in last:
            t_prev, before_prev, after_prev = last[e.foot]
            same_step = abs(e.time_s - t_prev) <= dt and (e.phase_before, e.phase_after) == (
                before_prev,
                after_prev,
            )
            if e.phase_before != after_prev and not same_step:
                breaks.append(e)
        elif e.phase_before != "FLIGHT":
            breaks.append(e)
        last[e.foot] = (e.time_s, e.phase_before, e.phase_after)
    return breaks


def test_small_drop_events_form_a_consistent_phase_chain(small_drop):
    assert small_drop.events_of("touchdown")
    assert phase_chain_breaks(small_drop.events, 2.5e-4) == []


def element_not_engaged(event):
    return Element(event.element) not in Phase(event.phase_after).elements


def test_touchdown_never_leaves_a_point_sinking_into_the_ground(robot, stance):
    """A drop onto the toes with a stiff hold flexing the ankle: the toe tip bounces (about
    20 touchdowns in 40 ms) while it slides. A touchdown must stop its point (sticking or
    sliding impact): right after it the point is active, or at least not moving down any
    more."""
    q0, contact0 = flight_start(robot, 0.005)
    v0 = robot.velocity(q0, 0.0, -0.5, 0.0, 0.0, 0.0, 0.0)
    target = q0[[3, 4]] + [0.0, 0.6]
    settings = SimSettings(dt=2.5e-4, control_period=1e-3, duration=0.04)
    log = Simulator(
        robot,
        settings,
        controller=JointHold(robot, 20.0, 0.4, target=target),
        forces=robot.external_force_model(aero=False),
    ).run(q0, v0, contact0)
    touchdowns = log.events_of("touchdown")
    assert len(touchdowns) >= 3
    phases = log.phases()
    states = {e: point_states(robot, log, e) for e in (Element.JOINT_POINT, Element.TIP)}
    sinking = []
    for event in touchdowns:
        element = Element(event.element)
        k1 = math.floor(event.time_s / 2.5e-4 + 1e-6) + 1  # the step ending in the impact
        _, vel = states[element]
        if element not in Phase(phases[k1]).elements and vel[k1, 2] < 0.0:
            sinking.append((event.time_s, event.phase_after, float(vel[k1, 2])))
    assert sinking == []  # e.g. 9.8 ms: the tip is left in FLIGHT at -0.16 m/s, sinks 0.28 mm
    assert [e for e in touchdowns if element_not_engaged(e)] == []


# --------------------------------------------------------------------------- 7. convergence
def takeoff_velocity(log):
    t_off = log.meta["takeoff_time_s"]
    assert t_off is not None
    return t_off, _interp(log.t, log.com_velocity, t_off)


def test_takeoff_velocity_of_an_open_loop_push_converges_in_dt(robot, stance):
    """Ankle extension: JointHold (kp 5, kd 0.1) towards the ankle angle + 0.6 rad with the
    static feed-forward, no thrust, no aero; take-off after 0.11 s at 0.47 m/s. The take-off
    CoM velocity changes by < 0.5 % when dt is halved from the default (and from 2.5e-4 s),
    and the changes shrink like dt (first order)."""
    contact0, tau0, _, _ = stance
    target = robot.q0[[3, 4]] + [0.0, -0.6]  # ankle extension
    default = SimSettings().dt
    steps = sorted({default, default / 2, 2.5e-4, 1.25e-4}, reverse=True)
    results = {}
    for dt in steps:
        settings = SimSettings(dt=dt, control_period=1e-3, duration=0.2, stop_after_takeoff=0.002)
        controller = JointHold(robot, 5.0, 0.1, target=target, feedforward=tau0)
        log = Simulator(
            robot, settings, controller=controller, forces=robot.external_force_model(aero=False)
        ).run(robot.q0, np.zeros(robot.nv), contact0)
        assert [e.kind for e in log.events if e.kind != "slip"] == [
            "liftoff",
            "liftoff",
            "takeoff",
        ]  # joint point, then the tip: a clean jump
        results[dt] = takeoff_velocity(log)
    finest_t, finest_v = results[steps[-1]]
    speed = float(np.linalg.norm(finest_v))
    assert 0.7 < speed < 1.4 and finest_v[2] > 0.2  # a real jump: 1.05 m/s measured

    def change(dt):
        return float(np.linalg.norm(results[dt][1] - results[dt / 2][1])) / speed

    assert change(default) < 0.005  # 0.29 % measured (5e-4 -> 2.5e-4)
    assert change(2.5e-4) < 0.005  # 0.15 % measured (2.5e-4 -> 1.25e-4)
    if default != 2.5e-4:
        # Converging at least linearly (4.4 measured: the lift-off event's timing dominates
        # the change at the default step; 1.95 before the crouched pose).
        assert change(default) / change(default / 2) > 1.5
    for dt in steps:
        assert abs(results[dt][0] - finest_t) < 2 * dt  # 0.110 s at every step


# --------------------------------------------------------------------------- 8. bad input
def test_bad_initial_states_raise_state_errors(robot):
    q0, contact0 = flight_start(robot, 0.1)
    sim = Simulator(
        robot, SimSettings(dt=1e-3, duration=0.01), forces=robot.external_force_model(aero=False)
    )
    v0 = np.zeros(robot.nv)
    cases = {
        "NaN in q0": (np.r_[q0[:2], np.nan, q0[3:]], v0, "q0"),
        "inf in v0": (q0, np.r_[v0[:5], np.inf], "v0"),
        "q0 too short": (q0[:5], v0, "q0"),
        "v0 too long": (q0, np.zeros(robot.nv + 1), "v0"),
        "q0 2-D": (q0[None, :], v0, "q0"),
        "q0 not numeric": ("abc", v0, "q0"),
        "q0 outside joint limits": (np.r_[q0[:3], 10.0, q0[4:]], v0, "q0"),
    }
    for label, (q, v, name) in cases.items():
        with pytest.raises(StateError) as info:
            sim.run(q, v, contact0)
        assert info.value.name == name and str(info.value).startswith(name), label
    with pytest.raises(StateError, match="NaN or inf at indices \\[2\\]"):
        sim.run(np.r_[q0[:2], np.nan, q0[3:]], v0, contact0)
    with pytest.raises(StateError, match=r"shape \(5,\), expected \(6,\)"):
        sim.run(q0[:5], v0, contact0)


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"dt": -1e-3}, "dt must be a positive finite number"),
        ({"dt": 0.0}, "dt must be a positive finite number"),
        ({"dt": float("nan")}, "dt must be a positive finite number"),
        ({"duration": -1.0}, "duration must be a positive finite number"),
        ({"dt": 1e-3, "control_period": 2.5e-3}, "whole multiple of dt"),
        ({"dt": 1e-3, "control_period": 5e-4}, "whole multiple of dt"),
        ({"baumgarte": (-1.0, 40.0)}, "baumgarte gains must be finite and >= 0"),
        ({"friction": -0.1}, "friction must be a number >= 0"),
        ({"friction": "high"}, "friction must be a number >= 0"),
        ({"baumgarte": ("a", 40.0)}, r"baumgarte must be \(kp, kd\) numbers"),
        ({"stop_after_takeoff": "soon"}, "stop_after_takeoff"),
        ({"log_every": 0}, "log_every must be an integer >= 1"),
        ({"log_every": 2.5}, "log_every must be an integer >= 1"),
        ({"log_every": True}, "log_every must be an integer >= 1"),
        ({"dt": 1e-9, "control_period": 1e-9, "duration": 0.3}, "at most"),
        ({"dt": 1.0, "control_period": 1.0, "duration": 0.3}, "shorter than one step"),
        ({"dt": 1e-3, "control_period": 0.5, "duration": 0.3}, "must not exceed the run's"),
        ({"dt": 0.05, "control_period": 0.05}, "too coarse for the contact drift"),
        ({"dt": 5e-3, "control_period": 5e-3}, r"<= 0.1 / kd"),
    ],
)
def test_bad_settings_raise_simulation_errors(kwargs, pattern):
    with pytest.raises(SimulationError, match=pattern):
        SimSettings(**kwargs)


@pytest.mark.parametrize(
    "kwargs",
    [{"baumgarte": (400.0,)}, {"stop_after_takeoff": -0.1}],
    ids=["baumgarte-length", "negative-stop-after-takeoff"],
)
def test_more_bad_settings_raise_simulation_errors(kwargs):
    with pytest.raises(SimulationError):
        SimSettings(**kwargs)


def test_bad_contact_states_raise(robot):
    q0, contact0 = flight_start(robot, 0.1)
    sim = Simulator(
        robot, SimSettings(dt=1e-3, duration=0.01), forces=robot.external_force_model(aero=False)
    )
    with pytest.raises(UnknownNameError, match="unknown phase 'HOVER'; valid phases: FLAT"):
        initial_contact(robot, q0, "HOVER")
    with pytest.raises(UnknownNameError, match="HOVER"):
        foot_contact("HOVER")
    with pytest.raises(StateError, match="needs anchor positions"):
        foot_contact("FLAT")
    robot3d = load_raven("3d")
    with pytest.raises(SimulationError, match="contact state has 2 feet, the robot has 1"):
        sim.run(q0, np.zeros(robot.nv), initial_contact(robot3d, robot3d.q0, "FLAT"))
    with pytest.raises(SimulationError, match="contact state has 0 feet"):
        sim.run(q0, np.zeros(robot.nv), ContactState(()))


def test_bad_controller_and_throttle_outputs_raise(robot):
    q0, contact0 = flight_start(robot, 0.1)
    settings = SimSettings(dt=1e-3, duration=0.01)

    class WrongSize:
        def reset(self):
            pass

        def compute(self, state, t):
            return ControlCommand(np.zeros(3))

    with pytest.raises(StateError, match=r"controller tau: has shape \(3,\), expected \(2,\)"):
        Simulator(
            robot, settings, controller=WrongSize(), forces=robot.external_force_model(aero=False)
        ).run(q0, np.zeros(robot.nv), contact0)
    with pytest.raises(StateError, match="throttle"):
        Simulator(robot, settings, forces=robot.external_force_model(throttle=lambda t: 1.5)).run(
            q0, np.zeros(robot.nv), contact0
        )
    with pytest.raises(RavenError):
        Simulator(
            robot, settings, forces=robot.external_force_model(throttle=lambda t: math.nan)
        ).run(q0, np.zeros(robot.nv), contact0)


@pytest.mark.parametrize("case", ["disturbance-shape", "disturbance-nan", "wind-shape"])
def test_bad_disturbance_and_wind_raise_state_errors(robot, case):
    q0, contact0 = flight_start(robot, 0.1)
    settings = SimSettings(dt=1e-3, duration=0.01)
    if case == "disturbance-shape":
        sim = Simulator(
            robot,
            settings,
            torque_disturbance=lambda t: np.zeros(robot.nv + 1),
            forces=robot.external_force_model(aero=False),
        )
    elif case == "disturbance-nan":
        sim = Simulator(
            robot,
            settings,
            torque_disturbance=lambda t: np.full(robot.nv, np.nan),
            forces=robot.external_force_model(aero=False),
        )
    else:
        sim = Simulator(robot, settings, forces=robot.external_force_model(wind=np.zeros(2)))
    with pytest.raises(StateError, match="disturbance|wind"):
        sim.run(q0, np.zeros(robot.nv), contact0)


def test_run_returns_a_complete_log(robot, small_drop):
    """Shapes of every series (a cheap guard for the tests above)."""
    log = small_drop
    n = len(log)
    assert isinstance(log, SimLog) and n == 241
    assert log.q.shape == (n, robot.nq) and log.v.shape == (n, robot.nv)
    assert log.a.shape == (n, robot.nv) and log.contact_forces.shape == (n, 7)
    assert log.tau_applied.shape == (n, 2) and log.com.shape == (n, 3)
    assert log.phase_codes.shape == (n, 1)
    assert log.phase_names == tuple(p.value for p in Phase)
    assert np.all(np.isfinite(log.q)) and np.all(np.isfinite(log.contact_forces))
    np.testing.assert_allclose(np.diff(log.t), 2.5e-4, rtol=1e-9)
    assert log.meta["dt"] == 2.5e-4 and log.meta["feet"] == ["leg"]
