"""Pairs of any two bodies: two-sided gradients, self pairs, moving obstacles, the cbf row, fast == plain."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from conftest import CONFIGS

from geoavoid import DistanceRows, GradientProjection, QPController, QPSettings, evaluate, simulate
from geoavoid.collision.self_pairs import self_collision_pairs
from geoavoid.config import build_controllers, build_scenario, load_config
from geoavoid.exceptions import ModelError
from geoavoid.geometry import ConstantVelocity, Oscillation, Sphere, Waypoints


@pytest.fixture(scope="module")
def all_shapes():
    """configs/all_shapes.yaml: every kind, a moving ball and the self pair base_post-forearm."""
    path = CONFIGS / "all_shapes.yaml"
    cfg = load_config(path)
    return build_scenario(cfg, path), build_controllers(cfg, path)


def test_all_shapes_scene_has_every_kind_and_a_self_pair(all_shapes):
    scenario, _ = all_shapes
    assert {ob.kind for ob in scenario.obstacles} == {"sphere", "cylinder", "capsule", "box", "plane"}
    assert scenario.self_pairs == (("base_post", "forearm"),)  # auto: the others share a frame
    assert scenario.pairs.names[-1] == "base_post-forearm"
    assert scenario.pairs.n_pairs == 3 * 6 + 1
    # weights: the link's for an environment pair, the product for a self pair (1.0 x 0.8)
    assert scenario.pair_weights[-1] == pytest.approx(0.8)


def test_two_sided_gradients_against_finite_differences(all_shapes):
    """d(gap)/dq and d(centre)/dq of every pair, self pair included, along random joint motions (pin.integrate)."""
    scenario, _ = all_shapes
    robot = scenario.robot
    rng = np.random.default_rng(50)
    h = 1e-6
    checked = 0
    for _ in range(30):
        q = scenario.q0 + rng.uniform(-0.4, 0.4, robot.nq)
        t = rng.uniform(0, 2)
        pairs = scenario.pairs.evaluate(robot.kinematics(q), t)
        dq = rng.normal(size=robot.nv)
        dq /= np.linalg.norm(dq)
        plus = scenario.pairs.evaluate(robot.kinematics(pin.integrate(robot.model, q, h * dq)), t)
        minus = scenario.pairs.evaluate(robot.kinematics(pin.integrate(robot.model, q, -h * dq)), t)
        for field_d, field_g in (("gap", "gap_gradient"), ("centre", "centre_gradient")):
            numeric = (getattr(plus, field_d) - getattr(minus, field_d)) / (2 * h)
            analytic = getattr(pairs, field_g) @ dq
            # pairs at a kink (the nearest feature switches within h) have no derivative: skip those few
            smooth = np.abs(getattr(plus, field_d) + getattr(minus, field_d) - 2 * getattr(pairs, field_d)) < 1e-9
            np.testing.assert_allclose(analytic[smooth], numeric[smooth], atol=1e-6)
            checked += int(smooth.sum())
    assert checked > 0.9 * 30 * 2 * scenario.pairs.n_pairs


def test_evaluate_without_gradients_gives_the_same_gaps_and_witnesses_and_zero_gradients(all_shapes):
    """PairModel.evaluate(gradients=False), for callers that read gaps and witness points alone: the same gaps,
    centre distances, witness rows and proximity as with the gradients, bit for bit; the gradient rows and the
    feed-forward zero (not computed), as its docstring says."""
    scenario, _ = all_shapes
    rng = np.random.default_rng(52)
    for _ in range(10):
        kin = scenario.robot.kinematics(scenario.q0 + rng.uniform(-0.4, 0.4, scenario.robot.nq))
        t = float(rng.uniform(0, 2))
        full, bare = scenario.pairs.evaluate(kin, t), scenario.pairs.evaluate(kin, t, gradients=False)
        for a, b in ((full.gap, bare.gap), (full.centre, bare.centre), (full.witness.rows, bare.witness.rows),
                     (full.gap_proximity.point_link, bare.gap_proximity.point_link),
                     (full.gap_proximity.point_obstacle, bare.gap_proximity.point_obstacle)):  # fmt: skip
            np.testing.assert_array_equal(a, b)
        assert np.abs(full.gap_gradient).max() > 0
        assert not bare.gap_gradient.any() and not bare.centre_gradient.any() and not bare.feedforward.any()


def test_self_pair_gradient_has_both_sides(all_shapes):
    """The self pair's gradient is n^T (J_B - J_A): dropping J_B (as for an obstacle) gives a different, wrong one."""
    scenario, _ = all_shapes
    robot = scenario.robot
    q = scenario.q0
    kin = robot.kinematics(q)
    pairs = scenario.pairs.evaluate(kin)
    p = scenario.pairs.names.index("base_post-forearm")
    prox = pairs.gap_proximity
    link_b = scenario.pairs.other_link[p]
    i, j = robot.link_point_index[link_b]
    J_B = (1 - prox.u[p]) * kin.J_points[i] + prox.u[p] * kin.J_points[j]
    assert np.linalg.norm(prox.normal[p] @ J_B) > 1e-3  # the other link moves too
    i, j = robot.link_point_index[scenario.pairs.link_index[p]]
    J_A = (1 - prox.t[p]) * kin.J_points[i] + prox.t[p] * kin.J_points[j]
    np.testing.assert_allclose(pairs.gap_gradient[p], prox.normal[p] @ (J_B - J_A), atol=1e-14)


