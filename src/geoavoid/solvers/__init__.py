"""QP solvers by name, one back end per module, in a registry.

Every solver qpsolvers wraps is reachable by its qpsolvers name (``osqp``,
``proxqp`` for proxsuite, ``quadprog``, ``daqp``, ``clarabel``, ``piqp``,
...) through :mod:`.generic`. A back end (:class:`~.base.Backend`) declares
what the controllers ask of a solver: its settings and their types, whether
it warm-starts by default, whether the fused steps can call it from compiled
code, its own API (daqp's ``solve``), a persistent solver (OSQP), the
settings of a cascade's level QPs. Every back end takes a QP in the one layout
of :mod:`.layout`; :func:`~.layout.to_problem` is the only conversion to a
``qpsolvers.Problem``. Adding one: a module with its
``Backend``, and one line in :data:`REGISTRY` (or :func:`register`).
"""

from __future__ import annotations

import difflib
import functools
from typing import Any

import numpy as np

from .._imports import qpsolvers  # loaded on first use
from ..exceptions import SolverError
from . import daqp, generic, osqp
from .base import Backend, SolveOutcome
from .daqp import LEVEL_EPS_PROX, LEVEL_EPS_PROX_RETRY, solve_daqp_layout
from .layout import QPLayout, qp_layout, to_problem
from .osqp import PersistentOSQP

__all__ = ["LEVEL_EPS_PROX", "LEVEL_EPS_PROX_RETRY", "REGISTRY", "Backend", "PersistentOSQP", "QPLayout",
           "SolveOutcome", "backend", "check_settings", "check_solver", "installed_solvers", "qp_layout", "register",
           "setting_types", "solve", "solve_daqp_layout", "to_problem"]  # fmt: skip

#: The back ends by qpsolvers name; any other installed solver gets :func:`.generic.unknown`.
REGISTRY: dict[str, Backend] = {b.name: b for b in (daqp.BACKEND, osqp.BACKEND, generic.PROXQP, generic.PIQP,
                                                     generic.CLARABEL, generic.QUADPROG)}  # fmt: skip


def register(b: Backend) -> Backend:
    """Add (or replace) a back end; it is then reachable by its name wherever a solver is named."""
    REGISTRY[b.name] = b
    setting_types.cache_clear()
    return b


def backend(name: str) -> Backend:
    """The back end of solver ``name`` (the generic one for a solver without its own module)."""
    return REGISTRY.get(name) or generic.unknown(name)


def installed_solvers() -> list[str]:
    """Names of the QP solvers qpsolvers finds installed, and of registered back ends of their own, sorted."""
    own = {n for n, b in REGISTRY.items() if b.available is not None and b.available()}
    return sorted(set(qpsolvers.available_solvers) | own)


def check_solver(name: str) -> str:
    """Return ``name`` if installed, else raise a :class:`SolverError` listing the installed ones."""
    if name not in installed_solvers():
        raise SolverError(
            f"QP solver {name!r} is not installed; installed: {installed_solvers()} "
            f"(install more with pip install 'qpsolvers[open_source_solvers]')"
        )
    return name


@functools.cache
def setting_types(solver: str) -> dict[str, type] | None:
    """The settings ``solver`` accepts and the type of each (from its defaults); None when not known.

    Read from the installed solver itself by its back end: daqp's ``solve``
    signature, OSQP's, ProxQP's and PIQP's settings objects, Clarabel's
    ``DefaultSettings``; quadprog takes none.
    """
    return backend(solver).setting_types()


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



def solve(
    layout: QPLayout,
    solver: str,
    settings: dict[str, Any] | None = None,
    initvals: np.ndarray | None = None,
    native: bool = True,
) -> SolveOutcome:
    """Solve the QP ``layout`` with ``solver``; never raises for a failed solve.

    Args:
        layout: The QP, in the one layout (:mod:`.layout`).
        solver: qpsolvers name of the solver (checked by :func:`check_solver`).
        settings: Keyword settings passed to the solver.
        initvals: Warm-start guess of the primal solution.
        native: Call the solver's own API where its back end has one (daqp),
            skipping qpsolvers' per-call checks; False always goes through
            ``qpsolvers.solve_problem`` (the plain path).

    Returns:
        A :class:`SolveOutcome`; ``found`` is False on failure, with the reason.
    """
    b = backend(solver)
    if native and b.native_solve is not None:
        return b.native_solve(layout, settings or {}, initvals)
    return generic.solve_generic(layout, solver, settings, initvals)
