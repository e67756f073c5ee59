"""Feet of three or more points: a flat sole given as its corners.

A rigid sole on three or more non-collinear points gives exactly six independent rows (a
support triangle of its active points), its unilaterality is its support polygon's (the
centre of pressure inside the hull of the active points), and the simulator engages and
releases its corners one by one like any other point. Checked on a box built here (a sole of
0.21 m x 0.13 m, talos_legs' sole) and on talos_legs itself with four-corner soles.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import nnls

from raven_wbc.core.contact import (
    FootContact,
    Phase,
    contact_constraints,
    initial_contact,
    max_constraint_rows,
    max_support_rows,
    phase_elements,
    phase_name,
)
from raven_wbc.core.dynamics import compute_terms, unilateral_dynamics
from raven_wbc.core.feet import Element, Foot, SolePoint
from raven_wbc.core.model import RobotModel
from raven_wbc.exceptions import ModelError, StateError, UnknownNameError
from raven_wbc.robots.legged import ContactPoint, legged_robot
from raven_wbc.sim.log import SimLog
from raven_wbc.sim.simulator import ExternalPush, SimSettings, Simulator

HALF_LENGTH, HALF_WIDTH = 0.105, 0.065  # m: talos_legs' sole box is 0.21 m x 0.13 m
HEIGHT, MASS, MAST = 0.05, 2.0, 0.3  # box height (m), mass (kg), push point above its centre
G = 9.81
WEIGHT = MASS * G
CORNERS = [(x, y) for x in (-HALF_LENGTH, HALF_LENGTH) for y in (-HALF_WIDTH, HALF_WIDTH)]
"""Corner k of the sole: 0 (-x, -y), 1 (-x, +y), 2 (+x, -y), 3 (+x, +y)."""


def box_model() -> pin.Model:
    """A free box (no joints), its frame ``mast`` above its centre."""
    model = pin.Model()
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")
    model.addJointFrame(root)
    inertia = pin.Inertia.FromBox(MASS, 2 * HALF_LENGTH, 2 * HALF_WIDTH, HEIGHT)
    model.appendBodyToJoint(root, inertia, pin.SE3.Identity())
    mast = pin.SE3(np.eye(3), np.array([0.0, 0.0, MAST]))
    model.addFrame(pin.Frame("mast", root, 1, mast, pin.FrameType.OP_FRAME))
    return model


def box_robot(points: list[tuple[float, float]]) -> RobotModel:
    """The box on the foot ``points`` (x, y) of its bottom face."""
    feet = {"sole": [ContactPoint("root_joint", (x, y, -HEIGHT / 2)) for x, y in points]}
    return legged_robot(box_model(), feet, name="box", actuated=[])


@pytest.fixture(scope="module")
def box():
    return box_robot(CORNERS)


def rows_at(robot, q, state, v=None):
    v = np.zeros(robot.nv) if v is None else v
    data = robot.model.createData()
    terms = compute_terms(robot, data, q, v)
    return data, terms, contact_constraints(robot, data, q, v, state)


def roll_of(q: np.ndarray) -> float:
    return float(pin.rpy.matrixToRpy(pin.Quaternion(q[3:7]).normalized().toRotationMatrix())[0])


# ------------------------------------------------------------------------- rows and statics
def test_a_flat_sole_gives_six_independent_rows_and_carries_the_weight(box):
    state = initial_contact(box, box.q0, "FLAT")
    assert state.phase_names == ("FLAT",) and state.phases == (Phase.FLAT,)
    data, terms, cons = rows_at(box, box.q0, state)
    assert cons.size == 6 and np.linalg.matrix_rank(cons.jacobian) == 6
    assert cons.normal_rows.size == 0  # the sole's unilaterality is its polygon's
    assert cons.support.shape == (4, 6) and len(cons.support_kinds) == 4
    result, final, released = unilateral_dynamics(
        box, data, box.q0, np.zeros(box.nv), terms, state, np.zeros(box.nv)
    )
    assert not released and final.phase_names == ("FLAT",)
    np.testing.assert_allclose(result.acceleration, 0.0, atol=1e-12)
    normals = result.forces[[k for k, r in enumerate(cons.kinds) if r.axis == "z"]]
    assert normals.sum() == pytest.approx(WEIGHT, rel=1e-12)
    assert normals.min() >= -1e-9 * WEIGHT
    tangential = result.forces[[k for k, r in enumerate(cons.kinds) if r.axis in "xy"]]
    np.testing.assert_allclose(tangential, 0.0, atol=1e-9)
    # the centre of pressure is the sole's centre, well inside every edge
    assert (cons.support @ result.forces > 0.2 * WEIGHT).all()


def test_a_resting_box_stays_flat_with_every_corner_pushing(box):
    log = Simulator(box, SimSettings(duration=0.3)).run(
        box.q0, np.zeros(box.nv), initial_contact(box, box.q0, "FLAT")
    )
    assert not log.events and set(log.phases()) == {"FLAT"}
    assert log.contact_forces.shape[1] == 3 * 4 + 1 and log.points_per_foot == 4
    points = log.foot_point_forces()
    assert points.shape == (len(log), 1, 4, 3)
    assert points[..., 2].min() >= -1e-9 * WEIGHT
    normal, tangential = log.foot_forces()
    np.testing.assert_allclose(normal, WEIGHT, rtol=1e-9)
    np.testing.assert_allclose(tangential, 0.0, atol=1e-9)
    assert np.abs(log.q[-1] - box.q0).max() < 1e-9


def test_support_rows_say_whether_the_load_can_be_split_among_the_corners(box):
    """S f >= 0 exactly when non-negative corner forces carry the rows' normal load."""
    state = initial_contact(box, box.q0, "FLAT")
    _, _, cons = rows_at(box, box.q0, state)
    z_rows = [k for k, r in enumerate(cons.kinds) if r.axis == "z"]
    carriers = [cons.kinds[k].element.index for k in z_rows]
    xy = np.array(CORNERS)
    rng = np.random.default_rng(3)
    agree = {True: 0, False: 0}
    for _ in range(400):
        f = np.zeros(cons.size)
        f[z_rows] = rng.normal(1.0, 1.0, size=3)
        if f[z_rows].sum() <= 0.1:
            continue
        # the load (F_z and its first moments) and the best split among the four corners
        load = np.r_[f[z_rows].sum(), f[z_rows] @ xy[carriers]]
        split = np.vstack([np.ones(4), xy.T])
        _, residual = nnls(split, load)
        feasible = residual < 1e-9
        assert bool((cons.support @ f >= -1e-12).all()) == feasible
        agree[feasible] += 1
    assert agree[True] > 50 and agree[False] > 50