@pytest.mark.parametrize(
    "motion",
    [ConstantVelocity([0.1, -0.2, 0.05]), Waypoints([0.0, 0.5, 1.5], [[0, 0, 0], [0.1, 0, 0], [0.1, 0.2, -0.1]]),
     Oscillation([0.05, 0.0, 0.1], 0.7)],
    ids=["velocity", "waypoints", "oscillation"],
)
def test_motion_velocity_is_the_derivative_of_the_offset(motion):
    h = 1e-6
    for t in (0.1, 0.3, 0.77, 1.2, 2.0):
        numeric = (motion.offset(t + h) - motion.offset(t - h)) / (2 * h)
        np.testing.assert_allclose(motion.velocity(t), numeric, atol=1e-6)


def test_feedforward_is_the_rate_of_the_gap_from_the_obstacle_motion(paper_scenario):
    """N . v_B = d(gap)/dt at fixed q, for a moving obstacle of each kind with points (sphere, box, plane)."""
    from geoavoid.geometry import Box, Plane

    v = ConstantVelocity([0.05, -0.1, 0.2])
    obstacles = (Sphere("s", [-0.2, 0.15, -0.1], 0.1, v),
                 Box("b", [-0.3, 0.5, -0.15], np.eye(3), [0.1, 0.1, 0.05], v), Plane("p", [0, 0.7, 0], [0, -1, 0], v))
    scenario = replace(paper_scenario, obstacles=obstacles,
                       potential=replace(paper_scenario.potential, weights=np.ones(6)))
    kin = scenario.robot.kinematics(scenario.q0)
    h = 1e-6
    kinds_checked = set()
    for t in (0.0, 0.2, 0.4):
        pairs = scenario.pairs.evaluate(kin, t)
        ff, separated = pairs.feedforward.copy(), pairs.gap > 0  # the depth inside a box is not smooth
        kinds_checked |= {obstacles[o].kind for o in scenario.pairs.obstacle_index[separated]}
        rate = (scenario.pairs.evaluate(kin, t + h).gap - scenario.pairs.evaluate(kin, t - h).gap) / (2 * h)
        np.testing.assert_allclose(ff[separated], rate[separated], atol=1e-7)
        assert np.abs(ff).min() > 1e-3
    assert kinds_checked == {"sphere", "box", "plane"}


def test_self_collision_pairs_auto_and_explicit(all_shapes):
    robot = all_shapes[0].robot
    assert self_collision_pairs(robot, "auto", exclude_adjacent=False) == (
        ("base_post", "upper_arm"), ("base_post", "forearm"), ("upper_arm", "forearm"))
    assert self_collision_pairs(robot, "auto", exclude=[["forearm", "base_post"]]) == ()
    assert self_collision_pairs(robot, [["upper_arm", "forearm"]]) == (("upper_arm", "forearm"),)
    with pytest.raises(ModelError, match="names link 'forearm' twice"):
        self_collision_pairs(robot, [["forearm", "forearm"]])
    with pytest.raises(ModelError, match="unknown link 'hand'"):
        self_collision_pairs(robot, [["forearm", "hand"]])
    with pytest.raises(ModelError, match="repeated pairs"):
        self_collision_pairs(robot, [["forearm", "upper_arm"], ["upper_arm", "forearm"]])


def _hand_backs(monkeypatch):
    from geoavoid.engine import fused

    count = {"n": 0}
    original = fused.FusedStep.step

    def counting(self, *args, **kwargs):
        out = original(self, *args, **kwargs)
        count["n"] += out is None
        return out

    monkeypatch.setattr(fused.FusedStep, "step", counting)
    return count


