"""The OSQP back end: a persistent solver, set up once per problem shape and updated after; its settings."""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np

from .._imports import sparse as sp
from .base import Backend, SolveOutcome
from .generic import attributes, types_of
from .layout import QPLayout, to_problem


def _dense_csc(M: np.ndarray) -> sp.csc_matrix:
    """M as a CSC matrix that stores every entry, so that its pattern never changes."""
    m, n = M.shape
    indptr = np.arange(0, m * n + 1, m)
    indices = np.tile(np.arange(m), n)
    return sp.csc_matrix((M.ravel(order="F"), indices, indptr), shape=(m, n))


def _upper_pattern(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CSC pattern (indptr, row indices, column indices) of the full upper triangle."""
    cols = np.concatenate([np.full(j + 1, j) for j in range(n)]) if n else np.zeros(0, int)
    rows = np.concatenate([np.arange(j + 1) for j in range(n)]) if n else np.zeros(0, int)
    indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))])
    return indptr, rows, cols


class PersistentOSQP:
    """An OSQP solver kept across steps.

    ``setup`` when the problem's shape changes (variables, rows), ``update`` of
    the numbers otherwise.

    Same stacking and status test as qpsolvers' OSQP wrapper (inequalities,
    then equalities, then the box as identity rows; solved when the status is
    ``OSQP_SOLVED``); the matrices are stored with a full pattern so that an
    entry passing through zero never changes the structure.

    Args:
        settings: OSQP settings (``eps_abs``, ``adaptive_rho``, ...).
    """

    def __init__(self, settings: dict[str, Any] | None = None) -> None:
        self.settings = dict(settings or {})
        self._solver: Any = None
        self._shape: tuple[int, int] | None = None
        self.setups = 0

    def solve(self, layout: QPLayout, initvals: np.ndarray | None = None) -> SolveOutcome:
        """Solve the QP ``layout``; never raises for a failed solve."""
        import osqp

        P, q, G, h, A, b, lb, ub = to_problem(layout).unpack()
        n = q.size
        blocks, lower, upper = [], [], []
        if G is not None and h is not None:
            blocks.append(G)
            lower.append(np.full(h.shape, -np.inf))
            upper.append(h)
        if A is not None and b is not None:
            blocks.append(A)
            lower.append(b)
            upper.append(b)
        if lb is not None or ub is not None:
            blocks.append(np.eye(n))
            lower.append(lb if lb is not None else np.full(n, -np.inf))
            upper.append(ub if ub is not None else np.full(n, np.inf))
        M = np.vstack(blocks) if blocks else np.zeros((0, n))
        l_all = np.concatenate(lower) if lower else np.zeros(0)
        u_all = np.concatenate(upper) if upper else np.zeros(0)
        start = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # OSQP's deprecation notices, as in solve()
                res = self._setup_or_update(P, q, M, l_all, u_all, n, initvals)
        except Exception as err:  # noqa: BLE001 - the policy decides
            self._shape = None
            return SolveOutcome(False, None, time.perf_counter() - start, -1, f"{type(err).__name__}: {err}")
        elapsed = time.perf_counter() - start
        x = res.x
        found = res.info.status_val == osqp.SolverStatus.OSQP_SOLVED and x is not None and bool(np.all(np.isfinite(x)))
        return SolveOutcome(found, x if found else None, elapsed, int(res.info.iter), str(res.info.status))

    def _setup_or_update(self, P, q, M, l_all, u_all, n, initvals):
        """``setup`` for a new shape, else ``update`` of the numbers; then solve."""
        import osqp

        if self._shape != M.shape:
            indptr, rows, cols = _upper_pattern(n)
            self._upper = (rows, cols)
            P_csc = sp.csc_matrix((np.asarray(P, dtype=float)[rows, cols], rows, indptr), shape=(n, n))
            self._solver = osqp.OSQP()
            self._solver.setup(P=P_csc, q=q, A=_dense_csc(M), l=l_all, u=u_all, **{"verbose": False, **self.settings})
            self._shape = M.shape
            self.setups += 1
        else:
            rows, cols = self._upper
            Px = np.asarray(P, dtype=float)[rows, cols]
            self._solver.update(q=q, l=l_all, u=u_all, Px=Px, Ax=M.ravel(order="F"))
        if initvals is not None:
            self._solver.warm_start(x=initvals)
        return self._solver.solve()


def _settings() -> dict[str, Any]:
    import osqp

    model = osqp.OSQP()
    eye = sp.csc_matrix(np.eye(1))
    model.setup(P=eye, q=np.zeros(1), A=eye, l=-np.ones(1), u=np.ones(1), verbose=False)
    return attributes(model.settings)


#: OSQP's older names, still accepted through qpsolvers.
BACKEND = Backend("osqp", types_of(_settings, {"polish": bool, "warm_start": bool, "verbose": bool}),
                  persistent=PersistentOSQP)  # fmt: skip
