"""RAVEN in Pinocchio: the paper's planar sagittal model and the 3D free-flyer model.

Both come from the same URDF (:mod:`raven_wbc.robots.raven.urdf`).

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
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from raven_wbc.core.actuators import DCMotorPower
from raven_wbc.core.feet import ContactElement, Element, Foot, JointStop, SolePoint
from raven_wbc.core.forces import ExternalForceModel
from raven_wbc.core.model import KINDS, RobotModel
from raven_wbc.core.values import finite_number
from raven_wbc.exceptions import FrameNotFoundError, ModelError, StateError, UnknownNameError
from raven_wbc.robots.raven.params import RavenParams
from raven_wbc.robots.raven.urdf import LEG_SIDES, raven_urdf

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
LEG_FRAMES = (
    "hip_point",
    "hip",
    "ankle",
    "toe",
    "toe_joint_point",
    "toe_tip",
    "inner_toe_tip",
    "outer_toe_tip",
    "back_claw",
)
FOOTPRINT_FRAMES = ("inner_toe_tip", "outer_toe_tip")
"""The leg frames only the footprint uses: a URDF without them loads with the line feet."""
FOOTPRINT_POINTS = ("toe_joint_point", "toe_tip", "inner_toe_tip", "outer_toe_tip")
"""A footprint foot's points, in order (:class:`~raven_wbc.core.feet.SolePoint` 0 .. 3): the
toe joint point, the middle toe's tip, the inner and the outer side toe's tips."""


@dataclass(frozen=True, kw_only=True)
class RavenFoot(Foot):
    """RAVEN's foot (a leg's toe) with the indices of its leg's joints.

    Attributes:
        toe_q, toe_v: index of the toe deflection in q and v.
        hip_q, ankle_q: indices of the hip and ankle angles in q.
        hip_v, ankle_v: indices of the hip and ankle joints in v.
    """

    toe_q: int
    toe_v: int
    hip_q: int
    ankle_q: int
    hip_v: int
    ankle_v: int

    @property
    def toe_joint_frame(self) -> int:
        """Frame id of the toe joint point (first FLAT contact point)."""
        return self.points[0][1]

    @property
    def toe_tip_frame(self) -> int:
        """Frame id of the (middle) toe's tip (second FLAT contact point, PIVOT point)."""
        return self.points[1][1]

    @property
    def toe_joint_element(self) -> ContactElement:
        """The toe joint point's contact element: ``JOINT_POINT``, or a footprint's point 0."""
        return self.points[0][0]


class RavenModel(RobotModel):
    """RAVEN: the paper's planar sagittal model or the 3D free flyer, with its parameters.

    Attributes:
        params: the :class:`~raven_wbc.robots.raven.params.RavenParams` it was built from.
        urdf_text: the URDF it was loaded from.
        feet: one :class:`~raven_wbc.core.feet.RavenFoot` (planar) or two (3D, left then right).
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
        footprint: bool = False,
    ) -> None:
        if footprint and kind != "3d":
            raise ModelError(
                "the footprint spreads the toes sideways, which only the 3D model has: use "
                "kind='3d' (the planar model's merged leg keeps its sagittal two-point foot)"
            )
        self.params = params
        self.footprint = footprint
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
            points: tuple[tuple[ContactElement, int], ...] = (
                tuple(
                    (SolePoint(k, len(FOOTPRINT_POINTS)), fid(pre + frame))
                    for k, frame in enumerate(FOOTPRINT_POINTS)
                )
                if footprint
                else (
                    (Element.JOINT_POINT, fid(pre + "toe_joint_point")),
                    (Element.TIP, fid(pre + "toe_tip")),
                )
            )
            feet.append(
                RavenFoot(
                    name=name,
                    points=points,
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
            power_model=DCMotorPower(
                gear_ratio=act.gear_ratio,
                gearbox_efficiency=act.gearbox_efficiency,
                torque_constant=act.torque_constant,
                winding_resistance=act.winding_resistance,
                multiplicity=multiplicity,
            ),
        )
        # The base filled in a footprint's sole coordinates (RavenFoot copies).
        self.feet = typing.cast(list[RavenFoot], list(self.feet))

    # ------------------------------------------------------------------ forces and drawing
    def external_force_model(
        self,
        *,
        throttle: float | Callable[[float], float] = 0.0,
        aero: bool = True,
        wind: np.ndarray | Callable[[float], np.ndarray] | None = None,
    ) -> ExternalForceModel:
        """RAVEN's springs, thrust (``throttle``: a constant or a schedule) and aerodynamics.

        See :class:`~raven_wbc.robots.raven.forces.RavenForces`.
        """
        from raven_wbc.robots.raven.forces import RavenForces

        return RavenForces(self, throttle=throttle, aero=aero, wind=wind)

    def parameters(self) -> list[Any]:
        """Every parameter, given by the paper or assumed (:func:`parameter_table`)."""
        from raven_wbc.robots.raven.params import parameter_table

        return list(parameter_table(self.params))

    def visual_geometry(self) -> tuple[pin.Model, pin.GeometryModel]:
        """The 3D model and the URDF's visual geometry (both kinds are drawn in 3D)."""
        from raven_wbc.robots.raven.visuals import raven_visual_model

        return raven_visual_model(self)

    def drawn_configuration(self, q: np.ndarray) -> np.ndarray:
        """The 3D configuration that draws ``q`` (the planar model's: both legs alike)."""
        if self.kind == "planar":
            return np.asarray(self.to_3d(q)[0], dtype=float)
        return q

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

        Raises:
            StateError: a value that is not a finite number.
        """
        values = {"x": x, "z": z, "pitch": pitch, "hip": hip, "ankle": ankle, "toe": toe}
        for name, value in values.items():
            if not finite_number(value):
                raise StateError(name, f"must be a finite number, got {value!r}")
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
        q = self.check_configuration(q, limits=False)
        v = None if v is None else self.check_velocity(v)
        robot3d = load_raven("3d", self.params)
        q3 = robot3d.configuration(*q)
        v3 = None if v is None else robot3d.velocity(q3, *v)
        return q3, v3


def _build_3d(urdf_text: str) -> pin.Model:
    try:
        return pin.buildModelFromXML(urdf_text, pin.JointModelFreeFlyer())
    except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError
        raise ModelError(f"cannot build a Pinocchio model from the URDF: {exc}") from exc


def _check_raven_urdf(model: pin.Model, footprint: bool = False) -> None:
    """Check that a loaded URDF has the joints and frames RAVEN's code relies on."""
    missing = [
        f"{s}_{j}" for s in LEG_SIDES for j in LEG_JOINTS if not model.existJointName(f"{s}_{j}")
    ]
    missing += [f for f in BODY_FRAMES if not model.existFrame(f)]
    needed = [f for f in LEG_FRAMES if footprint or f not in FOOTPRINT_FRAMES]
    missing += [f"{s}_{f}" for s in LEG_SIDES for f in needed if not model.existFrame(f"{s}_{f}")]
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
        placement = frame.placement.copy()  # in the sagittal plane (the side toes' tips too)
        placement.translation = placement.translation * np.array([1.0, 0.0, 1.0])
        if planar.existFrame(name):
            continue
        planar.addFrame(pin.Frame(name, joint_map[frame.parentJoint], placement, frame.type))
    return planar


