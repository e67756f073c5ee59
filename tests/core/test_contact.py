"""Contact phases, constraint rows, their Jacobians and drifts, friction pyramid.

Jacobians and drifts are checked by central finite differences: q perturbed with
``pin.integrate`` on a separate ``pin.Data``, positions from ``framesForwardKinematics``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import raven_wbc as rw
from raven_wbc.core.contact import (
    Element,
    FootContact,
    Phase,
    friction_pyramid,
    max_constraint_rows,
)

WORLD = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
PHASES = list(Phase)
CONTACT_PHASES = [
    Phase.FLAT,
    Phase.FLAT_STOP,
    Phase.PIVOT,
    Phase.TIP,
    Phase.HEEL,
    Phase.HEEL_STOP,
    Phase.FLIGHT_STOP,
]


def constraints_at(robot, q, v, state):
    data = robot.model.createData()
    rw.compute_terms(robot, data, q, v)
    return rw.contact_constraints(robot, data, q, v, state)


def row_errors(robot, q, state, kinds):
    """Position error of each row at q, computed from scratch (anchors / ground / stop)."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    out = []
    for kind in kinds:
        foot, fc = robot.feet[kind.foot], state.feet[kind.foot]
        if kind.element is Element.STOP:
            out.append(robot.params.leg.toe_stop - q[foot.toe_q])
            continue
        fid = foot.toe_joint_frame if kind.element is Element.JOINT_POINT else foot.toe_tip_frame
        ax = "xyz".index(kind.axis)
        ref = fc.ground_height if ax == 2 else fc.anchors[kind.element][ax]
        out.append(data.oMf[fid].translation[ax] - ref)
    return np.array(out)


def tangent(robot, i):
    e = np.zeros(robot.nv)
    e[i] = 1.0
    return e


# ---------------------------------------------------------------------- phases


def test_paper_phases_have_the_paper_elements():
    assert Phase.FLAT.elements == {Element.JOINT_POINT, Element.TIP}
    assert Phase.PIVOT.elements == {Element.TIP, Element.STOP}
    assert Phase.FLIGHT.elements == frozenset()
    for phase in Phase:
        assert Phase.of(phase.elements) is phase
    assert len({p.elements for p in Phase}) == len(Phase)


def test_phase_from_name():
    assert Phase.from_name("flat") is Phase.FLAT
    assert Phase.from_name("Pivot") is Phase.PIVOT
    assert Phase.from_name(Phase.TIP) is Phase.TIP
    with pytest.raises(rw.UnknownNameError) as info:
        Phase.from_name("hover")
    assert isinstance(info.value, rw.RavenError)
    message = str(info.value)
    assert "'hover'" in message
    for phase in Phase:
        assert phase.value in message


def test_initial_contact_anchors_at_current_points(robot, random_state):
    q, _ = random_state(robot)
    state = rw.initial_contact(robot, q, "FLAT", ground_height=0.1)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    assert len(state.feet) == len(robot.feet)
    assert state.phases == (Phase.FLAT,) * len(robot.feet)
    assert state.in_contact
    for foot, fc in zip(robot.feet, state.feet, strict=True):
        assert fc.ground_height == 0.1
        np.testing.assert_array_equal(
            fc.anchors[Element.JOINT_POINT], data.oMf[foot.toe_joint_frame].translation
        )
        np.testing.assert_array_equal(
            fc.anchors[Element.TIP], data.oMf[foot.toe_tip_frame].translation
        )
    pivot = rw.initial_contact(robot, q, Phase.PIVOT)
    assert all(set(fc.anchors) == {Element.TIP} for fc in pivot.feet)
    assert not rw.initial_contact(robot, q, "FLIGHT_STOP").in_contact


