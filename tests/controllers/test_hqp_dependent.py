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

import numpy as np
import pytest

import raven_wbc as rw
from raven_wbc.controllers.base import RobotState
from raven_wbc.controllers.definition import ControllerDefinition, build_controller
from raven_wbc.references.balance import BalanceReference
from raven_wbc.robots.raven.forces import force_parts
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.robots.raven.takeoff import TakeoffReference, TakeoffSpec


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
