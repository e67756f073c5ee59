"""A legged robot in Pinocchio, robot-agnostic: :class:`RobotModel` and vector checks.

A :class:`RobotModel` is a ``pin.Model`` with its feet (:mod:`raven_wbc.core.feet`), its
actuated joints and their limits, a nominal pose and the external-force model of its passive
elements (:mod:`raven_wbc.core.forces`; zero by default). Robots are built by the packages of
:mod:`raven_wbc.robots` (any free-flyer model with named feet, example-robot-data robots, the
shipped bird-inspired robot); the controllers, the simulator and the tasks see only this class.

Two model kinds:

* ``kind="3d"``: a free-flyer base; base velocity is Pinocchio's (linear and angular
  velocity in the base frame).
* ``kind="planar"``: a sagittal (x-z plane) model whose root is (x, z, pitch) with pitch
  nose-up positive; symmetric legs may be lumped into one
  (:attr:`RobotModel.leg_multiplicity`: its joint torques and contact forces are sums).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from raven_wbc.core.actuators import MechanicalPower, PowerModel
from raven_wbc.core.feet import Foot, JointStop
from raven_wbc.core.forces import ExternalForceModel
from raven_wbc.exceptions import FrameNotFoundError, ModelError, StateError, UnknownNameError

KINDS = ("planar", "3d")
"""Model kinds: a sagittal-plane model or a 3D free flyer."""
MEASURED_LIMIT_TOLERANCE = 0.1
"""How far (rad, or m for a prismatic joint) a configuration given to a controller may lie
beyond a joint limit of the controller's model: a measured pose carries sensor noise (at most
a tenth of this, ``[truth] sensor_noise_q``) and the simulator's stops project the joints
back onto them, but a joint 0.1 rad (5.7 deg) past its stop is no pose the robot can be in,
and a controller would plan plausible torques for it. A ``[truth]`` robot whose joint ranges
reach further than the model's is refused at load for the same reason."""


def check_vector(x: np.ndarray, size: int, name: str) -> np.ndarray:
    """``x`` as a float vector of ``size`` finite entries, or :class:`StateError` naming it."""
    if (
        type(x) is np.ndarray
        and x.dtype == np.float64
        and x.shape == (size,)
        and math.isfinite(x.sum())
    ):
        return x  # the common case, in four cheap tests
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise StateError(name, f"is not a numeric vector ({exc})") from None
    if arr.shape != (size,):
        raise StateError(name, f"has shape {arr.shape}, expected ({size},)")
    if not np.all(np.isfinite(arr)):
        raise StateError(
            name, f"contains NaN or inf at indices {np.flatnonzero(~np.isfinite(arr)).tolist()}"
        )
    return arr


