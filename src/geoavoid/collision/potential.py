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

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

from .._compiled import njit
from ..exceptions import ModelError
from .pairs import PairDistances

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
    """Eq. 16 summed over pairs, each pair with its weight :math:`w_i`.

    The weights are given per link (the pairs' vector is derived by the
    :class:`~geoavoid.scenario.Scenario` for whatever obstacles and self
    pairs it has) or, for full control, per pair in the scenario's pair order.

    Attributes:
        kp: Proportional factor :math:`k_p` [m^-2].
        threshold: :math:`\\lambda` [m].
        threshold_on: ``"gap"`` or ``"centre"``.
        weights: Weight of each pair, shape (P,), in the scenario's pair order
            (links x obstacles, link-major, then the self pairs); given, they
            win over the link weights; None: derived from ``link_weights`` and
            ``self_pair_weights``.
        link_weights: ``{link: w}``; a link not named has weight 1. A link's
            pairs with obstacles get its weight, a self pair the product of
            its two links' weights.
        self_pair_weights: ``{(link_a, link_b): w}``: a self pair's own weight
            instead of that product.
    """

    kp: float
    threshold: float
    threshold_on: ThresholdOn = "gap"
    weights: np.ndarray | None = None
    link_weights: Mapping[str, float] | None = None
    self_pair_weights: Mapping[tuple[str, str], float] | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.kp) and self.kp > 0):
            raise ModelError(f"potential kp must be a finite number > 0 [m^-2]; got {self.kp!r}")
        if not (np.isfinite(self.threshold) and self.threshold > 0):
            raise ModelError(f"potential threshold (lambda) must be a finite number > 0 [m]; got {self.threshold!r}")
        if self.threshold_on not in ("gap", "centre"):
            raise ModelError(f"potential threshold_on must be 'gap' or 'centre'; got {self.threshold_on!r}")
        for what, given in (("link_weights", self.link_weights), ("self_pair_weights", self.self_pair_weights)):
            values = np.array(list((given or {}).values()), dtype=float)
            if not (np.all(np.isfinite(values)) and np.all(values >= 0)):
                raise ModelError(f"potential {what} must be finite numbers >= 0; got {dict(given or {})}")
        if self.weights is None:
            return
        w = np.ascontiguousarray(self.weights, dtype=float).reshape(-1)
        if not (np.all(np.isfinite(w)) and np.all(w >= 0)):
            raise ModelError("potential weights must be finite numbers >= 0")
        object.__setattr__(self, "weights", w)

    def pair_weights(self, link_names: Sequence[str], n_obstacles: int,
                     self_pairs: Sequence[tuple[str, str]]) -> np.ndarray:  # fmt: skip
        """The weight of each pair (P,): ``weights`` as given, or derived from the link weights (eq. 17b).

        Pairs in the scenario's order: each link with each of the ``n_obstacles``
        obstacles (link-major), then ``self_pairs``.

        Raises:
            ModelError: If the weights are given per pair and there is not one
                per pair, or a link or self pair named in the weights is not one.
        """
        n_pairs = len(link_names) * n_obstacles + len(self_pairs)
        if self.weights is not None:
            if len(self.weights) != n_pairs:
                raise ModelError(f"the potential has {len(self.weights)} weights for {n_pairs} pairs; expected one "
                                 "per pair (or give them per link: link_weights)")  # fmt: skip
            return self.weights
        link = dict(self.link_weights or {})
        unknown = sorted(set(link) - set(link_names))
        if unknown:
            raise ModelError(f"potential link_weights: {unknown} are not links of the robot; links: {list(link_names)}")
        own = {frozenset(pair): float(w) for pair, w in (self.self_pair_weights or {}).items()}
        missing = [sorted(pair) for pair in own if pair not in {frozenset(p) for p in self_pairs}]
        if missing:
            raise ModelError(f"potential self_pair_weights: {missing} are not self pairs; self pairs: "
                             f"{[list(p) for p in self_pairs]}")  # fmt: skip
        w = {name: float(link.get(name, 1.0)) for name in link_names}
        weights = [w[name] for name in link_names for _ in range(n_obstacles)]
        weights += [own.get(frozenset((a, b)), w[a] * w[b]) for a, b in self_pairs]
        return np.array(weights, dtype=float)

    def distances(self, pairs: PairDistances) -> tuple[np.ndarray, np.ndarray]:
        """The distance the criterion reads, and its gradient, per pair."""
        if self.threshold_on == "gap":
            return pairs.gap, pairs.gap_gradient
        return pairs.centre, pairs.centre_gradient

    def evaluate(self, pairs: PairDistances, weights: np.ndarray | None = None) -> PotentialValue:
        """H and its gradient from the pair distances (:func:`potential_sum`).

        ``weights``: each pair's (the scenario's ``pair_weights``); default the ones given per pair.

        Raises:
            ModelError: If there is not one weight per pair.
        """
        d, grad_d = self.distances(pairs)
        w = self.weights if weights is None else weights
        if w is None or len(w) != len(d):
            got = "no weights per pair" if w is None else f"{len(w)} weights"
            raise ModelError(f"the potential has {got} for {len(d)} pairs; expected one per pair (a scenario derives "
                             "them from the link weights: evaluate(pairs, scenario.pair_weights))")  # fmt: skip
        per_pair = np.empty(len(d))
        H, gradient = potential_sum(d, grad_d, np.ascontiguousarray(w * self.kp), self.threshold, per_pair)
        return PotentialValue(H, gradient, per_pair, d <= self.threshold)


@njit
def potential_sum(d, grad_d, wk, lam, per_pair):  # noqa: ANN001, ANN201 - compiled
    r"""Eq. 16 summed over pairs, :math:`H = \sum_{d_i \le \lambda} w_i k_p (d_i - \lambda)^2`, and its gradient.

    ``d`` (P,) [m], ``grad_d`` (P, nv) [m/rad], ``wk`` (P,) = :math:`w_i k_p`
    [m^-2], ``lam`` [m]; writes :math:`w_i H_i` into ``per_pair`` (P,) and
    returns (H, :math:`\nabla_q H` (nv,) [1/rad]).

    The term's loop stands here and in :func:`potential_sum_of`: one inlined
    helper for both ran 2-6x slower (20,000 pairs: 250 us against 43, measured).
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


@njit
def potential_sum_of(d, grad_d, wk, lam, per_pair, pairs):  # noqa: ANN001, ANN201 - compiled
    """:func:`potential_sum` over the ascending indices ``pairs`` alone, every other pair beyond lambda [m].

    The same terms in the same order as the full sum, so the same H and
    gradient bit for bit (a test holds them equal); ``per_pair`` is zero elsewhere.
    """
    H = 0.0
    g = np.zeros(grad_d.shape[1])
    per_pair[:] = 0.0
    for p in pairs:
        ex = d[p] - lam
        if ex <= 0.0:
            per_pair[p] = wk[p] * ex * ex
            H += per_pair[p]
            for v in range(g.shape[0]):
                g[v] += 2.0 * wk[p] * ex * grad_d[p, v]
    return H, g
