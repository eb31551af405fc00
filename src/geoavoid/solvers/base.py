"""What every solver back end has: the outcome of one solve, and the :class:`Backend` record a back end declares."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np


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



#: ``native_solve(layout, settings, initvals)``: the back end's own call on a QP in the one layout
#: (:class:`~.layout.QPLayout`).
NativeSolve = Callable[[Any, dict[str, Any], "np.ndarray | None"], SolveOutcome]


@dataclass(frozen=True)
class Backend:
    """A QP solver back end: what the controllers ask of a solver, declared once (no solver names compared there).

    Attributes:
        name: The qpsolvers name (``daqp``, ``osqp``, ``proxqp``, ...).
        setting_types: The settings it takes and each one's type (None: not
            known, so not checked), read from the installed solver.
        warm_start_by_default: Whether the previous solution is passed by
            default (active-set solvers that start cold are faster cold).
        compiled_entry: Whether the fused steps can call it from compiled code.
        native_solve: Its own API on a QP in the one layout (None: the layout is
            converted by :func:`~.layout.to_problem` and solved by ``qpsolvers.solve_problem``).
        persistent: ``persistent(settings)``: a solver object kept across steps
            (set up once per problem shape, then updated), or None.
        level_settings: ``level_settings(settings)``: the settings for the
            semi-definite level QPs of a cascade, and those of a second
            attempt at a level it did not solve (None: no second attempt).
        available: Whether it is installed, for a back end qpsolvers does
            not wrap (None: when qpsolvers finds it).
    """

    name: str
    setting_types: Callable[[], dict[str, type] | None]
    warm_start_by_default: bool = True
    compiled_entry: bool = False
    native_solve: NativeSolve | None = None
    persistent: Callable[[dict[str, Any]], Any] | None = None
    level_settings: Callable[[dict[str, Any]], tuple[dict[str, Any], dict[str, Any] | None]] = (
        lambda settings: (dict(settings), None)
    )
    available: Callable[[], bool] | None = None
