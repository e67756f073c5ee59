"""RAVEN as a scenario robot: ``raven_planar`` and ``raven_3d`` (the robot plugin).

Example (``sim/jumping_takeoff.toml``)::

    name = "jumping_takeoff"
    robot = "raven_planar"      # or "raven_3d"; options: a [robot] table with name = ...
    behaviour = "takeoff"       # raven_wbc.robots.raven.behaviour
    controller = "hqp"          # default controller definition (controllers/hqp.toml)

    [initial]
    pose = "paper"              # paper's initial pose, toes flat on the ground
    height = 0.0                # lift the robot (m); > 0 starts in the air
    phase = "FLAT"              # optional overrides: pitch_deg, hip_deg, ankle_deg, toe_deg

    [thrust]
    throttle = 0.9              # propeller command in [0, 1], known to the controller
    start_s = 0.0

    [takeoff]                   # the behaviour's options
    speed_mps = 2.5
    angle_deg = 30.0

    [sim]
    aero = true                 # wing and tail aerodynamics (and the integrator settings)

    [contact]
    friction = 0.8              # optional; default from the parameters
    ground_height = 0.0         # m; in 3D one per foot, e.g. [0.01, 0.0]: left foot on a step

The ``[robot]`` table's options (3D asymmetries)::

    [robot]
    name = "raven_3d"
    body_com_offset_m = [0.0, 0.005, 0.0]                  # added to the body CoM (body frame)
    torque_scale = { left_hip = 0.7, left_ankle = 0.7 }    # weakened motors
    footprint = true        # each foot on its toe's footprint (toe joint point, three toe
                            # tips), not the paper's sagittal two-point line: lateral support
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pinocchio as pin

from raven_wbc.config import check_keys, get_number
from raven_wbc.core.contact import ContactState, Phase, initial_contact, phase_elements
from raven_wbc.core.feet import Foot, JointStop, SolePoint
from raven_wbc.exceptions import ConfigError, UnknownNameError
from raven_wbc.robots.erd import parse_torque_scale
from raven_wbc.robots.raven.forces import RavenForces, ThrottleSchedule, constant_throttle
from raven_wbc.robots.raven.model import RavenModel, load_raven
from raven_wbc.robots.raven.params import RavenParams
from raven_wbc.robots.registry import RobotPlugin, RobotSetup, robot_options
from raven_wbc.sim.scenario import get_bool, numbers

ROBOT_NAMES = {"raven_planar": "planar", "raven_3d": "3d"}
"""RAVEN's scenario robot names and their model kinds."""
ROBOT_OPTIONS = frozenset({"body_com_offset_m", "torque_scale", "params", "footprint"})
INITIAL_KEYS = frozenset(
    {"pose", "height", "phase", "pitch_deg", "hip_deg", "ankle_deg", "toe_deg"}
)
THRUST_KEYS = frozenset({"throttle", "start_s"})
_FOOTPRINT_FOOT = Foot(
    name="footprint",
    points=tuple((SolePoint(k, 4), k) for k in range(4)),
    stop=JointStop(0, 0, 0.0),
)
"""A footprint foot's shape (four sole points, a stop): what its phase names are checked on."""


