"""Runs per second of ``geoavoid sweep`` with 1 and 2 Dask workers, and the per-task overhead.

    python experiments/sweep_benchmark.py [--out DIR]

Runs ``configs/sweeps/paper_gains.yaml`` (75 variations x 2 controllers) on a
local cluster of 1 and then 2 worker processes, each from an empty output
folder, after one untimed warm-up sweep (so numba's disk cache is warm); and
the same sweep with one run per batch against batches of 5, on one worker, for
the cost of scheduling a task. Runs per second are of the task phase (the
batches on the workers); the whole sweep adds validating every variation and
writing the table and the report. Each cluster is started and its workers warmed
(imports, numba's kernels) before the clock starts. Writes ``sweep_benchmark.json``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import yaml

from geoavoid.studies.sweep import sweep

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "sweeps" / "paper_gains.yaml"


def _warm() -> None:
    """On a worker: import geoavoid and take one step, so numba's kernels are loaded before the clock starts."""
    from geoavoid import GradientProjection, load_scenario, simulate

    scenario = load_scenario(ROOT / "configs" / "paper_simulation.yaml")
    simulate(scenario, GradientProjection("gp", 1.0))


def timed(config: Path, workers: int) -> tuple[float, float]:
    """Wall times [s] of the sweep of ``config`` on ``workers`` local worker processes (whole, task phase).

    The cluster's start and each worker's first import and kernel load are
    one-off costs of a sweep, not of its throughput: they stay out of the time.
    """
    from distributed import Client, LocalCluster

    out = Path(tempfile.mkdtemp())
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            client.run(_warm)
            try:
                start = time.perf_counter()
                summary = sweep(config, out, scheduler=cluster.scheduler_address)
                return time.perf_counter() - start, summary["tasks_wall_s"]
            finally:
                shutil.rmtree(out, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    """Command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/sweep_benchmark")
    args = parser.parse_args(argv)
    cfg = yaml.safe_load(CONFIG.read_text())
    n_rows = 1
    for axis in cfg["axes"]:
        n_rows *= len(axis["values"])
    n_rows *= 2  # controllers of the base config
    timed(CONFIG, 1)  # warm-up: numba's disk cache
    one_all, one = timed(CONFIG, 1)
    two_all, two = timed(CONFIG, 2)
    single = dict(cfg, batch_size=1, base=str((CONFIG.parent / cfg["base"]).resolve()))
    tmp = Path(tempfile.mkdtemp()) / "single.yaml"
    tmp.write_text(yaml.safe_dump(single))
    _, one_per_task = timed(tmp, 1)
    result = {
        "runs": n_rows,
        "sweep_wall_s": {"1_worker": one_all, "2_workers": two_all},
        "task_phase_wall_s": {"1_worker": one, "2_workers": two, "1_worker_one_run_per_task": one_per_task},
        "runs_per_s": {"1_worker": n_rows / one, "2_workers": n_rows / two},
        "speedup_2_over_1": one / two,
        "overhead_per_task_s": (one_per_task - one) / (n_rows / 2 - n_rows / 2 / cfg["batch_size"]),
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep_benchmark.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
