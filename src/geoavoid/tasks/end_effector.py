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
import pinocchio as pin

from ..model import KinematicState
from .compiled import end_effector_pose_error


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
        """Desired position [m] and rotation at time ``t`` [s]: :meth:`desired_poses` at one time.

        The steps' compiled error reads the same pose from
        :func:`~geoavoid.tasks.compiled.end_effector_desired_pose` (a test holds the two equal); this one
        is for the calls outside a step (the scene page, :func:`~geoavoid.engine.simulation.evaluate`'s start),
        which then compile nothing.
        """
        pd, Rd = self.desired_poses(np.array([float(t)]), p0, R0)
        return pd[0], Rd[0].copy()

    def desired_poses(self, t: np.ndarray, p0: np.ndarray, R0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Desired positions (N, 3) [m] and rotations (N, 3, 3) at times ``t`` (N,) [s] (:func:`rotations`)."""
        t = np.asarray(t, dtype=float)
        s = np.sin(2.0 * np.pi * self.frequency * t)
        pd = np.asarray(p0, dtype=float) + np.outer(t, self.velocity[:3]) + np.outer(s, self._amplitude)
        w = self.velocity[3:]
        Rd = rotations(np.outer(t, w)) @ R0 if w.any() else np.broadcast_to(R0, (len(t), 3, 3))
        return pd, Rd

    def pose_errors(self, t: np.ndarray, p: np.ndarray, R: np.ndarray, p0: np.ndarray, R0: np.ndarray) -> np.ndarray:
        """The pose errors (N, 6) [m, rad] of N poses (p (N, 3) [m], R (N, 3, 3)) at times ``t`` (N,) [s].

        A run's deferred errors (open loop: no step needs its error), in one batch of numpy
        (:meth:`desired_poses`, :func:`rotation_vectors`): nothing to compile, where the compiled error took about
        a second to compile on a cold cache, and 0.5 against 1.0 ms for 401 samples.
        """
        pd, Rd = self.desired_poses(t, p0, R0)
        e = np.empty((len(pd), 6))
        e[:, :3] = pd - p
        e[:, 3:] = rotation_vectors(Rd @ np.swapaxes(R, 1, 2))
        return e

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


def rotations(w: np.ndarray) -> np.ndarray:
    r"""Rodrigues' formula on N rotation vectors (N, 3) [rad]: :math:`\exp([w]_\times)` (N, 3, 3), batched."""
    theta = np.linalg.norm(w, axis=1)
    small = theta < 1e-12
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0, np.sin(theta) / safe)[:, None, None]
    b = np.where(small, 0.5, (1.0 - np.cos(theta)) / safe**2)[:, None, None]
    K = np.zeros((len(w), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    return np.eye(3) + a * K + b * (K @ K)


def rotation_vectors(M: np.ndarray) -> np.ndarray:
    r"""The rotation vectors (N, 3) [rad] of N rotations (N, 3, 3): the compiled ``log3``'s formula, batched.

    :math:`\theta = \mathrm{atan2}(|v|/2, (\mathrm{tr} M - 1)/2)` and :math:`\theta v / (2 \sin\theta)`, with v the
    skew part (:math:`1/2 + \theta^2/12` below 1e-5 rad); within 1e-4 rad of pi, where v loses the axis,
    Pinocchio's ``log3`` one rotation at a time.
    """
    v = np.stack([M[:, 2, 1] - M[:, 1, 2], M[:, 0, 2] - M[:, 2, 0], M[:, 1, 0] - M[:, 0, 1]], axis=1)
    s = 0.5 * np.linalg.norm(v, axis=1)
    theta = np.arctan2(s, 0.5 * (np.trace(M, axis1=1, axis2=2) - 1.0))
    k = np.where(theta < 1e-5, 0.5 + theta * theta / 12.0, theta / (2.0 * np.where(s > 0.0, s, 1.0)))
    out = k[:, None] * v
    for i in np.flatnonzero(np.pi - theta <= 1e-4):
        out[i] = pin.log3(M[i])
    return out
