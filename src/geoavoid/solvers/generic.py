"""The generic back end: any solver qpsolvers wraps, through ``qpsolvers.solve_problem``.

Also the back ends that need nothing else (ProxQP, PIQP, Clarabel, quadprog):
each declares where its settings are read from.
"""

from __future__ import annotations

import re
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from .._imports import qpsolvers  # loaded on first use
from .base import Backend, SolveOutcome
from .layout import QPLayout, to_problem


#: Solvers that only take sparse matrices (given dense ones, qpsolvers converts and warns).
def _sparse_only() -> tuple[str, ...]:
    return tuple(s for s in qpsolvers.sparse_solvers if s not in qpsolvers.dense_solvers)


def solve_generic(layout: QPLayout, solver: str, settings: dict[str, Any] | None = None,
                  initvals: np.ndarray | None = None) -> SolveOutcome:  # fmt: skip
    """``qpsolvers.solve_problem`` with ``solver`` on the layout; never raises for a failed solve.

    The layout goes through :func:`~.layout.to_problem`, with CSC matrices for a solver that takes only those.
    """
    problem = to_problem(layout, sparse=solver in _sparse_only())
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
    message = status_text(_status(extras), solver) or ("solved" if found else "no solution")
    return SolveOutcome(found, x if found else None, elapsed, _iterations(extras), message)


def _iterations(extras: dict[str, Any]) -> int:
    info = extras.get("info")
    for attr in ("iter", "iter_ext", "iterations"):
        if info is not None and hasattr(info, attr):
            return int(getattr(info, attr))
    if "iterations" in extras:
        return int(np.asarray(extras["iterations"]).ravel()[0])
    if "iter" in extras:
        return int(extras["iter"])
    return -1


def _status(extras: dict[str, Any]) -> Any:
    """The solver's status in ``extras`` (an enum, a string), or None."""
    for source in (extras.get("info"), extras):
        if source is None:
            continue
        status = getattr(source, "status", None) if not isinstance(source, dict) else source.get("status")
        if status is not None:
            return status
    return None


def status_text(status: Any, solver: str) -> str:
    """A solver's status in words, its own name kept: "primal infeasible (proxqp status PROXQP_PRIMAL_INFEASIBLE)".

    ProxQP and PIQP give enums (``QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE``), Clarabel a CamelCase name
    (``PrimalInfeasible``), OSQP words already ("primal infeasible", kept as they are); "" for None.
    """
    if status is None:
        return ""
    raw = str(getattr(status, "name", None) or status).rsplit(".", 1)[-1]
    words = re.sub(r"(?<=[a-z])(?=[A-Z])", " ", raw).replace("_", " ").lower().split()
    if words and words[0] == solver.lower():
        words = words[1:]
    text = " ".join(words)
    return raw if text == raw or not text else f"{text} ({solver} status {raw})"



def attributes(settings: Any) -> dict[str, Any]:
    """The public, non-callable attributes of a solver's settings object, with their values."""
    return {k: getattr(settings, k) for k in dir(settings) if not k.startswith("_")}


def types_of(read: Callable[[], dict[str, Any]], extra: dict[str, type] | None = None
             ) -> Callable[[], dict[str, type] | None]:  # fmt: skip
    """A back end's ``setting_types``: the type of each default ``read()`` returns, plus ``extra``.

    None when the solver cannot be read (its settings are then not checked).
    """

    def setting_types() -> dict[str, type] | None:
        try:
            names = read()
        except Exception:  # noqa: BLE001 - a solver we cannot read is not checked
            return None
        return {**{k: type(v) for k, v in names.items() if not callable(v)}, **(extra or {})}

    return setting_types


def _proxqp() -> dict[str, Any]:
    import proxsuite

    return attributes(proxsuite.proxqp.dense.QP(1, 0, 0).settings)


def _piqp() -> dict[str, Any]:
    import piqp

    return attributes(piqp.DenseSolver().settings)


def _clarabel() -> dict[str, Any]:
    import clarabel

    return {k: v for k, v in attributes(clarabel.DefaultSettings()).items() if k != "default"}


PROXQP = Backend("proxqp", types_of(_proxqp, {"backend": str, "verbose": bool}))
PIQP = Backend("piqp", types_of(_piqp, {"backend": str, "verbose": bool}))
CLARABEL = Backend("clarabel", types_of(_clarabel))
QUADPROG = Backend("quadprog", types_of(dict, {"verbose": bool}), warm_start_by_default=False)


def unknown(name: str) -> Backend:
    """Any other solver qpsolvers wraps: through qpsolvers, its settings unchecked."""
    return Backend(name, lambda: None)
