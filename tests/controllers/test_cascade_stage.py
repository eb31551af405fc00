"""One cascade stage's QP (``build_stage``) against its closed form, and the N = I shortcut against the general path."""

from __future__ import annotations

import numpy as np
import pytest

from geoavoid.controllers.cascade import build_stage, null_space_basis
from geoavoid.controllers.cascade_state import MARGIN, RANK_TOLERANCE, REGULARIZATION
from geoavoid.solvers.layout import UNBOUNDED


def _stage(A_s, b_s, A_e, b_e, final, w, linear, G, h, lb, ub, x0, N, identity):
    """build_stage into fresh flat buffers, read back as (H, f, A, bupper, blower, sense, ms)."""
    nv, r = N.shape
    most = nv + len(G) + len(A_e)
    H, f, A = np.full(r * r, np.nan), np.full(r, np.nan), np.full(most * r, np.nan)
    bu, bl, sense = np.full(most, np.nan), np.full(most, np.nan), np.full(most, -1, dtype=np.int32)
    m, ms = build_stage(A_s, b_s, A_e, b_e, final, w, linear, G, h, lb, ub, x0, N, identity, REGULARIZATION, MARGIN,
                        RANK_TOLERANCE, H, f, A, bu, bl, sense)  # fmt: skip
    return H.reshape(r, r), f, A[: (m - ms) * r].reshape(m - ms, r), bu[:m], bl[:m], sense[:m], ms


def _problem(rng, nv=7, soft=3, eq=2, rows=4):
    return (rng.normal(size=(soft, nv)), rng.normal(size=soft), rng.normal(size=(eq, nv)), rng.normal(size=eq),
            rng.uniform(0.5, 2.0, nv), rng.normal(size=nv), rng.normal(size=(rows, nv)), rng.uniform(0.1, 1.0, rows),
            -rng.uniform(0.5, 1.0, nv), rng.uniform(0.5, 1.0, nv))  # fmt: skip


@pytest.mark.parametrize("final", [True, False])
def test_first_stage_is_the_closed_form(final):
    """The first stage, z = qdot (N = I, x0 = 0): H = A_s^T A_s (+ W), f = -A_s^T b_s (+ c).

    The box as simple bounds, then the rows G, then the equalities.
    """
    rng = np.random.default_rng(3)
    for _ in range(20):
        A_s, b_s, A_e, b_e, w, c, G, h, lb, ub = _problem(rng)
        nv = len(w)
        H, f, A, bu, bl, sense, ms = _stage(A_s, b_s, A_e, b_e, final, w, c, G, h, lb, ub, np.zeros(nv), np.eye(nv),
                                            True)  # fmt: skip
        H_ref, f_ref = A_s.T @ A_s, -A_s.T @ b_s
        if final:
            H_ref, f_ref = H_ref + np.diag(w), f_ref + c
        else:
            H_ref = H_ref + REGULARIZATION * max(1.0, np.diag(H_ref).max()) * np.eye(nv)
        assert np.abs(H - H_ref).max() < 1e-12 and np.abs(f - f_ref).max() < 1e-12
        assert ms == nv and (bu[:nv] == ub).all() and (bl[:nv] == lb).all()
        assert np.array_equal(A, np.vstack([G, A_e]))
        assert np.array_equal(bu[nv:], np.concatenate([h, b_e])) and (bl[nv : nv + len(h)] == -1e30).all()
        assert list(sense) == [0] * (nv + len(h)) + [5] * len(b_e)


def test_the_identity_shortcut_is_the_general_path_to_the_bit():
    """The final QP with N = I: its H and f are those of the general N^T W N, N^T (W x0 + c) at N = I, bit for bit."""
    rng = np.random.default_rng(4)
    for _ in range(50):
        A_s, b_s, A_e, b_e, w, c, G, h, lb, ub = _problem(rng)
        nv = len(w)
        x0 = rng.normal(size=nv) * (rng.random() < 0.5)
        fast = _stage(A_s, b_s, A_e, b_e, True, w, c, G, h, lb, ub, x0, np.eye(nv), True)
        general = _stage(A_s, b_s, A_e, b_e, True, w, c, G, h, lb, ub, x0, np.eye(nv), False)
        assert np.array_equal(fast[0], general[0]) and np.array_equal(fast[1], general[1])


def test_a_later_stage_in_z_is_the_closed_form():
    """In z (x = x0 + N z): H = (A_s N)^T A_s N + N^T W N, f = (A_s N)^T (A_s x0 - b_s) + N^T (W x0 + c).

    The box and the rows in z keep z = 0 feasible (relaxed to the current value, plus MARGIN); box rows
    of joints N does not move are dropped.
    """
    rng = np.random.default_rng(5)
    for _ in range(20):
        A_s, b_s, A_e, b_e, w, c, G, h, lb, ub = _problem(rng)
        nv = len(w)
        fixed = np.zeros((3, nv))
        fixed[0, 0] = 1.0  # joint 0 fixed: its box row vanishes in z
        fixed[1:, 1:] = rng.normal(size=(2, nv - 1))
        N = null_space_basis(fixed)
        x0 = rng.normal(size=nv)
        lb_u = lb.copy()
        lb_u[3] = -2 * UNBOUNDED  # no lower side
        H, f, A, bu, bl, sense, ms = _stage(A_s, b_s, A_e, b_e, True, w, c, G, h, lb_u, ub, x0, N, False)
        AN = A_s @ N
        assert np.abs(H - (AN.T @ AN + N.T @ np.diag(w) @ N)).max() < 1e-12
        assert np.abs(f - (AN.T @ (A_s @ x0 - b_s) + N.T @ (w * x0 + c))).max() < 1e-12
        assert ms == 0
        moving = [v for v in range(nv) if np.abs(N[v]).max() > RANK_TOLERANCE]
        assert 0 not in moving
        n_box = len(moving)
        assert np.abs(A[:n_box] - N[moving]).max() == 0.0
        assert np.allclose(bu[:n_box], np.maximum(ub[moving] - x0[moving], 0.0) + MARGIN, rtol=0, atol=1e-15)
        lower = [min(lb_u[v] - x0[v], 0.0) - MARGIN if lb_u[v] > -UNBOUNDED else -1e30 for v in moving]
        assert np.allclose(bl[:n_box], lower, rtol=0, atol=1e-15)
        assert np.abs(A[n_box : n_box + len(G)] - G @ N).max() < 1e-12
        assert np.abs(bu[n_box : n_box + len(G)] - (np.maximum(h - G @ x0, 0.0) + MARGIN)).max() < 1e-12
        assert np.abs(A[n_box + len(G) :] - A_e @ N).max() < 1e-12
        assert np.abs(bu[n_box + len(G) :] - (b_e - A_e @ x0)).max() < 1e-12
        assert list(sense) == [0] * (n_box + len(G)) + [5] * len(b_e)
