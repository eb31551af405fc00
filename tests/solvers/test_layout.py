"""The one QP layout and its one converter, checked against solvers that read it each in their own way."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from geoavoid.solvers import solve
from geoavoid.solvers.layout import (
    EQUALITY,
    NO_SIDE,
    ROW,
    UNBOUNDED,
    bounds,
    equalities,
    inequalities,
    qp_layout,
    to_problem,
    with_row_upper,
)


def _random_qp(rng, n=6, r=5, e=2, box=True):
    """A feasible strictly convex QP: x0 meets every side; rows two-sided, one-sided up, one-sided down."""
    M = rng.normal(size=(n, n))
    H, f = M @ M.T + np.eye(n), rng.normal(size=n) * 3
    x0 = rng.normal(size=n) * 0.1
    G = rng.normal(size=(r, n))
    lower, upper = G @ x0 - rng.uniform(0.05, 0.3, r), G @ x0 + rng.uniform(0.05, 0.3, r)
    lower[0], upper[1] = -NO_SIDE, NO_SIDE  # one side each
    A = rng.normal(size=(e, n))
    lb, ub = x0 - rng.uniform(0.2, 0.5, n), x0 + rng.uniform(0.2, 0.5, n)
    return qp_layout(H, f, (lb, ub) if box else None, (G, lower, upper), (A, A @ x0))


def test_layout_order_and_parts():
    rng = np.random.default_rng(0)
    lay = _random_qp(rng)
    assert lay.ms == 6 and lay.A.shape == (7, 6) and lay.bupper.shape == (13,)
    np.testing.assert_array_equal(lay.sense, [ROW] * 11 + [EQUALITY] * 2)  # bounds, rows, then equalities
    G, lower, upper = inequalities(lay)
    A, b = equalities(lay)
    assert G.shape == (5, 6) and A.shape == (2, 6) and bounds(lay)[0].shape == (6,)
    np.testing.assert_array_equal(lay.A, np.vstack([G, A]))
    assert bounds(_random_qp(rng, box=False)) is None


def test_converter_gives_each_finite_side_one_row():
    rng = np.random.default_rng(1)
    lay = _random_qp(rng)
    G, lower, upper = inequalities(lay)
    pr = to_problem(lay)
    # 5 rows: the first has no lower side, the second no upper side: 4 upper rows and 4 lower rows
    assert pr.G.shape == (8, 6)
    np.testing.assert_array_equal(pr.G, np.vstack([G[[0, 2, 3, 4]], -G[[1, 2, 3, 4]]]))
    np.testing.assert_array_equal(pr.h, np.concatenate([upper[[0, 2, 3, 4]], -lower[[1, 2, 3, 4]]]))
    np.testing.assert_array_equal(pr.A, equalities(lay)[0])
    np.testing.assert_array_equal(pr.lb, bounds(lay)[0])
    # a side at UNBOUNDED is none too (joint limits without a value are sent as UNBOUNDED)
    pr2 = to_problem(with_row_upper(lay, np.where(np.arange(5) == 2, UNBOUNDED, upper)))
    assert pr2.G.shape == (7, 6)
    # an empty QP: no rows, no bounds
    bare = to_problem(qp_layout(np.eye(3), np.ones(3)))
    assert bare.G is None and bare.A is None and bare.lb is None and bare.ub is None


@pytest.mark.parametrize("solver", ["quadprog", "proxqp", "osqp", "clarabel"])
def test_daqp_on_the_layout_and_other_solvers_on_the_conversion_agree(solver):
    """daqp reads the layout itself; the others get to_problem: the same optimum on random QPs whose box binds."""
    rng = np.random.default_rng(2)
    binding = 0
    for _ in range(20):
        lay = _random_qp(rng)
        ours = solve(lay, "daqp")
        tight = {"osqp": {"eps_abs": 1e-10, "eps_rel": 1e-10}, "proxqp": {"eps_abs": 1e-10, "eps_rel": 0.0}}
        theirs = solve(lay, solver, tight.get(solver, {}))  # quadprog is exact, clarabel's default is 1e-8
        assert ours.found and theirs.found, (ours.message, theirs.message)
        np.testing.assert_allclose(theirs.x, ours.x, atol=1e-6)
        x = ours.x
        G, lower, upper = inequalities(lay)
        A, b = equalities(lay)
        lb, ub = bounds(lay)
        assert np.all(G @ x <= upper + 1e-8) and np.all(G @ x >= lower - 1e-8)
        np.testing.assert_allclose(A @ x, b, atol=1e-9)
        binding += int(np.any(np.isclose(x, lb, atol=1e-8) | np.isclose(x, ub, atol=1e-8)))
    assert binding >= 5  # the bounds matter in these QPs


def test_sparse_conversion_and_copies():
    rng = np.random.default_rng(3)
    lay = _random_qp(rng)
    dense, sparse = to_problem(lay), to_problem(lay, sparse=True)
    for name in ("P", "G", "A"):
        assert sp.issparse(getattr(sparse, name)) and not sp.issparse(getattr(dense, name))
        np.testing.assert_array_equal(getattr(sparse, name).toarray(), getattr(dense, name))
    dense.P[0, 0] = -99.0  # a solver that factors P in place does not change the layout
    assert lay.H[0, 0] != -99.0
    H = np.eye(2)
    packed = qp_layout(H, np.zeros(2))
    H[0, 0] = 5.0
    assert packed.H[0, 0] == 1.0


def test_with_row_upper_changes_the_rows_only():
    rng = np.random.default_rng(4)
    lay = _random_qp(rng)
    moved = with_row_upper(lay, np.arange(5.0))
    np.testing.assert_array_equal(inequalities(moved)[2], np.arange(5.0))
    np.testing.assert_array_equal(equalities(moved)[1], equalities(lay)[1])
    np.testing.assert_array_equal(bounds(moved)[1], bounds(lay)[1])
    assert not np.array_equal(inequalities(lay)[2], np.arange(5.0))  # the original is kept
