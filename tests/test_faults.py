"""Bad inputs and faults that end in one line: a malformed URDF, an SRDF of another robot, repeated sweep axes,
a worker count of zero."""

from __future__ import annotations

from dataclasses import replace

import pytest
import yaml
from conftest import CONFIGS

from geoavoid.cli import main
from geoavoid.config import build_scenario, load_config, load_warnings


def test_a_malformed_urdf_is_one_line_with_the_parsers_words(tmp_path, capfd):
    (tmp_path / "bad.urdf").write_text('<robot name="x"><link name="a"/><joint name="j" type="revolute"><parent '
                                       'link="a"/><child link="b"/></joint></robot')  # unterminated
    text = (CONFIGS / "panda_moving_spheres.yaml").read_text()
    config = tmp_path / "c.yaml"
    config.write_text(text.replace('"example-robot-data:panda_description/urdf/panda.urdf"', '"bad.urdf"'))
    assert main(["run", str(config), "--out", str(tmp_path / "out")]) == 2
    err = capfd.readouterr().err  # file descriptor 2 itself: what urdfdom's C++ printed too
    assert err.count("\n") == 1 and err.startswith(f"error: {config}: robot: cannot read URDF"), err
    assert "XML_ERROR" in err


def test_an_srdf_of_another_robot_is_said(tmp_path):
    (tmp_path / "other.srdf").write_text('<robot name="other"><disable_collisions link1="foo" link2="bar" '
                                         'reason="Never"/></robot>')
    data = yaml.safe_load((CONFIGS / "talos_bimanual.yaml").read_text())
    data["robot"]["srdf"] = str(tmp_path / "other.srdf")
    config = tmp_path / "c.yaml"
    config.write_text(yaml.safe_dump(data))
    cfg = load_config(config)
    lines = load_warnings(cfg, build_scenario(cfg, config), config)
    assert any("robot.srdf: none of its links are links of this robot (bar, foo)" in line for line in lines), lines
    shipped = CONFIGS / "talos_bimanual.yaml"  # its own SRDF: no such line
    cfg = load_config(shipped)
    assert not any("robot.srdf" in line for line in load_warnings(cfg, build_scenario(cfg, shipped), shipped))


def test_the_same_key_on_two_sweep_axes_is_refused(tmp_path, capsys):
    config = {"base": str(CONFIGS / "paper_simulation.yaml"), "mode": "grid",
              "axes": [{"key": "potential.kp", "values": [1e-5]}, {"key": "potential.kp", "values": [1e-4]}]}  # fmt: skip
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(config))
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the key 'potential.kp' is on two axes" in err


def test_zero_workers_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["sweep", str(CONFIGS / "sweeps" / "paper_gains.yaml"), "--workers", "0", "--out", str(tmp_path)])
    assert stop.value.code == 2
    assert "expected a whole number >= 1; got 0" in capsys.readouterr().err


_LANDS_IN = """
import os, signal, sys
import geoavoid.cli as cli


class Lands:
    def __del__(self):  # a finalizer: Python prints and ignores what it raises
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(1000):  # the handler runs here and raises inside the finalizer
            pass


def caught():
    try:
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(1000):
            pass
    except KeyboardInterrupt:  # a library that catches the interrupt and goes on
        pass


def report():  # a simulation's progress, after a sample
    from geoavoid.progress import Progress

    Progress("x", quiet=True)(1, 2)


def fake_run(*args, **kwargs):
    {where}
    for _ in range(1000):
        pass
    print("finished", flush=True)
    return 0


cli.run = fake_run
sys.exit(cli.main(["run", sys.argv[1]]))
"""


@pytest.mark.parametrize("where", ["Lands()", "caught()", "Lands(); report()"])
def test_an_interrupt_python_or_a_library_swallowed_is_still_one_line_and_130(tmp_path, where):
    """A Ctrl-C that lands in a finalizer (Python prints its traceback and goes on: seen once under load, the run
    then ended with exit 0) or that a library catches: exit 130 and the one line, no traceback. The finalizer's is
    raised again at the next progress report, so the command stops there; without one it is said at the end."""
    import subprocess
    import sys

    script = tmp_path / "lands.py"
    script.write_text(_LANDS_IN.format(where=where))
    done = subprocess.run([sys.executable, str(script), str(CONFIGS / "paper_simulation.yaml")], capture_output=True,
                          text=True, timeout=60)  # fmt: skip
    assert done.returncode == 130, (done.stdout, done.stderr)
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("interrupted"), done.stderr
    assert ("finished" in done.stdout) == ("report" not in where)


