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


def test_every_column_reads_back_through_the_schema_as_its_type(runs, tmp_path):
    """read_timeseries parses each column by its declaration: every float column within the CSV's 12 digits of the
    result, ints, bools and strings exact, an empty cell NaN; an undeclared or absent column and a bad cell raise."""
    from geoavoid.timeseries import declared, read_timeseries

    for k, res in enumerate(runs):
        path = tmp_path / f"run{k}.csv"
        path.write_text(timeseries_csv(res))
        names = list(column_units(res))
        back = read_timeseries(path, names)
        header, cells = _written(res)
        assert header == names
        for name, column in zip(header, cells, strict=True):
            dtype = declared(name).dtype
            got = back[name]
            assert len(got) == len(res.t), name
            if dtype == "float":
                want = np.array([float(v) if v else np.nan for v in column])
                assert got.dtype == float and np.array_equal(got, want, equal_nan=True), name
            elif dtype == "int":
                assert got.dtype == np.int64 and list(got) == [int(v) for v in column], name
            elif dtype == "bool":
                assert got.dtype == bool and list(got) == [v == "true" for v in column], name
            else:
                assert list(got) == column, name
        np.testing.assert_allclose(back["q1"], res.q[:, 0], rtol=1e-11, atol=1e-12)
        assert list(back["status"]) == [str(s) for s in res.status]
    assert {declared(n).dtype for res in runs for n in column_units(res)} == {"float", "int", "str", "bool"}
    with pytest.raises(KeyError):
        declared("no_such_column")
    with pytest.raises(KeyError):
        read_timeseries(tmp_path / "run0.csv", ["gap_no-such-pair"])
    bad = tmp_path / "bad.csv"
    bad.write_text("t,iterations\n0.0,x\n")
    with pytest.raises(ValueError):
        read_timeseries(bad, ["t", "iterations"])


def _written(res):
    """The CSV's header and its cells per column, as the writer wrote them."""
    rows = list(csv.reader(io.StringIO(timeseries_csv(res))))
    return rows[0], [list(c) for c in zip(*rows[1:], strict=True)]


def test_every_cell_is_its_columns_format_of_the_numpy_value(runs):
    """Each CSV cell is the text its column's ``fmt`` gives the NumPy value, cell by cell (the writer formats whole
    columns in one pass), here with the gaps and residuals replaced by extremes: random magnitudes from 1e-300 to
    1e300, negative zero, infinities, subnormals, and NaN where a residual does not apply (an empty cell)."""
    rng = np.random.default_rng(7)
    extremes = np.array([0.0, -0.0, np.inf, -np.inf, 1e-320, 123456789012345.0, -2.5e-7])
    for res in (runs[0], runs[-1]):

        def wild(a, nan=False):
            out = rng.normal(size=a.shape) * 10.0 ** rng.integers(-300, 300, a.shape)
            out.flat[: len(extremes)] = extremes[: out.size]
            if nan:
                out.flat[len(extremes) : len(extremes) + 5] = np.nan
            return out

        residual = None if res.task_residual is None else wild(res.task_residual, nan=True)
        res = replace(res, gap=wild(res.gap), task_residual=residual)
        rows = list(csv.reader(io.StringIO(timeseries_csv(res))))
        header, cells = rows[0], list(zip(*rows[1:], strict=True))
        checked = 0
        for entry in COLUMNS:
            if isinstance(entry, Column):
                if entry.when(res):
                    assert list(cells[header.index(entry.name)]) == [entry.fmt(v) for v in entry.value(res)]
                    checked += 1
                continue
            for j, item in enumerate(entry.items(res)):
                for c in entry.columns:
                    values = np.asarray(c.value(res))[:, j]
                    assert list(cells[header.index(c.name.format(item))]) == [c.fmt(v) for v in values], c.name
                    checked += 1
        assert checked == len(header)
    assert any("" in column for column in cells)  # the NaN residuals: empty cells
