"""The HQP with dependent contact rows and with levels the remaining freedom cannot move.

* 3D RAVEN in double stance: its contact rows are dependent (the feet's lateral spacing is
  rigid). The HQP's planned forces must be the ones the simulator produces for the same
  torques (both take the minimum-norm forces, with the same decision), mirror-symmetric at a
  symmetric state.
* solo12 standing on four feet: once orientation and CoM are solved, the torques left only
  move internal contact forces, so the posture level cannot move; it is reported
  ``uncontrollable`` and skipped (no solver call, no noise amplified into the torques).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

import raven_wbc as rw
from raven_wbc.controllers.base import RobotState
from raven_wbc.controllers.definition import ControllerDefinition, build_controller
from raven_wbc.references.balance import BalanceReference
from raven_wbc.robots.raven.forces import force_parts
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.robots.raven.takeoff import TakeoffReference, TakeoffSpec
from raven_wbc.sim import SimSettings, Simulator
from raven_wbc.tasks import constant_reference


@pytest.fixture(scope="module")
def robot3d():
    return load_raven("3d")


def test_hqp_forces_equal_the_simulators_with_dependent_rows(robot3d):
    q, v = robot3d.q0, np.zeros(robot3d.nv)
    contact = rw.initial_contact(robot3d, q, "FLAT")
    spec = TakeoffSpec()
    ctl = build_controller(
        ControllerDefinition.load("hqp_3d"),
        robot3d,
        TakeoffReference(robot3d, spec, q),
        directions={"takeoff": spec.direction, "takeoff_normal": spec.normal},
        forces=robot3d.external_force_model(aero=False),
    )
    cmd = ctl.compute(RobotState(q, v, contact), 0.0)
    data = robot3d.model.createData()
    terms = rw.compute_terms(robot3d, data, q, v)
    cons = rw.contact_constraints(robot3d, data, q, v, contact)
    assert np.linalg.matrix_rank(cons.jacobian) < cons.size  # really dependent
    ext = force_parts(robot3d, data, q, 0.0, aero=False).total
    sim = rw.constrained_dynamics(
        robot3d, terms, cons, robot3d.selection.T @ cmd.tau + ext, baumgarte=(400.0, 40.0)
    )
    np.testing.assert_allclose(cmd.forces[: cons.size], sim.forces, atol=1e-8)
    np.testing.assert_allclose(cmd.qddot, sim.acceleration, atol=1e-7)
    # mirror symmetry (to the solver tolerance): left and right rows alike, lateral opposite
    by_row = {(k.foot, k.element, k.axis): f for k, f in zip(cons.kinds, sim.forces, strict=True)}
    for (foot, element, axis), f in by_row.items():
        if foot == 0:
            mirror = by_row[(1, element, axis)]
            assert f == pytest.approx(-mirror if axis == "y" else mirror, abs=1e-6)
    np.testing.assert_allclose(cmd.tau[:2], cmd.tau[2:], atol=1e-7)


def test_level_the_freedom_left_cannot_move_is_skipped():
    from raven_wbc.robots.erd import load_robot

    solo = load_robot("solo12", visuals=False)
    q, v = solo.q0, np.zeros(solo.nv)
    contact = rw.initial_contact(solo, q, "TIP")
    ctl = build_controller(ControllerDefinition.load("hqp_legged"), solo, BalanceReference(solo, q))
    cmd = ctl.compute(RobotState(q, v, contact), 0.0)
    statuses = {lr.name: lr.status for lr in cmd.info["levels"]}
    assert statuses["posture"] == "uncontrollable"
    assert statuses["regularization"] != "uncontrollable"
    assert cmd.info.fallbacks == 0  # no level needed the exact re-solve
    # it stands: zero acceleration, every foot carries a quarter of the weight
    np.testing.assert_allclose(cmd.qddot, 0.0, atol=1e-7)
    normals = cmd.forces[2 : 3 * len(solo.feet) : 3]
    weight = solo.total_mass * 9.81
    np.testing.assert_allclose(normals, weight / 4, rtol=0.01)


def test_friction_margin_applies_to_sliding_friction_too():
    """The HQP plans with friction_scale * mu everywhere: its pyramid and a sliding foot's
    friction. Its planned accelerations are the simulator's dynamics at that coefficient, and
    differ from the simulator's at the true mu (it does not count on the slide's help)."""
    from raven_wbc.robots.erd import load_robot

    talos = load_robot("talos_legs", visuals=False)
    q, v = talos.q0, np.zeros(talos.nv)
    flat = rw.initial_contact(talos, q, "FLAT")
    contact = rw.ContactState((flat.feet[0], flat.feet[1].sliding_along(np.array([0, 1.0, 0]))))
    ctl = build_controller(
        ControllerDefinition.load("hqp_talos"), talos, BalanceReference(talos, q)
    )
    scale = ctl.limits.friction_scale
    assert scale < 1.0 and ctl.mu == pytest.approx(scale * talos.friction_coefficient)
    cmd = ctl.compute(RobotState(q, v, contact), 0.0)
    data = talos.model.createData()
    terms = rw.compute_terms(talos, data, q, v)
    gen = talos.selection.T @ cmd.tau
    planned = rw.contact_constraints(talos, data, q, v, contact, ctl.mu)
    sim_planned = rw.constrained_dynamics(talos, terms, planned, gen, baumgarte=(400.0, 40.0))
    np.testing.assert_allclose(cmd.qddot, sim_planned.acceleration, atol=1e-9)
    true = rw.contact_constraints(talos, data, q, v, contact, talos.friction_coefficient)
    sim_true = rw.constrained_dynamics(talos, terms, true, gen, baumgarte=(400.0, 40.0))
    assert np.abs(sim_true.acceleration - cmd.qddot).max() > 1e-3


def test_first_level_is_solved_even_when_it_cannot_move():
    """A first level the torques cannot move still settles the hard rows: solo12 in flight
    with a joint beyond its speed limit, CoM first (uncontrollable in flight)."""
    import pinocchio as pin

    from raven_wbc.controllers.hqp import HQPController
    from raven_wbc.robots.erd import load_robot
    from raven_wbc.tasks import ComTask, PostureTask
    from raven_wbc.tasks.base import constant_reference

    solo = load_robot("solo12", visuals=False)
    q = solo.q0.copy()
    q[2] += 0.3
    v = np.zeros(solo.nv)
    v[solo.actuated_v[1]] = 31.0  # the speed limit is 30 rad/s
    com = pin.centerOfMass(solo.model, solo.model.createData(), q).copy()
    refs = {"com": constant_reference(com), "posture": constant_reference(solo.q0[solo.actuated_q])}
    flight = rw.ContactState(tuple(rw.FootContact() for _ in solo.feet))
    stack = [ComTask("com", "xyz"), PostureTask("posture", solo.actuated_names)]
    cmd = HQPController(solo, stack, lambda t, s: refs).compute(RobotState(q, v, flight), 0.0)
    assert cmd.info["levels"][0].status != "uncontrollable"
    # the over-speed joint is braked back towards the limit within one control period
    assert cmd.qddot[solo.actuated_v[1]] < 0.0


BALANCE_TASKS = (
    {"name": "pitch", "type": "pitch", "kp": 400.0, "kd": 40.0},
    {"name": "com", "type": "com", "axes": "xyz", "kp": 400.0, "kd": 40.0},
    {"name": "posture", "type": "posture", "joints": "actuated", "kp": 400.0, "kd": 40.0},
)


def balance(robot3d, backend, reference):
    """benchmarks/scaling.py's 3D balance controller: pitch > CoM (x, y, z) > posture."""
    base = ControllerDefinition.load("hqp")
    definition = dataclasses.replace(
        base, name=f"balance_{backend}", tasks=BALANCE_TASKS, backend=backend
    )
    return build_controller(definition, robot3d, reference, baumgarte=(400.0, 40.0))


