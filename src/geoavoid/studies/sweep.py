r"""Sweeps: one run config, many variations, every controller, on Dask.

A sweep config names a base run config and the axes to vary, each a key of
that config (``potential.kp``, ``potential.threshold``, ``robot.links[*].radius``,
``obstacles[0].center``, ``controllers[1].k``, ``task.initial_joints``, ...),
as a grid (every combination of the listed values) or seeded random samples
(uniform, or log-uniform, between ``low`` and ``high``). Every variation runs
every controller of the base config. Runs are grouped into batches, one Dask
task each, so that scheduling costs little next to the work; by default an
in-process ``LocalCluster`` with one worker per core, or the cluster at
``--scheduler`` (or ``DASK_SCHEDULER_ADDRESS``). numba's kernels are compiled
once per worker process (and cached on disk).

Nothing is lost: each finished batch is written at once
(``rows/batch_<k>.parquet``); started again with the same inputs, a sweep
runs only the batches that are missing; a run that raises is a row with
``status = error`` and the reason; a batch whose worker dies is rescheduled
by Dask. At the end ``results.parquet`` and ``results.csv`` hold every run
exactly once (the varied values, the scenario and controller, and the
columns of ``geoavoid compare``'s ``results.csv``), and ``report.md`` and
the figures summarise them.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._version import inputs_digest
from ..config import build_controllers, build_scenario, read_yaml, validate
from ..engine.simulation import simulate
from ..exceptions import ConfigError, GeoavoidError
from ..files import atomic_write, folder_lock, write_json, write_text
from ..folders import begin_folder, finish_folder, say_resumed
from .comparison import metrics
from .sweep_config import GeneratorConfig, SweepConfig, family, load_sweep, with_values


def _numbers(row: dict[str, Any]) -> dict[str, Any]:
    """The metric columns as numbers: the comparison's "" (no pair, no sample) becomes None (a missing value)."""
    return {k: (None if v == "" and k not in ("error", "status", "controller", "mode", "scenario") else v)
            for k, v in row.items()}  # fmt: skip


def run_generated(
    generator: GeneratorConfig, runs: Sequence[tuple[int, dict[str, Any]]], influence: float
) -> list[dict]:
    """Every soak mode on the generated scenarios of the batch (see :mod:`geoavoid.studies.scenario_families`)."""
    from .scenario_families import controllers, soak_base, soak_scenario

    base = soak_base(generator.threshold, generator.kp)
    rows = []
    for index, values in runs:
        scenario = soak_scenario(base, generator.seed, values["scenario"], generator.duration)
        for controller in controllers():
            row: dict[str, Any] = {"run": index, "axis:scenario": int(values["scenario"]),
                                   "scenario": scenario.name, "controller": controller.name,
                                   "mode": controller.mode}  # fmt: skip
            try:
                result = simulate(scenario, controller)
                row.update(_numbers(metrics(result, influence)))
                row["nan"] = not all(np.all(np.isfinite(x)) for x in (result.q, result.qdot, result.gap, result.H))
            except Exception as err:  # noqa: BLE001 - a crash is a row, the sweep goes on
                row.update(status="error", error=f"{type(err).__name__}: {err}")
            rows.append(row)
    return rows


def _typed(value: Any) -> Any:
    """An axis value as a Parquet cell of its own type: numbers as floats (ints stay ints), lists as lists."""
    if isinstance(value, bool) or isinstance(value, str):
        return value
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return float(value)
    if isinstance(value, (list, tuple)):
        return [_typed(v) for v in value]
    return json.dumps(value)  # anything else (a mapping) as its JSON text


def replay(path: str | Path, index: int, controller: str) -> tuple[Any, Any, str]:
    """Variation ``index`` of the sweep ``path`` simulated again with its controller named ``controller``.

    Returns (scenario, result, the inputs digest of the sweep now): a sweep
    keeps metrics, not trajectories, and the run is deterministic, so this is
    the trajectory the row measured while the digest is the batch's.

    Raises:
        ConfigError: For a soak sweep, an index or a controller the sweep does not have.
    """
    from ..config import ExperimentConfig

    cfg, base_path, base, runs = load_sweep(path)
    if base_path is None:
        raise ConfigError(str(path), "generator", "a soak sweep's rows are replayed by experiments/soak.py --only I")
    if not 0 <= index < len(runs):
        raise ConfigError(str(path), "run", f"expected a run index in 0..{len(runs) - 1}; got {index}")
    data = with_values(base, runs[index])
    experiment = validate(ExperimentConfig, data, base_path)
    scenario = build_scenario(experiment, base_path)
    controllers = {c.name: c for c in build_controllers(experiment, base_path, scenario.robot.nv)}
    if controller not in controllers:
        raise ConfigError(str(path), "controller", f"expected one of {sorted(controllers)}; got {controller!r}")
    return scenario, simulate(scenario, controllers[controller]), _digest(path, base_path)


