r"""The cascade's state: one stage after another, with the failure policy, written once.

Both drivers of :mod:`.cascade` walk the same state (:func:`solve_cascade` in
Python for any back end, :func:`cascade_on_daqp` compiled on daqp's C entry
point): :func:`next_stage` moves to the next level that has rows in the cost
(a level of hard rows only passes them on as equalities), :func:`stage_qp`
builds its QP in z, and :func:`accept` takes the solver's answer and says what
comes next. The policy lives in :func:`accept`:

* solved: :math:`x_0 \leftarrow x_0 + N z`, N shrinks to the null space of the
  rows this stage fixed (:func:`advance`); ``NEXT``;
* failed with equalities and a relax weight :math:`\rho`, at the first
  attempt: the equalities become soft rows of weight :math:`\rho` in the cost
  and the stage is solved again (``AGAIN``; the cascade is ``relaxed``);
* failed after a first solve with no equalities: z = 0 is feasible by
  construction (see :mod:`.cascade`), so the level is kept at the levels above
  (``SKIPPED``);
* else the cascade fails (``FAILED``; the controller's ``on_failure`` goes on).

The state is a tuple of arrays that the compiled routines update in place
(:func:`new_state`): numba caches plain functions, not classes.
"""

from __future__ import annotations

import numpy as np

from .._compiled import njit, njit_inline
from ..solvers.layout import UNBOUNDED

#: :math:`\epsilon` of the level QPs, relative to the largest diagonal entry of the level's cost.
REGULARIZATION = 1e-9
#: Slack [m/s, rad/s] added to every row and bound after the first solve: z = 0 sits on
#: several of them at once, a degenerate vertex that active-set solvers (quadprog) refuse.
MARGIN = 1e-10
#: Relative singular-value tolerance of the null-space bases.
RANK_TOLERANCE = 1e-9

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

@njit_inline
def _copy(source, target):  # noqa: ANN001, ANN202 - compiled
    """Copy ``source`` into the first entries of ``target`` (1-D), by a loop.

    numba's slice assignment compiles a shape check and its error message,
    about 4 s of every cold compile of a stack scene.
    """
    for i in range(len(source)):
        target[i] = source[i]


@njit_inline
def _vanishes(row, tolerance):  # noqa: ANN001, ANN202 - compiled
    """Whether every entry of ``row`` is within ``tolerance`` of 0 (a row the levels above fixed)."""
    for value in row:
        if abs(value) > tolerance:
            return False
    return True


@njit_inline
def _row_in_z(a, N, identity, out):  # noqa: ANN001, ANN202 - compiled
    """The row ``a`` (nv,) in z, ``out`` (r,) = a N for N (nv, r) (``identity``: N = I, out = a)."""
    if identity:
        for j in range(len(a)):
            out[j] = a[j]
        return
    for j in range(N.shape[1]):
        out[j] = 0.0
    for v in range(N.shape[0]):
        av = a[v]
        for j in range(N.shape[1]):
            out[j] += av * N[v, j]


@njit_inline
def _dot(a, x):  # noqa: ANN001, ANN202 - compiled
    """The dot product a . x, summed in order from 0."""
    acc = 0.0
    for v in range(len(a)):
        acc += a[v] * x[v]
    return acc


