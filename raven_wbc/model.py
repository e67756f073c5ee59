"""RAVEN in Pinocchio: the paper's planar sagittal model and the 3D free-flyer model.

Both come from the same URDF (:mod:`raven_wbc.urdf`).

* ``kind="3d"``: free-flyer base (nq = 7 + 6, nv = 6 + 6), both legs independent.
  Base velocity is Pinocchio's: linear and angular velocity in the base frame.
* ``kind="planar"``: the paper's model, q = (x, z, pitch, hip, ankle, toe) with nq = nv = 6,
  x and z the hip position in the world, pitch nose-up positive. The two legs are
  synchronized and merged into one leg in the sagittal plane carrying *both* legs' inertia
  (twice one leg's mass and inertia). For motion in the x-z plane this is exact: a body's
  kinetic energy under planar motion depends neither on its lateral offset nor on Ixx, Izz.
  Consequently a planar joint torque is the *sum* of the two legs' motor torques, and a planar
  contact force the sum of both feet's (:attr:`RobotModel.leg_multiplicity` = 2).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from raven_wbc.exceptions import FrameNotFoundError, ModelError, StateError, UnknownNameError
from raven_wbc.feet import Element, Foot, JointStop, RavenFoot
from raven_wbc.params import RavenParams
from raven_wbc.urdf import LEG_SIDES, raven_urdf

KINDS = ("planar", "3d")
LEG_JOINTS = ("hip", "ankle", "toe")
BODY_FRAMES = (
    "base",
    "body_com",
    "wing_force_point",
    "tail_force_point",
    "thrust_point",
    "tail_tip",
    "nose",
    "nose_top",
    "fin_tip",
)
BODY_CONTACTS = ("tail_tip", "nose", "nose_top", "fin_tip")
"""RAVEN's body points that can touch the ground (simulator body contacts)."""
LEG_FRAMES = ("hip_point", "hip", "ankle", "toe", "toe_joint_point", "toe_tip", "back_claw")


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

    The controllers, the simulator and the tasks work with this class; :class:`RavenModel`
    adds RAVEN's parameters, springs and propulsion, and :mod:`raven_wbc.robots` builds it for
    example-robot-data robots.

    Args:
        model: the ``pin.Model``.
        feet: the feet (contact points and stops).
        actuated_joints: names of the actuated joints (1-DoF joints), in torque order.
        q0: nominal configuration (feet on the ground at z = 0).
        name: robot name.
        kind: ``"planar"`` (RAVEN's sagittal model) or ``"3d"`` (free flyer).
        friction_coefficient: Coulomb friction of the feet on the ground.
        torque_limit: stall torque of each actuated joint (N m); default the model's
            ``effortLimit``.
        speed_limit: joint speed limit (rad/s); default the model's ``velocityLimit``.
        speed_droop: True for a DC motor's envelope (torque falls linearly to zero at the
            speed limit, :mod:`raven_wbc.actuators`); False for a box ``|tau| <= limit``.
        leg_multiplicity: legs lumped into each modelled leg (2 in RAVEN's planar model).
        torque_scale: weakened actuators, {joint name: fraction in (0, 1]}.
        visual_model: ``pin.GeometryModel`` of the visual meshes for meshcat (None: none).
        base_frame: the base's frame (orientation tasks, pushes); default ``root_joint`` if
            the model has it, else the world frame (a fixed-base model).
        body_contacts: points of the body that can touch the ground (each a one-point
            :class:`Foot`): the simulator makes them frictional unilateral contacts like
            the feet's; controllers plan with the feet only.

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
    ) -> None:
        self.name = name
        self.kind = kind
        self.model = model
        self.feet: Sequence[Foot] = list(feet)
        self.leg_multiplicity = leg_multiplicity
        self.visual_model = visual_model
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
            lo, hi = self.model.lowerPositionLimit, self.model.upperPositionLimit
            bad = np.flatnonzero((q < lo - tolerance) | (q > hi + tolerance))
            if self.free_flyer:  # the base's position and quaternion have no limits
                bad = bad[bad >= 7]
            if bad.size:
                i = int(bad[0])
                raise StateError(
                    name,
                    f"q[{i}] = {q[i]:.6g} is outside its joint limits [{lo[i]:.6g}, {hi[i]:.6g}]",
                )
        return q

    def check_velocity(self, v: np.ndarray, *, name: str = "v") -> np.ndarray:
        """Validate a velocity (or acceleration) vector: shape nv, finite."""
        return self._check_vector(v, self.nv, name)

    def check_torque(self, tau: np.ndarray, *, name: str = "tau") -> np.ndarray:
        """Validate an actuated-torque vector: one entry per hip and ankle, finite."""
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


