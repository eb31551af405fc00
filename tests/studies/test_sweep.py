"""geoavoid sweep: Dask equals serial row for row, resuming after a kill, a run that raises is a row."""

from __future__ import annotations

import pandas as pd
import pytest
import yaml
from conftest import CONFIGS

from geoavoid.cli import main
from geoavoid.exceptions import ConfigError
from geoavoid.studies.sweep import sweep
from geoavoid.studies.sweep_config import load_sweep, set_key, variations


@pytest.fixture()
def small_sweep(tmp_path):
    """50 variations (10 kp x 5 lambda) of a 50 ms paper run, two controllers each: 100 rows."""
    base = yaml.safe_load((CONFIGS / "paper_simulation.yaml").read_text())
    base["task"]["duration"] = 0.05
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(base))
    config = {
        "name": "small", "base": "base.yaml", "mode": "grid", "batch_size": 7,
        "axes": [{"key": "potential.kp", "values": [1e-5 * (k + 1) for k in range(10)]},
                 {"key": "potential.threshold", "values": [50, 100, 150, 250, 350]}],
    }  # fmt: skip
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


def _table(out):
    return pd.read_parquet(out / "results.parquet").drop(columns=["wall_time_s", "solve_time_median_s",
                                                                   "solve_time_p95_s", "solve_time_p99_s"])  # fmt: skip


@pytest.mark.slow
def test_dask_equals_serial_row_for_row(small_sweep, tmp_path):
    serial = sweep(small_sweep, tmp_path / "serial", serial=True)
    assert {k: serial[k] for k in ("runs", "rows", "batches", "resumed_batches")} == {
        "runs": 50, "rows": 100, "batches": 8, "resumed_batches": 0}
    dask = sweep(small_sweep, tmp_path / "dask", workers=2, processes=False)
    assert dask["rows"] == 100
    a, b = _table(tmp_path / "serial"), _table(tmp_path / "dask")
    pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True))
    assert sorted(a["run"].unique()) == list(range(50))  # every run exactly once
    csv = pd.read_csv(tmp_path / "dask" / "results.csv")
    assert len(csv) == 100 and "axis:potential.kp" in csv.columns
    assert "collision-free" in (tmp_path / "dask" / "report.md").read_text()


@pytest.mark.slow
def test_a_sweep_killed_half_way_resumes_to_the_same_table(small_sweep, tmp_path):
    full = sweep(small_sweep, tmp_path / "full", serial=True)

    def kill(done, total):
        if done == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep(small_sweep, tmp_path / "killed", serial=True, progress=kill)
    assert len(list((tmp_path / "killed" / "rows").glob("batch_*.parquet"))) == 4
    resumed = sweep(small_sweep, tmp_path / "killed", serial=True)
    assert resumed["resumed_batches"] == 4 and resumed["rows"] == full["rows"]
    pd.testing.assert_frame_equal(_table(tmp_path / "full"), _table(tmp_path / "killed"))


def test_a_run_that_raises_is_an_error_row(tmp_path):
    base = yaml.safe_load((CONFIGS / "paper_simulation.yaml").read_text())
    base["task"]["duration"] = 0.02
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(base))
    config = {"base": "base.yaml", "axes": [{"key": "task.initial_joints", "values": [[0, 0.3, 2.8, 0.5, 0, 1.5, 0],
                                                                                      [0, 0.3]]}]}  # fmt: skip
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(config))
    out = tmp_path / "out"
    assert sweep(path, out, serial=True)["rows"] == 3
    table = pd.read_parquet(out / "results.parquet")
    errors = table[table["status"] == "error"]
    assert len(errors) == 1 and "task.initial_joints: expected 7 values" in errors.iloc[0]["error"]
    assert (table["status"] == "ok").sum() == 2


