"""The comparison report: ``results.csv``, ``report.md`` and figures.

Solve times are summarised per (solver, settings) by the shifted geometric
mean of the per-run median solve time, in microseconds with a shift of
10 us, normalised to the best solver (qpbenchmark's measure):

.. math:: \\mathrm{sgm}(t) = \\exp\\Big(\\frac1N \\sum_i \\log(t_i + 10)\\Big) - 10
"""

from __future__ import annotations

import csv
import hashlib
import io
import os
import platform
from collections import defaultdict
from collections.abc import Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..results import samples_text  # noqa: E402
from .figures import save_figure  # noqa: E402

SHIFT_US = 10.0


def cpu_name() -> str:
    """The CPU model, from /proc/cpuinfo where there is one."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> str:
    """One line naming the CPU, its cores and the OS."""
    return f"{cpu_name()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}"


def results_csv(rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> str:
    """Rows as CSV text with ``columns`` (:data:`~geoavoid.studies.comparison.COLUMNS`)."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(columns), lineterminator="\n", extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _cell(row.get(k, "")) for k in columns})
    return buffer.getvalue()


def _cell(value: Any) -> Any:
    if isinstance(value, float):
        return "" if not np.isfinite(value) else f"{value:.9g}"
    return value


def read_results_csv(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a ``results.csv`` (as strings)."""
    with open(path, encoding="utf-8", newline="") as f:
        return list(csv.DictReader(f))


def shifted_geometric_mean(values_us: Sequence[float], shift: float = SHIFT_US) -> float:
    """Shifted geometric mean of times in [us]."""
    x = np.asarray(values_us, dtype=float)
    return float(np.exp(np.mean(np.log(x + shift))) - shift)


def _f(row: dict[str, Any], key: str) -> float:
    try:
        return float(row[key])
    except (KeyError, TypeError, ValueError):
        return float("nan")


def solver_ranking(rows: Sequence[dict[str, Any]]) -> list[tuple[str, float, float, int, int]]:
    """(solver/settings, sgm [us], ratio to best, runs, failed runs) of QP rows, best first.

    Only scenarios x controllers that every solver finished are compared, so
    each solver is measured on the same problems.
    """
    qp = [r for r in rows if r.get("mode") == "qp"]
    by_solver: dict[str, dict[tuple[str, str], float]] = defaultdict(dict)
    failed: dict[str, int] = defaultdict(int)
    for r in qp:
        key = f"{r['solver']}/{r['settings']}" if r["settings"] != "default" else r["solver"]
        if r["status"] == "ok":
            by_solver[key][(r["scenario"], r["controller"])] = _f(r, "solve_time_median_s") * 1e6
        else:
            failed[key] += 1
            by_solver.setdefault(key, {})
    if not by_solver:
        return []
    common = set.intersection(*(set(v) for v in by_solver.values())) if by_solver else set()
    table = []
    for key, times in by_solver.items():
        values = [times[c] for c in sorted(common)]
        table.append((key, shifted_geometric_mean(values) if values else float("nan"), len(values), failed[key]))
    finite = [t[1] for t in table if np.isfinite(t[1])]
    best = min(finite) if finite else float("nan")
    ranked = [(k, g, g / best if best > 0 else float("nan"), n, fl) for k, g, n, fl in table]
    return sorted(ranked, key=lambda t: (not np.isfinite(t[1]), t[1]))


def report_markdown(comparison: Any, rows: Sequence[dict[str, Any]], versions: dict[str, str]) -> str:
    """The Markdown report of ``comparison``.

    ``comparison`` is a :class:`~geoavoid.studies.comparison.Comparison` (the
    reports read the studies' results and never import them).
    """
    cfg = comparison.config
    sha = hashlib.sha256(Path(comparison.path).read_bytes()).hexdigest()
    lines = [
        f"# Solver comparison: {cfg.name or Path(comparison.path).stem}",
        "",
        f"- config: `{comparison.path}` (sha256 `{sha[:16]}...`)",
        f"- date: {datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}",
        f"- machine: {machine()}",
        "- versions: " + ", ".join(f"{k} {v}" for k, v in versions.items()),
        f"- scenarios: {', '.join(comparison.scenarios)}; solvers: {', '.join(comparison.solvers)}",
        "- solver settings: "
        + (
            "; ".join(
                f"{s}/{p}: {d or 'defaults'}"
                for s, profiles in cfg.solver_settings.items()
                for p, d in profiles.items()
            )
            or "solver defaults"
        ),
        "",
        "Lengths in mm, times in microseconds (per step, median / p95 / p99; for min-norm and gradient projection "
        "the step's linear algebra); `chattering` is the sum over the run of |qdot(k+1) - qdot(k)| [rad/s]; "
        "`fail` counts samples whose first QP solve failed, `fb` those that fell back to gradient projection.",
        "",
    ]
    by_scenario: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        by_scenario[r["scenario"]].append(r)
    for scenario, srows in by_scenario.items():
        stacked = any(r.get("levels_met") for r in srows)  # a task stack: the levels met say more than one task's error
        task_columns = "levels met (samples, level 1 first)" if stacked else "max ee err | rms ee err"
        lines += [
            f"## {scenario}",
            "",
            f"| controller | solver | status | min gap | penetrates | {task_columns} | max qdot [rad/s] | chattering | "
            "solve median / p95 / p99 | fail | fb |",
            "|---|---|---|---:|---|" + ("---:|" if stacked else "---:|---:|") + "---:|---:|---:|---:|---:|",
        ]
        for r in srows:
            solver = r["solver"] if r["settings"] in ("-", "default") else f"{r['solver']}/{r['settings']}"
            if stacked:
                task = " ".join(f"{k}/{r['samples']}" for k in str(r.get("levels_met", "")).split())
            else:
                task = f"{_f(r, 'max_ee_error_m') * 1e3:.3f} | {_f(r, 'rms_ee_error_m') * 1e3:.3f}"
            lines.append(
                f"| {r['controller']} | {solver} | {r['status']} | {_f(r, 'min_gap_m') * 1e3:.2f} | {r['penetrates']} "
                f"| {task} | {_f(r, 'max_qdot_norm_rad_s'):.3f} "
                f"| {_f(r, 'chattering'):.3f} | {_f(r, 'solve_time_median_s') * 1e6:.0f} / {_f(r, 'solve_time_p95_s') * 1e6:.0f} "
                f"/ {_f(r, 'solve_time_p99_s') * 1e6:.0f} | {r['failed_samples']} | {r['fallback_samples']} |"
            )
        lines.append("")
    ranking = solver_ranking(rows)
    if ranking:
        lines += [
            "## Solve time by solver",
            "",
            f"Shifted geometric mean (shift {SHIFT_US:g} us) of the per-run median solve time over the "
            "QP runs every solver finished, normalised to the best.",
            "",
            "A solve time is the solver call on geoavoid's architecture path, the same for every run: "
            "`daqp.solve` (daqp's own Python API), OSQP set up once per problem shape and updated after, "
            "`qpsolvers.solve_problem` for the others. For the one-task `task:` configs `geoavoid run` calls "
            "daqp's C function directly (the fused path), about 2 us faster per step, and so does a task stack's "
            "cascade (from compiled code, 3 to 7 us faster per QP). See the benchmark.",
            "",
            "| solver | shifted geometric mean [us] | ratio to best | runs | failed runs |",
            "|---|---:|---:|---:|---:|",
        ]
        for key, sgm, ratio, n, failed in ranking:
            lines.append(f"| {key} | {sgm:.1f} | {ratio:.2f} | {n} | {failed} |")
        lines.append("")
    failures = [r for r in rows if r["status"] != "ok" or str(r.get("failed_samples", "0")) not in ("0", "")]
    lines += ["## What failed and why", ""]
    if not failures:
        lines.append("Nothing: every run finished and every QP step was solved at the first attempt.")
    for r in failures:
        lines.append(f"- {r['scenario']} / {r['controller']} / {r['solver']}: {r['status']}: {failure_text(r)}")
    lines.append("")
    return "\n".join(lines)


def failure_text(row: dict[str, Any]) -> str:
    """What a run's failed first solves became: relaxed, least violation, gradient projection, skipped, retried.

    The run's error instead, if it stopped. A failed first solve that is none of the first four is a level QP
    solved on its second attempt (daqp's larger ``eps_prox``).
    """
    if row.get("error"):
        return str(row["error"])
    n = {k: int(float(row.get(k) or 0)) for k in ("failed_samples", "relaxed_samples", "least_violation_samples",
                                                  "fallback_samples", "level_skipped_samples")}  # fmt: skip
    again = n["failed_samples"] - sum(v for k, v in n.items() if k != "failed_samples")
    became = [(n["relaxed_samples"], "relaxed"), (n["least_violation_samples"], "took the least violation of the rows "
              "and the box"), (n["fallback_samples"], "fell back to gradient projection"),
              (n["level_skipped_samples"], "kept the levels above a failed level QP"),
              (again, "solved a level QP on a second attempt")]  # fmt: skip
    said = ", ".join(f"{count} {what}" for count, what in became if count > 0)  # what happened, not what did not
    return f"{samples_text(n['failed_samples'])} failed at the first solve" + (f": {said}" if said else "")


def plot_solve_times(times: dict[str, np.ndarray], path: Path) -> Path:
    """Distribution of the per-step solve time [us] of each solver (QP runs pooled)."""
    fig, ax = plt.subplots(figsize=(max(5, 1.1 * len(times) + 2), 4.5))
    labels = list(times)
    ax.boxplot([np.maximum(times[k] * 1e6, 1e-3) for k in labels], whis=(1, 99), showfliers=False)
    ax.set_xticks(range(1, len(labels) + 1), labels, rotation=30, ha="right")
    ax.set_yscale("log")
    ax.set_ylabel("solve time per step [us] (whiskers p1-p99)")
    ax.set_title("QP solve time by solver")
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path, dpi=110)
