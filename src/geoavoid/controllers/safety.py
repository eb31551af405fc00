r"""The safety level of the QP modes: the distance rows and the joint box are never dropped.

When the rows :math:`G \dot q \le h` [m/s] and the box :math:`lb \le \dot q \le ub`
[rad/s] have no common solution, the step first solves the *least-violation*
problem of that level, in :math:`(\dot q, s)`, with the box kept hard:

.. math::

    \min_{\dot q, s}\ \sum_i w_i \big(s_i + \tfrac12 s_i^2\big) + \tfrac{\epsilon}{2} |\dot q|^2
    \quad \text{s.t.}\ G \dot q - s \le h,\ s \ge 0,\ lb \le \dot q \le ub

(s in [m/s]; :math:`w_i` = 1 per row: every pair's row counts the same;
:math:`\epsilon` = ``SPEED_WEIGHT`` makes it strictly convex and picks the
slowest of the least-violating commands). The linear term makes the penalty
exact: a row that can be met together with the others is met exactly (its
multiplier from the :math:`\epsilon` term stays below :math:`w_i`), not
traded against the speed; the quadratic term shares a violation that cannot be
avoided among the rows in conflict. Its slacks :math:`s^*` [m/s] say which rows
cannot be met and by how much. Then the tasks are solved in what remains: the same QP
(single task or cascade) with :math:`h + s^* + \text{MARGIN}`, which the
least-violation :math:`\dot q^*` satisfies, so it is feasible. A row that no
joint can change (both bodies fixed, a base capsule inside a fixed floor) gets
exactly its own violation and leaves every other row hard.

Only a solver error (the least-violation QP not solved) reaches the last
fallback, gradient projection; that fallback still keeps the box
(:func:`scale_into_box`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from ..solvers import SolveOutcome
from ..solvers.layout import UNBOUNDED, QPLayout, qp_layout

#: :math:`\epsilon` of the least-violation QP: weight of :math:`|\dot q|^2` [(m/s)^2 / (rad/s)^2].
SPEED_WEIGHT = 1e-6
#: Slack [m/s] added to the relaxed rows of the second QP, within which the least-violation
#: command (solved to the solver's tolerance) still meets them.
MARGIN = 1e-9
#: A row whose least-violation slack is at most this [m/s] is met.
VIOLATION_TOLERANCE = 1e-9


class LeastViolation(NamedTuple):
    """Outcome of the least-violation QP.

    Attributes:
        qdot: The least-violating command within the box (nv,) [rad/s], None when not solved.
        slack: Violation of each row (r,) [m/s], >= 0 (zeros when not solved).
        outcome: The solver's outcome.
    """

    qdot: np.ndarray | None
    slack: np.ndarray
    outcome: SolveOutcome


def least_violation_problem(
    G: np.ndarray, h: np.ndarray, lb: np.ndarray | None, ub: np.ndarray | None, weights: np.ndarray | None = None
) -> QPLayout:
    """The least-violation QP of the module docstring in :math:`x = (\\dot q, s)`."""
    r, nv = G.shape
    w = np.ones(r) if weights is None else np.asarray(weights, dtype=float)
    P = np.diag(np.concatenate([np.full(nv, SPEED_WEIGHT), w]))
    c = np.concatenate([np.zeros(nv), w])
    G_x = np.hstack([G, -np.eye(r)])
    lower = np.concatenate([np.full(nv, -UNBOUNDED) if lb is None else lb, np.zeros(r)])
    upper = np.concatenate([np.full(nv, UNBOUNDED) if ub is None else ub, np.full(r, UNBOUNDED)])
    return qp_layout(P, c, (lower, upper), (G_x, None, h))


def least_violation(
    G: np.ndarray,
    h: np.ndarray,
    lb: np.ndarray | None,
    ub: np.ndarray | None,
    solve: Callable[[QPLayout], SolveOutcome],
    weights: np.ndarray | None = None,
) -> LeastViolation:
    """Solve the least-violation QP with ``solve``; the slacks are recomputed from the command.

    :math:`s_i = \\max(0, G_i \\dot q^* - h_i)`: the violation the command really
    has, whatever the solver's tolerance on its own slack variables.
    """
    r, nv = G.shape
    outcome = solve(least_violation_problem(G, h, lb, ub, weights))
    if not outcome.found or outcome.x is None:
        return LeastViolation(None, np.zeros(r), outcome)
    qdot = into_box(np.asarray(outcome.x[:nv], dtype=float), lb, ub)
    slack = np.maximum(G @ qdot - h, 0.0)
    return LeastViolation(qdot, slack, outcome)


def into_box(qdot: np.ndarray, lb: np.ndarray | None, ub: np.ndarray | None) -> np.ndarray:
    """A command of the safety level clipped into the box: the box is hard, beyond a solver's tolerance too."""
    return qdot.copy() if lb is None or ub is None else np.clip(qdot, lb, ub)


def relaxed_bounds(h: np.ndarray, slack: np.ndarray) -> np.ndarray:
    """The rows' bounds for the tasks' QP: :math:`h + s^*` plus ``MARGIN`` where a row is violated."""
    return h + np.where(slack > VIOLATION_TOLERANCE, slack + MARGIN, MARGIN)


def violated_rows(slack: np.ndarray, names: tuple[str, ...]) -> tuple[tuple[str, float], ...]:
    """``(pair, violation [m/s])`` of each row violated beyond ``VIOLATION_TOLERANCE``, largest first."""
    order = np.argsort(-slack, kind="stable")
    return tuple((names[i], float(slack[i])) for i in order if slack[i] > VIOLATION_TOLERANCE)


def row_violations(
    G: np.ndarray, h: np.ndarray, qdot: np.ndarray, names: tuple[str, ...]
) -> tuple[tuple[str, float], ...]:
    """The rows ``qdot`` violates: :func:`violated_rows` of :math:`\\max(0, G \\dot q - h)`."""
    if not len(h):
        return ()
    return violated_rows(np.maximum(G @ qdot - h, 0.0), names)


def scale_into_box(qdot: np.ndarray, lb: np.ndarray | None, ub: np.ndarray | None) -> np.ndarray:
    r"""The command brought into the box :math:`[lb, ub]` [rad/s].

    Where the box holds 0, by one factor :math:`\alpha \in (0, 1]` for every
    joint (the direction is kept): :math:`\alpha = \min_i \min(1, ub_i/\dot q_i`
    for :math:`\dot q_i > ub_i`, :math:`lb_i/\dot q_i` for :math:`\dot q_i < lb_i)`.
    Where it does not (a joint outside its position limits must move back),
    each joint is clipped into its interval.
    """
    if lb is None or ub is None:
        return qdot
    if np.any(lb > 0.0) or np.any(ub < 0.0):
        return np.clip(qdot, lb, ub)
    alpha = 1.0
    for v, lo, hi in zip(qdot, lb, ub, strict=True):
        if v > hi:
            alpha = min(alpha, hi / v)
        elif v < lo:
            alpha = min(alpha, lo / v)
    return np.clip(alpha * qdot, lb, ub)  # the clip only removes rounding