def run_batch(base: dict, base_path: str, verify: bool, runs: Sequence[tuple[int, dict[str, Any]]],
              influence: float) -> list[dict]:  # fmt: skip
    """Every controller on every variation of the batch; a run that raises is a row with its error.

    Runs on a Dask worker (or in-process): a pure function of its arguments.
    With ``verify``, each run is also measured with coal (:func:`geoavoid.studies.verify.verify_trajectory`):
    ``verified_min_gap_m`` (between samples too), ``verified_penetrates``, ``verified_disagreement_m``.
    """
    from ..config import ExperimentConfig

    rows = []
    for index, values in runs:
        data = with_values(base, values)
        # the values with their types (float, int, list), in the base config's units (its `units` column)
        varied = {f"axis:{k}": _typed(v) for k, v in values.items()} | {"units": base.get("units", "m")}
        try:
            cfg = validate(ExperimentConfig, data, base_path)
            scenario = build_scenario(cfg, base_path)
            controllers = build_controllers(cfg, base_path, scenario.robot.nv)
        except GeoavoidError as err:
            rows.append({"run": index, **varied, "controller": "", "mode": "", "status": "error", "error": str(err)})
            continue
        for controller in controllers:
            row: dict[str, Any] = {"run": index, **varied, "scenario": scenario.name, "controller": controller.name,
                                   "mode": controller.mode}  # fmt: skip
            try:
                result = simulate(scenario, controller)
                row.update(_numbers(metrics(result, influence)))
                if verify:
                    from .verify import verify_trajectory

                    checked = verify_trajectory(scenario, result.t, result.q, result.gap)
                    row.update(verified_min_gap_m=checked["min_gap_m"], verified_penetrates=checked["penetrates"],
                               verified_disagreement_m=checked["max_disagreement_separated_m"])  # fmt: skip
            except Exception as err:  # noqa: BLE001 - a crash is a row, the sweep goes on
                row.update(status="error", error=f"{type(err).__name__}: {err}")
            rows.append(row)
    return rows


def _digest(path: str | Path, base_path: Path | None) -> str:
    """SHA-256 of what a sweep's rows depend on (:func:`~geoavoid._version.inputs_digest`).

    The sweep config, its base config, the files the base reads (URDF, SRDF,
    fitted meshes) and the package's version and code.
    """
    files: list[Path] = [Path(path)]
    if base_path is not None:
        from ..config import ExperimentConfig, input_files

        files += input_files(validate(ExperimentConfig, read_yaml(base_path), base_path), base_path)
    return inputs_digest(files)


#: What ``geoavoid sweep`` writes besides ``rows/``; those of an older sweep that this one does not write are
#: removed, and the table and report go at its start (a folder is complete exactly when it has a manifest).
SWEEP_FILES = ("results.parquet", "results.csv", "report.md", "state.json", "*.png")


def _batch_digest(path: Path) -> str | None:
    """The inputs digest a batch file was computed from (None: unreadable, or written before batches had one)."""
    import pyarrow.parquet as pq

    try:
        column = pq.read_table(path, columns=["inputs_sha256"]).column(0)
        return str(column[0]) if len(column) else None
    except (OSError, KeyError, ValueError):
        return None


#: How long a Dask scheduler has to answer [s] before the sweep ends in one line ...
SCHEDULER_TIMEOUT = 10.0
#: ... and how long it may go without a worker [s].
WORKER_TIMEOUT = 30.0


def _client(scheduler: str | None, workers: int | None, processes: bool):
    from distributed import Client, LocalCluster

    for name in ("distributed", "distributed.scheduler", "distributed.nanny", "distributed.worker", "distributed.core"):
        logging.getLogger(name).setLevel(logging.WARNING)  # its INFO lines are not ours to print
    address = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS")
    if address:
        try:
            client = Client(address, timeout=SCHEDULER_TIMEOUT)
        except (OSError, TimeoutError, ValueError, TypeError) as err:
            what = "--scheduler" if scheduler else "DASK_SCHEDULER_ADDRESS"
            detail = " ".join(str(err).split())[:200]
            raise ConfigError(f"{what} {address}", "", f"no Dask scheduler answered within {SCHEDULER_TIMEOUT:g} s "
                              f"({type(err).__name__}: {detail})") from None  # fmt: skip
        try:
            client.wait_for_workers(1, timeout=WORKER_TIMEOUT)
        except (OSError, TimeoutError):
            client.close()
            raise ConfigError(f"--scheduler {address}", "", f"the scheduler has no worker after {WORKER_TIMEOUT:g} s "
                              "(start one with dask worker ADDRESS)") from None  # fmt: skip
        return client, None
    # One BLAS thread per worker process: the workers are the parallelism (numpy's threads would compete).
    single = {name: "1" for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    extra = {"env": single} if processes else {}
    # No dashboard; its HTTP server (health and metrics routes) still starts, on a free port: on the default 8787 a
    # second sweep on the machine (or anything else there) printed "Port 8787 is already in use".
    cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=processes,
                           dashboard_address=None, scheduler_kwargs={"dashboard_address": ":0"}, **extra)  # fmt: skip
    return Client(cluster), cluster


