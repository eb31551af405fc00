"""Solver back ends as blocks: each declares what the controllers ask of it, and one registered from a test file
alone runs every QP mode (the controllers compare no solver names)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from geoavoid import simulate
from geoavoid.controllers.qp import DistanceRows, QPController, QPSettings
from geoavoid.engine.capabilities import capabilities
from geoavoid.solvers import REGISTRY, Backend, backend, check_settings, check_solver, installed_solvers, register
from geoavoid.solvers.generic import solve_generic


def test_each_back_end_declares_itself():
    assert backend("daqp").compiled_entry and not backend("daqp").warm_start_by_default
    assert backend("osqp").persistent is not None and backend("osqp").warm_start_by_default
    assert backend("quadprog").setting_types() == {"verbose": bool}
    assert backend("daqp").level_settings({}) == ({"eps_prox": 1e-8}, {"eps_prox": 1e-5})
    assert backend("daqp").level_settings({"eps_prox": 1e-6}) == ({"eps_prox": 1e-6}, None)  # the user's, no retry
    assert backend("proxqp").level_settings({"eps_abs": 1e-9}) == ({"eps_abs": 1e-9}, None)
    assert backend("some_solver").setting_types() is None  # one qpsolvers wraps without a module: unchecked


@pytest.fixture()
def counting_backend():
    """quadprog through qpsolvers under another name, counting its calls, with one setting of its own."""
    calls = []

    def native(problem, settings, initvals):
        calls.append(dict(settings))
        return solve_generic(problem, "quadprog", {}, None)

    b = register(Backend("counting", lambda: {"note": str}, warm_start_by_default=False, native_solve=native,
                         available=lambda: True))  # fmt: skip
    yield b, calls
    del REGISTRY["counting"]


def test_a_back_end_registered_from_a_test_runs_the_qp_through_every_check(counting_backend, paper_scenario):
    b, calls = counting_backend
    assert "counting" in installed_solvers() and check_solver("counting") == "counting"
    assert check_settings("counting", {"note": "x"}) == []
    assert "counting has no setting 'eps'" in check_settings("counting", {"eps": 1.0})[0][1]
    scenario = replace(paper_scenario, duration=0.1)
    rows = DistanceRows("damper", 0.01, 0.1, 0.05)
    ours = QPController("qp", QPSettings(solver="counting", k=1.0, rows=rows, solver_settings={"note": "x"}))
    plan = capabilities(scenario, ours)
    assert not plan.compiled and "uses solver 'counting'; the fused QP runs daqp only" in plan.reason
    assert not ours.settings.use_warm_start  # the back end's default
    run = simulate(scenario, ours)
    reference = simulate(scenario, QPController("qp", QPSettings(solver="quadprog", k=1.0, rows=rows)))
    assert len(calls) >= len(run.t) and calls[0] == {"note": "x"}
    np.testing.assert_allclose(run.q, reference.q, atol=1e-10)
    assert set(run.status) == {"ok"}
