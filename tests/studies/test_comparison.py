"""``geoavoid compare``: every solver on every scenario, the report, resuming, crashes."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import yaml
from conftest import CONFIGS, assert_drawn

import geoavoid.studies.comparison as comparison_module
from geoavoid.cli import main
from geoavoid.config import build_controller
from geoavoid.engine.simulation import simulate
from geoavoid.reports.comparison_report import shifted_geometric_mean, solver_ranking
from geoavoid.studies.comparison import COLUMNS, execute, prepare


def test_the_qp_page_names_every_column_of_results_csv():
    """docs/qp.md's list had drifted from the columns (max_qdot_rad_s for max_qdot_norm_rad_s, five left out)."""
    text = (CONFIGS.parent / "docs" / "qp.md").read_text()
    section = text.split("- `results.csv`: one row per")[1].split("- `report.md`")[0]
    named = {w.strip("`(), ") for w in section.replace("/", " ").split()}
    named |= {"solve_time_p95_s", "solve_time_p99_s"} if "solve_time_median_s / p95 / p99" in section else set()
    missing = [c for c in COLUMNS if c not in named and c not in ("scenario", "controller", "mode", "solver",
                                                                  "settings", "error")]  # fmt: skip
    assert missing == []


@pytest.fixture(scope="module")
def comparison():
    return prepare(CONFIGS / "solver_comparison.yaml")


def test_matrix_covers_every_scenario_controller_and_solver(comparison):
    assert set(comparison.scenarios) == {"paper_simulation", "paper_experiment", "cylinder_vertical"}
    assert {"osqp", "proxqp", "quadprog", "daqp", "clarabel", "piqp"} <= set(comparison.solvers)
    qp_controllers = {"qp", "qp_linearized", "qp_damper"}
    n_qp = sum(r.mode == "qp" for r in comparison.runs)
    assert n_qp == 3 * len(qp_controllers) * len(comparison.solvers)
    assert len(comparison.runs) == n_qp + 3 * 2


TRAJECTORY_TOL = 1e-5  # [rad]: solvers at their stated tolerances over 400-800 steps


@pytest.mark.slow
def test_every_solver_solves_every_scenario_and_trajectories_agree(comparison):
    reference = {}
    checked = 0
    for run in comparison.runs:
        if run.mode != "qp":
            continue
        cc = run.controller_config.model_copy(update={"solver_settings": run.solver_settings})
        result = simulate(comparison.scenarios[run.scenario], build_controller(cc, comparison.config.units, run.solver))
        assert not result.stopped and set(result.status) == {"ok"}, run.key
        key = (run.scenario, run.controller)
        if key not in reference:
            reference[key] = result
            continue
        assert np.abs(result.q - reference[key].q).max() < TRAJECTORY_TOL, run.key
        checked += 1
    assert checked >= 3 * 3 * (len(comparison.solvers) - 1)


def test_rows_keep_safe_distance_in_the_comparison(comparison):
    run = next(r for r in comparison.runs if r.controller == "qp_linearized" and r.solver == "daqp" and r.scenario == "cylinder_vertical")
    row, result = execute(comparison, run)
    assert row["status"] == "ok" and row["min_gap_m"] > 0.010 - 0.2e-3
    weak = next(r for r in comparison.runs if r.controller == "minimum_norm" and r.scenario == "cylinder_vertical")
    assert execute(comparison, weak)[0]["penetrates"] is True


