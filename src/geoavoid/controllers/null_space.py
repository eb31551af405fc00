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
:math:`J^\# \dot x - k (I - J^\# J) \nabla H`, exactly, and it is solved as
``task:``'s step solves it (:func:`one_level_solve`) unless the level is rank
deficient without damping.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from .._compiled import njit, njit_inline
from ..tasks import Level
from .linalg import (
    METHOD_CODE,
    Damping,
    cholesky_factor,
    damping_mu2,
    gradient_projection_solve,
    gram,
    symmetric_eigen,
    symmetric_eigenvalues,
)

#: Eigenvalues of :math:`(J_i N)(J_i N)^T` below this fraction of the largest (and of 1) are dropped when
#: undamped: singular values below 1e-7 of the largest, where the Gram matrix's rounding starts.
GRAM_CUTOFF = 1e-14


class StackedSolve(NamedTuple):
    """Joint velocity [rad/s] of the scheme, and the smallest singular value of level 1's J."""

    qdot: np.ndarray
    sigma_min: float


@njit_inline
def _clear_of(G, floor):  # noqa: ANN001, ANN202 - compiled
    """Whether every eigenvalue of the symmetric G is above ``floor``: :math:`G - floor\\, I` has a Cholesky factor."""
    return cholesky_factor(G, -floor).shape[0] == G.shape[0]


@njit
def _spd_inverse(G, shift):  # noqa: ANN001, ANN202 - compiled
    """:math:`(G + shift\\, I)^{-1}` by Cholesky, :math:`L^{-T} L^{-1}`; an empty array if a pivot is not > 0."""
    m = G.shape[0]
    L = cholesky_factor(G, shift)
    if L.shape[0] != m:
        return np.zeros((0, 0))
    Li = np.zeros((m, m))  # L^-1, lower triangular
    for j in range(m):
        Li[j, j] = 1.0 / L[j, j]
        for i in range(j + 1, m):
            acc = 0.0
            for k in range(j, i):
                acc -= L[i, k] * Li[k, j]
            Li[i, j] = acc / L[i, i]
    inverse = np.empty((m, m))
    for i in range(m):
        for j in range(i + 1):
            acc = 0.0
            for k in range(i, m):
                acc += Li[k, i] * Li[k, j]
            inverse[i, j] = acc
            inverse[j, i] = acc
    return inverse


@njit
def level_inverse(G, method, mu, epsilon, need_sigma):  # noqa: ANN001, ANN201 - compiled
    """The damped inverse of a level's Gram matrix :math:`G = (J N)(J N)^T` (m, m), and sigma_min of J N.

    :math:`(G + \\mu^2 I)^{-1}`, so that :math:`(J N)^\\# = (J N)^T` times it, with
    the damping chosen from sigma_min (the eigenvalues of G); a rank-deficient
    undamped G gets its pseudo-inverse from its eigenvectors, dropping the
    directions below ``GRAM_CUTOFF``. Without ``need_sigma`` (sigma_min is
    then NaN) the eigenvalues are skipped where a Cholesky test decides the
    damping alone: constant damping; adaptive with every eigenvalue above
    epsilon^2 (no damping); none with every eigenvalue above the cutoff (of
    the trace, which bounds the largest).
    """  # pragma: no cover - compiled
    m = G.shape[0]
    if not need_sigma and m > 0:
        top = 0.0
        for i in range(m):
            top += G[i, i]
        cutoff = GRAM_CUTOFF * max(top, 1.0)
        mu2 = -1.0
        if method == 1:
            mu2 = mu * mu
        elif method == 2 and epsilon * epsilon > cutoff and _clear_of(G, epsilon * epsilon):
            mu2 = 0.0
        elif method == 0 and _clear_of(G, cutoff):
            mu2 = 0.0
        if mu2 >= 0.0:
            inverse = _spd_inverse(G, mu2)
            if inverse.shape[0] == m:
                return inverse, np.nan
    lam = symmetric_eigenvalues(G)
    sigma = np.sqrt(max(lam[0], 0.0))
    mu2 = damping_mu2(sigma, method, mu, epsilon)
    cutoff = GRAM_CUTOFF * max(lam[-1], 1.0) if mu2 == 0.0 else 0.0
    if lam[0] > cutoff or mu2 > 0.0:
        inverse = _spd_inverse(G, mu2)
        if inverse.shape[0] == m:
            return inverse, sigma
    lam, U = symmetric_eigen(G)
    inv = np.zeros(m)
    for i in range(m):
        if lam[i] > cutoff and lam[i] + mu2 > 0.0:
            inv[i] = 1.0 / (lam[i] + mu2)
    inverse = np.empty((m, m))  # U diag(inv) U^T, by loops
    for i in range(m):
        for j in range(i + 1):
            acc = 0.0
            for c in range(m):
                acc += U[i, c] * inv[c] * U[j, c]
            inverse[i, j] = acc
            inverse[j, i] = acc
    return inverse, sigma


