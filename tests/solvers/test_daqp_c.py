"""daqp's C entry point on fixed buffers (geoavoid.solvers.daqp_c) against daqp.solve, its Python wrapper."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from geoavoid import DistanceRows, QPController, QPSettings, simulate
from geoavoid.engine.capabilities import capabilities
from geoavoid.engine.fused import FusedStep
from geoavoid.solvers import daqp_c

daqp = pytest.importorskip("daqp")
needs_c = pytest.mark.skipif(daqp_c.library() is None, reason="installed daqp is not in geoavoid.solvers.daqp_c.VERIFIED")


def test_installed_daqp_is_one_whose_layout_was_verified():
    """Fails, rather than skips, on a daqp release nobody checked: otherwise the fused QP would
    silently fall back to the plain path and the fast == plain tests would compare it with itself.
    """
    from importlib import metadata

    version = metadata.version("daqp")
    assert daqp_c.library() is not None, (
        f"daqp {version} is not in geoavoid.solvers.daqp_c.VERIFIED {daqp_c.VERIFIED}: compare DAQPProblem (types.h) "
        "and DAQPResult (api.h) of its sources with geoavoid.solvers.daqp_c, then add the version"
    )


def _random_problem(rng, n, ms, n_ineq, n_eq):
    """A strictly convex QP in daqp's layout: ms simple bounds, then inequalities, then equalities."""
    L = rng.normal(size=(n, n))
    H = L @ L.T + n * np.eye(n)
    f = rng.normal(size=n)
    A = rng.normal(size=(n_ineq + n_eq, n))
    m = ms + n_ineq + n_eq
    bupper = np.concatenate([rng.uniform(0.1, 1.0, ms), rng.uniform(-0.5, 1.0, n_ineq), rng.normal(size=n_eq)])
    blower = np.concatenate([-rng.uniform(0.1, 1.0, ms), np.full(n_ineq, -1e30), bupper[ms + n_ineq :]])
    sense = np.zeros(m, dtype=np.int32)
    sense[ms + n_ineq :] = 5
    return H, f, A, bupper, blower, sense


def _load(qp, H, f, A, bupper, blower, sense):
    m = len(bupper)
    qp.H[:] = H
    qp.f[:] = f
    qp.A[: len(A)] = A
    qp.bupper[:m], qp.blower[:m], qp.sense[:m] = bupper, blower, sense


@needs_c
def test_dense_qp_solves_what_daqp_solve_solves():
    """Same x (to rounding), exit flag and iterations over 300 problems of varying size in one DenseQP."""
    rng = np.random.default_rng(7)
    n = 7
    qp = daqp_c.DenseQP(n, n + 12 + 6)
    flags = set()
    for _ in range(300):
        ms = int(rng.integers(0, 2)) * n
        n_ineq, n_eq = int(rng.integers(0, 13)), int(rng.integers(0, 7))
        problem = _random_problem(rng, n, ms, n_ineq, n_eq)
        x_ref, _, flag_ref, info = daqp.solve(*(a.copy() for a in problem))
        _load(qp, *problem)
        flag, iterations = qp.solve(len(problem[3]), ms)
        flags.add(flag_ref)
        assert flag == flag_ref and iterations == info["iterations"]
        if flag_ref > 0:
            np.testing.assert_allclose(qp.x, x_ref, rtol=0, atol=1e-12)
    assert 1 in flags and any(f < 0 for f in flags)  # both solved and infeasible problems were met


@needs_c
def test_dense_qp_reports_an_infeasible_problem():
    qp = daqp_c.DenseQP(2, 3)
    # x0 = 1 (equality) and x0 <= 0 (inequality): infeasible
    _load(qp, np.eye(2), np.zeros(2), np.array([[1.0, 0.0], [1.0, 0.0]]), np.array([0.0, 1.0]),
          np.array([-1e30, 1.0]), np.array([0, 5], dtype=np.int32))  # fmt: skip
    flag, _ = qp.solve(2, 0)
    assert flag == daqp.solve(np.eye(2), np.zeros(2), qp.A[:2], qp.bupper[:2], qp.blower[:2], qp.sense[:2])[2]
    assert flag < 0


@needs_c
def test_dense_qp_refuses_sizes_outside_its_buffers():
    qp = daqp_c.DenseQP(3, 5)
    for m, ms in ((6, 0), (2, 3), (4, 4), (-1, 0)):
        with pytest.raises(ValueError, match="DenseQP.solve"):
            qp.solve(m, ms)


@needs_c
def test_fused_qp_takes_every_step_of_the_paper_run(paper_scenario):
    """No step of the paper run is handed back to the plain path (so the 1e-10 tests test the C call)."""
    controller = QPController("qp", QPSettings(solver="daqp", k=1.0, rows=DistanceRows("damper", 0.01, 0.1, 0.05)))
    robot = paper_scenario.robot
    kin = robot.kinematics(paper_scenario.q0)
    fused = FusedStep(paper_scenario, controller, kin.ee_position, kin.ee_rotation)
    q, rows = paper_scenario.q0.copy(), 0
    for k in range(paper_scenario.n_steps + 1):
        step = fused.step(q, k * paper_scenario.dt)
        assert step is not None, f"step {k} handed back"
        rows += len(step.active_rows)
        q = pin.integrate(robot.model, q, step.qdot * paper_scenario.dt)
    assert rows > 0  # distance rows were in the QP


