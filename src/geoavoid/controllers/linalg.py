r"""Damped least-squares pseudo-inverse of the task Jacobian.

With the SVD :math:`J = U \Sigma V^T`,

.. math:: J^\# = V \,\mathrm{diag}\!\left(\frac{\sigma_i}{\sigma_i^2 + \mu^2}\right) U^T

* ``none``: :math:`\mu = 0`, the Moore-Penrose pseudo-inverse (singular values
  below ``1e-12`` dropped);
* ``constant``: a fixed :math:`\mu`;
* ``adaptive`` (Nakamura and Hanafusa 1986; Maciejewski and Klein 1988):
  :math:`\mu^2 = (1 - (\sigma_{min}/\epsilon)^2)\,\mu_{max}^2` when
  :math:`\sigma_{min} < \epsilon`, else 0.

:math:`\mu` has the units of the singular values of J ([m/rad] for the linear
rows).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

DampingMethod = Literal["none", "constant", "adaptive"]


@dataclass(frozen=True)
class Damping:
    """Damping of the pseudo-inverse.

    Attributes:
        method: ``"none"``, ``"constant"`` or ``"adaptive"``.
        mu: Damping factor :math:`\\mu` (``constant``) or :math:`\\mu_{max}` (``adaptive``).
        epsilon: Singular-value threshold :math:`\\epsilon` below which ``adaptive`` damps.
    """

    method: DampingMethod = "none"
    mu: float = 0.0
    epsilon: float = 0.0


class PseudoInverse(NamedTuple):
    """A (damped) pseudo-inverse and the smallest singular value of J."""

    J_pinv: np.ndarray
    sigma_min: float
    mu: float


def _mu2(sigma_min: float, damping: Damping) -> float:
    if damping.method == "constant":
        return damping.mu**2
    if damping.method == "adaptive" and sigma_min < damping.epsilon:
        return (1.0 - (sigma_min / damping.epsilon) ** 2) * damping.mu**2
    return 0.0


class DampedSolve(NamedTuple):
    """:math:`J^\\# v` for a wide J, and the smallest singular value of J."""

    x: np.ndarray
    sigma_min: float
    mu: float


def apply_damped_pseudoinverse(J: np.ndarray, v: np.ndarray, damping: Damping) -> DampedSolve:
    r""":math:`J^\# v = J^T (J J^T + \mu^2 I)^{-1} v` for an m x n J with m <= n.

    The fast path of :func:`damped_pseudoinverse` (one m x m eigen-decomposition
    and one solve instead of an SVD); equal to it whenever
    :math:`J J^T + \mu^2 I` is well conditioned. Near a singularity without
    damping it falls back to the SVD, which drops the singular directions.
    """
    JJt = J @ J.T
    eig = np.linalg.eigvalsh(JJt)
    sigma_min = float(np.sqrt(max(eig[0], 0.0)))
    mu2 = _mu2(sigma_min, damping)
    if J.shape[0] > J.shape[1] or (mu2 == 0.0 and eig[0] <= 1e-12 * max(eig[-1], 1.0)):
        pinv = damped_pseudoinverse(J, damping)
        return DampedSolve(pinv.J_pinv @ v, pinv.sigma_min, pinv.mu)
    if mu2 > 0.0:
        JJt[np.diag_indices_from(JJt)] += mu2
    return DampedSolve(J.T @ np.linalg.solve(JJt, v), sigma_min, float(np.sqrt(mu2)))


def damped_pseudoinverse(J: np.ndarray, damping: Damping) -> PseudoInverse:
    """Pseudo-inverse of ``J`` (m x n) with the given damping; returns n x m."""
    U, sigma, Vt = np.linalg.svd(J, full_matrices=False)
    sigma_min = float(sigma[-1]) if len(sigma) else 0.0
    mu2 = _mu2(sigma_min, damping)
    if mu2 > 0.0:
        inv = sigma / (sigma**2 + mu2)
    else:
        cutoff = 1e-12 * max(1.0, float(sigma[0]) if len(sigma) else 1.0)
        inv = np.where(sigma > cutoff, 1.0 / np.where(sigma > cutoff, sigma, 1.0), 0.0)
    return PseudoInverse((Vt.T * inv) @ U.T, sigma_min, float(np.sqrt(mu2)))