@njit
def _project(v, JN, inverse, rows):  # noqa: ANN001, ANN202 - compiled
    """:math:`N v` in place, :math:`N = I - \\sum_j (J_j N_{j-1})^T M_j^{-1} (J_j N_{j-1})` over the first ``rows``."""
    nv = JN.shape[1]
    s = np.empty(rows)
    for i in range(rows):
        acc = 0.0
        for c in range(nv):
            acc += JN[i, c] * v[c]
        s[i] = acc
    for i in range(rows):  # the inverses are block diagonal: zeros between levels
        acc = 0.0
        for j in range(rows):
            acc += inverse[i, j] * s[j]
        for c in range(nv):
            v[c] -= JN[i, c] * acc


@njit
def stacked_null_space(J, x, level_rows, row_weight, g, k, method, mu, epsilon):  # noqa: ANN001, ANN201
    r"""The scheme of the module docstring, compiled: rows ``level_rows[i]:level_rows[i+1]`` of J (M, nv) and x (M,).

    Each row is scaled by ``row_weight``. The null-space matrices are never
    formed: by induction :math:`N_i = I - \sum_{j \le i} (J_j N_{j-1})^\#
    (J_j N_{j-1})`, with :math:`(J_j N_{j-1})^\# = (J_j N_{j-1})^T M_j^{-1}`
    and :math:`M_j^{-1}` from :func:`level_inverse`, so :math:`N_i v` costs
    a few products with the rows above (:func:`_project`). The damping
    (method code, mu, epsilon) is chosen per level. Returns (qdot, sigma_min
    of level 1).
    """  # pragma: no cover - compiled
    nv = J.shape[1]
    M = level_rows[-1]
    JN = np.empty((M, nv))  # each level's J_i N_{i-1}, weighted
    inverse = np.zeros((M, M))  # each level's M_i^-1, on the diagonal
    qdot = np.zeros(nv)
    sigma_first = np.nan
    for level in range(len(level_rows) - 1):
        a, b = level_rows[level], level_rows[level + 1]
        m = b - a
        z = np.empty(m)  # x_i - J_i qdot_{i-1}
        for i in range(m):
            w = row_weight[a + i]
            acc = w * x[a + i]
            for c in range(nv):
                JN[a + i, c] = w * J[a + i, c]
                acc -= JN[a + i, c] * qdot[c]
            z[i] = acc
            if level > 0:
                _project(JN[a + i], JN, inverse, a)  # J_i N_{i-1}, row by row (N is symmetric)
        Mi, sigma = level_inverse(gram(JN[a:b]), method, mu, epsilon, level == 0)
        if level == 0:
            sigma_first = sigma
        for i in range(m):
            acc = 0.0
            for j in range(m):
                inverse[a + i, a + j] = Mi[i, j]
                acc += Mi[i, j] * z[j]
            for c in range(nv):
                qdot[c] += JN[a + i, c] * acc
    if k != 0.0:
        v = g.copy()
        _project(v, JN, inverse, M)
        for c in range(nv):
            qdot[c] -= k * v[c]
    return qdot, sigma_first


@njit_inline
def one_level_solve(J, x, row_weight, g, k, method, mu, epsilon):  # noqa: ANN001, ANN201 - compiled
    r"""The scheme with one level: eq. 17 on the weighted rows, :math:`J_w^\#(\dot x_w + k J_w g) - k g` [rad/s].

    :math:`J_w = \mathrm{diag}(w) J`, :math:`\dot x_w = w \dot x` (``row_weight`` w), then
    :func:`~.linalg.gradient_projection_solve`, the routine of ``task:``'s step, so a one-level stack and
    ``task:`` solve eq. 17 the same way. Returns ``(qdot, sigma_min, mu^2, ok)``; without ``ok`` (rank
    deficient without damping) the caller takes :func:`stacked_null_space`, whose eigenvectors drop the
    singular directions.
    """
    m, nv = J.shape
    Jw = np.empty((m, nv))
    xw = np.empty(m)
    for i in range(m):
        w = row_weight[i]
        xw[i] = w * x[i]
        for c in range(nv):
            Jw[i, c] = w * J[i, c]
    return gradient_projection_solve(Jw, xw, g, k, method, mu, epsilon)


def recursive_null_space(levels: Sequence[Level], gradient: np.ndarray, k: float, damping: Damping) -> StackedSolve:
    r""":math:`\dot q` of the module docstring for weighted ``levels``; ``k`` [rad^2/s] (0: without the potential).

    One level is :func:`one_level_solve` (eq. 17, as the fused step solves it) unless it is rank deficient without
    damping; then, and with more levels, :func:`stacked_null_space`.
    """
    J = np.ascontiguousarray(np.vstack([level.J for level in levels]))
    x = np.concatenate([level.xdot for level in levels])
    g = np.ascontiguousarray(gradient, dtype=float)
    method = METHOD_CODE[damping.method]
    if len(levels) == 1:
        qdot, sigma, _, ok = one_level_solve(J, x, np.ones(len(x)), g, float(k), method, damping.mu, damping.epsilon)
        if ok:
            return StackedSolve(qdot, float(sigma))
    rows = np.cumsum([0] + [len(level.xdot) for level in levels]).astype(np.int64)
    qdot, sigma = stacked_null_space(J, x, rows, np.ones(len(x)), g, float(k), method, damping.mu, damping.epsilon)
    return StackedSolve(qdot, float(sigma))
