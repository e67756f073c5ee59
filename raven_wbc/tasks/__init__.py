"""Tasks shared by the null-space cascade and the hierarchical QP."""

from raven_wbc.tasks.base import MAX_GAINS, Task, TaskEquation, TaskReference, constant_reference
from raven_wbc.tasks.momentum import AngularMomentumTask
from raven_wbc.tasks.orientation import OrientationTask
from raven_wbc.tasks.pitch import PitchTask
from raven_wbc.tasks.position import ComTask, FramePositionTask
from raven_wbc.tasks.posture import PostureTask

__all__ = [
    "MAX_GAINS",
    "AngularMomentumTask",
    "ComTask",
    "FramePositionTask",
    "OrientationTask",
    "PitchTask",
    "PostureTask",
    "Task",
    "TaskEquation",
    "TaskReference",
    "constant_reference",
]
