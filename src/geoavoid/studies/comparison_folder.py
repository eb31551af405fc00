"""The folder of ``geoavoid compare``: resumed rows, each run's series, the table, figures and report.

Files: ``results.csv`` (one row per run), ``state.json`` (the inputs' digest
per scenario), ``runs/*.csv`` (each run's time series, as ``geoavoid run`` writes it),
``distances_<scenario>.png``, ``gap_matrix_<scenario>.png``, ``tasks_<scenario>.png``, ``solve_times.png``
and ``report.md``, and last the manifest.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ..scenario import Scenario

#: What ``geoavoid compare`` writes; those of an older comparison that this one does not write are removed (the
#: ``runs/*.npz`` of a compare from before the series were written through the schema among them).
COMPARE_FILES = ("results.csv", "report.md", "state.json", "distances_*.png", "gap_matrix_*.png", "tasks_*.png",
                 "solve_times.png", "runs/*.csv", "runs/*.npz")  # fmt: skip


def series_path(out_dir: Path, key: tuple[str, ...]) -> Path:
    """Where a row's series is kept: ``runs/<scenario>__<controller>__<solver>__<settings>.csv``."""
    return out_dir / "runs" / ("__".join(key) + ".csv")


def save_series(path: Path, result: Any) -> None:
    """A run's time series as ``geoavoid run`` writes it (every column of the schema, ``timeseries.COLUMNS``)."""
    from ..files import write_text

    write_text(path, result.timeseries_csv())


def load_series(path: Path, scenario: Scenario) -> dict[str, Any] | None:
    """What the compare's figures read of a saved series, or None when it cannot be read (the row then runs again).

    ``t`` [s], ``gap`` (samples, pairs) [m] in ``scenario``'s pair order,
    ``solve_time`` [s]; for a task stack also ``task_linear_error`` [m],
    ``task_angular_error`` [rad] (samples, tasks) and ``level_met`` (samples,
    levels), read through the schema (:func:`~geoavoid.timeseries.read_timeseries`).
    """
    import numpy as np

    from ..timeseries import read_timeseries

    pairs = list(scenario.pairs.names)
    stack = scenario.stack
    tasks = [task.name for task in stack.tasks] if stack is not None else []
    levels = [str(p) for p in stack.priorities] if stack is not None else []
    names = ["t", "solve_time", *(f"gap_{p}" for p in pairs)]
    names += [f"task_{n}_{kind}_error" for kind in ("linear", "angular") for n in tasks]
    names += [f"level_{p}_met" for p in levels]
    try:
        cols = read_timeseries(path, names)
    except (OSError, KeyError, ValueError):
        return None
    n = len(cols["t"])

    def stacked(columns: list[str], dtype: type = float) -> np.ndarray:
        return np.column_stack([cols[c] for c in columns]) if columns else np.zeros((n, 0), dtype=dtype)

    data = {"t": cols["t"], "solve_time": cols["solve_time"], "gap": stacked([f"gap_{p}" for p in pairs])}
    if stack is not None:  # a task stack: its errors and levels met, for tasks_<scenario>.png
        data["task_linear_error"] = stacked([f"task_{t}_linear_error" for t in tasks])
        data["task_angular_error"] = stacked([f"task_{t}_angular_error" for t in tasks])
        data["level_met"] = stacked([f"level_{p}_met" for p in levels], bool)
    return data


