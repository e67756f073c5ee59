"""The public API checks its inputs: shapes, types, finiteness, model/data pairing, controller
objects and parameter ranges, each a RavenError that names the argument."""

import dataclasses
import re

import numpy as np
import pytest

import raven_wbc as rw
from raven_wbc.core.contact import contact_constraints, initial_contact
from raven_wbc.core.dynamics import compute_terms, constrained_dynamics, impact_map
from raven_wbc.exceptions import ConfigError, SimulationError, StateError
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.robots.raven.params import ActuatorParams, BodyParams, LegParams, RavenParams
from raven_wbc.sim import SimSettings, Simulator


@pytest.fixture(scope="module")
def planar():
    return load_raven("planar")


@pytest.fixture(scope="module")
def flat(planar):
    q, v = planar.q0.copy(), np.zeros(planar.nv)
    data = planar.model.createData()
    contact = initial_contact(planar, q, "FLAT")
    terms = compute_terms(planar, data, q, v)
    return q, v, data, contact, terms, contact_constraints(planar, data, q, v, contact)


@pytest.mark.parametrize(
    "q_edit, v_edit, name, message",
    [
        (lambda q: q[:4], None, "q", "shape (4,), expected (6,)"),
        (lambda q: np.r_[np.nan, q[1:]], None, "q", "NaN or inf at indices [0]"),
        (lambda q: "q", None, "q", "not a numeric vector"),
        (None, lambda v: v[:2], "v", "shape (2,), expected (6,)"),
        (None, lambda v: np.full_like(v, np.inf), "v", "NaN or inf"),
    ],
)
def test_compute_terms_refuses_bad_states(planar, q_edit, v_edit, name, message):
    """Pinocchio raises a Boost ValueError on a wrong size and returns NaN on a NaN state."""
    q, v = planar.q0.copy(), np.zeros(planar.nv)
    q = q_edit(q) if q_edit else q
    v = v_edit(v) if v_edit else v
    with pytest.raises(StateError, match=re.escape(message)) as info:
        compute_terms(planar, planar.model.createData(), q, v)
    assert info.value.name == name


def test_compute_terms_refuses_another_models_data(planar):
    other = load_raven("3d").model.createData()
    with pytest.raises(StateError, match="another model.*createData"):
        compute_terms(planar, other, planar.q0, np.zeros(planar.nv))


def test_a_list_is_a_valid_configuration(planar):
    a = compute_terms(planar, planar.model.createData(), list(planar.q0), [0.0] * planar.nv)
    b = compute_terms(planar, planar.model.createData(), planar.q0, np.zeros(planar.nv))
    np.testing.assert_array_equal(a.mass_matrix, b.mass_matrix)


def test_constrained_dynamics_and_impact_map_refuse_bad_vectors(planar, flat):
    q, v, data, contact, terms, cons = flat
    with pytest.raises(StateError, match="generalized_force: has shape"):
        constrained_dynamics(planar, terms, cons, np.zeros(3))
    with pytest.raises(StateError, match="generalized_force: contains NaN"):
        constrained_dynamics(planar, terms, cons, np.full(planar.nv, np.nan))
    with pytest.raises(StateError, match="v: has shape"):
        impact_map(terms, cons, np.zeros(3))
    with pytest.raises(StateError, match="v: contains NaN"):
        impact_map(terms, cons, np.full(planar.nv, np.nan))


def test_initial_contact_refuses_bad_configurations(planar):
    with pytest.raises(StateError, match=r"q: has shape \(3,\)"):
        initial_contact(planar, planar.q0[:3], "FLAT")
    with pytest.raises(rw.UnknownNameError, match="HOVER.*FLAT"):
        initial_contact(planar, planar.q0, "HOVER")


def test_simulator_refuses_an_object_that_is_not_a_controller(planar):
    with pytest.raises(SimulationError, match="compute.*reset"):
        Simulator(planar, SimSettings(), controller=5)


@pytest.mark.parametrize(
    "params, name, message",
    [
        (dict(body=BodyParams(mass=-1.0)), "body.mass", "> 0"),
        (dict(body=BodyParams(mass=float("nan"))), "body.mass", "finite"),
        (dict(leg=dataclasses.replace(LegParams(), toe_mass=0.0)), "leg.toe_mass", "> 0"),
        (
            dict(leg=dataclasses.replace(LegParams(), hip_limits=(3.0, 1.0))),
            "leg.hip_limits",
            "lower < upper",
        ),
        (
            dict(leg=dataclasses.replace(LegParams(), ankle_spring_stiffness=-0.1)),
            "leg.ankle_spring_stiffness",
            ">= 0",
        ),
        (
            dict(actuator=dataclasses.replace(ActuatorParams(), gearbox_efficiency=1.5)),
            "actuator.gearbox_efficiency",
            "(0, 1]",
        ),
    ],
)
def test_raven_params_refuse_impossible_values(params, name, message):
    """A negative or NaN mass used to build a URDF without the body's inertia."""
    with pytest.raises(ConfigError) as info:
        RavenParams(**params)
    assert name in str(info.value) and message in str(info.value)


def test_the_default_parameters_pass_their_own_checks():
    RavenParams()  # every paper value and assumption is in range


def test_legged_robot_refuses_what_is_not_a_model_or_a_feet_mapping():
    from raven_wbc.exceptions import ModelError
    from raven_wbc.robots.legged import legged_robot

    model = load_raven("3d").model
    with pytest.raises(ModelError, match="pinocchio.Model, got str"):
        legged_robot("solo", {"fl": ["toe_tip_left"]}, name="x")
    with pytest.raises(ModelError, match="feet must map foot names"):
        legged_robot(model, 5, name="x")
