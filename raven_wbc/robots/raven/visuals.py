"""RAVEN's visual geometry for meshcat: the URDF's shapes on the 3D model."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pinocchio as pin

from raven_wbc.exceptions import ModelError

if TYPE_CHECKING:
    from raven_wbc.robots.raven.model import RavenModel


def raven_visual_model(robot: RavenModel) -> tuple[pin.Model, pin.GeometryModel]:
    """Build the 3D model of RAVEN and its visual geometry, used to draw either kind of robot.

    Args:
        robot: a RAVEN model from :func:`raven_wbc.load_raven` (``planar`` or ``3d``).

    Returns:
        ``(model3d, visual_model)``: the free-flyer model built from ``robot.urdf_text`` and
        the URDF's visual geometry attached to it.

    Raises:
        ModelError: the URDF cannot be parsed into a model or its visual geometry.

    """
    if robot.kind == "3d":
        model3d = robot.model
    else:
        try:
            model3d = pin.buildModelFromXML(robot.urdf_text, pin.JointModelFreeFlyer())
        except Exception as exc:  # Pinocchio raises plain RuntimeError / ValueError
            raise ModelError(f"cannot build the 3D model from the URDF: {exc}") from exc
    try:
        visual = pin.buildGeomFromUrdfString(model3d, robot.urdf_text, pin.GeometryType.VISUAL)
    except Exception as exc:
        raise ModelError(f"cannot read the URDF's visual geometry: {exc}") from exc
    return model3d, visual
