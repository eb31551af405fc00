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
    G, h, active = np.empty((P, nv)), np.empty(P), np.zeros(P, dtype=np.bool_)
    r = fill_distance_rows(rows.packed(dt), gap, grad, ff, G, h, active)
    inside = gap < 0.05
    assert r == inside.sum() and 0 < r < P and np.array_equal(active, inside)
    d = gap[inside]
    expected = {"linearized": (d - 0.01) / dt, "damper": 0.2 * (d - 0.01) / (0.05 - 0.01), "cbf": 3.0 * (d - 0.01)}
    np.testing.assert_allclose(h[:r], expected[form] + ff[inside], rtol=1e-14, atol=1e-15)
    np.testing.assert_array_equal(G[:r], -grad[inside])
    r_none = fill_distance_rows(DistanceRows().packed(dt), gap, grad, ff, G, h, active)
    assert r_none == 0 and not active.any()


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