@njit
def build_stage(A_s, b_s, A_e, b_e, final, w, linear, G, h, lb, ub, x0, N, identity, regularization, margin,
                tolerance, H, f, A, bupper, blower, sense):  # fmt: skip  # noqa: ANN001, ANN201 - compiled
    """The QP of one stage (module docstring), in z (r = N.shape[1] variables), into flat buffers; returns (m, ms).

    ``A_s, b_s``: soft rows of the cost (the level's, or relaxed hard rows in
    the final QP); ``A_e, b_e``: equalities; ``final``: the cost is
    :math:`\\tfrac12 q^T W q + linear^T q` (W = diag(w)) plus the soft rows;
    ``lb, ub`` of length 0: no box. After the first solve (not ``identity``)
    the rows and bounds are relaxed to keep z = 0 feasible (plus ``margin``)
    and rows that vanish in z are dropped.

    Written in daqp's layout (:class:`~geoavoid.solvers.layout.QPLayout`): H
    (r r, row-major), f (r,), the m - ms rows of A (row-major, r columns), and
    ``bupper``, ``blower``, ``sense`` (m,), the ms simple bounds first. The
    compiled driver passes daqp's own buffers, so a stage is built where daqp
    reads it; the Python driver passes buffers it sized by
    :func:`stage_capacity`.
    """  # pragma: no cover - compiled
    nv, r = N.shape
    # The soft rows' normal equations: (A_s N)^T (A_s N), (A_s N)^T (A_s x0 - b_s).
    for i in range(r * r):
        H[i] = 0.0
    for i in range(r):
        f[i] = 0.0
    row = np.empty(r)
    for p in range(A_s.shape[0]):
        _row_in_z(A_s[p], N, identity, row)
        y = _dot(A_s[p], x0) - b_s[p]
        for i in range(r):
            a = row[i]
            f[i] += a * y
            for j in range(r):
                H[i * r + j] += a * row[j]
    if final and identity:  # N = I: W and W x0 + linear as they are (N^T W N sums zeros and w_i: the same values)
        for i in range(r):
            H[i * r + i] += w[i]
            f[i] += w[i] * x0[i] + linear[i]
    elif final:
        for i in range(r):
            for j in range(r):
                acc = 0.0
                for v in range(nv):
                    acc += N[v, i] * w[v] * N[v, j]
                H[i * r + j] += acc
            acc = 0.0
            for v in range(nv):
                acc += N[v, i] * (w[v] * x0[v] + linear[v])
            f[i] += acc
    else:
        top = 1.0
        for i in range(r):
            top = max(top, H[i * r + i])
        for i in range(r):
            H[i * r + i] += regularization * top
    has_box = len(lb) == nv
    m = 0
    ms = 0
    if has_box and identity:  # simple bounds on z = qdot
        for v in range(nv):
            bupper[m], blower[m], sense[m] = ub[v], lb[v], 0
            m += 1
        ms = nv
    elif has_box:
        for v in range(nv):
            if _vanishes(N[v], tolerance):
                continue
            for j in range(r):
                A[(m - ms) * r + j] = N[v, j]
            hi = ub[v] - x0[v]
            lo = lb[v] - x0[v]
            bupper[m] = max(hi, 0.0) + margin if ub[v] < UNBOUNDED else 1e30
            blower[m] = min(lo, 0.0) - margin if lb[v] > -UNBOUNDED else -1e30
            sense[m] = 0
            m += 1
    for p in range(G.shape[0]):
        _row_in_z(G[p], N, identity, row)
        if not identity and _vanishes(row, tolerance):
            continue
        for j in range(r):
            A[(m - ms) * r + j] = row[j]
        gx = _dot(G[p], x0)
        bupper[m] = h[p] - gx if identity else max(h[p] - gx, 0.0) + margin
        blower[m] = -1e30
        sense[m] = 0
        m += 1
    for e in range(A_e.shape[0]):
        _row_in_z(A_e[e], N, identity, row)
        for j in range(r):
            A[(m - ms) * r + j] = row[j]
        bupper[m] = b_e[e] - _dot(A_e[e], x0)
        blower[m] = bupper[m]
        sense[m] = 5
        m += 1
    return m, ms


@njit
def advance(x0, N, z, fixed, tolerance):  # noqa: ANN001, ANN201 - compiled
    """:math:`x_0 + N z` and N times a basis of the null space of ``fixed`` N (the rows this stage fixed)."""
    x = x0 + N @ z
    return x, np.ascontiguousarray(N @ _null_space_basis(np.ascontiguousarray(fixed @ N), tolerance))



#: What :func:`accept` answers.
NEXT, AGAIN, SKIPPED, FAILED, DONE = 0, 1, 2, 3, 4
# The integer fields of the state: the next level, z = qdot (no N yet), relaxed, the counts of
# equalities and cost rows, the rank r of N, the stage's priority (0: the final QP), whether it
# is the final QP, its attempt, whether the cascade is over, the skipped levels; the joints and
# task rows it was made for. The skipped levels' priorities follow them.
(_LEVEL, _IDENTITY, _RELAXED, _N_EQ, _N_COST, _RANK, _PRIORITY, _FINAL, _ATTEMPT, _OVER, _N_SKIPPED, _NV,
 _ROWS) = range(13)  # fmt: skip
_FIELDS = 13
#: Where the drivers read the current stage's priority and whether the cascade relaxed, in ``state[0]``.
PRIORITY_FIELD, RELAXED_FIELD = _PRIORITY, _RELAXED


