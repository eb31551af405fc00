r"""The QP's joint box [rad/s]: position, speed and acceleration limits as bounds on the joint velocity.

.. math:: \mathrm{clip}\Big(\frac{q_{min} - q}{\Delta t}, \pm\dot q_{max}\Big) \le \dot q
          \le \mathrm{clip}\Big(\frac{q_{max} - q}{\Delta t}, \pm\dot q_{max}\Big)

The position bounds are clamped into the speed limits, so that outside the
position limits a joint heads back at (at most) its top speed; lb <= ub. With
acceleration limits the box is intersected with
:math:`|\dot q - \dot q_{prev}| \le \ddot q_{max} \Delta t`. One compiled
implementation (:func:`joint_box`), which the Python path calls too.
"""

from __future__ import annotations

import numpy as np

from .._compiled import njit, njit_inline
from ..solvers.layout import UNBOUNDED


@njit
def velocity_box(q, limits, dt, lb, ub):  # noqa: ANN001, ANN201 - compiled
    """Write the joint box into ``lb``, ``ub`` (nv,) [rad/s]; ``limits`` is (q_min, q_max, qdot_max) (3, nv)."""
    for i in range(limits.shape[1]):
        v = min(limits[2, i], UNBOUNDED)
        lower = min(max((limits[0, i] - q[i]) / dt, -v), v)
        upper = min(max((limits[1, i] - q[i]) / dt, -v), v)
        lb[i] = min(lower, upper)
        ub[i] = upper


@njit
def acceleration_box(qdot_previous, qddot_max, dt, lb, ub):  # noqa: ANN001, ANN201 - compiled
    r"""Intersect ``[lb, ub]`` (nv,) [rad/s] in place with :math:`|\dot q - \dot q_{prev}| \le \ddot q_{max} \Delta t`.

    Where the two intervals do not meet (a joint outside its position limits
    that must turn faster than it can accelerate), the joint gets the end of
    its acceleration interval nearest the box: the acceleration limit is the
    robot's, the box's position part can only be approached.
    """
    for i in range(lb.shape[0]):
        step = min(qddot_max[i], UNBOUNDED) * dt
        lo_a, hi_a = qdot_previous[i] - step, qdot_previous[i] + step
        lo, hi = max(lb[i], lo_a), min(ub[i], hi_a)
        if lo > hi:
            lo = hi = hi_a if hi_a < lb[i] else lo_a
        lb[i], ub[i] = lo, hi


@njit_inline
def joint_box(q, limits, dt, lb, ub):  # noqa: ANN001, ANN201 - compiled
    """The QP's box in ``lb``, ``ub`` (nv,) [rad/s]: :func:`velocity_box`, then :func:`acceleration_box`.

    ``limits`` is (q_min, q_max, qdot_max) (3, nv), or with acceleration
    limits (q_min, q_max, qdot_max, qddot_max, previous command) (5, nv).
    """
    velocity_box(q, limits, dt, lb, ub)
    if limits.shape[0] == 5:
        acceleration_box(limits[4], limits[3], dt, lb, ub)


def has_acceleration_limits(qddot_max: np.ndarray | None) -> bool:
    """Whether any joint has an acceleration limit (below ``UNBOUNDED``)."""
    return qddot_max is not None and bool(np.any(qddot_max < UNBOUNDED))


def acceleration_bounds(
    lb: np.ndarray, ub: np.ndarray, qdot_previous: np.ndarray | None, qddot_max: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    r"""The box ``[lb, ub]`` [rad/s] intersected with :math:`|\dot q - \dot q_{prev}| \le \ddot q_{max} \Delta t`.

    ``qdot_previous`` None: the robot is at rest (zeros). Where the two
    intervals do not meet (a joint outside its position limits that must turn
    faster than it can accelerate), the joint gets the end of its acceleration
    interval nearest the box: the acceleration limit is the robot's, the box's
    position part can only be approached.
    """
    prev = np.zeros_like(lb) if qdot_previous is None else np.asarray(qdot_previous, dtype=float)
    lo, hi = np.array(lb, dtype=float), np.array(ub, dtype=float)
    acceleration_box(prev, np.asarray(qddot_max, dtype=float), dt, lo, hi)
    return lo, hi


def velocity_bounds(
    q: np.ndarray, q_min: np.ndarray, q_max: np.ndarray, qdot_max: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    r"""Box bounds on :math:`\dot q` [rad/s] from the speed and position limits (the module docstring's formula).

    The position bounds are clamped into the speed limits, so that outside the
    position limits the joint heads back at (at most) its top speed;
    ``lb <= ub`` always holds. Unlimited entries become ``UNBOUNDED``.
    """
    limits = np.vstack([q_min, q_max, qdot_max]).astype(float)
    lb, ub = np.empty(limits.shape[1]), np.empty(limits.shape[1])
    velocity_box(np.ascontiguousarray(q, dtype=float), limits, dt, lb, ub)
    return lb, ub


def unlimited(q_min: np.ndarray, q_max: np.ndarray, qdot_max: np.ndarray) -> bool:
    """Whether no joint has a position or speed limit (then the QP has no box at all)."""
    return bool(qdot_max.min() >= UNBOUNDED and q_max.min() >= UNBOUNDED and q_min.max() <= -UNBOUNDED)


def set_previous_command(limits: np.ndarray, qdot_previous: np.ndarray | None) -> None:
    """Write the previous command [rad/s] (None: at rest) into the limits of :func:`compiled_box_and_weights`."""
    if limits.shape[0] == 5:
        limits[4] = 0.0 if qdot_previous is None else qdot_previous