@pytest.fixture()
def small_config(tmp_path):
    """A comparison of one short scenario, two controllers and two solvers."""
    scenario = yaml.safe_load((CONFIGS / "paper_simulation.yaml").read_text())
    scenario["task"]["duration"] = 0.1
    scenario["name"] = "short"
    (tmp_path / "short.yaml").write_text(yaml.safe_dump(scenario))
    config = {
        "name": "small",
        "units": "mm",
        "scenarios": ["short.yaml"],
        "solvers": ["daqp", "osqp"],
        "solver_settings": {"osqp": {"tight": {"eps_abs": 1e-9, "eps_rel": 1e-9}, "loose": {"eps_abs": 1e-4, "eps_rel": 1e-4}}},
        "controllers": [
            {"name": "gp", "mode": "gradient_projection", "k": 1.0},
            {"name": "qp", "mode": "qp", "k": 1.0, "distance_rows": {"form": "damper", "safe_distance": 10, "influence_distance": 100, "xi": 50}},
        ],
    }
    path = tmp_path / "small.yaml"
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    return path


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_compare_writes_csv_report_and_figures(small_config, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["compare", str(small_config), "--out", str(out)]) == 0
    rows = _rows(out / "results.csv")
    assert list(rows[0]) == list(COLUMNS)
    assert [(r["controller"], r["solver"], r["settings"]) for r in rows] == [
        ("gp", "-", "-"), ("qp", "daqp", "default"), ("qp", "osqp", "tight"), ("qp", "osqp", "loose"),
    ]
    assert all(r["status"] == "ok" for r in rows)
    assert float(rows[1]["solve_time_p99_s"]) >= float(rows[1]["solve_time_median_s"]) > 0
    report = (out / "report.md").read_text()
    for words in ("machine:", "versions:", "sha256", "osqp/tight", "## short", "Shifted geometric mean", "## What failed and why",
                  "`chattering` is the sum over the run of |qdot(k+1) - qdot(k)| [rad/s]"):
        assert words in report
    assert_drawn(out / "distances_short.png")
    assert_drawn(out / "solve_times.png")
    # Run again: every row is already there.
    capsys.readouterr()
    assert main(["compare", str(small_config), "--out", str(out)]) == 0
    assert f"resuming: 4 of 4 rows already in {out / 'results.csv'}" in capsys.readouterr().err
    assert _rows(out / "results.csv") == rows