def write_comparison(comparison: Any, config: str, out_dir: Path, quiet: bool = False) -> int:
    """Run what ``out_dir`` lacks of the matrix, then write the table, figures and report; 0 when done.

    ``out_dir`` is locked by the caller. A row is served from an earlier run only
    when its inputs' digest is the same and its series is there; what is
    discarded or resumed is said on stderr.
    """
    import numpy as np

    from ..files import write_json, write_text
    from ..folders import begin_folder, finish_folder, say_resumed
    from ..progress import Progress
    from ..reports.comparison_report import plot_solve_times, read_results_csv, report_markdown, results_csv
    from ..reports.figures import plot_gap_matrix, plot_gaps, plot_tasks
    from ..reports.output import versions
    from .comparison import COLUMNS, run_matrix

    digests = {name: comparison.inputs_digest(name) for name in comparison.scenarios}
    state_path = out_dir / "state.json"
    done: dict[tuple[str, str, str, str], dict[str, Any]] = {}
    stale: dict[str, int] = {}
    if (out_dir / "results.csv").is_file():
        try:
            previous = read_results_csv(out_dir / "results.csv")
        except (OSError, ValueError):
            previous = []
        keys = {run.key for run in comparison.runs}
        for row in previous:
            key = (row.get("scenario", ""), row.get("controller", ""), row.get("solver", ""), row.get("settings", ""))
            if key not in keys:
                continue
            if row.get("inputs_sha256") != digests.get(key[0]):  # each row is keyed on its own inputs
                stale[key[0]] = stale.get(key[0], 0) + 1  # its inputs changed: run it again
                continue
            has_series = series_path(out_dir, key).is_file()
            if row["status"] == "error" or (row["status"] in ("ok", "stopped") and has_series):
                done[key] = row
        say_resumed("rows", stale, len(done), len(comparison.runs), out_dir / "results.csv",
                    "the comparison config, the scenario config, its URDF, SRDF or meshes", out_dir)  # fmt: skip
    out_dir.mkdir(parents=True, exist_ok=True)
    begin_folder(out_dir)  # incomplete until the report is written
    write_json(state_path, {"config": str(Path(config).resolve()), "inputs_sha256": digests})
    rows: dict[tuple[str, str, str, str], dict[str, Any]] = dict(done)
    progress = Progress("compare", unit="runs", quiet=quiet)
    total = len(comparison.runs)

    def starting(run: Any) -> None:
        progress.describe(f"{run.scenario} / {run.controller} / {run.solver}" + (
            f" ({run.settings})" if run.settings not in ("-", "default") else ""))  # fmt: skip

    for i, (run, row, result) in enumerate(run_matrix(comparison, done, on_start=starting)):
        if result is not None:
            save_series(series_path(out_dir, run.key), result)
        rows[run.key] = row
        ordered = [rows[r.key] for r in comparison.runs if r.key in rows]
        write_text(out_dir / "results.csv", results_csv(ordered, COLUMNS))
        progress(i + 1, total)
    ordered = read_results_csv(out_dir / "results.csv")
    written = [out_dir / "results.csv", state_path]
    kept = {(r["scenario"], r["controller"], r["solver"], r["settings"]) for r in ordered if r["status"] != "error"}
    written += [series_path(out_dir, key) for key in kept if series_path(out_dir, key).is_file()]
    # Figures: the gaps of every controller per scenario (QP from the first solver that finished).
    solve_times: dict[str, list[np.ndarray]] = {}
    for scenario_name, scenario in comparison.scenarios.items():
        series: dict[str, dict[str, Any]] = {}
        for run in comparison.runs:
            if run.scenario != scenario_name:
                continue
            data = load_series(series_path(out_dir, run.key), scenario)
            if data is None:
                continue
            if run.mode == "qp":
                label = run.solver if run.settings == "default" else f"{run.solver}/{run.settings}"
                solve_times.setdefault(label, []).append(data["solve_time"])
            if run.controller not in series:
                series[run.controller] = data
        if series:
            gaps = {name: (data["t"], data["gap"]) for name, data in series.items()}
            matrix = f"gap_matrix_{scenario_name}.png"
            written.append(plot_gaps(
                f"{scenario_name}: surface gap of the closest pairs, every controller (0 = contact)",
                scenario.pairs.names, scenario.robot.link_names, gaps, out_dir / f"distances_{scenario_name}.png",
                scenario.pairs.margin, matrix,
            ))  # fmt: skip
            written.append(plot_gap_matrix(f"{scenario_name}: smallest gap of each pair", scenario.pairs.names,
                                           scenario.robot.link_names, gaps, out_dir / matrix,
                                           scenario.pairs.margin))  # fmt: skip
        if scenario.stack is not None and series and all("level_met" in d for d in series.values()):
            runs = [SimpleNamespace(controller=name, **data) for name, data in series.items()]
            written.append(plot_tasks(scenario, runs, out_dir / f"tasks_{scenario_name}.png"))  # type: ignore[arg-type]
    if solve_times:
        written.append(plot_solve_times({k: np.concatenate(v) for k, v in solve_times.items()},
                                        out_dir / "solve_times.png"))  # fmt: skip
    written.append(write_text(out_dir / "report.md", report_markdown(comparison, ordered, versions())))
    finish_folder(out_dir, written, COMPARE_FILES)
    failed = [r for r in ordered if r["status"] != "ok"]
    print(f"{len(ordered)} runs, {len(failed)} not ok; results written to {out_dir}/")
    return 0


def load_compare_row(out_dir: str | Path, row: str | None) -> tuple[Scenario, list, list[str], str]:
    """The scenario, the saved trajectory and warnings of one row of a ``geoavoid compare`` folder, and its page name.

    ``row``: ``scenario/controller[/solver[/settings]]`` (the shortest unique
    prefix is enough). A row whose inputs changed since the comparison (its
    ``inputs_sha256``) is drawn with a warning.
    """
    from ..exceptions import ConfigError
    from ..folders import choose_row, read_study_state, why_stale
    from ..reports.comparison_report import read_results_csv
    from ..timeseries import read_trajectory
    from .comparison import prepare

    folder = Path(out_dir)
    state = read_study_state(folder, "compare")
    rows = [r for r in read_results_csv(folder / "results.csv") if r["status"] != "error"]
    keys = {"/".join(k for k in (r["scenario"], r["controller"], r["solver"], r["settings"]) if k not in ("-",)): r
            for r in rows}  # fmt: skip
    chosen = keys[choose_row(list(keys), row, folder, "scenario/controller[/solver[/settings]]")]
    key = (chosen["scenario"], chosen["controller"], chosen["solver"], chosen["settings"])
    series = series_path(folder, key)
    comparison = prepare(state["config"])
    scenario = comparison.scenarios[key[0]]
    try:
        t, q = read_trajectory(series, scenario.robot.nq)
    except (OSError, ValueError, KeyError):
        raise ConfigError(str(series), "q", "no saved trajectory (a comparison from before they were kept, or a "
                          "row that failed): run geoavoid compare again") from None  # fmt: skip
    warnings = []
    if chosen.get("inputs_sha256") != comparison.inputs_digest(key[0]):
        why = why_stale(folder, "the comparison config, the scenario config, its URDF, SRDF or meshes")
        warnings.append(f"the inputs of {key[0]} changed since the comparison ({why}): the page shows the saved "
                        "trajectory in today's scenario")  # fmt: skip
    label = "/".join(k for k in key[1:] if k not in ("-", "default"))
    name = "scene_" + "__".join(k for k in key if k not in ("-",)).replace("/", "_") + ".html"
    return scenario, [SimpleNamespace(controller=label, t=t, q=q)], warnings, name
