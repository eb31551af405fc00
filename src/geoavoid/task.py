r"""The end-effector task: a constant twist in the base frame, with optional feedback.

The desired pose starts at the initial end-effector pose :math:`(p_0, R_0)` and
moves with the constant twist :math:`\dot x_d = [v; \omega]` [m/s, rad/s]:

.. math:: p_d(t) = p_0 + v t, \qquad R_d(t) = \exp(\hat\omega t) R_0

The commanded task velocity is :math:`\dot x = \dot x_d + K e` with the pose
error :math:`e = [p_d - p;\ \log(R_d R^T)]` [m, rad] and gain :math:`K` [1/s];
:math:`K = 0` is the paper's open loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .robot import KinematicState


@dataclass(frozen=True)
class EndEffectorVelocityTask:
    """Constant end-effector twist, linear part first.

    Attributes:
        velocity: :math:`[v; \\omega]` in the base frame, shape (6,) [m/s, rad/s].
        feedback_gain: :math:`K` [1/s], 0 for open loop.
    """

    velocity: np.ndarray
    feedback_gain: float = 0.0

    def desired_pose(
        self, t: float, p0: np.ndarray, R0: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Desired position [m] and rotation at time ``t`` [s]."""
        return p0 + self.velocity[:3] * t, pin.exp3(self.velocity[3:] * t) @ R0

    def error(
        self, t: float, kin: KinematicState, p0: np.ndarray, R0: np.ndarray
    ) -> np.ndarray:
        """Pose error :math:`e = [p_d - p; \\log(R_d R^T)]`, shape (6,) [m, rad]."""
        p_d, R_d = self.desired_pose(t, p0, R0)
        return np.concatenate([p_d - kin.ee_position, pin.log3(R_d @ kin.ee_rotation.T)])

    def command(self, error: np.ndarray) -> np.ndarray:
        """Commanded task velocity :math:`\\dot x_d + K e`, shape (6,)."""
        if self.feedback_gain == 0.0:
            return self.velocity
        return self.velocity + self.feedback_gain * error