@pytest.mark.slow
def test_resume_never_serves_rows_whose_scenario_changed(small_config, tmp_path, capsys):
    """Editing a scenario file discards its rows (and says so); the rerun reflects the edit."""
    out = tmp_path / "out"
    assert main(["compare", str(small_config), "--out", str(out)]) == 0
    before = _rows(out / "results.csv")
    scenario_file = small_config.parent / "short.yaml"
    scenario = yaml.safe_load(scenario_file.read_text())
    scenario["obstacles"][0]["radius"] = 60  # was 100 mm: every gap grows by 40 mm
    scenario_file.write_text(yaml.safe_dump(scenario))
    capsys.readouterr()
    assert main(["compare", str(small_config), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "discarding 4 rows of short: their inputs changed" in err and "resuming" not in err
    after = _rows(out / "results.csv")
    for a, b in zip(before, after, strict=True):
        assert float(b["min_gap_m"]) > float(a["min_gap_m"]) + 0.03


def test_compare_crash_becomes_a_failed_row(small_config, tmp_path, monkeypatch):
    real = comparison_module.simulate

    def flaky(scenario, controller, progress=None, fast=True):
        if getattr(controller, "settings", None) is not None and controller.settings.solver == "osqp":
            raise RuntimeError("solver exploded")
        return real(scenario, controller, progress, fast)

    monkeypatch.setattr(comparison_module, "simulate", flaky)
    out = tmp_path / "out"
    assert main(["compare", str(small_config), "--out", str(out)]) == 0
    rows = _rows(out / "results.csv")
    failed = [r for r in rows if r["status"] == "error"]
    assert [(r["solver"], r["error"]) for r in failed] == [("osqp", "RuntimeError: solver exploded")] * 2
    assert "qp / osqp: error: RuntimeError: solver exploded" in (out / "report.md").read_text()


def test_shifted_geometric_mean_and_ranking():
    assert shifted_geometric_mean([10.0, 10.0]) == pytest.approx(10.0)
    assert shifted_geometric_mean([0.0, 30.0]) == pytest.approx(np.sqrt(10 * 40) - 10)
    rows = [
        {"mode": "qp", "solver": s, "settings": "default", "status": "ok", "scenario": "a", "controller": "c", "solve_time_median_s": t}
        for s, t in (("fast", 1e-5), ("slow", 3e-5))
    ]
    ranking = solver_ranking(rows)
    assert [r[0] for r in ranking] == ["fast", "slow"]
    assert ranking[1][2] == pytest.approx((30 + 10 - 10) / (10 + 10 - 10))


def test_bad_comparison_config(tmp_path, capsys):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({"scenarios": ["missing.yaml"], "controllers": [{"name": "gp", "mode": "gradient_projection", "k": 1.0}]}))
    assert main(["compare", str(path), "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err == f"error: {path}: scenarios[0]: scenario config 'missing.yaml' not found\n"
    path.write_text(yaml.safe_dump({"scenarios": [str(CONFIGS / "paper_simulation.yaml")], "solvers": ["cplex"],
                                    "controllers": [{"name": "gp", "mode": "gradient_projection", "k": 1.0}]}))
    assert main(["compare", str(path), "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err.startswith(f"error: {path}: solvers[0]: QP solver 'cplex' is not installed; installed: [")
    assert not (tmp_path / "out").exists()


def test_compare_times_every_solver_on_the_same_path(small_config, tmp_path, monkeypatch):
    """The comparison never takes the fused path (its direct C call would favour daqp by its binding)."""
    import geoavoid.engine.step as engine_module

    fused = []
    real = engine_module.FusedStep

    class Spy(real):  # type: ignore[misc, valid-type]
        def __init__(self, *args, **kwargs):
            fused.append(args[1].name)
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(engine_module, "FusedStep", Spy)
    assert main(["compare", str(small_config), "--out", str(tmp_path / "out")]) == 0
    assert fused == []


def test_a_solver_setting_that_the_solver_does_not_take_is_a_config_error(small_config, capsys):
    config = yaml.safe_load(small_config.read_text())
    config["solver_settings"]["osqp"]["tight"]["eps_abz"] = 1e-9
    small_config.write_text(yaml.safe_dump(config))
    assert main(["compare", str(small_config), "--out", str(small_config.parent / "out")]) == 2
    err = capsys.readouterr().err
    assert "solver_settings.osqp.tight.eps_abz: osqp has no setting 'eps_abz' (did you mean 'eps_abs'?)" in err
    assert not (small_config.parent / "out").exists()  # nothing ran, nothing was written



@pytest.mark.slow
def test_each_rows_series_is_the_run_csv_through_the_schema(small_config, tmp_path):
    """A compare keeps each row's time series as geoavoid run writes it (every column declared by the schema, read
    back as its type): the gp row's file is that row's run, to the CSV's precision; an older compare's
    ``runs/*.npz`` is removed."""
    from geoavoid.timeseries import declared, read_timeseries

    out = tmp_path / "out"
    (out / "runs").mkdir(parents=True)
    (out / "runs" / "short__gp__-__-.npz").write_bytes(b"an older compare's series")
    assert main(["compare", str(small_config), "--out", str(out)]) == 0
    series = sorted((out / "runs").iterdir())
    assert [p.suffix for p in series] == [".csv"] * 4, series
    for path in series:
        header = next(csv.reader(path.open()))
        assert all(declared(name) for name in header)
        read_timeseries(path, header)  # every cell is of its column's type
    matrix = prepare(small_config)
    _, direct = execute(matrix, next(r for r in matrix.runs if r.controller == "gp"))  # the gp row, run again
    saved = read_timeseries(out / "runs" / "short__gp__-__-.csv", ["t", "q1", f"gap_{direct.pair_names[0]}"])
    np.testing.assert_allclose(saved["t"], direct.t, atol=5e-7, rtol=0)
    np.testing.assert_allclose(saved["q1"], direct.q[:, 0], rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(saved[f"gap_{direct.pair_names[0]}"], direct.gap[:, 0], rtol=1e-11, atol=1e-12)

@pytest.mark.slow
def test_resume_never_serves_rows_of_other_geoavoid_code(small_config, tmp_path, capsys, monkeypatch):
    """The same version with other code (a new checkout) discards every row: the results may differ."""
    from geoavoid import _version

    out = tmp_path / "out"
    assert main(["compare", str(small_config), "--out", str(out)]) == 0
    written = json.loads((out / "manifest.json").read_text())["source"]
    capsys.readouterr()
    monkeypatch.setattr(_version, "source_digest", lambda: "another checkout")
    assert main(["compare", str(small_config), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert f"discarding 4 rows of short: their inputs changed (geoavoid's code: source {written} then, " \
        "another checkout now)" in err  # fmt: skip
    assert "resuming" not in err
    monkeypatch.undo()  # back to this checkout: the rows of the other code, drawn with the reason
    capsys.readouterr()
    assert main(["view", str(out), "--row", "short/gp", "--no-open"]) == 0
    assert "changed since the comparison (geoavoid's code: source another checkout then, " in capsys.readouterr().err
