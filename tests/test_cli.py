"""The command line: outputs of ``geoavoid run`` and one-line errors on bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import yaml
from conftest import CONFIGS, assert_drawn

from geoavoid.cli import main
from geoavoid.config import load_config
from geoavoid.exceptions import ConfigError

PAPER = CONFIGS / "paper_simulation.yaml"


@pytest.fixture
def paper_run(paper_cli_run):
    return paper_cli_run.folder


def test_run_writes_every_output(paper_run):
    names = {p.name for p in paper_run.iterdir()}
    assert names == {
        "summary.json", "distances.png", "gap_matrix.png", "fig5.png", "scene.png", "scene.html", "manifest.json",
        "config.yaml", "config.resolved.yaml",
        "timeseries_minimum_norm.csv", "timeseries_gradient_projection.csv",
    }
    for png in ("distances.png", "fig5.png", "scene.png", "gap_matrix.png"):
        assert_drawn(paper_run / png)


def test_summary_json_structure(paper_run):
    summary = json.loads((paper_run / "summary.json").read_text())
    assert summary["config"] == str(PAPER)
    assert len(summary["config_sha256"]) == 64
    assert {"python", "pin", "numpy", "geoavoid"} <= set(summary["versions"])
    mn = summary["controllers"]["minimum_norm"]
    gp = summary["controllers"]["gradient_projection"]
    assert mn["mode"] == "minimum_norm" and gp["mode"] == "gradient_projection"
    assert mn["samples"] == 401 and mn["wall_time_per_sample_s"] > 0
    assert sum(mn["status_counts"].values()) == 401  # one unit everywhere: 2 s / 5 ms + 1 samples
    for key in ("max_ee_position_error_m", "max_ee_orientation_error_rad", "max_qdot_norm_rad_s"):
        assert isinstance(mn[key], float)
    pair = mn["pairs"]["upper_arm-sphere"]
    assert pair["centre_distance_m"]["initial"] == pytest.approx(0.16803, abs=5e-6)
    assert pair["centre_distance_m"]["final"] == pytest.approx(0.10068, abs=5e-5)
    assert pair["gap_m"]["min"] == pytest.approx(pair["centre_distance_m"]["min"] - 0.14, abs=1e-12)
    assert pair["penetrates"] is True and pair["first_penetration_t"] == pytest.approx(0.995)
    assert set(pair["gap_m"]) == {"initial", "final", "min", "t_min"}
    assert gp["pairs"]["forearm-sphere"]["penetrates"] is False
    assert gp["pairs"]["forearm-sphere"]["first_penetration_t"] is None


def test_timeseries_csv_columns(paper_run):
    lines = (paper_run / "timeseries_minimum_norm.csv").read_text().splitlines()
    header = lines[0].split(",")
    for column in ("t", "q1", "q7", "centre_upper_arm-sphere", "gap_upper_arm-sphere",
                   "centre_forearm-sphere", "gap_forearm-sphere", "H", "ee_position_error", "qdot_norm"):
        assert column in header
    assert len(lines) == 402  # header + samples at t = 0, 5 ms, ..., 2 s
    last = dict(zip(header, lines[-1].split(",")))
    assert float(last["t"]) == pytest.approx(2.0)
    assert float(last["centre_upper_arm-sphere"]) == pytest.approx(0.10068, abs=5e-5)


@pytest.mark.slow
def test_default_output_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    config = yaml.safe_load(PAPER.read_text())
    config["task"]["duration"] = 0.05
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(config))
    assert main(["run", str(path)]) == 0
    assert (tmp_path / "results" / "short" / "summary.json").is_file()


def _paper_dict():
    return yaml.safe_load(PAPER.read_text())


def _set(data, path, value):
    node = data
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value


_DELETE = object()

BAD = [
    # (mutation path, value, key path in the message, words of the expectation)
    (("robot", "links", 0, "radios"), 40, "robot.links[0].radios", "unknown key 'radios' (did you mean 'radius'?)"),
    (("task", "dt"), _DELETE, "task.dt", "required key is missing"),
    (("task", "dt"), "fast", "task.dt", "valid number"),
    (("task", "duration"), float("nan"), "task.duration", "finite number"),
    (("potential", "threshold"), float("inf"), "potential.threshold", "finite number"),
    (("obstacles", 0, "radius"), -100, "obstacles[0].radius", "greater than 0"),
    (("robot", "links", 1, "radius"), 0, "robot.links[1].radius", "greater than 0"),
    (("task", "dt"), 0, "task.dt", "greater than 0"),
    (("task", "duration"), -2.0, "task.duration", "greater than 0"),
    (("controllers", 1, "mode"), "magic", "controllers[1].mode", "unknown mode 'magic'"),
    (("obstacles", 0), {"type": "cylinder", "name": "c", "base": [0, 0, 0], "top": [0, 0, 0], "radius": 10},
     "obstacles[0]", "zero axis"),
    (("task", "initial_joints"), [0, 1, 2], "task.initial_joints", "expected 7 values"),
    (("task", "initial_joints", 1), "pi/ten", "task.initial_joints[1]", "expression of pi"),
    (("robot", "dh", "rows", 2), [90, 0, 0], "robot.dh.rows[2]", "at least 4 items"),
    (("robot", "dh", "convention"), "craig", "robot.dh.convention", "'standard' or 'modified'"),
    (("units",), "inch", "units", "'m' or 'mm'"),
    (("controllers",), [], "controllers", "at least 1 item"),
    (("robot", "links", 0, "end"), "frame_9", "robot.links[0].end", "frame 'frame_9' is not in the model"),
    (("task", "velocity"), [1, 2, 3], "task.velocity", "at least 6 items"),
    (("controllers", 1, "k"), True, "controllers[1].k", "valid number"),
]


@pytest.mark.parametrize(("path", "value", "key", "expected"), BAD, ids=[b[2] + ":" + b[3][:20] for b in BAD])
def test_bad_config_is_one_line_with_file_key_and_expectation(tmp_path, capsys, path, value, key, expected):
    data = _paper_dict()
    _set(data, path, value)
    config = tmp_path / "bad.yaml"
    config.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    assert main(["run", str(config), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"error: {config}: {key}: ")
    assert expected in err
    assert not out.exists()  # nothing written


def test_config_error_api(tmp_path):
    config = tmp_path / "bad.yaml"
    data = _paper_dict()
    data["obstacles"][0]["centre"] = data["obstacles"][0].pop("center")
    config.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"obstacles\[0\]\.centre: unknown key 'centre' \(did you mean 'center'\?\)") as info:
        load_config(config)
    assert info.value.key == "obstacles[0].centre" and info.value.file == str(config)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("", "the file is empty"),
        ("robot: [1, 2\n", "invalid YAML at line"),
        ("- 1\n- 2\n", "expected a mapping of config keys; got list"),
    ],
)
def test_unreadable_files(tmp_path, capsys, text, expected):
    config = tmp_path / "bad.yaml"
    config.write_text(text)
    assert main(["run", str(config)]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {config}: {expected}" + err.split(expected, 1)[1] and err.count("\n") == 1


def test_missing_file(capsys, tmp_path):
    assert main(["run", str(tmp_path / "nope.yaml")]) == 2
    assert capsys.readouterr().err == f"error: {tmp_path / 'nope.yaml'}: file not found\n"


@pytest.mark.slow
def test_console_script_exit_status_and_no_traceback(tmp_path):
    config = tmp_path / "bad.yaml"
    data = _paper_dict()
    data["task"]["dt"] = -1
    config.write_text(yaml.safe_dump(data))
    proc = subprocess.run(
        [sys.executable, "-m", "geoavoid", "run", str(config)], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 2
    assert proc.stderr == f"error: {config}: task.dt: input should be greater than 0; got -1\n"


#: ``geoavoid.cli.entry`` in a fresh interpreter: after a handler that prints without flushing, and a command of its own.
_ENTRY_CASES = {
    # the command's status is the process's, and a handler's buffered line is flushed before the quick exit
    "handlers": ("import atexit, sys\n"
                 "atexit.register(lambda: print('handler ran'))\n"
                 "sys.argv = ['geoavoid', 'run', 'nope.yaml']\n",
                 (2, "handler ran\n", "error: nope.yaml: file not found\n")),
    # a non-daemon thread alive when the command returns is waited for, as Python waits for it
    "thread": ("import threading, time\n"
               "import geoavoid.cli as cli\n"
               "def late():\n"
               "    time.sleep(0.3)\n"
               "    print('thread done')\n"
               "cli.main = lambda: (threading.Thread(target=late).start(), 3)[1]\n",
               (3, "thread done\n", "")),
}


@pytest.mark.parametrize("case", sorted(_ENTRY_CASES))
def test_the_console_entry_exits_quickly_after_what_an_exit_must_do(case, tmp_path):
    """``geoavoid`` ends without Python's teardown, but only after the atexit handlers, the flush of stdout and
    stderr, and any thread that is not a daemon: as ``sys.exit`` would end."""
    setup, expected = _ENTRY_CASES[case]
    code = setup + "import geoavoid.cli\ngeoavoid.cli.entry()\nprint('not reached')\n"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, check=False)
    assert (proc.returncode, proc.stdout, proc.stderr) == expected


def test_numbers_are_read_as_yaml_1_2_reads_them(tmp_path):
    """``1e-9`` and ``1e-4`` are floats (PyYAML's YAML 1.1 reads them as strings); ``yes`` is a string."""
    text = PAPER.read_text().replace("kp: 1.0e-4", "kp: 1e-4").replace("name: paper_simulation", "name: yes")
    text += "  - {name: qp, mode: qp, solver: osqp, k: 1.0, solver_settings: {eps_abs: 1e-9, eps_rel: 1e-9}}\n"
    path = tmp_path / "numbers.yaml"
    path.write_text(text)
    cfg = load_config(path)
    assert cfg.potential.kp == 1e-4 and cfg.name == "yes"
    assert cfg.controllers[-1].solver_settings == {"eps_abs": 1e-9, "eps_rel": 1e-9}
    assert isinstance(cfg.controllers[-1].solver_settings["eps_abs"], float)


@pytest.mark.slow
def test_figures_group_pairs_by_obstacle_and_need_no_obstacle(tmp_path, recwarn):
    """Panels per obstacle and one for the self pairs; a scene without obstacles draws without a warning;
    fig5.png only where the config asks for it.
    """
    from geoavoid.reports.figures import panels_by_body

    groups = panels_by_body(["a-ball", "b-ball", "a-wall", "a-b"], ["a", "b"])
    assert groups == {"ball": [0, 1], "wall": [2], "self-collision": [3]}
    config = _paper_dict()
    config["obstacles"] = []
    config.pop("paper_figure")
    config["task"]["duration"] = 0.05
    path = tmp_path / "empty.yaml"
    path.write_text(yaml.safe_dump(config))
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 0
    assert_drawn(out / "distances.png")
    assert_drawn(out / "scene.png")
    assert not (out / "fig5.png").exists()
    assert not [w for w in recwarn.list if issubclass(w.category, UserWarning)], [str(w.message) for w in recwarn.list]


def _warnings_of(tmp_path, capsys, data, name="w.yaml"):
    from geoavoid.config import build_scenario, load_warnings

    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    cfg = load_config(path)
    return [f"warning: {line}" for line in load_warnings(cfg, build_scenario(cfg, path), path)]


@pytest.mark.slow
def test_plausibility_warnings(tmp_path, capsys):
    """One line each, naming the file and the key; the run continues."""
    data = _paper_dict()
    assert _warnings_of(tmp_path, capsys, data) == []  # the paper config is plausible
    six = _paper_dict()  # a 6-DOF arm for a 6-D task (the UR5 case): no null space
    six["robot"]["dh"]["rows"] = six["robot"]["dh"]["rows"][:6]
    six["robot"]["end_effector"] = "frame_6"
    six["task"]["initial_joints"] = six["task"]["initial_joints"][:6]
    (line,) = _warnings_of(tmp_path, capsys, six)
    assert "w.yaml: controllers[1]: gradient projection on a robot with 6 joints" in line
    assert "moves exactly as min-norm" in line
    six["task"]["duration"] = 0.01  # geoavoid run prints it on stderr and goes on
    (tmp_path / "six.yaml").write_text(yaml.safe_dump(six))
    assert main(["run", str(tmp_path / "six.yaml"), "--out", str(tmp_path / "out")]) == 0
    assert [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("warning: ")] == [
        line.replace("w.yaml", "six.yaml")
    ]
    uneven = _paper_dict()  # 2 s in steps of 3 ms: 666.7 steps, rounded
    uneven["task"]["dt"] = 0.003
    (line,) = _warnings_of(tmp_path, capsys, uneven)
    assert line == ("warning: " + str(tmp_path / "w.yaml") + ": task.duration: 2 s is not a multiple of dt = 0.003 s: "
                    "the run takes round(duration / dt) = 667 steps and ends at t = 2.001 s")  # fmt: skip
    rows = _paper_dict()
    rows["controllers"].append({"name": "qp", "mode": "qp", "k": 1.0, "distance_rows": {"form": "linearized"}})
    (line,) = _warnings_of(tmp_path, capsys, rows)
    assert "controllers[2].distance_rows: joints without a speed limit are capped at 10 rad/s" in line
    metres = _paper_dict()  # lengths in metres in a units: mm file
    metres["robot"]["dh"]["rows"] = [[r[0], r[1], r[2] / 1000, r[3] / 1000] for r in metres["robot"]["dh"]["rows"]]
    metres["robot"]["links"] = [dict(lk, radius=0.04) for lk in metres["robot"]["links"]]
    metres["obstacles"][0].update(center=[-0.23, 0.17, -0.1], radius=0.1)
    metres["potential"]["threshold"] = 0.25
    assert any("units: every link is shorter than 1 mm" in w for w in _warnings_of(tmp_path, capsys, metres))
    degrees = _paper_dict()
    degrees["task"]["initial_joints"] = [0, 18, 162, 30, 0, 90, 0]
    assert any("task.initial_joints: values beyond 2 pi" in w for w in _warnings_of(tmp_path, capsys, degrees))
    far = _paper_dict()
    far["obstacles"][0]["center"] = [5000, 0, 0]
    assert any("obstacles[0]: 'sphere' is" in w and "beyond twice" in w for w in _warnings_of(tmp_path, capsys, far))


def test_out_naming_a_file_is_refused_before_anything_runs(tmp_path, capsys):
    target = tmp_path / "a_file"
    target.write_text("keep me")
    for command in ("run", "compare"):
        config = PAPER if command == "run" else CONFIGS / "solver_comparison.yaml"
        assert main([command, str(config), "--out", str(target)]) == 2
        err = capsys.readouterr().err
        assert err == f"error: --out {target}: is a file; expected a folder (new or existing) for the results\n"
    assert target.read_text() == "keep me"


def test_run_and_compare_say_which_kind_of_config_they_were_given(capsys):
    assert main(["compare", str(PAPER), "--out", "/nonexistent/never"]) == 2
    assert "this is a run config (it has 'robot'); run it with geoavoid run" in capsys.readouterr().err
    assert main(["run", str(CONFIGS / "solver_comparison.yaml"), "--out", "/nonexistent/never"]) == 2
    assert "this is a comparison config (it has 'scenarios'); run it with geoavoid compare" in capsys.readouterr().err


@pytest.mark.slow
def test_a_closed_pipe_ends_the_run_quietly_with_its_files_written(tmp_path):
    """`geoavoid run ... | head -0`: no traceback, the shell's code for a closed pipe, every file there."""
    out = tmp_path / "out"
    process = subprocess.Popen([sys.executable, "-m", "geoavoid", "run", str(CONFIGS / "paper_simulation.yaml"),
                                "--out", str(out), "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    process.stdout.close()  # the reader leaves before the table is printed
    _, err = process.communicate(timeout=300)
    assert process.returncode == 141 and b"Traceback" not in err, err.decode()
    assert (out / "summary.json").is_file() and (out / "timeseries_gradient_projection.csv").is_file()
