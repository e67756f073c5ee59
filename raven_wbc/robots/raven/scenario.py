"""Scenarios: TOML files in ``sim/`` describing one simulated run.

Example (``sim/jumping_takeoff.toml``)::

    name = "jumping_takeoff"
    model = "planar"
    controller = "hqp"          # default controller definition (controllers/hqp.toml)

    [initial]
    pose = "paper"              # paper's initial pose, toes flat on the ground
    height = 0.0                # lift the robot (m); > 0 starts in the air
    phase = "FLAT"

    [thrust]
    throttle = 0.9
    start_s = 0.0

    [takeoff]
    speed_mps = 2.5
    angle_deg = 15.0
    push_distance_m = 0.15
    legs = "push"               # or "hold"
    flight_posture = "stretch_back"

    [sim]
    duration_s = 0.6
    dt = 5e-4
    control_period = 1e-3
    baumgarte = [400.0, 40.0]
    aero = true
    stop_after_takeoff_s = 0.15

    [contact]
    friction = 0.8              # optional; default from the parameters
    ground_height = 0.0         # m; in 3D one per foot, e.g. [0.01, 0.0]: left foot on a step

    [robot]                     # optional changes to the robot (3D asymmetries)
    body_com_offset_m = [0.0, 0.005, 0.0]       # added to the body CoM (body frame)
    torque_scale = { left_hip = 0.7, left_ankle = 0.7 }   # weakened motors

    [[push]]                    # optional forces the controller does not know about
    frame = "body_com"
    force_n = [0.0, 0.5, 0.0]   # world frame
    start_s = 0.02
    duration_s = 0.05
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from raven_wbc.config import check_keys, get_number, get_numbers, read_toml
from raven_wbc.core.contact import ContactState, Phase, initial_contact
from raven_wbc.core.model import KINDS
from raven_wbc.exceptions import ConfigError, RavenError, UnknownNameError
from raven_wbc.resources import resolve
from raven_wbc.robots.raven.forces import RavenForces, ThrottleSchedule, constant_throttle
from raven_wbc.robots.raven.model import RavenModel, load_raven
from raven_wbc.robots.raven.params import RavenParams
from raven_wbc.robots.raven.takeoff import TakeoffSpec
from raven_wbc.sim.scenario import (
    get_bool,
    numbers,
    parse_friction,
    parse_pushes,
    parse_settings,
)
from raven_wbc.sim.simulator import ExternalPush, SimSettings

_TOP = {
    "name",
    "description",
    "model",
    "controller",
    "initial",
    "thrust",
    "takeoff",
    "sim",
    "contact",
    "robot",
    "push",
}
MAX_TAKEOFF_SPEED = 100.0
"""Largest commanded take-off speed accepted (m/s; RAVEN's is 2.5): beyond, a typo."""
_ROBOT = {"body_com_offset_m", "torque_scale"}
_PUSH = {"frame", "force_n", "start_s", "duration_s"}
_INITIAL = {"pose", "height", "phase", "pitch_deg", "hip_deg", "ankle_deg", "toe_deg"}
_THRUST = {"throttle", "start_s"}
_TAKEOFF = {
    "speed_mps",
    "angle_deg",
    "push_distance_m",
    "legs",
    "flight_posture",
    "stretch_back_deg",
}
_CONTACT = {"friction", "ground_height"}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario.

    Attributes:
        name: scenario name.
        description: one line.
        model: ``planar`` or ``3d``.
        controller: default controller definition (name or path).
        initial_overrides: paper-pose angles replaced, as (key, rad) pairs with keys
            ``pitch_deg``, ``hip_deg``, ``ankle_deg``, ``toe_deg`` (values in rad).
        initial_height: lift of the robot above the feet-on-ground pose (m).
        initial_phase: contact phase of the feet at t = 0.
        throttle, thrust_start: propeller command (0-1) and the time it starts (s).
        takeoff: the take-off specification.
        settings: integrator settings.
        aero: wing and tail aerodynamics on (``[sim] aero``).
        friction: friction coefficient (None: the parameters').
        ground_height: ground height under each foot (m), one value per foot.
        body_com_offset: added to the body's CoM (m, body frame).
        torque_scale: weakened actuators {joint: fraction of the stall torque}.
        pushes: external forces the controller does not know about.
        source: file it came from.
    """

    name: str
    description: str = ""
    model: str = "planar"
    controller: str = "hqp"
    initial_overrides: tuple[tuple[str, float], ...] = ()
    initial_height: float = 0.0
    initial_phase: str = "FLAT"
    throttle: float = 0.0
    thrust_start: float = 0.0
    takeoff: TakeoffSpec = field(default_factory=TakeoffSpec)
    settings: SimSettings = field(default_factory=SimSettings)
    aero: bool = True
    friction: float | None = None
    ground_height: float | tuple[float, ...] = 0.0
    body_com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torque_scale: tuple[tuple[str, float], ...] = ()
    pushes: tuple[ExternalPush, ...] = ()
    source: str | None = None

    # ------------------------------------------------------------------ loading
    @classmethod
    def from_dict(cls, table: Mapping[str, Any], source: str | None = None) -> Scenario:
        """Validate a parsed scenario table."""
        if isinstance(table.get("robot"), str):
            raise ConfigError(
                f"robot = {table['robot']!r} makes this a legged-robot scenario: load it with "
                "raven_wbc.experiments.legged.LeggedScenario (raven-wbc legged)",
                source=source,
            )
        check_keys(table, _TOP, "top level", source, required=("name",))
        model = table.get("model", "planar")
        if model not in KINDS:
            raise ConfigError(str(UnknownNameError("model kind", str(model), KINDS)), source=source)
        initial = table.get("initial", {})
        check_keys(initial, _INITIAL, "initial", source)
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
        try:
            Phase.from_name(phase)
        except UnknownNameError as exc:
            raise ConfigError(str(exc), source=source) from None
        thrust = table.get("thrust", {})
        check_keys(thrust, _THRUST, "thrust", source)
        throttle = get_number(thrust, "throttle", 0.0, "thrust", source, minimum=0.0)
        if throttle > 1.0:
            raise ConfigError(f"[thrust] throttle must be in [0, 1], got {throttle}", source=source)
        tk = table.get("takeoff", {})
        check_keys(tk, _TAKEOFF, "takeoff", source)
        tk_kwargs: dict[str, Any] = {}
        if "speed_mps" in tk:
            tk_kwargs["speed"] = get_number(
                tk, "speed_mps", 2.5, "takeoff", source, minimum=0, maximum=MAX_TAKEOFF_SPEED
            )
        if "angle_deg" in tk:
            tk_kwargs["angle_deg"] = get_number(tk, "angle_deg", 15.0, "takeoff", source)
        if "push_distance_m" in tk:
            tk_kwargs["push_distance"] = get_number(
                tk, "push_distance_m", 0.15, "takeoff", source, minimum=1e-6
            )
        for key in ("legs", "flight_posture"):
            if key in tk:
                tk_kwargs[key] = str(tk[key])
        if "stretch_back_deg" in tk:
            sb = get_numbers(tk, "stretch_back_deg", (), "takeoff", source, length=2)
            tk_kwargs["stretch_back"] = (math.radians(sb[0]), math.radians(sb[1]))
        try:
            takeoff = TakeoffSpec(**tk_kwargs)
        except ConfigError as exc:
            raise ConfigError(str(exc), source=source) from None
        sim = table.get("sim", {})
        settings = parse_settings(sim, source, extra_keys=("aero",))
        aero = get_bool(sim, "aero", True, "sim", source)
        contact = table.get("contact", {})
        check_keys(contact, _CONTACT, "contact", source)
        friction = parse_friction(contact, source)
        ground = contact.get("ground_height", 0.0)
        if isinstance(ground, list):
            expected = 1 if model == "planar" else 2
            ground_height: float | tuple[float, ...] = tuple(
                numbers(ground, expected, "[contact] ground_height (m, one per foot)", source)
            )
        else:
            ground_height = get_number(contact, "ground_height", 0.0, "contact", source)
        rob = table.get("robot", {})
        check_keys(rob, _ROBOT, "robot", source)
        offset = numbers(
            rob.get("body_com_offset_m", [0.0, 0.0, 0.0]),
            3,
            "[robot] body_com_offset_m (m)",
            source,
        )
        if model == "planar" and offset[1] != 0.0:
            raise ConfigError(
                f"[robot] body_com_offset_m has a lateral (y) component {offset[1]} m, which "
                'the planar model cannot represent; use model = "3d" or set it to 0',
                source=source,
            )
        scale = rob.get("torque_scale", {})
        if not isinstance(scale, dict) or any(
            isinstance(x, bool) or not isinstance(x, int | float) for x in scale.values()
        ):
            raise ConfigError(
                f"[robot] torque_scale must be a table {{joint = fraction in (0, 1]}}, got "
                f"{scale!r}",
                source=source,
            )
        pushes = parse_pushes(table.get("push", []), source)
        result = cls(
            name=str(table["name"]),
            description=str(table.get("description", "")),
            model=model,
            controller=str(table.get("controller", "hqp")),
            initial_overrides=overrides,
            initial_height=get_number(initial, "height", 0.0, "initial", source),
            initial_phase=phase,
            throttle=throttle,
            thrust_start=get_number(thrust, "start_s", 0.0, "thrust", source, minimum=0.0),
            takeoff=takeoff,
            settings=settings,
            aero=aero,
            friction=friction,
            ground_height=ground_height,
            body_com_offset=(float(offset[0]), float(offset[1]), float(offset[2])),
            torque_scale=tuple((str(k), v) for k, v in scale.items()),
            pushes=pushes,
            source=source,
        )
        try:  # names and values of the robot changes are checked against the model
            robot = result.robot()
            for push in result.pushes:
                robot.frame_id(push.frame)
        except RavenError as exc:
            raise ConfigError(str(exc), source=source) from None
        return result

    @classmethod
    def load(cls, name_or_path: str | Path) -> Scenario:
        """Load a shipped scenario by name (``jumping_takeoff``...) or a TOML path."""
        path = resolve("sim", name_or_path)
        return cls.from_dict(read_toml(path), source=str(path))

    # ------------------------------------------------------------------ building
    def robot(self) -> RavenModel:
        """The robot model of this scenario (with its CoM offset and weakened motors)."""
        params = RavenParams()
        if any(self.body_com_offset):
            body = params.body
            (cx, cy, cz), (dx, dy, dz) = body.com_from_hip, self.body_com_offset
            com = (cx + dx, cy + dy, cz + dz)
            params = params.replace(body=replace(body, com_from_hip=com))
        return load_raven(self.model, params, torque_scale=dict(self.torque_scale))

    def feet_ground_heights(self, n_feet: int) -> tuple[float, ...]:
        """Ground height under each foot (m)."""
        if isinstance(self.ground_height, tuple):
            return self.ground_height
        return (float(self.ground_height),) * n_feet

    def initial_state(self, robot: RavenModel) -> tuple[np.ndarray, np.ndarray, ContactState]:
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

    def forces(self, robot: RavenModel) -> RavenForces:
        """The external forces of the run: springs, the scenario's thrust, aerodynamics.

        The controllers know them exactly (the scenario's pushes they do not).
        """
        return RavenForces(robot, throttle=self.throttle_schedule(), aero=self.aero)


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