class RobotModel:
    """A legged robot in Pinocchio: model, feet, actuated joints, limits and a nominal pose.

    The controllers, the simulator and the tasks work with this class; the packages of
    :mod:`raven_wbc.robots` build it (and subclass it for a robot with its own parameters,
    springs or propulsion: :meth:`external_force_model`).

    Args:
        model: the ``pin.Model``.
        feet: the feet (contact points and stops).
        actuated_joints: names of the actuated joints (1-DoF joints), in torque order.
        q0: nominal configuration (feet on the ground at z = 0).
        name: robot name.
        kind: ``"planar"`` (a sagittal x-z model) or ``"3d"`` (free flyer).
        friction_coefficient: Coulomb friction of the feet on the ground.
        torque_limit: stall torque of each actuated joint (N m); default the model's
            ``effortLimit``.
        speed_limit: joint speed limit (rad/s); default the model's ``velocityLimit``.
        speed_droop: True for a DC motor's envelope (torque falls linearly to zero at the
            speed limit, :mod:`raven_wbc.core.actuators`); False for a box ``|tau| <= limit``.
        leg_multiplicity: legs lumped into each modelled leg (2 for a planar model of two
            synchronized legs).
        torque_scale: weakened actuators, {joint name: fraction in (0, 1]}.
        visual_model: ``pin.GeometryModel`` of the visual meshes for meshcat (None: none).
        base_frame: the base's frame (orientation tasks, pushes); default ``root_joint`` if
            the model has it, else the world frame (a fixed-base model).
        body_contacts: points of the body that can touch the ground (each a one-point
            :class:`Foot`): the simulator makes them frictional unilateral contacts like
            the feet's; controllers plan with the feet only.
        power_model: how the actuated joints draw power (default mechanical power).

    Raises:
        ModelError: inconsistent sizes, unknown joint names, bad limits.
    """

    def __init__(
        self,
        model: pin.Model,
        feet: Sequence[Foot],
        actuated_joints: Sequence[str],
        q0: np.ndarray,
        *,
        name: str,
        kind: str = "3d",
        friction_coefficient: float,
        torque_limit: np.ndarray | None = None,
        speed_limit: np.ndarray | None = None,
        speed_droop: bool = False,
        leg_multiplicity: int = 1,
        torque_scale: dict[str, float] | None = None,
        visual_model: pin.GeometryModel | None = None,
        base_frame: str | None = None,
        body_contacts: Sequence[Foot] = (),
        power_model: PowerModel | None = None,
    ) -> None:
        self.name = name
        self.kind = kind
        self.model = model
        if kind == "planar" and any(f.many_points for f in feet):
            raise ModelError(
                "a planar model's feet have one or two points: a sole of three or more "
                "points needs a 3D model"
            )
        self.feet: Sequence[Foot] = [_with_sole(model, f) for f in feet]
        self.leg_multiplicity = leg_multiplicity
        self.visual_model = visual_model
        self.power_model: PowerModel = power_model or MechanicalPower()
        self._frame_ids: dict[str, int] = {}
        for i, frame in enumerate(model.frames):
            self._frame_ids.setdefault(frame.name, i)
        missing = [j for j in actuated_joints if not model.existJointName(j)]
        if missing:
            raise ModelError(f"actuated joints {missing} are not joints of the model")
        joint_ids = [model.getJointId(j) for j in actuated_joints]
        if any(model.nvs[j] != 1 or model.nqs[j] != 1 for j in joint_ids):
            raise ModelError(
                "actuated joints must have one degree of freedom and one coordinate each "
                "(revolute or prismatic; not continuous or multi-DoF joints)"
            )
        self.actuated_names = list(actuated_joints)
        self.actuated_q = np.array([model.idx_qs[j] for j in joint_ids], dtype=int)
        self.actuated_v = np.array([model.idx_vs[j] for j in joint_ids], dtype=int)
        self.selection = np.zeros((len(self.actuated_v), model.nv))
        self.selection[np.arange(len(self.actuated_v)), self.actuated_v] = 1.0
        self.contact_frames = [model.frames[fid].name for f in self.feet for _, fid in f.points]
        if not (
            isinstance(friction_coefficient, int | float)
            and not isinstance(friction_coefficient, bool)
            and friction_coefficient >= 0.0
            and math.isfinite(friction_coefficient)
        ):
            raise ModelError(f"friction coefficient must be >= 0, got {friction_coefficient}")
        self.friction_coefficient = float(friction_coefficient)
        na = len(self.actuated_v)
        self.torque_limit = self._limits(torque_limit, model.effortLimit, "torque_limit")
        self.speed_limit = self._limits(speed_limit, model.velocityLimit, "speed_limit")
        self.speed_droop = speed_droop
        lower, upper = model.lowerPositionLimit, model.upperPositionLimit
        crossed = np.flatnonzero(lower > upper)
        if crossed.size:
            i = int(crossed[0])
            raise ModelError(
                f"joint {self.joint_name_of_q(i, model)!r}: position limits [{lower[i]:g}, "
                f"{upper[i]:g}] (q[{i}]) must satisfy lower <= upper"
            )
        self._limits_by_tolerance: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self.torque_scale = self._torque_scale(torque_scale or {})
        """Fraction (na,) of the stall torque each actuator has (1: nominal; a weak motor < 1)."""
        self.q0 = np.asarray(q0, dtype=float).copy()
        if self.q0.shape != (model.nq,) or not np.all(np.isfinite(self.q0)):
            raise ModelError(
                f"q0 must be {model.nq} finite numbers, got shape {self.q0.shape}"
                + ("" if self.q0.shape != (model.nq,) else " with NaN or inf")
            )
        self.lower_triangle = np.tril_indices(model.nv, -1)
        """Indices of the strict lower triangle of an nv x nv matrix (M symmetrization)."""
        assert self.torque_limit.shape == (na,)
        if base_frame is None:
            base_frame = "root_joint" if "root_joint" in self._frame_ids else model.frames[0].name
        self.frame_id(base_frame)
        self.base_frame = base_frame
        self.body_contacts: tuple[Foot, ...] = tuple(body_contacts)
        self.contact_groups: tuple[Foot, ...] = (*self.feet, *self.body_contacts)
        """The feet, then the body contacts: the simulator's contact state has one entry each."""
        self.joint_stops = self._joint_stops()
        """Every finite position limit of a one-dof joint as a :class:`JointStop` (both sides),
        except the feet's own stops: the simulator makes them unilateral constraints."""

    def _joint_stops(self) -> tuple[JointStop, ...]:
        model = self.model
        own = {(f.stop.q, f.stop.side) for f in self.feet if f.stop is not None}
        stops = []
        for j in range(1, model.njoints):
            if model.nqs[j] != 1 or model.nvs[j] != 1:
                continue
            iq, iv = model.idx_qs[j], model.idx_vs[j]
            for side, bound in (
                (-1, model.lowerPositionLimit[iq]),
                (1, model.upperPositionLimit[iq]),
            ):
                if math.isfinite(bound) and (iq, side) not in own:
                    stops.append(JointStop(iq, iv, float(bound), side, model.names[j]))
        return tuple(stops)

    def _limits(self, given: np.ndarray | None, default: np.ndarray, label: str) -> np.ndarray:
        na = len(self.actuated_v)
        if given is None:
            values = np.asarray(default, dtype=float)[self.actuated_v]
        else:
            given = np.asarray(given, dtype=float)
            if given.size not in (1, na):
                raise ModelError(
                    f"{label} must be one value or {na} (one per actuated joint), got {given.size}"
                )
            values = np.broadcast_to(given.reshape(-1), (na,)).copy()
        if not np.all(np.isfinite(values)) or np.any(values <= 0):
            raise ModelError(f"{label} must be finite and > 0 for every actuated joint: {values}")
        return values

    def _torque_scale(self, scale: dict[str, float]) -> np.ndarray:
        out = np.ones(len(self.actuated_v))
        for name, value in scale.items():
            if name not in self.actuated_names:
                raise UnknownNameError("actuated joint", name, self.actuated_names)
            if not (isinstance(value, int | float) and 0.0 < value <= 1.0):
                raise ModelError(f"torque scale of {name} must be in (0, 1], got {value!r}")
            out[self.actuated_names.index(name)] = float(value)
        return out

    # ------------------------------------------------------------------ external forces
    def external_force_model(self) -> ExternalForceModel:
        """A new model of the robot's own external forces (its passive elements).

        The base robot has none (zero force); a robot package with springs, propulsion or
        aerodynamics overrides this.
        """
        return ExternalForceModel(self.nv)

    @functools.cached_property
    def forces(self) -> ExternalForceModel:
        """The robot's default external-force model (:meth:`external_force_model`).

        Shared: what the simulator and the controllers use unless given another.
        """
        return self.external_force_model()

    def parameters(self) -> list[Any]:
        """The robot's declared parameters (rows with name, value, unit, origin, note).

        The base robot declares none; a robot package lists its parameter table.
        """
        return []

    def visual_geometry(self) -> tuple[pin.Model, pin.GeometryModel]:
        """The model and visual geometry that draw the robot (meshcat).

        Raises:
            ModelError: the robot has no visual geometry.
        """
        if self.visual_model is None:
            raise ModelError(f"robot {self.name!r} has no visual model to draw")
        return self.model, self.visual_model

    def drawn_configuration(self, q: np.ndarray) -> np.ndarray:
        """The configuration of :meth:`visual_geometry`'s model that draws ``q`` (here ``q``)."""
        return q

    # ------------------------------------------------------------------ frames and sizes
    @property
    def nq(self) -> int:
        """Configuration size."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Velocity size."""
        return int(self.model.nv)

    @property
    def total_mass(self) -> float:
        """Total mass of the model (kg)."""
        return float(sum(inertia.mass for inertia in self.model.inertias))

    def frame_id(self, name: str) -> int:
        """Id of the frame ``name``.

        Raises:
            FrameNotFoundError: no such frame; the message lists the valid names.
        """
        fid = self._frame_ids.get(name)
        if fid is None:
            raise FrameNotFoundError(name, self._frame_ids)
        return fid

    def foot(self, name: str) -> Foot:
        """The foot called ``name``."""
        for f in self.feet:
            if f.name == name:
                return f
        raise UnknownNameError("foot", name, [f.name for f in self.feet])

    # ------------------------------------------------------------------ validation
    def check_configuration(
        self, q: np.ndarray, *, name: str = "q", limits: bool = True, tolerance: float = 1e-6
    ) -> np.ndarray:
        """Validate a configuration: shape, finite values, unit quaternion, joint limits.

        Returns:
            ``q`` as a float array.

        Raises:
            StateError: with what was wrong and what is valid.
        """
        q = self._check_vector(q, self.nq, name)
        if self.free_flyer:
            norm = math.sqrt(float(q[3:7] @ q[3:7]))
            if abs(norm - 1.0) > 1e-6:
                raise StateError(name, f"base quaternion q[3:7] has norm {norm:.6g}, must be 1")
        if limits:
            lo, hi = self._widened_limits(tolerance)
            outside = (q < lo) | (q > hi)
            if outside.any():
                i = int(np.flatnonzero(outside)[0])
                lower, upper = lo[i] + tolerance, hi[i] - tolerance
                beyond = max(lower - q[i], q[i] - upper)
                allowed = (
                    f" (a measured pose may lie up to {tolerance:g} beyond)"
                    if tolerance > 1e-6
                    else ""
                )
                raise StateError(
                    name,
                    f"q[{i}] (joint {self.joint_name_of_q(i, self.model)!r}) = {q[i]:.6g} is "
                    f"outside its joint limits [{lower:.6g}, {upper:.6g}] by {beyond:.3g}"
                    + allowed,
                )
        return q

    @staticmethod
    def joint_name_of_q(index: int, model: pin.Model) -> str:
        """The name of the joint whose coordinates hold ``q[index]``."""
        for joint, jname in zip(model.joints, model.names, strict=True):
            if joint.idx_q <= index < joint.idx_q + joint.nq:
                return str(jname)
        return "?"

    def _widened_limits(self, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
        """(lower - tolerance, upper + tolerance) of q, the free flyer's seven unbounded.

        Kept per tolerance: a controller checks every tick's configuration (2 us instead of
        5 us).
        """
        cached = self._limits_by_tolerance.get(tolerance)
        if cached is None:
            lo = np.array(self.model.lowerPositionLimit, dtype=float) - tolerance
            hi = np.array(self.model.upperPositionLimit, dtype=float) + tolerance
            if self.free_flyer:  # the base's position and quaternion have no limits
                lo[:7], hi[:7] = -np.inf, np.inf
            lo.setflags(write=False)
            hi.setflags(write=False)
            cached = self._limits_by_tolerance[tolerance] = (lo, hi)
        return cached

    def check_velocity(self, v: np.ndarray, *, name: str = "v") -> np.ndarray:
        """Validate a velocity (or acceleration) vector: shape nv, finite."""
        return self._check_vector(v, self.nv, name)

    def check_torque(self, tau: np.ndarray, *, name: str = "tau") -> np.ndarray:
        """Validate an actuated-torque vector: one entry per actuated joint, finite."""
        return self._check_vector(tau, len(self.actuated_v), name)

    @staticmethod
    def _check_vector(x: np.ndarray, size: int, name: str) -> np.ndarray:
        return check_vector(x, size, name)

    @functools.cached_property
    def free_flyer(self) -> bool:
        """True if the root joint is a free flyer (q[3:7] is the base quaternion)."""
        return self.model.njoints > 1 and self.model.joints[1].shortname() == "JointModelFreeFlyer"

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(name={self.name!r}, kind={self.kind!r}, nq={self.nq}, "
            f"nv={self.nv}, mass={self.total_mass:.4f} kg, feet={[f.name for f in self.feet]})"
        )


def wrap_angle(angle: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    wrapped = math.atan2(math.sin(angle), math.cos(angle))
    return math.pi if wrapped == -math.pi else wrapped


COPLANAR_TOLERANCE = 1e-6
"""How far (m) a many-point foot's points may be from one plane."""


def _with_sole(model: pin.Model, foot: Foot) -> Foot:
    """``foot`` with its :attr:`Foot.sole` (the points' in-plane coordinates) filled in.

    Raises:
        ModelError: the points of a many-point foot are not fixed to one body, coincide, or
            do not lie in one plane.
    """
    if not foot.many_points:
        return foot
    frames = [model.frames[fid] for _, fid in foot.points]
    joints = {f.parentJoint for f in frames}
    if len(joints) != 1:
        raise ModelError(
            f"foot {foot.name!r}: the points of a foot of three or more points must be fixed "
            f"to one rigid body (a sole); {[f.name for f in frames]} hang on joints "
            f"{sorted(model.names[j] for j in joints)}"
        )
    local = np.array([f.placement.translation for f in frames])
    centred = local - local.mean(axis=0)
    _, sv, vt = np.linalg.svd(centred)
    gaps = np.linalg.norm(local[:, None] - local[None], axis=2)[np.triu_indices(len(local), 1)]
    if gaps.min() < 1e-9:
        raise ModelError(f"foot {foot.name!r}: two of its contact points coincide")
    if sv[2] > COPLANAR_TOLERANCE * math.sqrt(len(local)):
        depth = float(np.abs(centred @ vt[2]).max())
        raise ModelError(
            f"foot {foot.name!r}: its contact points are not in one plane (one is "
            f"{depth:.3g} m from their best plane; a sole's points must be within "
            f"{COPLANAR_TOLERANCE:g} m of one)"
        )
    coords = centred @ vt[:2].T
    given = np.array(foot.sole, dtype=float).reshape(-1, 2)
    if given.size:
        # Only distances within the plane count: the given ones must match the model's.
        mine = np.linalg.norm(coords[:, None] - coords[None], axis=2)
        theirs = np.linalg.norm(given[:, None] - given[None], axis=2)
        if not np.allclose(mine, theirs, atol=COPLANAR_TOLERANCE):
            raise ModelError(f"foot {foot.name!r}: its sole does not match its points' frames")
        return foot
    return dataclasses.replace(foot, sole=tuple((float(x), float(y)) for x, y in coords))
