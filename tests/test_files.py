"""Nothing is lost: atomic writes, interrupted comparisons resume."""

from __future__ import annotations

import csv

import pytest
import yaml
from conftest import CONFIGS

import geoavoid.studies.comparison as comparison_module
from geoavoid.cli import main
from geoavoid.files import atomic_write, write_json, write_text


def test_interrupted_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "summary.json"
    write_text(target, "old\n")

    def half_then_crash(tmp):
        with open(tmp, "w") as f:
            f.write("half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(target, half_then_crash)
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_interrupted_first_write_leaves_nothing(tmp_path):
    with pytest.raises(ValueError, match="Out of range float values are not JSON compliant"):
        write_json(tmp_path / "x.json", {"a": float("nan")})  # NaN is refused, nothing written
    assert list(tmp_path.iterdir()) == []


def test_interrupted_compare_resumes(tmp_path, monkeypatch, capsys):
    scenario = yaml.safe_load((CONFIGS / "paper_simulation.yaml").read_text())
    scenario["task"]["duration"] = 0.05
    (tmp_path / "short.yaml").write_text(yaml.safe_dump(scenario))
    config = tmp_path / "cmp.yaml"
    config.write_text(yaml.safe_dump({
        "scenarios": ["short.yaml"], "solvers": ["daqp", "quadprog", "osqp"],
        "controllers": [{"name": "gp", "mode": "gradient_projection", "k": 1.0}, {"name": "qp", "mode": "qp", "k": 1.0}],
    }))
    real = comparison_module.execute
    calls = []

    def interrupt_third(comparison, run):
        calls.append(run.key)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(comparison, run)

    monkeypatch.setattr(comparison_module, "execute", interrupt_third)
    out = tmp_path / "out"
    assert main(["compare", str(config), "--out", str(out)]) == 130
    assert "interrupted: files already written are complete" in capsys.readouterr().err
    with open(out / "results.csv", newline="") as f:
        assert [r["solver"] for r in csv.DictReader(f)] == ["-", "daqp"]
    monkeypatch.setattr(comparison_module, "execute", real)
    assert main(["compare", str(config), "--out", str(out)]) == 0
    assert f"resuming: 2 of 4 rows already in {out / 'results.csv'}" in capsys.readouterr().err
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["solver"] for r in rows] == ["-", "daqp", "quadprog", "osqp"]
    assert all(r["status"] == "ok" for r in rows)
    assert not [p for p in out.rglob("*.tmp")]


def test_written_files_get_the_mode_of_a_plain_open(tmp_path):
    """Not mkstemp's private 0o600: results are read by others (a web server, a group's analysis)."""
    import os
    import stat

    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    written = write_text(tmp_path / "atomic.txt", "x")
    assert stat.S_IMODE(os.stat(written).st_mode) == stat.S_IMODE(os.stat(plain).st_mode)
