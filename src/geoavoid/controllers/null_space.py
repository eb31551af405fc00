r"""The recursive null-space scheme of a task stack (Siciliano and Slotine 1991).

With levels :math:`(J_i, \dot x_i)`, :math:`i = 1..p`, and :math:`N_0 = I`:

.. math::

    \dot q_i = \dot q_{i-1} + (J_i N_{i-1})^\# (\dot x_i - J_i \dot q_{i-1}), \qquad
    N_i = N_{i-1} - (J_i N_{i-1})^\# J_i N_{i-1}

    \dot q = \dot q_p - k N_p \nabla_q H

Level 1 is met in the least-squares sense, each lower level as well as it can
be in the null space of the levels above, and the potential's gradient acts in
the null space of them all. :math:`^\#` is the damped pseudo-inverse of
:mod:`.linalg`. With one level this is eq. 17,
:math:`J^\# \dot x - k (I - J^\# J) \nabla H`, exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from ..tasks import Level
from .linalg import Damping, damped_pseudoinverse


class StackedSolve(NamedTuple):
    """Joint velocity [rad/s] of the scheme, and the smallest singular value of level 1's J."""

    qdot: np.ndarray
    sigma_min: float


def recursive_null_space(levels: Sequence[Level], gradient: np.ndarray, k: float, damping: Damping) -> StackedSolve:
    """:math:`\\dot q` of the module docstring; ``k`` [rad^2/s] (0: the stack without the potential)."""
    nv = levels[0].J.shape[1]
    qdot = np.zeros(nv)
    N = np.eye(nv)
    sigma_min = float("nan")
    for i, level in enumerate(levels):
        JN = level.J @ N
        pinv = damped_pseudoinverse(JN, damping)
        if i == 0:
            sigma_min = pinv.sigma_min
        qdot = qdot + pinv.J_pinv @ (level.xdot - level.J @ qdot)
        N = N - pinv.J_pinv @ JN
    if k:
        qdot = qdot - k * (N @ gradient)
    return StackedSolve(qdot, sigma_min)
