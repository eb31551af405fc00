"""Writing and re-drawing the 3-D page of a run: ``scene.html`` from a run, compare or sweep folder.

The page itself is :mod:`geoavoid.reports.scene_page`; this module chooses its
controllers (``--html-controllers``) and reads back the saved trajectories of
a ``geoavoid run`` folder for ``geoavoid view`` (a comparison's row:
:func:`geoavoid.studies.comparison_folder.load_compare_row`; a sweep's,
simulated again: :func:`geoavoid.studies.sweep.load_sweep_row`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ..files import write_text
from ..results import SimulationResult
from ..scenario import Scenario
from .scene_page import MAX_FRAMES, scene_page

__all__ = ["MAX_FRAMES", "load_run", "scene_page", "select_controllers", "write_scene_html"]


def write_scene_html(path: str | Path, scenario: Scenario, results: Sequence[SimulationResult],
                     max_frames: int = MAX_FRAMES, controllers: Sequence[str] | None = None,
                     label: str = "") -> Path:  # fmt: skip
    """Write :func:`scene_page` to ``path`` (atomically) and return it.

    ``max_frames``: the most frames of the page (``--html-frames``);
    ``controllers``: the panels drawn, by controller name (``--html-controllers``; default all);
    ``label``: what the page shows beyond the scenario's name, in its title (a sweep row's values).
    """
    chosen = select_controllers([r.controller for r in results], controllers)
    drawn = [r for r in results if r.controller in chosen]
    return write_text(Path(path), scene_page(scenario, drawn, max_frames, label))


def select_controllers(names: Sequence[str], wanted: Sequence[str] | None) -> list[str]:
    """The controllers a page draws: ``wanted`` (checked against ``names``), or all of them.

    Raises:
        ConfigError: At ``--html-controllers`` for a name the run does not have.
    """
    from ..exceptions import ConfigError

    if not wanted:
        return list(names)
    unknown = [w for w in wanted if w not in names]
    if unknown:
        raise ConfigError("--html-controllers", "", f"no controller {unknown[0]!r} in this run; its controllers: "
                          f"{list(names)}")  # fmt: skip
    return list(dict.fromkeys(wanted))


def load_run(out_dir: str | Path) -> tuple[Scenario, list, list[str]]:
    """The scenario and the saved trajectories of a ``geoavoid run`` folder, and warnings.

    Reads ``summary.json``, the run's own resolved config
    (``config.resolved.yaml``, in the folder: it reads from any directory and
    after the folder moved) and every ``timeseries_<controller>.csv`` (t and
    q). A folder without that copy (from an older geoavoid) reads the config
    that ``summary.json`` names, with a warning if it changed since the run.

    Raises:
        ConfigError: If the folder, its summary or its config cannot be read.
    """
    import hashlib
    import json
    from types import SimpleNamespace

    from ..config import build_scenario, load_config
    from ..exceptions import ConfigError
    from ..folders import read_manifest
    from ..timeseries import read_trajectory

    folder = Path(out_dir)
    summary_path = folder / "summary.json"
    if not summary_path.is_file():
        raise ConfigError(str(folder), "", "no summary.json here; expected the output folder of geoavoid run")
    read_manifest(folder, ["summary.json"])  # a folder whose run did not finish is not read
    try:
        summary = json.loads(summary_path.read_text())
        config = summary["config"]
    except (OSError, ValueError, KeyError) as err:
        raise ConfigError(str(summary_path), "config", f"cannot read the config path ({err})") from err
    warnings = []
    own = folder / summary.get("config_resolved", "config.resolved.yaml")
    if own.is_file():  # the run's own config, resolved: the scenario as it ran
        config = str(own)
    elif not Path(config).is_file():
        raise ConfigError(str(summary_path), "config", f"the run's config {config!r} is not found from here")
    elif hashlib.sha256(Path(config).read_bytes()).hexdigest() != summary.get("config_sha256"):
        warnings.append(f"{config} changed since the run: the page shows the saved trajectories in today's scenario")
    scenario = build_scenario(load_config(config), config)
    results = []
    read_manifest(folder, [f"timeseries_{controller}.csv" for controller in summary.get("controllers", {})])
    for controller in summary.get("controllers", {}):
        path = folder / f"timeseries_{controller}.csv"
        try:
            t, q = read_trajectory(path, scenario.robot.nq)
        except (OSError, KeyError, ValueError) as err:
            raise ConfigError(str(path), "t, q*", f"cannot read the saved trajectory ({err})") from None
        results.append(SimpleNamespace(controller=controller, t=t, q=q))
    return scenario, results, warnings
