"""Writing the results of a run: time series, ``summary.json`` and figures (what ``geoavoid run`` writes).

Data flows one way: a :class:`~geoavoid.scenario.Scenario` and the
:class:`~geoavoid.results.SimulationResult` of each controller in, files out.
Every file is written to a temporary name and renamed into place.
"""

from __future__ import annotations

import functools
import hashlib
import platform
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

from .._version import __version__, source_digest
from ..files import write_json, write_text
from ..folders import begin_folder, finish_folder
from ..results import SimulationResult
from ..scenario import Scenario
from . import forked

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


#: The run's config as given, and resolved (every default filled, paths absolute): the folder stands alone.
CONFIG_COPY, CONFIG_RESOLVED = "config.yaml", "config.resolved.yaml"


@dataclass(frozen=True)
class Run:
    """What a run folder is written from: the scenario, each controller's result and the output options."""

    scenario: Scenario
    results: Sequence[SimulationResult]
    config: str | Path | None = None
    paper_figure: bool = False
    html: bool = False
    html_frames: int | None = None
    html_controllers: Sequence[str] | None = None


@dataclass(frozen=True)
class OutputFile:
    """One entry of the manifest: a file name (``*``: one per controller), its writer and when it is written.

    ``write(run, folder)`` writes the file(s) and returns their paths;
    ``when(run)`` says whether this run writes it; ``aside``: it may be
    written in a second process (:mod:`.forked`) while the others are
    (it reads the run and writes its own file, nothing else).
    """

    name: str
    write: Callable[[Run, Path], list[Path]]
    when: Callable[[Run], bool] = lambda run: True
    aside: bool = False


def _config_copy(run: Run, out: Path) -> list[Path]:
    assert run.config is not None
    return [write_text(out / CONFIG_COPY, Path(run.config).read_text(encoding="utf-8"))]


def _config_resolved(run: Run, out: Path) -> list[Path]:
    import io

    from ruamel.yaml import YAML

    from ..config import load_config, resolved_config

    assert run.config is not None
    buffer = io.StringIO()
    YAML(typ="safe", pure=True).dump(resolved_config(load_config(run.config), run.config), buffer)
    return [write_text(out / CONFIG_RESOLVED, f"# {run.config}, every default filled, paths absolute\n"
                       + buffer.getvalue())]  # fmt: skip


def _series(run: Run, out: Path) -> list[Path]:
    return [write_text(out / f"timeseries_{res.controller}.csv", res.timeseries_csv()) for res in run.results]


def _summary(run: Run, out: Path) -> list[Path]:
    return [write_json(out / "summary.json", run_summary(run.scenario, run.results, run.config))]


def _figure(plot: str, name: str) -> Callable[[Run, Path], list[Path]]:
    """The writer of a figure ``plot(scenario, results, path)`` of :mod:`geoavoid.reports.figures`.

    A partial of a module-level function, so that it pickles (by reference)
    for :class:`~geoavoid.reports.forked.Drawer`. The figures module (and
    matplotlib, about 0.45 s to import) is imported by the writer, in the
    process that draws.
    """
    return functools.partial(_draw, plot, name)


def _draw(plot: str, name: str, run: Run, out: Path) -> list[Path]:
    from . import figures

    return [getattr(figures, plot)(run.scenario, run.results, out / name)]


def import_figures() -> None:
    """Import :mod:`geoavoid.reports.figures` and matplotlib (about 0.45 s): once, before the figures are shared out."""
    from . import figures  # noqa: F401


def _page(run: Run, out: Path) -> list[Path]:
    from .view import MAX_FRAMES, write_scene_html

    return [write_scene_html(out / "scene.html", run.scenario, run.results, run.html_frames or MAX_FRAMES,
                             run.html_controllers)]  # fmt: skip


#: The manifest of a run folder, in the order the files are written; ``geoavoid run`` walks it.
OUTPUTS: tuple[OutputFile, ...] = (
    OutputFile(CONFIG_COPY, _config_copy, lambda run: run.config is not None),
    OutputFile(CONFIG_RESOLVED, _config_resolved, lambda run: run.config is not None),
    OutputFile("timeseries_*.csv", _series),
    OutputFile("summary.json", _summary),
    OutputFile("distances.png", _figure("plot_distances", "distances.png"), aside=True),
    OutputFile("gap_matrix.png", _figure("plot_distance_matrix", "gap_matrix.png"), aside=True),
    OutputFile("tasks.png", _figure("plot_tasks", "tasks.png"), lambda run: run.scenario.stack is not None, True),
    OutputFile("fig5.png", _figure("plot_fig5", "fig5.png"), lambda run: run.paper_figure, True),
    OutputFile("scene.png", _figure("plot_scene", "scene.png"), aside=True),
    OutputFile("scene.html", _page, lambda run: run.html),
)
#: The names geoavoid writes into a run folder (the manifest's, and ``geoavoid verify``'s ``verify.json``);
#: those a new run does not write are removed (nothing else is).
RUN_FILES = (*(o.name for o in OUTPUTS), "verify.json")


def write_run(
    out_dir: str | Path,
    scenario: Scenario,
    results: Sequence[SimulationResult],
    config: str | Path | None = None,
    paper_figure: bool = False,
    html: bool = False,
    html_frames: int | None = None,
    html_controllers: Sequence[str] | None = None,
    drawer: forked.Drawer | None = None,
) -> Path:
    """Write what ``geoavoid run`` writes for ``results`` into ``out_dir`` (created if needed) and return it.

    Every file of :data:`OUTPUTS` whose condition holds: ``config.yaml`` and
    ``config.resolved.yaml`` (with ``config``), ``timeseries_<controller>.csv``,
    ``summary.json``, ``distances.png``, ``gap_matrix.png``, ``tasks.png`` for a
    task stack, ``fig5.png`` with ``paper_figure``, ``scene.png``, ``scene.html``
    with ``html`` (at most ``html_frames`` frames, the panels of
    ``html_controllers``); and last ``manifest.json``. The old manifest goes
    first, so that a folder is complete exactly when it has a manifest (readers
    check it: :func:`~geoavoid.folders.read_manifest`); the files of an older
    run that this one does not write (the series of a controller no longer in
    the config, an old ``verify.json``) are removed. The figures are drawn in
    a second process while the rest is written, where the platform forks
    (:mod:`.forked`): by ``drawer`` if given (forked early, matplotlib
    already imported: ``geoavoid run``), else by a child forked here after
    matplotlib is imported here (once per process, so that a loop of runs
    pays it once); the files are the same either way.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    begin_folder(out)
    run = Run(scenario, results, config, paper_figure, html, html_frames, html_controllers)
    entries = [entry for entry in OUTPUTS if entry.when(run)]
    aside = [entry.write for entry in entries if entry.aside]
    if drawer is None:  # matplotlib imported here, once per process: the children forked below inherit it
        import_figures()
        figures = forked.start(aside, run, out)
    else:
        figures = drawer.start(aside, run, out)
    try:
        written = [path for entry in entries if not entry.aside for path in entry.write(run, out)]
    except BaseException:
        figures.abandon()  # the figures' process is waited for; this error is the run's
        raise
    written += figures.paths()
    finish_folder(out, written, RUN_FILES)
    return out
