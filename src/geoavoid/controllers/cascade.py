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

Both drivers below walk one compiled state (:mod:`.cascade_state`, which
holds the policy: relax, skip, fail): :func:`solve_cascade` hands each stage to
any back end from Python, :func:`cascade_on_daqp` to daqp's C entry point from
compiled code. Each QP is built by one compiled routine
(:func:`~.cascade_state.build_stage`) in the one QP layout, daqp's own
(:class:`~geoavoid.solvers.layout.QPLayout`: simple bounds, then two-sided
rows and equalities), which every back end takes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from .._compiled import clock_seconds, njit, njit_inline
from ..solvers import SolveOutcome
from ..solvers.daqp_c import solve_in_place
from ..solvers.layout import QPLayout
from .cascade_state import (
    AGAIN,
    DONE,
    FAILED,
    MARGIN,
    PRIORITY_FIELD,
    RANK_TOLERANCE,
    REGULARIZATION,
    RELAXED_FIELD,
    SKIPPED,
    accept,
    advance,
    build_stage,
    current_x0,
    new_state,
    next_stage,
    null_space_basis,
    outcome,
    stage_into,
    stage_priority,
    stage_qp,
)  # fmt: skip

__all__ = [
    "MARGIN", "RANK_TOLERANCE", "REGULARIZATION", "CascadeResult", "advance", "build_stage",
    "cascade_on_daqp", "null_space_basis", "retried_message", "solve_cascade", "stage_name",
]  # fmt: skip

#: What :func:`cascade_on_daqp` records (its ``events``): a level QP solved at daqp's second attempt (with the
#: retry's ``eps_prox``; the first attempt's exit flag), and a level skipped (the last attempt's exit flag).
RETRIED, SKIPPED_EVENT = 1, 2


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
        failed_stage: The stage QP that failed (its last attempt), None on success.
    """

    qdot: np.ndarray | None
    level_solve_times: tuple[float, ...]
    iterations: int
    failed: int | None
    message: str
    relaxed: bool
    skipped: tuple[int, ...] = ()
    failed_stage: QPLayout | None = None



def stage_name(priority: int) -> str:
    """How a record names a stage: ``the QP of level <priority>``, or ``the final QP`` (priority 0)."""
    return f"the QP of level {priority}" if priority else "the final QP"


def retried_message(priority: int, message: str, changed: dict) -> str:
    """How a record says that a level QP was solved at a second attempt with other ``changed`` settings."""
    text = ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}" for k, v in changed.items())
    return f"{stage_name(priority)}: {message}; solved again with {text}"


def _packed(levels, nv: int):  # noqa: ANN001, ANN202 - Sequence[geoavoid.tasks.Level]
    """The levels as the state reads them: (J, x, level_rows, row_weight = 1, row_hard, priorities)."""
    J = np.ascontiguousarray(np.vstack([lv.J for lv in levels])) if levels else np.zeros((0, nv))
    x = np.ascontiguousarray(np.concatenate([lv.xdot for lv in levels])) if levels else np.zeros(0)
    hard = np.concatenate([lv.hard for lv in levels]).astype(np.bool_) if levels else np.zeros(0, dtype=np.bool_)
    level_rows = np.concatenate([[0], np.cumsum([len(lv.xdot) for lv in levels])]).astype(np.int64)
    priorities = np.array([lv.priority for lv in levels], dtype=np.int64)
    return J, x, level_rows, np.ones(len(x)), hard, priorities


def solve_cascade(
    levels,  # noqa: ANN001 - Sequence[geoavoid.tasks.Level]
    W: np.ndarray,
    linear: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    lb: np.ndarray | None,
    ub: np.ndarray | None,
    solve: Callable[[QPLayout, int], SolveOutcome],
    relax_weight: float | None = None,
) -> CascadeResult:
    """Solve the cascade of the module docstring, each stage by ``solve`` (the Python driver of the state).

    Args:
        levels: The stack's levels, highest first.
        W: Cost matrix of the final QP (nv, nv), diagonal.
        linear: Linear term of the final QP, :math:`k \\nabla H` (nv,).
        G: Distance rows, :math:`G \\dot q \\le h` (r, nv).
        h: Their bounds (r,) [m/s].
        lb: Lower joint box (nv,) [rad/s], or None.
        ub: Upper joint box (nv,) [rad/s], or None.
        solve: Solves a :class:`QPLayout`; its second argument is the priority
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
    J, x, level_rows, row_weight, row_hard, priorities = _packed(levels, nv)
    state = new_state(nv, len(x), len(levels))
    rho = np.nan if relax_weight is None else float(relax_weight)
    times: list[float] = []
    iterations = 0
    messages: list[str] = []
    while next_stage(state, J, x, level_rows, row_weight, row_hard, priorities):
        priority = stage_priority(state)
        action = AGAIN
        while action == AGAIN:
            stage = QPLayout(*stage_qp(state, w, linear, G, h, lb_c, ub_c))
            result = solve(stage, priority)
            times.append(result.solve_time)
            iterations = iterations + result.iterations if result.iterations >= 0 and iterations >= 0 else -1
            z = np.ascontiguousarray(result.x[: stage.H.shape[0]]) if result.found else np.zeros(0)
            action = accept(state, result.found, z, rho)
        if action == FAILED:
            return CascadeResult(None, tuple(times), iterations, priority, result.message, outcome(state)[1],
                                 failed_stage=stage)  # fmt: skip
        if action == SKIPPED:
            messages.append(f"{stage_name(priority)}: {result.message}")
        if action == DONE:
            break
    qdot, relaxed, skipped = outcome(state)
    return CascadeResult(qdot, tuple(times), iterations, None, "; ".join(messages), relaxed, skipped)


