"""One sample of a run as every step path gives it: the command, what was measured, what the step did.

The fused steps (:mod:`geoavoid.engine.fused`, :mod:`geoavoid.engine.fused_stack`) return
a :class:`StepRecord`; the Python path makes one from the controller's
:class:`~geoavoid.controllers.base.StepResult` and its context
(:func:`from_result`). :class:`~geoavoid.engine.step_log.StepLog` records it, whichever
path took the step.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from ..controllers.base import ControlContext, StepResult


class StepRecord(NamedTuple):
    """One sample: the command [rad/s], the gaps [m], the potential, the step's report, the task errors.

    ``error`` is the end-effector pose error (6,) [m, rad] of ``task:``, or
    None: then ``ee_position`` [m] and ``ee_rotation`` are kept and the error is
    computed after the run (open loop: the command does not read it), or the
    scenario has a task stack, whose per-task values (``linear_error`` [m],
    ``angular_error`` [rad], ``residual`` [m/s, rad/s], in the config's task
    order, and ``level_met`` per level) are given instead. ``python_reason``
    says why the Python path took the step ("" when compiled).
    """

    qdot: np.ndarray
    gap: np.ndarray
    centre: np.ndarray
    H: float
    sigma_min: float
    status: str = "ok"
    build_time: float = 0.0
    solve_time: float = 0.0
    iterations: int = -1
    active_rows: tuple[str, ...] = ()
    slack_norm: float = 0.0
    fallback: str = ""
    reason: str = ""
    level_solve_times: tuple[float, ...] = ()
    violated_rows: tuple[tuple[str, float], ...] = ()
    error: np.ndarray | None = None
    ee_position: np.ndarray | None = None
    ee_rotation: np.ndarray | None = None
    linear_error: np.ndarray | None = None
    angular_error: np.ndarray | None = None
    residual: np.ndarray | None = None
    level_met: np.ndarray | None = None
    python_reason: str = ""


def own_pairs(gap: np.ndarray, centre: np.ndarray,
              out: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A record's gaps and centre distances (P,) [m]: copies of ``gap`` and ``centre``, or written into ``out``.

    ``out`` is (gap, centre), arrays of the caller's (a log's rows): the
    record then holds them. Either way a record never shares memory with the
    buffers a step overwrites next. The steps unpack the pair before they
    build the record: passed starred into :class:`StepRecord`, it took 0.13 us
    more (timeit).
    """
    if out is None:
        return gap.copy(), centre.copy()
    np.copyto(out[0], gap)
    np.copyto(out[1], centre)
    return out


def from_result(ctx: ControlContext, result: StepResult, error: np.ndarray | None, python_reason: str) -> StepRecord:
    """The record of a step the Python path took: the controller's ``result`` on ``ctx``.

    ``error`` is the pose error of ``task:`` (None for a task stack, whose
    per-task values are read from ``ctx.stack``).
    """
    tasks: dict = {}
    if ctx.stack is not None:
        values = ctx.stack.values
        tasks = {"linear_error": np.array([v.linear_error for v in values]),
                 "angular_error": np.array([v.angular_error for v in values]),
                 "residual": ctx.stack.residuals(result.qdot), "level_met": ctx.stack.met(result.qdot)}  # fmt: skip
    return StepRecord(
        result.qdot, ctx.pairs.gap, ctx.pairs.centre, ctx.potential.H, result.sigma_min, result.status,
        result.build_time, result.solve_time, result.iterations, tuple(result.active_rows), result.slack_norm,
        result.fallback, result.reason, tuple(result.level_solve_times), tuple(result.violated_rows),
        error=None if ctx.stack is not None else error, python_reason=python_reason, **tasks,
    )  # fmt: skip
