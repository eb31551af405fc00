r"""Orientation task: the rotation of a frame only (the frame task's angular rows).

.. math:: e = \log(R_d R^T), \qquad J = {}^{0}J_{frame}[3:6]
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .frame import FrameTask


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
