"""The safety level: infeasible distance rows and box are solved for their least violation, never dropped."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import CONFIGS, ROOT

from geoavoid import QPController, QPSettings, load_scenario, simulate
from geoavoid.controllers.qp import DistanceRows
from geoavoid.controllers.safety import least_violation, relaxed_bounds, scale_into_box, violated_rows
from geoavoid.geometry import Sphere
from geoavoid.scenario import Scenario
from geoavoid.solvers import solve

CASES = ROOT / "tests" / "data" / "cases"


def _daqp(problem):
    return solve(problem, "daqp")


def test_least_violation_of_a_row_beyond_the_box_is_the_distance_to_it():
    """qdot_1 >= 2 with |qdot| <= 1: the box is kept, the row misses by exactly 1 m/s; the other row holds."""
    G = np.array([[-1.0, 0.0], [0.0, 1.0]])  # -qdot1 <= -2, qdot2 <= -0.5
    h = np.array([-2.0, -0.5])
    lb, ub = -np.ones(2), np.ones(2)
    lv = least_violation(G, h, lb, ub, _daqp)
    assert lv.outcome.found
    np.testing.assert_allclose(lv.qdot, [1.0, -0.5], atol=1e-9)
    np.testing.assert_allclose(lv.slack, [1.0, 0.0], atol=1e-9)
    assert violated_rows(lv.slack, ("a", "b")) == (("a", pytest.approx(1.0, abs=1e-9)),)
    # the second QP's rows: the violated one moved out by its violation, the met one kept (up to the margin)
    h2 = relaxed_bounds(h, lv.slack)
    assert np.all(G @ lv.qdot <= h2) and h2[1] == pytest.approx(-0.5, abs=1e-8)


def test_a_row_no_joint_can_change_takes_its_own_violation_only():
    """A static pair (zero gradient, in contact by 0.1 m/s of row): every other row stays hard."""
    G = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, -1.0, 1.0]])
    h = np.array([-0.1, 0.2, 0.3])
    lv = least_violation(G, h, -np.ones(3), np.ones(3), _daqp)
    np.testing.assert_allclose(lv.slack, [0.1, 0.0, 0.0], atol=1e-9)
    assert np.all(G[1:] @ lv.qdot <= h[1:] + 1e-9)


def test_scale_into_box_keeps_the_direction_and_the_box():
    lb, ub = np.array([-1.0, -2.0, -1.0]), np.array([1.0, 2.0, 1.0])
    qdot = np.array([4.0, -2.0, 0.5])
    scaled = scale_into_box(qdot, lb, ub)
    np.testing.assert_allclose(scaled, qdot / 4.0)  # one factor, set by joint 1
    assert np.all(scaled >= lb) and np.all(scaled <= ub)
    # a joint outside its position limits: the box excludes 0, the command is clipped per joint
    clipped = scale_into_box(qdot, np.array([0.5, -2.0, -1.0]), ub)
    np.testing.assert_allclose(clipped, [1.0, -2.0, 0.5])


@pytest.fixture()
def infeasible(paper_scenario):
    """The paper scene with the sphere over the elbow (gap < 0 at q0), on a copy of the robot limited to 1 rad/s
    per joint: the linearized row asks for more than the box allows, so rows and box have no common solution."""
    base = replace(paper_scenario, robot=paper_scenario.robot.with_limits(velocity=np.full(7, 1.0)))
    kin = base.robot.kinematics(base.q0)
    sphere = Sphere("sphere", kin.segment_end[0] + [0.0, 0.0, 0.05], 0.1)
    weights = np.ones(len(base.robot.links))
    return Scenario(base.name, base.robot, (sphere,), base.q0, base.task, replace(base.potential, weights=weights),
                    base.dt, 0.5)


ROWS = DistanceRows("linearized", 0.01, 0.1)


@pytest.mark.parametrize("fast", [True, False])
def test_infeasible_rows_are_never_dropped_single_task(infeasible, fast):
    """Every sample whose rows and box conflict solves their least violation: no gradient-projection fallback,
    the box holds in every sample, the violated row is named and sized, and the gap grows."""
    qp = QPController("qp", QPSettings(solver="daqp", k=1.0, rows=ROWS))
    run = simulate(infeasible, qp, fast=fast)
    status = set(run.status)
    assert "least_violation" in status and "fallback" not in status, status
    assert np.all(np.abs(run.qdot) <= 1.0 + 1e-9)  # the box is never dropped
    lv = run.status == "least_violation"
    assert np.all(run.worst_row_violation[lv] > 0)
    assert all(str(v).startswith("upper_arm-sphere:") for v in run.violated_rows[lv])  # the worst first
    assert run.gap[-1, 0] > run.gap[0, 0] + 0.01  # pushed out
    summary = run.summary()["row_violations"]
    assert summary["samples"] == int(lv.sum()) and list(summary["pairs"])[0] == "upper_arm-sphere"
    assert set(summary["pairs"]) <= {"upper_arm-sphere", "forearm-sphere"}  # the sphere sits on the elbow
    assert "distance rows not met in" in run.notes() and "upper_arm-sphere by up to" in run.notes()


def test_a_comparison_says_which_failed_solves_took_the_least_violation(infeasible):
    """The comparison report's "what failed" line names the least-violation samples; it had counted them as level
    QPs solved on a second attempt (a single-task QP has no levels)."""
    from geoavoid.reports.comparison_report import failure_text
    from geoavoid.studies.comparison import metrics

    run = simulate(infeasible, QPController("qp", QPSettings(solver="daqp", k=1.0, rows=ROWS)))
    row = metrics(run, ROWS.influence_distance)
    least = int((run.status == "least_violation").sum())
    assert least and row["least_violation_samples"] == least
    text = failure_text(row)
    assert f"{least} took the least violation of the rows and the box" in text
    again = row["failed_samples"] - least - row["relaxed_samples"]
    assert (f"{again} solved a level QP on a second attempt" in text) == (again > 0)
    assert " 0 " not in text  # only what happened is said
    assert failure_text({"failed_samples": 13, "level_skipped_samples": 13}) == \
        "13 samples failed at the first solve: 13 kept the levels above a failed level QP"  # fmt: skip
    assert failure_text({**row, "error": "stopped: no solution"}) == "stopped: no solution"


def test_infeasible_single_task_fused_and_plain_paths_agree(infeasible, monkeypatch):
    """The fused step hands an infeasible QP to the one policy: the same trajectory as the Python path on the same
    routines, bit for bit, and the same statuses as the plain path (fast=False), whose kinematics come from
    Pinocchio frame by frame: its last-bit differences move the least-violation commands by up to about 1e-6 rad/s
    (daqp's tolerance on those degenerate QPs; measured 6e-7), and the trajectory with them."""
    from geoavoid.engine.fused import FusedStep

    qp = QPController("qp", QPSettings(solver="daqp", k=1.0, rows=ROWS))
    fused, plain = simulate(infeasible, qp, fast=True), simulate(infeasible, qp, fast=False)
    assert (fused.python_reason != "").any() and (fused.python_reason == "").any()  # some steps handed back
    with monkeypatch.context() as patch:
        patch.setattr(FusedStep, "step", lambda self, q, t, **kw: setattr(self, "handed_back", "refused"))
        python = simulate(infeasible, qp)
    assert set(python.python_reason) == {"refused"}
    np.testing.assert_array_equal(fused.qdot, python.qdot)
    np.testing.assert_array_equal(fused.status, python.status)
    np.testing.assert_array_equal(fused.status, plain.status)
    assert fused.status[0] == "least_violation"  # from the first sample
    np.testing.assert_allclose(fused.qdot, plain.qdot, atol=1e-5)  # within daqp's tolerance of those QPs


def test_old_policy_still_available_and_now_keeps_the_box(infeasible):
    """on_failure [relax, gradient_projection] (no safety level): the fallback says which rows its command
    violates, and is brought into the box."""
    qp = QPController("qp", QPSettings(solver="daqp", k=1.0, rows=ROWS, on_failure=("relax", "gradient_projection")))
    run = simulate(infeasible, qp)
    fallback = run.status == "fallback"
    assert fallback.any()
    assert np.all(np.abs(run.qdot) <= 1.0 + 1e-9)
    named = {item.rpartition(":")[0] for v in run.violated_rows[fallback] if v for item in str(v).split(";")}
    assert named and named <= {"upper_arm-sphere", "forearm-sphere"}


@pytest.mark.slow
@pytest.mark.parametrize(("solver", "eps_abs"), [("osqp", 1e-3), ("proxqp", 1e-5)])
def test_safety_level_on_other_solvers(infeasible, solver, eps_abs):
    """The same policy through qpsolvers; the box holds to the solver's own default tolerance ``eps_abs``."""
    qp = QPController("qp", QPSettings(solver=solver, k=1.0, rows=ROWS))
    run = simulate(replace(infeasible, duration=0.1), qp)
    assert "least_violation" in set(run.status) and "fallback" not in set(run.status)
    assert np.all(np.abs(run.qdot) <= 1.0 + eps_abs)


def test_neo_scene_that_collided_keeps_a_positive_gap():
    """The NEO-like scene (Panda, two spheres at 0.19 and 0.25 m/s) where the damper QP's fallback dropped its rows
    and link3 entered sphere s1 by 17.2 mm: with the safety level no pair penetrates and no step falls back."""
    scenario = load_scenario(CASES / "neo_var19_qp_damper.yaml")
    from geoavoid.config import build_controllers, load_config

    controller = build_controllers(load_config(CASES / "neo_var19_qp_damper.yaml"))[0]
    run = simulate(scenario, controller)
    assert run.gap.min() > 0.0, run.pair_names[int(np.argmin(run.gap.min(axis=0)))]
    assert "fallback" not in set(run.status)
    assert (run.status == "least_violation").sum() > 0  # the scene does reach infeasible rows


def test_xarm7_base_in_the_floor_is_said_before_the_run_and_disables_nothing():
    """A static pair in contact (the base capsule 20 mm inside a fixed floor): listed at load time; every step meets
    every other row (base-floor alone is reported violated, by its own 111 mm/s), no step falls back, and the hand
    keeps clear of the crossing ball (before: 301 of 301 steps fell back without naming the pair)."""
    from geoavoid.config import build_controllers, load_config, load_warnings

    path = CASES / "xarm7_base_in_floor.yaml"
    cfg = load_config(path)
    scenario = load_scenario(path)
    lines = load_warnings(cfg, scenario, path)
    assert any("static pairs" in line and "base-floor (gap -0.02 m)" in line for line in lines), lines
    run = simulate(scenario, build_controllers(cfg, path, scenario.robot.nv)[0])
    assert "fallback" not in set(run.status)
    named = {item.rpartition(":")[0] for v in run.violated_rows if v for item in str(v).split(";")}
    assert named == {"base-floor"}
    assert run.worst_row_violation.max() == pytest.approx(0.5 * 0.04 / 0.18, rel=1e-6)  # xi (d_s - d) / (d_in - d_s)
    others = [j for j, n in enumerate(run.pair_names) if n != "base-floor"]
    assert run.gap[:, others].min() > 0.02 - 1e-3
    assert np.abs(run.qdot).max() <= 3.14 + 1e-9  # the URDF's speed limits hold


@pytest.mark.parametrize("fast", [True, False])
def test_neo_scene_stack_same_policy_on_both_paths(fast):
    """The cascade's safety level on the fused path (which hands the infeasible step to the one policy) and on the
    plain path: the same statuses and commands over the scene's first infeasible samples. (The two paths first
    differ by 3e-16 rad/s at sample 52, an ordinary solved step, before any infeasible one: daqp's C entry and its
    Python call round differently here; the trajectory carries that difference, so commands agree to 1e-6.)"""
    scenario = replace(load_scenario(CASES / "neo_var19_qp_damper.yaml"), duration=1.0)
    from geoavoid.config import build_controllers, load_config

    controller = build_controllers(load_config(CASES / "neo_var19_qp_damper.yaml"))[0]
    reference = simulate(scenario, controller, fast=False)
    run = simulate(scenario, controller, fast=fast)
    assert (reference.status == "least_violation").any()
    np.testing.assert_array_equal(run.status, reference.status)
    np.testing.assert_allclose(run.qdot, reference.qdot, atol=1e-6)
