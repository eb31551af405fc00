"""The paper's Section III and IV runs against the reference numbers of docs/design.md."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CONFIGS

from geoavoid.config import build_controllers, load_config
from geoavoid.engine.simulation import simulate

MM = 1e-3


@pytest.fixture(scope="module")
def section3(paper_scenario):
    controllers = build_controllers(load_config(CONFIGS / "paper_simulation.yaml"))
    return {c.name: simulate(paper_scenario, c) for c in controllers}


def test_minimum_norm_reference_numbers(section3):
    res = section3["minimum_norm"]
    assert res.steps == 400 and res.t[-1] == pytest.approx(2.0)
    d1, d2 = res.centre[:, 0], res.centre[:, 1]  # upper arm, forearm
    assert d1[0] == pytest.approx(168.03 * MM, abs=0.005 * MM)
    assert d2[0] == pytest.approx(177.73 * MM, abs=0.005 * MM)
    assert d1[-1] == pytest.approx(100.68 * MM, abs=0.05 * MM)
    assert d2[-1] == pytest.approx(103.50 * MM, abs=0.05 * MM)
    touching = np.flatnonzero(res.gap.min(axis=1) < 0)  # d < r + r0 = 140 mm
    assert res.t[touching[0]] == pytest.approx(0.995, abs=0.0051)
    assert np.all(np.diff(d1) < 0) and np.all(np.diff(d2) < 0)  # u1, f1 decline


def test_gradient_projection_rises_levels_off_and_never_touches(section3):
    res = section3["gradient_projection"]
    t = res.t
    first = t <= 0.5
    for j in range(2):
        d = res.centre[:, j]
        assert np.all(np.diff(d[first]) > 0)  # both distances rise in the first 0.5 s
        rise_early = d[t == 0.5][0] - d[0]
        rise_late = d[-1] - d[np.argmin(np.abs(t - 1.5))]
        assert rise_early > 50 * MM and abs(rise_late) < 0.1 * rise_early  # ... and level off
    assert res.gap.min() > 0  # the links never touch the sphere
    assert res.ee_position_error.max() < 5 * MM  # the task is still followed (open loop)


def test_section4_minimum_norm_hits_the_balloon_and_avoidance_does_not(paper_experiment_scenario):
    controllers = build_controllers(load_config(CONFIGS / "paper_experiment.yaml"))
    runs = {c.name: simulate(paper_experiment_scenario, c) for c in controllers}
    assert runs["minimum_norm"].steps == 800
    mn = runs["minimum_norm"].summary()["pairs"]
    assert mn["upper_arm-sphere"]["penetrates"]  # Fig. 7(b): the upper arm collides
    # with r0 = 40 mm; any r0 > 36.3 mm collides (docs/design.md)
    assert mn["upper_arm-sphere"]["gap_m"]["min"] == pytest.approx(-3.7 * MM, abs=0.1 * MM)
    assert runs["gradient_projection"].gap.min() > 0  # Fig. 7(a)


def test_feedback_removes_open_loop_drift(paper_scenario):
    from dataclasses import replace

    from geoavoid.controllers.gradient_projection import GradientProjection

    closed = replace(paper_scenario, task=replace(paper_scenario.task, feedback_gain=20.0))
    open_loop = simulate(paper_scenario, GradientProjection("gp", 1.0))
    with_feedback = simulate(closed, GradientProjection("gp", 1.0))
    # open loop the Euler drift stays (2.9 mm at 2 s); K = 20/s pulls it back (5 um)
    assert with_feedback.ee_position_error[-1] < 0.01 * open_loop.ee_position_error[-1]
    assert with_feedback.ee_position_error.max() < 0.25 * open_loop.ee_position_error.max()
    assert with_feedback.gap.min() > 0
