"""What is known before the run: pairs in contact or inside the safe distance, static pairs, q0 outside the
limits, lengths in the wrong unit; and a pair in contact at the start no longer disables the other pairs."""

from __future__ import annotations

import io

import pytest
from conftest import CONFIGS
from ruamel.yaml import YAML

from geoavoid import simulate
from geoavoid.config import build_controllers, build_scenario, load_config, load_warnings
from geoavoid.exceptions import ConfigError


def _read(path):
    return YAML(typ="safe", pure=True).load(path.read_text())


def _write(tmp_path, data, name="c.yaml"):
    buffer = io.StringIO()
    YAML(typ="safe", pure=True).dump(data, buffer)
    path = tmp_path / name
    path.write_text(buffer.getvalue())
    return path


def _warnings(path):
    cfg = load_config(path)
    scenario = build_scenario(cfg, path)
    return scenario, load_warnings(cfg, scenario, path)


def test_shipped_paper_config_has_no_warning():
    _, lines = _warnings(CONFIGS / "paper_simulation.yaml")
    assert lines == []


def test_talos_without_its_srdf_names_the_overlap_before_the_run_and_keeps_the_other_pairs(tmp_path):
    """Torso and head capsules overlap by 105 mm at q0 (no SRDF to disable them): the warning names the pair and
    its gap; the QP cascade then meets every other row (only torso-head is reported violated), no step falls back,
    and no other pair penetrates (before: all 401 samples ran as gradient projection, the forearms penetrated)."""
    data = _read(CONFIGS / "talos_bimanual.yaml")
    del data["robot"]["srdf"]
    data["simulation"]["duration"] = 0.5
    data["controllers"] = [c for c in data["controllers"] if c["mode"] == "qp"]
    path = _write(tmp_path, data)
    scenario, lines = _warnings(path)
    assert any("pairs: torso-head in contact at the start: gap -0.1047 m" in line for line in lines), lines
    run = simulate(scenario, build_controllers(load_config(path), path, scenario.robot.nv)[0])
    assert "fallback" not in set(run.status)
    named = {item.rpartition(":")[0] for v in run.violated_rows if v for item in str(v).split(";")}
    assert named == {"torso-head"}
    others = [j for j, n in enumerate(run.pair_names) if n != "torso-head"]
    assert run.gap[:, others].min() > 0


def test_pairs_inside_the_safe_distance_and_static_pairs_are_listed(tmp_path):
    """A base capsule (no joint moves it) inside a fixed floor box: listed as static, not as a contact; a QP's
    safe distance larger than the start gap: the pairs inside it are named with their gaps."""
    data = _read(CONFIGS / "paper_simulation.yaml")
    data["robot"]["links"].append({"name": "base", "start": "frame_0", "end": "frame_0", "radius": 50})
    data["obstacles"].append({"type": "box", "name": "floor", "center": [0, 0, -20], "half_extents": [500, 500, 10]})
    data["controllers"].append({"name": "qp", "mode": "qp", "k": 1.0, "distance_rows": {
        "form": "damper", "safe_distance": 600, "influence_distance": 900}})
    path = _write(tmp_path, data)
    _, lines = _warnings(path)
    static = [line for line in lines if "static pairs" in line]
    assert len(static) == 1 and "base-floor (gap -40 mm)" in static[0], lines
    assert not any("base-floor in contact" in line for line in lines)
    inside = [line for line in lines if "inside the safe distance (0.6 m)" in line]
    assert inside and all(" mm" in line for line in inside)


def test_initial_joints_outside_the_limits_is_an_error_naming_the_joint(tmp_path):
    data = _read(CONFIGS / "panda_moving_obstacles.yaml")
    q0 = list(data["simulation"]["initial_joints"])
    q0[3] = 0.5  # panda_joint4 lies in [-3.0718, -0.0698]
    data["simulation"]["initial_joints"] = q0
    path = _write(tmp_path, data)
    with pytest.raises(ConfigError, match=r"simulation.initial_joints: joint panda_joint4 \(value 4\) starts at 0.5, "
                                          r"outside its limits \[-3.0718, -0.0698\]"):
        build_scenario(load_config(path), path)


@pytest.mark.parametrize(("units", "radius", "expect"), [("m", 40.0, "millimetres in a metre file?"),
                                                          ("mm", 0.04, "metres in a millimetre file?")])
def test_lengths_in_the_wrong_unit_are_said(tmp_path, units, radius, expect):
    data = _read(CONFIGS / "paper_simulation.yaml")
    data["robot"]["links"][0]["radius"] = radius
    if units == "m":  # the rest in metres too, so that only the radius looks wrong
        data["units"] = "m"
        data["robot"]["dh"]["rows"] = [[th, al, d / 1e3, a / 1e3] for th, al, d, a in data["robot"]["dh"]["rows"]]
        data["robot"]["links"][1]["radius"] = 0.04
        ob = data["obstacles"][0]
        ob["center"], ob["radius"] = [c / 1e3 for c in ob["center"]], ob["radius"] / 1e3
        data["task"]["velocity"] = [v / 1e3 for v in data["task"]["velocity"][:3]] + data["task"]["velocity"][3:]
        data["potential"] = {"kp": data["potential"]["kp"] * 1e6, "threshold": data["potential"]["threshold"] / 1e3,
                             "threshold_on": "gap"}
        data["controllers"] = data["controllers"][:2]
    path = _write(tmp_path, data)
    _, lines = _warnings(path)
    assert any("robot.links: link 'upper_arm' has radius" in line and expect in line for line in lines), lines


def test_a_target_beyond_the_reach_is_said(tmp_path):
    """The Panda's hand reaches at most the sum of its joint-to-joint distances (1.09 m to the TCP) from joint 1."""
    data = _read(CONFIGS / "panda_moving_spheres.yaml")
    _, lines = _warnings(CONFIGS / "panda_moving_spheres.yaml")
    assert not any("beyond the reach" in line for line in lines)
    data["tasks"][0]["target"]["position"] = [1.5, 0.0, 0.3]
    _, lines = _warnings(_write(tmp_path, data))
    assert any("tasks[0].target.position: 1.5 m from the first joint, beyond the reach of 'panda_hand_tcp' (1.09 m)"
               in line for line in lines), lines


def test_millimetre_lengths_in_a_metre_file_are_said(tmp_path):
    data = _read(CONFIGS / "paper_simulation.yaml")
    data["units"] = "m"  # the D-H lengths stay in millimetres: links of 262 and 363 "m"
    data["robot"]["links"] = [dict(lk, radius=0.04) for lk in data["robot"]["links"]]
    data["obstacles"][0].update(center=[-0.23, 0.17, -0.1], radius=0.1)
    data["potential"] = {"kp": 100.0, "threshold": 0.25, "threshold_on": "gap"}
    data["task"]["velocity"] = [0.02, 0, -0.05, 0, 0, 0]
    _, lines = _warnings(_write(tmp_path, data))
    assert any("units: a link is 363 m long; are the lengths in millimetres?" in line for line in lines), lines
