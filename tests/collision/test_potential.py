"""Gradients of the distances and of H against central finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from geoavoid.collision.pairs import PairModel
from geoavoid.collision.potential import QuadraticPotential
from geoavoid.controllers.linalg import Damping, damped_pseudoinverse
from geoavoid.geometry import Cylinder, Sphere


def _scene(robot):
    obstacles = (
        Sphere("ball", [-0.23, 0.17, -0.1], 0.1),
        Cylinder("post", [-0.3, 0.3, -0.4], [-0.3, 0.3, 0.2], 0.05),
        Cylinder("bar", [0.1, -0.2, 0.1], [-0.4, 0.4, 0.3], 0.04),
    )
    return PairModel(robot, obstacles)


def _central_difference(f, robot, q, eps=1e-6):
    out = []
    for i in range(robot.nv):
        dq = np.zeros(robot.nv)
        dq[i] = eps
        out.append((f(pin.integrate(robot.model, q, dq)) - f(pin.integrate(robot.model, q, -dq))) / (2 * eps))
    return np.array(out).T


@pytest.mark.parametrize("which", ["gap", "centre"])
def test_distance_gradients_match_finite_differences(paper_robot, which):
    rng = np.random.default_rng(30)
    pairs = _scene(paper_robot)
    checked = 0
    for _ in range(40):
        q = rng.uniform(-np.pi, np.pi, paper_robot.nq)
        res = pairs.evaluate(paper_robot.kinematics(q))
        value = getattr(res, which)
        grad = getattr(res, f"{which}_gradient")

        def f(x):
            return getattr(pairs.evaluate(paper_robot.kinematics(x)), which)

        numeric = _central_difference(f, paper_robot, q)
        # Where separated the distances are differentiable; check those pairs.
        ok = (res.gap > 1e-3) & (value > 1e-3)
        scale = np.maximum(np.linalg.norm(numeric, axis=1), 1e-3)
        err = np.linalg.norm(grad - numeric, axis=1) / scale
        assert np.all(err[ok] < 1e-6), err[ok].max()
        checked += ok.sum()
    assert checked > 100


@pytest.mark.parametrize("threshold_on", ["gap", "centre"])
def test_potential_gradient_matches_finite_differences(paper_robot, threshold_on):
    rng = np.random.default_rng(31)
    pairs = _scene(paper_robot)
    weights = np.repeat([1.0, 0.8], 3)
    potential = QuadraticPotential(kp=100.0, threshold=0.25 if threshold_on == "gap" else 0.4, threshold_on=threshold_on, weights=weights)
    checked = 0
    for _ in range(60):
        q = rng.uniform(-np.pi, np.pi, paper_robot.nq)
        res = pairs.evaluate(paper_robot.kinematics(q))
        if np.any(res.gap < 1e-3):
            continue
        value = potential.evaluate(res)
        if value.H == 0.0:
            continue

        def H(x):
            return potential.evaluate(pairs.evaluate(paper_robot.kinematics(x))).H

        numeric = _central_difference(H, paper_robot, q)
        if np.linalg.norm(numeric) < 1e-9:  # nearest points fixed to the base: H constant
            assert np.linalg.norm(value.gradient) < 1e-9
            continue
        rel = np.linalg.norm(value.gradient - numeric) / np.linalg.norm(numeric)
        assert rel < 1e-6
        checked += 1
    assert checked > 20


def _by_hand(d, n, t):
    """Pairs of one link (points 0 and 1) with a point Jacobian J_0 = -I, J_1 = 0: pair p's gap row is (1 - t) n."""
    from geoavoid.collision.pairs import PairDistances, PairWitness

    P = len(d)
    witness = np.zeros((P, 12))
    witness[:, 0], witness[:, 5:8], witness[:, 8], witness[:, 9:12] = t, n, t, n
    table = np.array([[0, 0, 1, -1, -1, p] for p in range(P)])
    JP = np.zeros((2, 3, 3))
    JP[0] = -np.eye(3)
    rows = (1.0 - t)[:, None] * n
    return PairDistances(d, rows, d, rows, None, np.zeros(P), PairWitness(witness, table, JP))  # type: ignore[arg-type]


def test_potential_matches_eq16_by_hand():
    d = np.array([0.1, 0.3, 0.25])
    pairs = _by_hand(d, np.eye(3), np.zeros(3))
    value = QuadraticPotential(2.0, 0.25, "gap", np.array([1.0, 0.8, 0.5])).evaluate(pairs)
    assert value.H == pytest.approx(2.0 * (0.1 - 0.25) ** 2)
    np.testing.assert_allclose(value.gradient, [2 * 2.0 * (0.1 - 0.25), 0.0, 0.0])
    np.testing.assert_array_equal(value.active, [True, False, True])