def standing_references(robot3d, q0):
    """Pitch, CoM and posture of q0, the CoM swaying 5 mm in x and z at 2 Hz."""
    data = robot3d.model.createData()
    pin.framesForwardKinematics(robot3d.model, data, q0)
    com0 = pin.centerOfMass(robot3d.model, data, q0).copy()
    rot = data.oMf[robot3d.frame_id("base")].rotation
    pitch0 = constant_reference(float(np.arctan2(rot[2, 0], rot[0, 0])))
    posture0 = constant_reference(q0[robot3d.actuated_q])

    def sway(t, state):
        w = 2 * np.pi * 2.0
        pos = com0 + 0.005 * np.array([np.sin(w * t), 0.0, np.sin(w * t)])
        vel = 0.005 * w * np.array([np.cos(w * t), 0.0, np.cos(w * t)])
        acc = -0.005 * w**2 * np.array([np.sin(w * t), 0.0, np.sin(w * t)])
        return {"pitch": pitch0, "com": constant_reference(pos, vel, acc), "posture": posture0}

    return sway


def test_daqp_native_drops_task_rows_the_torques_cannot_move(robot3d):
    """3D RAVEN balancing, down to both toe tips: there the lateral CoM row of the symmetric
    stance has a norm of 8e-12 against 0.8 for the other CoM rows. DAQP's hierarchical mode,
    given it as an equality level, ended the closed loop with exit flag -1 at t = 0.163 s
    (on a feasible hard set: y = 0 keeps every row with a slack of 0.25). Such rows are now
    dropped, like a level that is uncontrollable as a whole in the lexicographic back-end."""
    q0 = robot3d.q0.copy()
    contact0 = rw.initial_contact(robot3d, q0, "FLAT")
    seen = []

    class Watch:
        def __init__(self, controller):
            self.controller = controller

        def reset(self):
            self.controller.reset()

        def compute(self, state, t):
            seen.append([f.phase_name for f in state.contact.feet])
            return self.controller.compute(state, t)

    controller = Watch(balance(robot3d, "daqp-native", standing_references(robot3d, q0)))
    log = Simulator(robot3d, SimSettings(duration=0.3), controller=controller).run(
        q0, np.zeros(robot3d.nv), contact0
    )
    assert log.t[-1] == pytest.approx(0.3)
    assert ["TIP", "TIP"] in seen  # the stance that failed is reached and passed


@pytest.mark.xfail(
    strict=True,
    reason="found 2026-12-17: in 3D double stance DAQP's hierarchical mode leaves the CoM "
    "level at residual 0.612 where the lexicographic solve (ProxQP and quadprog alike) "
    "reaches its least-squares optimum 0.532 (its rows are rank-deficient in the freedom the "
    "pitch leaves)",
)
def test_daqp_native_levels_equal_the_lexicographic_ones_in_double_stance(robot3d):
    q0 = robot3d.q0.copy()
    state = RobotState(q0, np.zeros(robot3d.nv), rw.initial_contact(robot3d, q0, "FLAT"))
    reference = standing_references(robot3d, q0)
    levels = {
        backend: balance(robot3d, backend, reference).compute(state, 0.0).info.levels
        for backend in ("daqp-native", "proxqp", "qpsolvers:quadprog")
    }
    for k in range(2):  # pitch, CoM
        lex = levels["qpsolvers:quadprog"][k].residual
        assert levels["proxqp"][k].residual == pytest.approx(lex, rel=1e-6, abs=1e-8)
        assert levels["daqp-native"][k].residual == pytest.approx(lex, rel=1e-6, abs=1e-8)
