r"""A task stack as a cascade of QPs (Kanoun, Lamiraux and Wieber 2011).

Level by level, each QP keeps the optimum of the levels above exactly. After a
level is solved at :math:`\dot q^*`, every later QP is written in
:math:`\dot q = \dot q^* + N z`, with N an orthonormal basis of the null space
of the rows the levels above fixed (their hard rows, and their soft rows at the
values :math:`A \dot q^*` they reached: the set of optima of a least-squares
level is exactly that). Each QP in z:

.. math::

    \min_z\ \tfrac12 |A_s(\dot q^* + N z) - b_s|^2 + \tfrac{\epsilon}{2} |z|^2
    \quad \text{s.t.}\ A_h(\dot q^* + N z) = b_h,\ G(\dot q^* + N z) \le h,\ lb \le \dot q^* + N z \le ub

with the level's soft rows :math:`(A_s, b_s)` (weighted, see
:mod:`geoavoid.tasks.stack`), its hard rows :math:`(A_h, b_h)`, the distance
rows and the joint box in every level. A level of hard rows only is passed on
as equalities to the next QP. The last QP is the step of :mod:`.qp`:
:math:`\min \tfrac12 \dot q^T W \dot q + k \nabla H^T \dot q`. With one hard
level this is one QP, the same as the single-task QP (no N, no z).

``epsilon`` = ``REGULARIZATION`` keeps each level strictly convex in name (a
level usually fixes fewer rows than there are joints); that is not enough for
daqp, which the QP controller then runs with its proximal-point option
``eps_prox`` (exact for semi-definite costs) on the level QPs. After the first solve,
:math:`z = 0` (the solution of the levels above) stays feasible: a row or bound
it meets only within the solver's tolerance is not tightened below it, and
every row and bound gets a slack of ``MARGIN`` = 1e-10 (z = 0 sits on several
rows at once, a degenerate vertex that quadprog refuses). So a QP that fails
after the first solve, with no new hard rows, costs only its own level: the
step keeps the solution of the levels above (``skipped``; the controller's
status ``level_skipped``, with the solver's reason).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import qpsolvers

from ..solvers import SolveOutcome
from .rows import UNBOUNDED

#: :math:`\epsilon` of the level QPs, relative to the largest diagonal entry of the level's cost.
REGULARIZATION = 1e-9
#: Slack [m/s, rad/s] added to every row and bound after the first solve: z = 0 sits on
#: several of them at once, a degenerate vertex that active-set solvers (quadprog) refuse.
MARGIN = 1e-10
#: Relative singular-value tolerance of the null-space bases.
RANK_TOLERANCE = 1e-9


class CascadeResult(NamedTuple):
    """Outcome of one cascade.

    Attributes:
        qdot: Joint velocity [rad/s], None when a QP failed.
        level_solve_times: Solve time [s] of each QP solved.
        iterations: Solver iterations summed over the QPs (-1 when not reported).
        failed: Priority of the level whose QP failed (0: the final QP), None on success.
        message: The solver's status of the failure ("" on success).
        relaxed: Whether hard rows were made soft (weight ``rho``) to get here.
        skipped: Priorities of the levels whose QP failed after a first solve
            (0: the final QP); the step keeps the solution of the levels above
            them (z = 0, feasible by construction), so the step still succeeds.
    """

    qdot: np.ndarray | None
    level_solve_times: tuple[float, ...]
    iterations: int
    failed: int | None
    message: str
    relaxed: bool
    skipped: tuple[int, ...] = ()


def null_space_basis(M: np.ndarray, tolerance: float = RANK_TOLERANCE) -> np.ndarray:
    """Orthonormal basis (n, n - rank) of the null space of M (m, n), by SVD."""
    if M.shape[0] == 0:
        return np.eye(M.shape[1])
    _, sigma, Vt = np.linalg.svd(M)
    rank = int(np.sum(sigma > tolerance * max(1.0, float(sigma[0]) if len(sigma) else 1.0)))
    return Vt[rank:].T.copy()


def _inequalities(G: np.ndarray, h: np.ndarray, lb, ub, x0: np.ndarray, N: np.ndarray, identity: bool):
    """Rows :math:`G(x_0 + N z) \\le h` and the box on :math:`x_0 + N z`, in z (box as bounds when N = I, x_0 = 0)."""
    Gz = G @ N if len(h) else None
    hz = h - G @ x0 if len(h) else None
    if hz is not None and not identity:
        hz = np.maximum(hz, 0.0) + MARGIN  # x0 meets the rows within the solver's tolerance: keep z = 0 feasible
    if lb is None:
        return Gz, hz, None, None
    if identity:
        return Gz, hz, lb, ub
    rows, rhs = [], []
    finite_u, finite_l = ub < UNBOUNDED, lb > -UNBOUNDED
    if finite_u.any():
        rows.append(N[finite_u])
        rhs.append(np.maximum(ub[finite_u] - x0[finite_u], 0.0) + MARGIN)
    if finite_l.any():
        rows.append(-N[finite_l])
        rhs.append(np.maximum(x0[finite_l] - lb[finite_l], 0.0) + MARGIN)
    if Gz is not None:
        rows.append(Gz)
        rhs.append(hz)
    if not rows:
        return None, None, None, None
    Gz, hz = np.vstack(rows), np.concatenate(rhs)
    keep = np.abs(Gz).max(axis=1) > RANK_TOLERANCE  # a row the levels above fixed: 0 <= rhs holds, and
    if not keep.any():  # some solvers (quadprog) fail on zero rows
        return None, None, None, None
    return Gz[keep], hz[keep], None, None


def solve_cascade(
    levels,  # noqa: ANN001 - Sequence[geoavoid.tasks.Level]
    W: np.ndarray,
    linear: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    lb: np.ndarray | None,
    ub: np.ndarray | None,
    solve: Callable[[qpsolvers.Problem, bool], SolveOutcome],
    relax_weight: float | None = None,
) -> CascadeResult:
    """Solve the cascade of the module docstring.

    Args:
        levels: The stack's levels, highest first.
        W: Cost matrix of the final QP (nv, nv).
        linear: Linear term of the final QP, :math:`k \\nabla H` (nv,).
        G: Distance rows, :math:`G \\dot q \\le h` (r, nv).
        h: Their bounds (r,) [m/s].
        lb: Lower joint box (nv,) [rad/s], or None.
        ub: Upper joint box (nv,) [rad/s], or None.
        solve: Solves a ``qpsolvers.Problem``; its second argument says whether
            the problem is a level's (positive semi-definite up to
            ``REGULARIZATION``: a solver may want its own proximal option) or the final one.
        relax_weight: When set, a QP that fails with hard rows is solved again
            with them as soft rows of this weight (``relaxed``).
    """
    nv = W.shape[0]
    x0 = np.zeros(nv)
    N = np.eye(nv)
    identity = True
    pending_A: list[np.ndarray] = []
    pending_b: list[np.ndarray] = []
    times: list[float] = []
    iterations = 0
    relaxed = False
    skipped: list[int] = []
    messages: list[str] = []
    stages = [(lv.priority, lv.J[~lv.hard], lv.xdot[~lv.hard], lv.J[lv.hard], lv.xdot[lv.hard]) for lv in levels]
    stages.append((0, None, None, np.zeros((0, nv)), np.zeros(0)))  # the final QP
    for priority, A_s, b_s, A_h, b_h in stages:
        if len(b_h):
            pending_A.append(A_h)
            pending_b.append(b_h)
        if A_s is not None and not len(b_s):
            continue  # hard rows only: they go on to the next QP
        A_eq = np.vstack(pending_A) if pending_A else np.zeros((0, nv))
        b_eq = np.concatenate(pending_b) if pending_b else np.zeros(0)
        soft_extra = (np.zeros((0, nv)), np.zeros(0))
        for attempt in (0, 1):
            A_cost = np.vstack([A_s, soft_extra[0]]) if A_s is not None else soft_extra[0]
            b_cost = np.concatenate([b_s, soft_extra[1]]) if A_s is not None else soft_extra[1]
            AN = A_cost @ N
            if A_s is None:  # the final QP, plus any relaxed rows
                P = N.T @ W @ N + AN.T @ AN
                q = N.T @ (W @ x0 + linear) + AN.T @ (A_cost @ x0 - b_cost)
            else:
                P = AN.T @ AN
                P = P + REGULARIZATION * max(1.0, float(np.max(np.diag(P)))) * np.eye(N.shape[1])
                q = AN.T @ (A_cost @ x0 - b_cost)
            Gz, hz, lbz, ubz = _inequalities(G, h, lb, ub, x0, N, identity)
            Aeq = A_eq @ N if len(b_eq) else None
            beq = b_eq - A_eq @ x0 if len(b_eq) else None
            outcome = solve(qpsolvers.Problem(P, q, Gz, hz, Aeq, beq, lbz, ubz), A_s is not None)
            times.append(outcome.solve_time)
            if outcome.iterations >= 0 and iterations >= 0:
                iterations += outcome.iterations
            else:
                iterations = -1
            if outcome.found:
                break
            if attempt == 0 and relax_weight is not None and len(b_eq):
                soft_extra = (np.sqrt(relax_weight) * A_eq, np.sqrt(relax_weight) * b_eq)
                A_eq, b_eq = np.zeros((0, nv)), np.zeros(0)
                relaxed = True
                continue
            if not identity and not len(b_eq):  # z = 0 is feasible: keep the levels above, skip this one
                break
            return CascadeResult(None, tuple(times), iterations, priority, outcome.message, relaxed)
        if not outcome.found:
            skipped.append(priority)
            messages.append(f"{'the final QP' if priority == 0 else f'the QP of level {priority}'}: {outcome.message}")
            if priority == 0:
                break
            z = np.zeros(N.shape[1])
        else:
            z = outcome.x
        x0 = x0 + N @ z
        if priority == 0:
            break
        fixed = np.vstack([A_eq, A_cost]) @ N
        N = N @ null_space_basis(fixed)
        identity = False
        pending_A.clear()
        pending_b.clear()
        if N.shape[1] == 0:
            break  # nothing left to move: the later levels and the potential cannot act
    return CascadeResult(x0, tuple(times), iterations, None, "; ".join(messages), relaxed, tuple(skipped))
