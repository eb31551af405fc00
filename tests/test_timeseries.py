"""The time-series schema: every CSV column declared once (name, unit, type), documented, and read back exactly."""

from __future__ import annotations

import csv
import io
from dataclasses import replace

import numpy as np
import pytest
from conftest import CONFIGS, ROOT

from geoavoid import build_controllers, build_scenario, load_config, simulate
from geoavoid.timeseries import COLUMNS, Column, column_units, timeseries_csv


@pytest.fixture(scope="module")
def runs():
    """A task run with a moving obstacle and a stack run, 0.2 s of every controller."""
    out = []
    for name in ("moving_sphere", "talos_bimanual"):
        path = CONFIGS / f"{name}.yaml"
        cfg = load_config(path)
        scenario = replace(build_scenario(cfg, path), duration=0.2)
        out += [simulate(scenario, c) for c in build_controllers(cfg, path, scenario.robot.nv)]
    return out


def _declared():
    return [c for entry in COLUMNS for c in ((entry,) if isinstance(entry, Column) else entry.columns)]


def test_every_column_has_a_unit_a_type_and_a_name_of_its_own():
    columns = _declared()
    names = [c.name for c in columns]
    assert len(set(names)) == len(names)
    assert all(c.dtype in ("float", "int", "str", "bool") for c in columns)
    units = {c.name: c.unit for c in columns}
    assert units["t"] == "s" and units["gap_{}"] == "m" and units["qdot_norm"] == "rad/s"


def test_the_outputs_page_names_every_column():
    text = (ROOT / "docs" / "outputs.md").read_text()
    missing = [c.name for c in _declared() if c.name.replace("{}", "<") not in text.replace("<pair>", "<")
               .replace("<name>", "<").replace("<task>", "<").replace("<priority>", "<").replace("1..", "<")]  # fmt: skip
    assert missing == []


def test_the_csv_is_the_schemas_columns_and_reads_back_to_the_result(runs):
    for res in runs:
        text = timeseries_csv(res)
        rows = list(csv.DictReader(io.StringIO(text)))
        assert list(rows[0]) == list(column_units(res)), res.controller
        assert len(rows) == len(res.t)
        column = {name: [r[name] for r in rows] for name in rows[0]}
        np.testing.assert_allclose(np.array(column["t"], float), res.t, atol=5e-7, rtol=0)
        for i in range(res.q.shape[1]):
            np.testing.assert_allclose(np.array(column[f"q{i + 1}"], float), res.q[:, i], rtol=1e-11, atol=1e-12)
        for j, pair in enumerate(res.pair_names):
            np.testing.assert_allclose(np.array(column[f"gap_{pair}"], float), res.gap[:, j], rtol=1e-11, atol=1e-12)
        assert column["status"] == [str(s) for s in res.status]
        for j, task in enumerate(res.task_names):
            cells = np.array([float(v) if v else np.nan for v in column[f"task_{task}_residual"]])
            np.testing.assert_allclose(cells, res.task_residual[:, j], rtol=1e-11, atol=1e-12, equal_nan=True)
        for name in res.moving_obstacles:
            assert {f"{name}_x", f"{name}_y", f"{name}_z"} <= set(column)
    assert any(res.task_names for res in runs) and any(res.moving_obstacles for res in runs)
