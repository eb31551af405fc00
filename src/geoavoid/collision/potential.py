r"""The quadratic artificial-potential criterion of the paper (eq. 16).

Per (link, obstacle) pair with distance :math:`d` [m]:

.. math::

    H_i = \begin{cases} k_p (d_i - \lambda)^2 & d_i \le \lambda \\ 0 & d_i > \lambda \end{cases},
    \qquad H = \sum_i w_i H_i,
    \qquad \nabla_q H = \sum_{d_i \le \lambda} 2 w_i k_p (d_i - \lambda) \nabla_q d_i

with :math:`w_i` the weight of the pair's link (paper: 1.0 upper arm, 0.8
forearm, eq. 17b). ``threshold_on`` chooses whether :math:`d` is the surface
gap (eq. 16 as written) or the centre distance. Units: :math:`k_p` in
[m^-2] so that H is dimensionless; :math:`\nabla_q H` in [1/rad]. The
gradient is summed per link point from the pairs' witnesses
(:func:`potential_sum`), the one routine of the plain path and the fused steps.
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
        """The distance the criterion reads, and its gradient rows, per pair."""
        if self.threshold_on == "gap":
            return pairs.gap, pairs.gap_gradient
        return pairs.centre, pairs.centre_gradient

    def evaluate(self, pairs: PairDistances, weights: np.ndarray | None = None) -> PotentialValue:
        """H and its gradient from the pair distances and witnesses (:func:`potential_sum`).

        ``weights``: each pair's (the scenario's ``pair_weights``); default the ones given per pair.

        Raises:
            ModelError: If there is not one weight per pair.
        """
        d = pairs.gap if self.threshold_on == "gap" else pairs.centre
        w = self.weights if weights is None else weights
        if w is None or len(w) != len(d):
            got = "no weights per pair" if w is None else f"{len(w)} weights"
            raise ModelError(f"the potential has {got} for {len(d)} pairs; expected one per pair (a scenario derives "
                             "them from the link weights: evaluate(pairs, scenario.pair_weights))")  # fmt: skip
        per_pair = np.empty(len(d))
        witness = pairs.witness
        H, gradient = potential_sum(d, witness.rows, witness.table, witness.J_points,
                                    np.ascontiguousarray(w * self.kp), self.threshold, self.threshold_on == "centre",
                                    per_pair, np.arange(len(d)))  # fmt: skip
        return PotentialValue(H, gradient, per_pair, d <= self.threshold)


@njit
def potential_sum(d, witness, table, JP, wk, lam, use_centre, per_pair, pairs):  # noqa: ANN001, ANN201 - compiled
    r"""Eq. 16 summed over pairs, :math:`H = \sum_{d_i \le \lambda} w_i k_p (d_i - \lambda)^2`, and its gradient.

    ``d`` (P,) [m] (the gaps, or the centre distances with ``use_centre``),
    ``witness`` (P, 12) the pairs' witness rows and ``table`` (P, 6) their
    link points (:func:`~geoavoid.collision.pairs.evaluate_pairs`), ``JP``
    (K, 3, nv) [m/rad] the link points' Jacobians, ``wk`` (P,) =
    :math:`w_i k_p` [m^-2], ``lam`` [m]; writes :math:`w_i H_i` into
    ``per_pair`` (P,) at ``pairs`` and returns (H, :math:`\nabla_q H` (nv,) [1/rad]).
    ``pairs``: the ascending indices of the pairs summed, every other pair
    beyond lambda: all of them (``np.arange(P)``), or the broad phase's
    exact pairs, which give the same terms in the same order, so the same H
    and gradient bit for bit. ``per_pair`` is left as it was at the other
    pairs (a caller that reads it clears it first): the fused steps never read
    it, and clearing 20,000 entries took about 2 us a step. One index array
    either way: an optional one compiled the routine twice.

    The gradient is accumulated per link point, not per pair: with
    :math:`\nabla_q d_i = n_i^T (J_B(p_B) - J_A(p_A))` and :math:`J_A(p_A) =
    (1 - t_i) J_a + t_i J_b` (the pair's rows of
    :func:`~geoavoid.collision.pairs.evaluate_pairs`),

    .. math:: \nabla_q H = \sum_k f_k^T J_k, \qquad f_a \mathrel{-}= c_i (1 - t_i) n_i,\quad
              f_b \mathrel{-}= c_i t_i n_i, \qquad c_i = 2 w_i k_p (d_i - \lambda)

    (and :math:`+c_i (1 - u_i) n_i`, :math:`+c_i u_i n_i` at the other link's
    points of a self pair): one 3-vector per pair, one product by each point's
    Jacobian per step, where a sum of gradient rows costs two 3 x nv products a pair.
    """
    H = 0.0
    f = np.zeros(3 * JP.shape[0])  # f_k, flat: a 2-D array compiled slower (about 0.3 s)
    t_col = 8 if use_centre else 0
    n_col = 9 if use_centre else 5
    ci, cj = -1, -1  # A's points of the pairs summed in registers (the pairs are link-major): flushed into f
    ax = ay = az = bx = by = bz = 0.0
    for p in pairs:
        ex = d[p] - lam
        per_pair[p] = 0.0
        if ex <= 0.0:
            per_pair[p] = wk[p] * ex * ex
            H += per_pair[p]
            c = 2.0 * wk[p] * ex
            t = witness[p, t_col]
            nx, ny, nz = witness[p, n_col], witness[p, n_col + 1], witness[p, n_col + 2]
            i, j = 3 * table[p, 1], 3 * table[p, 2]
            if i != ci or j != cj:
                if ci >= 0:
                    f[ci] -= ax
                    f[ci + 1] -= ay
                    f[ci + 2] -= az
                    f[cj] -= bx
                    f[cj + 1] -= by
                    f[cj + 2] -= bz
                ci, cj = i, j
                ax = ay = az = bx = by = bz = 0.0
            a, b = c * (1.0 - t), c * t
            ax += a * nx
            ay += a * ny
            az += a * nz
            bx += b * nx
            by += b * ny
            bz += b * nz
            k = table[p, 3]
            if k >= 0:  # a self pair: B's points (loops here compiled faster, and self pairs are few)
                u = witness[p, 1]
                k, m = 3 * k, 3 * table[p, 4]
                a, b = c * (1.0 - u), c * u
                for x in range(3):
                    f[k + x] += a * witness[p, n_col + x]
                    f[m + x] += b * witness[p, n_col + x]
    if ci >= 0:  # the last run's sums, as in the loop (an inlined helper for both: 0.3 us slower a step, measured)
        f[ci] -= ax
        f[ci + 1] -= ay
        f[ci + 2] -= az
        f[cj] -= bx
        f[cj + 1] -= by
        f[cj + 2] -= bz
    g = np.zeros(JP.shape[2])
    for k in range(JP.shape[0]):
        for x in range(3):
            fx = f[3 * k + x]
            for v in range(g.shape[0]):
                g[v] += fx * JP[k, x, v]
    return H, g
