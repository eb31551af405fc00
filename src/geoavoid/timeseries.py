"""A run's time series as CSV: ``timeseries_<controller>.csv``, one row per sample ``t_k = k dt``.

:data:`COLUMNS` declares every column once: its name (a family, one column
per pair, joint, moving obstacle, task or level, has ``{}`` for the item),
its unit, its type and where its values come from in a
:class:`~geoavoid.results.SimulationResult`. The CSV writer walks it, and
:func:`column_units` gives a run's columns with their units, and
:func:`read_timeseries` reads columns back as their declared types; a cell
that does not apply (NaN: a task without linear rows) is empty.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np


def _g(value: Any) -> str:
    return f"{value:.12g}"


def _cell(value: float) -> str:
    """A CSV cell: the number, or empty where it does not apply (NaN)."""
    return "" if np.isnan(value) else f"{value:.12g}"


@dataclass(frozen=True)
class Column:
    """One column: ``name`` [``unit``] of ``dtype`` (float, int, str, bool); ``value(res)`` (N,), or (N, items).

    ``fmt`` writes one cell; ``when(res)`` says whether a run has the column.
    """

    name: str
    unit: str
    dtype: str
    value: Callable[[Any], Any]
    fmt: Callable[[Any], str] = _g
    when: Callable[[Any], bool] = lambda res: True


@dataclass(frozen=True)
class Family:
    """Columns repeated per item (each item's columns side by side): ``items(res)`` names them."""

    items: Callable[[Any], Sequence[str]]
    columns: tuple[Column, ...]


def _culled(res: Any) -> bool:
    return math.isfinite(res.broad_phase_margin) and res.exact_pairs is not None


def _or(attr: str, default: Any) -> Callable[[Any], Any]:
    """The result's ``attr``, or ``default`` per sample where the result has none (an older record)."""
    return lambda res: getattr(res, attr) if getattr(res, attr) is not None else np.full(len(res.t), default, object)


def _axis(i: int) -> Callable[[Any], Any]:
    return lambda res: res.obstacle_position[:, :, i]


#: Every column of ``timeseries_<controller>.csv``, in order.
COLUMNS: tuple[Column | Family, ...] = (
    Column("t", "s", "float", lambda res: res.t, lambda v: f"{v:.6f}"),
    Family(lambda res: [str(i + 1) for i in range(res.q.shape[1])],
           (Column("q{}", "rad or m", "float", lambda res: res.q),)),
    Family(lambda res: res.pair_names, (Column("centre_{}", "m", "float", lambda res: res.centre),
                                        Column("gap_{}", "m", "float", lambda res: res.gap))),
    Column("H", "", "float", lambda res: res.H),
    Column("ee_position_error", "m", "float", lambda res: res.ee_position_error, _cell),  # a stack's first task
    Column("ee_orientation_error", "rad", "float", lambda res: res.ee_orientation_error, _cell),
    Column("qdot_norm", "rad/s", "float", lambda res: res.qdot_norm),
    Column("sigma_min", "", "float", lambda res: res.sigma_min),
    Column("status", "", "str", lambda res: res.status, str),
    Column("fallback", "", "str", lambda res: res.fallback, str),
    Column("build_time", "s", "float", lambda res: res.build_time, lambda v: f"{v:.3g}"),
    Column("solve_time", "s", "float", lambda res: res.solve_time, lambda v: f"{v:.3g}"),
    Column("iterations", "", "int", lambda res: res.iterations, lambda v: str(int(v))),
    Column("active_rows", "", "int", lambda res: res.active_rows, lambda v: str(int(v))),
    Column("active_pairs", "", "str", lambda res: res.active_pairs, str),
    Column("slack_norm", "m/s", "float", lambda res: res.slack_norm),
    Column("failure_reason", "", "str", lambda res: res.reason, str),
    Column("worst_row_violation", "m/s", "float", _or("worst_row_violation", 0.0)),
    Column("violated_rows", "", "str", _or("violated_rows", ""), str),
    Column("python_path", "", "str", _or("python_reason", ""), str),
    Column("exact_pairs", "", "int", lambda res: res.exact_pairs, lambda v: str(int(v)), _culled),
    Family(lambda res: res.moving_obstacles if res.obstacle_position is not None else (),
           (Column("{}_x", "m", "float", _axis(0)), Column("{}_y", "m", "float", _axis(1)),
            Column("{}_z", "m", "float", _axis(2)))),
    Family(lambda res: res.task_names, (
        Column("task_{}_linear_error", "m", "float", lambda res: res.task_linear_error, _cell),
        Column("task_{}_angular_error", "rad", "float", lambda res: res.task_angular_error, _cell),
        Column("task_{}_residual", "m/s or rad/s", "float", lambda res: res.task_residual, _cell))),
    Family(lambda res: [str(p) for p in res.level_priorities] if res.level_met is not None else (),
           (Column("level_{}_met", "", "bool", lambda res: res.level_met, lambda v: str(bool(v)).lower()),)),
)  # fmt: skip


_G = "{:.12g}".format


def _formatted(fmt: Callable[[Any], str], values: Any) -> list[str]:
    """The cells of one column: ``fmt`` of each value.

    The two number formats run on Python floats in one pass: the same text as
    ``fmt`` on each NumPy scalar, in about a third of the time (612,000 cells
    of a Panda run took 0.4 s).
    """
    if fmt is _g:
        return list(map(_G, np.asarray(values).tolist()))
    if fmt is _cell:
        return ["" if v != v else _G(v) for v in np.asarray(values, dtype=float).tolist()]  # v != v: NaN
    return [fmt(v) for v in values]


def _cells(res: Any) -> tuple[list[str], list[list[str]]]:
    """The header and, per column, its cells, walking :data:`COLUMNS`."""
    header: list[str] = []
    columns: list[list[str]] = []
    for entry in COLUMNS:
        if isinstance(entry, Column):
            if entry.when(res):
                header.append(entry.name)
                columns.append(_formatted(entry.fmt, entry.value(res)))
            continue
        items = list(entry.items(res))
        values = [np.asarray(c.value(res)) if items else None for c in entry.columns]
        for j, item in enumerate(items):
            for c, v in zip(entry.columns, values, strict=True):
                header.append(c.name.format(item))
                columns.append(_formatted(c.fmt, v[:, j]))
    return header, columns


def timeseries_csv(res: Any) -> str:
    """The time series of a run (a :class:`~geoavoid.results.SimulationResult`) as CSV text, one row per sample."""
    header, columns = _cells(res)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(zip(*columns, strict=True) if columns and len(res.t) else [])
    return buffer.getvalue()


def column_units(res: Any) -> dict[str, str]:
    """Each column of a run's CSV with its unit, in order (what a reader needs besides the header)."""
    out: dict[str, str] = {}
    for entry in COLUMNS:
        if isinstance(entry, Column):
            if entry.when(res):
                out[entry.name] = entry.unit
            continue
        for item in entry.items(res):
            for c in entry.columns:
                out[c.name.format(item)] = c.unit
    return out


def declared(name: str) -> Column:
    """The declaration of CSV column ``name`` (``gap_upper_arm-sphere`` is the family column ``gap_{}``).

    Raises:
        KeyError: If no column of :data:`COLUMNS` has that name.
    """
    for entry in COLUMNS:
        for c in (entry,) if isinstance(entry, Column) else entry.columns:
            head, _, tail = c.name.partition("{}")
            if name == c.name or ("{}" in c.name and name.startswith(head) and name.endswith(tail)
                                  and len(name) > len(head) + len(tail)):  # fmt: skip
                return c
    raise KeyError(name)


def _parse(cells: list[str], dtype: str) -> np.ndarray:
    """Cells as an array of ``dtype`` (float: an empty cell is NaN, a cell that does not apply)."""
    if dtype == "float":
        return np.array([float(v) if v != "" else np.nan for v in cells], dtype=float)
    if dtype == "int":
        return np.array([int(v) for v in cells], dtype=np.int64)
    if dtype == "bool":
        if any(v not in ("true", "false") for v in cells):
            raise ValueError("expected true or false")
        return np.array([v == "true" for v in cells], dtype=bool)
    return np.array(cells, dtype=object)


def read_timeseries(path: Any, names: Sequence[str]) -> dict[str, np.ndarray]:
    """Columns ``names`` of a ``timeseries_<controller>.csv``, each an array of its declared type (:data:`COLUMNS`).

    The reader of what :func:`timeseries_csv` writes (``geoavoid view`` and
    ``geoavoid verify`` read the runs through it).

    Raises:
        OSError: If the file cannot be read.
        KeyError: If a column is not declared, or not in the file.
        ValueError: If a cell is not of its column's type.
    """
    types = {name: declared(name).dtype for name in names}
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    header = set(rows[0]) if rows else set()
    missing = [n for n in names if rows and n not in header]
    if missing:
        raise KeyError(f"no column {missing[0]!r}")
    return {n: _parse([r[n] for r in rows], types[n]) for n in names}


def read_trajectory(path: Any, nq: int) -> tuple[np.ndarray, np.ndarray]:
    """A saved series' ``t`` [s] and ``q`` (samples, ``nq``) [rad or m], through :func:`read_timeseries`.

    Raises:
        OSError, KeyError, ValueError: As :func:`read_timeseries`.
    """
    names = ["t", *(f"q{i + 1}" for i in range(nq))]
    series = read_timeseries(path, names)
    q = np.column_stack([series[n] for n in names[1:]]) if len(series["t"]) and nq else np.zeros((len(series["t"]), nq))
    return series["t"], q
