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

import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
from pydantic import model_validator

from .._compiled import njit, njit_inline
from ..exceptions import ModelError
from ..schema import NonNegative, StrictModel, constructor_rules

DampingMethod = Literal["none", "constant", "adaptive"]
#: Integer codes of the damping methods in compiled code.
METHOD_CODE = {"none": 0, "constant": 1, "adaptive": 2}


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

    def __post_init__(self) -> None:
        if self.method not in METHOD_CODE:
            raise ModelError(f"damping method must be one of {list(METHOD_CODE)}; got {self.method!r}")
        for what, value in (("mu", self.mu), ("epsilon", self.epsilon)):
            if not (np.isfinite(value) and value >= 0):
                raise ModelError(f"damping {what} must be a finite number >= 0; got {value!r}")
        if self.method == "constant" and not self.mu > 0:
            raise ModelError(f"damping: method 'constant' needs mu > 0; got mu = {self.mu:g}")
        if self.method == "adaptive" and not (self.mu > 0 and self.epsilon > 0):
            raise ModelError(f"damping: method 'adaptive' needs mu > 0 and epsilon > 0; got mu = {self.mu:g}, "
                             f"epsilon = {self.epsilon:g}")

    def packed(self) -> np.ndarray:
        """``[method code, mu, epsilon]`` as :func:`damped_solve` takes it."""
        return np.array([METHOD_CODE[self.method], self.mu, self.epsilon], dtype=float)


class PseudoInverse(NamedTuple):
    """A (damped) pseudo-inverse and the smallest singular value of J."""

    J_pinv: np.ndarray
    sigma_min: float
    mu: float


@njit_inline
def damping_mu2(sigma_min, method, mu, epsilon):  # noqa: ANN001, ANN201 - compiled
    r""":math:`\mu^2` of the method code (0 none, 1 constant, 2 adaptive) at the smallest singular value."""
    if method == 1:
        return mu * mu
    if method == 2 and sigma_min < epsilon:
        return (1.0 - (sigma_min / epsilon) ** 2) * mu * mu
    return 0.0


def _mu2(sigma_min: float, damping: Damping) -> float:
    return float(damping_mu2(sigma_min, METHOD_CODE[damping.method], damping.mu, damping.epsilon))


@njit_inline
def gram(J):  # noqa: ANN001, ANN201 - compiled
    """:math:`J J^T` by loops (no BLAS call for a 6 x n product)."""
    m, n = J.shape
    G = np.empty((m, m))
    for i in range(m):
        for j in range(i + 1):
            acc = 0.0
            for k in range(n):
                acc += J[i, k] * J[j, k]
            G[i, j] = acc
            G[j, i] = acc
    return G


