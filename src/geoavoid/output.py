"""Writing the results of a run: time series, ``summary.json`` and figures (what ``geoavoid run`` writes).

Data flows one way: a :class:`~geoavoid.scenario.Scenario` and the
:class:`~geoavoid.results.SimulationResult` of each controller in, files out.
Every file is written to a temporary name and renamed into place.
"""

from __future__ import annotations

import hashlib
import platform
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

from ._version import __version__, source_digest
from .files import write_json, write_text
from .folders import begin_folder, finish_folder
from .report import plot_distance_matrix, plot_distances, plot_fig5, plot_scene, plot_tasks
from .results import SimulationResult
from .scenario import Scenario

_PACKAGES = (
    "pin",
    "numpy",
    "qpsolvers",
    "osqp",
    "proxsuite",
    "quadprog",
    "daqp",
    "clarabel",
    "piqp",
    "pydantic",
    "coal",
)


def versions() -> dict[str, str]:
    """Versions of Python, geoavoid (and the digest of its code) and the packages that shape the numbers."""
    out = {"python": platform.python_version(), "geoavoid": __version__, "geoavoid_source": source_digest()[:16]}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out




def link_records(robot: Any) -> list[dict[str, Any]]:
    """Each capsule link as given: name, start and end (frame, offset [m]), radius [m] and body."""
    def end(frame: str, offset: Any) -> dict[str, Any]:
        return {"frame": frame, "offset": [round(float(v), 9) for v in offset]}

    return [{"name": lk.name, "start": end(lk.frame_start, lk.start_offset), "end": end(lk.frame_end, lk.end_offset),
             "radius": round(float(lk.radius), 9), "body": lk.body} for lk in robot.link_specs]  # fmt: skip


def links_block(robot: Any, comment: str) -> str:
    """The links as a YAML ``links:`` block (metres), one flow mapping a line, to keep in a config and edit."""
    lines = [f"links:   # {comment}; lengths in m"]
    for r in link_records(robot):
        start, end = r["start"], r["end"]
        body = f", body: {r['body']}" if r["body"] else ""
        lines.append(f"  - {{name: {r['name']}, start: {{frame: {start['frame']}, offset: {start['offset']}}}, "
                     f"end: {{frame: {end['frame']}, offset: {end['offset']}}}, radius: {r['radius']}{body}}}")
    return "\n".join(lines)


def run_summary(
    scenario: Scenario, results: Sequence[SimulationResult], config: str | Path | None = None
) -> dict[str, Any]:
    """The content of ``summary.json``: the config and its SHA-256 (when given), versions, per controller summaries."""
    summary: dict[str, Any] = {}
    if config is not None:
        summary["config"] = str(config)
        summary["config_sha256"] = hashlib.sha256(Path(config).read_bytes()).hexdigest()
        summary["config_copy"], summary["config_resolved"] = CONFIG_COPY, CONFIG_RESOLVED
    summary.update({
        "versions": versions(),
        "scenario": scenario.name,
        "units": "SI (m, rad, s)",
        "dt_s": scenario.dt,
        "duration_s": scenario.duration,
        "links": link_records(scenario.robot),
        "controllers": {res.controller: res.summary() for res in results},
    })  # fmt: skip
    return summary


#: The file a run folder is complete with: written last, it lists every file of the run.
#: The names geoavoid writes into a run folder; those a new run does not write are removed (nothing else is).
RUN_FILES = ("timeseries_*.csv", "summary.json", "distances.png", "gap_matrix.png", "scene.png", "tasks.png",
             "fig5.png", "scene.html", "verify.json", "config.yaml", "config.resolved.yaml")  # fmt: skip
#: The run's config as given, and resolved (every default filled, paths absolute): the folder stands alone.
CONFIG_COPY, CONFIG_RESOLVED = "config.yaml", "config.resolved.yaml"


def write_run(
    out_dir: str | Path,
    scenario: Scenario,
    results: Sequence[SimulationResult],
    config: str | Path | None = None,
    paper_figure: bool = False,
    html: bool = False,
    html_frames: int | None = None,
    html_controllers: Sequence[str] | None = None,
) -> Path:
    """Write what ``geoavoid run`` writes for ``results`` into ``out_dir`` (created if needed) and return it.

    ``config.yaml`` and ``config.resolved.yaml`` (with ``config``),
    ``timeseries_<controller>.csv``, ``summary.json``, ``distances.png``,
    ``gap_matrix.png``, ``scene.png``, ``tasks.png`` for a task stack, ``fig5.png`` with
    ``paper_figure``, ``scene.html`` with ``html`` (at most ``html_frames``
    frames, the panels of ``html_controllers``), and last ``manifest.json``.
    The old manifest goes first, so that a folder is complete exactly when it
    has a manifest (readers check it: :func:`~geoavoid.folders.read_manifest`); the files of an
    older run that this one does not write (the series of a controller no
    longer in the config, an old ``verify.json``) are removed.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    begin_folder(out)
    written: list[Path] = []
    if config is not None:  # the folder stands alone: view and verify read these, from anywhere
        import io

        from ruamel.yaml import YAML

        from .config import load_config, resolved_config

        written.append(write_text(out / CONFIG_COPY, Path(config).read_text(encoding="utf-8")))
        buffer = io.StringIO()
        YAML(typ="safe", pure=True).dump(resolved_config(load_config(config), config), buffer)
        written.append(write_text(out / CONFIG_RESOLVED, f"# {config}, every default filled, paths absolute\n"
                                  + buffer.getvalue()))  # fmt: skip
    for res in results:
        written.append(write_text(out / f"timeseries_{res.controller}.csv", res.timeseries_csv()))
    written.append(write_json(out / "summary.json", run_summary(scenario, results, config)))
    written.append(plot_distances(scenario, results, out / "distances.png"))
    written.append(plot_distance_matrix(scenario, results, out / "gap_matrix.png"))
    if scenario.stack is not None:
        written.append(plot_tasks(scenario, results, out / "tasks.png"))
    if paper_figure:
        written.append(plot_fig5(scenario, results, out / "fig5.png"))
    written.append(plot_scene(scenario, results, out / "scene.png"))
    if html:
        from .view import MAX_FRAMES, write_scene_html

        written.append(write_scene_html(out / "scene.html", scenario, results, html_frames or MAX_FRAMES,
                                        html_controllers))  # fmt: skip
    finish_folder(out, written, RUN_FILES)
    return out
