"""The HQP's hard limits as pluggable pieces: each limit's bounds, their compiled evaluation,
the physical/heuristic split, and a new limit added as a new class."""

import numpy as np
import pinocchio as pin
import pytest

import raven_wbc
from raven_wbc.controllers.base import RobotState
from raven_wbc.controllers.hqp import (
    DecisionSpace,
    EndOfPeriodEnvelope,
    HardLimit,
    HQPController,
    JointPositionLimit,
    JointSpeedLimit,
    LimitRows,
    Limits,
    TorqueEnvelope,
    TorqueRate,
)
from raven_wbc.core.actuators import ActuatorModel
from raven_wbc.core.contact import initial_contact
from raven_wbc.core.dynamics import compute_terms
from raven_wbc.core.model import MEASURED_LIMIT_TOLERANCE
from raven_wbc.exceptions import ConfigError
from raven_wbc.robots.raven.forces import force_parts
from raven_wbc.robots.raven.model import load_raven
from raven_wbc.tasks import ComTask, PitchTask, PostureTask, constant_reference


@pytest.fixture(scope="module")
def robot():
    return load_raven("planar")


def random_state(robot, rng):
    q = robot.q0.copy()
    q[3:5] += rng.uniform(-0.3, 0.3, 2)
    v = rng.normal(scale=3.0, size=robot.nv)
    return q, v


def bounds_of(limit, robot, q, v):
    space = DecisionSpace.of(robot)
    affine = limit.affine_bounds(space)
    z = np.concatenate([q[robot.actuated_q], v[robot.actuated_v]])
    lower, upper = np.zeros(space.na), np.zeros(space.na)
    affine.evaluate(z, lower, upper)
    return lower, upper


def test_torque_envelope_is_the_actuator_model(robot):
    rng = np.random.default_rng(1)
    actuator = ActuatorModel(robot)
    for _ in range(20):
        q, v = random_state(robot, rng)
        # both sides of w0, and beyond 2 w0 (back-driven: the envelope a single torque)
        v[robot.actuated_v] = rng.uniform(-3.0, 3.0, 2) * robot.speed_limit
        lower, upper = bounds_of(TorqueEnvelope(robot, actuator), robot, q, v)
        expected = actuator.bounds(v)
        np.testing.assert_allclose(lower, expected.lower, rtol=0, atol=1e-12)
        np.testing.assert_allclose(upper, expected.upper, rtol=0, atol=1e-12)
        assert np.all(lower <= upper)


def test_end_of_period_envelope_is_the_motor_line_after_one_period(robot):
    """tau + (tau_s T / w0) qddot within -tau_s - tau_s v / w0 .. tau_s - tau_s v / w0: the
    torque stays on the motor line at the speed v + T qddot."""
    rng = np.random.default_rng(2)
    actuator = ActuatorModel(robot)
    period = 1e-3
    limit = EndOfPeriodEnvelope(robot, actuator, period)
    space = DecisionSpace.of(robot)
    rows = limit.rows(space, None)
    stall, w0 = actuator.stall_torque, actuator.speed_limit
    for _ in range(10):
        q, v = random_state(robot, rng)
        lower, upper = bounds_of(limit, robot, q, v)
        x = rng.normal(size=space.n)
        tau, qdd = x[space.tau], x[robot.actuated_v]
        speed_after = v[robot.actuated_v] + period * qdd
        np.testing.assert_allclose(
            rows.matrix @ x - upper, tau - (stall - stall * speed_after / w0)
        )
        np.testing.assert_allclose(rows.matrix @ x - lower, tau + stall + stall * speed_after / w0)


def test_joint_bounds_stop_a_constant_acceleration_at_the_limit(robot):
    """Accelerating at the position bound for the horizon lands exactly on the joint limit;
    at the speed bound for the horizon, exactly on the speed limit."""
    rng = np.random.default_rng(3)
    h, hs = 0.05, 1e-3
    lo_q = robot.model.lowerPositionLimit[robot.actuated_q]
    hi_q = robot.model.upperPositionLimit[robot.actuated_q]
    for _ in range(10):
        q, v = random_state(robot, rng)
        qa, va = q[robot.actuated_q], v[robot.actuated_v]
        a_lo, a_hi = bounds_of(JointPositionLimit(robot, h), robot, q, v)
        np.testing.assert_allclose(qa + h * va + 0.5 * a_hi * h**2, hi_q, atol=1e-12)
        np.testing.assert_allclose(qa + h * va + 0.5 * a_lo * h**2, lo_q, atol=1e-12)
        s_lo, s_hi = bounds_of(JointSpeedLimit(robot, hs), robot, q, v)
        np.testing.assert_allclose(va + hs * s_hi, robot.speed_limit, atol=1e-9)
        np.testing.assert_allclose(va + hs * s_lo, -robot.speed_limit, atol=1e-9)


