"""Hard states: each test writes down the behaviour it expects.

Common to all: no output holds NaN or infinity, and the results record what
happened (status per step, fallbacks, penetration).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import CONFIGS

import geoavoid.solvers.generic as solvers_module
from geoavoid import GradientProjection, MinimumNorm, QPController, QPSettings, load_scenario, simulate
from geoavoid.cli import main
from geoavoid.controllers.linalg import Damping
from geoavoid.controllers.qp import DistanceRows
from geoavoid.engine.simulation import evaluate
from geoavoid.exceptions import NoSolutionFound
from geoavoid.geometry import Cylinder, Sphere
from geoavoid.model import LinkSpec, Robot
from geoavoid.scenario import Scenario

ADAPTIVE = Damping("adaptive", mu=0.05, epsilon=0.05)


@pytest.fixture()
def base():
    return load_scenario(CONFIGS / "paper_simulation.yaml")


def _finite(result, scenario):
    """Every recorded value finite; every sample of ``scenario`` there, once, on the grid t_k = k dt."""
    for name in ("q", "qdot", "gap", "centre", "H", "ee_position_error", "ee_orientation_error", "sigma_min", "slack_norm"):
        assert np.all(np.isfinite(getattr(result, name))), name
    summary = result.summary()
    # The expected count comes from the scenario, not from the result: a run cut short or a sample skipped fails.
    n = scenario.n_steps + 1
    assert not result.stopped and summary["samples"] == n and sum(summary["status_counts"].values()) == n
    np.testing.assert_allclose(result.t, np.arange(n) * scenario.dt, atol=1e-12)
    return summary


def _with_obstacles(scenario, obstacles, robot=None):
    robot = robot or scenario.robot
    weights = np.ones(len(robot.links) * len(obstacles))
    return Scenario(scenario.name, robot, tuple(obstacles), scenario.q0, scenario.task,
                    replace(scenario.potential, weights=weights), scenario.dt, scenario.duration)


def _start_points(scenario):
    kin = scenario.robot.kinematics(scenario.q0)
    return kin.segment_start, kin.segment_end


@pytest.mark.slow
def test_start_in_penetration_pushes_out(base, tmp_path, capsys):
    """Start with the elbow inside a sphere: gradient projection drives the gap up;
    the penetration is flagged from t = 0; the QP with hard rows relaxes or falls back.
    """
    _, ends = _start_points(base)
    scenario = _with_obstacles(base, [Sphere("sphere", ends[0] + [0.0, 0.0, 0.05], 0.1)])
    assert scenario.pairs.evaluate(scenario.robot.kinematics(scenario.q0)).gap.min() < 0
    gp = simulate(scenario, GradientProjection("gp", 1.0))
    summary = _finite(gp, scenario)
    pair = summary["pairs"]["upper_arm-sphere"]
    assert pair["penetrates"] and pair["first_penetration_t"] == 0.0
    assert pair["gap_m"]["final"] > pair["gap_m"]["initial"] + 0.05
    # it gets out: the last sample in contact is the one before the first clear one, and the note says when
    j = scenario.pairs.names.index("upper_arm-sphere")
    out_at = int(np.flatnonzero(gp.gap[:, j] >= 0.0)[0])
    assert out_at > 0 and np.all(gp.gap[out_at:, j] >= 0.0)
    assert pair["last_penetration_t"] == gp.t[out_at - 1] and pair["samples_in_contact"] == out_at
    assert pair["contact_spells"] == 1
    assert f"upper_arm-sphere penetrates from t = 0.000 s to {gp.t[out_at - 1]:.3f} s" in gp.notes()
    qp = simulate(scenario, QPController("qp", QPSettings(solver="daqp", k=1.0, rows=DistanceRows("linearized", 0.01, 0.1))))
    summary = _finite(qp, scenario)
    assert sum(summary["status_counts"].values()) == scenario.n_steps + 1  # 2 s / 5 ms + 1: every sample ran
    assert qp.gap[-1].min() > qp.gap[0].min()
    # the CLI says it in one line
    config = tmp_path / "inside.yaml"
    text = (CONFIGS / "paper_simulation.yaml").read_text()
    centre_mm = (ends[0] + [0.0, 0.0, 0.05]) * 1e3
    config.write_text(text.replace("center: [-230, 170, -100]", f"center: [{centre_mm[0]:.3f}, {centre_mm[1]:.3f}, {centre_mm[2]:.3f}]"))
    assert main(["run", str(config), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "note: gradient_projection: upper_arm-sphere penetrates from t = 0.000 s" in out


def test_a_contact_is_said_with_its_end_and_its_spells():
    """The note's contact: from its first sample to its last, "the end" when the run ends in it, spells counted."""
    from geoavoid.results import contact_spells, contact_text

    t = np.arange(10) * 0.1
    assert contact_text(t, np.array([0, 1, 2])) == "from t = 0.000 s to 0.200 s"
    assert contact_text(t, np.array([7, 8, 9])) == "from t = 0.700 s to the end"
    assert contact_text(t, np.array([1, 2, 5, 9])) == "from t = 0.100 s to the end (3 spells, 4 samples)"
    assert contact_text(t, np.array([4])) == "at t = 0.400 s"  # one sample: no "from 0.400 s to 0.400 s"
    assert [contact_spells(np.array(i, dtype=int)) for i in ([], [4], [1, 2, 3], [1, 3])] == [0, 1, 1, 2]
    from geoavoid.results import samples_text

    assert [samples_text(n) for n in (0, 1, 2)] == ["0 samples", "1 sample", "2 samples"]


