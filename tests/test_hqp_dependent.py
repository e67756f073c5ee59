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
from raven_wbc.behaviours import BalanceReference
from raven_wbc.controllers.base import RobotState
from raven_wbc.controllers.definition import ControllerDefinition, build_controller
from raven_wbc.references import TakeoffReference, TakeoffSpec


@pytest.fixture(scope="module")
def robot3d():
    return rw.load_raven("3d")


def test_hqp_forces_equal_the_simulators_with_dependent_rows(robot3d):
    q, v = robot3d.q0, np.zeros(robot3d.nv)
    contact = rw.initial_contact(robot3d, q, "FLAT")
    spec = TakeoffSpec()
    ctl = build_controller(
        ControllerDefinition.load("hqp_3d"),
        robot3d,
        TakeoffReference(robot3d, spec, q),
        directions={"takeoff": spec.direction, "takeoff_normal": spec.normal},
        aero=False,
    )
    cmd = ctl.compute(RobotState(q, v, contact), 0.0)
    data = robot3d.model.createData()
    terms = rw.compute_terms(robot3d, data, q, v)
    cons = rw.contact_constraints(robot3d, data, q, v, contact)
    assert np.linalg.matrix_rank(cons.jacobian) < cons.size  # really dependent
    ext = rw.external_forces(robot3d, data, q, 0.0, aero=False).total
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
    from raven_wbc.robots import load_robot

    solo = load_robot("solo12", visuals=False)
    q, v = solo.q0, np.zeros(solo.nv)
    contact = rw.initial_contact(solo, q, "TIP")
    ctl = build_controller(
        ControllerDefinition.load("hqp_legged"), solo, BalanceReference(solo, q), aero=False
    )
    cmd = ctl.compute(RobotState(q, v, contact), 0.0)
    statuses = {lr.name: lr.status for lr in cmd.info["levels"]}
    assert statuses["posture"] == "uncontrollable"
    assert statuses["regularization"] != "uncontrollable"
    assert "fallbacks" not in cmd.info
    # it stands: zero acceleration, every foot carries a quarter of the weight
    np.testing.assert_allclose(cmd.qddot, 0.0, atol=1e-7)
    normals = cmd.forces[2 : 3 * len(solo.feet) : 3]
    weight = solo.total_mass * 9.81
    np.testing.assert_allclose(normals, weight / 4, rtol=0.01)