@pytest.mark.parametrize("threshold_on", ["gap", "centre"])
def test_the_gradient_accumulated_per_link_point_is_the_sum_of_the_pairs_gradient_rows(threshold_on):
    """Eq. 16's gradient, summed per link point, against sum_i 2 w_i kp (d_i - lambda) grad d_i over the pairs' own
    gradient rows (held to finite differences above), on every shape with self pairs and moving obstacles."""
    from pathlib import Path

    from geoavoid import load_scenario
    from geoavoid.engine.step import evaluate

    scenario = load_scenario(Path(__file__).parents[2] / "configs" / "all_shapes.yaml")
    assert scenario.pairs.self_pairs and len({ob.kind for ob in scenario.obstacles}) >= 5
    lam = 0.3 if threshold_on == "gap" else 0.45
    potential = QuadraticPotential(50.0, lam, threshold_on, link_weights={scenario.robot.link_names[0]: 0.7})
    weights = potential.pair_weights(scenario.robot.link_names, len(scenario.obstacles), scenario.pairs.self_pairs)
    rng = np.random.default_rng(12)
    active_self = checked = 0
    for trial in range(30):
        q = scenario.q0 + rng.uniform(-0.6, 0.6, scenario.robot.nq)
        ctx, _ = evaluate(scenario, q, 0.05 * trial)
        value = potential.evaluate(ctx.pairs, weights)
        d, rows = potential.distances(ctx.pairs)
        inside = d <= lam
        reference = ((2.0 * weights * potential.kp * (d - lam))[inside]) @ rows[inside]
        np.testing.assert_allclose(value.gradient, reference, rtol=1e-12, atol=1e-12 * np.abs(reference).max())
        active_self += int(np.any(inside[-len(scenario.pairs.self_pairs):]))
        checked += int(np.any(inside))
    assert checked > 20 and active_self > 3


def test_null_space_projection_does_not_move_the_end_effector(paper_robot):
    rng = np.random.default_rng(32)
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, paper_robot.nq)
        J = paper_robot.kinematics(q).J
        g = rng.normal(size=paper_robot.nv)
        J_pinv = damped_pseudoinverse(J, Damping()).J_pinv
        assert np.linalg.norm(J @ (g - J_pinv @ (J @ g))) < 1e-9
        np.testing.assert_allclose(J_pinv, np.linalg.pinv(J), atol=1e-10)


def test_damped_pseudoinverse():
    rng = np.random.default_rng(33)
    J = rng.normal(size=(6, 7))
    mu = 0.1
    expected = J.T @ np.linalg.inv(J @ J.T + mu**2 * np.eye(6))
    np.testing.assert_allclose(damped_pseudoinverse(J, Damping("constant", mu)).J_pinv, expected, atol=1e-12)
    # adaptive: no damping above epsilon, full damping at a singularity
    sigma_min = np.linalg.svd(J, compute_uv=False)[-1]
    assert damped_pseudoinverse(J, Damping("adaptive", 0.1, sigma_min / 2)).mu == 0.0
    J[:, :] = np.outer(J[:, 0], np.ones(7))  # rank one
    result = damped_pseudoinverse(J, Damping("adaptive", 0.1, 0.05))
    assert result.mu == pytest.approx(0.1) and np.all(np.isfinite(result.J_pinv))


def test_the_sum_over_the_exact_pairs_is_the_full_sum_bit_for_bit():
    """potential_sum over the broad phase's exact pairs against the sum over every pair: the pairs it skips are
    beyond lambda, so H, its gradient and the per-pair terms are the same to the last bit. per_pair is written at
    the pairs summed alone (the others left as they were: the caller clears it when it reads it)."""
    from geoavoid.collision.potential import potential_sum

    rng = np.random.default_rng(3)
    lam, n, nv, K = 0.25, 5000, 7, 8
    d = rng.uniform(-0.05, 1.5, n)
    witness = rng.uniform(-1.0, 1.0, (n, 12))
    table = np.zeros((n, 6), dtype=np.int64)
    table[:, 1:3] = rng.integers(0, K, (n, 2))
    table[:, 3:5] = np.where(rng.uniform(size=(n, 1)) < 0.2, rng.integers(0, K, (n, 2)), -1)  # some self pairs
    JP = rng.normal(size=(K, 3, nv))
    wk = rng.uniform(10.0, 100.0, n)
    exact = np.flatnonzero((d <= lam) | (rng.uniform(size=n) < 0.1))  # every pair within lambda, and a few beyond
    for use_centre in (False, True):
        full, part = np.empty(n), np.full(n, np.nan)
        H, g = potential_sum(d, witness, table, JP, wk, lam, use_centre, full, np.arange(n))
        H_of, g_of = potential_sum(d, witness, table, JP, wk, lam, use_centre, part, exact)
        assert (d <= lam).sum() > 500 and H > 0
        assert H_of == H and g_of.tobytes() == g.tobytes() and part[exact].tobytes() == full[exact].tobytes()
        others = np.ones(n, dtype=bool)
        others[exact] = False
        assert np.isnan(part[others]).all() and (full[others] == 0.0).all()  # untouched; zero in the full sum