def test_start_outside_the_joint_limits_returns_at_top_speed(base):
    """q3 starts 0.33 rad above its upper limit: the QP's box brings it back at the
    speed limit (1 rad/s), the task gives way through the slack, and q3 then stays inside.
    """
    upper = base.robot.q_max.copy()
    upper[2] = 2.5
    scenario = replace(base, duration=1.0, robot=base.robot.with_limits(upper=upper, velocity=np.full(7, 1.0)))
    result = simulate(scenario, QPController("qp", QPSettings(solver="daqp", k=1.0)))
    _finite(result, scenario)
    over = result.q[:, 2] - 2.5
    first_inside = np.flatnonzero(over <= 1e-9)[0]
    assert np.allclose(result.qdot[: first_inside - 1, 2], -1.0, atol=1e-6)  # back at top speed
    assert -1.0 - 1e-9 <= result.qdot[first_inside - 1, 2] < 0  # the last step lands on the limit
    assert np.all(over[first_inside:] <= 1e-9)  # and stays inside
    assert set(result.status[:first_inside]) <= {"ok", "relaxed"}


def test_stretched_arm_singularity(base):
    """The D-H zero posture stretches the arm (rank 4). Plain pseudo-inverse: finite but
    up to ~100 rad/s; adaptive damped least squares keeps |qdot| below 1 rad/s.
    """
    scenario = replace(base, q0=base.robot.home.copy(), duration=0.5)
    plain = simulate(scenario, MinimumNorm("mn"))
    damped = simulate(scenario, MinimumNorm("mn", ADAPTIVE))
    for result in (plain, damped):
        _finite(result, scenario)
        assert result.sigma_min[0] < 1e-12  # recorded
    assert damped.qdot_norm.max() < 1.0
    assert plain.qdot_norm.max() > 10 * damped.qdot_norm.max()


def test_wrist_alignment_loses_the_redundancy_not_the_rank(base):
    """q6 = 0 makes the axes of joints 5 and 7 coincide (alpha5 = -alpha6): J keeps rank 6
    with two equal columns, min-norm splits the motion equally between them.
    """
    q0 = base.q0.copy()
    q0[5] = 0.0
    kin = base.robot.kinematics(q0)
    np.testing.assert_allclose(kin.J[:, 4], kin.J[:, 6], atol=1e-12)
    scenario = replace(base, q0=q0, duration=0.05)
    result = simulate(scenario, MinimumNorm("mn"))
    _finite(result, scenario)
    np.testing.assert_allclose(result.qdot[0, 4], result.qdot[0, 6], atol=1e-12)
    assert result.sigma_min[0] > 0.05


