"""Time to a first result: importing geoavoid, and each shipped config's outputs against its simulations.

    python experiments/first_result.py [--out DIR] [--repeats N]

writes ``DIR/first_result.json`` and ``DIR/first_result.md``:

* ``import geoavoid`` and ``import geoavoid.cli`` in a fresh interpreter
  (median wall time of ``--repeats`` runs);
* for every run config of ``configs/`` (those needing the ``robots`` extra
  when it is installed): the wall time of its simulations (every controller,
  the untimed first step that compiles or loads the kernels included) and of
  writing its outputs as ``geoavoid run`` does by default (time series,
  summary, figures, ``scene.html``), and their ratio ``run_over_simulations``
  = (simulations + outputs) / simulations.

The configs run one after the other in one process, so numba's kernels are
compiled (or loaded from its cache) by the first that needs them: the
compile time is reported apart and counted in the simulations.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def import_time(module: str, repeats: int) -> float:
    """Median wall time [s] of ``python -c 'import <module>'`` in a fresh interpreter."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", f"import {module}"], check=True)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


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

    report = {"machine": f"{platform.processor() or platform.machine()}, {platform.python_version()}",
              "import_s": {m: import_time(m, args.repeats) for m in ("geoavoid", "geoavoid.cli")},
              "configs": run_configs()}  # fmt: skip
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "first_result.json").write_text(json.dumps(report, indent=2) + "\n")
    (out / "first_result.md").write_text(markdown(report))
    print(markdown(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