@njit
def new_state(nv, n_rows, n_levels):  # noqa: ANN001, ANN201 - compiled
    """The state of a cascade of ``n_levels`` levels over ``n_rows`` task rows and ``nv`` joints: (ints, floats).

    ``ints``: the fields above, then the skipped priorities (n_levels + 1,);
    ``floats``: x0 (nv,), N (nv nv; its first nv r entries are N (nv, r),
    row-major), the equalities (n_rows, nv) and their values (n_rows,), the
    cost rows and their values (:func:`_parts` gives the views). Two arrays:
    each compiled call takes every array of its arguments (about 20 ns each).
    """  # pragma: no cover - compiled
    ints = np.zeros(_FIELDS + n_levels + 1, dtype=np.int64)
    ints[_IDENTITY] = 1
    ints[_RANK] = nv
    ints[_NV] = nv
    ints[_ROWS] = n_rows
    floats = np.empty(nv + nv * nv + 2 * n_rows * (nv + 1))
    for v in range(nv):
        floats[v] = 0.0
    for i in range(nv * nv):
        floats[nv + i] = 0.0
    for v in range(nv):
        floats[nv + v * nv + v] = 1.0
    return ints, floats


@njit_inline
def _parts(state):  # noqa: ANN001, ANN202 - compiled
    """Views of the state: (ints, x0, N's buffer, equalities, their values, cost rows, their values, skipped)."""
    ints, floats = state
    nv, n = ints[_NV], ints[_ROWS]
    a = nv + nv * nv
    A_eq = floats[a : a + n * nv].reshape((n, nv))
    a += n * nv
    b_eq = floats[a : a + n]
    a += n
    A_cost = floats[a : a + n * nv].reshape((n, nv))
    a += n * nv
    return ints, floats[:nv], floats[nv : nv + nv * nv], A_eq, b_eq, A_cost, floats[a : a + n], ints[_FIELDS:]


@njit_inline
def _basis(state):  # noqa: ANN001, ANN202 - compiled
    """N (nv, r), a contiguous view of the state's buffer."""
    ints, floats = state
    nv = ints[_NV]
    return floats[nv : nv + nv * ints[_RANK]].reshape((nv, ints[_RANK]))


@njit_inline
def current_x0(state):  # noqa: ANN001, ANN201 - compiled
    """The command the stages solved so far fix, x0 (nv,) [rad/s]: a view."""
    return state[1][: state[0][_NV]]


@njit
def next_stage(state, J, x, level_rows, row_weight, row_hard, priorities):  # noqa: ANN001, ANN201 - compiled
    """Move to the next stage with rows in its cost (or the final QP); False when the cascade is over.

    Rows ``level_rows[i]:level_rows[i+1]`` of J (M, nv) and x (M,) are level
    i (priority ``priorities[i]``), scaled by ``row_weight``; the hard ones
    (``row_hard``) join the equalities, the soft ones are the stage's cost.
    """  # pragma: no cover - compiled
    ints, _, _, A_eq, b_eq, A_cost, b_cost, _ = _parts(state)
    n_levels = len(level_rows) - 1
    nv = J.shape[1]
    while not ints[_OVER] and ints[_LEVEL] <= n_levels:
        level = ints[_LEVEL]
        ints[_LEVEL] += 1
        ints[_ATTEMPT] = 0
        ints[_N_COST] = 0
        if level == n_levels:
            ints[_PRIORITY], ints[_FINAL] = 0, 1
            return True
        for i in range(level_rows[level], level_rows[level + 1]):
            w = row_weight[i]
            if row_hard[i]:
                e = ints[_N_EQ]
                for j in range(nv):
                    A_eq[e, j] = w * J[i, j]
                b_eq[e] = w * x[i]
                ints[_N_EQ] += 1
            else:
                c = ints[_N_COST]
                for j in range(nv):
                    A_cost[c, j] = w * J[i, j]
                b_cost[c] = w * x[i]
                ints[_N_COST] += 1
        if ints[_N_COST]:
            ints[_PRIORITY], ints[_FINAL] = priorities[level], 0
            return True
    ints[_OVER] = 1
    return False


@njit
def stage_capacity(state, n_box, n_rows):  # noqa: ANN001, ANN201 - compiled
    """(variables, constraints) of the current stage at most: r, and the box, ``n_rows`` distance rows, equalities."""
    ints = state[0]
    return ints[_RANK], n_box + n_rows + ints[_N_EQ]


@njit
def stage_into(state, w, linear, G, h, lb, ub, H, f, A, bupper, blower, sense):  # noqa: ANN001, ANN201 - compiled
    """The current stage's QP in z (:func:`build_stage`) into the flat buffers; returns (r, m, ms)."""
    ints, x0, _, A_eq, b_eq, A_cost, b_cost, _ = _parts(state)
    m, ms = build_stage(A_cost[: ints[_N_COST]], b_cost[: ints[_N_COST]], A_eq[: ints[_N_EQ]], b_eq[: ints[_N_EQ]],
                        ints[_FINAL] == 1, w, linear, G, h, lb, ub, x0, _basis(state), ints[_IDENTITY] == 1,
                        REGULARIZATION, MARGIN, RANK_TOLERANCE, H, f, A, bupper, blower, sense)  # fmt: skip
    return ints[_RANK], m, ms


