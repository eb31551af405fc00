"""The QP mode: equal to gradient projection without rows, safe with rows, policies on failure."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import CONFIGS

from geoavoid.cli import main
from geoavoid.config import build_scenario, load_config
from geoavoid.controllers.gradient_projection import GradientProjection
from geoavoid.controllers.qp import DistanceRows, QPController, QPSettings, build_qp
from geoavoid.engine.simulation import evaluate, simulate
from geoavoid.exceptions import NoSolutionFound, SolverError
from geoavoid.geometry import Cylinder, Sphere
from geoavoid.scenario import Scenario
from geoavoid.solvers import check_solver, installed_solvers, solve
from geoavoid.solvers.layout import UNBOUNDED, bounds, equalities, inequalities, to_problem

EXACT = {"quadprog": {}, "daqp": {}}
# Iterative solvers with tight settings, and the agreement they reach [rad/s].
ITERATIVE = {
    "osqp": ({"eps_abs": 1e-10, "eps_rel": 1e-10, "polish": True, "max_iter": 100000}, 1e-6),
    "proxqp": ({"eps_abs": 1e-10}, 1e-6),
    "clarabel": ({"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}, 1e-6),
    "piqp": ({"eps_abs": 1e-10, "eps_rel": 1e-10}, 1e-6),
}
SOLVERS = [(s, st, 1e-8) for s, st in EXACT.items()] + [(s, st, tol) for s, (st, tol) in ITERATIVE.items()]


def _scenario(name):
    path = CONFIGS / f"{name}.yaml"
    return build_scenario(load_config(path), path)


def _step_by_step(scenario, controller, reference, steps=None):
    """Run ``controller``; at every state also evaluate ``reference``; max |difference|."""
    q = scenario.q0.copy()
    kin0 = scenario.robot.kinematics(q)
    worst = 0.0
    for k in range(scenario.n_steps + 1 if steps is None else steps):
        ctx, _ = evaluate(scenario, q, k * scenario.dt, k, kin0.ee_position, kin0.ee_rotation)
        result = controller.step(ctx)
        assert result.status == "ok"
        worst = max(worst, float(np.abs(result.qdot - reference.step(ctx).qdot).max()))
        q = pin.integrate(scenario.robot.model, q, result.qdot * scenario.dt)
    return worst


@pytest.mark.parametrize("name", ["paper_simulation", "paper_experiment"])
@pytest.mark.parametrize(("solver", "settings", "tol"), SOLVERS, ids=[s[0] for s in SOLVERS])
def test_qp_without_rows_is_gradient_projection(name, solver, settings, tol):
    if solver not in installed_solvers():
        pytest.skip(f"{solver} not installed")
    scenario = _scenario(name)
    qp = QPController("qp", QPSettings(solver=solver, solver_settings=settings, k=1.0))
    assert _step_by_step(scenario, qp, GradientProjection("gp", 1.0)) < tol


@pytest.mark.parametrize(("solver", "settings", "tol"), SOLVERS, ids=[s[0] for s in SOLVERS])
def test_qp_is_gradient_projection_on_random_postures(paper_scenario, solver, settings, tol):
    rng = np.random.default_rng(40)
    obstacles = (Sphere("ball", [-0.23, 0.17, -0.1], 0.1), Cylinder("post", [0.2, 0.2, -0.4], [0.2, 0.2, 0.3], 0.05))
    scenario = Scenario("random", paper_scenario.robot, obstacles, paper_scenario.q0, paper_scenario.task,
                        replace(paper_scenario.potential, threshold=0.5, weights=np.ones(4)), 0.005, 1.0)
    qp = QPController("qp", QPSettings(solver=solver, solver_settings=settings, k=0.7))
    gp = GradientProjection("gp", 0.7)
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 7)
        kin = scenario.robot.kinematics(q)
        ctx, _ = evaluate(scenario, q, 0.0, 0, kin.ee_position, kin.ee_rotation)
        ctx = replace(ctx, xdot=rng.normal(size=6) * 0.1)
        if np.linalg.svd(kin.J, compute_uv=False)[-1] < 1e-2:
            continue
        assert np.abs(qp.step(ctx).qdot - gp.step(ctx).qdot).max() < tol * 10


ROW_FORMS = [
    DistanceRows("linearized", safe_distance=0.01, influence_distance=0.1),
    DistanceRows("damper", safe_distance=0.01, influence_distance=0.1, xi=0.05),
]
TOL_SAFE = 0.2e-3  # [m] a gap may fall below d_safe by at most this (second-order terms)


@pytest.mark.parametrize("name", ["paper_simulation", "paper_experiment", "cylinder_vertical", "cylinder_tilted"])
@pytest.mark.parametrize("rows", ROW_FORMS, ids=["linearized", "damper"])
def test_hard_rows_keep_the_safe_distance_and_meet_the_task(name, rows):
    scenario = _scenario(name)
    # k tiny: the potential alone would not avoid the obstacle (min-norm hits it).
    weak = GradientProjection("weak", 1e-3)
    assert simulate(scenario, weak).gap.min() < rows.safe_distance
    qp = QPController("qp", QPSettings(solver="daqp", k=1e-3, rows=rows, on_failure=("stop",)))
    q = scenario.q0.copy()
    kin0 = scenario.robot.kinematics(q)
    assert scenario.pairs.evaluate(kin0).gap.min() > rows.safe_distance  # feasible start
    binding = 0
    for k in range(scenario.n_steps + 1):
        ctx, _ = evaluate(scenario, q, k * scenario.dt, k, kin0.ee_position, kin0.ee_rotation)
        assert ctx.pairs.gap.min() > rows.safe_distance - TOL_SAFE
        result = qp.step(ctx)
        assert result.status == "ok"
        np.testing.assert_allclose(ctx.kin.J @ result.qdot, ctx.xdot, atol=1e-8)  # task met
        binding += len(result.active_rows) > 0
        q = pin.integrate(scenario.robot.model, q, result.qdot * scenario.dt)
    assert binding > 0  # the rows were active


def _infeasible_scenario():
    scenario = _scenario("paper_simulation")
    return replace(scenario, robot=scenario.robot.with_limits(velocity=np.full(7, 0.05)))  # the task needs about 0.25


def test_policy_relax_then_fallback(paper_scenario):
    scenario = _infeasible_scenario()
    relaxed = simulate(scenario, QPController("qp", QPSettings(solver="daqp", k=1.0)))
    assert set(relaxed.status) == {"relaxed"}
    assert np.all(relaxed.slack_norm > 0) and np.all(np.isfinite(relaxed.qdot))
    assert np.all(np.abs(relaxed.qdot) <= 0.05 + 1e-9)  # the box holds, the task gives
    summary = relaxed.summary()
    assert summary["status_counts"] == {"relaxed": 401} and summary["fallback_counts"] == {"relax": 401}
    # why: daqp's own status, per sample, in the summary and the note
    assert summary["failure_reasons"] == {"infeasible (daqp exit flag -1)": 401}
    assert set(relaxed.reason) == {"infeasible (daqp exit flag -1)"}
    assert "most frequent failure of the first solve: infeasible (daqp exit flag -1) (401 samples)" in relaxed.notes()
    assert "the relaxed task gave way by up to" in relaxed.notes()
    assert summary["iterations"]["samples_not_reported"] == 0 and summary["iterations"]["max"] >= 1
    fallback = simulate(scenario, QPController("qp", QPSettings(solver="daqp", k=1.0, on_failure=("gradient_projection",))))
    assert set(fallback.fallback) == {"gradient_projection"} and set(fallback.status) == {"fallback"}
    assert np.all(np.isfinite(fallback.qdot))
    stopped = simulate(scenario, QPController("qp", QPSettings(solver="daqp", k=1.0, on_failure=("stop",))))
    assert stopped.stopped.startswith("step 0: QP has no solution") and len(stopped.t) == 0
    kin = scenario.robot.kinematics(scenario.q0)
    ctx, _ = evaluate(scenario, scenario.q0, 0.0, 0, kin.ee_position, kin.ee_rotation)
    with pytest.raises(NoSolutionFound, match=r"step 0: QP has no solution .*active distance rows: none") as caught:
        QPController("qp", QPSettings(solver="daqp", k=1.0, on_failure=("stop",))).step(ctx)
    # The error carries the QP for investigation: the task equality and the 0.05 rad/s box, which cannot meet.
    layout = caught.value.layout
    A_eq, b_eq = equalities(layout)
    np.testing.assert_array_equal(A_eq, ctx.kin.J)
    np.testing.assert_array_equal(b_eq, ctx.xdot)
    lb, ub = bounds(layout)
    assert np.all(ub <= 0.05) and np.all(lb >= -0.05)
    assert solve(layout, "daqp").found is False  # the same QP, solved again: infeasible
    assert solve(layout, "quadprog").found is False  # and converted for another solver


def test_stop_policy_from_the_cli(tmp_path, capsys):
    data = yaml.safe_load((CONFIGS / "paper_simulation.yaml").read_text())
    data["robot"]["joint_limits"] = {"velocity": [0.05] * 7}
    data["controllers"] = [{"name": "qp", "mode": "qp", "k": 1.0, "on_failure": ["stop"]}]
    config = tmp_path / "stop.yaml"
    config.write_text(yaml.safe_dump(data))
    assert main(["run", str(config), "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err
    assert err.endswith("error: qp: step 0: QP has no solution (infeasible (daqp exit flag -1)); active distance rows: none\n")
    assert (tmp_path / "out" / "summary.json").is_file()  # what was computed is kept


def test_rows_in_the_problem(paper_scenario):
    kin = paper_scenario.robot.kinematics(paper_scenario.q0)
    ctx, _ = evaluate(paper_scenario, paper_scenario.q0, 0.0, 0, kin.ee_position, kin.ee_rotation)
    settings = QPSettings(solver="daqp", rows=DistanceRows("linearized", 0.01, 0.035))
    qp = build_qp(ctx, settings, paper_scenario.pairs.names)
    # gaps at the start: 28.0 mm (upper arm), 37.7 mm (forearm): only the first is inside 35 mm
    assert qp.row_names == ("upper_arm-sphere",)
    G, lower, h = inequalities(qp.layout)
    np.testing.assert_allclose(G, -ctx.pairs.gap_gradient[:1])
    np.testing.assert_allclose(h, (ctx.pairs.gap[:1] - 0.01) / ctx.dt)
    assert np.all(lower <= -UNBOUNDED)  # one-sided
    # the D-H robot has no limits: with distance rows its joints get the stated default speed limit ...
    np.testing.assert_array_equal(bounds(qp.layout)[1], np.full(7, 10.0))
    np.testing.assert_array_equal(bounds(qp.layout)[0], np.full(7, -10.0))
    # ... and without it (or without rows) no box at all: no inf rows
    bare = build_qp(ctx, replace(settings, default_speed_limit=0.0), paper_scenario.pairs.names)
    assert bounds(bare.layout) is None
    no_rows = build_qp(ctx, replace(settings, rows=DistanceRows()), paper_scenario.pairs.names)
    assert bounds(no_rows.layout) is None
    assert np.all(np.isfinite(qp.layout.H)) and np.all(np.isfinite(h))
    problem = to_problem(qp.layout)  # what every back end but daqp is given
    np.testing.assert_array_equal(problem.G, G)
    np.testing.assert_array_equal(problem.h, h)
    np.testing.assert_array_equal(problem.A, ctx.kin.J)
    np.testing.assert_array_equal(problem.lb, np.full(7, -10.0))


def test_unknown_solver():
    with pytest.raises(SolverError, match=r"QP solver 'cplex' is not installed; installed: \['clarabel', "):
        check_solver("cplex")


def test_unknown_solver_in_config(tmp_path, capsys):
    data = yaml.safe_load((CONFIGS / "paper_simulation.yaml").read_text())
    data["controllers"].append({"name": "qp", "mode": "qp", "k": 1.0, "solver": "cplex"})
    config = tmp_path / "bad.yaml"
    config.write_text(yaml.safe_dump(data))
    assert main(["run", str(config)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {config}: controllers[2].solver: QP solver 'cplex' is not installed; installed: [")


@pytest.mark.parametrize("units,scale", [("mm", 1e-3), ("m", 1.0)])
def test_distance_row_defaults_are_the_same_length_in_either_unit(tmp_path, capsys, units, scale):
    """Left out, influence_distance is 0.1 m and xi 0.05 m/s, in a metre file as in a millimetre one (100 m before)."""
    from geoavoid.config import build_controllers

    data = yaml.safe_load((CONFIGS / "paper_simulation.yaml").read_text())
    if units == "m":  # a metre config
        data = yaml.safe_load((CONFIGS / "talos_bimanual.yaml").read_text())
    data["controllers"] = [{"name": "qp", "mode": "qp", "k": 1.0, "distance_rows": {"form": "damper"}}]
    path = tmp_path / "rows.yaml"
    path.write_text(yaml.safe_dump(data))
    cfg = load_config(path)
    rows = build_controllers(cfg, path)[0].settings.rows
    assert (rows.influence_distance, rows.xi, rows.safe_distance) == (0.1, 0.05, 0.0)
    # A safe distance beyond the default influence distance is refused, naming the key and the default.
    data["controllers"][0]["distance_rows"]["safe_distance"] = 0.2 / scale
    path.write_text(yaml.safe_dump(data))
    assert main(["run", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}: controllers[0].distance_rows: expected influence_distance > safe_distance" in err
    assert "default is 0.1 m" in err
