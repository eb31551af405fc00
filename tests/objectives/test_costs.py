"""The QP's cost: W and rho on the diagonal, k grad H padded for the slack; with W = I it is gradient projection."""

from __future__ import annotations

import numpy as np
import pytest

from geoavoid.exceptions import ModelError
from geoavoid.objectives import cost_matrix, potential_cost
from geoavoid.solvers import qp_layout, solve


def test_cost_matrix_and_potential_cost():
    W = cost_matrix(3, True, (1.0, 2.0, 3.0), 1e6)
    np.testing.assert_array_equal(W, np.diag([1.0, 2.0, 3.0] + [1e6] * 6))
    assert not W.flags.writeable  # shared between steps: read-only
    np.testing.assert_array_equal(cost_matrix(2, False, 0.5, 1e6), 0.5 * np.eye(2))
    with pytest.raises(ModelError, match="QP weight has 2 values for 3 joints"):
        cost_matrix(3, False, (1.0, 2.0), 1e6)
    np.testing.assert_array_equal(potential_cost(0.5, np.array([2.0, -4.0]), 4), [1.0, -2.0, 0.0, 0.0])


def test_the_cost_under_the_task_equality_is_gradient_projection():
    """min 1/2 |qdot|^2 + k grad H . qdot s.t. J qdot = xdot has the closed form J+ xdot - k (I - J+ J) grad H."""
    rng = np.random.default_rng(8)
    J, xdot, grad, k = rng.normal(size=(6, 7)), rng.normal(size=6), rng.normal(size=7), 0.7
    x = solve(qp_layout(cost_matrix(7, False, 1.0, 1e6), potential_cost(k, grad, 7), equality=(J, xdot)), "daqp").x
    Jp = np.linalg.pinv(J)
    np.testing.assert_allclose(x, Jp @ xdot - k * (np.eye(7) - Jp @ J) @ grad, atol=1e-10)
