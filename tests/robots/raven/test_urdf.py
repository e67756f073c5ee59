"""The generated URDF: committed file up to date, loads, carries RAVEN's frames and numbers."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from raven_wbc.robots.raven.model import BODY_FRAMES, LEG_FRAMES, LEG_JOINTS
from raven_wbc.robots.raven.params import LegParams, RavenParams
from raven_wbc.robots.raven.urdf import body_inertia, default_urdf_path, main, raven_urdf

COMMITTED = Path(__file__).resolve().parents[3] / "urdf" / "raven.urdf"
SIDES = ("left", "right")


@pytest.fixture(scope="module")
def tree() -> ET.Element:
    return ET.fromstring(raven_urdf())


def test_committed_urdf_is_up_to_date():
    """Regenerate with ``python -m raven_wbc.robots.raven.urdf`` when this fails."""
    assert COMMITTED.read_bytes() == raven_urdf().encode()


def test_default_urdf_path_is_the_committed_file():
    assert default_urdf_path().read_bytes() == COMMITTED.read_bytes()


def test_generation_is_deterministic_and_main_writes_it(tmp_path, capsys):
    assert raven_urdf() == raven_urdf(RavenParams())
    out = tmp_path / "raven.urdf"
    assert main([str(out)]) == 0
    assert out.read_text() == raven_urdf()
    assert str(out) in capsys.readouterr().out


def test_loads_in_pinocchio():
    model = pin.buildModelFromUrdf(str(COMMITTED), pin.JointModelFreeFlyer())
    assert (model.nq, model.nv) == (13, 12)
    fixed = pin.buildModelFromUrdf(str(COMMITTED))
    assert (fixed.nq, fixed.nv) == (6, 6)
    assert sum(i.mass for i in model.inertias) == pytest.approx(0.6, rel=1e-12)
    assert [model.names[j] for j in range(2, model.njoints)] == [
        f"{s}_{j}" for s in SIDES for j in LEG_JOINTS
    ]


def test_every_listed_frame_exists():
    model = pin.buildModelFromUrdf(str(COMMITTED), pin.JointModelFreeFlyer())
    for name in BODY_FRAMES:
        assert model.existFrame(name), name
    for side in SIDES:
        for name in LEG_FRAMES:
            assert model.existFrame(f"{side}_{name}"), f"{side}_{name}"


def test_link_masses_are_the_papers(tree):
    masses = {
        link.get("name"): float(link.find("inertial/mass").get("value"))
        for link in tree.iter("link")
        if link.find("inertial") is not None
    }
    assert masses.pop("base") == 0.5
    for side in SIDES:
        assert masses.pop(f"{side}_upper_limb") == 0.015
        assert masses.pop(f"{side}_lower_limb") == 0.015
        assert masses.pop(f"{side}_palm") == 0.015
        assert masses.pop(f"{side}_toe_segment") == 0.005
    assert masses == {}


def test_inertias_are_positive_and_physical(tree):
    for link in tree.iter("link"):
        inertia = link.find("inertial/inertia")
        if inertia is None:
            continue
        ixx, iyy, izz = (float(inertia.get(k)) for k in ("ixx", "iyy", "izz"))
        assert min(ixx, iyy, izz) > 0
        assert ixx + iyy >= izz and iyy + izz >= ixx and ixx + izz >= iyy  # triangle inequality
    b = RavenParams().body
    ixx, iyy, izz = body_inertia(RavenParams())
    # a uniform box of the fuselage's size, plus the wing plate: bounds by hand
    assert iyy > (b.mass - b.wing_mass) * b.length**2 / 12
    assert ixx > b.wing_mass * b.wingspan**2 / 12


def test_leg_geometry_in_the_urdf(tree):
    leg = LegParams()
    joints = {j.get("name"): j for j in tree.iter("joint")}
    for side, sign in (("left", 1.0), ("right", -1.0)):
        hip = joints[f"{side}_hip"]
        assert [float(x) for x in hip.find("origin").get("xyz").split()] == pytest.approx(
            [0.0, sign * RavenParams().body.hip_lateral_offset, 0.0]
        )
        ankle = joints[f"{side}_ankle"]
        assert [float(x) for x in ankle.find("origin").get("xyz").split()] == pytest.approx(
            [0.12, 0.0, 0.0]
        )
        toe = joints[f"{side}_toe"]
        xyz = [float(x) for x in toe.find("origin").get("xyz").split()]
        # toe joint: l2 along the lower limb, then l3 at theta3 = 45 deg
        assert xyz == pytest.approx(
            [0.12 + 0.023 * math.cos(math.pi / 4), 0.0, 0.023 * math.sin(math.pi / 4)], abs=1e-9
        )
        tip = joints[f"{side}_toe_tip_fixed"]
        assert [float(x) for x in tip.find("origin").get("xyz").split()] == pytest.approx(
            [0.06, 0.0, 0.0]
        )
        for name, limits in (
            (f"{side}_hip", leg.hip_limits),
            (f"{side}_ankle", leg.ankle_limits),
            (f"{side}_toe", (leg.toe_lower_limit, leg.toe_stop)),
        ):
            lim = joints[name].find("limit")
            assert float(lim.get("lower")) == pytest.approx(limits[0], abs=1e-9)
            assert float(lim.get("upper")) == pytest.approx(limits[1], abs=1e-9)
        assert float(joints[f"{side}_toe"].find("limit").get("effort")) == 0.0  # passive toe


def test_params_change_the_urdf():
    params = RavenParams()
    longer = params.replace(leg=LegParams(l1=0.15))
    text = raven_urdf(longer)
    assert text != raven_urdf(params)
    model = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
    ankle = model.getJointId("left_ankle")
    np.testing.assert_allclose(model.jointPlacements[ankle].translation, [0.15, 0.0, 0.0])


def test_force_point_frames_are_the_papers():
    model = pin.buildModelFromUrdf(str(COMMITTED), pin.JointModelFreeFlyer())
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    np.testing.assert_allclose(
        data.oMf[model.getFrameId("wing_force_point")].translation, [-0.02, 0.0, 0.042], atol=1e-12
    )
    np.testing.assert_allclose(
        data.oMf[model.getFrameId("tail_force_point")].translation, [-0.28, 0.0, 0.074], atol=1e-12
    )
