"""The simulator's log rows: allocated in chunks, every row kept, truncated to the run."""

from __future__ import annotations

import numpy as np

from raven_wbc import initial_contact
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.sim import SimLog, SimSettings, Simulator
from raven_wbc.sim.log import SERIES
from raven_wbc.sim.simulator import _LogRows

DT = 1e-5


def drop(steps: int) -> SimLog:
    """A passive drop onto the ground of ``steps`` integration steps (touchdown inside)."""
    robot = load_raven("planar")
    q0 = robot.q0.copy()
    q0[1] += 0.002
    v0 = robot.velocity(q0, 0.1, -0.5, 0.0, 0.0, 0.0, 0.0)
    settings = SimSettings(dt=DT, control_period=1e-3, duration=steps * DT)
    return Simulator(robot, settings).run(q0, v0, initial_contact(robot, q0, "FLIGHT"))


def test_a_log_longer_than_its_first_chunk_keeps_every_row():
    short = drop(_LogRows.CHUNK - 1)  # exactly one chunk of rows
    long = drop(_LogRows.CHUNK + 100)  # grows once
    assert len(short) == _LogRows.CHUNK and len(long) == _LogRows.CHUNK + 101
    assert long.events_of("touchdown")
    for name in SERIES:
        x, y = getattr(long, name), getattr(short, name)
        assert x.dtype == y.dtype and x.shape[1:] == y.shape[1:], name
        assert x.flags.c_contiguous, name
        # The simulation is causal: the common steps are the same, bit for bit.
        assert np.array_equal(x[: len(short)], y), name
    np.testing.assert_array_equal(long.t, np.arange(len(long)) * DT)
    assert np.all(np.abs(np.diff(long.q[:, 1])) < 1e-4)  # no zero row after the growth
    assert long.phase_codes.dtype.kind == "i"
