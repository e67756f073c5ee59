"""Parameters: the paper's values (Extended Data Table 2) and their bookkeeping."""

from __future__ import annotations

import dataclasses
import math

import pytest

from raven_wbc.robots.raven.assumptions import assumptions_markdown
from raven_wbc.robots.raven.params import (
    ContactParams,
    LegParams,
    RavenParams,
    deg,
    parameter_table,
)

P = RavenParams()

# name -> value in the paper's units, converted to SI here (independent of params.py)
PAPER_VALUES = {
    "initial.pitch": math.radians(10),
    "initial.hip": math.radians(135),
    "initial.ankle": math.radians(145),
    "initial.toe_deflection": math.radians(25),
    "body.mass": 0.5,
    "leg.upper_limb_mass": 0.015,
    "leg.lower_limb_mass": 0.015,
    "leg.palm_mass": 0.015,
    "leg.toe_mass": 0.005,
    "body.length": 0.5,
    "leg.l1": 0.12,
    "leg.l2": 0.12,
    "leg.l3": 0.023,
    "leg.l4": 0.06,
    "leg.theta3": math.radians(45),
    "aero.air_density": 1.225,
    "aero.wing_area": 0.18,
    "aero.tail_area": 0.0864,
    "aero.wing_angle_offset": math.radians(7),
    "aero.tail_angle_offset": math.radians(1),
    "aero.thrust_angle_offset": math.radians(7),
    "aero.max_thrust": 0.63 * 9.81,
    "leg.ankle_spring_stiffness": 3.207e-3 * 180 / math.pi,
    "leg.toe_spring_stiffness": 6.249e-3 * 180 / math.pi,
    "aero.wing_point": (-0.02, 0.042),
    "aero.tail_point": (-0.28, 0.074),
    "actuator.gear_ratio": 19.13,
    "actuator.motor_no_load_speed": math.radians(99_900),
    "actuator.motor_rated_power": 100.0,
    "actuator.motor_kv": 1500.0,
    "body.wingspan": 1.0,
}


def table() -> dict:
    return {row.name: row for row in parameter_table()}


@pytest.mark.parametrize("name", sorted(PAPER_VALUES))
def test_paper_values(name):
    row = table()[name]
    assert row.origin == "paper", f"{name} should cite the paper"
    expected = PAPER_VALUES[name]
    if isinstance(expected, tuple):
        assert row.value == pytest.approx(expected, rel=1e-12)
    else:
        assert row.value == pytest.approx(expected, rel=1e-12)


def test_design_mass_is_0_6_kg():
    assert P.leg_mass == pytest.approx(0.05, rel=1e-12)
    assert P.total_mass == pytest.approx(0.6, rel=1e-12)


def test_unknowns_are_assumptions():
    """What the paper does not give must be marked as an assumption."""
    rows = table()
    for name in (
        "body.com_from_hip",
        "leg.ankle_spring_rest",
        "leg.toe_stop",
        "leg.hip_limits",
        "leg.ankle_limits",
        "contact.friction_coefficient",
        "actuator.gearbox_efficiency",
        "aero.wing_cd0",
        "aero.stall_angle",
        "aero.force_point_frame",
    ):
        assert rows[name].origin == "assumption", name
        assert rows[name].note.strip(), name
    # The cumulative reading puts the toe flat with no invented rest offset.
    assert "leg.toe_rest_offset" not in rows


def test_table_rows_cover_every_field():
    names = [row.name for row in parameter_table()]
    expected = [
        f"{g.name}.{f.name}"
        for g in dataclasses.fields(P)
        for f in dataclasses.fields(getattr(P, g.name))
    ]
    assert names == expected
    assert len(set(names)) == len(names)


def test_units_are_si_radians():
    rows = table()
    assert rows["leg.theta3"].unit == "rad"
    assert rows["initial.pitch"].unit == "rad"
    assert rows["leg.ankle_spring_stiffness"].unit == "N m/rad"
    assert deg(180.0) == pytest.approx(math.pi)


def test_joint_ranges_contain_the_initial_pose_and_toe_stop():
    leg, ini = P.leg, P.initial
    assert leg.hip_limits[0] < ini.hip < leg.hip_limits[1]
    assert leg.ankle_limits[0] < ini.ankle <= leg.ankle_limits[1]
    assert leg.toe_lower_limit < ini.toe_deflection < leg.toe_stop


def test_params_are_frozen_and_replace_works():
    with pytest.raises(dataclasses.FrozenInstanceError):
        P.leg.l1 = 0.2  # type: ignore[misc]
    other = P.replace(contact=ContactParams(friction_coefficient=0.3))
    assert other.contact.friction_coefficient == 0.3
    assert P.contact.friction_coefficient != 0.3
    assert other.leg is P.leg
    longer = P.replace(leg=dataclasses.replace(LegParams(), l1=0.15))
    assert longer.leg.l1 == 0.15 and longer.leg_mass == P.leg_mass
    assert parameter_table(longer)[0].name == parameter_table()[0].name


def test_assumptions_markdown_lists_exactly_the_assumptions():
    text = assumptions_markdown()
    lines = text.strip().splitlines()
    assert lines[0].startswith("| parameter |")
    assumptions = [r for r in parameter_table() if r.origin == "assumption"]
    assert len(lines) == 2 + len(assumptions)
    for row in parameter_table():
        assert (f"`{row.name}`" in text) == (row.origin == "assumption"), row.name
    assert "(50 deg)" in text  # the toe stop, shown in degrees


@pytest.mark.parametrize(
    "name, value, word",
    [
        ("aero.stall_blend", 0.0, "must be > 0"),  # the stall blend divides by it
        ("aero.stall_angle", -0.2, "must be > 0"),
        ("aero.thrust_exponent", 0.0, "must be > 0"),
        ("aero.wing_cd0", -1.0, "must be >= 0"),  # a drag that pushes
        ("aero.leg_drag_coefficient", -100.0, "must be >= 0"),
        ("contact.min_normal_force", -1.0, "must be >= 0"),  # a ground that pulls
        ("leg.l1", -0.12, "must be > 0"),
        ("leg.l4", 0.0, "must be > 0"),
        ("leg.toe_stop", -1.0, "toe's range is lower limit < stop"),
    ],
)
def test_unphysical_parameters_are_refused_by_name(name, value, word):
    from raven_wbc.exceptions import ConfigError
    from raven_wbc.robots.raven.params import RavenParams

    with pytest.raises(ConfigError, match=word) as info:
        RavenParams().with_values({name: value})
    assert name.split(".")[1] in str(info.value)
