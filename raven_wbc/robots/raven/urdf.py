"""Generate RAVEN's URDF from :mod:`raven_wbc.robots.raven.params`.

The committed file ``urdf/raven.urdf`` is the output of :func:`raven_urdf` with the default
parameters; ``python -m raven_wbc.robots.raven.urdf`` rewrites it and a test fails if the two
differ.

Kinematic tree (one leg shown, ``left_`` at y = +d, ``right_`` at y = -d)::

    base (body: fuselage, wings, V-tail, propeller)
     └─ left_hip (revolute, axis +y)        -> left_upper_limb   (l1)
         └─ left_ankle (revolute, axis +y)  -> left_lower_limb   (l2), palm fixed to it
             └─ left_toe (revolute, axis -y) -> left_toe          (l4)

Link frames have their x axis along the limb and every joint turns about -y, so a positive
joint angle turns +x toward +z (the package's sagittal sense). The joint angles accumulate
into the absolute limb angles of the paper's constraint equations (the cumulative reading
documented in :mod:`raven_wbc.robots.raven.params`):

    phi_upper = pitch + q_hip,
    phi_lower = phi_upper + q_ankle,
    phi_toe   = phi_lower + theta3 + q_toe,

so ``q_hip`` is the paper's hip angle, ``q_ankle`` its ankle angle (flexion, 0 = straight
leg) and ``q_toe`` the toe deflection from its spring's rest.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from raven_wbc.robots.raven.params import RavenParams

LEG_SIDES = {"left": 1.0, "right": -1.0}
"""Lateral sign of each leg (left is +y)."""


def _f(x: float) -> str:
    """Format a float compactly and deterministically."""
    text = repr(float(x))  # the shortest text that reads back as the same double
    if text.endswith(".0"):
        text = text[:-2]
    return "0" if text == "-0" else text


def _vec(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def _origin(xyz: tuple[float, float, float], rpy: tuple[float, float, float] = (0, 0, 0)) -> str:
    return f'<origin xyz="{_vec(*xyz)}" rpy="{_vec(*rpy)}"/>'


def _inertial(
    mass: float,
    xyz: tuple[float, float, float],
    ixx: float,
    iyy: float,
    izz: float,
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> str:
    return (
        f'    <inertial>\n      {_origin(xyz, rpy)}\n      <mass value="{_f(mass)}"/>\n'
        f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" '
        f'izz="{_f(izz)}"/>\n'
        "    </inertial>\n"
    )


def _visual(
    name: str,
    geometry: str,
    material: str,
    xyz: tuple[float, float, float],
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> str:
    return (
        f'    <visual name="{name}">\n      {_origin(xyz, rpy)}\n'
        f"      <geometry>{geometry}</geometry>\n"
        f'      <material name="{material}"/>\n    </visual>\n'
    )


def _box(x: float, y: float, z: float) -> str:
    return f'<box size="{_vec(x, y, z)}"/>'


def _cylinder(radius: float, length: float) -> str:
    return f'<cylinder radius="{_f(radius)}" length="{_f(length)}"/>'


def _rod_inertia(mass: float, length: float, radius: float) -> tuple[float, float, float]:
    """Inertia (kg m^2) of a solid rod along x about its centre: (Ixx, Iyy, Izz)."""
    axial = 0.5 * mass * radius**2
    transverse = mass * (3.0 * radius**2 + length**2) / 12.0
    return axial, transverse, transverse


def body_inertia(params: RavenParams) -> tuple[float, float, float]:
    """Principal inertia (kg m^2) of the body about its CoM.

    Assumption: the fuselage is a uniform box (body length x fuselage width x height) of
    mass ``m_body - m_wings`` and the wings a thin uniform plate of span ``b`` and chord
    ``S/b``, both centred on the body CoM.
    """
    b = params.body
    m_fus = b.mass - b.wing_mass
    chord = params.aero.wing_area / b.wingspan
    ixx = (
        m_fus * (b.fuselage_width**2 + b.fuselage_height**2) / 12 + b.wing_mass * b.wingspan**2 / 12
    )
    iyy = m_fus * (b.length**2 + b.fuselage_height**2) / 12 + b.wing_mass * chord**2 / 12
    izz = (
        m_fus * (b.length**2 + b.fuselage_width**2) / 12
        + b.wing_mass * (b.wingspan**2 + chord**2) / 12
    )
    return ixx, iyy, izz


def _fixed_frame(name: str, parent: str, xyz: tuple[float, float, float]) -> str:
    """A massless link on a fixed joint: Pinocchio keeps it as a frame."""
    return (
        f'  <link name="{name}"/>\n'
        f'  <joint name="{name}_fixed" type="fixed">\n    {_origin(xyz)}\n'
        f'    <parent link="{parent}"/>\n    <child link="{name}"/>\n  </joint>\n'
    )


def _body(params: RavenParams) -> str:
    b, a = params.body, params.aero
    ixx, iyy, izz = body_inertia(params)
    chord = a.wing_area / b.wingspan
    cz = b.com_from_hip[2]
    fus_len = b.length
    fus_x = b.nose_x - fus_len / 2
    wing_x, wing_z = a.wing_point
    tail_x, tail_z = a.tail_point
    tail_panel_span = a.tail_area / 2 / 0.18
    dihedral = math.radians(35.0)
    out = ['  <link name="base">\n', _inertial(b.mass, b.com_from_hip, ixx, iyy, izz)]
    out.append(
        _visual(
            "fuselage", _box(fus_len, b.fuselage_width, b.fuselage_height), "body", (fus_x, 0.0, cz)
        )
    )
    out.append(
        _visual(
            "wings",
            _box(chord, b.wingspan, 0.006),
            "wing",
            (wing_x, 0.0, wing_z),
            (0.0, -a.wing_angle_offset, 0.0),
        )
    )
    for side, sign in LEG_SIDES.items():
        out.append(
            _visual(
                f"tail_{side}",
                _box(0.18, tail_panel_span, 0.004),
                "wing",
                (
                    tail_x,
                    sign * 0.5 * tail_panel_span * math.cos(dihedral),
                    tail_z + 0.5 * tail_panel_span * math.sin(dihedral),
                ),
                (sign * dihedral, -a.tail_angle_offset, 0.0),
            )
        )
    tx, tz = a.thrust_point
    out.append(
        _visual(
            "propeller",
            _cylinder(a.propeller_diameter / 2, 0.004),
            "propeller",
            (tx + 0.01, 0.0, tz),
            (0.0, math.pi / 2 - a.thrust_angle_offset, 0.0),
        )
    )
    out.append(
        _visual(
            "motor", _cylinder(0.014, 0.03), "dark", (tx - 0.01, 0.0, tz), (0.0, math.pi / 2, 0.0)
        )
    )
    out.append("  </link>\n")
    out.append(_fixed_frame("body_com", "base", b.com_from_hip))
    out.append(_fixed_frame("wing_force_point", "base", (wing_x, 0.0, wing_z)))
    out.append(_fixed_frame("tail_force_point", "base", (tail_x, 0.0, tail_z)))
    out.append(_fixed_frame("thrust_point", "base", (tx, 0.0, tz)))
    # Body points that can touch the ground (the simulator's body contacts).
    out.append(_fixed_frame("tail_tip", "base", (b.tail_contact[0], 0.0, b.tail_contact[1])))
    out.append(_fixed_frame("nose", "base", (b.nose_contact[0], 0.0, b.nose_contact[1])))
    out.append(
        _fixed_frame("nose_top", "base", (b.nose_top_contact[0], 0.0, b.nose_top_contact[1]))
    )
    out.append(_fixed_frame("fin_tip", "base", (b.fin_contact[0], 0.0, b.fin_contact[1])))
    return "".join(out)


def _revolute(
    name: str,
    parent: str,
    child: str,
    xyz: tuple[float, float, float],
    rpy: tuple[float, float, float],
    axis_y: float,
    limits: tuple[float, float],
    effort: float,
    velocity: float,
) -> str:
    return (
        f'  <joint name="{name}" type="revolute">\n    {_origin(xyz, rpy)}\n'
        f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
        f'    <axis xyz="0 {_f(axis_y)} 0"/>\n'
        f'    <limit lower="{_f(limits[0])}" upper="{_f(limits[1])}" '
        f'effort="{_f(effort)}" velocity="{_f(velocity)}"/>\n'
        "  </joint>\n"
    )


def _leg(side: str, sign: float, params: RavenParams) -> str:
    leg, b = params.leg, params.body
    r = leg.limb_radius
    rod_rpy = (0.0, math.pi / 2, 0.0)
    out = []
    upper, lower, palm, toe = (
        f"{side}_{n}" for n in ("upper_limb", "lower_limb", "palm", "toe_segment")
    )
    hip_xyz = (0.0, sign * b.hip_lateral_offset, 0.0)
    out.append(_fixed_frame(f"{side}_hip_point", "base", hip_xyz))
    act = params.actuator
    motor = (act.joint_stall_torque, act.joint_speed_limit)
    out.append(
        _revolute(f"{side}_hip", "base", upper, hip_xyz, (0, 0, 0), -1.0, leg.hip_limits, *motor)
    )
    out.append(f'  <link name="{upper}">\n')
    out.append(
        _inertial(
            leg.upper_limb_mass, (leg.l1 / 2, 0, 0), *_rod_inertia(leg.upper_limb_mass, leg.l1, r)
        )
    )
    out.append(_visual(f"{upper}_rod", _cylinder(r, leg.l1), "limb", (leg.l1 / 2, 0, 0), rod_rpy))
    out.append("  </link>\n")
    out.append(
        _revolute(
            f"{side}_ankle",
            upper,
            lower,
            (leg.l1, 0, 0),
            (0, 0, 0),
            -1.0,
            leg.ankle_limits,
            *motor,
        )
    )
    out.append(f'  <link name="{lower}">\n')
    out.append(
        _inertial(
            leg.lower_limb_mass, (leg.l2 / 2, 0, 0), *_rod_inertia(leg.lower_limb_mass, leg.l2, r)
        )
    )
    out.append(_visual(f"{lower}_rod", _cylinder(r, leg.l2), "limb", (leg.l2 / 2, 0, 0), rod_rpy))
    out.append("  </link>\n")
    # Palm: rigidly fixed to the lower limb, from the limb end to the toe joint (l3, theta3).
    c3, s3 = math.cos(leg.theta3), math.sin(leg.theta3)
    toe_joint_xyz = (leg.l2 + leg.l3 * c3, 0.0, leg.l3 * s3)
    palm_mid = (leg.l2 + 0.5 * leg.l3 * c3, 0.0, 0.5 * leg.l3 * s3)
    palm_rpy = (0.0, -leg.theta3, 0.0)
    out.append(
        f'  <joint name="{side}_palm_fixed" type="fixed">\n    {_origin((0, 0, 0))}\n'
        f'    <parent link="{lower}"/>\n    <child link="{palm}"/>\n  </joint>\n'
    )
    out.append(f'  <link name="{palm}">\n')
    out.append(
        _inertial(
            leg.palm_mass, palm_mid, *_rod_inertia(leg.palm_mass, leg.l3, 2 * r), rpy=palm_rpy
        )
    )
    out.append(
        _visual(f"{palm}_plate", _box(leg.l3 + 2 * r, 0.03, 0.004), "foot", palm_mid, palm_rpy)
    )
    out.append("  </link>\n")
    ca, sa = math.cos(leg.claw_angle), math.sin(leg.claw_angle)
    out.append(
        _fixed_frame(
            f"{side}_back_claw", palm, (leg.l2 + leg.claw_length * ca, 0.0, leg.claw_length * sa)
        )
    )
    toe_rpy = (0.0, -leg.theta3, 0.0)  # deflection 0: the toe along the offset line
    # The toe is passive: no effort; its speed is not limited by a motor.
    out.append(
        _revolute(
            f"{side}_toe",
            palm,
            toe,
            toe_joint_xyz,
            toe_rpy,
            -1.0,
            (leg.toe_lower_limit, leg.toe_stop),
            0.0,
            1000.0,
        )
    )
    out.append(f'  <link name="{toe}">\n')
    out.append(_inertial(leg.toe_mass, (leg.l4 / 2, 0, 0), *_rod_inertia(leg.toe_mass, leg.l4, r)))
    out.append(_visual(f"{toe}_plate", _box(leg.l4, 0.03, 0.004), "foot", (leg.l4 / 2, 0, 0)))
    out.append("  </link>\n")
    out.append(_fixed_frame(f"{side}_toe_joint_point", toe, (0.0, 0.0, 0.0)))
    out.append(_fixed_frame(f"{side}_toe_tip", toe, (leg.l4, 0.0, 0.0)))
    # The side toes' tips (the footprint's lateral corners), inner (towards the body's
    # centre line) and outer; their contact is off unless the model asks for the footprint.
    cs, ss = math.cos(leg.side_toe_angle), math.sin(leg.side_toe_angle)
    for name, lateral in (("inner", -sign), ("outer", sign)):  # sign: +1 left (+y), -1 right
        out.append(
            _fixed_frame(f"{side}_{name}_toe_tip", toe, (leg.l4 * cs, lateral * leg.l4 * ss, 0.0))
        )
    return "".join(out)


MATERIALS = {
    "body": "0.25 0.25 0.28 1",
    "wing": "0.85 0.85 0.9 1",
    "propeller": "0.1 0.1 0.1 0.6",
    "dark": "0.1 0.1 0.1 1",
    "limb": "0.9 0.45 0.1 1",
    "foot": "0.2 0.5 0.8 1",
}


def raven_urdf(params: RavenParams | None = None) -> str:
    """Return RAVEN's URDF (both legs) as text, generated from ``params``."""
    params = params or RavenParams()
    parts = [
        '<?xml version="1.0"?>\n',
        "<!-- Generated by raven_wbc.robots.raven.urdf: do not edit by hand. -->\n",
        '<robot name="raven">\n',
    ]
    for name, rgba in MATERIALS.items():
        parts.append(f'  <material name="{name}"><color rgba="{rgba}"/></material>\n')
    parts.append(_body(params))
    for side, sign in LEG_SIDES.items():
        parts.append(_leg(side, sign, params))
    parts.append("</robot>\n")
    return "".join(parts)


def default_urdf_path() -> Path:
    """Path of the shipped URDF (repository ``urdf/`` or the installed package data)."""
    from raven_wbc.resources import shipped_file

    return shipped_file("urdf", "raven.urdf")


def main(argv: list[str] | None = None) -> int:
    """Write the URDF: ``python -m raven_wbc.robots.raven.urdf [PATH]`` (default: urdf/)."""
    argv = sys.argv[1:] if argv is None else argv
    path = Path(argv[0]) if argv else Path(__file__).resolve().parents[3] / "urdf" / "raven.urdf"
    from raven_wbc.io import write_text_atomic

    write_text_atomic(path, raven_urdf())
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