class RavenModel(RobotModel):
    """RAVEN: the paper's planar sagittal model or the 3D free flyer, with its parameters.

    Attributes:
        params: the :class:`~raven_wbc.params.RavenParams` it was built from.
        urdf_text: the URDF it was loaded from.
        feet: one :class:`~raven_wbc.feet.RavenFoot` (planar) or two (3D, left then right).
        q0: the paper's initial pose with the toes flat on the ground (z = 0).
    """

    feet: list[RavenFoot]

    def __init__(
        self,
        kind: str,
        model: pin.Model,
        params: RavenParams,
        urdf_text: str,
        torque_scale: dict[str, float] | None = None,
    ) -> None:
        self.params = params
        self.urdf_text = urdf_text
        prefixes = [""] if kind == "planar" else [f"{s}_" for s in LEG_SIDES]
        names = ["leg"] if kind == "planar" else list(LEG_SIDES)
        frame_ids = {f.name: i for i, f in reversed(list(enumerate(model.frames)))}

        def fid(name: str) -> int:
            if name not in frame_ids:
                raise FrameNotFoundError(name, frame_ids)
            return frame_ids[name]

        feet = []
        for name, pre in zip(names, prefixes, strict=True):
            toe_joint = model.getJointId(pre + "toe")
            hip, ankle = model.getJointId(pre + "hip"), model.getJointId(pre + "ankle")
            toe_q, toe_v = model.idx_qs[toe_joint], model.idx_vs[toe_joint]
            feet.append(
                RavenFoot(
                    name=name,
                    points=(
                        (Element.JOINT_POINT, fid(pre + "toe_joint_point")),
                        (Element.TIP, fid(pre + "toe_tip")),
                    ),
                    stop=JointStop(toe_q, toe_v, params.leg.toe_stop),
                    toe_q=toe_q,
                    toe_v=toe_v,
                    hip_q=model.idx_qs[hip],
                    ankle_q=model.idx_qs[ankle],
                    hip_v=model.idx_vs[hip],
                    ankle_v=model.idx_vs[ankle],
                )
            )
        self.feet = feet
        self.kind = kind
        self.model = model
        act = params.actuator
        multiplicity = 2 if kind == "planar" else 1
        super().__init__(
            model,
            feet,
            [f"{pre}{j}" if kind == "3d" else j for pre in prefixes for j in ("hip", "ankle")],
            self.initial_configuration(),
            name="raven",
            kind=kind,
            friction_coefficient=params.contact.friction_coefficient,
            torque_limit=np.full(2 * len(feet), act.joint_stall_torque * multiplicity),
            speed_limit=np.full(2 * len(feet), act.joint_speed_limit),
            speed_droop=True,
            leg_multiplicity=multiplicity,
            torque_scale=torque_scale,
            base_frame="base",
            body_contacts=[
                Foot(name=name, points=((Element.TIP, fid(name)),)) for name in BODY_CONTACTS
            ],
        )
        self.feet = feet

    # ------------------------------------------------------------------ configurations
    def configuration(
        self, x: float, z: float, pitch: float, hip: float, ankle: float, toe: float
    ) -> np.ndarray:
        """A configuration from the paper's six coordinates (both legs alike in 3D).

        Args:
            x: hip position forward (m).
            z: hip height (m).
            pitch: body pitch, nose-up positive (rad).
            hip: hip angle (rad).
            ankle: ankle angle (rad).
            toe: toe deflection (rad).
        """
        if self.kind == "planar":
            return np.array([x, z, pitch, hip, ankle, toe], dtype=float)
        # Nose-up pitch is a rotation about -y.
        quat = pin.Quaternion(pin.AngleAxis(pitch, np.array([0.0, -1.0, 0.0])))
        base = np.array([x, 0.0, z, quat.x, quat.y, quat.z, quat.w])
        return np.concatenate([base, [hip, ankle, toe] * len(self.feet)])

    @functools.cached_property
    def spring_indices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Index arrays (ankle q, ankle v, toe q, toe v) of the modelled feet's springs."""
        feet = self.feet
        return (
            np.array([f.ankle_q for f in feet], dtype=np.intp),
            np.array([f.ankle_v for f in feet], dtype=np.intp),
            np.array([f.toe_q for f in feet], dtype=np.intp),
            np.array([f.toe_v for f in feet], dtype=np.intp),
        )

    def initial_configuration(self) -> np.ndarray:
        """The paper's initial pose with the toe joint points on the ground (z = 0)."""
        p = self.params.initial
        q = self.configuration(0.0, 0.0, p.pitch, p.hip, p.ankle, p.toe_deflection)
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, q)
        height = data.oMf[self.feet[0].toe_joint_frame].translation[2]
        q[1 if self.kind == "planar" else 2] -= height
        return q

    def velocity(
        self,
        q: np.ndarray,
        xd: float,
        zd: float,
        pitchd: float,
        hipd: float,
        ankled: float,
        toed: float,
    ) -> np.ndarray:
        """A velocity from the paper's six rates (world-frame xd, zd; both legs alike in 3D)."""
        if self.kind == "planar":
            return np.array([xd, zd, pitchd, hipd, ankled, toed], dtype=float)
        rotation = pin.Quaternion(q[3:7]).toRotationMatrix()
        lin = rotation.T @ np.array([xd, 0.0, zd])
        base = np.concatenate([lin, [0.0, -pitchd, 0.0]])
        return np.concatenate([base, [hipd, ankled, toed] * len(self.feet)])

    # ------------------------------------------------------------------ planar <-> 3D
    def to_3d(
        self, q: np.ndarray, v: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Map a planar state to the symmetric 3D state (both legs alike)."""
        if self.kind != "planar":
            raise ModelError("to_3d() is for the planar model")
        robot3d = load_raven("3d", self.params)
        q3 = robot3d.configuration(*q)
        v3 = None if v is None else robot3d.velocity(q3, *v)
        return q3, v3


def _build_3d(urdf_text: str) -> pin.Model:
    try:
        return pin.buildModelFromXML(urdf_text, pin.JointModelFreeFlyer())
    except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError
        raise ModelError(f"cannot build a Pinocchio model from the URDF: {exc}") from exc


def _check_raven_urdf(model: pin.Model) -> None:
    """Check that a loaded URDF has the joints and frames RAVEN's code relies on."""
    missing = [
        f"{s}_{j}" for s in LEG_SIDES for j in LEG_JOINTS if not model.existJointName(f"{s}_{j}")
    ]
    missing += [f for f in BODY_FRAMES if not model.existFrame(f)]
    missing += [
        f"{s}_{f}" for s in LEG_SIDES for f in LEG_FRAMES if not model.existFrame(f"{s}_{f}")
    ]
    if missing:
        raise ModelError(f"the URDF is not a RAVEN description: missing {', '.join(missing)}")


def _build_planar(model3d: pin.Model) -> pin.Model:
    """Build the planar model from the 3D one: root (x, z, pitch), one merged leg at y = 0."""
    planar = pin.Model()
    planar.name = "raven_planar"
    root = pin.JointModelComposite(3)
    root.addJoint(pin.JointModelPX())
    root.addJoint(pin.JointModelPZ())
    root.addJoint(pin.JointModelRevoluteUnaligned(np.array([0.0, -1.0, 0.0])))
    inf = np.full(3, np.inf)
    rid = planar.addJoint(0, root, pin.SE3.Identity(), "root", inf, inf, -inf, inf)
    planar.addJointFrame(rid)
    planar.appendBodyToJoint(
        rid, model3d.inertias[model3d.getJointId("root_joint")], pin.SE3.Identity()
    )
    joint_map = {model3d.getJointId("root_joint"): rid}
    parent = rid
    for j in LEG_JOINTS:
        jid3 = model3d.getJointId(f"left_{j}")
        placement = model3d.jointPlacements[jid3].copy()
        if j == "hip":
            placement.translation = placement.translation * np.array([1.0, 0.0, 1.0])
        idx_q, idx_v = model3d.idx_qs[jid3], model3d.idx_vs[jid3]
        axis = np.array([0.0, -1.0, 0.0])  # every leg joint turns +x toward +z
        parent = planar.addJoint(
            parent,
            pin.JointModelRevoluteUnaligned(axis),
            placement,
            j,
            model3d.effortLimit[idx_v : idx_v + 1] * 2.0,
            model3d.velocityLimit[idx_v : idx_v + 1],
            model3d.lowerPositionLimit[idx_q : idx_q + 1],
            model3d.upperPositionLimit[idx_q : idx_q + 1],
        )
        planar.addJointFrame(parent)
        inertia = model3d.inertias[jid3]
        planar.appendBodyToJoint(
            parent,
            pin.Inertia(2.0 * inertia.mass, inertia.lever, 2.0 * inertia.inertia),
            pin.SE3.Identity(),
        )
        joint_map[jid3] = parent
    for frame in model3d.frames:
        if frame.parentJoint not in joint_map or frame.type == pin.FrameType.JOINT:
            continue
        name = frame.name
        if name.startswith("left_"):
            name = name[len("left_") :]
        elif name.startswith("right_") or name == "root_joint":
            continue
        placement = frame.placement.copy()
        if frame.parentJoint == model3d.getJointId("root_joint"):
            placement.translation = placement.translation * np.array([1.0, 0.0, 1.0])
        if planar.existFrame(name):
            continue
        planar.addFrame(pin.Frame(name, joint_map[frame.parentJoint], placement, frame.type))
    return planar


def load_raven(
    kind: str = "planar",
    params: RavenParams | None = None,
    *,
    urdf_path: str | Path | None = None,
    torque_scale: dict[str, float] | None = None,
) -> RavenModel:
    """Load RAVEN.

    Args:
        kind: ``"planar"`` (the paper's sagittal model, nv = 6) or ``"3d"`` (free flyer with
            two independent legs, nv = 12).
        params: parameters; the default is :class:`~raven_wbc.params.RavenParams`. The URDF is
            generated from them unless ``urdf_path`` is given.
        urdf_path: a URDF file to load instead (it must name RAVEN's joints and frames).
        torque_scale: weakened actuators, {actuated joint name: fraction of the stall torque
            in (0, 1]} (e.g. ``{"left_hip": 0.7, "left_ankle": 0.7}``: one leg 30 % weaker).
            The simulator saturates with it and the controllers plan with it.

    Raises:
        UnknownNameError: ``kind`` is not ``planar`` or ``3d``.
        ModelError: the URDF is missing, malformed, or not a RAVEN description.
    """
    if kind not in KINDS:
        raise UnknownNameError("model kind", kind, KINDS)
    params = params or RavenParams()
    if urdf_path is not None:
        path = Path(urdf_path)
        if not path.is_file():
            raise ModelError(f"URDF file not found: {path}")
        urdf_text = path.read_text()
    else:
        urdf_text = raven_urdf(params)
    model3d = _build_3d(urdf_text)
    _check_raven_urdf(model3d)
    model = model3d if kind == "3d" else _build_planar(model3d)
    return RavenModel(kind, model, params, urdf_text, torque_scale)


def wrap_angle(angle: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    wrapped = math.atan2(math.sin(angle), math.cos(angle))
    return math.pi if wrapped == -math.pi else wrapped