#: The packages of the ``sweep`` extra, by the module each is imported as.
SWEEP_EXTRA = {"distributed": "dask[distributed]", "pandas": "pandas", "pyarrow": "pyarrow"}


def require_sweep_extra() -> None:
    """Raise one line naming the ``sweep`` extra when one of its packages is not installed.

    Raises:
        GeoavoidError: ``geoavoid sweep needs ...: pip install 'geoavoid[sweep]'``.
    """
    import importlib.util

    missing = [package for module, package in SWEEP_EXTRA.items() if importlib.util.find_spec(module) is None]
    if missing:
        raise GeoavoidError(f"geoavoid sweep needs the sweep extra, which is not installed ({', '.join(missing)} "
                            "missing): pip install 'geoavoid[sweep]' (from a checkout: pip install '.[sweep]')")


def sweep(
    path: str | Path,
    out: str | Path,
    scheduler: str | None = None,
    workers: int | None = None,
    processes: bool = True,
    progress: Callable[[int, int], None] | None = None,
    serial: bool = False,
) -> dict[str, Any]:
    """Run (or resume) the sweep of ``path`` into ``out``; return a summary of what ran.

    Args:
        path: The sweep config.
        out: Output folder.
        scheduler: A Dask scheduler address (``tcp://host:8786``); default
            ``DASK_SCHEDULER_ADDRESS``, else an in-process ``LocalCluster``.
        workers: Workers of the local cluster (default: one per core).
        processes: Local workers as processes (False: threads, for tests).
        progress: Called as ``progress(batches_done, batches)``.
        serial: Run the batches in this process, without Dask (the reference).
    """
    require_sweep_extra()
    cfg, base_path, base, runs = load_sweep(path)
    with folder_lock(out, f"sweep {path}"):
        return _sweep_into(path, Path(out), cfg, base_path, base, runs, scheduler, workers, processes, progress,
                           serial)  # fmt: skip


def _sweep_into(path: str | Path, out_dir: Path, cfg: SweepConfig, base_path: Path | None, base: dict,
                runs: list[dict[str, Any]], scheduler: str | None, workers: int | None, processes: bool,
                progress: Callable[[int, int], None] | None, serial: bool) -> dict[str, Any]:  # fmt: skip
    """The batches, table and report of :func:`sweep`, in the locked ``out_dir``."""
    import pandas as pd

    rows_dir = out_dir / "rows"
    digest = _digest(path, base_path)
    state_path = out_dir / "state.json"
    stale = [f for f in sorted(rows_dir.glob("batch_*.parquet")) if _batch_digest(f) != digest]
    for f in stale:  # each batch is keyed on its own inputs (a rows/ folder alone is not trusted)
        f.unlink()
    batches = [list(enumerate(runs))[k : k + cfg.batch_size] for k in range(0, len(runs), cfg.batch_size)]
    todo = [k for k in range(len(batches)) if not (rows_dir / f"batch_{k:05d}.parquet").is_file()]
    done_before = len(batches) - len(todo)
    say_resumed("batches", {"": len(stale)} if stale else {}, done_before, len(batches), rows_dir,
                "the sweep config, its base config, the base's URDF, SRDF or meshes", out_dir)  # fmt: skip
    # The scheduler answers (or the sweep ends in one line) before anything of this sweep is written.
    client, cluster = _client(scheduler, workers, processes) if todo and not serial else (None, None)
    rows_dir.mkdir(parents=True, exist_ok=True)
    begin_folder(out_dir)
    for name in ("results.parquet", "results.csv", "report.md"):  # an older table is not this sweep's
        (out_dir / name).unlink(missing_ok=True)
    write_json(state_path, {"config": str(Path(path).resolve()), "base": str(base_path or ""), "inputs_sha256": digest})

    task: Callable[..., list[dict]]
    head: tuple[Any, ...]
    if cfg.generator is not None and cfg.generator.kind == "soak":
        task, head = run_generated, (cfg.generator,)
    else:
        task, head = run_batch, (base, str(base_path), cfg.verify)

    def save(k: int, rows: list[dict]) -> None:
        frame = pd.DataFrame(rows).assign(inputs_sha256=digest)
        atomic_write(rows_dir / f"batch_{k:05d}.parquet", lambda tmp: frame.to_parquet(tmp, index=False))

    finished = done_before
    import time

    tasks_start = time.perf_counter()
    if progress is not None:
        progress(finished, len(batches))
    if todo and serial:
        for k in todo:
            save(k, task(*head, batches[k], cfg.influence_distance))
            finished += 1
            if progress is not None:
                progress(finished, len(batches))
    elif todo:
        from distributed import as_completed

        assert client is not None
        try:
            futures = {client.submit(task, *head, batches[k], cfg.influence_distance,
                                     key=f"geoavoid-batch-{digest[:12]}-{k}", retries=2): k for k in todo}  # fmt: skip
            for future in as_completed(futures):
                save(futures[future], future.result())
                finished += 1
                if progress is not None:
                    progress(finished, len(batches))
        except (OSError, TimeoutError) as err:  # the scheduler went away: what is saved stays
            raise GeoavoidError(f"the Dask scheduler stopped answering after {finished} of {len(batches)} batches "
                                f"({type(err).__name__}: {err}); the {finished} batches done are kept in {rows_dir}: "
                                "run the same command again to resume") from None  # fmt: skip
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    tasks_wall = time.perf_counter() - tasks_start
    frames = [pd.read_parquet(rows_dir / f"batch_{k:05d}.parquet") for k in range(len(batches))]
    table = pd.concat(frames, ignore_index=True).sort_values(["run", "controller"], kind="stable")
    atomic_write(out_dir / "results.parquet", lambda tmp: table.to_parquet(tmp, index=False))
    written = [out_dir / "results.parquet", write_text(out_dir / "results.csv", table.to_csv(index=False)), state_path]
    from ..reports.sweep_report import write_report

    rejected = []
    if cfg.generator is not None and cfg.generator.kind == "moving_spheres" and base_path is not None:
        rejected = family(cfg, path, base_path, base).rejected
    written += write_report(cfg, table, out_dir, rejected, base_path)
    finish_folder(out_dir, written, SWEEP_FILES)
    return {"runs": len(runs), "rows": len(table), "batches": len(batches), "resumed_batches": done_before,
            "tasks_wall_s": tasks_wall}  # fmt: skip


