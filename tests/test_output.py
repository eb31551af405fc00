"""The manifest of a run folder: every entry whose condition holds is written, and every file reads back."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from conftest import CONFIGS, assert_drawn

from geoavoid.config import build_scenario, load_config
from geoavoid.folders import read_manifest
from geoavoid.reports.output import OUTPUTS, RUN_FILES, Run


def _csv(path: Path) -> None:
    rows = list(csv.reader(path.open()))
    assert len(rows) > 2 and rows[0][0] == "t" and {len(r) for r in rows} == {len(rows[0])}, path.name


def _json(path: Path) -> None:
    data = json.loads(path.read_text())
    assert isinstance(data, dict) and data, path.name


def _yaml(path: Path) -> None:
    cfg = load_config(path)  # the copy and the resolved config are run configs in their own right
    assert build_scenario(cfg, path).n_steps > 0, path.name


def _html(path: Path) -> None:
    text = path.read_text()
    assert text.lstrip().lower().startswith("<!doctype html") and "</html>" in text, path.name


#: How each kind of artefact is read back; a new manifest entry with a new suffix needs its reader here.
READ_BACK = {".csv": _csv, ".json": _json, ".png": assert_drawn, ".yaml": _yaml, ".html": _html}


def test_every_manifest_entry_whose_condition_holds_is_written_and_reads_back(paper_cli_run):
    folder = paper_cli_run.folder
    path = CONFIGS / "paper_simulation.yaml"
    run = Run(build_scenario(load_config(path), path), (), path, paper_figure=True, html=True)
    for entry in OUTPUTS:
        found = sorted(folder.glob(entry.name))
        assert bool(found) == entry.when(run), (entry.name, found)
        for file in found:
            READ_BACK[file.suffix](file)
    written = set(read_manifest(folder))
    expected = {p.name for entry in OUTPUTS for p in folder.glob(entry.name)}
    assert expected and expected <= written, (expected, written)
    assert {o.name for o in OUTPUTS} <= set(RUN_FILES)  # a new run clears what an older one wrote of each


def _paper_results():
    from geoavoid import build_controllers, simulate

    path = CONFIGS / "paper_simulation.yaml"
    cfg = load_config(path)
    scenario = build_scenario(cfg, path)
    return path, scenario, [simulate(scenario, c) for c in build_controllers(cfg, path, scenario.robot.nv)]


def test_figures_drawn_in_a_second_process_are_the_files_drawn_in_this_one(tmp_path, monkeypatch):
    """write_run forks a child for the figures where it can: the same files, byte for byte, as drawn in the parent."""
    from geoavoid.reports import forked
    from geoavoid.reports.output import write_run

    if not forked.can_fork():
        pytest.skip("this platform does not fork the figures")
    path, scenario, results = _paper_results()
    write_run(tmp_path / "forked", scenario, results, path, paper_figure=True)
    monkeypatch.setattr(forked, "can_fork", lambda: False)
    write_run(tmp_path / "here", scenario, results, path, paper_figure=True)
    a, b = (sorted(read_manifest(tmp_path / d)) for d in ("forked", "here"))
    assert a == b and {"distances.png", "gap_matrix.png", "fig5.png", "scene.png"} <= set(a)
    for name in a:
        if name.endswith(".png"):
            assert (tmp_path / "forked" / name).read_bytes() == (tmp_path / "here" / name).read_bytes(), name


def test_a_figure_that_fails_in_the_second_process_fails_the_run_with_its_error(tmp_path, monkeypatch):
    """The child's error comes back with its type, message and traceback, and the folder gets no manifest."""
    from geoavoid.reports import forked, output

    if not forked.can_fork():
        pytest.skip("this platform does not fork the figures")
    path, scenario, results = _paper_results()

    def broken(*args):
        raise ValueError("no room for the legend")

    entries = tuple(e if e.name != "scene.png" else output.OutputFile(e.name, lambda run, out: broken(), aside=True)
                    for e in output.OUTPUTS)  # fmt: skip
    monkeypatch.setattr(output, "OUTPUTS", entries)
    with pytest.raises(RuntimeError, match="ValueError: no room for the legend") as err:
        output.write_run(tmp_path / "out", scenario, results, path)
    assert "Traceback" in str(err.value) and "broken" in str(err.value)
    assert (tmp_path / "out" / "summary.json").is_file() and not (tmp_path / "out" / "manifest.json").exists()
