"""The size of ``scene.html`` for every shipped experiment config, with the default outputs (target: at most 10 MB).

    python experiments/page_sizes.py [--out docs/page_sizes.md]

Runs ``geoavoid run CONFIG`` for each ``configs/*.yaml`` that is an experiment
(not a comparison), in a temporary folder, and writes a table of the page's
size, its frames and the run's wall time.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import re
import sys
import tempfile
import time
from pathlib import Path

from geoavoid.cli import main as geoavoid
from geoavoid.reports.comparison_report import machine

ROOT = Path(__file__).resolve().parents[1]
COMPARISONS = {"solver_comparison", "wholebody_comparison"}


def main(argv: list[str] | None = None) -> int:
    """Run every config and write the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/page_sizes.md")
    parser.add_argument("configs", nargs="*", help="config names to run (default: every experiment config)")
    args = parser.parse_args(argv)
    rows = []
    for config in sorted((ROOT / "configs").glob("*.yaml")):
        if config.stem in COMPARISONS or (args.configs and config.stem not in args.configs):
            continue
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            with contextlib.redirect_stdout(io.StringIO()):  # the run's table: not this script's output
                code = geoavoid(["run", str(config), "--out", tmp, "--quiet"])
            wall = time.perf_counter() - t0
            page = Path(tmp) / "scene.html"
            size = page.stat().st_size / 1e6 if page.is_file() else float("nan")
            frames = re.search(r"(\d+ frames of \d+ samples|all \d+ samples)", page.read_text()) if page.is_file() else None
        rows.append((config.name, code, size, frames.group(1) if frames else "-", wall))
        print(f"{config.name}: {size:.1f} MB ({rows[-1][3]}), exit {code}, {wall:.1f} s", file=sys.stderr)
    largest = max(r[2] for r in rows)
    lines = ["# scene.html of every shipped config", "",
             f"Written by `python experiments/page_sizes.py --out {args.out}` on {machine()}: `geoavoid run CONFIG` "
             "with the default outputs (every controller, at most 500 frames).", "",
             "| config | exit | scene.html [MB] | frames | run wall time [s] |", "|---|---:|---:|---|---:|",
             *[f"| {n} | {c} | {s:.1f} | {f} | {w:.1f} |" for n, c, s, f, w in rows], "",
             f"Largest page: {largest:.1f} MB (target: at most 10 MB).", ""]  # fmt: skip
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text("\n".join(lines))
    print("\n".join(lines))
    return 0 if largest <= 10.0 else 1


if __name__ == "__main__":
    sys.exit(main())
