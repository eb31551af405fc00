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


#: Run in a fresh interpreter (a pytest process has other tests' threads, and a process with threads is not forked):
#: the paper run's folder written with the figures forked and in one process, then a figure that fails when forked.
_FORK_PROBE = """
import sys, pathlib
from geoavoid import build_controllers, load_config, load_scenario, simulate
from geoavoid.reports import forked, output
path, out = sys.argv[1], pathlib.Path(sys.argv[2])
if not forked.can_fork():
    print("skip")
    raise SystemExit
drawer = forked.Drawer(output.import_figures)  # as geoavoid run does: forked first, sent the run pickled
cfg, scenario = load_config(path), load_scenario(path)
results = [simulate(scenario, c) for c in build_controllers(cfg, path, scenario.robot.nv)]
output.write_run(out / "drawer", scenario, results, path, paper_figure=True, drawer=drawer)
output.write_run(out / "forked", scenario, results, path, paper_figure=True)
real = forked.can_fork
forked.can_fork = lambda: False
output.write_run(out / "here", scenario, results, path, paper_figure=True)
forked.can_fork = real
def broken(run, folder):
    raise ValueError("no room for the legend")
output.OUTPUTS = tuple(e if e.name != "scene.png" else output.OutputFile(e.name, broken, aside=True)
                       for e in output.OUTPUTS)
import os
default = forked.start([lambda r, o, n=n: [o / n] for n in "abc"], None, out)  # one child per CPU but one
print("default:", default.processes, max(1, min(3, os.cpu_count() - 1)), "".join(p.name for p in default.paths()))
pending = forked.start([lambda r, o, n=n: [o / n] for n in "abcde"], None, out, processes=3)  # dealt in turn
print("processes:", pending.processes, 3, "".join(p.name for p in pending.paths()))
try:
    output.write_run(out / "failed", scenario, results, path)
except RuntimeError as err:
    print("error:", repr(str(err)))
"""


@pytest.mark.slow
def test_figures_drawn_in_a_second_process_are_the_files_drawn_in_one_and_fail_with_their_error(tmp_path):
    """write_run forks children for the figures where it can (one per CPU beside the parent's), or hands them to
    the Drawer forked before the run (``geoavoid run``): the same files, byte for byte, as drawn in the parent; a figure that fails there fails the run with its type, message and
    traceback, and leaves no manifest; writers dealt to several children come back in their order."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _FORK_PROBE, str(CONFIGS / "paper_simulation.yaml"), str(tmp_path)],
                         capture_output=True, text=True, check=True).stdout  # fmt: skip
    if out.strip() == "skip":
        pytest.skip("this platform does not fork the figures")
    a, b, c = (sorted(read_manifest(tmp_path / d)) for d in ("forked", "here", "drawer"))
    assert a == b == c and {"distances.png", "gap_matrix.png", "fig5.png", "scene.png"} <= set(a)
    for name in a:
        if name.endswith(".png"):
            here = (tmp_path / "here" / name).read_bytes()
            assert (tmp_path / "forked" / name).read_bytes() == here, name
            assert (tmp_path / "drawer" / name).read_bytes() == here, name  # drawn from the unpickled run
    for label, letters in (("default: ", "abc"), ("processes: ", "abcde")):
        processes, expected, order = out.split(label, 1)[1].split("\n", 1)[0].split()
        assert int(processes) == int(expected) >= 1 and order == letters, out  # the paths in the writers' order
    error = out.split("error: ", 1)[1]
    assert "ValueError: no room for the legend" in error and "Traceback" in error and "broken" in error, out
    failed = tmp_path / "failed"
    assert (failed / "summary.json").is_file() and not (failed / "manifest.json").exists()
