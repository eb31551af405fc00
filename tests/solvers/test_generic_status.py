"""A failed solve's status in words, with the solver's own name for it (not an enum's repr)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import qpsolvers

from geoavoid.solvers.generic import _status, status_text

#: x <= -1 and x >= 1: primal infeasible.
INFEASIBLE = qpsolvers.Problem(np.eye(2), np.zeros(2), np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([-1.0, -1.0]))


@pytest.mark.parametrize(("solver", "expected"), [
    ("proxqp", "primal infeasible (proxqp status PROXQP_PRIMAL_INFEASIBLE)"),
    ("piqp", "primal infeasible (piqp status PIQP_PRIMAL_INFEASIBLE)"),
    ("clarabel", "primal infeasible (clarabel status PrimalInfeasible)"),
    ("osqp", "primal infeasible"),
])  # fmt: skip
def test_an_infeasible_qps_status_reads_as_words(solver, expected):
    if solver not in qpsolvers.available_solvers:
        pytest.skip(f"{solver} is not installed")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        solution = qpsolvers.solve_problem(INFEASIBLE, solver=solver)
    assert not solution.found
    assert status_text(_status(solution.extras), solver) == expected


def test_no_status_is_no_text():
    assert status_text(None, "quadprog") == ""
