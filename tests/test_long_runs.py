"""Long runs: 10,000 steps after a moving target with feedback stay bounded; a seeded soak subset."""

from __future__ import annotations

import importlib.util
from dataclasses import replace

import numpy as np
import pytest
from conftest import CONFIGS, ROOT

from geoavoid import Damping, DistanceRows, GradientProjection, QPController, QPSettings, load_scenario, simulate


@pytest.fixture(scope="module")
def moving_target():
    """The Section III arm follows a 50 x 30 mm ellipse at 0.2 Hz for 50 s (10,000 steps)."""
    base = load_scenario(CONFIGS / "paper_simulation.yaml")
    task = replace(base.task, velocity=np.zeros(6), feedback_gain=10.0, amplitude=np.array([0.05, 0.0, 0.03]), frequency=0.2)
    return replace(base, task=task, duration=50.0)


@pytest.mark.parametrize(
    "controller",
    [
        GradientProjection("gp", 1.0, Damping("adaptive", 0.05, 0.05)),
        QPController("qp", QPSettings(solver="daqp", k=0.001, rows=DistanceRows("damper", 0.01, 0.1, 0.05))),
    ],
    ids=["gradient_projection", "qp_damper"],
)
def test_ten_thousand_steps_stay_bounded(moving_target, controller):
    result = simulate(moving_target, controller)
    assert result.steps == 10_000
    for name in ("q", "qdot", "gap", "H", "ee_position_error"):
        assert np.all(np.isfinite(getattr(result, name)))
    # No drift: the tracking error stays small and does not grow over 50 s.
    assert result.ee_position_error.max() < 1e-3  # [m]
    assert result.ee_position_error[-2000:].max() <= 1.05 * result.ee_position_error[2000:4000].max()
    assert result.ee_orientation_error.max() < 5e-3  # [rad]
    # No blow-up: joint speeds and angles stay bounded, the links stay clear.
    assert result.qdot_norm.max() < 6.0 and np.abs(result.q).max() < 2 * np.pi
    assert result.gap.min() > 0
    assert set(result.status) == {"ok"}


def _soak_module():
    spec = importlib.util.spec_from_file_location("soak", ROOT / "experiments" / "soak.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_soak_subset_has_no_nan_and_no_crash_and_the_known_collisions():
    """Seven scenarios of the seed-0 soak, chosen to show each finding (README, Reliability).

    Min-norm collides in 20, 47 and 121; gradient projection (and the QP without
    rows, which is the same step) in 0, 11, 20 and 62: with the paper's lambda of
    250 mm eq. 16 is nearly flat near contact, so descending the sum trades one
    pair's approach for others' retreat. The hard rows keep every run clear.
    """
    soak = _soak_module()
    report = soak.soak(seed=0, duration=0.5, only=[0, 11, 20, 47, 62, 121, 150])
    assert report["scenarios"] == 7
    collided = {mode: [c["scenario"] for c in s["collisions"]] for mode, s in report["modes"].items()}
    for mode, stats in report["modes"].items():
        assert stats["runs"] == 7, mode
        assert stats["nan_runs"] == 0 and stats["crashed_runs"] == 0, (mode, stats)
        assert stats["collision_free"] == 7 - len(collided[mode])
    assert collided["minimum_norm"] == [20, 47, 121]
    assert collided["gradient_projection"] == [0, 11, 20, 62]
    assert collided["qp"] == collided["gradient_projection"]
    assert collided["qp_linearized"] == [] and collided["qp_damper"] == []
