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


def test_potential_matches_eq16_by_hand():
    from geoavoid.collision.pairs import PairDistances

    d = np.array([0.1, 0.3, 0.25])
    grad = np.eye(3)
    pairs = PairDistances(d, grad, d, grad, None, np.zeros(3))  # type: ignore[arg-type]
    value = QuadraticPotential(2.0, 0.25, "gap", np.array([1.0, 0.8, 0.5])).evaluate(pairs)
    assert value.H == pytest.approx(2.0 * (0.1 - 0.25) ** 2)
    np.testing.assert_allclose(value.gradient, [2 * 2.0 * (0.1 - 0.25), 0.0, 0.0])
    np.testing.assert_array_equal(value.active, [True, False, True])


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
    """potential_sum_of (the broad phase's pairs left exact) against potential_sum over every pair: the pairs it
    skips are beyond lambda, so H, its gradient and the per-pair terms are the same to the last bit."""
    from geoavoid.collision.potential import potential_sum, potential_sum_of

    rng = np.random.default_rng(3)
    lam, n, nv = 0.25, 5000, 7
    d = rng.uniform(-0.05, 1.5, n)
    grad = rng.normal(size=(n, nv))
    wk = rng.uniform(10.0, 100.0, n)
    exact = np.flatnonzero((d <= lam) | (rng.uniform(size=n) < 0.1))  # every pair within lambda, and a few beyond
    full, part = np.empty(n), np.full(n, np.nan)
    H, g = potential_sum(d, grad, wk, lam, full)
    H_of, g_of = potential_sum_of(d, grad, wk, lam, part, exact)
    assert (d <= lam).sum() > 500 and H > 0
    assert H_of == H and g_of.tobytes() == g.tobytes() and part.tobytes() == full.tobytes()
