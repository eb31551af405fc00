"""Resumes serve no stale row: every comparison row and every sweep batch is keyed on the digest of all its inputs
(configs, URDF, SRDF, fitted meshes, geoavoid's code), checked when read; compare and sweep folders have a manifest."""

from __future__ import annotations

import json
import shutil

import pandas as pd
import pytest
import yaml
from conftest import CONFIGS, portable

import geoavoid.studies.comparison as comparison_module
from geoavoid.cli import main
from geoavoid.config import input_files, load_config, resolve_urdf
from geoavoid.studies.sweep import sweep


def _short_paper(tmp_path, duration=0.1):
    scenario = yaml.safe_load((CONFIGS / "paper_simulation.yaml").read_text())
    scenario["task"]["duration"] = duration
    scenario["name"] = "short"
    (tmp_path / "short.yaml").write_text(yaml.safe_dump(scenario))
    return tmp_path / "short.yaml"


def _comparison(tmp_path, scenario_file):
    config = {"name": "small", "units": "mm", "scenarios": [scenario_file.name], "solvers": ["daqp"],
              "controllers": [{"name": "gp", "mode": "gradient_projection", "k": 1.0},
                              {"name": "qp", "mode": "qp", "k": 1.0}]}  # fmt: skip
    path = tmp_path / "small.yaml"
    path.write_text(yaml.safe_dump(config, sort_keys=False))
    return path


def _samples(out):
    return [int(r["samples"]) for r in pd.read_csv(out / "results.csv").to_dict("records")]