def test_task_that_cannot_be_met(base):
    """0.5 m/s along x for 2 s leaves the workspace: the error grows and is recorded, the
    damped controller stays bounded; the QP with speed limits relaxes the task.
    """
    task = replace(base.task, velocity=np.array([0.5, 0, 0, 0, 0, 0]))
    scenario = replace(base, task=task)
    damped = simulate(scenario, MinimumNorm("mn", ADAPTIVE))
    _finite(damped, scenario)
    assert damped.ee_position_error.max() > 0.1 and damped.qdot_norm.max() < 10
    scenario = replace(scenario, robot=base.robot.with_limits(velocity=np.full(7, 2.0)))
    qp = simulate(scenario, QPController("qp", QPSettings(solver="daqp", k=1.0)))
    summary = _finite(qp, scenario)
    assert summary["status_counts"].get("relaxed", 0) > 0
    assert np.all(np.abs(qp.qdot) <= 2.0 + 1e-9)


def test_obstacle_that_swallows_a_whole_link(base):
    """A 1 m sphere around the base holds both links: every gap is negative from the start."""
    scenario = _with_obstacles(base, [Sphere("room", [0.0, 0.0, 0.0], 1.0)])
    for controller in (MinimumNorm("mn"), GradientProjection("gp", 1.0)):
        result = simulate(scenario, controller)
        summary = _finite(result, scenario)
        assert np.all(result.gap < 0)
        assert all(p["penetrates"] and p["first_penetration_t"] == 0.0 for p in summary["pairs"].values())


def test_zero_length_link(base):
    """A link between frame_5 and frame_6, which coincide in Table 1: a ball, not a segment."""
    robot = base.robot
    links = list(robot.links) + [LinkSpec("wrist", "frame_5", "frame_6", 0.03)]
    wrist_robot = Robot(robot.model, links, robot.end_effector, robot.home)
    kin = wrist_robot.kinematics(base.q0)
    np.testing.assert_allclose(kin.segment_start[2], kin.segment_end[2], atol=1e-15)
    scenario = _with_obstacles(base, base.obstacles, robot=wrist_robot)
    result = simulate(scenario, GradientProjection("gp", 1.0))
    _finite(result, scenario)
    centre = base.obstacles[0].center
    expected = np.linalg.norm(centre - kin.segment_start[2]) - 0.1 - 0.03
    assert result.gap[0, 2] == pytest.approx(expected, abs=1e-12)


