"""The distance rows: each form's bound against its formula written out, repeated rows merged."""

from __future__ import annotations

import numpy as np
import pytest

from geoavoid.limits.distance_rows import DistanceRows, fill_distance_rows


@pytest.mark.parametrize("form", ["linearized", "damper", "cbf"])
def test_each_form_writes_its_formula_for_the_pairs_inside_the_influence_distance(form):
    rng = np.random.default_rng(7)
    P, nv, dt = 9, 7, 0.01
    rows = DistanceRows(form, 0.01, 0.05, xi=0.2, gamma=3.0)
    gap = rng.uniform(-0.01, 0.1, P)
    grad = rng.normal(size=(P, nv))
    ff = rng.normal(size=P) * 0.01
    G, h, row_pairs = np.empty((P, nv)), np.empty(P), np.full(P, -1, dtype=np.int64)
    r = fill_distance_rows(rows.packed(dt), gap, grad, ff, G, h, row_pairs)
    inside = gap < 0.05
    assert r == inside.sum() and 0 < r < P and np.array_equal(row_pairs[:r], np.flatnonzero(inside))
    d = gap[inside]
    expected = {"linearized": (d - 0.01) / dt, "damper": 0.2 * (d - 0.01) / (0.05 - 0.01), "cbf": 3.0 * (d - 0.01)}
    np.testing.assert_allclose(h[:r], expected[form] + ff[inside], rtol=1e-14, atol=1e-15)
    np.testing.assert_array_equal(G[:r], -grad[inside])
    row_pairs[:] = -1
    r_none = fill_distance_rows(DistanceRows().packed(dt), gap, grad, ff, G, h, row_pairs)
    assert r_none == 0 and np.all(row_pairs == -1)


def test_repeated_distance_rows_are_merged_keeping_the_smaller_bound():
    """Rows equal to an earlier one (within SAME_ROW) go, the earlier keeps min(h); the others stay in order."""
    from geoavoid.limits.distance_rows import SAME_ROW, merge_repeated_rows

    rng = np.random.default_rng(3)
    base = rng.normal(size=(3, 5))
    G = np.vstack([base[0], base[1], base[0] + 0.5 * SAME_ROW, base[2], base[1] + 10 * SAME_ROW, base[1]])
    h = np.array([0.3, 0.2, 0.1, 0.4, 0.5, 0.05])
    G_in = G.copy()
    r = merge_repeated_rows(G, h, 6)
    assert r == 4  # row 2 repeats row 0 and row 5 row 1; row 4 is 1e-11 away: a row of its own
    np.testing.assert_array_equal(G[:r], G_in[[0, 1, 3, 4]])
    np.testing.assert_array_equal(h[:r], [0.1, 0.05, 0.4, 0.5])
    assert merge_repeated_rows(G, h, 0) == 0


@pytest.mark.parametrize("form", ["linearized", "damper", "cbf"])
def test_the_rows_of_the_exact_pairs_alone_are_the_full_pass_rows(form):
    """fill_distance_rows_of (the broad phase's exact pairs, a margin >= d_in) writes the rows, bounds and pair
    indices of fill_distance_rows over every pair, bit for bit, when every other pair is beyond the margin."""
    from geoavoid.limits.distance_rows import fill_distance_rows, fill_distance_rows_of

    rng = np.random.default_rng(3)
    P, nv, margin = 400, 7, 0.25
    rows = DistanceRows(form, 0.01, 0.1, 0.05, 1.0).packed(0.005)
    gap = rng.uniform(-0.05, 1.0, P)
    grad, ff = rng.normal(size=(P, nv)), rng.normal(size=P)
    exact = np.flatnonzero(gap <= margin)  # ascending, as the cull lists them
    gap[exact[::5]] = rng.uniform(0.2, margin, len(exact[::5]))  # exact pairs beyond d_in too
    G1, h1, a1 = np.full((P, nv), np.nan), np.full(P, np.nan), np.full(P, -1, dtype=np.int64)
    G2, h2, a2 = G1.copy(), h1.copy(), a1.copy()
    r1 = fill_distance_rows(rows, gap, grad, ff, G1, h1, a1)
    r2 = fill_distance_rows_of(rows, gap, grad, ff, G2, h2, a2, exact)
    assert r1 == r2 and 0 < r1 < len(exact)
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(G1[:r1], G2[:r2])
    np.testing.assert_array_equal(h1[:r1], h2[:r2])
