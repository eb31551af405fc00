"""The plain-text table ``geoavoid run`` prints: per controller and pair, distances, penetration, speed, task error.

Lengths in mm, speeds in rad/s (``summary.json`` has every number in SI units).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..results import SimulationResult

#: With more pairs than this, the table shows each controller's closest ones only.
TABLE_PAIRS = 12
#: How many of the closest pairs it then shows.
TABLE_CLOSEST = 5


def summary_table(results: Sequence[SimulationResult]) -> str:
    """A plain-text table: per controller and pair, centre distances, min gap, penetration, peak speed and task error.

    With more than ``TABLE_PAIRS`` pairs, each controller shows its
    ``TABLE_CLOSEST`` closest pairs (smallest gap first) and says how many it
    leaves out; ``summary.json`` has every pair.
    """
    width = max([24] + [len(name) for res in results for name in res.pair_names[:TABLE_PAIRS]])
    if any(len(res.pair_names) > TABLE_PAIRS for res in results):  # the closest pairs only: any may be shown
        width = max([width] + [len(name) for res in results for name in res.pair_names])
    stacked = any(res.level_summary() for res in results)
    last = [_levels_met(res) if stacked else _max_ee_error(res) for res in results]
    last_width = max([11] + [len(x) for x in last])
    header = (
        f"{'controller':<22} {'pair':<{width}} {'centre t=0':>11} {'centre end':>11} {'min gap':>9} {'penetrates':>12}"
        f" {'max|qdot|':>10} {'levels met' if stacked else 'max ee err':>{last_width}}"
    )
    lines = [header, "-" * len(header)]
    bounds_shown = False
    for res, ee in zip(results, last, strict=True):
        if len(res.t) == 0:
            lines.append(f"{res.controller:<22} stopped before the first step: {res.stopped}")
            continue
        shown = list(range(len(res.pair_names)))
        if len(shown) > TABLE_PAIRS:
            shown = sorted(shown, key=lambda j: float(res.gap[:, j].min()))[:TABLE_CLOSEST]
        for j in shown:
            name = res.pair_names[j]
            s = res.pair_summary(j)
            first = s["first_penetration_t"]
            pen = f"from {first:.3f} s" if first is not None else "no"
            # ">": a culled pair's recorded lower bound (broad phase: its gap above the margin), not its value
            start, end, low = (g > res.broad_phase_margin for g in (res.gap[0, j], res.gap[-1, j], res.gap[:, j].min()))
            bounds_shown = bounds_shown or start or end or low
            lines.append(
                f"{res.controller:<22} {name:<{width}} {_mm(s['centre_distance_m']['initial'], start, 2):>8} mm"
                f" {_mm(s['centre_distance_m']['final'], end, 2):>8} mm {_mm(s['gap_m']['min'], low, 1):>6} mm"
                f" {pen:>12} {res.qdot_norm.max():>10.3f} {ee:>{last_width}}"
            )
        if len(shown) < len(res.pair_names):
            lines.append(f"{res.controller:<22} ... its {len(shown)} closest of {len(res.pair_names)} pairs "
                         "(every pair in summary.json)")  # fmt: skip
    if bounds_shown:
        lines.append("(>: a lower bound: the broad phase culled the pair there, its gap above the margin)")
    if stacked:
        lines.append("(lengths in mm, |qdot| in rad/s; levels met: the samples in which each priority level was met, "
                     "level 1 first; every task's errors are in summary.json and tasks.png)")  # fmt: skip
    else:
        lines.append("(lengths in mm, |qdot| in rad/s; max ee err: the largest end-effector position error of the run)")
    return "\n".join(lines)


def _mm(value: float, bound: bool, digits: int) -> str:
    """``value`` [m] in mm with ``digits`` decimals, after ">" where it is a lower bound."""
    return f"{'>' if bound else ''}{value * 1e3:.{digits}f}"


def _max_ee_error(res: SimulationResult) -> str:
    """The largest end-effector position error of a run, "<x> mm"."""
    errors = res.ee_position_error
    ee = float(np.nanmax(errors)) * 1e3 if len(errors) and not np.all(np.isnan(errors)) else float("nan")
    return f"{ee:.2f} mm"


def _levels_met(res: SimulationResult) -> str:
    """Per priority level, in how many samples it was met: "401/401 388/401" (from ``level_summary``)."""
    return " ".join(f"{lv['samples_met']}/{lv['samples']}" for lv in res.level_summary().values())
