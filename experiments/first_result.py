"""Time to a first result: importing geoavoid, and each shipped config's outputs against its simulations.

    python experiments/first_result.py [--out DIR] [--repeats N]

writes ``DIR/first_result.json`` and ``DIR/first_result.md``:

* ``import geoavoid`` and ``import geoavoid.cli`` in a fresh interpreter
  (median wall time of ``--repeats`` runs);
* the paper run as a user starts it, ``geoavoid run configs/paper_simulation.yaml``
  in a fresh interpreter: once on an empty kernel cache (a ``GEOAVOID_CACHE_DIR``
  of its own: the first run after an install, which compiles) and then
  ``--repeats`` times warm; wall and CPU time (the process and the figures'
  processes it forks), medians for the warm runs;
* for every run config of ``configs/`` (those needing the ``robots`` extra
  when it is installed): the wall time of its simulations (every controller,
  the untimed first step that compiles or loads the kernels included) and of
  writing its outputs as ``geoavoid run`` does by default (time series,
  summary, figures, ``scene.html``), and their ratio ``run_over_simulations``
  = (simulations + outputs) / simulations.

The configs run one after the other in one process, so numba's kernels are
compiled (or loaded from its cache) by the first that needs them: the
compile time is reported apart and counted in the simulations.

The package's bytecode is compiled first (``compileall``), as ``pip install .``
does at install: with ``PYTHONDONTWRITEBYTECODE`` set (this machine sets it), every
timed interpreter would otherwise compile geoavoid's hundred modules from source,
a cost no installed user pays.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def compile_bytecode() -> None:
    """Write the bytecode of the geoavoid that runs (``compileall``, as ``pip install .`` does at install)."""
    import geoavoid

    subprocess.run([sys.executable, "-m", "compileall", "-q", str(Path(geoavoid.__file__).parent)], check=True,
                   stdout=subprocess.DEVNULL)  # fmt: skip


def import_time(module: str, repeats: int) -> float:
    """Median wall time [s] of ``python -c 'import <module>'`` in a fresh interpreter."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", f"import {module}"], check=True)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def timed_run(command: list[str], env: dict[str, str]) -> dict[str, float]:
    """Wall and CPU time [s] of ``command`` (its CPU: user + system of it and of every process it waited for)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(command, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return {"wall_s": wall, "cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)}


def paper_runs(repeats: int) -> dict[str, dict[str, float]]:
    """``geoavoid run`` of the paper config: cold (an empty kernel cache), then warm (median of ``repeats``)."""
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as out:
        env = {**os.environ, "GEOAVOID_CACHE_DIR": cache}
        env.pop("NUMBA_CACHE_DIR", None)  # it would take precedence over GEOAVOID_CACHE_DIR
        command = [sys.executable, "-m", "geoavoid", "run", str(ROOT / "configs" / "paper_simulation.yaml"),
                   "--out", out, "--quiet"]  # fmt: skip
        cold = timed_run(command, env)
        warm = [timed_run(command, env) for _ in range(repeats)]
    return {"cold": cold, "warm": {key: statistics.median(w[key] for w in warm) for key in ("wall_s", "cpu_s")}}


def run_configs() -> dict[str, dict]:
    """Simulations and outputs of every shipped run config, as ``geoavoid run`` writes them."""
    from geoavoid.config import build_controllers, build_scenario, load_config
    from geoavoid.engine.simulation import simulate
    from geoavoid.exceptions import ConfigError, GeoavoidError
    from geoavoid.reports.output import write_run

    out: dict[str, dict] = {}
    for path in sorted((ROOT / "configs").glob("*.yaml")):
        try:
            cfg = load_config(path)
            scenario = build_scenario(cfg, path)
        except GeoavoidError as err:  # a comparison config, or the robots extra missing
            what = err.expected if isinstance(err, ConfigError) else str(err).splitlines()[0]
            short = "a comparison config (geoavoid compare)" if "comparison config" in what else what[:120]
            out[path.stem] = {"skipped": short}
            continue
        controllers = build_controllers(cfg, path, scenario.robot.nv)
        start = time.perf_counter()
        results = [simulate(scenario, c) for c in controllers]
        simulations = time.perf_counter() - start
        with tempfile.TemporaryDirectory() as folder:
            start = time.perf_counter()
            write_run(folder, scenario, results, path, paper_figure=cfg.paper_figure, html=True)
            outputs = time.perf_counter() - start
            page = (Path(folder) / "scene.html").stat().st_size
        out[path.stem] = {
            "controllers": len(controllers), "samples": len(results[0].t), "pairs": scenario.pairs.n_pairs,
            "simulations_s": simulations, "compile_s": sum(r.compile_time for r in results), "outputs_s": outputs,
            "run_over_simulations": (simulations + outputs) / simulations, "scene_html_mb": page / 1e6,
        }  # fmt: skip
        print(f"{path.stem}: simulations {simulations:.2f} s, outputs {outputs:.2f} s", file=sys.stderr)
    return out


def markdown(report: dict) -> str:
    """The report as a Markdown table."""
    lines = ["# Time to a first result", "", f"machine: {report['machine']}", "",
             "| import | median wall [s] |", "|---|---:|"]  # fmt: skip
    lines += [f"| `import {m}` | {t:.2f} |" for m, t in report["import_s"].items()]
    runs = report["paper_run"]
    lines += ["", "| `geoavoid run configs/paper_simulation.yaml` | wall [s] | CPU [s] |", "|---|---:|---:|",
              f"| cold (empty kernel cache: compiles) | {runs['cold']['wall_s']:.2f} | {runs['cold']['cpu_s']:.2f} |",
              f"| warm (median of {report['repeats']}) | {runs['warm']['wall_s']:.2f} | {runs['warm']['cpu_s']:.2f} |"]
    lines += ["", "| config | controllers x samples | pairs | simulations [s] (compile) | outputs [s] | "
              "run / simulations | scene.html [MB] |", "|---|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for name, v in report["configs"].items():
        if "skipped" in v:
            lines.append(f"| {name} | skipped: {v['skipped']} | | | | | |")
            continue
        lines.append(f"| {name} | {v['controllers']} x {v['samples']} | {v['pairs']} | {v['simulations_s']:.2f} "
                     f"({v['compile_s']:.2f}) | {v['outputs_s']:.2f} | {v['run_over_simulations']:.2f} | "
                     f"{v['scene_html_mb']:.1f} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Measure and write the report."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/first_result", help="output folder")
    parser.add_argument("--repeats", type=int, default=5, help="fresh interpreters per import (default 5)")
    args = parser.parse_args(argv)
    import platform

    compile_bytecode()
    report = {"machine": f"{platform.processor() or platform.machine()}, {platform.python_version()}",
              "import_s": {m: import_time(m, args.repeats) for m in ("geoavoid", "geoavoid.cli")},
              "repeats": args.repeats, "paper_run": paper_runs(args.repeats),
              "configs": run_configs()}  # fmt: skip
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "first_result.json").write_text(json.dumps(report, indent=2) + "\n")
    (out / "first_result.md").write_text(markdown(report))
    print(markdown(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