def test_with_active_keeps_anchors_of_remaining_elements(planar):
    fc = rw.initial_contact(planar, planar.q0, "FLAT").feet[0]
    tip = fc.anchors[Element.TIP]
    pivot = fc.with_active(Phase.PIVOT.elements, {})
    assert pivot.phase is Phase.PIVOT
    assert set(pivot.anchors) == {Element.TIP}
    np.testing.assert_array_equal(pivot.anchors[Element.TIP], tip)
    assert FootContact().phase is Phase.FLIGHT


# ---------------------------------------------------------------------- rows

EXPECTED_ROWS = {  # planar: a point gives (x, z); a flat toe's tip only z; the stop one row
    Phase.FLAT: [("joint_point", "x"), ("joint_point", "z"), ("tip", "z")],
    Phase.FLAT_STOP: [("joint_point", "x"), ("joint_point", "z"), ("tip", "z"), ("stop", "stop")],
    Phase.PIVOT: [("tip", "x"), ("tip", "z"), ("stop", "stop")],
    Phase.TIP: [("tip", "x"), ("tip", "z")],
    Phase.HEEL: [("joint_point", "x"), ("joint_point", "z")],
    Phase.HEEL_STOP: [("joint_point", "x"), ("joint_point", "z"), ("stop", "stop")],
    Phase.FLIGHT: [],
    Phase.FLIGHT_STOP: [("stop", "stop")],
}


@pytest.mark.parametrize("phase", PHASES, ids=lambda p: p.value)
def test_planar_rows_per_phase(planar, random_state, phase):
    q, v = random_state(planar)
    cons = constraints_at(planar, q, v, rw.initial_contact(planar, q, phase))
    assert [(k.element.value, k.axis) for k in cons.kinds] == EXPECTED_ROWS[phase]
    assert cons.jacobian.shape == (cons.size, 6)
    assert cons.size <= max_constraint_rows(planar)
    normal = [k for k, (_, axis) in enumerate(EXPECTED_ROWS[phase]) if axis in ("z", "stop")]
    assert cons.normal_rows.tolist() == normal


def indeterminate_force_modes(cons) -> np.ndarray:
    """Orthonormal force patterns (columns) with no generalized effect: the left null space."""
    u, sv, _ = np.linalg.svd(cons.jacobian)
    rank = int(np.sum(sv > 1e-10 * sv[0]))
    return u[:, rank:]


@pytest.mark.parametrize("phase", PHASES, ids=lambda p: p.value)
def test_one_foot_rows_have_full_row_rank(robot, random_state, phase):
    for _ in range(3):
        q, v = random_state(robot)
        state = rw.initial_contact(robot, q, phase)
        one_foot = rw.ContactState((state.feet[0],) + (FootContact(),) * (len(state.feet) - 1))
        cons = constraints_at(robot, q, v, one_foot)
        assert cons.size <= max_constraint_rows(robot)
        if cons.size:
            assert np.linalg.matrix_rank(cons.jacobian) == cons.size


def foot_resultants(cons, forces: np.ndarray) -> np.ndarray:
    """World force resultant (3,) of each foot's point rows (2, 3)."""
    out = np.zeros((2, 3))
    for k, f in zip(cons.kinds, forces, strict=True):
        if k.axis in ("x", "y", "z"):
            out[k.foot, "xyz".index(k.axis)] += f
    return out


@pytest.mark.parametrize("phase", PHASES, ids=lambda p: p.value)
def test_dependent_rows_only_hide_a_squeeze_between_the_feet(robot3d, random_state, phase):
    """Both 3D feet down: a force pattern the robot cannot feel (J^T f = 0) nets to equal and
    opposite forces on the feet along the body's lateral axis -- the legs have no lateral
    joint, so the feet's spacing is rigid -- plus, at most, a twist within each foot."""
    for _ in range(3):
        q, v = random_state(robot3d)
        cons = constraints_at(robot3d, q, v, rw.initial_contact(robot3d, q, phase))
        if not cons.size:
            continue
        modes = indeterminate_force_modes(cons)
        assert modes.shape[1] <= 2
        rot = pin.Quaternion(q[3:7]).toRotationMatrix()
        for mode in modes.T:
            left, right = foot_resultants(cons, mode)
            np.testing.assert_allclose(left, -right, atol=1e-12)
            np.testing.assert_allclose(np.cross(left, rot[:, 1]), 0.0, atol=1e-12)