def stage_qp(state, w, linear, G, h, lb, ub) -> tuple:  # noqa: ANN001
    """The current stage's QP in z, in fresh arrays: (H (r, r), f, A (m - ms, r), bupper, blower, sense, ms)."""
    n, most = stage_capacity(state, len(lb), G.shape[0])
    H, f, A = np.empty(n * n), np.empty(n), np.empty(most * n)
    bupper, blower, sense = np.empty(most), np.empty(most), np.empty(most, dtype=np.int32)
    n, m, ms = stage_into(state, w, linear, G, h, lb, ub, H, f, A, bupper, blower, sense)
    return (H.reshape(n, n), f, A[: (m - ms) * n].reshape(m - ms, n), bupper[:m], blower[:m], sense[:m], ms)


@njit
def accept(state, found, z, relax_weight):  # noqa: ANN001, ANN201 - compiled
    """Take the solver's answer z (r,) for the current stage (``found``: it solved); returns the next action.

    ``relax_weight`` :math:`\rho` > 0 relaxes a stage's equalities once (NaN:
    never). Returns ``NEXT``, ``AGAIN`` (solve the stage again, relaxed),
    ``SKIPPED`` (the level is kept at the levels above), ``FAILED`` or
    ``DONE`` (the final QP was solved or skipped, or N is empty).
    """  # pragma: no cover - compiled
    ints, x0, N_buffer, A_eq, b_eq, A_cost, b_cost, skipped = _parts(state)
    n_eq, n_cost = ints[_N_EQ], ints[_N_COST]
    action = NEXT
    if not found:
        if ints[_ATTEMPT] == 0 and relax_weight > 0.0 and n_eq:
            scale = np.sqrt(relax_weight)
            for e in range(n_eq):
                for j in range(A_eq.shape[1]):
                    A_cost[n_cost + e, j] = scale * A_eq[e, j]
                b_cost[n_cost + e] = scale * b_eq[e]
            ints[_N_COST] = n_cost + n_eq
            ints[_N_EQ] = 0
            ints[_RELAXED] = 1
            ints[_ATTEMPT] = 1
            return AGAIN
        if ints[_IDENTITY] or n_eq:
            ints[_OVER] = 1
            return FAILED
        skipped[ints[_N_SKIPPED]] = ints[_PRIORITY]
        ints[_N_SKIPPED] += 1
        z = np.zeros(ints[_RANK])
        action = SKIPPED
    N = _basis(state)
    if ints[_FINAL]:
        if action == NEXT and ints[_IDENTITY]:  # N = I: x0 + z, the same to the bit, without BLAS's call
            for v in range(len(z)):
                x0[v] += z[v]
        elif action == NEXT:
            _copy(x0 + N @ z, x0)
        ints[_OVER] = 1
        return action if action == SKIPPED else DONE
    fixed = np.empty((n_eq + n_cost, A_eq.shape[1]))
    for e in range(n_eq):
        _copy(A_eq[e], fixed[e])
    for c in range(n_cost):
        _copy(A_cost[c], fixed[n_eq + c])
    x_next, N = advance(x0, N, np.ascontiguousarray(z), fixed, RANK_TOLERANCE)
    _copy(x_next, x0)
    r = N.shape[1]
    _copy(N.ravel(), N_buffer)
    ints[_RANK] = r
    ints[_IDENTITY] = 0
    ints[_N_EQ] = 0
    if r == 0:
        ints[_OVER] = 1  # nothing left to move: the later levels and the potential cannot act
        return action if action == SKIPPED else DONE
    return action


def stage_priority(state) -> int:  # noqa: ANN001
    """The current stage's priority (0: the final QP)."""
    return int(state[0][_PRIORITY])


def outcome(state) -> tuple[np.ndarray, bool, tuple[int, ...]]:  # noqa: ANN001
    """(qdot (nv,) [rad/s], relaxed, skipped priorities) of a finished cascade."""
    ints, floats = state
    return (floats[: ints[_NV]].copy(), bool(ints[_RELAXED]),
            tuple(int(p) for p in ints[_FIELDS : _FIELDS + ints[_N_SKIPPED]]))  # fmt: skip