def test_axes_and_their_errors(tmp_path, small_sweep):
    data = {"a": [{"b": 1}, {"b": 2}], "c": {"d": 3}}
    set_key(data, "a[*].b", 9)
    set_key(data, "c.d", 4)
    assert data == {"a": [{"b": 9}, {"b": 9}], "c": {"d": 4}}
    with pytest.raises(KeyError, match="'c.e' is not in the base config"):
        set_key(data, "c.e.f", 1)
    cfg, _, _, runs = load_sweep(small_sweep)
    assert len(runs) == 50 and runs[0] == {"potential.kp": 1e-5, "potential.threshold": 50}
    random = cfg.model_copy(update={"mode": "random", "samples": 4})
    assert variations(random) == variations(random) and len(variations(random)) == 4  # seeded
    config = yaml.safe_load(small_sweep.read_text())
    config["axes"][0]["key"] = "potential.kq"
    small_sweep.write_text(yaml.safe_dump(config))
    with pytest.raises(ConfigError, match=r"axes\[0\]\.key: 'potential.kq' is not in the base config"):
        load_sweep(small_sweep)


@pytest.mark.slow
def test_sweep_command(small_sweep, tmp_path, capsys):
    assert main(["sweep", str(small_sweep), "--out", str(tmp_path / "cli"), "--workers", "1", "--quiet"]) == 0
    assert "50 variations, 100 rows in 8 batches; results written to" in capsys.readouterr().out


