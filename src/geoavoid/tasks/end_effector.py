r"""The end-effector task: a constant twist in the base frame, with optional feedback.

The desired pose starts at the initial end-effector pose :math:`(p_0, R_0)` and
moves with the twist :math:`[v; \omega]` [m/s, rad/s], plus an optional
oscillation of the position with amplitude :math:`a` [m] and frequency
:math:`f` [Hz] (a moving target):

.. math::

    p_d(t) = p_0 + v t + a \sin(2\pi f t), \qquad R_d(t) = \exp(\hat\omega t) R_0

    \dot x_d(t) = [v + 2\pi f a \cos(2\pi f t);\ \omega]

The commanded task velocity is :math:`\dot x = \dot x_d + K e` with the pose
error :math:`e = [p_d - p;\ \log(R_d R^T)]` [m, rad] and gain :math:`K` [1/s];
:math:`K = 0` is the paper's open loop.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..model import KinematicState
from .compiled import end_effector_desired_pose, end_effector_pose_error


@dataclass(frozen=True)
class EndEffectorVelocityTask:
    """Constant end-effector twist, linear part first.

    Attributes:
        velocity: :math:`[v; \\omega]` in the base frame, shape (6,) [m/s, rad/s].
        feedback_gain: :math:`K` [1/s], 0 for open loop.
    """

    velocity: np.ndarray
    feedback_gain: float = 0.0
    amplitude: np.ndarray | None = None
    frequency: float = 0.0

    def desired_pose(self, t: float, p0: np.ndarray, R0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Desired position [m] and rotation at time ``t`` [s] (``tasks.compiled.end_effector_desired_pose``)."""
        return end_effector_desired_pose(float(t), np.asarray(p0, dtype=float), np.asarray(R0, dtype=float),
                                         self.velocity, self._amplitude, float(self.frequency))  # fmt: skip

    def desired_twist(self, t: float) -> np.ndarray:
        """Feed-forward twist :math:`\\dot x_d(t)`, shape (6,) [m/s, rad/s]."""
        if self.amplitude is None:
            return self.velocity
        omega = 2.0 * np.pi * self.frequency
        twist = self.velocity.copy()
        twist[:3] += self.amplitude * omega * np.cos(omega * t)
        return twist

    def error(self, t: float, kin: KinematicState, p0: np.ndarray, R0: np.ndarray) -> np.ndarray:
        """Pose error :math:`e = [p_d - p; \\log(R_d R^T)]`, shape (6,) [m, rad]."""
        return self.pose_error(t, kin.ee_position, kin.ee_rotation, p0, R0)

    def pose_error(self, t: float, p: np.ndarray, R: np.ndarray, p0: np.ndarray, R0: np.ndarray) -> np.ndarray:
        """Pose error of the end-effector pose (p [m], R) at time ``t`` [s], shape (6,) [m, rad].

        One compiled call (:func:`~geoavoid.tasks.compiled.end_effector_pose_error`, on the pose of
        :meth:`desired_pose`), the one every step path and the run's deferred errors take.
        """
        return end_effector_pose_error(float(t), p, R, p0, R0, self.velocity, self._amplitude, float(self.frequency))

    @functools.cached_property
    def _amplitude(self) -> np.ndarray:
        """The oscillation's amplitude (3,) [m], zeros without one (what the compiled error reads)."""
        return np.zeros(3) if self.amplitude is None else np.asarray(self.amplitude, dtype=float)

    def command(self, t: float, error: np.ndarray) -> np.ndarray:
        """Commanded task velocity :math:`\\dot x_d(t) + K e`, shape (6,)."""
        twist = self.desired_twist(t)
        if self.feedback_gain == 0.0:
            return twist
        return twist + self.feedback_gain * error
