"""Priorities: the recursive null-space scheme and the QP cascade against independent solutions."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from geoavoid.controllers.cascade import null_space_basis, solve_cascade
from geoavoid.controllers.linalg import Damping
from geoavoid.controllers.null_space import recursive_null_space
from geoavoid.solvers import solve
from geoavoid.tasks import Level


def _level(priority, J, x, hard=False):
    return Level(priority, (priority - 1,), np.asarray(J, float), np.asarray(x, float), np.full(len(x), hard))


def test_one_level_is_eq17():
    rng = np.random.default_rng(0)
    for _ in range(20):
        J, x, g = rng.normal(size=(3, 7)), rng.normal(size=3), rng.normal(size=7)
        k = 0.7
        Jp = np.linalg.pinv(J)
        expected = Jp @ x - k * (np.eye(7) - Jp @ J) @ g
        assert np.abs(recursive_null_space([_level(1, J, x)], g, k, Damping()).qdot - expected).max() < 1e-12


@pytest.mark.parametrize("method,mu,epsilon", [(0, 0.0, 0.0), (1, 0.05, 0.0), (2, 0.3, 0.8)])
def test_one_level_solve_is_the_scheme_with_one_level(method, mu, epsilon):
    """one_level_solve (eq. 17 on the weighted rows, task:'s routine) against stacked_null_space with one level.

    Random weighted levels, wide and tall, min-norm (k = 0) and gradient projection; and an undamped
    rank-deficient level is refused (ok False), where recursive_null_space takes the scheme, numpy's pinv.
    """
    from geoavoid.controllers.null_space import one_level_solve, stacked_null_space

    rng = np.random.default_rng(23)
    for trial in range(200):
        nv = int(rng.integers(5, 10))
        m = int(rng.integers(1, nv + 1)) if method == 0 else int(rng.integers(1, nv + 3))
        J, x, g = rng.normal(size=(m, nv)), rng.normal(size=m), rng.normal(size=nv)
        w = np.sqrt(rng.uniform(0.1, 3.0, m))
        k = 0.0 if trial % 4 == 0 else float(rng.uniform(0.1, 2.0))
        qdot, sigma, _, ok = one_level_solve(J, x, w, g, k, method, mu, epsilon)
        assert ok, trial
        ref, sigma_ref = stacked_null_space(J, x, np.array([0, m]), w, g, k, method, mu, epsilon)
        assert np.abs(qdot - ref).max() <= 1e-10 * max(1.0, np.abs(ref).max()), trial
        assert abs(sigma - sigma_ref) <= 1e-12 * max(1.0, sigma_ref), trial
    J = rng.normal(size=(2, 7))
    J = np.ascontiguousarray(np.vstack([J, J[0] + J[1]]))  # rank 2 of 3 rows
    x, g = J @ rng.normal(size=7), rng.normal(size=7)
    assert not one_level_solve(J, x, np.ones(3), g, 0.5, 0, 0.0, 0.0)[3]
    Jp = np.linalg.pinv(J)
    expected = Jp @ x - 0.5 * (np.eye(7) - Jp @ J) @ g
    assert np.abs(recursive_null_space([_level(1, J, x)], g, 0.5, Damping()).qdot - expected).max() < 1e-10


def test_recursive_null_space_keeps_the_higher_level():
    """Conflicting levels: level 1 is met exactly, level 2 in the least-squares sense within N_1."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        J1, x1 = rng.normal(size=(3, 6)), rng.normal(size=3)
        J2, x2 = rng.normal(size=(5, 6)), rng.normal(size=5)  # 3 + 5 > 6: level 2 cannot be met
        qdot = recursive_null_space([_level(1, J1, x1), _level(2, J2, x2)], np.zeros(6), 0.0, Damping()).qdot
        assert np.abs(J1 @ qdot - x1).max() < 1e-10
        # Level 2 optimal in the null space of level 1: the residual is orthogonal to J2 N1.
        N1 = null_space_basis(J1)
        assert np.abs((J2 @ N1).T @ (J2 @ qdot - x2)).max() < 1e-9
        assert np.linalg.norm(J2 @ qdot - x2) > 1e-3


def _lexicographic_on_face(levels, W, c, A_face, b_face):
    """Lexicographic optimum restricted to {A_face x = b_face}: null-space method, exact pseudo-inverses."""
    n = W.shape[0]
    if len(b_face):
        x = np.linalg.lstsq(A_face, b_face, rcond=None)[0]
        if np.abs(A_face @ x - b_face).max() > 1e-9:
            return None, None
        N = null_space_basis(A_face)
    else:
        x, N = np.zeros(n), np.eye(n)
    costs = []
    for level in levels:
        A, b = level.J, level.xdot
        AN = A @ N
        if AN.shape[1]:
            x = x + N @ (np.linalg.pinv(AN) @ (b - A @ x))
            N = N @ null_space_basis(AN)
        costs.append(float(np.sum((A @ x - b) ** 2)))
    if N.shape[1]:
        x = x - N @ np.linalg.solve(N.T @ W @ N, N.T @ (W @ x + c))
    costs.append(float(0.5 * x @ W @ x + c @ x))
    return x, costs


def _brute_force(levels, W, c, lb, ub):
    """Every face of the box (each bound free, at its lower or at its upper value): the lexicographic best."""
    n = W.shape[0]
    best_x, best = None, None
    for choice in itertools.product((0, 1, 2), repeat=n):
        rows = [i for i in range(n) if choice[i]]
        A_face = np.eye(n)[rows]
        b_face = np.array([lb[i] if choice[i] == 1 else ub[i] for i in rows])
        x, costs = _lexicographic_on_face(levels, W, c, A_face, b_face)
        if x is None or np.any(x < lb - 1e-9) or np.any(x > ub + 1e-9):
            continue
        if best is None or _lex_less(costs, best):
            best_x, best = x, costs
    return best_x, best


def _lex_less(a, b, tol=1e-9):
    for u, v in zip(a, b, strict=True):
        if u < v - tol * max(1.0, abs(v)):
            return True
        if u > v + tol * max(1.0, abs(v)):
            return False
    return False


@pytest.mark.parametrize("solver", ["daqp", "quadprog"])
def test_cascade_matches_brute_force_lexicographic_solution(solver):
    """Random small problems, three soft levels and a box that binds: same optimum, level by level."""
    rng = np.random.default_rng(2)
    checked = 0
    for trial in range(40):
        n = 4
        levels = [_level(1, rng.normal(size=(1, n)), rng.normal(size=1) * 2),
                  _level(2, rng.normal(size=(2, n)), rng.normal(size=2) * 2),
                  _level(3, rng.normal(size=(2, n)), rng.normal(size=2))]  # fmt: skip
        W, c = np.diag(rng.uniform(0.5, 2.0, n)), rng.normal(size=n) * 0.3
        lb, ub = -rng.uniform(0.2, 1.0, n), rng.uniform(0.2, 1.0, n)
        expected, costs = _brute_force(levels, W, c, lb, ub)
        result = solve_cascade(levels, W, c, np.zeros((0, n)), np.zeros(0), lb, ub,
                               lambda p, level: solve(p, solver, {"eps_prox": 1e-8} if level and solver == "daqp" else {}))  # fmt: skip
        assert result.qdot is not None, result.message
        x = result.qdot
        got = [float(np.sum((lv.J @ x - lv.xdot) ** 2)) for lv in levels] + [float(0.5 * x @ W @ x + c @ x)]
        np.testing.assert_allclose(got, costs, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(x, expected, atol=1e-5)
        checked += int(np.any(np.isclose(x, lb, atol=1e-7) | np.isclose(x, ub, atol=1e-7)))
    assert checked > 10  # the box binds in many of them


def test_cascade_hard_level_is_an_equality_and_rows_hold():
    """A hard level is met exactly; the distance rows and the box hold in every level."""
    rng = np.random.default_rng(3)
    n = 7
    J1, x1 = rng.normal(size=(3, n)), rng.normal(size=3)
    J2, x2 = rng.normal(size=(6, n)), rng.normal(size=6) * 5
    G, h = rng.normal(size=(2, n)), np.array([0.1, 0.2])
    lb, ub = -np.ones(n), np.ones(n)
    levels = [_level(1, J1, x1, hard=True), _level(2, J2, x2)]
    result = solve_cascade(levels, np.eye(n), np.zeros(n), G, h, lb, ub, lambda p, level: solve(p, "daqp"))
    x = result.qdot
    assert x is not None and np.abs(J1 @ x - x1).max() < 1e-9
    assert np.all(G @ x <= h + 1e-9) and np.all(x >= lb - 1e-9) and np.all(x <= ub + 1e-9)
    assert np.linalg.norm(J2 @ x - x2) > 0.1  # sacrificed


def test_one_hard_level_without_rows_is_gradient_projection():
    rng = np.random.default_rng(4)
    for _ in range(10):
        J, x, g = rng.normal(size=(6, 7)), rng.normal(size=6), rng.normal(size=7)
        k = 0.3
        result = solve_cascade([_level(1, J, x, hard=True)], np.eye(7), k * g, np.zeros((0, 7)), np.zeros(0),
                               None, None, lambda p, level: solve(p, "daqp"))  # fmt: skip
        Jp = np.linalg.pinv(J)
        assert len(result.level_solve_times) == 1  # one QP, as the single-task QP
        assert np.abs(result.qdot - (Jp @ x - k * (np.eye(7) - Jp @ J) @ g)).max() < 1e-8


def test_null_space_basis_against_the_svd():
    """The pivoted-QR basis spans the SVD's null space, orthonormal, rank decided as the SVD decides it."""
    rng = np.random.default_rng(5)
    for m, n, rank in [(3, 7, 3), (12, 18, 12), (12, 18, 9), (5, 5, 5), (6, 4, 4), (4, 9, 1), (0, 5, 0)]:
        M = rng.normal(size=(m, rank)) @ rng.normal(size=(rank, n)) if m else np.zeros((0, n))
        N = null_space_basis(M)
        s = np.linalg.svd(M, compute_uv=False) if m else np.zeros(0)
        expected = n - int(np.sum(s > 1e-9 * max(1.0, s[0] if len(s) else 1.0)))
        assert N.shape == (n, expected), (m, n, rank)
        assert expected == 0 or np.abs(N.T @ N - np.eye(expected)).max() < 1e-12
        if m and expected:
            assert np.abs(M @ N).max() < 1e-10 * max(1.0, s[0])


def _random_stack(rng, nv):
    """Stack buffers of 1 to 3 levels, each of soft and hard rows (some hard only, some soft only), weighted."""
    n_levels = int(rng.integers(1, 4))
    dims = [int(rng.integers(1, 5)) for _ in range(n_levels)]
    J = rng.normal(size=(sum(dims), nv))
    x = rng.normal(size=sum(dims))
    level_rows = np.concatenate([[0], np.cumsum(dims)]).astype(np.int64)
    kind = rng.integers(0, 3, n_levels)  # 0 soft, 1 hard, 2 mixed
    row_hard = np.concatenate([np.full(d, k == 1) if k < 2 else rng.random(d) < 0.5 for d, k in zip(dims, kind, strict=True)])
    row_weight = np.sqrt(rng.uniform(0.1, 3.0, sum(dims)))
    return J, x, level_rows, row_weight, row_hard.astype(np.bool_)


@pytest.mark.parametrize("policy", ["none", "relax"])
def test_compiled_cascade_equals_solve_cascade_on_daqp(policy):
    """cascade_on_daqp (the fused steps') and solve_cascade with daqp.solve: the same QPs, policy and answers.

    Random stacks with hard, soft and mixed levels, distance rows (some that
    cannot all hold), with and without a box; both drivers walk the same
    state, so they agree to the last bit on the command, on which levels were
    skipped, on relaxing (``relax``: hard rows made soft once) and on daqp's
    second attempt with the retry's eps_prox, and fail on the same stacks.
    """
    from geoavoid._compiled import monotonic_clock
    from geoavoid.controllers.cascade import RETRIED, cascade_on_daqp, most_attempts
    from geoavoid.solvers import LEVEL_EPS_PROX, daqp_c, solve_daqp_layout
    from geoavoid.solvers.daqp import LEVEL_EPS_PROX_RETRY
    from geoavoid.tasks.stack import Level

    if daqp_c.library() is None:
        pytest.skip("installed daqp is not in geoavoid.solvers.daqp_c.VERIFIED")
    rng = np.random.default_rng(12)
    nv = 7
    rho = 1e3 if policy == "relax" else None
    seen = {"solved": 0, "failed": 0, "skipped": 0, "relaxed": 0, "retried": 0}
    for trial in range(200):
        J, x, level_rows, row_weight, row_hard = _random_stack(rng, nv)
        if trial % 7 == 0 and len(level_rows) > 2:  # a non-finite command in the last level: daqp cannot solve it
            last = slice(level_rows[-2], level_rows[-1])
            row_hard[last] = False
            x[level_rows[-2]] = np.nan
        G = rng.normal(size=(int(rng.integers(0, 5)), nv))
        h = rng.uniform(-0.3, 0.3, len(G))
        box = trial % 3 != 0
        lb, ub = (-rng.uniform(0.1, 2.0, nv), rng.uniform(0.1, 2.0, nv)) if box else (np.zeros(0), np.zeros(0))
        w, linear = rng.uniform(0.5, 2.0, nv), rng.normal(size=nv) * 0.2
        priorities = np.arange(1, len(level_rows), dtype=np.int64) * 2  # not 1..L: the records name the priority
        qp = daqp_c.DenseQP(nv, nv + len(h) + len(x))
        eps_prox = np.array([LEVEL_EPS_PROX, qp.default_eps_prox, LEVEL_EPS_PROX_RETRY])
        attempts = most_attempts(len(level_rows) - 1)
        times, events = np.full(attempts, np.nan), np.full((attempts, 3), -1, dtype=np.int64)
        qdot, status, n_solved, _, relaxed, n_events = cascade_on_daqp(
            J, x, level_rows, row_weight, row_hard, priorities, w, linear, G, h, lb, ub, qp.handle, eps_prox,
            np.nan if rho is None else rho, monotonic_clock(), times, events,
        )  # fmt: skip
        assert np.isnan(times[n_solved:]).all() and (events[n_events:] == -1).all()  # nothing written beyond them
        times, events = times[:n_solved], events[:n_events]
        levels = [Level(int(priorities[i]), (i,), row_weight[a:b, None] * J[a:b], row_weight[a:b] * x[a:b],
                        row_hard[a:b]) for i, (a, b) in enumerate(zip(level_rows[:-1], level_rows[1:], strict=True))]  # fmt: skip
        retried = []

        def solve_one(stage, level, retried=retried):  # the daqp back end's two attempts, as QPController's
            first = solve_daqp_layout(stage.H, stage.f, stage.A, stage.bupper, stage.blower, stage.sense,
                                      {"eps_prox": LEVEL_EPS_PROX} if level else {})  # fmt: skip
            if first.found or not level:
                return first
            second = solve_daqp_layout(stage.H, stage.f, stage.A, stage.bupper, stage.blower, stage.sense,
                                       {"eps_prox": LEVEL_EPS_PROX_RETRY})  # fmt: skip
            if second.found:
                retried.append(level)
            return second

        reference = solve_cascade(levels, np.diag(w), linear, G, h, lb if box else None, ub if box else None,
                                  solve_one, rho)  # fmt: skip
        assert [int(p) for kind, p, _ in events if kind == RETRIED] == retried
        assert [int(p) for kind, p, _ in events if kind != RETRIED] == list(reference.skipped)
        assert relaxed == reference.relaxed
        assert len(times) == len(reference.level_solve_times) and np.all(times > 0)
        if status == 0:
            assert reference.qdot is not None
            assert np.abs(qdot - reference.qdot).max() == 0.0
            seen["solved"] += 1
        else:
            assert reference.qdot is None and reference.failed_stage is not None
            stage = reference.failed_stage  # the failing stage, as it was sent: daqp fails on it again
            assert not solve_daqp_layout(stage.H, stage.f, stage.A, stage.bupper, stage.blower, stage.sense,
                                         {"eps_prox": LEVEL_EPS_PROX_RETRY} if reference.failed else {}).found
            seen["failed"] += 1
        seen["skipped"] += bool(reference.skipped)
        seen["relaxed"] += bool(relaxed)
        seen["retried"] += bool(retried)
    assert seen["solved"] > 100 and seen["failed"] > 0 and seen["skipped"] > 0, seen  # every branch met
    assert (seen["relaxed"] > 0) == (policy == "relax"), seen  # daqp's second attempt: on the Panda's run


@pytest.mark.parametrize("method,mu,epsilon", [(0, 0.0, 0.0), (1, 0.05, 0.0), (2, 0.05, 0.05), (2, 0.3, 0.8)])
def test_lower_levels_pinv_without_eigenvalues_is_the_same(method, mu, epsilon):
    """The lower levels' damped inverse (Cholesky tests, no eigenvalues) equals the one from the eigenvalues.

    Full-rank, rank-deficient and nearly singular J N, with each damping method;
    and both give the SVD's damped pseudo-inverse, :math:`(JN)^T M^{-1}`.
    """
    from geoavoid.controllers.linalg import gram
    from geoavoid.controllers.null_space import level_inverse

    rng = np.random.default_rng(13)
    for trial in range(200):
        m, n = int(rng.integers(1, 7)), int(rng.integers(6, 12))
        JN = rng.normal(size=(m, n)) * 10.0 ** rng.uniform(-2, 1)
        if trial % 3 == 1 and m > 1:
            JN[-1] = JN[0] * rng.uniform(-1, 1)  # rank deficient
        if trial % 3 == 2:
            U, s, Vt = np.linalg.svd(JN, full_matrices=False)
            s[-1] = epsilon * rng.uniform(0.5, 1.5) if epsilon else 1e-9  # sigma_min near epsilon (or tiny)
            JN = (U * s) @ Vt
        JN = np.ascontiguousarray(JN)
        fast, sigma = level_inverse(gram(JN), method, mu, epsilon, False)
        reference, sigma_ref = level_inverse(gram(JN), method, mu, epsilon, True)
        assert np.isnan(sigma) or sigma == sigma_ref
        scale = max(1.0, np.abs(reference).max())
        assert np.abs(fast - reference).max() <= 1e-12 * scale, (trial, m, n)
        U, s, Vt = np.linalg.svd(JN, full_matrices=False)
        mu2 = {0: 0.0, 1: mu**2, 2: (1 - (s[-1] / epsilon) ** 2) * mu**2 if epsilon and s[-1] < epsilon else 0.0}[method]
        keep = s > 1e-7 * max(1.0, s[0]) if mu2 == 0.0 else np.ones(len(s), bool)
        svd_pinv = (Vt[keep].T * (s[keep] / (s[keep] ** 2 + mu2))) @ U[:, keep].T
        if s[-1] > 1e-6 or mu2 > 0:  # away from the cutoff, where the two may decide the rank differently
            assert np.abs(JN.T @ reference - svd_pinv).max() <= 1e-8 * max(1.0, np.abs(svd_pinv).max()), trial


def test_a_rank_deficient_undamped_level_gets_the_pseudo_inverse():
    """An undamped level whose J N is exactly rank deficient goes through the eigenvectors of its Gram matrix
    (linalg.symmetric_eigen): (J N)^T M equals numpy's SVD pseudo-inverse of J N, and sigma_min is zero."""
    from geoavoid.controllers.linalg import gram
    from geoavoid.controllers.null_space import level_inverse

    rng = np.random.default_rng(17)
    for _ in range(100):
        m, n = int(rng.integers(2, 8)), int(rng.integers(8, 14))
        r = int(rng.integers(1, m))
        JN = np.ascontiguousarray(rng.normal(size=(m, r)) @ rng.normal(size=(r, n)))  # rank r < m
        M, sigma = level_inverse(gram(JN), 0, 0.0, 0.0, True)
        expected = np.linalg.pinv(JN)
        assert sigma < 1e-6
        np.testing.assert_allclose(JN.T @ M, expected, rtol=0, atol=1e-8 * max(1.0, np.abs(expected).max()))