def test_the_support_triangle_moves_to_the_centre_of_pressure(box):
    """A moment about x moves the CoP out of the default triangle (corners 0, 1, 2): the
    solve moves the triangle so that every carrier pushes, with the same motion (none)."""
    state = initial_contact(box, box.q0, "FLAT")
    data, terms, cons = rows_at(box, box.q0, state)
    assert {cons.kinds[k].element.index for k in range(cons.size)} == {0, 1, 2}
    moment = np.zeros(box.nv)
    moment[3] = -0.5 * WEIGHT * HALF_WIDTH  # CoP half-way to the +y edge (corners 1, 3)
    moment[4] = 0.5 * WEIGHT * HALF_LENGTH  # and to the +x edge (corners 2, 3)
    result, final, released = unilateral_dynamics(
        box, data, box.q0, np.zeros(box.nv), terms, state, moment
    )
    assert not released and final.phase_names == ("FLAT",)
    np.testing.assert_allclose(result.acceleration, 0.0, atol=1e-9)
    kinds = result.constraints.kinds
    assert SolePoint(3, 4) in final.feet[0].support
    normals = {
        k.element.index: f for k, f in zip(kinds, result.forces, strict=True) if k.axis == "z"
    }
    assert min(normals.values()) >= -1e-9 * WEIGHT
    assert sum(normals.values()) == pytest.approx(WEIGHT, rel=1e-12)
    cop = sum(f * np.array(CORNERS[i]) for i, f in normals.items()) / WEIGHT
    np.testing.assert_allclose(cop, [0.5 * HALF_LENGTH, 0.5 * HALF_WIDTH], atol=1e-9)