def test_compare_interrupted_after_its_state_was_rewritten_serves_no_row_of_the_old_scenario(tmp_path, monkeypatch,
                                                                                             capsys):  # fmt: skip
    """The scenario lengthened, then an interrupt before its first new row: the resume runs both rows again.

    Before, state.json (rewritten at the start) was the only key, so the resume kept the old rows of 21 samples.
    """
    scenario_file = _short_paper(tmp_path)
    config, out = _comparison(tmp_path, scenario_file), tmp_path / "out"
    assert main(["compare", str(config), "--out", str(out)]) == 0
    assert _samples(out) == [21, 21] and (out / "manifest.json").is_file()
    scenario = yaml.safe_load(scenario_file.read_text())
    scenario["task"]["duration"] = 0.12
    scenario_file.write_text(yaml.safe_dump(scenario))

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(comparison_module, "execute", interrupted)
        assert main(["compare", str(config), "--out", str(out)]) == 130
    assert not (out / "manifest.json").exists()  # the folder says it is incomplete
    capsys.readouterr()
    assert main(["compare", str(config), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "discarding 2 rows of short: their inputs changed" in err and "resuming" not in err
    assert _samples(out) == [25, 25]


@pytest.mark.slow
def test_compare_after_the_srdf_changed_runs_the_rows_again(tmp_path, capsys):
    """Before, the digest covered the configs and the URDF, not the SRDF."""
    scenario = portable(yaml.safe_load((CONFIGS / "xarm7_meshes.yaml").read_text()))
    srdf = tmp_path / "xarm7.srdf"
    shutil.copy(resolve_urdf(scenario["robot"]["srdf"], CONFIGS / "xarm7_meshes.yaml"), srdf)
    scenario["robot"]["srdf"] = str(srdf)
    scenario["robot"]["links"] = [{"from_urdf_collision": True, "fit": "capsule"}]
    scenario["simulation"]["duration"] = 0.03
    scenario["name"] = "xarm"
    (tmp_path / "xarm.yaml").write_text(yaml.safe_dump(scenario))
    config, out = _comparison(tmp_path, tmp_path / "xarm.yaml"), tmp_path / "out"
    yaml_config = yaml.safe_load(config.read_text())
    yaml_config["units"] = "m"
    config.write_text(yaml.safe_dump(yaml_config))
    assert main(["compare", str(config), "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["compare", str(config), "--out", str(out)]) == 0
    assert "resuming: 2 of 2 rows" in capsys.readouterr().err
    srdf.write_text(srdf.read_text().replace("</robot>", "<!-- edited -->\n</robot>"))
    assert main(["compare", str(config), "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "discarding 2 rows of xarm: their inputs changed" in err and "resuming" not in err


def test_input_files_name_the_srdf_and_the_meshes_a_fit_reads():
    path = CONFIGS / "xarm7_meshes.yaml"
    files = input_files(load_config(path), path)
    assert files[0] == path and files[1].name == "xarm7.urdf" and files[2].name == "xarm7.srdf"
    assert files[3] == CONFIGS / "scenes" / "meshes" / "rock.stl"  # the mesh obstacle's file
    meshes = files[4:]
    assert len(meshes) >= 8 and all(f.suffix.lower() in (".stl", ".dae", ".obj") and f.is_file() for f in meshes)
    cfg = load_config(path)
    unfitted = cfg.robot.model_copy(update={"links": [cfg.robot.links[0].model_copy(update={"fit": None})]})
    cfg = cfg.model_copy(update={"robot": unfitted})  # capsules, cylinders and spheres only: no mesh is read
    assert input_files(cfg, path) == files[:4]


@pytest.fixture()
def panda_sweep(tmp_path):
    """A 20 ms Panda run over 2 values of kp, its URDF a copy in tmp_path."""
    base = yaml.safe_load((CONFIGS / "panda_obstacles.yaml").read_text())
    urdf = tmp_path / "panda.urdf"
    shutil.copy(resolve_urdf(base["robot"]["urdf"]["path"], CONFIGS / "panda_obstacles.yaml"), urdf)
    base["robot"]["urdf"]["path"] = str(urdf)
    base["task"]["duration"] = 0.02
    base["controllers"] = [{"name": "gp", "mode": "gradient_projection", "k": 0.05}]
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(base))
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump({"base": "base.yaml", "batch_size": 1,
                                    "axes": [{"key": "potential.kp", "values": [10.0, 20.0]}]}))  # fmt: skip
    return path


def test_a_sweep_after_its_urdf_changed_runs_every_batch_again(panda_sweep, tmp_path, capsys):
    """Before, the digest covered the sweep and base configs only: the batches of the old URDF were served. What is
    served and what is discarded is said in the words of a compare."""
    first = sweep(panda_sweep, tmp_path / "out", serial=True)
    assert "resuming" not in capsys.readouterr().err
    assert sweep(panda_sweep, tmp_path / "out", serial=True)["resumed_batches"] == first["batches"] == 2
    assert f"resuming: 2 of 2 batches already in {tmp_path / 'out' / 'rows'}" in capsys.readouterr().err
    urdf = tmp_path / "panda.urdf"
    urdf.write_text(urdf.read_text() + "\n<!-- edited -->\n")
    assert sweep(panda_sweep, tmp_path / "out", serial=True)["resumed_batches"] == 0
    err = capsys.readouterr().err
    assert ("discarding 2 batches: their inputs changed (the sweep config, its base config, the base's URDF, SRDF "
            "or meshes)\n") in err and "resuming" not in err  # the same geoavoid wrote the folder: a file changed


def test_batches_without_state_json_are_checked_one_by_one(panda_sweep, tmp_path):
    """A rows/ folder without its state.json, then the sweep config changed: no batch of the old values is served.

    Before, the check read state.json only, so such a folder was trusted whole.
    """
    out = tmp_path / "out"
    sweep(panda_sweep, out, serial=True)
    (out / "state.json").unlink()
    spec = yaml.safe_load(panda_sweep.read_text())
    spec["axes"][0]["values"] = [30.0, 40.0]
    panda_sweep.write_text(yaml.safe_dump(spec))
    again = sweep(panda_sweep, out, serial=True)
    assert again["resumed_batches"] == 0
    assert sorted(pd.read_parquet(out / "results.parquet")["axis:potential.kp"]) == [30.0, 40.0]


def test_a_sweep_interrupted_after_its_config_changed_leaves_no_complete_looking_table(panda_sweep, tmp_path):
    """Before, the old sweep's results.parquet and report.md stayed beside the new batches."""
    out = tmp_path / "out"
    sweep(panda_sweep, out, serial=True)
    manifest = json.loads((out / "manifest.json").read_text())["files"]
    assert {"results.parquet", "results.csv", "report.md", "state.json"} <= set(manifest)
    spec = yaml.safe_load(panda_sweep.read_text())
    spec["axes"][0]["values"] = [30.0, 40.0]
    panda_sweep.write_text(yaml.safe_dump(spec))

    def stop(done, total):
        if done == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep(panda_sweep, out, serial=True, progress=stop)
    assert not any((out / name).exists() for name in ("manifest.json", "results.parquet", "results.csv", "report.md"))
    sweep(panda_sweep, out, serial=True)
    assert sorted(pd.read_parquet(out / "results.parquet")["axis:potential.kp"]) == [30.0, 40.0]
    assert (out / "manifest.json").is_file()


def test_a_compare_folder_lists_what_it_holds_and_drops_what_an_older_comparison_left(tmp_path):
    scenario_file = _short_paper(tmp_path, duration=0.05)
    config, out = _comparison(tmp_path, scenario_file), tmp_path / "out"
    assert main(["compare", str(config), "--out", str(out)]) == 0
    files = json.loads((out / "manifest.json").read_text())["files"]
    assert {"results.csv", "report.md", "state.json", "distances_short.png"} <= set(files)
    assert sum(f.startswith("runs/") for f in files) == 2
    spec = yaml.safe_load(config.read_text())
    spec["controllers"] = spec["controllers"][:1]  # the QP goes
    config.write_text(yaml.safe_dump(spec))
    assert main(["compare", str(config), "--out", str(out)]) == 0
    files = json.loads((out / "manifest.json").read_text())["files"]
    assert sum(f.startswith("runs/") for f in files) == 1 and len(list((out / "runs").iterdir())) == 1
    assert "solve_times.png" not in files and not (out / "solve_times.png").exists()


@pytest.mark.slow
def test_a_sigint_right_after_the_state_was_rewritten_resumes_to_rows_of_the_new_scenario(tmp_path):
    """The same window driven by a real signal: `geoavoid compare` in a subprocess, SIGINT as soon as state.json
    holds the new digest (the first row of the lengthened scenario takes about a second), then the resume."""
    import signal
    import subprocess
    import sys
    import time

    scenario_file = _short_paper(tmp_path)
    config, out = _comparison(tmp_path, scenario_file), tmp_path / "out"
    assert main(["compare", str(config), "--out", str(out)]) == 0
    old_state = (out / "state.json").read_text()
    scenario = yaml.safe_load(scenario_file.read_text())
    scenario["task"]["duration"] = 20.0  # 4,001 samples
    scenario_file.write_text(yaml.safe_dump(scenario))
    command = [sys.executable, "-m", "geoavoid", "compare", str(config), "--out", str(out), "--quiet"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while (out / "state.json").read_text() == old_state and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.005)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=120)
    assert process.returncode in (0, 130), err
    resumed = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert _samples(out) == [4001, 4001]


@pytest.mark.slow
def test_the_same_config_named_from_elsewhere_resumes(tmp_path, monkeypatch, capsys):
    """The digest reads absolute paths: `compare small.yaml` then `compare ./sub/../small.yaml` resumes every row
    (before, the path as typed entered the digest, so the second discarded them all)."""
    scenario_file = _short_paper(tmp_path, duration=0.05)
    config, out = _comparison(tmp_path, scenario_file), tmp_path / "out"
    (tmp_path / "sub").mkdir()
    monkeypatch.chdir(tmp_path)
    assert main(["compare", "small.yaml", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["compare", str(config), "--out", str(out)]) == 0
    assert "resuming: 2 of 2 rows" in capsys.readouterr().err
    assert main(["compare", "./sub/../small.yaml", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "resuming: 2 of 2 rows" in err and "discarding" not in err
