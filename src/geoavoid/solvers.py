"""QP solvers by name through qpsolvers, with their settings, timings and iterations.

Every solver qpsolvers wraps is reachable by its qpsolvers name (``osqp``,
``proxqp`` for proxsuite, ``quadprog``, ``daqp``, ``clarabel``, ``piqp``, ...).
"""

from __future__ import annotations

import difflib
import functools
import time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import qpsolvers
import scipy.sparse as sp

from .exceptions import SolverError

#: Solvers that only take sparse matrices (given dense ones, qpsolvers converts and warns).
_SPARSE_ONLY = tuple(s for s in qpsolvers.sparse_solvers if s not in qpsolvers.dense_solvers)


def installed_solvers() -> list[str]:
    """Names of the QP solvers qpsolvers finds installed, sorted."""
    return sorted(qpsolvers.available_solvers)


def check_solver(name: str) -> str:
    """Return ``name`` if installed, else raise a :class:`SolverError` listing the installed ones."""
    if name not in qpsolvers.available_solvers:
        raise SolverError(
            f"QP solver {name!r} is not installed; installed: {installed_solvers()} "
            f"(install more with pip install 'qpsolvers[open_source_solvers]')"
        )
    return name


#: Settings a solver takes through qpsolvers besides those of its own settings object.
_EXTRA_SETTINGS: dict[str, dict[str, type]] = {
    "osqp": {"polish": bool, "warm_start": bool, "verbose": bool},  # OSQP's older names, still accepted
    "proxqp": {"backend": str, "verbose": bool},
    "piqp": {"backend": str, "verbose": bool},
    "clarabel": {},
    "daqp": {},
    "quadprog": {"verbose": bool},
}


@functools.cache
def setting_types(solver: str) -> dict[str, type] | None:
    """The settings ``solver`` accepts and the type of each (from its defaults); None when not known.

    Read from the installed solver itself: daqp's ``solve`` signature, OSQP's,
    ProxQP's and PIQP's settings objects, Clarabel's ``DefaultSettings``;
    quadprog takes none.
    """
    names: dict[str, Any] = {}
    try:
        if solver == "daqp":
            import inspect

            import daqp

            skip = {"H", "f", "A", "bupper", "blower", "sense", "break_points", "is_avi", "primal_start", "dual_start"}
            names = {k: p.default for k, p in inspect.signature(daqp.solve).parameters.items() if k not in skip}
        elif solver == "osqp":
            import osqp
            import scipy.sparse as sparse

            model = osqp.OSQP()
            eye = sparse.csc_matrix(np.eye(1))
            model.setup(P=eye, q=np.zeros(1), A=eye, l=-np.ones(1), u=np.ones(1), verbose=False)
            names = {k: getattr(model.settings, k) for k in dir(model.settings) if not k.startswith("_")}
        elif solver == "proxqp":
            import proxsuite

            settings = proxsuite.proxqp.dense.QP(1, 0, 0).settings
            names = {k: getattr(settings, k) for k in dir(settings) if not k.startswith("_")}
        elif solver == "piqp":
            import piqp

            settings = piqp.DenseSolver().settings
            names = {k: getattr(settings, k) for k in dir(settings) if not k.startswith("_")}
        elif solver == "clarabel":
            import clarabel

            settings = clarabel.DefaultSettings()
            names = {k: getattr(settings, k) for k in dir(settings) if not k.startswith("_") and k != "default"}
        elif solver != "quadprog":
            return None
    except Exception:  # noqa: BLE001 - a solver we cannot read is not checked
        return None
    out = {k: type(v) for k, v in names.items() if not callable(v)}
    out.update(_EXTRA_SETTINGS.get(solver, {}))
    return out


