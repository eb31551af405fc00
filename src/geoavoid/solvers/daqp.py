"""The daqp back end: its own ``daqp.solve`` (native and on daqp's layout), its settings, its cascade settings.

The fused steps call daqp's C solver from compiled code (:mod:`geoavoid.solvers.daqp_c`): it is the back end with a
compiled entry.
"""

from __future__ import annotations

import inspect
import time
from typing import Any

import numpy as np

from .base import Backend, SolveOutcome
from .generic import types_of
from .layout import QPLayout

#: daqp's ``eps_prox`` on the level QPs of a cascade (unless solver_settings set it): without it
#: daqp reports some of these semi-definite QPs infeasible (measured on panda_moving_obstacles.yaml).
LEVEL_EPS_PROX = 1e-8
#: ... and on a second attempt at a level QP daqp did not solve: a larger proximal weight copes with a
#: cost almost flat along a direction the rows still bound (one Panda sample in 301 needs it; the
#: proximal iterations still converge to the level's optimum, in more iterations).
LEVEL_EPS_PROX_RETRY = 1e-5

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


def exit_message(exitflag: int) -> str:
    """What a record says of a QP daqp did not solve: the exit flag's meaning and the flag (1 or 2: a non-finite x)."""
    return f"{_DAQP_EXIT.get(exitflag, 'failed')} (daqp exit flag {exitflag})"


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
    """``daqp.solve`` on the fields of a :class:`~.layout.QPLayout` (bounds first, then rows; sense 5: equality)."""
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
        "solved" if found else exit_message(exitflag),
    )



def _settings() -> dict[str, Any]:
    import daqp

    skip = {"H", "f", "A", "bupper", "blower", "sense", "break_points", "is_avi", "primal_start", "dual_start"}
    return {k: p.default for k, p in inspect.signature(daqp.solve).parameters.items() if k not in skip}


def level_settings(settings: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """The level QPs' settings, and a second attempt's.

    ``eps_prox`` is :data:`LEVEL_EPS_PROX` unless given; unless the user set it,
    a second attempt runs with :data:`LEVEL_EPS_PROX_RETRY`.
    """
    level = {"eps_prox": LEVEL_EPS_PROX, **settings}
    retry = None if "eps_prox" in settings else {**level, "eps_prox": LEVEL_EPS_PROX_RETRY}
    return level, retry


def _native(layout: QPLayout, settings: dict[str, Any], initvals: np.ndarray | None) -> SolveOutcome:
    """The layout handed to daqp's ``solve`` as it is (it is daqp's own)."""
    return solve_daqp_layout(*layout[:6], settings, initvals)


BACKEND = Backend("daqp", types_of(_settings), warm_start_by_default=False, compiled_entry=True,
                  native_solve=_native, level_settings=level_settings)  # fmt: skip