@njit_inline
def cholesky_factor(M, shift):  # noqa: ANN001, ANN201 - compiled
    """Lower L with :math:`L L^T = M + \\mathrm{shift}\\, I` (M symmetric), or an empty array if a pivot is not > 0."""
    n = M.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        acc = M[j, j] + shift
        for k in range(j):
            acc -= L[j, k] * L[j, k]
        if not acc > 0.0:
            return np.zeros((0, 0))
        L[j, j] = np.sqrt(acc)
        for i in range(j + 1, n):
            acc = M[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc / L[j, j]
    return L


@njit_inline
def cholesky_solve(M, v):  # noqa: ANN001, ANN201 - compiled
    """:math:`M^{-1} v` for a symmetric positive definite M, by Cholesky; None if a pivot is not > 0."""
    n = M.shape[0]
    L = cholesky_factor(M, 0.0)
    if L.shape[0] != n:
        return None
    y = np.empty(n)
    for i in range(n):  # L y = v
        acc = v[i]
        for k in range(i):
            acc -= L[i, k] * y[k]
        y[i] = acc / L[i, i]
    for i in range(n - 1, -1, -1):  # L^T x = y
        acc = y[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * y[k]
        y[i] = acc / L[i, i]
    return y


#: Implicit QL sweeps per eigenvalue before :func:`symmetric_eigenvalues` gives up (NaNs).
QL_ITERATIONS = 30


@njit
def symmetric_eigenvalues(A):  # noqa: ANN001, ANN201 - compiled
    r"""Eigenvalues of a symmetric A (n, n), ascending, as ``np.linalg.eigvalsh`` gives them.

    The method of LAPACK's eigenvalue-only path, written out for the small
    matrices of a step (6 x 6, a level's 9 x 9): Householder reduction to a
    tridiagonal T, then implicit QL with Wilkinson shifts on T (Numerical
    Recipes' ``tred2`` and ``tqli``). Both are backward stable: each
    eigenvalue is within a few :math:`\epsilon \|A\|_2` of the exact one, as
    LAPACK's are (a test compares them with ``np.linalg.eigvalsh``). Through
    numba, ``np.linalg.eigvalsh`` cost 2.5-3.5 us on these sizes, most of it
    the calls around LAPACK's arithmetic, and no kernel of the paper's scene
    calls LAPACK now (compiling numba's wrapper of it took 1.1 s). A matrix
    whose largest entry is outside [1e-150, 1e150] is scaled by a power of
    two first (exactly); a non-finite one, or one that QL does not reduce in
    :data:`QL_ITERATIONS` sweeps per eigenvalue (not seen), gives NaNs, so a
    step's sigma_min says so.
    """
    n = A.shape[0]
    a = np.empty((n, n))
    big = 0.0
    for i in range(n):
        for j in range(n):
            a[i, j] = A[i, j]
            big = big if abs(A[i, j]) <= big else abs(A[i, j])  # NaN propagates
    if not np.isfinite(big):
        return np.full(n, np.nan)
    if big == 0.0:
        return np.zeros(n)
    unit = 1.0  # a power of two (exact) bringing a far-scaled A near 1, where the squares below do not overflow
    if not 1e-150 < big < 1e150:
        unit = math.ldexp(1.0, -math.frexp(big)[1])
        for i in range(n):
            for j in range(n):
                a[i, j] *= unit
    d, e = np.empty(n), np.zeros(n)
    for i in range(n - 1, 0, -1):  # Householder: row i reflected onto its subdiagonal entry e[i]
        m = i - 1
        h = 0.0
        scale = 0.0
        for k in range(i):
            scale += abs(a[i, k])
        if m == 0 or scale == 0.0:
            e[i] = a[i, m]
        else:
            for k in range(i):
                a[i, k] /= scale
                h += a[i, k] * a[i, k]
            f = a[i, m]
            g = -np.sqrt(h) if f >= 0.0 else np.sqrt(h)
            e[i] = scale * g
            h -= f * g
            a[i, m] = f - g
            f = 0.0
            for j in range(i):
                g = 0.0
                for k in range(j + 1):
                    g += a[j, k] * a[i, k]
                for k in range(j + 1, i):
                    g += a[k, j] * a[i, k]
                e[j] = g / h
                f += e[j] * a[i, j]
            hh = f / (h + h)
            for j in range(i):
                f = a[i, j]
                g = e[j] - hh * f
                e[j] = g
                for k in range(j + 1):
                    a[j, k] -= f * e[k] + g * a[i, k]
    for i in range(n):
        d[i] = a[i, i]
    for i in range(1, n):  # e[i]: T[i, i + 1]
        e[i - 1] = e[i]
    if n:
        e[n - 1] = 0.0
    eps = 2.220446049250313e-16  # the float64 machine epsilon
    for lo in range(n):  # implicit QL: d[lo] converges, then the next
        sweeps = 0
        while True:
            m = lo
            while m < n - 1:
                if abs(e[m]) <= eps * (abs(d[m]) + abs(d[m + 1])):
                    break
                m += 1
            if m == lo:
                break
            sweeps += 1
            if sweeps > QL_ITERATIONS:
                return np.full(n, np.nan)
            g = (d[lo + 1] - d[lo]) / (2.0 * e[lo])
            r = np.sqrt(g * g + 1.0)
            g = d[m] - d[lo] + e[lo] / (g + (abs(r) if g >= 0.0 else -abs(r)))
            s, c, p = 1.0, 1.0, 0.0
            i = m - 1
            deflated = False
            while i >= lo:
                f, b = s * e[i], c * e[i]
                r = np.sqrt(f * f + g * g)
                e[i + 1] = r
                if r == 0.0:  # an underflow: T splits here
                    d[i + 1] -= p
                    e[m] = 0.0
                    deflated = True
                    break
                s, c = f / r, g / r
                g = d[i + 1] - p
                r = (d[i] - g) * s + 2.0 * c * b
                p = s * r
                d[i + 1] = g + p
                g = c * r - b
                i -= 1
            if deflated:
                continue
            d[lo] -= p
            e[lo] = g
            e[m] = 0.0
    for i in range(1, n):  # ascending, by insertion
        v, j = d[i], i - 1
        while j >= 0 and d[j] > v:
            d[j + 1] = d[j]
            j -= 1
        d[j + 1] = v
    if unit != 1.0:
        for i in range(n):
            d[i] /= unit
    return d


#: Cyclic Jacobi sweeps before :func:`symmetric_eigen` stops (each sweep about squares the off-diagonal norm).
JACOBI_SWEEPS = 50


@njit
def symmetric_eigen(A):  # noqa: ANN001, ANN201 - compiled
    r"""Eigenvalues (n,), ascending, and orthonormal eigenvectors (n, n; column i for value i) of a symmetric A.

    Cyclic Jacobi (Golub and Van Loan, section 8.5): plane rotations
    :math:`A \leftarrow P^T A P` that zero one off-diagonal entry each, swept
    over the upper triangle until the off-diagonal part is below
    :math:`\epsilon\,\|A\|_F`; the rotations' product is the eigenvectors.
    Backward stable (a test compares it with ``np.linalg.eigh``), for the
    small matrices of a step: a level's Gram matrix that is rank deficient
    without damping (:func:`~geoavoid.controllers.null_space.level_inverse`).
    Written out because numba's wrapper of LAPACK's ``eigh`` took about 1 s of
    the first run's compile. A non-finite A gives NaNs.
    """
    n = A.shape[0]
    a = np.empty((n, n))
    V = np.zeros((n, n))
    big = 0.0
    for i in range(n):
        V[i, i] = 1.0
        for j in range(n):
            a[i, j] = A[i, j]
            big = big if abs(A[i, j]) <= big else abs(A[i, j])  # NaN propagates
    if not np.isfinite(big):
        return np.full(n, np.nan), np.full((n, n), np.nan)
    unit = 1.0 / big if big > 0.0 else 1.0  # the sums of squares in units of the largest entry: no over- or underflow
    norm2 = 0.0
    for i in range(n):
        for j in range(n):
            norm2 += (a[i, j] * unit) * (a[i, j] * unit)
    eps = 2.220446049250313e-16  # the float64 machine epsilon
    for _ in range(JACOBI_SWEEPS):
        off = 0.0
        for p in range(n):
            for q in range(p + 1, n):
                off += (a[p, q] * unit) * (a[p, q] * unit)
        if off <= eps * eps * norm2:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                if abs(theta) > 1e150:  # theta^2 would overflow: t = 1 / (2 theta) to within rounding
                    t = 0.5 / theta
                else:
                    t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
                    t = t if theta >= 0.0 else -t
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):  # A P: columns p and q
                    akp, akq = a[k, p], a[k, q]
                    a[k, p], a[k, q] = c * akp - s * akq, s * akp + c * akq
                for k in range(n):  # P^T (A P): rows p and q
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k], a[q, k] = c * apk - s * aqk, s * apk + c * aqk
                for k in range(n):  # V P
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p], V[k, q] = c * vkp - s * vkq, s * vkp + c * vkq
    d = np.empty(n)
    for i in range(n):
        d[i] = a[i, i]
    order = np.arange(n)  # ascending, by insertion (np.argsort compiles a quicksort)
    for i in range(1, n):
        o, j = order[i], i - 1
        while j >= 0 and d[order[j]] > d[o]:
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = o
    U = np.empty((n, n))
    lam = np.empty(n)
    for j in range(n):
        lam[j] = d[order[j]]
        for i in range(n):
            U[i, j] = V[i, order[j]]
    return lam, U


