r"""RAVEN's physical parameters: the single source of every number the model uses.

Each field is declared with :func:`paper` (a value the paper gives, with where it gives it) or
:func:`assumed` (a value the paper does not give, with a one-line rationale). The URDF, the
Pinocchio models, the force models, the tests and the README's assumption table all read them
from here. :func:`parameter_table` lists them.

Conventions used throughout the package:

* World frame: x forward, y to the robot's left, z up; gravity along -z.
* Sagittal-plane angles are positive when they turn +x toward +z ("counterclockwise" in an
  x-right, z-up drawing, i.e. nose-up for the body). Joint axes are chosen accordingly.
* Angles are stored in radians; the paper's degrees are converted here with ``deg``.

**Joint angles: the paper's cumulative reading.** The model's joint coordinates *are* the
paper's relative angles, accumulated in one rotation sense (the sense above) into the
absolute (world) angles of the paper's constraint equations:

.. math::

    \phi_{upper} = \theta_{pitch} + q_{hip}, \quad
    \phi_{lower} = \phi_{upper} + q_{ankle}, \quad
    \phi_{toe} = \phi_{lower} + \theta_3 + q_{toe}.

So ``q_hip`` turns the upper limb from the body's forward axis, ``q_ankle`` is the ankle's
flexion from the straight leg (0 = straight), ``q_toe`` the toe's deflection from the line of
the toe-joint offset (its spring's rest). The justification is closure: Extended Data
Table 2's initial values give 10 + 135 + 145 + 45 + 25 = 360 deg, i.e. the toe lies exactly
flat on the ground at t = 0 with no further offset. The pose is a deep crouch: the upper limb
points up and back (145 deg in the world), the limbs meet at an interior angle of 35 deg, the
hip stands 5.4 cm above the ground, and the hip-to-toe-joint distance can grow by about
0.19 m when the leg extends. (Reading the ankle as the interior angle between the limbs, a
nearly straight leg, leaves 16-32 mm of stroke, makes the paper's 2.5 m/s take-off impossible
and needs an invented toe rest offset to put the toe flat; that reading is not used.)

**What the crouch implies for clearance** (no collision model: documented, not enforced).
In the crouch the ankle sits 7 cm above and 10 cm behind the hip; the legs are 4 cm off the
centreline, at the fuselage's side (8 cm wide), so the upper limb passes the wing root's plane
(the wing at 4.2 cm above the hip spans the whole width): on the real robot the wing root is
cut out or the limbs fold outside it. The fuselage's rear bottom corner clears the ground by
5 mm at the 10 deg pitch; steeper starts put the tail on the ground (the standing take-off
rests on it), and the simulator's body contacts keep it above the ground.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from raven_wbc.core.values import GRAVITY, assumed, given
from raven_wbc.exceptions import ConfigError, UnknownNameError

__all__ = ["GRAVITY", "RavenParams", "assumed", "deg", "paper", "parameter_table"]


def deg(value: float) -> float:
    """Convert degrees to radians."""
    return math.radians(value)


def paper(value: Any, source: str, unit: str = "") -> Any:
    """Declare a field whose value the paper gives (``source`` says where)."""
    return given(value, source, unit)


TABLE2 = "Extended Data Table 2"


@dataclass(frozen=True)
class BodyParams:
    """The body: fuselage, electronics, wings, tail and propeller as one rigid body."""

    mass: float = paper(0.5, TABLE2 + ", body mass", "kg")
    length: float = paper(0.5, TABLE2 + ", body length", "m")
    wingspan: float = paper(1.0, "The robot (wingspan 100 cm)", "m")
    wing_mass: float = paper(0.0616, "Extended Data Table 1 (wings 2 x 30.80 g)", "kg")
    com_from_hip: tuple[float, float, float] = assumed(
        (0.037, 0.0, 0.03),
        "z: 3 cm above the hip, in the fuselage (battery, electronics). x: derived, not tuned "
        "to an outcome: 37 mm ahead of the hip along the body axis makes the paper's initial "
        "pose a static equilibrium without thrust, its 25 deg toe deflection held by the toe "
        "tips' ground force (whole-robot CoM 54 mm ahead of the toe joint, 6 mm behind the toe "
        "tip; rounded to 1 mm)",
        "m, body frame",
    )
    fuselage_width: float = assumed(0.08, "fuselage box width for the inertia model", "m")
    fuselage_height: float = assumed(0.06, "fuselage box height for the inertia model", "m")
    nose_x: float = assumed(
        0.22,
        "nose 0.22 m ahead of the hip: body length 0.5 m with the tail force point at -0.28 m",
        "m, body frame",
    )
    hip_lateral_offset: float = assumed(
        0.04, "legs 8 cm apart, about the fuselage width (3D model only)", "m"
    )
    tail_contact: tuple[float, float] = assumed(
        (-0.28, 0.0),
        "where the tail touches the ground: the fuselage's rear bottom corner under the tail "
        "force point (the V-tail surfaces sit above it, at 0.074 m); 5 mm above the ground in "
        "the paper's crouch",
        "m, body frame (x, z)",
    )
    nose_contact: tuple[float, float] = assumed(
        (0.22, 0.0), "the fuselage's front bottom corner under the propeller", "m, body frame"
    )
    nose_top_contact: tuple[float, float] = assumed(
        (0.22, 0.06), "the fuselage's front top corner (fuselage 6 cm high)", "m, body frame"
    )
    fin_contact: tuple[float, float] = assumed(
        (-0.28, 0.21),
        "the V-tail tips (0.24 m panels at 35 deg dihedral above the tail force point): with "
        "the four points above, the body's outline in the sagittal plane",
        "m, body frame (x, z)",
    )


@dataclass(frozen=True)
class LegParams:
    """One leg (the paper's planar model synchronizes both)."""

    upper_limb_mass: float = paper(0.015, TABLE2 + ", upper limb mass", "kg")
    lower_limb_mass: float = paper(0.015, TABLE2 + ", lower limb mass", "kg")
    palm_mass: float = paper(0.015, TABLE2 + ", palm mass", "kg")
    toe_mass: float = paper(0.005, TABLE2 + ", toe mass", "kg")
    l1: float = paper(0.12, TABLE2 + ", l1 upper limb length", "m")
    l2: float = paper(0.12, TABLE2 + ", l2 lower limb length", "m")
    l3: float = paper(0.023, TABLE2 + ", l3 offset length of the toe joint", "m")
    l4: float = paper(0.06, TABLE2 + ", l4 toe length", "m")
    theta3: float = paper(deg(45.0), TABLE2 + ", theta3 offset angle of the toe joint", "rad")
    limb_radius: float = assumed(
        0.005,
        "limbs and toe as slender rods of 5 mm radius: their tiny axial inertia, and the 1 cm "
        "width they meet the air with (the legs' drag; the picture draws the palm and toe as "
        "3 cm wide plates, which broadside would meet several times more)",
        "m",
    )
    claw_length: float = assumed(0.02, "back claw 2 cm behind the limb end (frame only)", "m")
    claw_angle: float = assumed(
        deg(-110.0),
        "claw direction relative to the lower limb: pointing straight back, parallel to the "
        "ground, in the initial pose (lower limb at -70 deg), 1 cm above it (frame only)",
        "rad",
    )
    ankle_spring_stiffness: float = paper(
        3.207e-3 * 180.0 / math.pi, TABLE2 + ", ankle spring 3.207 N mm/deg", "N m/rad"
    )
    toe_spring_stiffness: float = paper(
        6.249e-3 * 180.0 / math.pi, TABLE2 + ", toe spring 6.249 N mm/deg", "N m/rad"
    )
    ankle_spring_rest: float = assumed(
        0.0,
        "ankle spring unloaded with the leg straight (flexion 0): it stores energy in flexion "
        "and releases it in extension over the whole range (0.59 J per leg in the crouch)",
        "rad",
    )
    toe_stop: float = assumed(
        deg(50.0),
        "maximum toe deflection (the stop that starts the pivot): 25 deg beyond the initial "
        "deflection; not given",
        "rad",
    )
    hip_limits: tuple[float, float] = assumed(
        (deg(60.0), deg(300.0)),
        "upper limb from 60 deg above the body's forward axis (beside the fuselage, the "
        "crouch at 135 and the stretched-back 180 inside) to 60 deg below it (300): the push "
        "turns it through the straight-down 270",
        "rad",
    )
    ankle_limits: tuple[float, float] = assumed(
        (deg(0.0), deg(160.0)),
        "ankle from the straight leg (no hyperextension) to 160 deg of flexion, 15 deg deeper "
        "than the paper's crouch",
        "rad",
    )
    toe_lower_limit: float = assumed(deg(-30.0), "toe plantar-flexion limit (in flight)", "rad")
    side_toe_angle: float = assumed(
        deg(30.0),
        "the footprint (3D model, [robot] footprint = true): the paper's foot has three front "
        "toes but gives one toe length and no spread; the two side toes as long as the middle "
        "one (l4), 30 deg to either side of it in the toe's plane, so their tips sit 3 cm to "
        "either side (l4 sin 30 deg) and 5.2 cm ahead of the toe joint: a 6 cm wide footprint",
        "rad",
    )


@dataclass(frozen=True)
class ActuatorParams:
    """Hip and ankle actuators: T-Motor AT2303 KV1500 with a 1:19.13 planetary gearbox."""

    gear_ratio: float = paper(19.13, "Actuators: custom planetary gearbox 1:19.13", "")
    motor_no_load_speed: float = paper(
        deg(99_900.0), "Hardware limits: motor theoretical maximum speed 99,900 deg/s", "rad/s"
    )
    motor_rated_power: float = paper(100.0, "Actuators: rated maximum power 100 W", "W")
    supply_voltage: float = paper(11.1, "3-cell LiPo nominal voltage (3 x 3.7 V)", "V")
    motor_kv: float = paper(1500.0, "AT2303 KV1500", "rpm/V")
    gearbox_efficiency: float = assumed(
        0.8, "single-stage compound planetary plus belt; typical 0.8 (paper gives none)", ""
    )
    # The torque-speed envelope: a DC motor's linear line through the no-load speed whose peak
    # mechanical power (at half the no-load speed) equals the rated power. This fixes the stall
    # torque 4 P / w0 and, with the torque constant 1/KV, the winding resistance.

    @property
    def motor_stall_torque(self) -> float:
        """Motor stall torque (N m) of the linear envelope: 4 P_max / w_0."""
        return 4.0 * self.motor_rated_power / self.motor_no_load_speed

    @property
    def joint_speed_limit(self) -> float:
        """Joint speed limit (rad/s): no-load motor speed over the gear ratio."""
        return self.motor_no_load_speed / self.gear_ratio

    @property
    def joint_stall_torque(self) -> float:
        """Joint stall torque (N m): motor stall torque x gear ratio x efficiency."""
        return self.motor_stall_torque * self.gear_ratio * self.gearbox_efficiency

    @property
    def torque_constant(self) -> float:
        """Motor torque constant (N m/A) = 1/KV in SI units."""
        return 60.0 / (2.0 * math.pi * self.motor_kv)

    @property
    def winding_resistance(self) -> float:
        """Winding resistance (ohm) implied by the envelope: V K_t / tau_stall."""
        return self.supply_voltage * self.torque_constant / self.motor_stall_torque


@dataclass(frozen=True)
class AeroParams:
    """Propeller thrust and wing/tail aerodynamics."""

    air_density: float = paper(1.225, TABLE2 + ", air density", "kg/m^3")
    wing_area: float = paper(0.18, TABLE2 + ", wing area", "m^2")
    tail_area: float = paper(0.0864, TABLE2 + ", tail area", "m^2")
    wing_angle_offset: float = paper(deg(7.0), TABLE2 + ", wing angle offset", "rad")
    tail_angle_offset: float = paper(deg(1.0), TABLE2 + ", tail angle offset", "rad")
    thrust_angle_offset: float = paper(deg(7.0), TABLE2 + ", thrust angle offset", "rad")
    max_thrust: float = paper(0.63 * GRAVITY, TABLE2 + ", max thrust 0.63 kgf", "N")
    wing_point: tuple[float, float] = paper(
        (-0.02, 0.042), TABLE2 + ", P_w (x, y of the paper = x, z here)", "m"
    )
    tail_point: tuple[float, float] = paper(
        (-0.28, 0.074), TABLE2 + ", P_t (x, y of the paper = x, z here)", "m"
    )
    force_point_frame: str = assumed(
        "body frame, origin at the hip",
        "the paper's planar model puts [q1; q2] at the hip; P_w, P_t read in that frame",
    )
    thrust_point: tuple[float, float] = assumed(
        (0.22, 0.042), "propeller at the nose, on the wing line", "m, body frame"
    )
    propeller_diameter: float = paper(0.2032, "8-inch GWS 8040 propeller", "m")
    thrust_exponent: float = assumed(
        2.0, "thrust = max_thrust x throttle^2 (thrust ~ rpm^2, rpm ~ throttle)", ""
    )
    propeller_figure_of_merit: float = assumed(
        0.6, "static figure of merit of a small hobby propeller, for E_elec", ""
    )
    propulsion_motor_efficiency: float = assumed(0.75, "brushless motor + ESC efficiency", "")
    wing_oswald: float = assumed(0.8, "Oswald efficiency of a straight wing", "")
    wing_cd0: float = assumed(0.03, "zero-lift drag of a small UAV wing-body", "")
    tail_aspect_ratio: float = assumed(3.0, "V-tail panels treated as one AR 3 surface", "")
    tail_cd0: float = assumed(0.02, "zero-lift drag of the tail", "")
    stall_angle: float = assumed(deg(12.0), "thin-airfoil stall at low Reynolds number", "rad")
    stall_blend: float = assumed(
        deg(3.0), "width of the smooth blend from attached flow to flat-plate flow", "rad"
    )
    leg_drag_coefficient: float = assumed(
        1.2,
        "the legs' segments (upper limb, lower limb with its palm, toe) as circular cylinders "
        "in cross flow: Cd about 1.2 at Reynolds numbers 1e2-1e4 (1 cm at 0.2-15 m/s); the "
        "flow along a segment's axis is not resisted",
        "",
    )
    min_airspeed: float = assumed(
        0.05, "below this airspeed (m/s) aerodynamic forces are zero (angle undefined)", "m/s"
    )

    @property
    def wing_aspect_ratio(self) -> float:
        """Wing aspect ratio b^2 / S (paper's wingspan and area)."""
        return 1.0**2 / self.wing_area


@dataclass(frozen=True)
class ContactParams:
    """Foot-ground contact."""

    friction_coefficient: float = assumed(
        0.8, "silicone pads on a dry floor; the paper gives no coefficient", ""
    )
    min_normal_force: float = assumed(
        0.0, "unilateral contact: the ground only pushes (QP floor on f_n)", "N"
    )


@dataclass(frozen=True)
class InitialPose:
    """The paper's initial simulation pose (Extended Data Table 2)."""

    pitch: float = paper(deg(10.0), TABLE2 + ", initial pitch angle", "rad")
    hip: float = paper(deg(135.0), TABLE2 + ", initial hip angle", "rad")
    ankle: float = paper(deg(145.0), TABLE2 + ", initial ankle angle", "rad")
    toe_deflection: float = paper(deg(25.0), TABLE2 + ", initial toe deflection", "rad")
    angle_convention: str = assumed(
        "cumulative relative angles: upper limb = pitch + hip, lower limb = upper + ankle "
        "(flexion, 0 = straight), toe = lower + theta3 + deflection, all in the nose-up sense",
        "the paper names the angles but does not draw their zero; this reading closes "
        "Table 2's chain exactly (10 + 135 + 145 + 45 + 25 = 360 deg: the toe flat at t = 0) "
        "and gives the deep crouch a jump starts from",
    )


@dataclass(frozen=True)
class RavenParams:
    """All of RAVEN's parameters."""

    body: BodyParams = field(default_factory=BodyParams)
    leg: LegParams = field(default_factory=LegParams)
    actuator: ActuatorParams = field(default_factory=ActuatorParams)
    aero: AeroParams = field(default_factory=AeroParams)
    contact: ContactParams = field(default_factory=ContactParams)
    initial: InitialPose = field(default_factory=InitialPose)

    def __post_init__(self) -> None:
        check_parameters(self)

    @property
    def leg_mass(self) -> float:
        """Mass of one leg (kg)."""
        leg = self.leg
        return leg.upper_limb_mass + leg.lower_limb_mass + leg.palm_mass + leg.toe_mass

    @property
    def total_mass(self) -> float:
        """Body plus two legs (kg)."""
        return self.body.mass + 2.0 * self.leg_mass

    def replace(self, **groups: Any) -> RavenParams:
        """A copy with whole groups replaced: ``replace(contact=ContactParams(...))``."""
        return dataclasses.replace(self, **groups)

    def names(self) -> list[str]:
        """Every parameter's dotted name (``group.field``), e.g. ``actuator.gear_ratio``."""
        return [row.name for row in parameter_table(self)]

    def value(self, name: str) -> Any:
        """The value of ``group.field`` or of one element ``group.field[i]`` of a tuple.

        Raises:
            ConfigError: an unknown name (the message lists the valid ones) or index.
        """
        group, field_name, index = _split_name(name, self.names())
        value = getattr(getattr(self, group), field_name)
        if index is None:
            return value
        if not isinstance(value, tuple) or not 0 <= index < len(value):
            raise ConfigError(f"parameter {group}.{field_name} has no element [{index}]")
        return value[index]

    def with_values(self, values: Mapping[str, Any]) -> RavenParams:
        """A copy with parameters set by dotted name: ``{"body.mass": 0.6}``.

        A tuple's element is set with ``"body.com_from_hip[0]"``; the new values are checked
        like the defaults (:func:`check_parameters`).

        Raises:
            ConfigError: an unknown name (the message lists the valid ones), a value of the
                wrong type, or a value out of its physical range.
        """
        if not isinstance(values, Mapping):
            raise ConfigError(
                f"parameter values must map dotted names to values ({{'body.mass': 0.6}}), got "
                f"{type(values).__name__}"
            )
        groups: dict[str, dict[str, Any]] = {}
        for name, new in values.items():
            group, field_name, index = _split_name(str(name), self.names())
            current = groups.setdefault(group, {}).get(
                field_name, getattr(getattr(self, group), field_name)
            )
            if index is not None:
                if not isinstance(current, tuple) or not 0 <= index < len(current):
                    raise ConfigError(f"parameter {group}.{field_name} has no element [{index}]")
                new = (*current[:index], new, *current[index + 1 :])
            groups[group][field_name] = _coerce(f"{group}.{field_name}", current, new)
        changed = {
            group: dataclasses.replace(getattr(self, group), **fields)
            for group, fields in groups.items()
        }
        return dataclasses.replace(self, **changed)


_POSITIVE = (
    "mass",
    "length",
    "area",
    "density",
    "radius",
    "diameter",
    "ratio",
    "speed",
    "power",
    "voltage",
    "kv",
    "width",
    "height",
    "wingspan",
    "stall",
    "exponent",
)
_FRACTION = ("efficiency", "figure_of_merit", "oswald")
_NON_NEGATIVE = ("stiffness", "friction", "thrust", "drag_coefficient", "cd0", "normal_force")
_SEGMENTS = ("l1", "l2", "l3", "l4")
"""The legs' segment lengths (m): > 0 like every other length."""


def _split_name(name: str, valid: list[str]) -> tuple[str, str, int | None]:
    """(group, field, element index or None) of ``group.field`` or ``group.field[i]``."""
    base, index = name, None
    if name.endswith("]") and "[" in name:
        base, _, rest = name.partition("[")
        try:
            index = int(rest[:-1])
        except ValueError:
            raise ConfigError(f"parameter {name!r}: the element index must be an integer") from None
    if base not in valid:
        raise ConfigError(str(UnknownNameError("parameter", base, valid)))
    group, _, field_name = base.partition(".")
    return group, field_name, index


def _coerce(name: str, current: Any, new: Any) -> Any:
    """``new`` as the type of ``current`` (a number for a number, a tuple for a tuple)."""
    if isinstance(current, bool) or isinstance(current, str):
        if type(new) is not type(current):
            raise ConfigError(f"parameter {name} must be a {type(current).__name__}, got {new!r}")
        return new
    if isinstance(current, int | float):
        if isinstance(new, bool) or not isinstance(new, int | float):
            raise ConfigError(f"parameter {name} must be a number, got {new!r}")
        return float(new) if isinstance(current, float) else new
    if isinstance(current, tuple):
        items = list(new) if isinstance(new, list | tuple) else None
        if items is None or len(items) != len(current):
            raise ConfigError(f"parameter {name} must be {len(current)} values, got {new!r}")
        pairs = enumerate(zip(current, items, strict=True))
        return tuple(_coerce(f"{name}[{i}]", c, x) for i, (c, x) in pairs)
    return new


def check_parameters(params: RavenParams) -> None:
    """Every parameter finite, physical quantities in their range, limits ordered.

    Masses, lengths (the legs' l1-l4 too), areas, densities, speeds, powers, ratios, the
    stall angle and blend, the thrust exponent > 0; efficiencies in (0, 1]; stiffnesses,
    friction, thrust, drag coefficients and the least normal force >= 0; every ``*_limits``
    pair with lower < upper, and the toe's lower limit below its stop; the side toes' angle
    in (0, pi/2).

    Raises:
        ConfigError: naming the parameter (``group.name``), its value and the valid range.
    """
    for group in dataclasses.fields(params):
        values = getattr(params, group.name)
        for f in dataclasses.fields(values):
            name, value = f"{group.name}.{f.name}", getattr(values, f.name)
            items = value if isinstance(value, tuple) else (value,)
            if isinstance(value, str):  # a documentation field (e.g. a frame's description)
                continue
            if not all(
                isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
                for x in items
            ):
                raise ConfigError(f"parameter {name} must be finite numbers, got {value!r}")
            positive = f.name in _SEGMENTS or any(key in f.name for key in _POSITIVE)
            if positive and min(items) <= 0.0:
                raise ConfigError(f"parameter {name} must be > 0, got {value!r}")
            if any(key in f.name for key in _FRACTION) and not all(0.0 < x <= 1.0 for x in items):
                raise ConfigError(f"parameter {name} must be in (0, 1], got {value!r}")
            if any(key in f.name for key in _NON_NEGATIVE) and min(items) < 0.0:
                raise ConfigError(f"parameter {name} must be >= 0, got {value!r}")
            if f.name.endswith("_limits") and not items[0] < items[1]:
                raise ConfigError(
                    f"parameter {name} must be (lower, upper) with lower < upper, got {value!r}"
                )
    leg = params.leg
    if not leg.toe_lower_limit < leg.toe_stop:
        raise ConfigError(
            f"parameters leg.toe_lower_limit ({leg.toe_lower_limit!r} rad) and leg.toe_stop "
            f"({leg.toe_stop!r} rad) must be ordered: the toe's range is lower limit < stop"
        )
    side = leg.side_toe_angle
    if not 0.0 < side < math.pi / 2:
        raise ConfigError(
            f"parameter leg.side_toe_angle must be in (0, pi/2) rad (each side toe ahead of the "
            f"toe joint, on its own side of the middle toe), got {side!r}"
        )


class ParameterRow(NamedTuple):
    """One row of the parameter table."""

    name: str
    value: Any
    unit: str
    origin: str
    note: str


def parameter_table(params: RavenParams | None = None) -> list[ParameterRow]:
    """All parameters, each marked ``paper`` or ``assumption`` with its source or rationale."""
    params = params or RavenParams()
    rows: list[ParameterRow] = []
    for group in dataclasses.fields(params):
        obj = getattr(params, group.name)
        for f in dataclasses.fields(obj):
            rows.append(
                ParameterRow(
                    f"{group.name}.{f.name}",
                    getattr(obj, f.name),
                    f.metadata.get("unit", ""),
                    f.metadata.get("origin", "undeclared"),
                    f.metadata.get("note", ""),
                )
            )
    return rows