def test_3d_single_foot_rows(robot3d, random_state):
    """Left foot FLAT, right foot in flight: the left foot's five independent rows. The tip
    drops the horizontal world axis closest to the heel-toe line (x when the foot points
    forward, y when it is turned sideways), so the rows stay well conditioned at any yaw."""
    for yaw in (0.0, 0.3, 1.2, np.pi / 2, 2.8):
        q, v = random_state(robot3d)
        rot = pin.Quaternion(q[3:7]).toRotationMatrix()
        q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(0.0, 0.0, yaw) @ rot).coeffs()
        flat = rw.initial_contact(robot3d, q, "FLAT")
        state = rw.ContactState((flat.feet[0], FootContact()))
        cons = constraints_at(robot3d, q, v, state)
        data = robot3d.model.createData()
        pin.framesForwardKinematics(robot3d.model, data, q)
        foot = robot3d.feet[0]
        line = data.oMf[foot.toe_tip_frame].translation - data.oMf[foot.toe_joint_frame].translation
        across = "y" if abs(line[0]) >= abs(line[1]) else "x"
        assert [(k.foot, k.element.value, k.axis) for k in cons.kinds] == [
            (0, "joint_point", "x"),
            (0, "joint_point", "y"),
            (0, "joint_point", "z"),
            (0, "tip", across),
            (0, "tip", "z"),
        ]
        sv = np.linalg.svd(cons.jacobian, compute_uv=False)
        assert sv[-1] > 1e-3 * sv[0], (yaw, sv)


def test_3d_double_stance_keeps_every_row_and_its_forces_are_symmetric(robot3d):
    """At the symmetric q0 both feet keep all five rows; the lateral rows are dependent and
    the dynamics returns the minimum-norm forces: mirror images on the two feet, no lateral
    squeeze, and nothing along the indeterminate modes."""
    q, v = robot3d.q0, np.zeros(12)
    data = robot3d.model.createData()
    terms = rw.compute_terms(robot3d, data, q, v)
    state = rw.initial_contact(robot3d, q, "FLAT")
    cons = rw.contact_constraints(robot3d, data, q, v, state)
    assert cons.size == 10
    assert np.linalg.matrix_rank(cons.jacobian) < cons.size
    result = rw.constrained_dynamics(robot3d, terms, cons, np.zeros(12))
    forces = result.forces
    left = {(k.element, k.axis): f for k, f in zip(cons.kinds, forces, strict=True) if k.foot == 0}
    right = {(k.element, k.axis): f for k, f in zip(cons.kinds, forces, strict=True) if k.foot == 1}
    for key, f in left.items():
        expected = -right[key] if key[1] == "y" else right[key]
        assert f == pytest.approx(expected, abs=1e-9)
    assert np.abs(indeterminate_force_modes(cons).T @ forces).max() < 1e-9