@njit
def sigma_min_of(J):  # noqa: ANN001, ANN201 - compiled
    r"""Smallest singular value of a wide J, :math:`\sqrt{\lambda_{min}(J J^T)}`."""
    return np.sqrt(max(symmetric_eigenvalues(gram(J))[0], 0.0))


@njit_inline
def damped_solve(J, v, method, mu, epsilon):  # noqa: ANN001, ANN201 - compiled
    r""":math:`J^\# v = J^T (J J^T + \mu^2 I)^{-1} v` for a wide J, the solve by Cholesky.

    Returns ``(x, sigma_min, mu^2, ok)``; ok is False when J is rank deficient
    without damping (or a pivot fails): the caller then takes the SVD of
    :func:`damped_pseudoinverse`, which drops the singular directions.
    """
    JJt = gram(J)
    eig = symmetric_eigenvalues(JJt)
    sigma_min = np.sqrt(max(eig[0], 0.0))
    mu2 = damping_mu2(sigma_min, method, mu, epsilon)
    if mu2 == 0.0 and eig[0] <= 1e-12 * max(eig[-1], 1.0):
        return np.empty(0), sigma_min, mu2, False
    for i in range(JJt.shape[0]):
        JJt[i, i] += mu2
    y = cholesky_solve(JJt, v)
    if y is None:
        return np.empty(0), sigma_min, mu2, False
    x = np.zeros(J.shape[1])  # J^T y by loops (see gradient_projection_solve)
    for i in range(J.shape[0]):
        for j in range(J.shape[1]):
            x[j] += J[i, j] * y[i]
    return x, sigma_min, mu2, True