def planar_twin(robot: RavenModel) -> RavenModel:
    """The planar model of a 3D one: the same parameters and URDF, both legs merged.

    Raises:
        ModelError: ``robot`` is not the 3D model.
    """
    if robot.kind != "3d":
        raise ModelError(f"planar_twin takes the 3D model, got the {robot.kind} one")
    return RavenModel("planar", _build_planar(robot.model), robot.params, robot.urdf_text)


def load_raven(
    kind: str = "planar",
    params: RavenParams | None = None,
    *,
    urdf_path: str | Path | None = None,
    torque_scale: dict[str, float] | None = None,
    footprint: bool = False,
) -> RavenModel:
    """Load RAVEN.

    Args:
        kind: ``"planar"`` (the paper's sagittal model, nv = 6) or ``"3d"`` (free flyer with
            two independent legs, nv = 12).
        params: parameters; the default is :class:`~raven_wbc.robots.raven.params.RavenParams`.
            The URDF is generated from them unless ``urdf_path`` is given.
        urdf_path: a URDF file to load instead (it must name RAVEN's joints and frames).
        torque_scale: weakened actuators, {actuated joint name: fraction of the stall torque
            in (0, 1]} (e.g. ``{"left_hip": 0.7, "left_ankle": 0.7}``: one leg 30 % weaker).
            The simulator saturates with it and the controllers plan with it.
        footprint: 3D only: each foot touches the ground with its toe's whole footprint
            (:data:`FOOTPRINT_POINTS`: the toe joint point and the three front toes' tips,
            a flat sole on the toe with the toe's stop) instead of the paper's two-point
            sagittal line (toe joint point and toe tip). The line lets a foot roll about it,
            so on both feet the body sways sideways freely; the footprint holds it.

    Raises:
        UnknownNameError: ``kind`` is not ``planar`` or ``3d``.
        ModelError: the URDF is missing, malformed, or not a RAVEN description; the
            footprint asked of the planar model.
    """
    if not isinstance(kind, str) or kind not in KINDS:
        raise UnknownNameError("model kind", str(kind), KINDS)
    if params is not None and not isinstance(params, RavenParams):
        raise ModelError(
            f"params must be a RavenParams (RavenParams().with_values({{'body.mass': 0.5}}) "
            f"changes some), got {type(params).__name__}"
        )
    if not isinstance(footprint, bool):
        raise ModelError(f"footprint must be True or False, got {footprint!r}")
    if torque_scale is not None and not isinstance(torque_scale, Mapping):
        raise ModelError(
            "torque_scale must map actuated joint names to fractions in (0, 1], got "
            f"{torque_scale!r}"
        )
    params = params or RavenParams()
    if urdf_path is not None:
        path = Path(urdf_path)
        if not path.is_file():
            raise ModelError(f"URDF file not found: {path}")
        try:
            urdf_text = path.read_text()
        except UnicodeDecodeError as exc:
            raise ModelError(f"URDF file {path} is not UTF-8 text: {exc}") from None
    else:
        urdf_text = raven_urdf(params)
    model3d = _build_3d(urdf_text)
    _check_raven_urdf(model3d, footprint)
    model = model3d if kind == "3d" else _build_planar(model3d)
    return RavenModel(kind, model, params, urdf_text, torque_scale, footprint)