def test_fast_equals_plain_on_every_kind_at_once(all_shapes, monkeypatch):
    """Every shape, a moving ball and a self pair: the fused step against the plain path (SVD, qpsolvers), 1e-10."""
    scenario, controllers = all_shapes
    count = _hand_backs(monkeypatch)
    rows = DistanceRows("damper", 0.01, 0.06, 0.1)
    cases = [
        (GradientProjection("gp", 1.0), GradientProjection("gp", 1.0, fast=False)),
        (QPController("qp", QPSettings(solver="daqp", k=0.01, rows=rows)),
         QPController("qp", QPSettings(solver="daqp", k=0.01, rows=rows, fast=False))),
    ]
    for fast, plain in cases:
        a = simulate(scenario, fast, fast=True)
        b = simulate(scenario, plain, fast=False)
        assert np.abs(a.q - b.q).max() < 1e-10, fast.name
        np.testing.assert_allclose(a.gap, b.gap, atol=1e-10)
    assert count["n"] == 0  # no step was handed back to the plain path
    qp = simulate(scenario, cases[1][0])
    assert qp.active_rows.max() >= 1  # the rows were exercised


def test_cbf_row_is_the_damper_with_gamma_xi_over_span(all_shapes):
    scenario, _ = all_shapes
    damper = DistanceRows("damper", 0.01, 0.06, 0.1)
    cbf = DistanceRows("cbf", 0.01, 0.06, gamma=0.1 / (0.06 - 0.01))
    a = simulate(scenario, QPController("qp", QPSettings(solver="daqp", k=0.01, rows=damper)))
    b = simulate(scenario, QPController("qp", QPSettings(solver="daqp", k=0.01, rows=cbf)))
    assert a.active_rows.max() >= 1
    assert np.abs(a.q - b.q).max() < 1e-9
    c = simulate(scenario, QPController("qp", QPSettings(solver="daqp", k=0.01, rows=replace(cbf, gamma=20.0))))
    assert np.abs(a.q - c.q).max() > 1e-6  # another gamma: other rows


def test_moving_sphere_config_min_norm_collides_qp_keeps_the_safe_distance(tmp_path):
    """configs/moving_sphere.yaml: the hand holds still, a ball falls through the upper arm."""
    path = CONFIGS / "moving_sphere.yaml"
    cfg = load_config(path)
    scenario = build_scenario(cfg, path)
    results = {c.name: simulate(scenario, c) for c in build_controllers(cfg, path)}
    j = scenario.pairs.names.index("upper_arm-ball")
    assert results["minimum_norm"].gap[:, j].min() < -0.05  # the ball goes through the link
    qp = results["qp_damper"]
    assert qp.gap.min() >= 0.01 - 1e-4  # d_safe = 10 mm, first-order rows at dt = 5 ms
    assert set(qp.status) == {"ok"}
    assert qp.ee_position_error.max() < 1e-3  # the hand holds (feedback 5 /s)
    # the obstacle moved: its centre distance to the resting min-norm arm falls then rises
    centre = results["minimum_norm"].centre[:, j]
    assert centre.argmin() not in (0, len(centre) - 1)


def test_invalid_rows_damping_and_potential_built_in_code():
    from geoavoid import Damping, QuadraticPotential

    with pytest.raises(ModelError, match="influence_distance > safe_distance"):
        DistanceRows("damper", 0.1, 0.05)
    with pytest.raises(ModelError, match=r"unknown row form 'barrier'; expected one of \['none', 'linearized', "):
        DistanceRows("barrier")
    with pytest.raises(ModelError, match="gamma must be a finite number > 0"):
        DistanceRows("cbf", 0.0, 0.1, gamma=-1.0)
    with pytest.raises(ModelError, match="'adaptive' needs mu > 0 and epsilon > 0"):
        Damping("adaptive", 0.1)
    with pytest.raises(ModelError, match="kp must be a finite number > 0"):
        QuadraticPotential(0.0, 0.1, "gap", np.ones(2))
    with pytest.raises(ModelError, match="QP gain k must be > 0"):
        QPController("qp", QPSettings(k=0.0))


def test_link_weights_spread_over_any_pairs_and_a_wrong_vector_never_reaches_a_kernel(paper_scenario):
    """The config's weights are per link (upper arm 1.0, forearm 0.8): another obstacle gets its pairs' weights
    without a word; a per-pair vector of the wrong length is refused."""
    more = replace(paper_scenario, obstacles=(*paper_scenario.obstacles, Sphere("s2", [0, 0, 1], 0.1)))
    assert more.pairs.names == ("upper_arm-sphere", "upper_arm-s2", "forearm-sphere", "forearm-s2")
    np.testing.assert_array_equal(more.pair_weights, [1.0, 1.0, 0.8, 0.8])
    with pytest.raises(ModelError, match="2 weights for 4 pairs"):
        replace(more, potential=replace(more.potential, weights=np.ones(2)))
    with pytest.raises(ModelError, match=r"link_weights: \['elbow'\] are not links of the robot"):
        replace(more, potential=replace(more.potential, link_weights={"elbow": 2.0}))
    ctx, _ = evaluate(paper_scenario, paper_scenario.q0)
    bad = replace(paper_scenario.potential, weights=np.ones(3))
    with pytest.raises(ModelError, match="3 weights for 2 pairs"):
        bad.evaluate(ctx.pairs)


