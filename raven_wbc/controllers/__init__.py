"""Controllers: the paper's null-space cascade, the hierarchical QP, and passive holds."""

from raven_wbc.controllers.base import ControlCommand, Controller, RobotState
from raven_wbc.controllers.diagnostics import StepDiagnostics
from raven_wbc.controllers.hold import JointHold, ZeroTorque

__all__ = [
    "ControlCommand",
    "Controller",
    "JointHold",
    "RobotState",
    "StepDiagnostics",
    "ZeroTorque",
]