def assemble(ctl, state, refs):
    """The controller's reduced problem at ``state`` (no thrust, no aerodynamics)."""
    robot, q, v = ctl.robot, state.q, state.v
    terms = compute_terms(robot, ctl.data, q, v)
    external = ctl.forces.compute(ctl.data, q, 0.0).total
    return ctl.assemble(state, terms, external, refs)


def stack():
    return [
        PitchTask("pitch", 400.0, 40.0),
        ComTask("com", "xz", 400.0, 40.0),
        PostureTask("posture", ["hip", "ankle"], 400.0, 40.0),
    ]


def pushing_refs(robot, q):
    com = pin.centerOfMass(robot.model, robot.model.createData(), q)
    return {
        "pitch": constant_reference(q[2]),
        "com": constant_reference(com[[0, 2]], np.zeros(2), np.array([20.0, 30.0])),
        "posture": constant_reference(q[3:5]),
    }


def test_compiled_bounds_equal_each_limit_and_only_joint_rows_are_heuristic(robot):
    """The problem's rows carry each limit's own bounds, by name, and the relaxation's
    physical flag is False exactly on the joint position and speed rows."""
    rng = np.random.default_rng(4)
    q, v = random_state(robot, rng)
    refs = pushing_refs(robot, q)
    ctl = HQPController(
        robot, stack(), lambda t, s: refs, forces=robot.external_force_model(aero=False)
    )
    contact = initial_contact(robot, q, "FLAT", ground_height=0.0)
    terms = compute_terms(robot, ctl.data, q, v)
    ext = force_parts(robot, ctl.data, q, 0.0, aero=False).total
    problem = ctl.assemble(RobotState(q, v, contact), terms, ext, refs)
    names = problem.row_names
    for limit in ctl.hard_limits:
        affine = limit.affine_bounds(ctl.space)
        if affine is None:
            continue
        lower, upper = bounds_of(limit, robot, q, v)
        idx = [names.index(n) for n in limit.names]
        np.testing.assert_array_equal(problem.l_in[idx], lower)
        np.testing.assert_array_equal(problem.u_in[idx], upper)
    heuristic = {n for n, p in zip(names, problem.physical_rows, strict=True) if not p}
    assert heuristic == {n for n in names if n.startswith("qddot_")}
    assert len(heuristic) == 4  # position and speed rows of the hip and the ankle


class TorqueSum(HardLimit):
    """A limit the package does not ship: the hip and ankle torques' sum at most ``cap``."""

    name = "tau_sum"

    def __init__(self, cap: float) -> None:
        self.cap = cap

    def row_count(self, space):
        return 1

    def rows(self, space, constraints):
        matrix = np.zeros((1, space.n))
        matrix[0, space.tau] = 1.0
        return LimitRows(matrix, np.array([-np.inf]), np.array([self.cap]), ("tau_sum",))


def test_a_new_limit_is_a_new_class(robot):
    """A user-defined limit passed as ``extra_limits`` becomes hard rows: the command that
    violates it without the limit keeps it with the limit, and the EOM still holds."""
    q = robot.q0.copy()
    v = np.zeros(robot.nv)
    refs = pushing_refs(robot, q)
    contact = initial_contact(robot, q, "FLAT", ground_height=0.0)
    state = RobotState(q, v, contact)
    free = HQPController(
        robot,
        stack(),
        lambda t, s: refs,
        forces=robot.external_force_model(aero=False),
        verify=True,
    )
    total = float(free.compute(state, 0.0).tau.sum())
    cap = total - 0.2 * abs(total)
    capped = HQPController(
        robot,
        stack(),
        lambda t, s: refs,
        forces=robot.external_force_model(aero=False),
        verify=True,
        extra_limits=[TorqueSum(cap)],
    )
    cmd = capped.compute(state, 0.0)
    assert float(cmd.tau.sum()) <= cap + 1e-7
    assert cmd.info["eom_residual"] <= 1e-8
    assert "tau_sum" in cmd.info["active"]
    assert capped.hard_row_count == free.hard_row_count + 1


