"""A run's time series as CSV: ``timeseries_<controller>.csv``, one row per sample ``t_k = k dt``.

Columns: ``t`` [s], ``q1..`` [rad or m], per pair ``centre_<pair>`` and
``gap_<pair>`` [m], ``H``, the end-effector errors [m, rad] (a stack's first
task), ``qdot_norm`` [rad/s], the solver's status, times [s], iterations and
rows, the failure and Python-path reasons, the broad phase's exact pair count
(with a margin), each moving obstacle's position [m], each task's errors and
residual, and each level's met flag.
"""

from __future__ import annotations

import csv
import io
import math
from typing import Any

import numpy as np


def timeseries_csv(res: Any) -> str:
    """The time series of a run (a :class:`~geoavoid.results.SimulationResult`) as CSV text, one row per sample.

    A cell that does not apply (NaN) is empty.
    """
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    header = ["t"] + [f"q{i + 1}" for i in range(res.q.shape[1])]
    for name in res.pair_names:
        header += [f"centre_{name}", f"gap_{name}"]
    header += [
        "H",
        "ee_position_error",
        "ee_orientation_error",
        "qdot_norm",
        "sigma_min",
        "status",
        "fallback",
        "build_time",
        "solve_time",
        "iterations",
        "active_rows",
        "active_pairs",
        "slack_norm",
        "failure_reason",
        "worst_row_violation",
        "violated_rows",
        "python_path",
    ]
    culling = math.isfinite(res.broad_phase_margin) and res.exact_pairs is not None
    if culling:
        header.append("exact_pairs")
    for name in res.moving_obstacles:
        header += [f"{name}_x", f"{name}_y", f"{name}_z"]
    for name in res.task_names:
        header += [f"task_{name}_linear_error", f"task_{name}_angular_error", f"task_{name}_residual"]
    header += [f"level_{p}_met" for p in res.level_priorities]
    writer.writerow(header)
    qdot_norm = res.qdot_norm
    for k in range(len(res.t)):
        row: list[Any] = [f"{res.t[k]:.6f}"] + [f"{v:.12g}" for v in res.q[k]]
        for j in range(len(res.pair_names)):
            row += [f"{res.centre[k, j]:.12g}", f"{res.gap[k, j]:.12g}"]
        row += [
            f"{res.H[k]:.12g}",
            _cell(res.ee_position_error[k]),  # a stack's first task; empty where it has no such rows
            _cell(res.ee_orientation_error[k]),
            f"{qdot_norm[k]:.12g}",
            f"{res.sigma_min[k]:.12g}",
            str(res.status[k]),
            str(res.fallback[k]),
            f"{res.build_time[k]:.3g}",
            f"{res.solve_time[k]:.3g}",
            int(res.iterations[k]),
            int(res.active_rows[k]),
            str(res.active_pairs[k]),
            f"{res.slack_norm[k]:.12g}",
            str(res.reason[k]),
            f"{res.worst_row_violation[k]:.12g}" if res.worst_row_violation is not None else "0",
            str(res.violated_rows[k]) if res.violated_rows is not None else "",
            str(res.python_reason[k]) if res.python_reason is not None else "",
        ]
        if culling:
            row.append(int(res.exact_pairs[k]))
        if res.obstacle_position is not None:
            row += [f"{v:.12g}" for v in res.obstacle_position[k].ravel()]
        for j in range(len(res.task_names)):  # a task without linear (or angular) rows: an empty cell
            row += [_cell(res.task_linear_error[k, j]), _cell(res.task_angular_error[k, j]),
                    _cell(res.task_residual[k, j])]  # fmt: skip
        if res.level_met is not None:
            row += [str(bool(v)).lower() for v in res.level_met[k]]
        writer.writerow(row)
    return buffer.getvalue()


def _cell(value: float) -> str:
    """A CSV cell: the number, or empty where it does not apply (NaN)."""
    return "" if np.isnan(value) else f"{value:.12g}"
