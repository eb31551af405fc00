"""Shared fixtures: the paper's robot and scenario, built once per session."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from geoavoid.config import build_scenario, load_config

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"

# Table 1 of the paper: [theta, alpha] in degrees, [d, a] in metres.
TABLE1 = [
    (0, -90, 0.0, 0.0),
    (90, 90, 0.1035, 0.0),
    (90, 0, 0.0, 0.262),
    (90, 90, 0.0, 0.0),
    (0, -60, 0.363, 0.0),
    (0, 60, 0.0, 0.0),
    (0, 0, 0.0, 0.0),
]
Q0_SIMULATION = np.array([0, np.pi / 10, 9 * np.pi / 10, np.pi / 6, 0, np.pi / 2, 0])


@pytest.fixture(scope="session")
def paper_scenario():
    """Scenario of configs/paper_simulation.yaml (SI units)."""
    path = CONFIGS / "paper_simulation.yaml"
    return build_scenario(load_config(path), path)


@pytest.fixture(scope="session")
def paper_experiment_scenario():
    """Scenario of configs/paper_experiment.yaml (SI units)."""
    path = CONFIGS / "paper_experiment.yaml"
    return build_scenario(load_config(path), path)


@pytest.fixture(scope="session")
def paper_robot(paper_scenario):
    """The 7-DOF robot of Table 1 with r0 = 40 mm links."""
    return paper_scenario.robot
