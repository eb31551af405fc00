r"""Orientation task: the rotation of a frame only (the frame task's angular rows).

.. math:: e = \log(R_d R^T), \qquad J = {}^{0}J_{frame}[3:6]
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
import pinocchio as pin
from pydantic import Field

from ..schema import Name, Vec3
from .frame import FrameTask
from .schema import Angular, TargetConfig, TaskConfigBase, frame_of


class OrientationTask(FrameTask):
    """The 3-D orientation of ``frame`` [rad]; rows ``rx, ry, rz``."""

    kind = "orientation"
    rows = ("rx", "ry", "rz")
    linear_rows = ()

    def full_value(self, robot, q, t):  # noqa: ANN001, ANN201 - see FrameTask
        """The angular rows of :meth:`FrameTask.full_value`."""
        error = pin.log3(self._desired_rotation(t) @ self._placement(robot).rotation.T)
        feedforward = np.zeros(3) if self.target_rotation is not None else self.angular_velocity
        return error, self._jacobian(robot)[3:], feedforward


class OrientationTaskConfig(TaskConfigBase):
    """Orientation of ``frame``: ``angular_velocity`` [rad/s] or ``target.rpy``."""

    kind: Literal["orientation"]
    frame: Name | None = None
    angular_velocity: Vec3 = [0.0] * 3
    target: TargetConfig | None = None
    components: Annotated[list[Angular], Field(min_length=1)] | None = None

    def build(self, scale: float, default_frame: str | None) -> OrientationTask:
        """The SI orientation task (angles need no scale)."""
        rotation = None if self.target is None else self.target.rotation()
        frame = frame_of(self, default_frame)
        return OrientationTask(self.name, frame, None, self.angular_velocity, rotation, **self.options())


CONFIG = OrientationTaskConfig
