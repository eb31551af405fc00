"""The broad phase: culling by bounding balls keeps every pair within the margin exact, records a true lower bound
for the others, and changes nothing a step reads (gaps, gradients, rows, trajectories) on random scenes."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import yaml
from conftest import CONFIGS

from geoavoid import simulate
from geoavoid.cli import main
from geoavoid.config import build_controllers, load_config, load_scenario
from geoavoid.exceptions import ConfigError
from geoavoid.model import Robot

MM = 1e-3


def _random_scene(tmp_path, seed, n=40, margin="auto"):
    """all_shapes.yaml (every shape, a moving ball, a self pair) with n more random spheres, boxes, capsules and
    cylinders around the arm, and the broad phase on."""
    rng = np.random.default_rng(seed)
    data = yaml.safe_load((CONFIGS / "all_shapes.yaml").read_text())
    for i in range(n):
        c = [round(float(v), 1) for v in rng.uniform([-900, -900, -400], [900, 900, 900])]
        kind = ["sphere", "box", "capsule", "cylinder"][i % 4]
        if kind == "sphere":
            ob = {"type": "sphere", "center": c, "radius": float(rng.uniform(10, 80))}
        elif kind == "box":
            ob = {"type": "box", "center": c, "half_extents": [float(v) for v in rng.uniform(10, 80, 3)],
                  "rpy": [float(v) for v in rng.uniform(-3, 3, 3)]}  # fmt: skip
        else:
            end = [round(v + float(d), 1) for v, d in zip(c, rng.uniform(-200, 200, 3), strict=True)]
            keys = ("start", "end") if kind == "capsule" else ("base", "top")
            ob = {"type": kind, keys[0]: c, keys[1]: end, "radius": float(rng.uniform(10, 50))}
        if i % 7 == 0:
            ob["motion"] = {"velocity": [float(v) for v in rng.uniform(-300, 300, 3)]}
        data["obstacles"].append({"name": f"r{i}", **ob})
    data["task"]["duration"] = 0.25
    data["broad_phase"] = {"margin": margin}
    path = tmp_path / f"scene_{seed}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _all_of_pairs(pm, P, JP, cutoff, row_cutoff, out, culling):
    """evaluate_pairs and then pair_gradients into ``out`` (gap, centre, grad, centre_grad, witness, ff), as a
    step with distance rows calls them, over the pairs the first computed exactly."""
    from geoavoid.collision.pairs import evaluate_pairs, pair_gradients

    gap, centre, grad, centre_grad, witness, ff = out
    evaluate_pairs(P, pm.table, pm.radius, pm.body_params, pm.shape_data, cutoff, gap, centre, witness, *culling)
    pair_gradients(JP, pm.table, pm.body_velocity, row_cutoff, gap, witness, pm.computed(culling[0] is not None),
                   grad, centre_grad, ff)  # fmt: skip


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pairs_within_the_margin_are_exact_and_the_others_are_true_lower_bounds(tmp_path, seed):
    culled = load_scenario(_random_scene(tmp_path, seed))
    exact = replace(culled, broad_phase_margin=np.inf)
    margin = culled.pairs.margin
    assert margin == pytest.approx(max(culled.potential.threshold, 0.1))  # lambda or the rows' influence distance
    robot: Robot = culled.robot
    rng = np.random.default_rng(seed)
    seen_culled = seen_exact = 0
    for k in range(30):
        q = robot.home + rng.uniform(-1.5, 1.5, robot.nq)
        t = float(rng.uniform(0, 1))
        kin = robot.kinematics(q)
        a, b = exact.pairs.evaluate(kin, t), culled.pairs.evaluate(kin, t)
        inside = b.gap <= margin
        np.testing.assert_array_equal(b.gap[inside], a.gap[inside])
        np.testing.assert_array_equal(b.centre[inside], a.centre[inside])
        np.testing.assert_array_equal(b.gap_gradient[inside], a.gap_gradient[inside])
        np.testing.assert_array_equal(b.feedforward[inside], a.feedforward[inside])
        assert np.all(a.gap[~inside] > margin)  # a culled pair is truly beyond the margin ...
        assert np.all(b.gap[~inside] <= a.gap[~inside] + 1e-12)  # ... and its record is below its gap
        assert np.all(b.centre[~inside] <= a.centre[~inside] + 1e-12)
        assert np.all(a.gap[a.gap <= margin] == b.gap[a.gap <= margin])  # no pair within the margin is culled
        count = int(culled.pairs.exact_count[0])
        assert count >= inside.sum() and count < culled.pairs.n_pairs
        computed = np.zeros(culled.pairs.n_pairs, dtype=bool)
        computed[culled.pairs.exact_index[:count]] = True
        assert np.all(b.gap[~computed] > margin)  # every culled pair's bound is above the margin, as documented
        seen_culled += int((~inside).sum())
        seen_exact += int(inside.sum())
    assert seen_culled > 10 * seen_exact > 0  # most pairs are far: the test exercises both sides


def test_trajectories_and_rows_do_not_change(tmp_path):
    """Every controller of all_shapes.yaml (the QP's damper rows included), fused and plain: culling changes no
    command, no row and no gap a step reads; the plain and fused paths agree as they do without it."""
    path = _random_scene(tmp_path, 3)
    culled = load_scenario(path)
    exact = replace(culled, broad_phase_margin=np.inf)
    for controller in build_controllers(load_config(path)):
        for fast in (True, False):
            a, b = simulate(exact, controller, fast=fast), simulate(culled, controller, fast=fast)
            np.testing.assert_array_equal(a.q, b.q, err_msg=f"{controller.name} fast={fast}")
            np.testing.assert_array_equal(a.active_pairs, b.active_pairs)
            inside = b.gap <= culled.pairs.margin
            np.testing.assert_array_equal(a.gap[inside], b.gap[inside])
            assert np.all(b.gap <= a.gap + 1e-12)
            assert b.exact_pairs.max() < culled.pairs.n_pairs and b.exact_pairs.min() >= 1
            assert set(a.exact_pairs) == {culled.pairs.n_pairs}


def test_the_compiled_context_reads_every_pairs_potential_after_steps_that_summed_other_pairs(tmp_path):
    """potential_sum writes per_pair at the pairs it sums alone (the exact ones): a pair exact at one step and culled
    at the next must read 0 in the compiled context (the Python path's), as the plain path's potential gives it."""
    from geoavoid.controllers.gradient_projection import GradientProjection
    from geoavoid.engine.fused import FusedStep
    from geoavoid.engine.step import evaluate

    culled = load_scenario(_random_scene(tmp_path, 5))
    fused = FusedStep(culled, GradientProjection("gp", 1.0))
    robot = culled.robot
    rng = np.random.default_rng(5)
    left = 0  # pairs summed at the step before and culled at the context
    for _ in range(40):
        t = float(rng.uniform(0, 1))
        fused.step(robot.home + rng.uniform(-1.5, 1.5, robot.nq), t)
        before = fused.scene[6] > 0.0
        q = robot.home + rng.uniform(-1.5, 1.5, robot.nq)
        ctx, _ = fused.context(q, t, 0)
        plain, _ = evaluate(culled, q, t)
        np.testing.assert_array_equal(ctx.potential.per_pair, plain.potential.per_pair)
        np.testing.assert_array_equal(ctx.potential.active, plain.potential.active)
        left += int((before & (plain.potential.per_pair == 0.0)).sum())
    assert left > 0  # the case the clearing is for happened


def test_a_margin_below_what_a_step_reads_is_refused(tmp_path):
    path = _random_scene(tmp_path, 0, n=4, margin=50)  # mm; lambda is 100 mm in all_shapes.yaml
    with pytest.raises(ConfigError) as err:
        load_scenario(path)
    assert "broad_phase.margin: expected at least" in str(err.value) and "potential.threshold" in str(err.value)


@pytest.mark.slow
def test_the_run_records_the_counts_and_verify_agrees(tmp_path, capsys):
    path = _random_scene(tmp_path, 4)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet", "--no-html", "--verify"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    for name, block in summary["controllers"].items():
        bp = block["broad_phase"]
        bounded = [p for p in block["pairs"].values() if p["gap_m"]["min_is_lower_bound"]]
        assert bounded and all(p["gap_m"]["min"] > bp["margin_m"] for p in bounded)
        assert all(p["gap_m"]["min"] <= bp["margin_m"] for p in block["pairs"].values() if p not in bounded)
        assert bp["pairs"] == len(block["pairs"]) and 1 <= bp["exact_pairs_min"] <= bp["exact_pairs_max"] < bp["pairs"]
        header = (out / f"timeseries_{name}.csv").read_text().splitlines()[0].split(",")
        assert "exact_pairs" in header
    verified = json.loads((out / "verify.json").read_text())
    for name, v in verified["controllers"].items():
        assert v["max_disagreement_separated_m"] < 1e-9, name
        assert sum(p.get("lower_bound_samples", 0) for p in v["pairs"].values()) > 0


def test_a_link_is_bounded_by_its_capsule_so_a_sphere_beside_a_long_link_is_culled_at_its_exact_gap(tmp_path):
    """The bound of a link against an obstacle is its capsule against the obstacle's ball: for a sphere (its own
    ball) the recorded bound is the exact gap, and the pairs left exact are those within the margin and no more; a
    bound from the link's ball (around the segment's middle, half its length plus r0) reaches far beside a long link.
    """
    rng = np.random.default_rng(7)
    data = yaml.safe_load((CONFIGS / "paper_simulation.yaml").read_text())
    for i in range(300):
        c = [round(float(v), 1) for v in rng.uniform([-800, -800, -500], [800, 800, 900])]
        data["obstacles"].append({"type": "sphere", "name": f"s{i}", "center": c, "radius": float(rng.uniform(10, 80))})
    data["broad_phase"] = {"margin": "auto"}
    path = tmp_path / "spheres.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    culled = load_scenario(path)
    exact = replace(culled, broad_phase_margin=np.inf)
    margin, robot = culled.pairs.margin, culled.robot
    beside = 0
    for _ in range(20):
        kin = robot.kinematics(robot.home + rng.uniform(-1.0, 1.0, robot.nq))
        a, b = exact.pairs.evaluate(kin), culled.pairs.evaluate(kin)
        np.testing.assert_allclose(b.gap, a.gap, rtol=0, atol=1e-12)  # culled or not, a sphere's gap is exact
        assert int(culled.pairs.exact_count[0]) == int((a.gap <= margin).sum())
        # the link balls' bound: |m_link - c| - (L/2 + r0) - R; beside a long link it is far below the capsule's
        P = kin.points
        for n, link in enumerate(robot.links):
            s, e = P[robot.link_start_index[n]], P[robot.link_end_index[n]]
            ball = np.linalg.norm(culled.pairs.body_bound[:3, :].T - 0.5 * (s + e), axis=1) - \
                (0.5 * np.linalg.norm(e - s) + link.radius) - culled.pairs.body_bound[3]  # fmt: skip
            gaps = a.gap[n * len(culled.obstacles):(n + 1) * len(culled.obstacles)]
            beside += int(((ball <= margin) & (gaps > margin)).sum())
    assert beside > 20  # pairs the balls' bound would have computed exactly, and the capsule bound culls


@pytest.mark.parametrize("seed", [5, 6])
def test_the_near_lists_kept_between_steps_cull_as_a_full_pass_would(tmp_path, seed):
    """The fused steps keep each link's near list between calls (a Verlet list with a skin): along a trajectory
    of small steps, with moving obstacles, the pairs computed exactly and their values are those of a full pass at
    every step (skin 0), every skipped pair's record is below its gap and above the margin, and the full passes
    come back when a link has moved the skin, not at every step.
    """
    culled = load_scenario(_random_scene(tmp_path, seed, n=80))
    exact = replace(culled, broad_phase_margin=np.inf)
    pm, robot, margin = culled.pairs, culled.robot, culled.pairs.margin
    rng = np.random.default_rng(seed)
    start, move = robot.home + rng.uniform(-1.0, 1.0, robot.nq), rng.uniform(-1.2, 1.2, robot.nq)
    kept_out, fresh_out = pm.buffers(robot.nv), pm.buffers(robot.nv)
    kept = pm.culling()  # one state for the walk, with these buffers, as a fused step keeps them
    assert kept[-1][-1] == pm.skin > 0
    passes, steps, skipped = 0, 60, 0
    for k in range(steps):
        q, t = start + move * k / steps, 0.01 * k
        P, JP, _, _, _ = robot.kinematic_arrays(q)
        pm.obstacle_state(t)
        ends_before = kept[-1][0].copy()
        _all_of_pairs(pm, P, JP, np.inf, np.inf, kept_out, kept)
        kept_exact = pm.exact_index[: pm.exact_count[0]].copy()
        passes += int(np.any(kept[-1][0] != ends_before) or k == 0)
        _all_of_pairs(pm, P, JP, np.inf, np.inf, fresh_out, pm.culling(0.0))
        np.testing.assert_array_equal(kept_exact, pm.exact_index[: pm.exact_count[0]])  # the same exact pairs
        truth = exact.pairs.evaluate(robot.kinematics(q), t)
        inside = np.zeros(pm.n_pairs, dtype=bool)
        inside[kept_exact] = True
        for a, b in zip(kept_out, fresh_out, strict=True):  # gaps, centres, gradients, witness, feed-forward
            np.testing.assert_array_equal(a[inside], b[inside])
        np.testing.assert_array_equal(kept_out[0][inside], truth.gap[inside])
        assert np.all(kept_out[0][~inside] > margin)  # a skipped or culled pair's record: above the margin ...
        assert np.all(kept_out[0][~inside] <= truth.gap[~inside] + 1e-12)  # ... and below its gap
        assert np.all(kept_out[1][~inside] <= truth.centre[~inside] + 1e-12)
        assert np.all(truth.gap[~inside] > margin)  # no pair within the margin was skipped
        skipped += int((kept_out[0] < fresh_out[0]).sum())
    assert 1 < passes < steps  # the lists were kept, and renewed when a link had moved
    assert skipped > 0  # some records came from an earlier full pass (bound - skin)


def test_the_printed_table_marks_a_culled_pairs_bounds(tmp_path):
    """The table `geoavoid run` prints marks with ">" each value that is a culled pair's lower bound (its gap above
    the margin at that sample) and says what ">" means; the exact pairs' values are printed as they are."""
    from geoavoid.reports.summary_table import summary_table

    data = yaml.safe_load((CONFIGS / "paper_simulation.yaml").read_text())
    data["obstacles"] += [{"type": "sphere", "name": f"far{i}", "center": c, "radius": 30}
                          for i, c in enumerate([[900, 0, 0], [0, 900, 300], [-800, -600, 200]])]  # fmt: skip
    data["broad_phase"] = {"margin": "auto"}
    data["task"]["duration"] = 0.1
    path = tmp_path / "far.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    scenario = load_scenario(path)
    results = [simulate(scenario, c) for c in build_controllers(load_config(path), path)]
    table = summary_table(results)
    rows = {tuple(line.split()[:2]): line for line in table.splitlines()[2:]
            if line.startswith(("minimum_norm", "gradient"))}  # fmt: skip
    margin = scenario.pairs.margin
    assert len(rows) == sum(len(res.pair_names) for res in results)
    for res in results:
        for j, name in enumerate(res.pair_names):
            line = rows[res.controller, name]
            culled = bool(res.gap[:, j].min() > margin)  # the far spheres: culled at every sample
            assert (">" in line) == culled, line
    assert "(>: a lower bound" in table
    assert any(">" in line for line in rows.values()) and any(">" not in line for line in rows.values())


