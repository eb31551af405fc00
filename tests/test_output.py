"""The manifest of a run folder: every entry whose condition holds is written, and every file reads back."""

from __future__ import annotations

import csv
import json
from pathlib import Path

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
