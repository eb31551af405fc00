r"""The quadratic artificial-potential criterion of the paper (eq. 16).

Per (link, obstacle) pair with distance :math:`d` [m]:

.. math::

    H_i = \begin{cases} k_p (d_i - \lambda)^2 & d_i \le \lambda \\ 0 & d_i > \lambda \end{cases},
    \qquad H = \sum_i w_i H_i,
    \qquad \nabla_q H = \sum_{d_i \le \lambda} 2 w_i k_p (d_i - \lambda) \nabla_q d_i

with :math:`w_i` the weight of the pair's link (paper: 1.0 upper arm, 0.8
forearm, eq. 17b). ``threshold_on`` chooses whether :math:`d` is the surface
gap (eq. 16 as written) or the centre distance. Units: :math:`k_p` in
[m^-2] so that H is dimensionless; :math:`\nabla_q H` in [1/rad].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

from ._compiled import njit
from .collision import PairDistances
from .exceptions import ModelError

ThresholdOn = Literal["gap", "centre"]


class PotentialValue(NamedTuple):
    """Value of the criterion at one configuration.

    Attributes:
        H: Total value (dimensionless).
        gradient: :math:`\\nabla_q H` [1/rad], shape (nv,).
        per_pair: :math:`w_i H_i`, shape (P,).
        active: Pairs inside the threshold, shape (P,), bool.
    """

    H: float
    gradient: np.ndarray
    per_pair: np.ndarray
    active: np.ndarray


@dataclass(frozen=True)
class QuadraticPotential:
    """Eq. 16 summed over pairs with per-pair weights.

    Attributes:
        kp: Proportional factor :math:`k_p` [m^-2].
        threshold: :math:`\\lambda` [m].
        threshold_on: ``"gap"`` or ``"centre"``.
        weights: Weight of each pair, shape (P,).
    """

    kp: float
    threshold: float
    threshold_on: ThresholdOn
    weights: np.ndarray

    def __post_init__(self) -> None:
        if not (np.isfinite(self.kp) and self.kp > 0):
            raise ModelError(f"potential kp must be a finite number > 0 [m^-2]; got {self.kp!r}")
        if not (np.isfinite(self.threshold) and self.threshold > 0):
            raise ModelError(f"potential threshold (lambda) must be a finite number > 0 [m]; got {self.threshold!r}")
        if self.threshold_on not in ("gap", "centre"):
            raise ModelError(f"potential threshold_on must be 'gap' or 'centre'; got {self.threshold_on!r}")
        w = np.ascontiguousarray(self.weights, dtype=float).reshape(-1)
        if not (np.all(np.isfinite(w)) and np.all(w >= 0)):
            raise ModelError("potential weights must be finite numbers >= 0")
        object.__setattr__(self, "weights", w)

    @property
    def scaled_weights(self) -> np.ndarray:
        """:math:`w_i k_p` [m^-2] per pair, as :func:`potential_sum` takes them."""
        return np.ascontiguousarray(self.weights * self.kp)

    def distances(self, pairs: PairDistances) -> tuple[np.ndarray, np.ndarray]:
        """The distance the criterion reads, and its gradient, per pair."""
        if self.threshold_on == "gap":
            return pairs.gap, pairs.gap_gradient
        return pairs.centre, pairs.centre_gradient

    def evaluate(self, pairs: PairDistances) -> PotentialValue:
        """H and its gradient from the pair distances (:func:`potential_sum`).

        Raises:
            ModelError: If there is not one weight per pair.
        """
        d, grad_d = self.distances(pairs)
        if len(self.weights) != len(d):
            raise ModelError(f"the potential has {len(self.weights)} weights for {len(d)} pairs; expected one per pair")
        per_pair = np.empty(len(d))
        H, gradient = potential_sum(d, grad_d, self.scaled_weights, self.threshold, per_pair)
        return PotentialValue(H, gradient, per_pair, d <= self.threshold)


@njit
def potential_sum(d, grad_d, wk, lam, per_pair):  # noqa: ANN001, ANN201 - compiled
    r"""Eq. 16 summed over pairs, :math:`H = \sum_{d_i \le \lambda} w_i k_p (d_i - \lambda)^2`, and its gradient.

    ``d`` (P,) [m], ``grad_d`` (P, nv) [m/rad], ``wk`` (P,) = :math:`w_i k_p`
    [m^-2], ``lam`` [m]; writes :math:`w_i H_i` into ``per_pair`` (P,) and
    returns (H, :math:`\nabla_q H` (nv,) [1/rad]).
    """
    H = 0.0
    g = np.zeros(grad_d.shape[1])
    for p in range(d.shape[0]):
        ex = d[p] - lam
        if ex <= 0.0:
            per_pair[p] = wk[p] * ex * ex
            H += per_pair[p]
            for v in range(g.shape[0]):
                g[v] += 2.0 * wk[p] * ex * grad_d[p, v]
        else:
            per_pair[p] = 0.0
    return H, g
