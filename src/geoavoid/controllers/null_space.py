r"""The recursive null-space scheme of a task stack (Siciliano and Slotine 1991).

With levels :math:`(J_i, \dot x_i)`, :math:`i = 1..p`, and :math:`N_0 = I`:

.. math::

    \dot q_i = \dot q_{i-1} + (J_i N_{i-1})^\# (\dot x_i - J_i \dot q_{i-1}), \qquad
    N_i = N_{i-1} - (J_i N_{i-1})^\# J_i N_{i-1}

    \dot q = \dot q_p - k N_p \nabla_q H

Level 1 is met in the least-squares sense, each lower level as well as it can
be in the null space of the levels above, and the potential's gradient acts in
the null space of them all. :math:`^\#` is the damped pseudo-inverse of
:mod:`.linalg` (computed here from the level's Gram matrix, one compiled
routine for the plain path and the fused step). With one level this is eq. 17,
:math:`J^\# \dot x - k (I - J^\# J) \nabla H`, exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from .._compiled import njit
from ..tasks import Level
from .linalg import METHOD_CODE, Damping, cholesky_factor, damping_mu2, gram

#: Eigenvalues of :math:`(J_i N)(J_i N)^T` below this fraction of the largest (and of 1) are dropped when
#: undamped: singular values below 1e-7 of the largest, where the Gram matrix's rounding starts.
GRAM_CUTOFF = 1e-14


class StackedSolve(NamedTuple):
    """Joint velocity [rad/s] of the scheme, and the smallest singular value of level 1's J."""

    qdot: np.ndarray
    sigma_min: float


@njit
def _damped_pinv(JN, method, mu, epsilon):  # noqa: ANN001, ANN202 - compiled
    """:math:`(J N)^\\#` (nv, m) and the smallest singular value of J N (m, nv).

    The eigenvalues of the Gram matrix give sigma_min and the damping; a full
    rank (or damped) Gram matrix is then inverted by Cholesky,
    :math:`(JN)^T (G + \\mu^2 I)^{-1}`; a rank-deficient undamped one through its
    eigenvectors, dropping the directions below ``GRAM_CUTOFF``. Both are
    the same pseudo-inverse (the Cholesky route is about 5 us cheaper on
    these sizes).
    """  # pragma: no cover - compiled
    m, nv = JN.shape
    G = gram(JN)
    lam = np.linalg.eigvalsh(G)
    sigma = np.sqrt(max(lam[0], 0.0))
    mu2 = damping_mu2(sigma, method, mu, epsilon)
    cutoff = GRAM_CUTOFF * max(lam[-1], 1.0) if mu2 == 0.0 else 0.0
    if lam[0] > cutoff or mu2 > 0.0:
        L = cholesky_factor(G, mu2)
        ok = L.shape[0] == m
        if ok:
            X = np.empty((m, nv))  # (G + mu^2 I)^-1 JN, column by column
            for c in range(nv):
                for i in range(m):
                    acc = JN[i, c]
                    for k in range(i):
                        acc -= L[i, k] * X[k, c]
                    X[i, c] = acc / L[i, i]
                for i in range(m - 1, -1, -1):
                    acc = X[i, c]
                    for k in range(i + 1, m):
                        acc -= L[k, i] * X[k, c]
                    X[i, c] = acc / L[i, i]
            return np.ascontiguousarray(X.T), sigma
    lam, U = np.linalg.eigh(G)
    inv = np.zeros(m)
    for i in range(m):
        if lam[i] > cutoff and lam[i] + mu2 > 0.0:
            inv[i] = 1.0 / (lam[i] + mu2)
    return JN.T @ ((U * inv) @ U.T), sigma


@njit
def stacked_null_space(J, x, level_rows, row_weight, g, k, method, mu, epsilon):  # noqa: ANN001, ANN201
    r"""The scheme of the module docstring, compiled: rows ``level_rows[i]:level_rows[i+1]`` of J (M, nv) and x (M,).

    Each row is scaled by ``row_weight``; :math:`(J_i N)^\#` is
    :math:`(J_i N)^T U \mathrm{diag}(1/(\lambda + \mu^2)) U^T` from the
    eigen-decomposition :math:`(J_i N)(J_i N)^T = U \Lambda U^T`, equal to the
    SVD form; the damping (method code, mu, epsilon) is chosen per level from
    its smallest singular value. Returns (qdot, sigma_min of level 1).
    """  # pragma: no cover - compiled
    nv = J.shape[1]
    qdot = np.zeros(nv)
    N = np.eye(nv)
    sigma_first = np.nan
    for level in range(len(level_rows) - 1):
        a, b = level_rows[level], level_rows[level + 1]
        m = b - a
        Jl = np.empty((m, nv))
        xl = np.empty(m)
        for i in range(m):
            w = row_weight[a + i]
            xl[i] = w * x[a + i]
            for j in range(nv):
                Jl[i, j] = w * J[a + i, j]
        JN = Jl @ N
        pinv, sigma = _damped_pinv(JN, method, mu, epsilon)
        if level == 0:
            sigma_first = sigma
        qdot = qdot + pinv @ (xl - Jl @ qdot)
        N = N - pinv @ JN
    if k != 0.0:
        qdot = qdot - k * (N @ g)
    return qdot, sigma_first


def recursive_null_space(levels: Sequence[Level], gradient: np.ndarray, k: float, damping: Damping) -> StackedSolve:
    r""":math:`\dot q` of the module docstring for weighted ``levels``; ``k`` [rad^2/s] (0: without the potential)."""
    J = np.ascontiguousarray(np.vstack([level.J for level in levels]))
    x = np.concatenate([level.xdot for level in levels])
    rows = np.cumsum([0] + [len(level.xdot) for level in levels]).astype(np.int64)
    qdot, sigma = stacked_null_space(J, x, rows, np.ones(len(x)), np.ascontiguousarray(gradient, dtype=float),
                                     float(k), METHOD_CODE[damping.method], damping.mu, damping.epsilon)  # fmt: skip
    return StackedSolve(qdot, float(sigma))