# ------------------------------------------------------------------------- moments, tipping
def test_a_sole_resists_a_moment_about_its_heel_toe_line_that_a_line_foot_cannot():
    """A sideways push high above the foot: the four-corner sole holds it (its CoP moves
    towards the +y edge), the heel-toe line of the same box rolls over."""
    push = [ExternalPush("mast", (0.0, 2.0, 0.0), 0.05, 1.0)]  # 2 N x 0.325 m < W x 0.065 m
    settings = SimSettings(duration=0.5)
    sole = box_robot(CORNERS)
    log = Simulator(sole, settings, pushes=push).run(
        sole.q0, np.zeros(sole.nv), initial_contact(sole, sole.q0, "FLAT")
    )
    assert not log.events and set(log.phases()) == {"FLAT"}
    assert max(abs(roll_of(q)) for q in log.q) < 1e-9
    points = log.foot_point_forces()[-1, 0]
    assert points[:, 2].min() >= -1e-9 * WEIGHT
    assert points[[1, 3], 2].sum() > points[[0, 2], 2].sum()  # loaded towards +y
    line = box_robot([(-HALF_LENGTH, 0.0), (HALF_LENGTH, 0.0)])
    assert [e for e, _ in line.feet[0].points] == [Element.JOINT_POINT, Element.TIP]
    rolled = Simulator(line, settings, pushes=push).run(
        line.q0, np.zeros(line.nv), initial_contact(line, line.q0, "FLAT")
    )
    assert max(abs(roll_of(q)) for q in rolled.q) > 0.1


def test_tipping_the_sole_onto_an_edge_releases_the_lifted_corners_and_it_lands_back(box):
    """5 N for 0.1 s at the mast tips the box onto its +y edge (corners 1, 3): corners 0 and
    2 lift off, it rocks back, and they touch down again."""
    push = [ExternalPush("mast", (0.0, 5.0, 0.0), 0.05, 0.1)]
    log = Simulator(box, SimSettings(duration=0.6), pushes=push).run(
        box.q0, np.zeros(box.nv), initial_contact(box, box.q0, "FLAT")
    )
    lifts = log.events_of("liftoff")
    assert sorted(e.element for e in lifts) == ["point0", "point2"]
    assert lifts[-1].phase_after == "POINTS_1_3"
    assert all(0.045 <= e.time_s <= 0.0505 for e in lifts)
    downs = log.events_of("touchdown")
    assert sorted(e.element for e in downs) == ["point0", "point2"]
    assert downs[-1].phase_after == "FLAT" and downs[0].time_s > lifts[-1].time_s + 0.1
    assert not log.events_of("takeoff")  # the +y edge never left the ground
    phases = np.array(log.phases())
    tipped = phases == "POINTS_1_3"
    assert tipped.sum() > 100 and "POINTS_1_3" in log.phase_names
    assert max(abs(roll_of(q)) for q in log.q) > 0.05
    points = log.foot_point_forces()[:, 0]
    assert not points[tipped][:, [0, 2]].any()  # the lifted corners carry nothing
    assert points[tipped][:, [1, 3], 2].min() >= -1e-9 * WEIGHT
    assert phases[-1] == "FLAT" and abs(roll_of(log.q[-1])) < 1e-4  # Baumgarte settling


def test_a_sole_dropped_flat_touches_down_on_all_corners(box):
    q0 = box.q0.copy()
    q0[2] += 0.01
    state = initial_contact(box, q0, "FLIGHT")
    assert state.phase_names == ("FLIGHT",) and not state.in_contact
    log = Simulator(box, SimSettings(duration=0.3)).run(q0, np.zeros(box.nv), state)
    downs = log.events_of("touchdown")
    assert sorted(e.element for e in downs) == [f"point{k}" for k in range(4)]
    assert len({e.time_s for e in downs}) == 1 and downs[-1].phase_after == "FLAT"
    assert log.phases()[-1] == "FLAT" and not log.events_of("liftoff")
    assert log.foot_point_forces()[..., 2].min() >= -1e-9 * WEIGHT
    np.testing.assert_allclose(log.foot_forces()[0][-1], WEIGHT, rtol=1e-3)