def test_a_margin_below_what_a_step_reads_is_refused_in_code():
    """The Python API holds a margin to what the config loader holds it to: below lambda the scenario refuses it,
    below a controller's influence distance its step does (culled pairs' bounds would be read as gaps)."""
    from geoavoid import FusedStep, QPController, QPSettings
    from geoavoid.engine.step import Step
    from geoavoid.exceptions import ModelError
    from geoavoid.limits.distance_rows import DistanceRows

    scenario = load_scenario(CONFIGS / "all_shapes.yaml")
    lam = scenario.potential.threshold
    with pytest.raises(ModelError, match="at least the potential's threshold lambda"):
        replace(scenario, broad_phase_margin=0.5 * lam)
    at_lambda = replace(scenario, broad_phase_margin=lam)
    wide = QPController("qp", QPSettings(solver="daqp", k=1.0, rows=DistanceRows("damper", 0.01, 2 * lam, 0.05)))
    for build in (FusedStep, Step):
        with pytest.raises(ModelError, match="below the distance rows' influence distance"):
            build(at_lambda, wide)
    narrow = QPController("qp", QPSettings(solver="daqp", k=1.0, rows=DistanceRows("damper", 0.01, lam, 0.05)))
    assert FusedStep(at_lambda, narrow).scene is not None and Step(at_lambda, narrow).plan.compiled


