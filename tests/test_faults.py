"""Bad inputs and faults that end in one line: a malformed URDF, an SRDF of another robot, repeated sweep axes,
a worker count of zero."""

from __future__ import annotations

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
