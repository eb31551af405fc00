"""The simulation loop's log: preallocated arrays filled one sample at a time, frozen into a result."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..results import SimulationResult

if TYPE_CHECKING:
    from .record import StepRecord


def _error_norms(error: np.ndarray) -> tuple[float, float]:
    """|e[:3]| [m] and |e[3:]| [rad] of a pose error (6,), as plain floats (``np.linalg.norm`` twice took 3 us)."""
    x, y, z, a, b, c = error.tolist()
    return math.sqrt(x * x + y * y + z * z), math.sqrt(a * a + b * b + c * c)


class StepLog:
    """Preallocated arrays filled one sample at a time by the simulation loop.

    The per-pair arrays (``gap``, ``centre``: samples x pairs) are written
    through at allocation (NaN until a sample is recorded), so the memory's
    first-touch page faults fall here, before the timed loop, and not on the
    samples: among 10,000 spheres the two are 2 x 64 MB, and faulting them in
    one row at a time cost about 400 us per sample on the 2-core machine, more
    than the step itself.
    """

    def __init__(
        self, n: int, nq: int, nv: int, pair_names: tuple[str, ...], task_names: tuple[str, ...] = (),
        level_priorities: tuple[int, ...] = (),
    ) -> None:  # fmt: skip
        P, T = len(pair_names), len(task_names)
        self.pair_names = pair_names
        self.task_names = task_names
        self.level_priorities = level_priorities
        self.task_linear_error = np.full((n, T), np.nan)
        self.task_angular_error = np.full((n, T), np.nan)
        self.task_residual = np.zeros((n, T))
        self.level_met = np.zeros((n, len(level_priorities)), dtype=bool)
        self.t = np.zeros(n)
        self.q = np.zeros((n, nq))
        self.qdot = np.zeros((n, nv))
        self.gap = np.full((n, P), np.nan)  # written through: see the class docstring
        self.centre = np.full((n, P), np.nan)
        self.H = np.zeros(n)
        self.ee_position_error = np.zeros(n)
        self.ee_orientation_error = np.zeros(n)
        self.sigma_min = np.zeros(n)
        self.status = np.empty(n, dtype=object)
        self.fallback = np.empty(n, dtype=object)
        self.build_time = np.zeros(n)
        self.solve_time = np.zeros(n)
        self.iterations = np.zeros(n, dtype=int)
        self.active_rows = np.zeros(n, dtype=int)
        self.active_pairs = np.full(n, "", dtype=object)
        self.slack_norm = np.zeros(n)
        self.reason = np.full(n, "", dtype=object)
        self.violated_rows = np.full(n, "", dtype=object)
        self.worst_row_violation = np.zeros(n)
        self.python_reason = np.full(n, "", dtype=object)
        self.exact_pairs = np.full(n, P, dtype=np.int64)
        self._deferred: list[tuple[int, float, np.ndarray, np.ndarray]] = []

    def record(self, k: int, t: float, q: np.ndarray, rec: StepRecord, pairs_written: bool = False) -> None:
        """Store sample ``k`` at time ``t`` [s] and configuration ``q`` [rad], whichever path took its step.

        A record without an error and without task values keeps the
        end-effector pose, whose error :meth:`fill_errors` computes after the run.
        ``pairs_written``: the step wrote its gaps and centre distances into
        row ``k`` already (``Step.take(..., out=(log.gap[k], log.centre[k]))``):
        among 10,000 spheres the second copy cost simulate about 12 us a sample.
        """
        self.t[k] = t
        self.q[k] = q
        self.qdot[k] = rec.qdot
        if not pairs_written:
            self.gap[k] = rec.gap
            self.centre[k] = rec.centre
        self.H[k] = rec.H
        if rec.linear_error is not None:  # a task stack: its first task's errors are the ee columns
            self.task_linear_error[k] = rec.linear_error
            self.task_angular_error[k] = rec.angular_error
            self.task_residual[k] = rec.residual
            self.level_met[k] = rec.level_met
            self.ee_position_error[k] = rec.linear_error[0]
            self.ee_orientation_error[k] = rec.angular_error[0]
        elif rec.error is None:
            assert rec.ee_position is not None and rec.ee_rotation is not None
            self._deferred.append((k, t, rec.ee_position, rec.ee_rotation))
        else:
            self.ee_position_error[k], self.ee_orientation_error[k] = _error_norms(rec.error)
        self.sigma_min[k] = rec.sigma_min
        self.status[k] = rec.status
        self.fallback[k] = rec.fallback
        self.build_time[k] = rec.build_time
        self.solve_time[k] = rec.solve_time
        self.iterations[k] = rec.iterations
        # Left at their fill ("", 0) when empty, as most samples' are (each sample is recorded once, into a
        # fresh log): each store costs about 70 ns.
        if rec.active_rows:
            self.active_rows[k] = len(rec.active_rows)
            self.active_pairs[k] = ";".join(rec.active_rows)
        if rec.slack_norm:
            self.slack_norm[k] = rec.slack_norm
        if rec.reason:
            self.reason[k] = rec.reason
        if rec.python_reason:
            self.python_reason[k] = rec.python_reason
        violated = rec.violated_rows
        if violated:
            self.violated_rows[k] = ";".join(f"{pair}:{amount:.6g}" for pair, amount in violated)
            self.worst_row_violation[k] = violated[0][1]

    def fill_errors(self, pose_errors) -> None:
        """Compute the deferred pose errors with ``pose_errors(t (N,), p (N, 3), R (N, 3, 3)) -> (N, 6)``."""
        kept = [d for d in self._deferred if d[0] < len(self.t)]
        self._deferred.clear()
        if not kept:
            return
        k = np.array([d[0] for d in kept])
        e = pose_errors(np.array([d[1] for d in kept]), np.array([d[2] for d in kept]), np.array([d[3] for d in kept]))
        self.ee_position_error[k] = np.linalg.norm(e[:, :3], axis=1)
        self.ee_orientation_error[k] = np.linalg.norm(e[:, 3:], axis=1)

    def truncate(self, n: int) -> None:
        """Keep only the first ``n`` samples (a run that stopped early)."""
        for name, value in list(vars(self).items()):
            if isinstance(value, np.ndarray):
                setattr(self, name, value[:n])

    def finish(
        self, scenario: str, controller: str, mode: str, wall_time: float, stopped: str = ""
    ) -> SimulationResult:
        """Freeze the arrays into a :class:`SimulationResult`."""
        return SimulationResult(
            scenario=scenario,
            controller=controller,
            mode=mode,
            pair_names=self.pair_names,
            t=self.t,
            q=self.q,
            qdot=self.qdot,
            gap=self.gap,
            centre=self.centre,
            H=self.H,
            ee_position_error=self.ee_position_error,
            ee_orientation_error=self.ee_orientation_error,
            sigma_min=self.sigma_min,
            status=self.status,
            fallback=self.fallback,
            build_time=self.build_time,
            solve_time=self.solve_time,
            iterations=self.iterations,
            active_rows=self.active_rows,
            active_pairs=self.active_pairs,
            slack_norm=self.slack_norm,
            reason=self.reason,
            violated_rows=self.violated_rows,
            worst_row_violation=self.worst_row_violation,
            python_reason=self.python_reason,
            exact_pairs=self.exact_pairs,
            wall_time=wall_time,
            stopped=stopped,
            task_names=self.task_names,
            level_priorities=self.level_priorities,
            task_linear_error=self.task_linear_error if self.task_names else None,
            task_angular_error=self.task_angular_error if self.task_names else None,
            task_residual=self.task_residual if self.task_names else None,
            level_met=self.level_met if self.task_names else None,
        )
