"""Tasks of the whole-body controller, one kind per module, and the priority stack.

Kinds: :class:`FrameTask` (6-D pose), :class:`PositionTask`,
:class:`OrientationTask`, :class:`PostureTask` and :class:`CentreOfMassTask`.
"""

from .base import SPATIAL, Task, TaskValue, Trajectory
from .centre_of_mass import CentreOfMassTask
from .frame import FrameTask
from .orientation import OrientationTask
from .position import PositionTask
from .posture import PostureTask
from .stack import Level, StackValue, TaskStack

#: Task classes by their config ``kind``.
KINDS = {cls.kind: cls for cls in (FrameTask, PositionTask, OrientationTask, PostureTask, CentreOfMassTask)}

__all__ = [
    "KINDS",
    "SPATIAL",
    "CentreOfMassTask",
    "FrameTask",
    "Level",
    "OrientationTask",
    "PositionTask",
    "PostureTask",
    "StackValue",
    "Task",
    "TaskStack",
    "TaskValue",
    "Trajectory",
]