def test_the_gradient_cutoffs_never_drop_a_pair_inside_them(paper_scenario):
    """evaluate_pairs and pair_gradients with cutoffs (the fused step's) against none, on 300 spheres and boxes.

    Every distance is the same; every pair with gap <= cutoff has the same witness row, every pair with
    gap <= row_cutoff the same gradients and feed-forward, and the rows beyond the cutoffs are left as they were.
    """
    from geoavoid.collision.pairs import evaluate_pairs, pair_gradients
    from geoavoid.geometry import Box

    rng = np.random.default_rng(51)
    obstacles = []
    for k in range(300):
        c = rng.uniform(-0.8, 0.8, 3)
        motion = ConstantVelocity(rng.normal(size=3) * 0.1)
        if k % 2:
            obstacles.append(Sphere(f"s{k}", c, rng.uniform(0.02, 0.1), motion))
        else:
            R = pin.rpy.rpyToMatrix(*rng.uniform(-3, 3, 3))
            obstacles.append(Box(f"b{k}", c, R, rng.uniform(0.02, 0.1, 3), motion))
    scenario = replace(paper_scenario, obstacles=tuple(obstacles),
                       potential=replace(paper_scenario.potential, weights=np.ones(600)))
    pm = scenario.pairs
    for trial in range(20):
        q = scenario.q0 + rng.uniform(-0.5, 0.5, scenario.robot.nq)
        P, JP, _, _, _ = scenario.robot.kinematic_arrays(q)
        pm.obstacle_state(0.1 * trial)
        cutoff, row_cutoff = 0.1, 0.05
        full, cut = pm.buffers(scenario.robot.nv), pm.buffers(scenario.robot.nv)
        for out, c, r in ((full, np.inf, np.inf), (cut, cutoff, row_cutoff)):
            gap, centre, grad, centre_grad, witness, ff = out
            culling = pm.culling()
            evaluate_pairs(P, pm.table, pm.radius, pm.body_params, pm.shape_data, c, gap, centre, witness, *culling)
            pair_gradients(JP, pm.table, pm.body_velocity, r, gap, witness, pm.computed(culling[0] is not None),
                           grad, centre_grad, ff)  # fmt: skip
        np.testing.assert_array_equal(cut[0], full[0])  # gaps
        np.testing.assert_array_equal(cut[1], full[1])  # centre distances
        near, rows = full[0] <= cutoff, full[0] <= row_cutoff
        assert 0 < rows.sum() < near.sum() < len(near)
        np.testing.assert_array_equal(cut[4][near], full[4][near])  # witness rows
        assert not np.any(cut[4][~near])
        for a, b in zip((cut[2], cut[3], cut[5]), (full[2], full[3], full[5]), strict=True):  # gradients, rates
            np.testing.assert_array_equal(a[rows], b[rows])
            assert not np.any(a[~rows])


@pytest.mark.slow
@pytest.mark.parametrize("config", ["moving_sphere", "all_shapes"])
def test_new_configs_run_through_the_cli_with_the_obstacle_motion_in_the_time_series(config, tmp_path, capsys):
    import csv

    from geoavoid.cli import main

    out = tmp_path / config
    assert main(["run", str(CONFIGS / f"{config}.yaml"), "--out", str(out)]) == 0
    assert {"summary.json", "distances.png", "scene.png"} <= {p.name for p in out.iterdir()}
    path = CONFIGS / f"{config}.yaml"
    scenario = build_scenario(load_config(path), path)
    controller = build_controllers(load_config(path), path)[0].name
    with open(out / f"timeseries_{controller}.csv") as f:
        rows = list(csv.DictReader(f))
    assert all(f"gap_{name}" in rows[0] for name in scenario.pairs.names)
    ball = next(ob for ob in scenario.obstacles if ob.name == "ball")
    for row in (rows[0], rows[len(rows) // 2], rows[-1]):
        t = float(row["t"])
        expected = scenario.pairs.params_at(t)[0][scenario.obstacles.index(ball), :3]
        got = [float(row[f"ball_{axis}"]) for axis in "xyz"]
        np.testing.assert_allclose(got, expected, atol=1e-12)
    assert float(rows[0]["ball_z"]) != float(rows[-1]["ball_z"])  # it moved
