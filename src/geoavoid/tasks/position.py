r"""Position task: the origin of a frame only (the frame task's linear rows).

.. math:: e = p_d - p, \qquad J = {}^{0}J_{frame}[0:3]
"""

from __future__ import annotations

from .frame import FrameTask


class PositionTask(FrameTask):
    """The 3-D position of ``frame``'s origin [m]; rows ``x, y, z``."""

    kind = "position"
    rows = ("x", "y", "z")

    def full_value(self, robot, q, t):  # noqa: ANN001, ANN201 - see FrameTask
        """The linear rows of :meth:`FrameTask.full_value`."""
        error = self.trajectory.position(t, self._p0) - self._placement(robot).translation
        return error, self._jacobian(robot)[:3], self.trajectory.linear_velocity(t)
