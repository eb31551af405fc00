r"""Position task: the origin of a frame only (the frame task's linear rows).

.. math:: e = p_d - p, \qquad J = {}^{0}J_{frame}[0:3]
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from ..schema import Name, Vec3
from .frame import FrameTask
from .schema import Linear, OscillationConfig, TargetConfig, TaskConfigBase, frame_of, trajectory


class PositionTask(FrameTask):
    """The 3-D position of ``frame``'s origin [m]; rows ``x, y, z``."""

    kind = "position"
    rows = ("x", "y", "z")

    def full_value(self, robot, q, t):  # noqa: ANN001, ANN201 - see FrameTask
        """The linear rows of :meth:`FrameTask.full_value`."""
        error = self.trajectory.position(t, self._p0) - self._placement(robot).translation
        return error, self._jacobian(robot)[:3], self.trajectory.linear_velocity(t)


class PositionTaskConfig(TaskConfigBase):
    """Position of ``frame``'s origin: ``velocity`` [length/s] or ``target.position``."""

    kind: Literal["position"]
    frame: Name | None = None
    velocity: Vec3 = [0.0] * 3
    oscillation: OscillationConfig | None = None
    target: TargetConfig | None = None
    components: Annotated[list[Linear], Field(min_length=1)] | None = None

    def build(self, scale: float, default_frame: str | None) -> PositionTask:
        """The SI position task."""
        return PositionTask(self.name, frame_of(self, default_frame), trajectory(self, scale), **self.options())


CONFIG = PositionTaskConfig
