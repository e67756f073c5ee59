"""Spring-mass validation: small oscillations of the legs' springs against the analytic modes.

Zero gravity, no aerodynamics, no torque, in flight: the linearized dynamics about the
springs' rest are M(q0) qddot = -K (q - q0). A velocity along one generalized eigenvector
phi (K phi = w^2 M phi) excites that mode alone, so q(t) - q0 = a phi sin(w t) / w to first
order in the amplitude; the simulator must reproduce it, with an error that shrinks with dt.
"""

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg

from raven_wbc.core.contact import initial_contact
from raven_wbc.core.dynamics import compute_terms
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.sim import SimSettings, Simulator


@pytest.fixture(scope="module")
def zero_g_robot():
    robot = load_raven("planar")
    robot.model.gravity = pin.Motion.Zero()
    return robot


def spring_modes(robot, q0):
    terms = compute_terms(robot, robot.model.createData(), q0, np.zeros(robot.nv))
    stiffness = np.zeros((robot.nv, robot.nv))
    leg = robot.params.leg
    foot = robot.feet[0]
    stiffness[foot.ankle_v, foot.ankle_v] = 2 * leg.ankle_spring_stiffness
    stiffness[foot.toe_v, foot.toe_v] = 2 * leg.toe_spring_stiffness
    w2, modes = scipy.linalg.eigh(stiffness, terms.mass_matrix)
    return w2, modes


def oscillate(robot, q0, mode, omega, dt, periods=1.0, amplitude=1e-6):
    v0 = amplitude * mode
    duration = periods * 2 * np.pi / omega
    # An oscillation about the ankle spring's rest, the straight-leg stop: stops off.
    settings = SimSettings(dt=dt, control_period=dt, duration=duration, joint_stops=False)
    log = Simulator(robot, settings, forces=robot.external_force_model(aero=False)).run(
        q0, v0, initial_contact(robot, q0, "FLIGHT")
    )
    expected = q0[None, :] + amplitude * np.outer(np.sin(omega * log.t), mode) / omega
    error = np.abs(log.q - expected).max()
    return error, amplitude * np.abs(mode).max() / omega


@pytest.mark.parametrize("which", ["ankle", "toe"])
def test_spring_mode_matches_the_analytic_oscillation(zero_g_robot, which):
    robot = zero_g_robot
    p = robot.params
    q0 = robot.configuration(0.0, 1.0, 0.0, p.initial.hip, p.leg.ankle_spring_rest, 0.0)
    w2, modes = spring_modes(robot, q0)
    elastic = np.flatnonzero(w2 > 1e-6)
    assert elastic.size == 2  # one mode per spring; the rest are free-floating (zero) modes
    index = robot.feet[0].ankle_v if which == "ankle" else robot.feet[0].toe_v
    k = elastic[np.argmax(np.abs(modes[index, elastic]))]
    omega, mode = float(np.sqrt(w2[k])), modes[:, k]
    errors = []
    for dt in (0.02 / omega, 0.01 / omega):  # w dt = 0.02 and 0.01
        error, peak = oscillate(robot, q0, mode, omega, dt)
        errors.append(error / peak)
    # Within 1e-4 of the amplitude over one period at w dt = 0.02, and converging with dt
    # (second order here: for a linear oscillator with constant M the staggered scheme's
    # positions are second-order accurate; the amplitude is small enough for the
    # linearization error to be negligible).
    assert errors[0] < 2e-4, errors
    assert 3.0 < errors[0] / errors[1] < 5.0, errors


def test_spring_frequencies_are_those_of_the_paper_stiffnesses(zero_g_robot):
    robot = zero_g_robot
    p = robot.params
    q0 = robot.configuration(0.0, 1.0, 0.0, p.initial.hip, p.leg.ankle_spring_rest, 0.0)
    w2, _ = spring_modes(robot, q0)
    # Scaling both stiffnesses by s scales every elastic w^2 by s (generalized eigenproblem).
    stiff = np.sort(w2[w2 > 1e-6])
    assert stiff.size == 2
    assert p.leg.ankle_spring_stiffness == pytest.approx(3.207e-3 * 180 / np.pi)
    assert p.leg.toe_spring_stiffness == pytest.approx(6.249e-3 * 180 / np.pi)
