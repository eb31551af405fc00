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

from .proximity import PairDistances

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

    def distances(self, pairs: PairDistances) -> tuple[np.ndarray, np.ndarray]:
        """The distance the criterion reads, and its gradient, per pair."""
        if self.threshold_on == "gap":
            return pairs.gap, pairs.gap_gradient
        return pairs.centre, pairs.centre_gradient

    def evaluate(self, pairs: PairDistances) -> PotentialValue:
        """H and its gradient from the pair distances."""
        d, grad_d = self.distances(pairs)
        excess = d - self.threshold  # [m], negative inside the threshold
        active = excess <= 0.0
        excess = np.where(active, excess, 0.0)
        per_pair = self.weights * self.kp * excess**2
        slope = 2.0 * self.weights * self.kp * excess  # dH_i/dd_i [1/m]
        gradient = slope @ grad_d if len(d) else np.zeros(grad_d.shape[1])
        return PotentialValue(float(per_pair.sum()), gradient, per_pair, active)
