r"""The QP's cost: the regularisation and the potential's gradient.

The regularisation is :math:`\tfrac12 \dot q^T W \dot q` (with the task slack's
:math:`\tfrac{\rho}{2} |s|^2`), the potential's term :math:`k \nabla H^T \dot q`.

Minimising :math:`\tfrac12 \dot q^T W \dot q + k \nabla H^T \dot q` under the task
equality is gradient projection with :math:`W = I` (docs/design.md, section 5).
W and :math:`\rho` weigh [rad/s] and [m/s, rad/s] squared; k > 0 is the potential's gain.
"""

from __future__ import annotations

import functools

import numpy as np

from ..exceptions import ModelError


@functools.lru_cache(maxsize=64)
def cost_matrix(nv: int, relaxed: bool, weight: float | tuple[float, ...], rho: float) -> np.ndarray:
    """:math:`\\mathrm{diag}(W, \\rho I)`, built once per settings (read-only)."""
    n = nv + 6 if relaxed else nv
    P = np.zeros((n, n))
    w = np.asarray(weight, dtype=float)
    if w.ndim and w.shape != (nv,):
        raise ModelError(f"QP weight has {w.size} values for {nv} joints; expected one per joint or a scalar")
    P[np.arange(nv), np.arange(nv)] = np.broadcast_to(w, (nv,))
    if relaxed:
        P[nv:, nv:] = rho * np.eye(6)
    P.setflags(write=False)
    return P


def potential_cost(k: float, gradient: np.ndarray, n: int) -> np.ndarray:
    """The linear cost :math:`k \nabla H` (nv,) padded with zeros to ``n`` variables (the task slack's)."""
    f = np.zeros(n)
    f[: gradient.shape[0]] = k * gradient
    return f