def rolled_double_stance(robot3d, roll):
    """Both feet flat on z = 0 with the base rolled: the right leg crouches more."""
    from scipy.optimize import least_squares

    def config(x):
        zb, pitch, hip, ankle = x
        q = robot3d.q0.copy()
        rot = (
            pin.rpy.rpyToMatrix(roll, 0.0, 0.0)
            @ pin.AngleAxis(pitch, np.array([0.0, -1.0, 0.0])).toRotationMatrix()
        )
        q[2] = zb
        q[3:7] = pin.Quaternion(rot).coeffs()
        q[10], q[11] = hip, ankle
        return q

    def heights(x):
        data = robot3d.model.createData()
        pin.framesForwardKinematics(robot3d.model, data, config(x))
        return [
            data.oMf[f].translation[2]
            for foot in robot3d.feet
            for f in (foot.toe_joint_frame, foot.toe_tip_frame)
        ]

    x0 = [robot3d.q0[2], robot3d.params.initial.pitch, robot3d.q0[10], robot3d.q0[11]]
    sol = least_squares(heights, x0, xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert np.abs(heights(sol.x)).max() < 1e-12
    return config(sol.x)


def test_rolled_double_stance_hides_only_a_lateral_squeeze(robot3d):
    """Standing on flat ground with the base rolled 4 deg (the right leg crouches more): the
    indeterminate force is the squeeze along the rolled body's lateral axis."""
    q = rolled_double_stance(robot3d, np.radians(4.0))
    assert abs(q[10] - q[7]) > 1e-2  # really asymmetric
    cons = constraints_at(robot3d, q, np.zeros(12), rw.initial_contact(robot3d, q, "FLAT"))
    assert cons.normal_rows.size == 4
    modes = indeterminate_force_modes(cons)
    assert modes.shape[1] >= 1
    lateral = pin.Quaternion(q[3:7]).toRotationMatrix()[:, 1]
    for mode in modes.T:
        left, right = foot_resultants(cons, mode)
        np.testing.assert_allclose(left, -right, atol=1e-12)
        np.testing.assert_allclose(np.cross(left, lateral), 0.0, atol=1e-12)


def test_ground_reaction_sign_convention(planar):
    """J^T f with f > 0 on a normal row pushes the hip up; the stop row pushes the toe back."""
    q = planar.q0
    cons = constraints_at(planar, q, np.zeros(6), rw.initial_contact(planar, q, "FLAT_STOP"))
    for k, kind in enumerate(cons.kinds):
        gen = cons.jacobian.T @ np.eye(cons.size)[k]
        if kind.axis == "z":
            assert gen[1] == pytest.approx(1.0) and gen[0] == pytest.approx(0.0)
        elif kind.axis == "x":
            assert gen[0] == pytest.approx(1.0) and gen[1] == pytest.approx(0.0)
        else:
            np.testing.assert_array_equal(gen, -tangent(planar, planar.feet[0].toe_v))


# ---------------------------------------------------------------------- finite differences


@pytest.mark.parametrize("phase", CONTACT_PHASES, ids=lambda p: p.value)
def test_jacobian_matches_finite_differences(robot, random_state, phase):
    h = 1e-6
    worst = 0.0
    for _ in range(3):
        q, v = random_state(robot)
        state = rw.initial_contact(robot, q, phase, ground_height=-0.05)
        cons = constraints_at(robot, q, v, state)
        fd = np.zeros_like(cons.jacobian)
        for i in range(robot.nv):
            dq = h * tangent(robot, i)
            plus = row_errors(robot, pin.integrate(robot.model, q, dq), state, cons.kinds)
            minus = row_errors(robot, pin.integrate(robot.model, q, -dq), state, cons.kinds)
            fd[:, i] = (plus - minus) / (2 * h)
        np.testing.assert_allclose(cons.jacobian, fd, rtol=0, atol=1e-8)
        worst = max(worst, np.abs(cons.jacobian - fd).max())
        # velocity and error are J v and the position error
        np.testing.assert_allclose(cons.velocity, cons.jacobian @ v, atol=1e-12)
        np.testing.assert_allclose(cons.error, row_errors(robot, q, state, cons.kinds), atol=1e-12)
    assert worst < 1e-8


@pytest.mark.parametrize("phase", CONTACT_PHASES, ids=lambda p: p.value)
def test_drift_matches_finite_differences(robot, random_state, phase):
    """Jdot v = d/dt [J(q(t)) v] along q(t) = integrate(q, t v), and = Pinocchio's dJ/dt v."""
    h = 1e-6
    for _ in range(3):
        q, v = random_state(robot)
        state = rw.initial_contact(robot, q, phase)
        cons = constraints_at(robot, q, v, state)
        qp = pin.integrate(robot.model, q, h * v)
        qm = pin.integrate(robot.model, q, -h * v)
        jp = constraints_at(robot, qp, v, state)
        jm = constraints_at(robot, qm, v, state)
        assert jp.kinds == cons.kinds == jm.kinds
        fd = (jp.jacobian @ v - jm.jacobian @ v) / (2 * h)
        np.testing.assert_allclose(cons.drift, fd, rtol=0, atol=1e-6 * (1 + np.abs(fd).max()))
        # and against Pinocchio's Jacobian time variation, on a separate Data. Not for the
        # planar model: Pinocchio 4.1's dJ/dt of its composite (x, z, pitch) root is wrong
        # (test_pinocchio_jacobian_time_variation_of_the_planar_root), the FD above holds.
        if robot.kind == "planar":
            continue
        data = robot.model.createData()
        pin.computeJointJacobiansTimeVariation(robot.model, data, q, v)
        pin.updateFramePlacements(robot.model, data)
        for k, kind in enumerate(cons.kinds):
            if kind.element is Element.STOP:
                assert cons.drift[k] == 0.0
                continue
            foot = robot.feet[kind.foot]
            is_joint = kind.element is Element.JOINT_POINT
            fid = foot.toe_joint_frame if is_joint else foot.toe_tip_frame
            jdot = pin.getFrameJacobianTimeVariation(robot.model, data, fid, WORLD)[:3]
            assert cons.drift[k] == pytest.approx(jdot["xyz".index(kind.axis)] @ v, abs=1e-9)


def test_desired_acceleration_is_baumgarte(robot, random_state, rng):
    q, v = random_state(robot)
    cons = constraints_at(robot, q, v, rw.initial_contact(robot, q, "PIVOT", ground_height=0.2))
    kp, kd = rng.uniform(1, 100), rng.uniform(1, 20)
    np.testing.assert_allclose(
        cons.desired_acceleration(kp, kd),
        -cons.drift - kd * cons.jacobian @ v - kp * cons.error,
        atol=1e-12,
    )
    np.testing.assert_allclose(cons.desired_acceleration(0.0, 0.0), -cons.drift)


# ---------------------------------------------------------------------- friction


def test_friction_pyramid_planar_flat(planar, rng):
    """F f <= 0 exactly when |f_x| <= mu (f_z,joint + f_z,tip)."""
    q = planar.q0
    mu = 0.8
    cons = constraints_at(planar, q, np.zeros(6), rw.initial_contact(planar, q, "FLAT"))
    F = friction_pyramid(cons.kinds, mu, 1)
    np.testing.assert_allclose(cons.friction, F)
    assert F.shape == (2, 3)
    for _ in range(200):
        f = rng.uniform(-2.0, 2.0, 3)
        inside = abs(f[0]) <= mu * (f[1] + f[2])
        assert bool(np.all(F @ f <= 1e-15)) == inside


def test_friction_pyramid_3d_per_foot(robot3d, rng):
    q = robot3d.q0
    mu = 0.5
    state = rw.initial_contact(robot3d, q, "PIVOT")
    cons = constraints_at(robot3d, q, np.zeros(12), state)
    F = friction_pyramid(cons.kinds, mu, 2)
    for _ in range(200):
        f = rng.uniform(-2.0, 2.0, cons.size)
        ok = True
        for foot in (0, 1):
            fn = sum(f[k] for k, r in enumerate(cons.kinds) if r.foot == foot and r.axis == "z")
            for axis in ("x", "y"):
                rows = [k for k, r in enumerate(cons.kinds) if r.foot == foot and r.axis == axis]
                if rows:
                    ok &= abs(sum(f[k] for k in rows)) <= mu * fn
        assert bool(np.all(F @ f <= 1e-15)) == ok
    assert F.shape[1] == cons.size
    assert cons.friction.shape[1] == cons.size


def test_pinocchio_jacobian_time_variation_of_the_planar_root(planar, random_state):
    """Pinocchio pitfall pinned down: for a JointModelComposite root, getFrameJacobianTimeVariation
    does not give the point's classical acceleration, while forwardKinematics(q, v, 0) does
    (so the package's drift, taken from the latter, is right). If this starts failing,
    Pinocchio fixed it and the 3D-only restriction above can go."""
    q, v = random_state(planar)
    fid = planar.feet[0].toe_tip_frame
    data = planar.model.createData()
    pin.computeJointJacobiansTimeVariation(planar.model, data, q, v)
    pin.updateFramePlacements(planar.model, data)
    jdot_v = pin.getFrameJacobianTimeVariation(planar.model, data, fid, WORLD)[:3] @ v
    data2 = planar.model.createData()
    pin.forwardKinematics(planar.model, data2, q, v, np.zeros(6))
    pin.updateFramePlacements(planar.model, data2)
    acc = pin.getFrameClassicalAcceleration(planar.model, data2, fid, WORLD).linear
    h = 1e-6
    jp, jm = (
        pin.computeFrameJacobian(
            planar.model, planar.model.createData(), q + s * h * v, fid, WORLD
        )[:3]
        @ v
        for s in (1.0, -1.0)
    )
    np.testing.assert_allclose(acc, (jp - jm) / (2 * h), atol=1e-6)
    assert np.abs(jdot_v - acc).max() > 1e-3


# ---------------------------------------------------------------------- resting stops


def test_a_toe_resting_on_its_released_stop_is_planned_on_it(robot):
    """with_resting_stops engages the stop of a touching foot whose toe is within
    RESTING_STOP_ANGLE of it and leaves it slower than RESTING_STOP_SPEED (each foot on its
    own), and nothing else: a toe farther off, one leaving faster, a foot in the air, a foot
    already on its stop."""
    from raven_wbc.core.contact import (
        RESTING_STOP_ANGLE,
        RESTING_STOP_SPEED,
        ContactState,
        with_resting_stops,
    )

    q, v = robot.q0.copy(), np.zeros(robot.nv)
    tip = FootContact(frozenset({Element.TIP}), {Element.TIP: np.zeros(3)})
    first = robot.feet[0]
    stop = first.stop
    assert stop is not None and stop.side == 1

    def planned(offset, speed, fc=tip):
        q[stop.q], v[stop.v] = stop.position + offset, speed
        others = [FootContact() for _ in robot.feet[1:]]
        state = ContactState((fc, *others))
        return state, with_resting_stops(robot, q, v, state)

    state, out = planned(-0.5 * RESTING_STOP_ANGLE, -0.5 * RESTING_STOP_SPEED)
    assert out.feet[0].phase is Phase.PIVOT
    assert out.feet[0].anchors.keys() == {Element.TIP}  # the tip keeps its anchor
    assert all(fc is old for fc, old in zip(out.feet[1:], state.feet[1:], strict=True))
    for offset, speed in ((-2 * RESTING_STOP_ANGLE, 0.0), (0.0, -2 * RESTING_STOP_SPEED)):
        state, out = planned(offset, speed)
        assert out is state  # off the stop, or leaving it: the measured contact
    state, out = planned(0.0, 0.0, FootContact())
    assert out is state  # a foot in the air keeps its toe free
    on = tip.with_active(frozenset({Element.TIP, Element.STOP}), {})
    state, out = planned(0.0, 0.0, on)
    assert out is state
    if len(robot.feet) > 1:  # 3D: both feet down, each decided by its own toe
        second = robot.feet[1].stop
        q[stop.q], q[second.q] = stop.position, second.position - 2 * RESTING_STOP_ANGLE
        both = ContactState((tip, tip))
        out = with_resting_stops(robot, q, np.zeros(robot.nv), both)
        assert [fc.phase for fc in out.feet] == [Phase.PIVOT, Phase.TIP]
        q[second.q] = second.position
        out = with_resting_stops(robot, q, np.zeros(robot.nv), both)
        assert [fc.phase for fc in out.feet] == [Phase.PIVOT, Phase.PIVOT]