def test_a_sole_thrown_up_takes_off_and_lands_flat(box):
    """Moving up at 0.5 m/s from FLAT: every corner would pull, all four lift off (the
    take-off is the last one's release), and the box lands flat on all four again."""
    v0 = np.zeros(box.nv)
    v0[2] = 0.5
    log = Simulator(box, SimSettings(duration=0.3)).run(
        box.q0, v0, initial_contact(box, box.q0, "FLAT")
    )
    lifts = log.events_of("liftoff")
    assert sorted(e.element for e in lifts) == [f"point{k}" for k in range(4)]
    assert lifts[-1].phase_after == "FLIGHT"
    takeoffs = log.events_of("takeoff")
    assert len(takeoffs) == 1 and takeoffs[0].time_s == max(e.time_s for e in lifts)
    downs = log.events_of("touchdown")
    flight = 2 * 0.5 / G  # s, up and down again
    assert sorted(e.element for e in downs) == [f"point{k}" for k in range(4)]
    assert downs[0].time_s == pytest.approx(flight, abs=2e-3)
    assert log.phases()[-1] == "FLAT"


# ------------------------------------------------------------------------- talos_legs
@pytest.fixture(scope="module")
def talos():
    example_robot_data = pytest.importorskip("example_robot_data")
    wrapper = example_robot_data.load("talos_legs")
    corners = [(x, y, 0.0) for x, y in CORNERS]
    feet = {s: [ContactPoint(f"{s}_sole_link", c) for c in corners] for s in ("left", "right")}
    q0 = level_soles(
        wrapper.model,
        wrapper.model.referenceConfigurations["half_sitting"],
        ["left_sole_link", "right_sole_link"],
    )
    robot = legged_robot(wrapper.model, feet, name="talos_soles", q0=q0, base_frame="base_link")
    return wrapper, robot


def level_soles(model: pin.Model, q: np.ndarray, frames: list[str]) -> np.ndarray:
    """``q`` with the sole frames flat and at one height (Gauss-Newton on the leg joints).

    half_sitting's soles are tilted by about 2 mrad: their corners are 0.2 mm apart in
    height, too much to start on all of them.
    """
    q = q.copy()
    data = model.createData()
    for _ in range(20):
        pin.framesForwardKinematics(model, data, q)
        pin.computeJointJacobians(model, data, q)
        ids = [model.getFrameId(f) for f in frames]
        height = np.mean([data.oMf[i].translation[2] for i in ids])
        err, jac = [], []
        for i in ids:
            roll, pitch, _ = pin.rpy.matrixToRpy(data.oMf[i].rotation)
            frame_jac = pin.getFrameJacobian(model, data, i, pin.LOCAL_WORLD_ALIGNED)
            err += [roll, pitch, data.oMf[i].translation[2] - height]
            jac += [frame_jac[3], frame_jac[4], frame_jac[2]]
        if np.abs(err).max() < 1e-13:
            break
        jac_arr = np.array(jac)
        jac_arr[:, :6] = 0.0  # the legs move, the base does not
        q = pin.integrate(model, q, -np.linalg.pinv(jac_arr) @ np.array(err))
    return q


def test_talos_sole_corners_are_its_urdf_sole_box(talos):
    """The corners (+-0.105, +-0.065) are the ankle link's collision box in
    example-robot-data's talos_reduced_box.urdf (0.21 x 0.13 x 0.02 m, centred under the
    ankle; its bottom face is 3 mm below the sole frame, neglected as the line feet do)."""
    import xml.etree.ElementTree as ET
    from pathlib import Path

    from example_robot_data.robots_loader import getModelPath

    sub = "talos_data/robots/talos_reduced_box.urdf"
    root = ET.parse(Path(getModelPath(sub)) / sub).getroot()
    link = next(lk for lk in root.iter("link") if lk.get("name") == "leg_left_6_link")
    box = link.find("collision/geometry/box")
    assert box is not None
    size = [float(x) for x in str(box.get("size")).split()]
    np.testing.assert_allclose(size[:2], [2 * HALF_LENGTH, 2 * HALF_WIDTH])
    origin = link.find("collision/origin")
    assert origin is not None
    np.testing.assert_allclose([float(x) for x in str(origin.get("xyz")).split()][:2], 0.0)
    wrapper, robot = talos
    left = robot.feet[0]
    assert [e for e, _ in left.points] == [SolePoint(k, 4) for k in range(4)]
    sole = np.array(left.sole)
    lengths = np.linalg.norm(sole[:, None] - sole[None], axis=2)
    np.testing.assert_allclose(lengths[0, 3], 2 * np.hypot(HALF_LENGTH, HALF_WIDTH))