def test_a_limit_with_the_wrong_row_count_is_refused(robot):
    class Wrong(TorqueSum):
        def row_count(self, space):
            return 2

    refs = pushing_refs(robot, robot.q0)
    with pytest.raises(ConfigError, match="tau_sum.*row_count"):
        HQPController(robot, stack(), lambda t, s: refs, extra_limits=[Wrong(1.0)])
    with pytest.raises(ConfigError, match="HardLimit"):
        HQPController(robot, stack(), lambda t, s: refs, extra_limits=["tau_sum"])


def test_limits_reject_non_positive_horizons():
    with pytest.raises(raven_wbc.RavenError, match="horizon"):
        Limits(horizon=0.0)
    with pytest.raises(raven_wbc.RavenError, match="speed_horizon"):
        Limits(speed_horizon=-1.0)


@pytest.mark.parametrize("rate", [0.0, -5.0, float("nan"), float("inf")])
def test_limits_reject_a_torque_rate_that_is_not_a_positive_number(rate):
    with pytest.raises(ConfigError, match="torque_rate must be a finite number > 0"):
        Limits(torque_rate=rate)


def test_the_torque_rate_bounds_each_command_around_the_last_one(robot):
    """A standing tick, then the push: with the rate limit each push command stays within
    r dt of the last one (its rows active) and walks towards the unbounded push command; the
    first tick, a tick earlier than the last and the first after reset() are unbounded, a
    tick computed again at the same time keeps its first bound."""
    q = robot.q0.copy()
    state = RobotState(q, np.zeros(robot.nv), initial_contact(robot, q, "FLAT", 0.0))
    push = pushing_refs(robot, q)
    stand = {**push, "com": constant_reference(push["com"].position)}
    refs = {"now": stand}
    forces = robot.external_force_model(aero=False)

    def controller(limits=None):
        return HQPController(
            robot,
            stack(),
            lambda t, s: refs["now"],
            forces=forces,
            limits=limits or Limits(),
            verify=True,
        )

    refs["now"] = push
    free = controller().compute(state, 0.0).tau
    refs["now"] = stand
    standing = controller().compute(state, 0.0).tau
    rate, step = 100.0, 1e-3  # N m/s: 0.1 N m per 1 ms tick
    assert np.abs(free - standing).max() > 5 * rate * step  # the push is far from standing
    ctl = controller(Limits(torque_rate=rate))
    (limit,) = [lim for lim in ctl.hard_limits if isinstance(lim, TorqueRate)]
    assert not limit.physical  # a design bound: relaxed before any physical limit
    last = ctl.compute(state, 0.0).tau
    np.testing.assert_allclose(last, standing, atol=1e-9)
    refs["now"] = push
    for k in range(1, 4):
        cmd = ctl.compute(state, k * step)
        assert np.all(np.abs(cmd.tau - last) <= rate * step + 1e-9)
        assert any(name.startswith("tau_rate_") for name in cmd.info["active"])
        assert np.abs(cmd.tau - free).max() < np.abs(last - free).max()  # on its way
        last = cmd.tau
    before = ctl.compute(state, 2 * step).tau  # time went back: unbounded
    np.testing.assert_allclose(before, free, atol=1e-9)
    first = ctl.compute(state, 3 * step).tau  # bounded around the command at 2 ms
    again = ctl.compute(state, 3 * step).tau  # the same tick again: the same bound
    assert np.all(np.abs(first - before) <= rate * step + 1e-9)
    np.testing.assert_allclose(again, first, atol=1e-9)
    ctl.reset()
    np.testing.assert_allclose(ctl.compute(state, 0.0).tau, free, atol=1e-9)


def test_a_tick_on_the_references_own_contact_plan_is_not_rate_bounded(robot):
    """The reference plans the contact (here: flight) from the second tick on: that tick's
    command follows the plan at once, whatever the rate; the next tick on the plan too."""

    from raven_wbc.core.contact import ContactState, FootContact
    from raven_wbc.references.base import Reference

    class Planned(Reference):
        def __call__(self, t, state):
            return refs

        def contact_plan(self, t, state):
            return None if t < 1e-3 else ContactState((FootContact(),))

    q = robot.q0.copy()
    state = RobotState(q, np.zeros(robot.nv), initial_contact(robot, q, "FLAT", 0.0))
    refs = {"posture": constant_reference(q[3:5] + 0.3)}
    posture = [PostureTask("posture", ["hip", "ankle"], 400.0, 40.0)]
    forces = robot.external_force_model(aero=False)
    free = HQPController(robot, posture, Planned(), forces=forces).compute(state, 1e-3).tau
    ctl = HQPController(robot, posture, Planned(), forces=forces, limits=Limits(torque_rate=1.0))
    first = ctl.compute(state, 0.0).tau
    assert np.abs(free - first).max() > 0.1  # 100 x the 1 mN m the rate would allow
    np.testing.assert_allclose(ctl.compute(state, 1e-3).tau, free, atol=1e-9)