@pytest.mark.slow
def test_sigint_during_the_imports_is_one_line_and_130(tmp_path):
    """An interrupt in the first second of `geoavoid run` (numba, Pinocchio and the figures still importing):
    exit 130 and one line, no KeyboardInterrupt traceback."""
    import shutil
    import signal
    import subprocess
    import time

    exe = shutil.which("geoavoid")
    assert exe is not None
    process = subprocess.Popen([exe, "run", str(CONFIGS / "paper_simulation.yaml"), "--out", str(tmp_path / "o")],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    time.sleep(0.6)  # `import geoavoid.cli` takes about 0.1 s here; the command's imports about 2 s
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=60)
    assert process.returncode == 130, (out, err)
    assert "Traceback" not in err and err.count("\n") == 1 and err.startswith("interrupted"), err


@pytest.mark.slow
def test_a_second_writer_of_a_folder_is_refused_naming_the_holder(tmp_path, capsys, monkeypatch):
    import geoavoid._kernel_cache as compiled
    from geoavoid.files import folder_lock

    monkeypatch.setattr(compiled, "cache_is_cold", lambda folder=None: True)  # refused before the compile note

    out = tmp_path / "out"
    with folder_lock(out, "run other.yaml"):
        assert main(["run", str(CONFIGS / "paper_simulation.yaml"), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"error: {out}: another geoavoid is writing here (pid " in err
    assert "geoavoid run other.yaml, since" in err
    assert not (out / "summary.json").exists()  # nothing of the refused run
    monkeypatch.undo()
    assert main(["run", str(CONFIGS / "paper_simulation.yaml"), "--out", str(out), "--quiet", "--no-html"]) == 0


@pytest.mark.parametrize("case", ["parent_is_a_file", "name_too_long"])
def test_an_out_that_cannot_be_made_is_one_line_before_any_work(tmp_path, capsys, monkeypatch, case):
    """Said before the compile note of a cold cache too: a fresh install learns of a bad --out at once, not after
    30 s of compiling (the note came first, and on CI's cold cache the error was the second line)."""
    import geoavoid._kernel_cache as compiled

    monkeypatch.setattr(compiled, "cache_is_cold", lambda folder=None: True)
    if case == "parent_is_a_file":
        (tmp_path / "file").write_text("x")
        out, cause = tmp_path / "file" / "out", "Not a directory"
    else:
        out, cause = tmp_path / ("x" * 300), "File name too long"
    assert main(["run", str(CONFIGS / "paper_simulation.yaml"), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"cannot write the results here ({cause})" in err, err


@pytest.fixture()
def tmpfs(tmp_path):
    """A 64 KiB tmpfs (root only: skipped where this machine does not allow mounting)."""
    import subprocess

    mount = tmp_path / "mnt"
    mount.mkdir()
    made = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)], capture_output=True)
    if made.returncode:
        pytest.skip(f"cannot mount a tmpfs here ({made.stderr.decode().strip()})")
    yield mount
    subprocess.run(["umount", str(mount)], check=True)  # busy: a process of the run still holds a file there


def test_a_read_only_out_is_refused_before_the_simulation(tmpfs, capsys):
    import subprocess

    subprocess.run(["mount", "-o", "remount,ro", str(tmpfs)], check=True)
    assert main(["run", str(CONFIGS / "paper_simulation.yaml"), "--out", str(tmpfs / "out")]) == 2
    captured = capsys.readouterr()
    assert "cannot write the results here (Read-only file system)" in captured.err
    assert "done" not in captured.out + captured.err  # refused before any controller ran


def test_a_full_disk_is_one_line_and_leaves_no_complete_looking_summary(tmpfs, capsys):
    out = tmpfs / "out"
    assert main(["run", str(CONFIGS / "paper_simulation.yaml"), "--out", str(out), "--quiet", "--no-html"]) == 1
    err = "".join(line for line in capsys.readouterr().err.splitlines(keepends=True)
                  if not line.startswith("compiling kernels (first run"))  # the note of a cold numba cache
    assert err.count("\n") == 1 and "cannot write (No space left on device)" in err, err
    # nothing that looks complete: the folder is gone if nothing was written, else it has no summary and no temporary
    assert not out.exists() or (not (out / "summary.json").exists()
                                and not [p for p in out.iterdir() if p.name.endswith(".tmp")])  # fmt: skip


@pytest.mark.slow
def test_an_unreachable_scheduler_is_one_line_and_leaves_nothing(tmp_path, capsys, monkeypatch):
    import time

    import geoavoid.studies.sweep as sweep_module

    monkeypatch.setattr(sweep_module, "SCHEDULER_TIMEOUT", 1.0)
    out = tmp_path / "out"
    start = time.perf_counter()
    assert main(["sweep", str(CONFIGS / "sweeps" / "paper_gains.yaml"), "--scheduler", "tcp://127.0.0.1:9",
                 "--out", str(out), "--quiet"]) == 2  # fmt: skip
    assert time.perf_counter() - start < 30
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error: --scheduler tcp://127.0.0.1:9: no Dask scheduler answered within 1 s" in err
    assert not out.exists()


def _paper_with(tmp_path, controllers):
    data = yaml.safe_load((CONFIGS / "paper_simulation.yaml").read_text())
    data["controllers"] = [c for c in data["controllers"] if c["name"] in controllers]
    path = tmp_path / "paper.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.slow
def test_a_rerun_removes_the_older_runs_files_it_does_not_write(tmp_path):
    """Two controllers, then one: the second's series of the first run goes; so does an old verify.json."""
    import json

    out = tmp_path / "out"
    assert main(["run", str(_paper_with(tmp_path, ["minimum_norm", "gradient_projection"])), "--out", str(out),
                 "--quiet", "--no-html", "--verify"]) == 0  # fmt: skip
    assert (out / "timeseries_gradient_projection.csv").is_file() and (out / "verify.json").is_file()
    assert "verify.json" in json.loads((out / "manifest.json").read_text())["files"]
    assert main(["run", str(_paper_with(tmp_path, ["minimum_norm"])), "--out", str(out), "--quiet", "--no-html"]) == 0
    assert not (out / "timeseries_gradient_projection.csv").exists() and not (out / "verify.json").exists()
    files = json.loads((out / "manifest.json").read_text())["files"]
    assert sorted(p.name for p in out.iterdir()) == sorted(files + ["manifest.json"])


@pytest.mark.slow
def test_an_interrupted_run_into_an_older_runs_folder_is_not_read_as_complete(tmp_path, monkeypatch, capsys):
    """The new series written, then an interrupt before the figures: no manifest, so view refuses in one line
    (before: it rendered the mix of new series and the old summary without a word)."""
    import geoavoid.reports.output as output

    out = tmp_path / "out"
    assert main(["run", str(CONFIGS / "paper_simulation.yaml"), "--out", str(out), "--quiet", "--no-html"]) == 0

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    entries = tuple(replace(e, write=interrupted) if e.name == "scene.png" else e for e in output.OUTPUTS)
    assert entries != output.OUTPUTS  # the manifest has the 3-D figure, whose writer is interrupted
    monkeypatch.setattr(output, "OUTPUTS", entries)
    assert main(["run", str(CONFIGS / "paper_simulation.yaml"), "--out", str(out), "--quiet", "--no-html"]) == 130
    capsys.readouterr()
    assert main(["view", str(out), "--no-open"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no manifest.json: the run that wrote this folder did not finish" in err


def test_each_command_names_the_kind_of_a_config_it_was_given(tmp_path, capsys):
    """A run config to sweep, a sweep config to run, a typo in a sweep config (before: "unknown key 'units' (did you
    mean 'units'?)" and the run config's keys)."""
    assert main(["sweep", str(CONFIGS / "paper_simulation.yaml"), "--out", str(tmp_path / "a")]) == 2
    assert "this is a run config (it has 'robot'); run it with geoavoid run" in capsys.readouterr().err
    assert main(["run", str(CONFIGS / "sweeps" / "paper_gains.yaml"), "--out", str(tmp_path / "b")]) == 2
    assert "this is a sweep config (it has 'axes'); run it with geoavoid sweep" in capsys.readouterr().err
    typo = tmp_path / "typo.yaml"
    typo.write_text("name: x\nbse: ../paper_simulation.yaml\n")
    assert main(["sweep", str(typo), "--out", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert "bse: unknown key 'bse' (did you mean 'base'?); expected one of ['axes', 'base'," in err


@pytest.mark.slow
def test_a_stack_runs_csv_holds_no_nan(tmp_path):
    """Not-applicable task columns (the posture task's linear error, a position task's angular error) are empty."""
    data = yaml.safe_load((CONFIGS / "panda_moving_obstacles.yaml").read_text())
    data["simulation"]["duration"] = 0.3
    data["controllers"] = data["controllers"][1:2]
    config = tmp_path / "short.yaml"
    config.write_text(yaml.safe_dump(data))
    assert main(["run", str(config), "--out", str(tmp_path), "--quiet", "--no-html"]) == 0
    for csv_file in tmp_path.glob("timeseries_*.csv"):
        text = csv_file.read_text()
        assert "nan" not in text.lower()


@pytest.mark.slow
def test_a_results_folder_stands_alone(tmp_path, monkeypatch, capsys):
    """The run's config and its resolved form travel with the folder: view and verify work after the folder moved
    and from another directory, with the scenario as it ran (the config edited since changes nothing)."""
    import json
    import shutil

    config = _paper_with(tmp_path, ["minimum_norm"])
    out = tmp_path / "out"
    assert main(["run", str(config), "--out", str(out), "--quiet", "--no-html"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config_copy"] == "config.yaml" and summary["config_resolved"] == "config.resolved.yaml"
    assert (out / "config.yaml").read_text() == config.read_text()
    moved = tmp_path / "elsewhere" / "run"
    shutil.move(str(out), str(moved))
    config.write_text(config.read_text().replace("radius: 100", "radius: 150"))  # edited since the run
    monkeypatch.chdir(tmp_path / "elsewhere")
    capsys.readouterr()
    assert main(["view", "run", "--no-open"]) == 0
    assert main(["verify", "run"]) == 0
    err = capsys.readouterr().err
    assert "changed since the run" not in err
    report = json.loads((moved / "verify.json").read_text())
    assert report["controllers"]["minimum_norm"]["max_disagreement_separated_m"] < 1e-9  # the sphere as it ran


@pytest.mark.slow
def test_a_scheduler_without_workers_is_one_line(tmp_path, capsys, monkeypatch):
    from distributed import LocalCluster

    import geoavoid.studies.sweep as sweep_module

    monkeypatch.setattr(sweep_module, "WORKER_TIMEOUT", 1.0)
    with LocalCluster(n_workers=0, processes=False, dashboard_address=None) as cluster:
        out = tmp_path / "out"
        assert main(["sweep", str(CONFIGS / "sweeps" / "paper_gains.yaml"), "--scheduler", cluster.scheduler_address,
                     "--out", str(out), "--quiet"]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "the scheduler has no worker after 1 s" in err
    assert not out.exists()


@pytest.mark.slow
def test_a_sweep_of_ten_million_points_is_refused_at_once(tmp_path, capsys):
    """A 10^7-point grid: refused in one line naming the bound, before any variation is built (before: 300 s and
    3 GB, nothing said); max_variations raises the bound."""
    import time

    config = {"base": str(CONFIGS / "paper_simulation.yaml"), "mode": "grid", "axes": [
        {"key": "potential.kp", "values": [1e-5 * (k + 1) for k in range(10_000)]},
        {"key": "potential.threshold", "values": [50 + k for k in range(1_000)]}]}  # fmt: skip
    path = tmp_path / "huge.yaml"
    path.write_text(yaml.safe_dump(config))
    start = time.perf_counter()
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    assert time.perf_counter() - start < 20
    err = capsys.readouterr().err
    assert "max_variations: the sweep has 10,000,000 variations, above the bound of 100,000" in err
    assert not (tmp_path / "out").exists()
