r"""The one layout of every QP the controllers build, and its one converter to ``qpsolvers.Problem``.

.. math::

    \min_x\ \tfrac12 x^T H x + f^T x \quad \text{s.t.}\quad
    l_i \le x_i \le u_i\ (i < m_s), \qquad
    l_{m_s+j} \le A_j x \le u_{m_s+j}\ (\text{sense } 0), \qquad
    A_j x = u_{m_s+j}\ (\text{sense } 5)

Simple bounds on the first ``ms`` variables (all of them, or none), then two-sided
rows and equalities. This is daqp's own layout: its back end, and the fused
steps' compiled calls to its C entry, read it as it is; every other back end
gets :func:`to_problem`. A row side at or beyond :data:`UNBOUNDED` in magnitude
is none; builders write :data:`NO_SIDE` there (daqp's own infinity).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._imports import qpsolvers  # loaded on first use
from .._imports import sparse as sp

#: Bounds and row sides at or beyond this in magnitude are none [rad/s, m/s]; joint limits
#: without a value are sent as this.
UNBOUNDED = 1e6
#: What a builder writes for a row side that is absent (daqp's infinity).
NO_SIDE = 1e30
#: ``sense`` of a two-sided row and of an equality (daqp's ACTIVE | IMMUTABLE).
ROW, EQUALITY = 0, 5


class QPLayout(NamedTuple):
    """One QP in the layout of the module docstring; the fields are daqp's arguments, in its order.

    Attributes:
        H: Cost matrix (n, n), symmetric positive (semi-)definite.
        f: Linear cost (n,).
        A: Rows (m - ms, n): two-sided rows and equalities.
        bupper: Upper sides (m,): ``ms`` bounds, then one per row of A.
        blower: Lower sides (m,); an equality's is not read.
        sense: Kind of each side (m,) int32: :data:`ROW` or :data:`EQUALITY` (the bounds are rows).
        ms: Number of simply bounded variables: 0 or n.
    """

    H: np.ndarray
    f: np.ndarray
    A: np.ndarray
    bupper: np.ndarray
    blower: np.ndarray
    sense: np.ndarray
    ms: int


def qp_layout(
    H: np.ndarray,
    f: np.ndarray,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
    rows: tuple[np.ndarray, np.ndarray | None, np.ndarray | None] | None = None,
    equality: tuple[np.ndarray, np.ndarray] | None = None,
) -> QPLayout:
    """Pack a QP into the layout: rows before equalities; every array is copied (solvers may write to them).

    Args:
        H: Cost matrix (n, n).
        f: Linear cost (n,).
        bounds: ``(lb, ub)`` on every variable, or None.
        rows: ``(G, lower, upper)``, ``lower <= G x <= upper`` (a side None: absent), or None.
        equality: ``(A, b)``, ``A x = b``, or None.
    """
    n = f.shape[0]
    blocks, upper, lower, sense = [], [], [], []
    ms = 0
    if bounds is not None:
        ms = n
        upper.append(np.asarray(bounds[1], dtype=float))
        lower.append(np.asarray(bounds[0], dtype=float))
        sense.append(np.full(n, ROW, dtype=np.int32))
    if rows is not None and len(rows[0]):
        G, lo, hi = rows
        r = G.shape[0]
        blocks.append(np.asarray(G, dtype=float).reshape(r, n))
        upper.append(np.full(r, NO_SIDE) if hi is None else np.asarray(hi, dtype=float))
        lower.append(np.full(r, -NO_SIDE) if lo is None else np.asarray(lo, dtype=float))
        sense.append(np.full(r, ROW, dtype=np.int32))
    if equality is not None and len(equality[1]):
        A_eq, b = equality
        blocks.append(np.asarray(A_eq, dtype=float).reshape(len(b), n))
        upper.append(np.asarray(b, dtype=float))
        lower.append(np.full(len(b), -NO_SIDE))
        sense.append(np.full(len(b), EQUALITY, dtype=np.int32))

    def joined(parts: list[np.ndarray], dtype: type = float) -> np.ndarray:
        return np.concatenate(parts).astype(dtype) if parts else np.zeros(0, dtype=dtype)

    A = np.vstack(blocks) if blocks else np.zeros((0, n))
    return QPLayout(np.array(H, dtype=float), np.array(f, dtype=float), A, joined(upper), joined(lower),
                    joined(sense, np.int32), ms)  # fmt: skip


def bounds(layout: QPLayout) -> tuple[np.ndarray, np.ndarray] | None:
    """The simple bounds ``(lb, ub)`` on every variable, or None."""
    ms = layout.ms
    return (layout.blower[:ms], layout.bupper[:ms]) if ms else None


def inequalities(layout: QPLayout) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The two-sided rows ``(A, lower, upper)`` (sides beyond :data:`UNBOUNDED` are none)."""
    ms, sense = layout.ms, layout.sense[layout.ms :]
    rows = sense == ROW
    return layout.A[rows], layout.blower[ms:][rows], layout.bupper[ms:][rows]


def with_row_upper(layout: QPLayout, upper: np.ndarray) -> QPLayout:
    """The layout with the upper sides of its two-sided rows replaced by ``upper`` (one per row)."""
    bupper = layout.bupper.copy()
    bupper[layout.ms + np.flatnonzero(layout.sense[layout.ms :] == ROW)] = upper
    return layout._replace(bupper=bupper)


def equalities(layout: QPLayout) -> tuple[np.ndarray, np.ndarray]:
    """The equalities ``(A, b)``."""
    eq = layout.sense[layout.ms :] == EQUALITY
    return layout.A[eq], layout.bupper[layout.ms :][eq]


def to_problem(layout: QPLayout, sparse: bool = False) -> qpsolvers.Problem:
    """The layout as a ``qpsolvers.Problem``: the only conversion.

    Bounds as they are, a one-sided row ``G x <= h`` for each row side within
    :data:`UNBOUNDED` (upper sides first), the equalities; ``sparse``: CSC matrices.
    """
    A, lower, upper = inequalities(layout)
    has_upper, has_lower = upper < UNBOUNDED, lower > -UNBOUNDED
    G = h = None
    if has_upper.any() or has_lower.any():
        G = np.vstack([A[has_upper], -A[has_lower]])
        h = np.concatenate([upper[has_upper], -lower[has_lower]])
    A_eq, b_eq = equalities(layout)
    box = bounds(layout)
    P, A_eq = layout.H.copy(), (A_eq if len(b_eq) else None)  # quadprog factors P in place
    if sparse:
        P = sp.csc_matrix(P)
        G = None if G is None else sp.csc_matrix(G)
        A_eq = None if A_eq is None else sp.csc_matrix(A_eq)
    return qpsolvers.Problem(P, layout.f, G, h, A_eq, b_eq if A_eq is not None else None,
                             None if box is None else box[0], None if box is None else box[1])  # fmt: skip