@njit
def most_attempts(n_levels):  # noqa: ANN001, ANN201 - compiled
    """The most QP attempts, and events, of a cascade of ``n_levels`` levels: two per level and two for the final QP.

    A stage is solved once and, relaxed, once again at most (daqp's second
    ``eps_prox`` attempt is the same attempt); each attempt records at most one
    event. :func:`cascade_on_daqp` and the buffers its caller keeps
    (:class:`~geoavoid.engine.fused_stack.FusedStackStep`) are sized by it: numba does not bounds-check those writes.
    """
    return 2 * (n_levels + 1)


@njit_inline
def _found(exitflag, x):  # noqa: ANN001, ANN202 - compiled
    """Whether daqp solved (exit flag 1 or 2) to a finite x (a loop: ``np.isfinite`` allocates an array each call)."""
    if exitflag <= 0:
        return False
    for v in x:
        if not np.isfinite(v):
            return False
    return True


@njit
def cascade_on_daqp(J, x, level_rows, row_weight, row_hard, priorities, w, linear, G, h, lb, ub, qp, eps_prox,
                    relax_weight, clock, times, events):  # fmt: skip  # noqa: ANN001, ANN201
    r"""The cascade of :func:`solve_cascade`, compiled, each QP solved by daqp's C entry point (the compiled driver).

    The same state and policy (:mod:`.cascade_state`) on the stack's buffers:
    rows ``level_rows[i]:level_rows[i+1]`` of J (M, nv) and x (M,) are level i
    (priority ``priorities[i]``), scaled by ``row_weight``, ``row_hard`` marks
    the hard rows. ``qp`` is :attr:`geoavoid.solvers.daqp_c.DenseQP.handle` (buffers of
    nv variables and at least nv + len(h) + M constraints); ``eps_prox`` is
    daqp's (level QPs, final QP, a level QP's second attempt; NaN: none), as
    the daqp back end's :func:`~geoavoid.solvers.daqp.level_settings` gives
    them; ``relax_weight`` as in :func:`solve_cascade` (NaN: none); ``clock``:
    :func:`~geoavoid._compiled.monotonic_clock`. ``times`` (A,) and ``events``
    (A, 3) int64, A = :func:`most_attempts` of the levels, are the caller's
    buffers for the solve time [s] of each QP attempt and the events.

    Returns:
        ``(qdot (nv,), status, QP attempts, iterations summed, relaxed,
        events)``, the first of ``times`` and ``events`` written: status 0
        solved (levels may be skipped), 1 a QP failed (the caller's
        ``on_failure`` goes on); each event is (``RETRIED`` or
        ``SKIPPED_EVENT``, priority, daqp's exit flag).
    """  # pragma: no cover - compiled
    nv = J.shape[1]
    n_levels = len(level_rows) - 1
    state = new_state(nv, len(x), n_levels)
    solved = 0
    n_events = 0
    iterations = 0
    H_buf, f_buf, A_buf, bu_buf, bl_buf, sense_buf, x_buf = qp[4], qp[5], qp[6], qp[7], qp[8], qp[9], qp[10]
    while next_stage(state, J, x, level_rows, row_weight, row_hard, priorities):
        priority = state[0][PRIORITY_FIELD]
        action = AGAIN
        while action == AGAIN:
            n, m, ms = stage_into(state, w, linear, G, h, lb, ub, H_buf, f_buf, A_buf, bu_buf, bl_buf, sense_buf)
            start = clock_seconds(clock)
            exitflag, it = solve_in_place(qp, n, m, ms, eps_prox[0] if priority else eps_prox[1])
            iterations += it
            if priority and not _found(exitflag, x_buf[:n]) and eps_prox[2] == eps_prox[2]:
                first = exitflag
                # daqp may have changed its buffers: the stage again
                stage_into(state, w, linear, G, h, lb, ub, H_buf, f_buf, A_buf, bu_buf, bl_buf, sense_buf)
                exitflag, it = solve_in_place(qp, n, m, ms, eps_prox[2])
                iterations += it
                if _found(exitflag, x_buf[:n]):
                    events[n_events, 0], events[n_events, 1], events[n_events, 2] = RETRIED, priority, first
                    n_events += 1
            times[solved] = clock_seconds(clock) - start
            solved += 1
            found = _found(exitflag, x_buf[:n])
            action = accept(state, found, x_buf[:n] if found else x_buf[:0], relax_weight)  # read, not kept
        if action == FAILED:
            return current_x0(state).copy(), 1, solved, iterations, state[0][RELAXED_FIELD] == 1, n_events
        if action == SKIPPED:
            events[n_events, 0], events[n_events, 1], events[n_events, 2] = SKIPPED_EVENT, priority, exitflag
            n_events += 1
        if action == DONE:
            break
    return current_x0(state).copy(), 0, solved, iterations, state[0][RELAXED_FIELD] == 1, n_events
