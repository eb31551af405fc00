"""Command line: ``geoavoid run CONFIG [--out DIR]``.

Exit status: 0 on success, 2 on invalid input (one line on stderr naming the
file, the key and what was expected), 1 on any other failure.
"""

from __future__ import annotations

import argparse
import hashlib
import logging
import platform
import sys
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

from . import __version__
from .config import build_controllers, build_scenario, load_config
from .exceptions import ConfigError, GeoavoidError
from .files import write_json, write_text
from .report import plot_distances, plot_scene, summary_table
from .simulation import simulate

logger = logging.getLogger(__name__)

_PACKAGES = ("pin", "numpy", "qpsolvers", "osqp", "proxsuite", "quadprog", "daqp", "clarabel", "piqp", "pydantic", "coal")


def versions() -> dict[str, str]:
    """Versions of Python, geoavoid and the packages that shape the numbers."""
    out = {"python": platform.python_version(), "geoavoid": __version__}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out


class Progress:
    """A one-line progress bar on stderr (a final line only when not a terminal)."""

    def __init__(self, label: str, stream: Any = None) -> None:
        self.label = label
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last = -1

    def __call__(self, step: int, total: int) -> None:
        percent = 100 * step // max(total, 1)
        if self.tty and percent != self._last:
            bar = "#" * (percent // 5)
            self.stream.write(f"\r{self.label:<28} [{bar:<20}] {percent:3d}%")
            self.stream.flush()
        self._last = percent
        if step == total:
            end = "\n" if self.tty else ""
            self.stream.write(f"{end}" if self.tty else f"{self.label:<28} done ({total} steps)\n")
            self.stream.flush()


def run(config: str, out: str | None) -> int:
    """``geoavoid run``: every controller of the config on its scenario."""
    cfg = load_config(config)
    scenario = build_scenario(cfg, config)
    controllers = build_controllers(cfg)
    out_dir = Path(out) if out else Path("results") / Path(config).stem
    results = []
    for controller in controllers:
        results.append(simulate(scenario, controller, Progress(controller.name)))
    out_dir.mkdir(parents=True, exist_ok=True)
    for res in results:
        write_text(out_dir / f"timeseries_{res.controller}.csv", res.timeseries_csv())
    raw = Path(config).read_bytes()
    summary = {
        "config": str(config),
        "config_sha256": hashlib.sha256(raw).hexdigest(),
        "versions": versions(),
        "scenario": scenario.name,
        "units": "SI (m, rad, s)",
        "dt_s": scenario.dt,
        "duration_s": scenario.duration,
        "controllers": {res.controller: res.summary() for res in results},
    }
    write_json(out_dir / "summary.json", summary)
    plot_distances(scenario, results, out_dir / "distances.png")
    plot_scene(scenario, results, out_dir / "scene.png")
    print(summary_table(results))
    print(f"results written to {out_dir}/")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``geoavoid`` command."""
    parser = argparse.ArgumentParser(
        prog="geoavoid", description="Obstacle avoidance for redundant arms: run and compare controllers."
    )
    parser.add_argument("--version", action="version", version=f"geoavoid {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p_run = sub.add_parser("run", help="run every controller of a config on its scenario")
    p_run.add_argument("config", help="YAML config file")
    p_run.add_argument("--out", help="output folder (default results/<config stem>/)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``geoavoid`` command."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        if args.command == "run":
            return run(args.config, args.out)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except GeoavoidError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