@pytest.mark.slow
def test_the_soak_as_a_sweep_gives_the_soaks_counts(tmp_path):
    """configs/sweeps/soak.yaml's generator draws the soak's scenarios: same collision-free counts per mode."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("soak", CONFIGS.parent / "experiments" / "soak.py")
    soak = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(soak)
    expected = soak.soak(seed=0, duration=0.5, only=list(range(12)))
    path = tmp_path / "soak.yaml"
    path.write_text(yaml.safe_dump({"generator": {"kind": "soak", "scenarios": 12, "seed": 0, "duration": 0.5},
                                    "batch_size": 5}))  # fmt: skip
    sweep(path, tmp_path / "out", serial=True)
    table = pd.read_parquet(tmp_path / "out" / "results.parquet")
    for mode, stats in expected["modes"].items():
        rows = table[table["controller"] == mode]
        assert len(rows) == 12 and int((~rows["penetrates"].astype(bool)).sum()) == stats["collision_free"], mode
    assert not table["nan"].any()
    assert "generator: soak, 12 scenarios" in (tmp_path / "out" / "report.md").read_text()


def test_the_packaged_base_scenario_is_the_paper_config():
    from pathlib import Path

    import geoavoid

    packaged = Path(geoavoid.__file__).parent / "data" / "paper_simulation.yaml"
    assert packaged.read_text() == (CONFIGS / "paper_simulation.yaml").read_text()


@pytest.mark.slow
def test_a_sweep_resumed_on_other_geoavoid_code_runs_every_batch_again(small_sweep, tmp_path, monkeypatch):
    """The same version with other code (a new checkout): no batch of the old code is served."""
    from geoavoid import _version

    first = sweep(small_sweep, tmp_path / "out", serial=True)
    again = sweep(small_sweep, tmp_path / "out", serial=True)
    assert again["resumed_batches"] == first["batches"]
    monkeypatch.setattr(_version, "source_digest", lambda: "another checkout")
    other = sweep(small_sweep, tmp_path / "out", serial=True)
    assert other["resumed_batches"] == 0 and other["rows"] == first["rows"]


@pytest.mark.slow
def test_moving_spheres_family_is_seeded_within_its_bounds_and_verified(tmp_path):
    """The family generator: each sphere's start within the jitter, its speed in range, its direction within the
    cone of its base direction, the same draws for the same seed; the sweep runs it and measures each run with
    coal (verify: true), and the report counts successes.
    """
    import numpy as np

    from geoavoid.studies.scenario_families import moving_spheres_family

    base = yaml.safe_load((CONFIGS / "panda_moving_spheres.yaml").read_text())
    family = moving_spheres_family(base, 40, 3, 0.15, (0.1, 0.3), 30.0).runs
    assert family == moving_spheres_family(base, 40, 3, 0.15, (0.1, 0.3), 30.0).runs
    for values in family:
        for o, ob in enumerate(base["obstacles"]):
            offset = np.array(values[f"obstacles[{o}].center"]) - np.array(ob["center"])
            assert np.abs(offset).max() <= 0.15 + 1e-6
            v = np.array(values[f"obstacles[{o}].motion.velocity"])
            axis = np.array(ob["motion"]["velocity"]) / np.linalg.norm(ob["motion"]["velocity"])
            assert 0.1 - 1e-6 <= np.linalg.norm(v) <= 0.3 + 1e-6
            assert np.degrees(np.arccos(np.clip(v @ axis / np.linalg.norm(v), -1, 1))) <= 30.0 + 1e-3
    base["simulation"]["duration"] = 0.3
    base["controllers"] = [c for c in base["controllers"] if c["name"] in ("minimum_norm", "qp_damper")]
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(base))
    config = {"name": "family", "base": "base.yaml", "verify": True, "target_tolerance": 0.01, "batch_size": 2,
              "generator": {"kind": "moving_spheres", "scenarios": 3, "seed": 0}}  # fmt: skip
    (tmp_path / "family.yaml").write_text(yaml.safe_dump(config))
    summary = sweep(tmp_path / "family.yaml", tmp_path / "out", serial=True)
    assert summary["rows"] == 6
    table = pd.read_parquet(tmp_path / "out" / "results.parquet")
    assert (table["verified_disagreement_m"].astype(float) < 1e-9).all()
    assert (table["verified_min_gap_m"] <= table["min_gap_m"] + 1e-9).all()
    report = (tmp_path / "out" / "report.md").read_text()
    assert "| success |" in report and "generator moving_spheres: 3 scenes" in report
    # A reach's largest error is its distance at the start, equal for every controller: the report gives the
    # final error, the one success reads.
    assert "final ee err median [mm]" in report and "max ee err" not in report
    assert "the modes' times are not the same measure" in report  # what a solve time of each mode is
    # the base as the sweep found it, not as written beside the sweep config ("base.yaml" here, or "../x.yaml")
    assert f"base config: `{(tmp_path / 'base.yaml').resolve()}`" in report
    for controller, group in table.groupby("controller"):
        row = next(line for line in report.splitlines() if line.startswith(f"| {controller} |"))
        assert float(row.split("|")[6]) == pytest.approx(group["final_ee_error_m"].median() * 1e3, abs=0.005)
    with pytest.raises(ConfigError, match="expected 'base'"):
        (tmp_path / "nobase.yaml").write_text(yaml.safe_dump({k: v for k, v in config.items() if k != "base"}))
        load_sweep(tmp_path / "nobase.yaml")


@pytest.mark.slow
def test_an_interrupted_final_write_leaves_no_results_file_and_no_temporary(small_sweep, tmp_path, monkeypatch):
    """SIGINT (KeyboardInterrupt) while results.parquet is written: no valid-looking empty file under the final name
    (before: a complete-looking parquet of 0 rows in 3 of 4 tries), no temporary file left; a rerun completes.
    """
    original = pd.DataFrame.to_parquet

    def interrupted(self, path, *args, **kwargs):
        if len(self) > 20:  # the final table, not a batch
            original(self.iloc[:0], path, *args, **kwargs)  # a valid, empty file: what an interrupted write left
            raise KeyboardInterrupt
        return original(self, path, *args, **kwargs)

    monkeypatch.setattr(pd.DataFrame, "to_parquet", interrupted)
    with pytest.raises(KeyboardInterrupt):
        sweep(small_sweep, tmp_path / "out", serial=True)
    assert not (tmp_path / "out" / "results.parquet").exists()
    assert not [p for p in (tmp_path / "out").rglob("*") if p.name.endswith(".tmp")]
    monkeypatch.setattr(pd.DataFrame, "to_parquet", original)
    assert sweep(small_sweep, tmp_path / "out", serial=True)["rows"] == 100
    assert len(pd.read_parquet(tmp_path / "out" / "results.parquet")) == 100


@pytest.mark.slow
def test_axis_values_keep_their_types(small_sweep, tmp_path):
    """A float axis is a float column (before: the string '1e-05', so df[df[axis] == 1e-5] was empty), with the base
    config's length unit beside it.
    """
    sweep(small_sweep, tmp_path / "out", serial=True)
    table = pd.read_parquet(tmp_path / "out" / "results.parquet")
    assert table["axis:potential.kp"].dtype.kind == "f" and table["axis:potential.threshold"].dtype.kind in "if"
    assert len(table[table["axis:potential.kp"] == 1e-5]) == 10  # 5 thresholds x 2 controllers
    assert set(table["units"]) == {"mm"}


def test_the_family_redraws_exactly_the_scenes_no_controller_can_pass():
    """Seed 0 of the shipped family: scene 5's first draw sends s1 through the Panda's shoulder (its centre 108.9 mm
    from the shoulder capsule's centre, which no joint moves; radii 60 + 50 mm), so it is drawn again; the other 29
    scenes are their first draws. Checked independently: at that time, 2,000 random configurations within the
    limits all leave the shoulder capsule overlapping the sphere, by at least the stated overlap.
    """
    import numpy as np

    from geoavoid.config import build_scenario, load_config
    from geoavoid.studies.acm import random_configurations
    from geoavoid.studies.scenario_families import fixed_points, moving_spheres_family, unavoidable_contact

    path = CONFIGS / "panda_moving_spheres.yaml"
    scenario = build_scenario(load_config(path), path)
    fixed = fixed_points(scenario.robot)
    by_link = {}
    for fp in fixed:
        by_link.setdefault(fp.link, []).append(fp.point)
    assert set(by_link) == {"link1", "link2"} and len(by_link["link1"]) == 21 and len(by_link["link2"]) == 1
    np.testing.assert_allclose(by_link["link2"][0], [0, 0, 0.333], atol=1e-12)  # the shoulder
    base = yaml.safe_load(path.read_text())
    plain = moving_spheres_family(base, 30, 0, 0.15, (0.1, 0.3), 30.0)
    screened = moving_spheres_family(base, 30, 0, 0.15, (0.1, 0.3), 30.0, fixed, 1.0, scenario.duration)
    assert [r[:4] for r in screened.rejected] == [(5, 0, "s1", "link2")]
    _, _, _, _, t, overlap = screened.rejected[0]
    assert abs(t - 3.165) < 0.01 and 0.5e-3 < overlap < 2e-3
    assert [r for i, r in enumerate(plain.runs) if i != 5] == [r for i, r in enumerate(screened.runs) if i != 5]
    assert screened.runs[5] != plain.runs[5] and plain.rejected == []
    drawn = plain.runs[5]
    centre = np.array(drawn["obstacles[1].center"]) + t * np.array(drawn["obstacles[1].motion.velocity"])
    link = scenario.robot.link_names.index("link2")
    gaps = []
    for q in random_configurations(scenario.robot, 2000, seed=1):
        state = scenario.robot.kinematics(q)
        a, b = state.segment_start[link], state.segment_end[link]
        d = np.linalg.norm(centre - (a + np.clip((centre - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1) * (b - a)))
        gaps.append(d - 0.06 - 0.05)
    assert max(gaps) < 0 and max(gaps) <= -overlap + 1e-9
    assert unavoidable_contact(centre + [0, 0, 0.3], np.zeros(3), 0.05, 1.0, fixed) is None


@pytest.mark.slow
def test_sweep_figures_read_log_axes_units_and_constant_fields(tmp_path):
    """kp over four decades: the rate figure's x axis is logarithmic, every axis names its unit in the base's
    length unit, and a heat map whose field is constant (the peak speed of a 20 ms run does not depend on kp or
    lambda here) says so instead of spreading a colour bar over rounding noise."""
    import numpy as np

    import geoavoid.reports.sweep_report as report
    from geoavoid.reports.sweep_report import axis_label, colour_range, log_spaced

    assert log_spaced([1e-5, 1e-4, 1e-3]) and not log_spaced(list(range(1, 11))) and not log_spaced([0.1, 0.2, 0.3])
    rng = np.random.default_rng(0)
    assert log_spaced(np.exp(rng.uniform(np.log(1e-3), np.log(10), 200)))
    assert not log_spaced(rng.uniform(1, 100, 200))
    assert colour_range(np.full((2, 2), 5.0), centred=False)[2] and not colour_range(np.eye(2), centred=True)[2]
    lo, hi, _ = colour_range(np.full((2, 2), 0.271), centred=False)  # a constant speed: no negative speeds on its bar
    assert 0.0 < lo < 0.271 < hi and np.isclose(hi - lo, 0.0542)
    lo, hi, _ = colour_range(np.full((2, 2), -49.3), centred=True)  # a constant gap keeps its sign too
    assert lo < -49.3 < hi < 0.0
    assert colour_range(np.zeros((2, 2)), centred=True)[:2] == (-1.0, 1.0)
    assert axis_label("axis:potential.kp", "mm") == "potential.kp [mm^-2]"
    assert axis_label("axis:obstacles[0].center", "m") == "obstacles[0].center [m]"
    base = yaml.safe_load((CONFIGS / "paper_simulation.yaml").read_text())
    base["task"]["duration"] = 0.02
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(base))
    (tmp_path / "log.yaml").write_text(yaml.safe_dump({
        "base": "base.yaml", "mode": "grid", "axes": [{"key": "potential.kp", "values": [1e-7, 1e-6, 1e-5, 1e-4]},
                                                      {"key": "potential.threshold", "values": [100, 250]}]}))  # fmt: skip
    sweep(tmp_path / "log.yaml", tmp_path / "out", serial=True)
    table = pd.read_parquet(tmp_path / "out" / "results.parquet")
    names = {p.stem for p in (tmp_path / "out").glob("*.png")}
    assert names == {"collision_free_rate", "heatmap_min_gap", "heatmap_peak_speed"}, names  # what the report drew

    def axes_of(figures):
        return {name: [(ax.get_xscale(), ax.get_xlabel(), ax.get_ylabel(), ax.get_title()) for ax in fig.axes]
                for name, fig in figures}  # fmt: skip

    drawn = axes_of(report.draw_figures(load_sweep(tmp_path / "log.yaml")[0], table[table["status"] == "ok"]))
    assert set(drawn) == names
    scale, xlabel, ylabel, _ = drawn["collision_free_rate"][0]
    assert scale == "log" and xlabel == "potential.kp [mm^-2]" and ylabel == "collision-free rate [-]"
    heat = drawn["heatmap_min_gap"][0]
    assert heat[1] == "potential.kp [mm^-2] (log-spaced)" and heat[2] == "potential.threshold [mm]"
    titles = [t for *_, t in drawn["heatmap_min_gap"] if t]
    assert any(t.startswith("minimum_norm: constant") for t in titles), titles  # min-norm ignores kp and lambda
    # A field that does not vary: said in the title, the colour bar around its value.
    from types import SimpleNamespace

    table = pd.DataFrame([{"run": i, "controller": "gp", "axis:a": float(a), "axis:b": float(b), "units": "m",
                           "min_gap_m": 0.01 * i, "max_qdot_norm_rad_s": 2.5, "penetrates": False}
                          for i, (a, b) in enumerate([(1, 1), (1, 2), (2, 1), (2, 2)])])  # fmt: skip
    drawn = axes_of(report.draw_figures(SimpleNamespace(mode="grid", generator=None), table))
    assert "constant, 2.5 everywhere" in drawn["heatmap_peak_speed"][0][3]
    assert "constant" not in drawn["heatmap_min_gap"][0][3]


def test_without_the_sweep_extra_a_sweep_is_one_line_naming_it(tmp_path, capsys, monkeypatch, small_sweep):
    """The core install (pip install .) has no Dask, pandas or pyarrow: geoavoid sweep says which extra to add."""
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "distributed" else real(name, *a))
    assert main(["sweep", str(small_sweep), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "needs the sweep extra" in err and "dask[distributed] missing" in err
    assert "pip install 'geoavoid[sweep]'" in err and not (tmp_path / "o").exists()


def test_a_local_cluster_needs_no_fixed_port(recwarn, caplog):
    """With port 8787 taken (another sweep, a notebook's dashboard), the sweep's cluster starts without a word: its
    HTTP server bound 8787 even without a dashboard, and printed "Port 8787 is already in use" in CI."""
    import socket

    from geoavoid.studies.sweep import _client

    taken = socket.socket()
    try:
        try:
            taken.bind(("", 8787))
        except OSError:
            pass  # already in use by something else: the same situation
        taken.listen(1)
        client, cluster = _client(None, 1, processes=False)
        try:
            assert client.submit(sum, [1, 2]).result() == 3
        finally:
            client.close()
            cluster.close()
    finally:
        taken.close()
    said = [str(w.message) for w in recwarn] + [r.getMessage() for r in caplog.records]
    assert not [m for m in said if "8787" in m], said