@pytest.mark.parametrize("seed", [7, 8])
def test_the_cull_computes_a_near_sphere_itself_with_the_bits_of_its_pair_routine(tmp_path, seed):
    """A sphere's ball is the sphere, so its bound is its gap and the cull computes its pair (geometry.sphere's
    segment_to_point and ball_contact, which sphere.pair is made of): gaps, centres and every witness row within
    the cutoff have the bits of the run without the broad phase, and the pair routines run only the other exact
    pairs (the pending list: no sphere there)."""
    from geoavoid.collision.pairs import evaluate_pairs

    culled = load_scenario(_random_scene(tmp_path, seed, n=80))
    exact = replace(culled, broad_phase_margin=np.inf)
    pm, robot, margin = culled.pairs, culled.robot, culled.pairs.margin
    is_sphere = np.array([o >= 0 and culled.obstacles[o].kind == "sphere" for o in pm.obstacle_index])
    rng = np.random.default_rng(seed)
    spheres_seen = others_seen = 0
    for _ in range(20):
        q, t = robot.home + rng.uniform(-1.5, 1.5, robot.nq), float(rng.uniform(0, 1))
        P, _, _, _, _ = robot.kinematic_arrays(q)
        pm.obstacle_state(t)
        out_culled, out_exact = pm.buffers(robot.nv), pm.buffers(robot.nv)
        culling = pm.culling()
        evaluate_pairs(P, pm.table, pm.radius, pm.body_params, pm.shape_data, margin, out_culled[0], out_culled[1],
                       out_culled[4], *culling)  # fmt: skip
        computed = pm.exact_index[: pm.exact_count[0]].copy()
        exact.pairs.obstacle_state(t)
        evaluate_pairs(P, pm.table, pm.radius, pm.body_params, pm.shape_data, margin, out_exact[0], out_exact[1],
                       out_exact[4], *exact.pairs.culling())  # fmt: skip
        for a, b in ((out_culled[0], out_exact[0]), (out_culled[1], out_exact[1]), (out_culled[4], out_exact[4])):
            np.testing.assert_array_equal(a[computed], b[computed])  # gaps, centres, witness rows
        assert np.all(out_exact[0][np.setdiff1d(np.arange(pm.n_pairs), computed)] > margin)
        pending = culling[-1][5][: int((~is_sphere[computed]).sum())]
        np.testing.assert_array_equal(pending, computed[~is_sphere[computed]])  # the pair routines' share
        spheres_seen += int(is_sphere[computed].sum())
        others_seen += len(pending)
    assert spheres_seen > 0 and others_seen > 0  # both ways were taken


