"""Simulation: the semi-implicit integrator with contact switching and its log."""

from raven_wbc.sim.log import Event, SimLog
from raven_wbc.sim.simulator import SimSettings, Simulator

__all__ = ["Event", "SimLog", "SimSettings", "Simulator"]