@dataclass(frozen=True)
class RavenSetup(RobotSetup):
    """RAVEN as a scenario configures it.

    Attributes:
        name: ``raven_planar`` or ``raven_3d``.
        model: ``planar`` or ``3d``.
        initial_overrides: paper-pose angles replaced, as (key, rad) pairs with keys
            ``pitch_deg``, ``hip_deg``, ``ankle_deg``, ``toe_deg`` (values in rad).
        initial_height: lift of the robot above the feet-on-ground pose (m).
        initial_phase: contact phase of the feet at t = 0.
        throttle, thrust_start: propeller command (0-1) and the time it starts (s).
        aero: wing and tail aerodynamics on.
        ground_height: ground height under each foot (m), one value or one per foot.
        body_com_offset: added to the body's CoM (m, body frame).
        torque_scale: weakened actuators {joint: fraction of the stall torque}.
        params: parameters changed by dotted name (``[robot] params = {"body.mass" = 0.6}``),
            as (name, value) pairs; applied after the CoM offset.
        footprint: 3D: each foot on its toe's footprint (:func:`load_raven`).
    """

    name: str = "raven_planar"
    model: str = "planar"
    initial_overrides: tuple[tuple[str, float], ...] = ()
    initial_height: float = 0.0
    initial_phase: str = "FLAT"
    throttle: float = 0.0
    thrust_start: float = 0.0
    aero: bool = True
    ground_height: float | tuple[float, ...] = 0.0
    body_com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque_scale: tuple[tuple[str, float], ...] = ()
    params: tuple[tuple[str, Any], ...] = ()
    footprint: bool = False
    default_controller: str = "hqp"
    default_push_frame: str = "body_com"

    def build(self, friction: float | None = None) -> RavenModel:
        """The robot model (with its CoM offset and weakened motors).

        ``friction`` is the simulator's and the controllers' (``[contact] friction``); the
        model keeps the parameters' coefficient.
        """
        return self.robot()

    def robot(self) -> RavenModel:
        """The robot model (with its CoM offset and weakened motors)."""
        params = RavenParams()
        if any(self.body_com_offset):
            body = params.body
            (cx, cy, cz), (dx, dy, dz) = body.com_from_hip, self.body_com_offset
            com = (cx + dx, cy + dy, cz + dz)
            params = params.replace(body=replace(body, com_from_hip=com))
        if self.params:
            params = params.with_values(dict(self.params))
        return load_raven(
            self.model, params, torque_scale=dict(self.torque_scale), footprint=self.footprint
        )

    def truth(self, params: Mapping[str, Any], source: str | None = None) -> RavenSetup:
        """The simulated robot's setup: ``params`` (``[truth] params``) on top of these.

        Raises:
            ConfigError: an unknown parameter, a wrong type or an out-of-range value.
        """
        try:
            RavenParams().with_values({**dict(self.params), **dict(params)})  # validated
        except ConfigError as exc:
            raise ConfigError(f"[truth] params: {exc}", source=source) from None
        return replace(self, params=(*self.params, *tuple(dict(params).items())))

    def feet_ground_heights(self, n_feet: int) -> tuple[float, ...]:
        """Ground height under each foot (m)."""
        if isinstance(self.ground_height, tuple):
            return self.ground_height
        return (float(self.ground_height),) * n_feet

    def initial_state(  # type: ignore[override]
        self, robot: RavenModel
    ) -> tuple[np.ndarray, np.ndarray, ContactState]:
        """(q0, v0, contact0): the paper's pose (with overrides), lifted by the height."""
        q0 = robot.q0.copy()
        if self.initial_overrides:
            p = robot.params.initial
            angles = {
                "pitch_deg": p.pitch,
                "hip_deg": p.hip,
                "ankle_deg": p.ankle,
                "toe_deg": p.toe_deflection,
            }
            angles.update(dict(self.initial_overrides))
            q0 = robot.configuration(
                0.0,
                0.0,
                angles["pitch_deg"],
                angles["hip_deg"],
                angles["ankle_deg"],
                angles["toe_deg"],
            )
            data = robot.model.createData()
            pin.framesForwardKinematics(robot.model, data, q0)
            lowest = min(
                data.oMf[fid].translation[2]
                for f in robot.feet
                for fid in (f.toe_joint_frame, f.toe_tip_frame)
            )
            q0[1 if robot.kind == "planar" else 2] -= lowest
        heights = self.feet_ground_heights(len(robot.feet))
        if len(set(heights)) > 1:
            q0 = _roll_onto(robot, q0, heights)
        q0[1 if robot.kind == "planar" else 2] += self.initial_height + min(heights)
        contact = initial_contact(robot, q0, self.initial_phase, heights)
        return q0, np.zeros(robot.nv), contact

    def throttle_schedule(self) -> ThrottleSchedule:
        """The propeller command as a function of time."""
        return constant_throttle(self.throttle, self.thrust_start)

    def forces(self, robot: RavenModel) -> RavenForces:  # type: ignore[override]
        """Springs, the scenario's thrust, aerodynamics (the controllers know them exactly)."""
        return RavenForces(robot, throttle=self.throttle_schedule(), aero=self.aero)