def check_settings(solver: str, settings: dict[str, Any]) -> list[tuple[str, str]]:
    """Problems of ``settings`` for ``solver``: ``(name, what is wrong)`` for each unknown name or wrong type."""
    known = setting_types(solver)
    if known is None:
        return []
    problems = []
    for name, value in settings.items():
        if name not in known:
            close = difflib.get_close_matches(name, list(known), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            problems.append((name, f"{solver} has no setting {name!r}{hint}; its settings: {sorted(known)}"))
            continue
        kind = known[name]
        if kind is bool:
            ok = isinstance(value, bool)
        elif kind is int:
            ok = isinstance(value, int)  # C flags are ints: true/false are accepted
        elif kind is float:
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        else:
            ok = True  # enums and strings: the solver judges
        if not ok:
            article = "an" if kind.__name__[0] in "aeiou" else "a"
            problems.append((name, f"{solver} setting {name!r} takes {article} {kind.__name__}; got {value!r}"))
    return problems


@dataclass(frozen=True)
class SolveOutcome:
    """Result of one solver call.

    Attributes:
        found: Whether the solver reports a solution and it is finite.
        x: Primal solution (None when not found).
        solve_time: Wall time of the call [s].
        iterations: Iterations the solver reports, -1 when it reports none.
        message: Solver status, or the error it raised.
    """

    found: bool
    x: np.ndarray | None
    solve_time: float
    iterations: int
    message: str


def _iterations(solver: str, extras: dict[str, Any]) -> int:
    info = extras.get("info")
    for attr in ("iter", "iter_ext", "iterations"):
        if info is not None and hasattr(info, attr):
            return int(getattr(info, attr))
    if "iterations" in extras:
        return int(np.asarray(extras["iterations"]).ravel()[0])
    if "iter" in extras:
        return int(extras["iter"])
    return -1


def _status(extras: dict[str, Any]) -> str:
    for source in (extras.get("info"), extras):
        if source is None:
            continue
        status = getattr(source, "status", None) if not isinstance(source, dict) else source.get("status")
        if status is not None:
            return str(status)
    return ""


_DAQP_EXIT = {
    1: "solved",
    2: "solved (soft)",
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration limit",
    -5: "nonconvex",
    -6: "overdetermined initial active set",
}


def _solve_daqp_native(
    problem: qpsolvers.Problem, settings: dict[str, Any], initvals: np.ndarray | None
) -> SolveOutcome:
    """daqp.solve called directly, with qpsolvers' layout: box, then inequalities, then equalities."""
    P, f, G, h, A, b, lb, ub = problem.unpack()
    n = f.size
    ms = 0 if lb is None and ub is None else n
    mineq = 0 if G is None else G.shape[0]
    meq = 0 if A is None else A.shape[0]
    bupper = np.empty(ms + mineq + meq)
    blower = np.full(ms + mineq + meq, -1e30)
    if ms:
        bupper[:ms] = ub if ub is not None else 1e30
        if lb is not None:
            blower[:ms] = lb
    if mineq:
        bupper[ms : ms + mineq] = h
    if meq:
        bupper[ms + mineq :] = b
    rows = [M for M in (G, A) if M is not None]
    A_total = np.vstack(rows) if len(rows) > 1 else (rows[0] if rows else np.zeros((0, n)))
    sense = np.zeros(ms + mineq + meq, dtype=np.int32)
    sense[ms + mineq :] = 5  # equality
    return solve_daqp_layout(P, f, A_total, bupper, blower, sense, settings, initvals)


def solve_daqp_layout(
    H: np.ndarray,
    f: np.ndarray,
    A: np.ndarray,
    bupper: np.ndarray,
    blower: np.ndarray,
    sense: np.ndarray,
    settings: dict[str, Any] | None = None,
    initvals: np.ndarray | None = None,
) -> SolveOutcome:
    """``daqp.solve`` on a QP already in daqp's layout (simple bounds first, then rows; sense 5: equality)."""
    import daqp

    start = time.perf_counter()
    try:
        x, _, exitflag, info = daqp.solve(H, f, A, bupper, blower, sense, primal_start=initvals, **(settings or {}))
    except Exception as err:  # noqa: BLE001 - the policy decides
        return SolveOutcome(False, None, time.perf_counter() - start, -1, f"{type(err).__name__}: {err}")
    elapsed = time.perf_counter() - start
    found = exitflag > 0 and bool(np.all(np.isfinite(x)))
    iterations = int(info.get("iterations", -1)) if isinstance(info, dict) else -1
    return SolveOutcome(
        found,
        x if found else None,
        elapsed,
        iterations,
        "solved" if found else f"{_DAQP_EXIT.get(exitflag, 'failed')} (daqp exit flag {exitflag})",
    )


def solve(
    problem: qpsolvers.Problem,
    solver: str,
    settings: dict[str, Any] | None = None,
    initvals: np.ndarray | None = None,
    native: bool = True,
) -> SolveOutcome:
    """Solve ``problem`` with ``solver``; never raises for a failed solve.

    Args:
        problem: The QP.
        solver: qpsolvers name of the solver (checked by :func:`check_solver`).
        settings: Keyword settings passed to the solver.
        initvals: Warm-start guess of the primal solution.

        native: Call the solver's own API where geoavoid has a binding (daqp),
            skipping qpsolvers' per-call checks; False always goes through
            ``qpsolvers.solve_problem`` (the plain path).

    Returns:
        A :class:`SolveOutcome`; ``found`` is False on failure, with the reason.
    """
    if native and solver == "daqp":
        return _solve_daqp_native(problem, settings or {}, initvals)
    if solver in _SPARSE_ONLY:
        problem = qpsolvers.Problem(
            sp.csc_matrix(problem.P),
            problem.q,
            None if problem.G is None else sp.csc_matrix(problem.G),
            problem.h,
            None if problem.A is None else sp.csc_matrix(problem.A),
            problem.b,
            problem.lb,
            problem.ub,
        )
    start = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            solution = qpsolvers.solve_problem(problem, solver=solver, initvals=initvals, **(settings or {}))
    except Exception as err:  # noqa: BLE001 - a solver may raise anything; the policy decides
        return SolveOutcome(False, None, time.perf_counter() - start, -1, f"{type(err).__name__}: {err}")
    elapsed = time.perf_counter() - start
    extras = solution.extras if isinstance(solution.extras, dict) else {}
    x = solution.x
    found = bool(solution.found) and x is not None and bool(np.all(np.isfinite(x)))
    message = _status(extras) or ("solved" if found else "no solution")
    return SolveOutcome(found, x if found else None, elapsed, _iterations(solver, extras), message)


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

    def solve(self, problem: qpsolvers.Problem, initvals: np.ndarray | None = None) -> SolveOutcome:
        """Solve ``problem``; never raises for a failed solve."""
        import osqp

        P, q, G, h, A, b, lb, ub = problem.unpack()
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