def test_two_obstacles_pinching_one_link(base):
    """Spheres on either side of the forearm, 15 mm gaps: the potentials push opposite ways;
    the QP with hard rows keeps both gaps above d_safe or records its fallbacks.
    """
    starts, ends = _start_points(base)
    mid = 0.5 * (starts[1] + ends[1])
    axis = (ends[1] - starts[1]) / np.linalg.norm(ends[1] - starts[1])
    side = np.cross(axis, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    offset = 0.05 + 0.04 + 0.015
    scenario = _with_obstacles(base, [Sphere("left", mid + offset * side, 0.05), Sphere("right", mid - offset * side, 0.05)])
    gaps0 = scenario.pairs.evaluate(scenario.robot.kinematics(base.q0)).gap
    np.testing.assert_allclose(gaps0[2:], 0.015, atol=1e-9)
    gp = simulate(scenario, GradientProjection("gp", 1.0))
    _finite(gp, scenario)
    qp = simulate(scenario, QPController("qp", QPSettings(solver="daqp", k=1.0, rows=DistanceRows("linearized", 0.005, 0.05))))
    summary = _finite(qp, scenario)
    ok = qp.status == "ok"
    assert np.all(qp.gap[ok] > 0.005 - 2e-4)
    assert summary["status_counts"].get("ok", 0) + summary["status_counts"].get("relaxed", 0) + summary["status_counts"].get("fallback", 0) == scenario.n_steps + 1


def test_segment_parallel_to_a_cylinder_axis(base):
    """A cylinder parallel to the forearm, 20 mm away: a continuum of closest points; the
    gap is exact, its gradient finite, and gradient projection moves away.
    """
    starts, ends = _start_points(base)
    axis = ends[1] - starts[1]
    side = np.cross(axis, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    offset = 0.04 + 0.05 + 0.02
    cylinder = Cylinder("bar", starts[1] + offset * side - 0.2 * axis, ends[1] + offset * side + 0.2 * axis, 0.05)
    scenario = _with_obstacles(base, [cylinder])
    gap0 = scenario.pairs.evaluate(scenario.robot.kinematics(base.q0)).gap[1]
    assert gap0 == pytest.approx(0.02, abs=1e-9)
    result = simulate(scenario, GradientProjection("gp", 1.0))
    _finite(result, scenario)
    assert result.gap[:, 1].min() > 0 and result.gap[-1, 1] > gap0


def test_sphere_centre_on_a_link_axis(base):
    """The sphere's centre on the forearm's axis: gap = -(r + r0), the normal is chosen
    perpendicular to the link, and the run stays finite and moves the link off the centre.
    """
    starts, ends = _start_points(base)
    scenario = _with_obstacles(base, [Sphere("ball", 0.5 * (starts[1] + ends[1]), 0.05)])
    result = simulate(scenario, GradientProjection("gp", 1.0))
    _finite(result, scenario)
    assert result.gap[0, 1] == pytest.approx(-0.09, abs=1e-12)
    assert result.gap[-1, 1] > result.gap[0, 1]


def _infeasible_rows(base):
    """Hard rows demanding 50 mm clearance from the start, speed limits 0.05 rad/s."""
    starts, ends = _start_points(base)
    scenario = _with_obstacles(base, [Sphere("ball", ends[1] + [0.0, 0.0, 0.12], 0.05)])
    return replace(scenario, duration=0.25)


def test_infeasible_qp_with_hard_rows(base):
    """Rows that no bounded velocity satisfies: relaxing the task does not help; the safety
    level (least violation, box hard) fires at every such step, each use is counted, the
    box holds, and no step falls back to gradient projection. With the safety level left
    out of the policy, the gradient-projection fallback fires instead, brought into the box.
    """
    scenario = _infeasible_rows(base)
    scenario = replace(scenario, robot=scenario.robot.with_limits(velocity=np.full(7, 0.05)))
    robot = scenario.robot
    settings = QPSettings(solver="daqp", k=1.0, rows=DistanceRows("linearized", 0.05, 0.2))
    result = simulate(scenario, QPController("qp", settings))
    summary = _finite(result, scenario)
    assert summary["fallback_counts"].get("least_violation", 0) > 0
    assert "gradient_projection" not in summary["fallback_counts"]
    assert summary["status_counts"].get("least_violation", 0) == summary["fallback_counts"]["least_violation"]
    assert summary["row_violations"]["samples"] == summary["fallback_counts"]["least_violation"]
    assert np.abs(result.qdot).max() <= 0.05 + 1e-12
    old = simulate(scenario, QPController("qp", replace(settings, on_failure=("relax", "gradient_projection"))))
    summary = _finite(old, scenario)
    assert summary["fallback_counts"].get("gradient_projection", 0) > 0
    assert summary["status_counts"].get("fallback", 0) == summary["fallback_counts"]["gradient_projection"]
    assert np.abs(old.qdot).max() <= 0.05 + 1e-12
    with pytest.raises(NoSolutionFound, match=r"step 0: .*active distance rows: .*forearm-ball"):
        kin = robot.kinematics(scenario.q0)
        ctx, _ = evaluate(scenario, scenario.q0, 0.0, 0, kin.ee_position, kin.ee_rotation)
        QPController("qp", replace(settings, on_failure=("relax", "stop"))).step(ctx)


def test_solver_that_raises(base, monkeypatch):
    """A backend that raises: each step falls back, the reason is kept for 'stop'."""

    def boom(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(solvers_module.qpsolvers, "solve_problem", boom)
    scenario = replace(base, duration=0.05)
    result = simulate(scenario, QPController("qp", QPSettings(solver="quadprog", k=1.0)))
    summary = _finite(result, scenario)
    assert summary["status_counts"] == {"fallback": 11}
    np.testing.assert_allclose(result.qdot, simulate(scenario, GradientProjection("gp", 1.0)).qdot, atol=1e-12)
    stopped = simulate(scenario, QPController("qp", QPSettings(solver="quadprog", k=1.0, on_failure=("stop",))))
    assert stopped.stopped == "step 0: QP has no solution (RuntimeError: boom); active distance rows: none"
    import daqp

    monkeypatch.setattr(daqp, "solve", boom)  # the native daqp path too (the fused kernel calls daqp's C code)
    qp = QPController("qp", QPSettings(solver="daqp", k=1.0, on_failure=("stop",)))
    stopped = simulate(scenario, qp, fast=False)
    assert stopped.stopped == "step 0: QP has no solution (RuntimeError: boom); active distance rows: none"


@pytest.mark.parametrize("fast", [True, False], ids=["fused", "plain"])
@pytest.mark.filterwarnings("ignore:overflow encountered", "ignore:invalid value encountered")
def test_overflowing_gain_holds_still_and_says_so(base, fast, caplog):
    """A potential gain so large that the command overflows: never integrated, recorded as 'nonfinite'."""
    scenario = replace(base, duration=0.02, potential=replace(base.potential, kp=1e308))
    result = simulate(scenario, GradientProjection("gp", 1.0), fast=fast)
    summary = _finite(result, scenario)
    assert summary["status_counts"] == {"nonfinite": 5}
    assert np.all(result.q == scenario.q0) and np.all(result.qdot == 0.0)
    assert "non-finite joint velocity; holding still" in caplog.text
    if fast:  # the fused step hands such a step back rather than return it
        from geoavoid.engine.fused import FusedStep

        kin = scenario.robot.kinematics(scenario.q0)
        fused = FusedStep(scenario, GradientProjection("gp", 1.0), kin.ee_position, kin.ee_rotation)
        assert fused.step(scenario.q0, 0.0) is None


def test_wall_time_counts_neither_progress_reporting_nor_the_first_compile(paper_scenario):
    """A progress callback that sleeps 2 ms per sample (0.8 s in all) does not enter the wall time."""
    import time as _time

    calls = []

    def slow(done, total):
        calls.append((done, total))
        _time.sleep(0.002)

    result = simulate(paper_scenario, GradientProjection("gp", 1.0), progress=slow)
    assert calls[-1] == (401, 401) and len(calls) == 401  # samples, as summary.json counts them
    assert result.wall_time < 0.4  # the loop alone (about 0.01 s here), not the 0.8 s of sleeping
    summary = result.summary()
    assert summary["samples"] == 401 and summary["compile_time_s"] == result.compile_time >= 0.0


def test_a_note_says_each_fallback_once_with_its_status(paper_scenario):
    """A status that names its fallback (least_violation, relaxed) is not said again as "with fallback ..."; a
    step that fell back to gradient projection says so; a fallback that no status names is still said."""
    run = simulate(replace(paper_scenario, duration=0.1), MinimumNorm("mn"))
    n = len(run.t)
    status = np.array(["least_violation"] * 3 + ["relaxed"] * 2 + ["fallback"] * 2 + ["ok"] * (n - 7), dtype=object)
    fallback = np.array(["least_violation"] * 3 + ["relax"] * 2 + ["gradient_projection"] * 2 + ["hold"]
                        + [""] * (n - 8), dtype=object)  # fmt: skip
    notes = replace(run, status=status, fallback=fallback).notes()
    assert f"2 of {n} samples fell back to gradient_projection; 3 of {n} samples least_violation; " \
        f"2 of {n} samples relaxed; 1 sample with fallback hold" in notes  # fmt: skip
    assert "with fallback least_violation" not in notes and "with fallback relax" not in notes
