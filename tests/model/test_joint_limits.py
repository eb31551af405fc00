"""Joint speeds and accelerations: reported per joint against the robot's limits, bounded where asked."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import CONFIGS

from geoavoid import GradientProjection, MinimumNorm, QPController, QPSettings, simulate
from geoavoid.config import load_scenario
from geoavoid.limits.joint_box import acceleration_bounds
from geoavoid.exceptions import ConfigError, ModelError


def test_with_limits_copies_and_checks(paper_robot):
    limited = paper_robot.with_limits(velocity=np.full(7, 0.5), acceleration=np.full(7, 2.0))
    assert np.all(limited.qdot_max == 0.5) and np.all(limited.qddot_max == 2.0)
    assert not np.any(paper_robot.qdot_max == 0.5) and np.all(paper_robot.qddot_max >= 1e6)  # the original kept
    with pytest.raises(ModelError, match="acceleration: expected 7 values"):
        paper_robot.with_limits(acceleration=[1.0, 2.0])
    with pytest.raises(ModelError, match="joint 2 has lower 1 above upper 0"):
        paper_robot.with_limits(lower=[0, 1, 0, 0, 0, 0, 0], upper=[1, 0, 1, 1, 1, 1, 1])


def test_peak_joint_speed_is_per_joint_with_its_ratio_and_the_norm_keeps_its_own_name(paper_scenario):
    """summary.json's max_joint_speed is the largest |qdot_i| (not |qdot|), with the joint and its ratio to the limit."""
    robot = paper_scenario.robot.with_limits(velocity=np.full(7, 0.1))
    run = simulate(replace(paper_scenario, robot=robot), MinimumNorm("mn"))
    summary = run.summary()
    speed = np.abs(run.qdot)
    k, i = np.unravel_index(np.argmax(speed), speed.shape)
    assert summary["max_joint_speed_rad_s"] == pytest.approx(speed[k, i])
    assert summary["max_joint_speed_joint"] == robot.velocity_names[i]
    assert summary["max_joint_speed_ratio"] == pytest.approx(speed[k, i] / 0.1)
    assert summary["max_qdot_norm_rad_s"] == pytest.approx(np.linalg.norm(run.qdot, axis=1).max())
    assert summary["max_qdot_norm_rad_s"] > summary["max_joint_speed_rad_s"]  # the norm is not a joint speed
    # min-norm ignores the limit: the run says so, joint by joint, in the note
    over = summary["exceeded"]
    assert over and all(v["speed"]["max_ratio"] > 1 for v in over.values())
    name = robot.velocity_names[i]
    assert f"{name} over its speed limit (0.1 rad/s)" in run.notes()
    assert over[name]["speed"]["samples"] == int((speed[:, i] > 0.1 * (1 + 1e-6)).sum())


def test_a_joint_over_its_limit_in_one_sample_reads_at_that_time(paper_scenario):
    """One sample over a limit is "in 1 sample, ... at t = ...", not "from t = ..." (which read as lasting)."""
    free = simulate(paper_scenario, MinimumNorm("mn"))
    speed = np.abs(free.qdot)
    i = int(np.argmax(speed.max(axis=0)))
    top, second = np.sort(speed[:, i])[-2:][::-1]
    limits = np.full(7, 10.0)
    limits[i] = 0.5 * (top + second)  # only the fastest sample of joint i is over
    run = simulate(replace(paper_scenario, robot=paper_scenario.robot.with_limits(velocity=limits)), MinimumNorm("mn"))
    k = int(np.argmax(np.abs(run.qdot[:, i])))
    name = paper_scenario.robot.velocity_names[i]
    assert f"{name} over its speed limit ({limits[i]:.4g} rad/s) in 1 sample, up to " in run.notes()
    assert f"x, at t = {run.t[k]:.3f} s" in run.notes()


def test_a_ratio_just_over_a_limit_reads_over_it_in_the_note():
    """A solver's tolerance over a speed limit (1.0003x) printed as "1x" read as within it."""
    from geoavoid.results import limit_ratio_text

    assert [limit_ratio_text(r) for r in (1.0003, 1.0000031, 1.005, 1.6, 1.29, 12.5)] == [
        "1.00030", "1.0000031", "1.0050", "1.6", "1.29", "12.5"]  # fmt: skip