def test_a_sphere_centred_on_a_link_is_the_same_pair_with_and_without_the_broad_phase(tmp_path):
    """A sphere whose centre lies on a link's axis (the normal is then any perpendicular of the link) and one
    beside it: the cull's pair and sphere.pair give the same gap (-r - r0 on the axis), normal and witness point."""
    data = yaml.safe_load((CONFIGS / "paper_simulation.yaml").read_text())
    scenario = load_scenario(CONFIGS / "paper_simulation.yaml")
    kin = scenario.robot.kinematics(scenario.q0)
    i, j = scenario.pairs.table[0, 1:3]  # upper_arm's segment (the first pair's link), frame_0 to frame_3
    mid = 0.5 * (kin.points[i] + kin.points[j]) / MM  # [mm]
    data["obstacles"] = [{"type": "sphere", "name": "on_axis", "center": [float(v) for v in mid], "radius": 30},
                         {"type": "sphere", "name": "beside", "center": [float(v) for v in mid + [0, 0, 150]],
                          "radius": 30}]  # fmt: skip
    data["broad_phase"] = {"margin": "auto"}
    path = tmp_path / "on_axis.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    culled = load_scenario(path)
    exact = replace(culled, broad_phase_margin=np.inf)
    a, b = exact.pairs.evaluate(kin), culled.pairs.evaluate(kin)
    np.testing.assert_array_equal(a.gap, b.gap)
    np.testing.assert_array_equal(a.witness.rows, b.witness.rows)
    assert a.gap[0] == pytest.approx(-0.030 - scenario.robot.links[0].radius, abs=1e-12)
    normal = b.witness.rows[0, 5:8]
    assert np.linalg.norm(normal) == pytest.approx(1.0) and abs(normal @ (kin.points[j] - kin.points[i])) < 1e-12