def test_talos_soles_rows_in_double_and_single_stance(talos):
    _, robot = talos
    q = robot.q0
    both = initial_contact(robot, q, "FLAT")
    _, _, cons = rows_at(robot, q, both)
    assert cons.size == 12 and np.linalg.matrix_rank(cons.jacobian) == 12
    assert cons.support.shape == (8, 12)
    assert max_constraint_rows(robot) == 12 and max_support_rows(robot) == 8
    single = both.with_feet([both.feet[0], FootContact(ground_height=0.0)])
    _, _, one = rows_at(robot, q, single)
    assert one.size == 6 and np.linalg.matrix_rank(one.jacobian) == 6
    assert {k.foot for k in one.kinds} == {0}


def test_talos_single_stance_sole_carries_a_moment_about_its_heel_toe_line(talos):
    """Statics on one foot: a load of 300 N with a 9 N m moment about the sole's heel-toe
    axis (CoP 3 cm to the side) is a ground reaction of the four-corner sole, every corner
    pushing; the same foot as a heel-toe line has no reaction to that moment at all."""
    wrapper, soles = talos
    line_feet = {
        s: [ContactPoint(f"{s}_sole_link", (x, 0.0, 0.0)) for x in (-HALF_LENGTH, HALF_LENGTH)]
        for s in ("left", "right")
    }
    lines = legged_robot(
        wrapper.model, line_feet, name="talos_lines", q0=soles.q0, base_frame="base_link"
    )
    wrench = np.array([0.0, 0.0, 300.0, 9.0, 0.0, 0.0])  # at the left sole frame, its axes
    for robot, holds in ((soles, True), (lines, False)):
        q = robot.q0
        flat = initial_contact(robot, q, "FLAT")
        single = flat.with_feet([flat.feet[0], FootContact()])
        data, _, cons = rows_at(robot, q, single)
        sole = robot.model.getFrameId("left_sole_link")
        frame_jac = pin.getFrameJacobian(robot.model, data, sole, pin.LOCAL)
        generalized = frame_jac.T @ wrench
        forces, *_ = np.linalg.lstsq(cons.jacobian.T, generalized, rcond=None)
        residual = np.linalg.norm(cons.jacobian.T @ forces - generalized)
        if holds:
            assert residual < 1e-9 * np.linalg.norm(generalized)
            assert (cons.support @ forces > 0.0).all()  # inside the sole: every corner pushes
        else:
            assert residual > 0.5 * 9.0  # the moment about the line has no reaction


def test_hqp_stands_talos_on_four_corner_soles(talos):
    from raven_wbc.controllers.definition import ControllerDefinition, build_controller
    from raven_wbc.controllers.hqp.limits import SupportPolygon
    from raven_wbc.references.balance import BalanceReference

    _, robot = talos
    q, v = robot.q0, np.zeros(robot.nv)
    ctl = build_controller(
        ControllerDefinition.load("hqp_talos"), robot, BalanceReference(robot, q)
    )
    assert any(isinstance(limit, SupportPolygon) for limit in ctl.workspace.limits)
    log = Simulator(robot, SimSettings(duration=0.3), controller=ctl).run(
        q, v, initial_contact(robot, q, "FLAT")
    )
    assert not log.events and set(log.phases(0)) == set(log.phases(1)) == {"FLAT"}
    weight = robot.total_mass * G
    normal, _ = log.foot_forces()
    np.testing.assert_allclose(normal.sum(axis=1), weight, rtol=1e-3)
    assert log.foot_point_forces()[..., 2].min() >= -1e-9 * weight
    assert np.abs(log.com - log.com[0]).max() < 1e-3


# ------------------------------------------------------------------------- names, layout, input
def test_phase_names_of_a_sole(box):
    foot = box.feet[0]
    assert phase_name(frozenset({SolePoint(2, 4), SolePoint(0, 4)})) == "POINTS_0_2"
    assert phase_name(frozenset(SolePoint(k, 4) for k in range(4))) == "FLAT"
    assert phase_name(frozenset()) == "FLIGHT"
    assert phase_elements(foot, "points_1_3") == {SolePoint(1, 4), SolePoint(3, 4)}
    assert phase_elements(foot, Phase.FLAT) == {SolePoint(k, 4) for k in range(4)}
    edge = initial_contact(box, box.q0, "POINTS_1_3")
    assert edge.phase_names == ("POINTS_1_3",) and set(edge.feet[0].anchors) == {
        SolePoint(1, 4),
        SolePoint(3, 4),
    }
    with pytest.raises(StateError, match="phase_name"):
        _ = edge.phases
    for bad in ("TIP", "PIVOT", "POINTS_4", "POINTS_", "FLAT_STOP", "POINTS_a"):
        with pytest.raises(UnknownNameError, match="FLAT"):
            initial_contact(box, box.q0, bad)