def test_a_run_within_its_limits_reports_no_excess(paper_scenario):
    run = simulate(paper_scenario, GradientProjection("gp", 1.0))
    summary = run.summary()
    assert summary["exceeded"] == {} and "limit" not in run.notes()
    assert summary["max_joint_speed_ratio"] is None  # the paper's D-H robot has no speed limits


def test_speed_scaling_keeps_the_direction_within_the_speed_limits(paper_scenario):
    robot = paper_scenario.robot.with_limits(velocity=np.full(7, 0.1))
    scenario = replace(paper_scenario, robot=robot, duration=0.5)
    plain = simulate(scenario, GradientProjection("gp", 1.0))
    scaled = simulate(scenario, GradientProjection("gp", 1.0, speed_scaling=True))
    assert np.abs(scaled.qdot).max() <= 0.1 + 1e-12
    assert "speed_scaled" in set(scaled.status) and scaled.summary()["exceeded"] == {}
    # the first command is the plain one, scaled (same state at t = 0)
    alpha = 0.1 / np.abs(plain.qdot[0]).max()
    np.testing.assert_allclose(scaled.qdot[0], alpha * plain.qdot[0], rtol=1e-12)


def test_acceleration_bounds_intersect_and_resolve_an_empty_intersection():
    lb, ub = np.array([-1.0, 0.5, -1.0]), np.array([1.0, 1.0, 1.0])
    lo, hi = acceleration_bounds(lb, ub, np.array([0.0, 0.0, 0.9]), np.full(3, 10.0), 0.01)
    np.testing.assert_allclose(lo, [-0.1, 0.1, 0.8])  # joint 2 must reach 0.5 but can only add 0.1: it does
    np.testing.assert_allclose(hi, [0.1, 0.1, 1.0])


@pytest.mark.parametrize("fast", [True, False])
def test_the_qp_keeps_every_joint_within_its_acceleration_limit(paper_scenario, fast):
    """From rest, with 5 rad/s^2 per joint: the command never changes by more than 5 dt per step."""
    robot = paper_scenario.robot.with_limits(acceleration=np.full(7, 5.0))
    run = simulate(replace(paper_scenario, robot=robot), QPController("qp", QPSettings(solver="daqp", k=1.0)), fast=fast)
    assert np.abs(run.qddot).max() <= 5.0 * (1 + 1e-9)
    assert run.summary()["max_joint_acceleration_ratio"] <= 1 + 1e-9
    assert "fallback" not in set(run.status)
    if fast:  # the fused QP has the acceleration box: the plain path's trajectory, compiled but where the policy runs
        plain = simulate(replace(paper_scenario, robot=robot), QPController("qp", QPSettings(solver="daqp", k=1.0)),
                         fast=False)  # fmt: skip
        np.testing.assert_allclose(run.q, plain.q, rtol=0, atol=1e-10)
        assert list(run.status) == list(plain.status)
        handed = np.array([bool(r) for r in run.python_reason])
        # from rest the hard task cannot be met: relaxed, and the fused QP relaxes compiled (none handed back)
        assert 0 < (run.status == "relaxed").sum() < 20 and not handed.any()
    # without the limit the same run's command jumps at the start
    free = simulate(paper_scenario, QPController("qp", QPSettings(solver="daqp", k=1.0)))
    assert np.abs(free.qddot).max() > 5.0


def test_config_joint_limits_reach_a_urdf_robot(tmp_path):
    text = (CONFIGS / "panda_moving_obstacles.yaml").read_text()
    scenario = load_scenario(CONFIGS / "panda_moving_obstacles.yaml")
    assert np.all(scenario.robot.qddot_max > 1e6) or "acceleration" in text
    n = scenario.robot.nv
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("robot:\n", f"robot:\n  joint_limits: {{acceleration: {[1.0] * (n + 1)}}}\n", 1))
    with pytest.raises(ConfigError, match=r"robot.joint_limits.acceleration.*expected 7 values"):
        load_scenario(bad)
    good = tmp_path / "good.yaml"
    good.write_text(text.replace("robot:\n", f"robot:\n  joint_limits: {{velocity: {[0.5] * n}}}\n", 1))
    assert np.all(load_scenario(good).robot.qdot_max == 0.5)