class RavenPlugin(RobotPlugin):
    """The scenario robots ``raven_planar`` and ``raven_3d``."""

    names = tuple(ROBOT_NAMES)
    options = ROBOT_OPTIONS
    sections = frozenset({"initial", "thrust"})
    sim_keys = frozenset({"aero"})
    contact_keys = frozenset({"ground_height"})

    def parse(
        self, name: str, scenario: Mapping[str, Any], source: str | None = None
    ) -> RavenSetup:
        """RAVEN's options, its ``[initial]``, ``[thrust]``, ``[sim] aero``, ground heights."""
        model = ROBOT_NAMES[name]
        initial = scenario.get("initial", {})
        check_keys(initial, INITIAL_KEYS, "initial", source)
        if initial.get("pose", "paper") != "paper":
            raise ConfigError(
                f"[initial] pose must be 'paper', got {initial['pose']!r}", source=source
            )
        overrides = tuple(
            (k, math.radians(get_number(initial, k, 0.0, "initial", source)))
            for k in ("pitch_deg", "hip_deg", "ankle_deg", "toe_deg")
            if k in initial
        )
        phase = str(initial.get("phase", "FLAT"))
        footprint = get_bool(robot_options(scenario), "footprint", False, "robot", source)
        try:
            if footprint:  # a four-point sole with the toe's stop: FLAT, POINTS_1_STOP...
                phase_elements(_FOOTPRINT_FOOT, phase)
            else:
                Phase.from_name(phase)
        except UnknownNameError as exc:
            raise ConfigError(f"[initial] phase: {exc}", source=source) from None
        thrust = scenario.get("thrust", {})
        check_keys(thrust, THRUST_KEYS, "thrust", source)
        throttle = get_number(thrust, "throttle", 0.0, "thrust", source, minimum=0.0)
        if throttle > 1.0:
            raise ConfigError(f"[thrust] throttle must be in [0, 1], got {throttle}", source=source)
        contact = scenario.get("contact", {})
        ground = contact.get("ground_height", 0.0)
        if isinstance(ground, list):
            expected = 1 if model == "planar" else 2
            ground_height: float | tuple[float, ...] = tuple(
                numbers(ground, expected, "[contact] ground_height (m, one per foot)", source)
            )
        else:
            ground_height = get_number(contact, "ground_height", 0.0, "contact", source)
        options = robot_options(scenario)
        check_keys(options, ROBOT_OPTIONS, "robot", source)
        offset = numbers(
            options.get("body_com_offset_m", [0.0, 0.0, 0.0]),
            3,
            "[robot] body_com_offset_m (m)",
            source,
        )
        if model == "planar" and offset[1] != 0.0:
            raise ConfigError(
                f"[robot] body_com_offset_m has a lateral (y) component {offset[1]} m, which "
                'the planar model cannot represent; use robot "raven_3d" or set it to 0',
                source=source,
            )
        if footprint and model == "planar":
            raise ConfigError(
                "[robot] footprint spreads the toes sideways, which the planar model (one "
                'merged leg in the sagittal plane) cannot represent; use robot "raven_3d"',
                source=source,
            )
        if footprint and isinstance(ground_height, tuple) and len(set(ground_height)) > 1:
            raise ConfigError(
                f"[contact] ground_height {list(ground_height)} with [robot] footprint: a step "
                "under one foot rolls the body, which tilts each footprint off its ground; "
                "give one ground height",
                source=source,
            )
        given = options.get("params", {})
        if not isinstance(given, Mapping):
            raise ConfigError(
                f'[robot] params must be a table {{"group.name" = value}}, got {given!r}',
                source=source,
            )
        try:
            RavenParams().with_values(given)
        except ConfigError as exc:
            raise ConfigError(f"[robot] params: {exc}", source=source) from None
        return RavenSetup(
            name=name,
            model=model,
            params=tuple(given.items()),
            initial_overrides=overrides,
            initial_height=get_number(initial, "height", 0.0, "initial", source),
            initial_phase=phase,
            throttle=throttle,
            thrust_start=get_number(thrust, "start_s", 0.0, "thrust", source, minimum=0.0),
            aero=get_bool(scenario.get("sim", {}), "aero", True, "sim", source),
            ground_height=ground_height,
            body_com_offset=(float(offset[0]), float(offset[1]), float(offset[2])),
            torque_scale=tuple(parse_torque_scale(options, source).items()),
            footprint=footprint,
            default_controller="hqp" if model == "planar" else "hqp_3d",
        )


PLUGIN = RavenPlugin()
"""RAVEN's robot plugin (registered under the ``raven_wbc.robots`` entry points)."""


def _roll_onto(robot: RavenModel, q: np.ndarray, heights: tuple[float, ...]) -> np.ndarray:
    """Roll the 3D base about its hip so that the feet stand on grounds of these heights.

    Returns q with the roll applied and the lowest ground's foot at z = 0 (the caller adds
    the height). The legs keep their angles; both toes stay flat in their sagittal planes.
    """
    data = robot.model.createData()
    base_rot = pin.Quaternion(q[3:7]).toRotationMatrix()

    def rise(roll: float) -> tuple[np.ndarray, float]:
        out = q.copy()
        rot = pin.utils.rpyToMatrix(roll, 0.0, 0.0) @ base_rot
        out[3:7] = pin.Quaternion(rot).coeffs()
        pin.framesForwardKinematics(robot.model, data, out)
        z = [float(data.oMf[f.toe_joint_frame].translation[2]) for f in robot.feet]
        return out, (z[0] - z[1]) - (heights[0] - heights[1])

    lo, hi = -0.5, 0.5  # rad; the foot spacing makes any reasonable step well inside
    if (rise(lo)[1] > 0.0) == (rise(hi)[1] > 0.0):
        raise ConfigError(
            f"[contact] ground_height {list(heights)}: no base roll within +-0.5 rad puts both "
            "feet on their grounds (the step is too high for the legs' spacing)"
        )
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if (rise(mid)[1] > 0.0) == (rise(lo)[1] > 0.0):
            lo = mid
        else:
            hi = mid
    out, residual = rise(0.5 * (lo + hi))
    if abs(residual) > 1e-9:
        raise ConfigError(f"[contact] ground_height {list(heights)}: roll search did not converge")
    pin.framesForwardKinematics(robot.model, data, out)
    lowest = min(
        float(data.oMf[fid].translation[2]) - h
        for f, h in zip(robot.feet, heights, strict=True)
        for fid in (f.toe_joint_frame, f.toe_tip_frame)
    )
    out[2] -= lowest + min(heights)
    return out