def row_label(recorded: Any, index: int) -> str:
    """What a sweep row varies, for its page's title: ``row 7: potential.kp = 1e-05, ... (lengths in mm)``."""

    def shown(value: Any) -> str:
        if isinstance(value, float):
            return f"{value:.4g}"
        if hasattr(value, "__len__") and not isinstance(value, str):
            return "[" + ", ".join(shown(v) for v in value) + "]"
        return str(value)

    values = [f"{key[len('axis:'):]} = {shown(recorded[key])}" for key in recorded.index if key.startswith("axis:")]
    units = recorded.get("units", "m")
    return f"row {index}: " + ", ".join(values) + (f" (lengths in {units})" if values else "")


def load_sweep_row(out_dir: str | Path, row: str | None) -> tuple[Any, list, list[str], str, str]:
    """The scenario and trajectory of one row of a ``geoavoid sweep`` folder (``run:controller``), simulated again.

    A sweep keeps metrics, not trajectories: the row's variation is built
    from the sweep's config and run again (deterministic), and its minimum
    gap is compared with the table's; a difference, or inputs changed since
    the sweep, is a warning. Returns (scenario, [result], warnings, page
    name, :func:`row_label`).
    """
    from ..folders import choose_row, read_study_state, why_stale

    require_sweep_extra()
    import pandas as pd

    folder = Path(out_dir)
    state = read_study_state(folder, "sweep")
    table = pd.read_parquet(folder / "results.parquet")
    table = table[table["status"] != "error"]
    names = [f"{int(r)}:{c}" for r, c in zip(table["run"], table["controller"], strict=True)]
    chosen = choose_row(names, row, folder, "run:controller")
    index, controller = chosen.split(":", 1)
    scenario, result, digest = replay(state["config"], int(index), controller)
    recorded = table.iloc[names.index(chosen)]
    warnings = []
    if recorded.get("inputs_sha256", digest) != digest:
        why = why_stale(folder, "the sweep config, its base config, the base's URDF, SRDF or meshes")
        warnings.append(f"the sweep's inputs changed since this row was computed ({why}): the page shows today's run")
    elif len(result.gap.ravel()) and abs(float(np.min(result.gap)) - float(recorded["min_gap_m"])) > 1e-9:
        warnings.append(f"the run again gives a minimum gap of {float(np.min(result.gap)):.6g} m, the row "
                        f"{float(recorded['min_gap_m']):.6g} m")  # fmt: skip
    return scenario, [result], warnings, f"scene_{index}_{controller}.html", row_label(recorded, int(index))
