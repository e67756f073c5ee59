"""The simulator on terrain: a point lands on the surface under it (a box's top, a gap's
floor), the same motion as on flat ground shifted by the surface's height; a wall met from the
side, or a foot across an edge, is an error; a point sliding off an edge lifts off."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from raven_wbc import ConfigError, StateError, TerrainCollisionError
from raven_wbc.controllers import ZeroTorque
from raven_wbc.core.contact import initial_contact, with_body_contacts
from raven_wbc.core.terrain import Terrain, TerrainPiece
from raven_wbc.experiments.run import run as run_scenario
from raven_wbc.experiments.scenario import Scenario
from raven_wbc.robots.raven.model import BODY_CONTACTS, load_raven
from raven_wbc.sim.simulator import SimSettings, Simulator

ALL_Y = (-math.inf, math.inf)


@pytest.fixture(scope="module")
def robot():
    return load_raven("planar")


def positions(robot, q, names):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return {n: data.oMf[robot.frame_id(n)].translation.copy() for n in names}


def level_body(robot, x=0.0, z=0.02):
    """Body level at height z (m) of its contact points, legs raised above it."""
    return robot.configuration(x, z, 0.0, math.radians(90), math.radians(60), 0.0)


def simulate(robot, q0, terrain=None, v0=None, duration=0.3, friction=None, contact=None):
    """A passive run (zero torque, no aerodynamics); ``contact`` default: all in flight."""
    return Simulator(
        robot,
        SimSettings(duration=duration, friction=friction),
        controller=ZeroTorque(robot),
        forces=robot.external_force_model(aero=False),
        terrain=terrain,
    ).run(
        q0,
        np.zeros(robot.nv) if v0 is None else v0,
        initial_contact(robot, q0, "FLIGHT") if contact is None else contact,
    )


def lifted(robot, q, dz):
    out = np.array(q, dtype=float)
    out[1] += dz  # the planar model's base z
    return out


@pytest.mark.parametrize(("kind", "surface"), [("box", 0.1), ("gap", -0.05)])
def test_a_drop_onto_a_piece_is_the_flat_drop_shifted_by_its_height(robot, kind, surface):
    """Over a box top (or a gap floor) wider than the robot, the run is the flat ground's
    with every height shifted by the surface's: same events at the same times, same
    trajectory; the terrain changes where the ground is, nothing else. (Over the first
    0.15 s: the flailing legs' stop impacts later make the rounding of z + h grow.)"""
    q0 = level_body(robot)
    flat = simulate(robot, q0, duration=0.15)
    piece = TerrainPiece("piece", kind, (-1.0, 1.0), ALL_Y, surface)
    shifted = simulate(robot, lifted(robot, q0, surface), Terrain((piece,)), duration=0.15)
    assert [(e.kind, e.foot, e.element) for e in shifted.events] == [
        (e.kind, e.foot, e.element) for e in flat.events
    ]
    assert {e.foot for e in flat.events_of("touchdown")} >= {"tail_tip", "nose"}
    times = np.array([e.time_s for e in flat.events])
    assert np.allclose([e.time_s for e in shifted.events], times, atol=1e-7)
    expected = flat.q.copy()
    expected[:, 1] += surface
    assert np.allclose(shifted.q, expected, atol=1e-6)
    final = positions(robot, shifted.q[-1], ("tail_tip", "nose"))
    assert final["tail_tip"][2] == pytest.approx(surface, abs=5e-4)  # resting, to the drift
    assert final["nose"][2] == pytest.approx(surface, abs=5e-4)


def test_a_box_narrower_than_the_body_holds_the_points_over_it(robot):
    """A box under the nose only: the nose lands on its top, the tail on the ground."""
    box = TerrainPiece("block", "box", (0.1, 0.4), ALL_Y, 0.03)
    q0 = level_body(robot, z=0.05)
    log = simulate(robot, q0, Terrain((box,)), duration=0.5)
    down = {e.foot for e in log.events_of("touchdown")}
    assert {"tail_tip", "nose"} <= down
    final = positions(robot, log.q[-1], ("tail_tip", "nose"))
    assert final["nose"][2] == pytest.approx(0.03, abs=2e-4)
    assert final["tail_tip"][2] == pytest.approx(0.0, abs=2e-4)
    assert log.body_forces[-1].reshape(-1, 3)[:, 2].min() >= 0.0


def test_a_wall_met_from_the_side_is_an_error_at_the_time_it_is_met(robot):
    """Body flying low toward a box whose top is above its nose: the nose reaches the wall.
    The flat run gives the time the nose crosses the box's near edge under its top."""
    q0 = level_body(robot, x=-0.28, z=0.08)
    v0 = np.zeros(robot.nv)
    v0[0] = 1.0
    flat = simulate(robot, q0, v0=v0, duration=0.2)
    nose = robot.frame_id("nose")
    data = robot.model.createData()
    crossing = None
    for t, q in zip(flat.t, flat.q, strict=True):
        pin.framesForwardKinematics(robot.model, data, q)
        if data.oMf[nose].translation[0] >= 0.0:
            crossing = t
            assert 0.0 < data.oMf[nose].translation[2] < 0.1  # under the wall's top
            break
    assert crossing is not None
    wall = Terrain((TerrainPiece("step", "box", (0.0, 0.5), ALL_Y, 0.1),))
    side = "nose tip: moved from over 'ground' into the side of 'step'"
    with pytest.raises(TerrainCollisionError, match=side) as err:
        simulate(robot, q0, wall, v0=v0, duration=0.2)
    assert err.value.surface == "step"
    assert err.value.point == "nose tip"
    assert err.value.time_s == pytest.approx(crossing, abs=1.5 * 5e-4)


def test_a_point_sliding_off_an_edge_lifts_off_and_lands_below(robot):
    """Frictionless box top, body resting on it and moving forward: the nose slides past the
    box's far edge and lifts off ('slid off'), then lands on the ground beyond."""
    box = TerrainPiece("table", "box", (-1.0, 0.3), ALL_Y, 0.05)
    q0 = level_body(robot, z=0.05)
    v0 = np.zeros(robot.nv)
    v0[0] = 0.5
    state = with_body_contacts(robot, initial_contact(robot, q0, "FLIGHT"), q0, Terrain((box,)))
    assert {fc.ground_height for fc in state.feet[1:]} == {0.05}
    assert state.feet[1].touching and state.feet[2].touching  # tail and nose on the top
    log = simulate(robot, q0, Terrain((box,)), v0=v0, duration=0.6, friction=0.0)
    off = [e for e in log.events if e.rule == "slid off the edge of 'table'"]
    assert off and off[0].foot == "nose" and off[0].kind == "liftoff"
    # When it slid off, the nose was past the edge (within one step's travel).
    k = int(np.searchsorted(log.t, off[0].time_s))
    x = positions(robot, log.q[k], ("nose",))["nose"][0]
    assert 0.3 <= x <= 0.3 + 0.6 * 5e-4 * 2
    later = [e for e in log.events_of("touchdown") if e.foot == "nose" and e.time_s > off[0].time_s]
    assert later  # it came down again: on the ground below
    k = int(np.searchsorted(log.t, later[0].time_s))
    assert positions(robot, log.q[k], ("nose",))["nose"][2] < 0.05


def test_a_start_on_the_wrong_surface_is_refused(robot):
    """Feet flat on z = 0 where the terrain has a box under them."""
    q0 = robot.q0
    contact = initial_contact(robot, q0, "FLAT")
    under = Terrain((TerrainPiece("box", "box", (-1.0, 1.0), ALL_Y, 0.02),))
    with pytest.raises(StateError, match="the terrain under it is 'box' at 0.02 m"):
        with_body_contacts(robot, contact, q0, under)
    # A gap under the feet: they stand on ground at 0 but the surface is the gap's floor.
    pit = Terrain((TerrainPiece("pit", "gap", (-1.0, 1.0), ALL_Y, -0.1),))
    with pytest.raises(StateError, match="'pit' at -0.1 m"):
        with_body_contacts(robot, contact, q0, pit)


def test_the_simulator_refuses_a_terrain_of_the_wrong_type(robot):
    from raven_wbc import SimulationError

    with pytest.raises(SimulationError, match="terrain must be a raven_wbc.core.terrain.Terrain"):
        Simulator(robot, terrain=0.26)  # type: ignore[arg-type]


SCENARIO = {
    "name": "drop_on_box",
    "robot": "raven_planar",
    "behaviour": "takeoff",
    "controller": "hold",
    "initial": {"pose": "paper", "height": 0.3, "phase": "FLIGHT"},
    "sim": {"duration_s": 0.4, "aero": False},
}


def test_a_scenario_drop_onto_a_box_lands_the_feet_on_its_top():
    """The passive drop with a box under the robot: the feet land on its top, nothing goes
    under it, and the first touchdown comes when the fall to the top takes (earlier than on
    the ground by the box's height)."""
    table = {**SCENARIO, "terrain": [{"kind": "box", "x_m": [-0.5, 0.5], "height_m": 0.1}]}
    on_box = run_scenario(Scenario.from_dict(table))
    flat = run_scenario(Scenario.from_dict(SCENARIO))
    assert on_box.summary.feet_final_surface == {"leg": "box_0"}  # the default name
    assert flat.summary.feet_final_surface == {"leg": "ground"}
    assert on_box.summary.gaps_cleared == {} == flat.summary.gaps_cleared
    first = on_box.log.events_of("touchdown")[0]
    flat_first = flat.log.events_of("touchdown")[0]
    assert first.foot == "leg"
    assert first.time_s < flat_first.time_s
    robot = load_raven("planar")
    data = robot.model.createData()
    names = (*BODY_CONTACTS, "toe_joint_point", "toe_tip")

    def lowest_of(log):
        out = np.inf
        for q in log.q:
            pin.framesForwardKinematics(robot.model, data, q)
            out = min(out, min(data.oMf[robot.frame_id(n)].translation[2] for n in names))
        return out

    lowest = lowest_of(on_box.log)
    # The fall to the top, as on flat ground from 0.1 m lower: the first touchdown at the
    # same time, and the same lowest point (the landing's contact drift, about 3 mm) 0.1 m up.
    lower = {**SCENARIO, "initial": {**SCENARIO["initial"], "height": 0.2}}
    shifted = run_scenario(Scenario.from_dict(lower)).log
    assert first.time_s == pytest.approx(shifted.events_of("touchdown")[0].time_s, abs=1e-9)
    lowest_flat = lowest_of(shifted)
    assert -0.005 < lowest_flat < 0.0
    assert lowest - 0.1 == pytest.approx(lowest_flat, abs=2e-4)


@pytest.mark.parametrize(
    ("terrain", "message"),
    [
        ({"kind": "box", "x_m": [0.5, 0.8]}, "missing key.*height_m"),
        ({"kind": "hill", "x_m": [0.5, 0.8]}, "kind must be one of box, gap"),
        ({"kind": "box", "x_m": [0.5, 0.8], "height_m": -0.2}, "height_m must be > 0"),
        ({"kind": "gap", "x_m": [0.5, 0.8], "depth_m": 0.1, "height_m": 1.0}, "height_m"),
        ({"kind": "gap", "x_m": [0.5], "depth_m": 0.1}, "x_m"),
        ({"kind": "box", "x_m": [0.8, 0.5], "height_m": 0.1}, "x_min < x_max"),
        ({"kind": "box", "x_m": [0.5, 0.8], "height_m": 0.1, "slope": 3}, "slope"),
    ],
)
def test_a_malformed_terrain_table_names_what_is_wrong(terrain, message):
    table = {**SCENARIO, "terrain": [terrain]}
    with pytest.raises(ConfigError, match=message):
        Scenario.from_dict(table)


def test_terrain_and_per_foot_ground_heights_are_exclusive():
    table = {
        **SCENARIO,
        "contact": {"ground_height": 0.01},
        "terrain": [{"kind": "box", "x_m": [0.5, 0.8], "height_m": 0.1}],
    }
    with pytest.raises(ConfigError, match="give one"):
        Scenario.from_dict(table)


def test_terrain_must_be_an_array_of_tables():
    with pytest.raises(ConfigError, match=r"\[\[terrain\]\]"):
        Scenario.from_dict({**SCENARIO, "terrain": {"kind": "box"}})


def test_a_foot_sliding_off_entirely_is_a_take_off(robot):
    """The crouch on a frictionless table, sliding backward: the toe joint point, then the
    tip slide off its rear edge; the last one's slide-off is the take-off instant."""
    from dataclasses import replace

    q0 = np.array(robot.q0, dtype=float)
    q0[1] += 0.05
    feet_x = [p[0] for p in positions(robot, q0, ("toe_joint_point", "toe_tip")).values()]
    table = TerrainPiece("table", "box", (min(feet_x) - 0.003, 1.0), ALL_Y, 0.05)
    flat = initial_contact(robot, q0, "FLAT")
    contact = flat.with_feet([replace(f, ground_height=0.05) for f in flat.feet])
    v0 = np.zeros(robot.nv)
    v0[0] = -1.0
    log = simulate(
        robot, q0, Terrain((table,)), v0=v0, duration=0.08, friction=0.0, contact=contact
    )
    off = [e for e in log.events if e.rule == "slid off the edge of 'table'"]
    assert [e.element for e in off] == ["joint_point", "tip"]
    assert off[1].phase_after == "FLIGHT"
    takeoffs = log.events_of("takeoff")
    assert takeoffs and takeoffs[0].time_s == pytest.approx(off[1].time_s)