def test_an_unverified_daqp_keeps_the_qp_on_the_plain_path(paper_scenario, monkeypatch):
    rows = DistanceRows("damper", 0.01, 0.1, 0.05)
    reference = simulate(paper_scenario, QPController("qp", QPSettings(solver="daqp", k=1.0, rows=rows, fast=False)))
    monkeypatch.setattr(daqp_c.metadata, "version", lambda name: "99.0")
    daqp_c.library.cache_clear()
    try:
        assert daqp_c.library() is None
        controller = QPController("qp", QPSettings(solver="daqp", k=1.0, rows=rows))
        assert not capabilities(paper_scenario, controller).compiled
        with pytest.raises(RuntimeError, match="VERIFIED"):
            daqp_c.DenseQP(7, 10)
        result = simulate(paper_scenario, controller)
        assert np.abs(result.q - reference.q).max() < 1e-10
    finally:
        daqp_c.library.cache_clear()


def test_warm_started_daqp_is_not_fused(paper_scenario):
    assert not capabilities(paper_scenario, QPController("qp", QPSettings(solver="daqp", k=1.0, warm_start=True))).compiled


@needs_c
def test_dense_qp_buffers_cannot_be_rebound():
    """Daqp holds their addresses: rebinding one would leave it reading freed memory."""
    qp = daqp_c.DenseQP(3, 5)
    with pytest.raises(AttributeError):
        qp.f = np.ones(3)
    with pytest.raises(AttributeError):
        qp.extra = 1  # no new attributes either (slots)


def _semidefinite_problem(rng, n, n_eq):
    """A rank-deficient cost (the cascade's level QPs): H = A^T A with fewer rows than variables, a box, equalities."""
    M = rng.normal(size=(max(1, n - 3), n))
    H = M.T @ M
    f = M.T @ rng.normal(size=len(M))
    A = rng.normal(size=(n_eq, n))
    bupper = np.concatenate([np.ones(n), rng.normal(size=n_eq) * 0.1])
    blower = np.concatenate([-np.ones(n), bupper[n:]])
    sense = np.zeros(n + n_eq, dtype=np.int32)
    sense[n:] = 5
    return H, f, A, bupper, blower, sense


@needs_c
@pytest.mark.parametrize("eps_prox", [1e-8, 0.0, -1e-6])
def test_eps_prox_is_the_setting_daqp_solve_sets(eps_prox):
    """DenseQP.solve and solve_in_place (from compiled code) with eps_prox equal daqp.solve with it.

    On semi-definite costs, where the setting changes the iterations; most
    solves use fewer variables than the buffers hold.
    """
    from geoavoid._compiled import njit

    @njit
    def compiled(handle, n, m, ms, eps):
        return daqp_c.solve_in_place(handle, n, m, ms, eps)

    rng = np.random.default_rng(11)
    qp = daqp_c.DenseQP(8, 8 + 3)
    differs = 0
    for _ in range(60):
        n, n_eq = int(rng.integers(4, 9)), int(rng.integers(0, 4))
        problem = _semidefinite_problem(rng, n, n_eq)
        x_ref, _, flag_ref, info = daqp.solve(*(a.copy() for a in problem), eps_prox=eps_prox)
        _, _, _, default_info = daqp.solve(*(a.copy() for a in problem))
        differs += default_info["iterations"] != info["iterations"]
        H, f, A, bupper, blower, sense = problem
        m = len(bupper)
        for call in ("solve", "solve_in_place") if n == qp.n else ("solve_in_place",):
            qp.handle[4][: n * n] = H.ravel()  # row-major with this solve's n
            qp.handle[5][:n] = f
            qp.handle[6][: len(A) * n] = A.ravel()
            qp.bupper[:m], qp.blower[:m], qp.sense[:m] = bupper, blower, sense
            if call == "solve":
                flag, iterations = qp.solve(m, n, eps_prox)
            else:
                flag, iterations = compiled(qp.handle, n, m, n, eps_prox)
            assert (flag, iterations) == (flag_ref, info["iterations"]), call
            if flag_ref > 0:
                np.testing.assert_allclose(qp.x[:n], x_ref, rtol=0, atol=1e-12)
    if eps_prox != -1e-6:  # not the default: the setting reached daqp
        assert differs > 0


def test_library_refuses_defaults_that_do_not_read_back(monkeypatch):
    """A daqp whose settings struct moved (the defaults are elsewhere) is not called through its C entry point."""
    if daqp_c.library() is None:
        pytest.skip("installed daqp is not in geoavoid.solvers.daqp_c.VERIFIED")
    monkeypatch.setattr(daqp_c, "_DEFAULTS_AT", {6: 1e30, 7: -1e-6, 8: 42.0})
    daqp_c.library.cache_clear()
    try:
        assert daqp_c.library() is None
    finally:
        monkeypatch.undo()
        daqp_c.library.cache_clear()
    assert daqp_c.library() is not None
