"""The table ``geoavoid run`` prints (geoavoid.reports.summary_table): the closest pairs of a large scene, a stack's levels."""

from __future__ import annotations

import io

from conftest import CONFIGS
from ruamel.yaml import YAML

from geoavoid import build_controllers, build_scenario, load_config, simulate


def _run(path):
    cfg = load_config(path)
    scenario = build_scenario(cfg, path)
    return {c.name: simulate(scenario, c) for c in build_controllers(cfg, path, scenario.robot.nv)}


def test_the_printed_table_shows_the_closest_pairs_of_a_large_scene(tmp_path):
    """A large scene: each controller's closest pairs; a stack: the levels met, not a task error."""
    from geoavoid.reports.summary_table import TABLE_CLOSEST, summary_table

    yaml = YAML(typ="safe", pure=True)
    data = yaml.load((CONFIGS / "talos_bimanual.yaml").read_text())
    data["simulation"]["duration"] = 0.1
    path, buffer = tmp_path / "short.yaml", io.StringIO()
    yaml.dump(data, buffer)
    path.write_text(buffer.getvalue())
    runs = _run(path)
    text = summary_table(list(runs.values()))
    for name, run in runs.items():
        rows = [line for line in text.splitlines() if line.startswith(name + " ") and " mm " in line]
        closest = sorted(run.pair_names, key=lambda p: run.gap[:, run.pair_names.index(p)].min())[:TABLE_CLOSEST]
        assert [line.split()[1] for line in rows] == closest
        assert f"its {TABLE_CLOSEST} closest of 33 pairs" in text
    assert "levels met: the samples in which each priority level was met, level 1 first" in text
    for name, run in runs.items():  # the last column: per level, the samples it was met in
        met = " ".join(f"{int(run.level_met[:, i].sum())}/{len(run.t)}" for i in range(run.level_met.shape[1]))
        assert all(line.endswith(met) for line in text.splitlines() if line.startswith(name + " ") and " mm " in line)