def test_log_layout_of_a_sole_round_trips(box, tmp_path):
    push = [ExternalPush("mast", (0.0, 5.0, 0.0), 0.05, 0.1)]
    log = Simulator(box, SimSettings(duration=0.2), pushes=push).run(
        box.q0, np.zeros(box.nv), initial_contact(box, box.q0, "FLAT")
    )
    back = SimLog.load(log.save(tmp_path / "sole.npz"))
    assert back.phase_names == log.phase_names and back.phases() == log.phases()
    assert back.phase_names[: len(Phase)] == tuple(p.value for p in Phase)
    np.testing.assert_array_equal(back.foot_point_forces(), log.foot_point_forces())
    np.testing.assert_array_equal(back.stop_forces(), 0.0)


def test_bad_soles_are_refused(box):
    model = box_model()
    lifted = [ContactPoint("root_joint", (x, y, -HEIGHT / 2)) for x, y in CORNERS[:3]]
    lifted.append(ContactPoint("root_joint", (0.0, 0.0, 0.0)))
    with pytest.raises(ModelError, match="not in one plane"):
        legged_robot(model, {"sole": lifted}, name="box", actuated=[])
    twice = [ContactPoint("root_joint", (x, y, -HEIGHT / 2)) for x, y in CORNERS[:3]]
    with pytest.raises(ModelError, match="coincide"):
        legged_robot(model, {"sole": [*twice, twice[0]]}, name="box", actuated=[])
    with pytest.raises(ModelError, match="no contact point"):
        legged_robot(model, {"sole": []}, name="box", actuated=[])
    with pytest.raises(ModelError, match="already has a frame 'sole_point0' elsewhere"):
        legged_robot(box.model, {"sole": twice[1:]}, name="box", actuated=[])
    with pytest.raises(ModelError, match="3 finite numbers"):
        ContactPoint("root_joint", (0.0, float("nan"), 0.0))
    with pytest.raises(ModelError, match="SolePoint"):
        Foot(name="f", points=((SolePoint(0, 3), 1), (SolePoint(2, 3), 2), (SolePoint(1, 3), 3)))
    with pytest.raises(ModelError, match="repeats"):
        Foot(name="f", points=((Element.JOINT_POINT, 1), (Element.TIP, 2), (Element.TIP, 3)))
    with pytest.raises(ModelError, match="SolePoint elements"):
        Foot(name="f", points=((Element.JOINT_POINT, 1), (Element.TIP, 2), (Element.STOP, 3)))
    with pytest.raises(ModelError, match="3D model"):
        RobotModel(
            model,
            box.feet,
            [],
            box.q0,
            name="flat box",
            kind="planar",
            friction_coefficient=0.8,
        )


def test_a_sole_on_two_bodies_is_refused(talos):
    wrapper, _ = talos
    points = [
        ContactPoint("left_sole_link", (0.1, 0.0, 0.0)),
        ContactPoint("left_sole_link", (-0.1, 0.0, 0.0)),
        ContactPoint("right_sole_link", (0.0, 0.0, 0.0)),
    ]
    with pytest.raises(ModelError, match="one rigid body"):
        legged_robot(wrapper.model, {"both": points}, name="talos", base_frame="base_link")


def test_collinear_points_are_a_line_foot(box):
    """Three points on one line: the rows of a line foot on its end points, each z row a
    unilateral normal force."""
    line = box_robot([(-HALF_LENGTH, 0.0), (0.0, 0.0), (HALF_LENGTH, 0.0)])
    state = initial_contact(line, line.q0, "FLAT")
    _, _, cons = rows_at(line, line.q0, state)
    assert cons.size == 5 and np.linalg.matrix_rank(cons.jacobian) == 5
    assert {k.element.index for k in cons.kinds} == {0, 2}
    assert cons.support.shape[0] == 0 and cons.normal_rows.size == 2
    assert max_constraint_rows(line) == 5 and max_support_rows(line) == 0
