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

Each QP is built by one compiled routine (:func:`build_stage`) in daqp's own
layout (:class:`StageQP`: simple bounds, then two-sided rows and equalities),
and the null-space update is another (:func:`advance`); the solver backend
either hands the stage to daqp as it is or rewrites it as a
``qpsolvers.Problem`` for any other solver (:func:`to_problem`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import qpsolvers

from .._compiled import clock_seconds, njit, njit_inline
from ..daqp_c import solve_in_place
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
    """Orthonormal basis (n, n - rank) of the null space of M (m, n) (pivoted QR, :func:`_null_space_basis`)."""
    return _null_space_basis(np.ascontiguousarray(M, dtype=float), tolerance)


@njit
def _null_space_basis(M, tolerance):  # noqa: ANN001, ANN202 - compiled
    """Householder QR of M^T with column pivoting (rank revealing): the last n - rank columns of Q.

    A row of M is dependent when its pivot is below ``tolerance`` times the
    largest (and 1). Small dense loops: LAPACK's SVD costs about 20 us per call
    on these 12 x 18 matrices here, this about 2.
    """  # pragma: no cover - compiled
    m, n = M.shape
    if m == 0:
        return np.eye(n)
    A = np.ascontiguousarray(M.T).copy()  # (n, m): its columns are the rows of M
    Q = np.eye(n)
    norms = np.empty(m)
    for j in range(m):
        acc = 0.0
        for i in range(n):
            acc += A[i, j] * A[i, j]
        norms[j] = acc
    rank = 0
    top = -1.0
    v = np.empty(n)
    for k in range(min(m, n)):
        p = k  # the column of largest remaining norm
        for j in range(k + 1, m):
            if norms[j] > norms[p]:
                p = j
        if p != k:
            for i in range(n):
                A[i, k], A[i, p] = A[i, p], A[i, k]
            norms[k], norms[p] = norms[p], norms[k]
        alpha = 0.0
        for i in range(k, n):
            alpha += A[i, k] * A[i, k]
        alpha = np.sqrt(alpha)
        if top < 0.0:
            top = max(alpha, 1.0)
        if alpha <= tolerance * top:
            break
        rank += 1
        sign = 1.0 if A[k, k] >= 0.0 else -1.0
        for i in range(n):
            v[i] = A[i, k] if i >= k else 0.0
        v[k] += sign * alpha
        vv = 0.0
        for i in range(k, n):
            vv += v[i] * v[i]
        if vv == 0.0:
            continue
        for j in range(k, m):  # A <- (I - 2 v v^T / vv) A
            d = 0.0
            for i in range(k, n):
                d += v[i] * A[i, j]
            d *= 2.0 / vv
            for i in range(k, n):
                A[i, j] -= d * v[i]
        for r in range(n):  # Q <- Q (I - 2 v v^T / vv)
            d = 0.0
            for i in range(k, n):
                d += Q[r, i] * v[i]
            d *= 2.0 / vv
            for i in range(k, n):
                Q[r, i] -= d * v[i]
        for j in range(k + 1, m):  # the remaining norms, below row k
            acc = 0.0
            for i in range(k + 1, n):
                acc += A[i, j] * A[i, j]
            norms[j] = acc
    return np.ascontiguousarray(Q[:, rank:])


class StageQP(NamedTuple):
    """One QP of the cascade in daqp's layout, in z (n variables).

    :math:`\\min \\tfrac12 z^T H z + f^T z` s.t. ``blower[:ms] <= z[:ms] <=
    bupper[:ms]`` (simple bounds), and for each row i of A,
    ``blower[ms+i] <= A_i z <= bupper[ms+i]`` (``sense`` 0) or
    ``A_i z = bupper[ms+i]`` (``sense`` 5). Bounds beyond ``UNBOUNDED`` mean none.
    """

    H: np.ndarray
    f: np.ndarray
    A: np.ndarray
    bupper: np.ndarray
    blower: np.ndarray
    sense: np.ndarray
    ms: int


@njit_inline
def _vanishes(row, tolerance):  # noqa: ANN001, ANN202 - compiled
    """Whether every entry of ``row`` is within ``tolerance`` of 0 (a row the levels above fixed)."""
    for value in row:
        if abs(value) > tolerance:
            return False
    return True


@njit
def build_stage(A_s, b_s, A_e, b_e, final, w, linear, G, h, lb, ub, x0, N, identity, regularization, margin,
                tolerance):  # fmt: skip  # noqa: ANN001, ANN201 - compiled
    """The QP of one stage (module docstring), in z; returns (H, f, A, bupper, blower, sense, ms).

    ``A_s, b_s``: soft rows of the cost (the level's, or relaxed hard rows in
    the final QP); ``A_e, b_e``: equalities; ``final``: the cost is
    :math:`\\tfrac12 q^T W q + linear^T q` (W = diag(w)) plus the soft rows;
    ``lb, ub`` of length 0: no box. After the first solve (not ``identity``)
    the rows and bounds are relaxed to keep z = 0 feasible (plus ``margin``)
    and rows that vanish in z are dropped.
    """  # pragma: no cover - compiled
    nv, r = N.shape
    AN = A_s @ N
    H = AN.T @ AN
    f = AN.T @ (A_s @ x0 - b_s)
    if final:
        for i in range(r):
            for j in range(r):
                acc = 0.0
                for v in range(nv):
                    acc += N[v, i] * w[v] * N[v, j]
                H[i, j] += acc
            acc = 0.0
            for v in range(nv):
                acc += N[v, i] * (w[v] * x0[v] + linear[v])
            f[i] += acc
    else:
        top = 1.0
        for i in range(r):
            top = max(top, H[i, i])
        for i in range(r):
            H[i, i] += regularization * top
    has_box = len(lb) == nv
    n_box = nv if has_box else 0
    rows = np.empty((n_box + G.shape[0] + A_e.shape[0], r))
    bu = np.empty(rows.shape[0])
    bl = np.empty(rows.shape[0])
    sense = np.zeros(rows.shape[0], dtype=np.int32)
    m = 0
    ms = 0
    if has_box and identity:  # simple bounds on z = qdot
        for v in range(nv):
            bu[m], bl[m] = ub[v], lb[v]
            m += 1
        ms = nv
    elif has_box:
        for v in range(nv):
            if _vanishes(N[v], tolerance):
                continue
            rows[m - ms] = N[v]
            hi = ub[v] - x0[v]
            lo = lb[v] - x0[v]
            bu[m] = max(hi, 0.0) + margin if ub[v] < UNBOUNDED else 1e30
            bl[m] = min(lo, 0.0) - margin if lb[v] > -UNBOUNDED else -1e30
            m += 1
    GN = G @ N
    Gx = G @ x0
    for p in range(G.shape[0]):
        if not identity and _vanishes(GN[p], tolerance):
            continue
        rows[m - ms] = GN[p]
        bu[m] = h[p] - Gx[p] if identity else max(h[p] - Gx[p], 0.0) + margin
        bl[m] = -1e30
        m += 1
    EN = A_e @ N
    Ex = A_e @ x0
    for e in range(A_e.shape[0]):
        rows[m - ms] = EN[e]
        bu[m] = b_e[e] - Ex[e]
        bl[m] = bu[m]
        sense[m] = 5
        m += 1
    return H, f, np.ascontiguousarray(rows[: m - ms]), bu[:m].copy(), bl[:m].copy(), sense[:m].copy(), ms


@njit
def advance(x0, N, z, fixed, tolerance):  # noqa: ANN001, ANN201 - compiled
    """:math:`x_0 + N z` and N times a basis of the null space of ``fixed`` N (the rows this stage fixed)."""
    x = x0 + N @ z
    return x, np.ascontiguousarray(N @ _null_space_basis(np.ascontiguousarray(fixed @ N), tolerance))


def to_problem(stage: StageQP) -> qpsolvers.Problem:
    """The stage as a ``qpsolvers.Problem``: bounds, one-sided rows for each finite side, equalities."""
    ms = stage.ms
    lb = stage.blower[:ms] if ms else None
    ub = stage.bupper[:ms] if ms else None
    A, bu, bl, sense = stage.A, stage.bupper[ms:], stage.blower[ms:], stage.sense[ms:]
    ineq = sense == 0
    upper = ineq & (bu < UNBOUNDED)
    lower = ineq & (bl > -UNBOUNDED)
    G = np.vstack([A[upper], -A[lower]]) if (upper.any() or lower.any()) else None
    h = np.concatenate([bu[upper], -bl[lower]]) if G is not None else None
    eq = sense == 5
    A_eq = A[eq] if eq.any() else None
    b_eq = bu[eq] if eq.any() else None
    return qpsolvers.Problem(stage.H, stage.f, G, h, A_eq, b_eq, lb, ub)


def solve_cascade(
    levels,  # noqa: ANN001 - Sequence[geoavoid.tasks.Level]
    W: np.ndarray,
    linear: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    lb: np.ndarray | None,
    ub: np.ndarray | None,
    solve: Callable[[StageQP, int], SolveOutcome],
    relax_weight: float | None = None,
) -> CascadeResult:
    """Solve the cascade of the module docstring.

    Args:
        levels: The stack's levels, highest first.
        W: Cost matrix of the final QP (nv, nv), diagonal.
        linear: Linear term of the final QP, :math:`k \\nabla H` (nv,).
        G: Distance rows, :math:`G \\dot q \\le h` (r, nv).
        h: Their bounds (r,) [m/s].
        lb: Lower joint box (nv,) [rad/s], or None.
        ub: Upper joint box (nv,) [rad/s], or None.
        solve: Solves a :class:`StageQP`; its second argument is the priority
            of the stage's level, 0 for the final QP (a level's QP is positive
            semi-definite up to ``REGULARIZATION``: a solver may want its own
            proximal option there).
        relax_weight: When set, a QP that fails with hard rows is solved again
            with them as soft rows of this weight (``relaxed``).
    """
    nv = W.shape[0]
    w = np.ascontiguousarray(np.diag(W), dtype=float)
    linear = np.ascontiguousarray(linear, dtype=float)
    G = np.ascontiguousarray(G, dtype=float).reshape(-1, nv)
    h = np.ascontiguousarray(h, dtype=float)
    no_box = np.zeros(0)
    lb_c = no_box if lb is None else np.ascontiguousarray(lb, dtype=float)
    ub_c = no_box if ub is None else np.ascontiguousarray(ub, dtype=float)
    x0 = np.zeros(nv)
    N = np.eye(nv)
    identity = True
    none_rows = np.zeros((0, nv))
    pending_A: list[np.ndarray] = []
    pending_b: list[np.ndarray] = []
    times: list[float] = []
    iterations = 0
    relaxed = False
    skipped: list[int] = []
    messages: list[str] = []
    stages = []
    for lv in levels:
        if lv.hard.any():
            stages.append((lv.priority, lv.J[~lv.hard], lv.xdot[~lv.hard], lv.J[lv.hard], lv.xdot[lv.hard]))
        else:  # no hard row: no copies
            stages.append((lv.priority, lv.J, lv.xdot, none_rows, np.zeros(0)))
    stages.append((0, None, None, none_rows, np.zeros(0)))  # the final QP
    for priority, A_s, b_s, A_h, b_h in stages:
        if len(b_h):
            pending_A.append(A_h)
            pending_b.append(b_h)
        if A_s is not None and not len(b_s):
            continue  # hard rows only: they go on to the next QP
        final = A_s is None
        A_eq = np.ascontiguousarray(np.vstack(pending_A)) if pending_A else none_rows
        b_eq = np.concatenate(pending_b) if pending_b else np.zeros(0)
        A_cost = none_rows if final else np.ascontiguousarray(A_s)
        b_cost = np.zeros(0) if final else np.ascontiguousarray(b_s)
        for attempt in (0, 1):
            stage = StageQP(*build_stage(A_cost, b_cost, A_eq, b_eq, final, w, linear, G, h, lb_c, ub_c, x0, N,
                                         identity, REGULARIZATION, MARGIN, RANK_TOLERANCE))  # fmt: skip
            outcome = solve(stage, priority)
            times.append(outcome.solve_time)
            if outcome.iterations >= 0 and iterations >= 0:
                iterations += outcome.iterations
            else:
                iterations = -1
            if outcome.found:
                break
            if attempt == 0 and relax_weight is not None and len(b_eq):
                scale = np.sqrt(relax_weight)
                A_cost = np.ascontiguousarray(np.vstack([A_cost, scale * A_eq]))
                b_cost = np.concatenate([b_cost, scale * b_eq])
                A_eq, b_eq = none_rows, np.zeros(0)
                relaxed = True
                continue
            if not identity and not len(b_eq):  # z = 0 is feasible: keep the levels above, skip this one
                break
            return CascadeResult(None, tuple(times), iterations, priority, outcome.message, relaxed)
        if not outcome.found:
            skipped.append(priority)
            messages.append(f"{'the final QP' if final else f'the QP of level {priority}'}: {outcome.message}")
            if final:
                break
            z = np.zeros(N.shape[1])
        else:
            z = np.ascontiguousarray(outcome.x[: N.shape[1]])
        if final:
            x0 = x0 + N @ z
            break
        x0, N = advance(x0, N, z, np.ascontiguousarray(np.vstack([A_eq, A_cost])), RANK_TOLERANCE)
        identity = False
        pending_A.clear()
        pending_b.clear()
        if N.shape[1] == 0:
            break  # nothing left to move: the later levels and the potential cannot act
    return CascadeResult(x0, tuple(times), iterations, None, "; ".join(messages), relaxed, tuple(skipped))


@njit
def _level_rows(J, x, row_weight, row_hard, a, b, hard):  # noqa: ANN001, ANN202 - compiled
    """The weighted rows ``a:b`` of the stack that are hard (``hard``) or soft: (rows (k, nv), values (k,))."""
    k = 0
    for i in range(a, b):
        if row_hard[i] == hard:
            k += 1
    A = np.empty((k, J.shape[1]))
    v = np.empty(k)
    k = 0
    for i in range(a, b):
        if row_hard[i] == hard:
            w = row_weight[i]
            for j in range(J.shape[1]):
                A[k, j] = w * J[i, j]
            v[k] = w * x[i]
            k += 1
    return A, v


@njit
def cascade_on_daqp(J, x, level_rows, row_weight, row_hard, w, linear, G, h, lb, ub, qp, eps_prox, clock):  # noqa: ANN001, ANN201
    r"""The cascade of :func:`solve_cascade`, compiled, each QP solved by daqp's C entry point.

    The same stages in the same order, from the same routines
    (:func:`build_stage`, :func:`advance`), on the stack's buffers: rows
    ``level_rows[i]:level_rows[i+1]`` of J (M, nv) and x (M,) are level i,
    scaled by ``row_weight``, ``row_hard`` marks the hard rows. ``qp`` is
    :attr:`geoavoid.daqp_c.DenseQP.handle` (buffers of nv variables and at
    least nv + len(h) + M constraints); ``eps_prox`` is daqp's for the level
    QPs and for the final QP; ``clock``: :func:`~geoavoid._compiled.monotonic_clock`.
    There is no failure policy: a QP that daqp does not solve ends the
    cascade with status 1 (the caller hands the step to :func:`solve_cascade`).

    Returns:
        ``(qdot (nv,), status, solve times [s] per QP solved, iterations summed)``.
    """  # pragma: no cover - compiled
    nv = J.shape[1]
    x0 = np.zeros(nv)
    N = np.eye(nv)
    identity = True
    n_levels = len(level_rows) - 1
    times = np.empty(n_levels + 1)
    solved = 0
    iterations = 0
    A_eq = np.zeros((0, nv))
    b_eq = np.zeros(0)
    H_buf, f_buf, A_buf, bu_buf, bl_buf, sense_buf, x_buf = qp[4], qp[5], qp[6], qp[7], qp[8], qp[9], qp[10]
    for level in range(n_levels + 1):
        final = level == n_levels
        if final:
            A_cost, b_cost = np.zeros((0, nv)), np.zeros(0)
        else:
            a, b = level_rows[level], level_rows[level + 1]
            A_hard, b_hard = _level_rows(J, x, row_weight, row_hard, a, b, True)
            if len(b_hard):
                A_eq = np.vstack((A_eq, A_hard))
                b_eq = np.concatenate((b_eq, b_hard))
            A_cost, b_cost = _level_rows(J, x, row_weight, row_hard, a, b, False)
            if not len(b_cost):
                continue  # hard rows only: they go on to the next QP
        Hs, fs, As, bus, bls, senses, ms = build_stage(
            A_cost, b_cost, A_eq, b_eq, final, w, linear, G, h, lb, ub, x0, N, identity, REGULARIZATION, MARGIN,
            RANK_TOLERANCE,
        )  # fmt: skip
        n = N.shape[1]
        m = len(bus)
        for i in range(n):
            f_buf[i] = fs[i]
            for j in range(n):
                H_buf[i * n + j] = Hs[i, j]
        for i in range(m - ms):
            for j in range(n):
                A_buf[i * n + j] = As[i, j]
        for i in range(m):
            bu_buf[i], bl_buf[i], sense_buf[i] = bus[i], bls[i], senses[i]
        start = clock_seconds(clock)
        exitflag, it = solve_in_place(qp, n, m, ms, eps_prox[0] if not final else eps_prox[1])
        times[solved] = clock_seconds(clock) - start
        solved += 1
        iterations += it
        z = x_buf[:n].copy()
        if exitflag <= 0 or not np.all(np.isfinite(z)):
            return x0, 1, times[:solved], iterations
        if final:
            x0 = x0 + N @ z
            break
        x0, N = advance(x0, N, z, np.ascontiguousarray(np.vstack((A_eq, A_cost))), RANK_TOLERANCE)
        identity = False
        A_eq = np.zeros((0, nv))
        b_eq = np.zeros(0)
        if N.shape[1] == 0:
            break  # nothing left to move: the later levels and the potential cannot act
    return x0, 0, times[:solved], iterations