def test_a_torque_rate_limit_refuses_a_bad_rate(robot):
    for bad in (0.0, -1.0, float("nan"), True, "fast"):
        with pytest.raises(ConfigError, match="torque_rate must be a finite number > 0"):
            TorqueRate(robot, bad)
        with pytest.raises(ConfigError, match="torque_rate"):
            Limits(torque_rate=bad)


def test_a_definition_sets_the_torque_rate_and_refuses_a_bad_one():
    from raven_wbc.config import read_toml
    from raven_wbc.controllers.definition import ControllerDefinition
    from raven_wbc.resources import resolve

    table = read_toml(resolve("controllers", "hqp"))
    table["limits"]["torque_rate"] = 1500.0
    assert ControllerDefinition.from_dict(table).limits.torque_rate == 1500.0
    for bad in (-1.0, "fast", True):
        table["limits"]["torque_rate"] = bad
        with pytest.raises(ConfigError, match="torque_rate"):
            ControllerDefinition.from_dict(table)


def test_a_joint_beyond_its_limit_gets_one_braking_acceleration(robot):
    """Hip below its lower limit and moving up at 99 % of its speed limit: the position row
    asks for more acceleration than the speed row allows. The two rows of that joint are set
    to their midpoint (one braking acceleration) instead of making the hard level
    infeasible. With 1 ms look-aheads this happens 0.096 rad below the limit, within what a
    controller accepts of a measured pose (MEASURED_LIMIT_TOLERANCE); with the default 50 ms
    position look-ahead it would take 5.7 rad, a pose the controllers refuse."""
    q = robot.q0.copy()
    hip_q, hip_v = robot.feet[0].hip_q, robot.feet[0].hip_v
    limits = Limits(
        torque=False, unilateral=False, friction=False, horizon=1e-3, speed_horizon=1e-3
    )
    h, hs = limits.horizon, limits.speed_horizon
    speed = 0.99 * robot.speed_limit[0]
    speed_upper = (robot.speed_limit[0] - speed) / hs  # the speed row's upper bound
    # far enough below the limit that the position row's lower bound exceeds it
    beyond = h * speed + speed_upper * h**2 / 2 + 0.005
    assert beyond < MEASURED_LIMIT_TOLERANCE
    q[hip_q] = robot.model.lowerPositionLimit[hip_q] - beyond
    v = np.zeros(robot.nv)
    v[hip_v] = speed
    refs = pushing_refs(robot, q)
    ctl = HQPController(
        robot,
        stack(),
        lambda t, s: refs,
        forces=robot.external_force_model(aero=False),
        on_infeasible="raise",
        limits=limits,
    )
    state = RobotState(q, v, initial_contact(robot, q, "FLIGHT"))
    problem = assemble(ctl, state, refs)
    names = problem.row_names
    rows = [names.index("qddot_hip_position"), names.index("qddot_hip_speed")]
    lower, upper = problem.l_in[rows], problem.u_in[rows]
    np.testing.assert_array_equal(lower, upper)  # one acceleration
    assert lower[0] == lower[1]
    cmd = ctl.compute(state, 0.0)  # feasible: no InfeasibleStackError
    assert cmd.qddot[hip_v] == pytest.approx(lower[0], rel=1e-6)


def test_solving_a_relaxed_problem_twice_gives_the_same_answer(robot):
    """The relaxation keeps its bounds to itself: the problem is not changed by a solve."""
    q, v = robot.q0.copy(), np.zeros(robot.nv)
    refs = pushing_refs(robot, q)
    ctl = HQPController(
        robot,
        stack(),
        lambda t, s: refs,
        forces=robot.external_force_model(aero=False),
        limits=Limits(torque_scale=1e-4, min_normal_force=50.0),
    )
    state = RobotState(q, v, initial_contact(robot, q, "FLAT", ground_height=0.0))
    problem = assemble(ctl, state, refs)
    lower, upper = problem.lower.copy(), problem.upper.copy()
    y1, _, info1 = ctl.solve(problem)
    y2, _, info2 = ctl.solve(problem)
    assert info1["relaxed"] and info2["relaxed"]
    assert info1["hard_violation"] == pytest.approx(info2["hard_violation"], rel=1e-9)
    np.testing.assert_allclose(y1, y2, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(problem.lower, lower)
    np.testing.assert_array_equal(problem.upper, upper)
