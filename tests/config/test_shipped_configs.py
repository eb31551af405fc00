"""Every shipped config loads: each experiment config builds its scenario (robot, obstacles, pairs), each comparison
config its scenarios; a config added to configs/ is checked by being there."""

from __future__ import annotations

import pytest
from conftest import CONFIGS

from geoavoid.config import load_scenario
from geoavoid.studies.comparison import load_comparison

SHIPPED = sorted(CONFIGS.glob("*.yaml"))
COMPARISONS = {"solver_comparison.yaml", "wholebody_comparison.yaml"}


def test_the_configs_folder_is_what_this_test_expects():
    assert len(SHIPPED) >= 17 and COMPARISONS <= {p.name for p in SHIPPED}


@pytest.mark.parametrize("path", [p for p in SHIPPED if p.name not in COMPARISONS], ids=lambda p: p.stem)
def test_every_experiment_config_builds_its_scenario(path):
    scenario = load_scenario(path)
    assert scenario.robot.links and scenario.pairs.n_pairs == len(scenario.pairs.names) > 0
    kinds = {ob.kind for ob in scenario.obstacles}
    if path.stem == "panda_point_cloud":
        assert kinds == {"points"} and len(scenario.obstacles[0].points) == 10_000
    if path.stem in ("xarm7_meshes", "ur5_meshes"):
        assert "mesh" in kinds and "box" in kinds
    if path.stem == "panda_table_scene":
        assert {"box", "cylinder", "sphere", "mesh"} <= kinds


@pytest.mark.parametrize("name", sorted(COMPARISONS))
def test_every_comparison_config_loads(name):
    cfg = load_comparison(CONFIGS / name)
    assert cfg.scenarios
