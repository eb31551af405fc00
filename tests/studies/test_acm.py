"""geoavoid acm: the allowed-collision matrix as MoveIt's setup assistant computes it, written as SRDF and read back."""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from conftest import CONFIGS
from ruamel.yaml import YAML

from geoavoid.cli import main
from geoavoid.config import build_scenario, load_config, load_warnings
from geoavoid.studies.acm import allowed_collisions, random_configurations


def _talos_without_srdf(tmp_path):
    data = YAML(typ="safe", pure=True).load((CONFIGS / "talos_bimanual.yaml").read_text())
    del data["robot"]["srdf"]
    buffer = io.StringIO()
    YAML(typ="safe", pure=True).dump(data, buffer)
    path = tmp_path / "talos.yaml"
    path.write_text(buffer.getvalue())
    return path, data


def test_random_configurations_stay_within_the_limits(paper_robot):
    robot = paper_robot.with_limits(lower=np.full(7, -1.0), upper=np.full(7, 0.5))
    q = random_configurations(robot, 500, seed=3)
    assert q.shape == (500, 7) and q.min() >= -1.0 and q.max() <= 0.5
    assert np.array_equal(q, random_configurations(robot, 500, seed=3))


def test_paper_arm_two_links_are_adjacent(paper_scenario):
    disabled = allowed_collisions(paper_scenario.robot, paper_scenario.q0, samples=50)
    assert [d.reason for d in disabled] == ["Adjacent"]


def test_talos_acm_disables_the_overlap_and_the_config_reads_it_back(tmp_path, capsys):
    """Torso and head overlap at q0 (Default); the SRDF written by geoavoid acm, given as robot.srdf, removes that
    pair from self_collision auto, and the load-time contact warning goes with it."""
    path, data = _talos_without_srdf(tmp_path)
    srdf = tmp_path / "talos_acm.srdf"
    assert main(["acm", str(path), "--samples", "200", "--out", str(srdf)]) == 0
    out = capsys.readouterr().out
    assert "body pairs disabled" in out and "Default" in out
    entries = {(e.get("link1"), e.get("link2")): e.get("reason") for e in ET.parse(srdf).getroot().iter("disable_collisions")}
    assert entries[("torso_2_link", "head_2_link")] == "Default"
    assert set(entries.values()) <= {"Adjacent", "Default", "Always", "Never"}
    cfg = load_config(path)
    before = build_scenario(cfg, path)
    assert "torso-head" in before.pairs.names
    data["robot"]["srdf"] = str(srdf)
    buffer = io.StringIO()
    YAML(typ="safe", pure=True).dump(data, buffer)
    path.write_text(buffer.getvalue())
    cfg = load_config(path)
    after = build_scenario(cfg, path)
    assert "torso-head" not in after.pairs.names
    assert not any("in contact at the start" in line for line in load_warnings(cfg, after, path))
    # every disabled pair is gone, every kept one is still there
    body = {lk.name: lk.body for lk in after.robot.links}
    kept = {frozenset((body[a], body[b])) for a, b in after.self_pairs}
    assert not kept & {frozenset(k) for k in entries}


def test_acm_is_deterministic_for_a_seed(tmp_path):
    path, _ = _talos_without_srdf(tmp_path)
    a, b = tmp_path / "a.srdf", tmp_path / "b.srdf"
    assert main(["acm", str(path), "--samples", "100", "--seed", "7", "--out", str(a)]) == 0
    assert main(["acm", str(path), "--samples", "100", "--seed", "7", "--out", str(b)]) == 0
    assert a.read_text() == b.read_text()
    with pytest.raises(SystemExit) as stop:  # argparse: "expected a whole number >= 1"
        main(["acm", str(path), "--samples", "0", "--out", str(a)])
    assert stop.value.code == 2