@njit_inline
def gradient_projection_solve(J, xdot, g, k, method, mu, epsilon):  # noqa: ANN001, ANN201 - compiled
    r"""Eq. 17 with one solve: :math:`J^\#(\dot x + k J g) - k g = J^\# \dot x - k (I - J^\# J) g` [rad/s].

    The one routine of the fused step and of the plain path's gradient
    projection (k = 0: min-norm). Returns ``(qdot, sigma_min, mu^2, ok)`` as
    :func:`damped_solve`; without ``ok`` the caller takes the SVD.
    """
    m, n = J.shape
    rhs = np.empty(m)  # xdot + k J g, by loops (numba compiles ``@`` and each array expression as a function)
    for i in range(m):
        acc = 0.0
        for j in range(n):
            acc += J[i, j] * g[j]
        rhs[i] = xdot[i] + k * acc
    x, sigma_min, mu2, ok = damped_solve(J, rhs, method, mu, epsilon)
    if not ok:
        return x, sigma_min, mu2, False
    for j in range(n):
        x[j] -= k * g[j]
    return x, sigma_min, mu2, True


class DampedSolve(NamedTuple):
    """:math:`J^\\# v` for a wide J, and the smallest singular value of J."""

    x: np.ndarray
    sigma_min: float
    mu: float


def apply_damped_pseudoinverse(J: np.ndarray, v: np.ndarray, damping: Damping) -> DampedSolve:
    r""":math:`J^\# v = J^T (J J^T + \mu^2 I)^{-1} v` for an m x n J with m <= n.

    The fast path of :func:`damped_pseudoinverse` (:func:`damped_solve`: one
    m x m eigen-decomposition and one Cholesky solve instead of an SVD, the
    routine the fused step runs); equal to it whenever
    :math:`J J^T + \mu^2 I` is well conditioned. Near a singularity without
    damping it falls back to the SVD, which drops the singular directions.
    """
    if J.shape[0] <= J.shape[1]:
        code = METHOD_CODE[damping.method]
        x, sigma_min, mu2, ok = damped_solve(np.ascontiguousarray(J), np.ascontiguousarray(v, dtype=float),
                                             code, damping.mu, damping.epsilon)  # fmt: skip
        if ok:
            return DampedSolve(x, float(sigma_min), float(np.sqrt(mu2)))
    pinv = damped_pseudoinverse(J, damping)
    return DampedSolve(pinv.J_pinv @ v, pinv.sigma_min, pinv.mu)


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


class DampingConfig(StrictModel):
    """Damped least squares: ``none``, ``constant`` (mu) or ``adaptive`` (mu, epsilon)."""

    method: DampingMethod = "none"
    mu: NonNegative = 0.0
    epsilon: NonNegative = 0.0

    @model_validator(mode="after")
    def _rules(self) -> DampingConfig:
        constructor_rules(self.build)  # Damping's rules: mu for constant, mu and epsilon for adaptive
        return self

    def build(self) -> Damping:
        """The :class:`Damping` of this block."""
        return Damping(self.method, self.mu, self.epsilon)
