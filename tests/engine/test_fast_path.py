"""The fast path (lean sphere distances, one-solve pseudo-inverse, native daqp) and the
plain path (general kernels, SVD, qpsolvers) give the same trajectories to 1e-10.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import CONFIGS

from geoavoid import DistanceRows, GradientProjection, MinimumNorm, QPController, QPSettings, simulate
from geoavoid.controllers.linalg import Damping

ROWS = DistanceRows("damper", 0.01, 0.1, 0.05)


@pytest.fixture
def handed_back(monkeypatch):
    """The times of the steps the fused kernel hands back to the plain path (a silent fallback
    would otherwise let these tests compare the plain path with itself).
    """
    from geoavoid.engine.fused import FusedStep

    times: list[float] = []
    original = FusedStep.step

    def counting(self, q, t, **kwargs):
        out = original(self, q, t, **kwargs)
        if out is None:
            times.append(t)
        return out

    monkeypatch.setattr(FusedStep, "step", counting)
    return times


def _pairs():
    return [
        (MinimumNorm("mn", fast=True), MinimumNorm("mn", fast=False)),
        (GradientProjection("gp", 1.0, fast=True), GradientProjection("gp", 1.0, fast=False)),
        (GradientProjection("gp", 1.0, Damping("adaptive", 0.05, 0.2), fast=True),
         GradientProjection("gp", 1.0, Damping("adaptive", 0.05, 0.2), fast=False)),
        (QPController("qp", QPSettings(solver="daqp", k=1.0, fast=True)),
         QPController("qp", QPSettings(solver="daqp", k=1.0, fast=False))),
        (QPController("qp", QPSettings(solver="daqp", k=0.001, rows=ROWS, fast=True)),
         QPController("qp", QPSettings(solver="daqp", k=0.001, rows=ROWS, fast=False))),
    ]


@pytest.mark.parametrize("fixture", ["paper_scenario", "paper_experiment_scenario"])
@pytest.mark.parametrize("index", range(5), ids=["minimum_norm", "gradient_projection", "gp_adaptive", "qp", "qp_rows"])
def test_fast_and_plain_paths_agree(request, fixture, index, handed_back):
    scenario = request.getfixturevalue(fixture)
    fast, plain = _pairs()[index]
    a = simulate(scenario, fast, fast=True)
    b = simulate(scenario, plain, fast=False)
    assert handed_back == []
    assert np.abs(a.q - b.q).max() < 1e-10
    assert np.abs(a.gap - b.gap).max() < 1e-10
    np.testing.assert_allclose(a.sigma_min, b.sigma_min, rtol=1e-8, atol=1e-12)
    assert list(a.status) == list(b.status)


def test_fused_step_takes_a_centre_on_the_axis(paper_scenario):
    """A sphere centre on a link axis: one compiled routine picks the normal, so the fused step takes the step."""
    from geoavoid import FusedStep, evaluate
    from geoavoid.geometry import Sphere
    from geoavoid.scenario import Scenario

    kin = paper_scenario.robot.kinematics(paper_scenario.q0)
    centre = 0.5 * (kin.segment_start[1] + kin.segment_end[1])
    scenario = Scenario("axis", paper_scenario.robot, (Sphere("s", centre, 0.05),), paper_scenario.q0,
                        paper_scenario.task, replace(paper_scenario.potential, weights=np.ones(2)), 0.005, 0.05)
    ctx, _ = evaluate(scenario, scenario.q0)
    n = ctx.pairs.gap_proximity.normal[1]
    u = kin.segment_end[1] - kin.segment_start[1]
    assert np.linalg.norm(n) == pytest.approx(1.0) and abs(n @ u) < 1e-12 * np.linalg.norm(u)
    assert ctx.pairs.gap[1] == pytest.approx(-0.05 - scenario.robot.links[1].radius, abs=1e-15)
    gp = GradientProjection("gp", 1.0)
    fused = FusedStep(scenario, gp).step(scenario.q0, 0.0, xdot=ctx.xdot)
    assert fused is not None
    np.testing.assert_allclose(fused.qdot, gp.step(ctx).qdot, atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("fixture", ["paper_scenario", "paper_experiment_scenario"])
def test_persistent_osqp_agrees_with_osqp_through_qpsolvers(request, fixture):
    """The persistent OSQP (setup once per shape, update after) solves the same QPs."""
    scenario = request.getfixturevalue(fixture)
    settings = {"eps_abs": 1e-9, "eps_rel": 1e-9, "polish": True, "max_iter": 100000}
    # influence 30 mm: rows come and go, so the solver is set up again on each change
    rows = DistanceRows("damper", 0.01, 0.03, 0.05)
    fast = QPController("qp", QPSettings(solver="osqp", solver_settings=settings, k=0.001, rows=rows, fast=True))
    plain = QPController("qp", QPSettings(solver="osqp", solver_settings=settings, k=0.001, rows=rows, fast=False))
    a = simulate(scenario, fast)
    b = simulate(scenario, plain)
    assert set(a.status) == {"ok"} and list(a.status) == list(b.status)
    assert fast.solver_setups >= 2 and fast.solver_setups < a.steps // 10 and plain.solver_setups is None  # update()
    assert np.abs(a.q - b.q).max() < 1e-8


def test_fused_kernel_is_used_where_it_applies(paper_scenario):
    from geoavoid.engine.capabilities import capabilities

    def eligible(scenario, controller):
        return capabilities(scenario, controller).compiled
    from geoavoid.geometry import Cylinder
    from geoavoid.scenario import Scenario

    assert eligible(paper_scenario, GradientProjection("gp", 1.0))
    assert eligible(paper_scenario, QPController("qp", QPSettings(solver="daqp", k=1.0, rows=ROWS)))
    assert not eligible(paper_scenario, GradientProjection("gp", 1.0, fast=False))
    assert not eligible(paper_scenario, QPController("qp", QPSettings(solver="osqp", k=1.0)))
    assert not eligible(paper_scenario, QPController("qp", QPSettings(solver="daqp", k=1.0, task="relaxed")))
    cylinder = Scenario("c", paper_scenario.robot, (Cylinder("c", [0, 0, 0], [0, 0, 1], 0.1),), paper_scenario.q0,
                        paper_scenario.task, replace(paper_scenario.potential, weights=np.ones(2)), 0.005, 0.1)
    assert eligible(cylinder, GradientProjection("gp", 1.0))  # cylinders too
    no_pairs = Scenario("none", paper_scenario.robot, (), paper_scenario.q0, paper_scenario.task,
                        replace(paper_scenario.potential, weights=np.ones(0)), 0.005, 0.1)
    assert eligible(no_pairs, GradientProjection("gp", 1.0))  # no pair: the kernel loops over none


@pytest.mark.parametrize(
    "variant", ["centre_threshold", "feedback_and_moving_target", "speed_limits", "position_limits"]
)
def test_fused_and_plain_agree_on_variants(paper_scenario, variant, handed_back):
    scenario = paper_scenario
    robot = scenario.robot
    if variant == "centre_threshold":
        scenario = replace(scenario, potential=replace(scenario.potential, threshold_on="centre", threshold=0.4))
    elif variant == "feedback_and_moving_target":
        task = replace(scenario.task, feedback_gain=10.0, amplitude=np.array([0.03, 0.0, 0.02]), frequency=0.5)
        scenario = replace(scenario, task=task)
    elif variant == "speed_limits":
        scenario = replace(scenario, robot=robot.with_limits(velocity=np.full(7, 0.3)))  # the QP's box binds
    else:  # joint 2 within 0.04 rad of its start: the position part of the box binds (332 of 401 steps)
        lower, upper = robot.q_min.copy(), robot.q_max.copy()
        lower[1], upper[1] = scenario.q0[1] - 0.04, scenario.q0[1] + 0.04
        scenario = replace(scenario, robot=robot.with_limits(lower, upper, np.full(7, 2.0)))
    # With a joint at its limit the task leaves no room for a distance row: no rows there.
    rows = DistanceRows() if variant == "position_limits" else ROWS
    for make in (
        lambda fast: GradientProjection("gp", 1.0, Damping("adaptive", 0.05, 0.2), fast=fast),
        lambda fast: QPController("qp", QPSettings(solver="daqp", k=0.01, rows=rows, fast=fast)),
    ):
        a = simulate(scenario, make(True), fast=True)
        b = simulate(scenario, make(False), fast=False)
        assert handed_back == []
        assert np.abs(a.q - b.q).max() < 1e-10
        assert np.abs(a.H - b.H).max() < 1e-10
        assert np.abs(a.ee_position_error - b.ee_position_error).max() < 1e-10
        assert list(a.status) == list(b.status) and list(a.active_pairs) == list(b.active_pairs)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["cylinder_vertical", "cylinder_tilted", "panda_obstacles"])
def test_fused_and_plain_agree_with_cylinders(name, handed_back):
    """Capsule-cylinder pairs in the kernel (Brent's method compiled from the plain path's source), every
    controller of the config, on the gap and on the centre threshold; the Panda mixes spheres and a column
    and has joint limits (needs the robots extra).
    """
    from geoavoid.config import build_controllers, build_scenario, load_config
    from geoavoid.exceptions import ModelError
    from geoavoid.model import example_robot_data_dir

    if name == "panda_obstacles":
        try:
            example_robot_data_dir()
        except ModelError:
            pytest.skip("example-robot-data not installed (pip install 'geoavoid[robots]')")
    path = CONFIGS / f"{name}.yaml"
    config = load_config(path)
    base = build_scenario(config, path)
    scenarios = [base, replace(base, potential=replace(base.potential, threshold_on="centre",
                                                       threshold=base.potential.threshold + 0.05))]
    compared = 0
    for scenario in scenarios:
        for fast, plain in zip(build_controllers(config), build_controllers(config), strict=True):
            plain.fast = False
            if isinstance(plain, QPController):
                plain.settings = replace(plain.settings, fast=False)
            a = simulate(scenario, fast, fast=True)
            b = simulate(scenario, plain, fast=False)
            assert handed_back == [], (fast.name, handed_back[:3])
            assert np.abs(a.q - b.q).max() < 1e-10, fast.name
            assert np.abs(a.gap - b.gap).max() < 1e-10 and np.abs(a.centre - b.centre).max() < 1e-10
            assert list(a.status) == list(b.status) and list(a.active_pairs) == list(b.active_pairs)
            compared += 1
    assert compared == 2 * len(build_controllers(config)) >= 4


def test_fused_step_in_your_own_loop(paper_scenario):
    """FusedStep(scenario, controller).step(q, t, xdot): the controller's step at your q and twist, fused."""
    from geoavoid import FusedStep, evaluate

    rng = np.random.default_rng(3)
    for controller in (
        GradientProjection("gp", 1.0),
        QPController("qp", QPSettings(solver="daqp", k=0.01, rows=ROWS)),
    ):
        fused = FusedStep(paper_scenario, controller)
        for _ in range(20):
            q = paper_scenario.q0 + rng.uniform(-0.2, 0.2, paper_scenario.robot.nq)
            xdot = rng.uniform(-0.05, 0.05, 6)
            got = fused.step(q, 0.0, xdot)
            ctx, _ = evaluate(paper_scenario, q, xdot=xdot)
            expected = controller.step(ctx)
            assert got is not None and got.error is None
            np.testing.assert_allclose(got.qdot, expected.qdot, rtol=0, atol=1e-10)
            np.testing.assert_allclose(got.gap, ctx.pairs.gap, rtol=0, atol=1e-14)
            assert got.active_rows == expected.active_rows


def test_fused_step_refuses_what_it_cannot_run(paper_scenario):
    from geoavoid import FusedStep

    with pytest.raises(ValueError, match="the fused step does not apply"):
        FusedStep(paper_scenario, QPController("qp", QPSettings(solver="osqp", k=1.0)))


def test_fused_step_says_why_it_does_not_apply(paper_scenario):
    from geoavoid import FusedStep
    from geoavoid.engine.capabilities import capabilities

    def why_not(scenario, controller):
        return capabilities(scenario, controller).reason

    cases = {
        QPController("qp", QPSettings(solver="osqp", k=1.0)): "uses solver 'osqp'; the fused QP runs daqp only",
        QPController("qp", QPSettings(solver="daqp", k=1.0, task="relaxed")): "has a relaxed task",
        QPController("qp", QPSettings(solver="daqp", k=1.0, warm_start=True)): "warm-starts",
        GradientProjection("gp", 1.0, fast=False): "has fast=False",
    }
    for controller, reason in cases.items():
        assert reason in why_not(paper_scenario, controller)
        with pytest.raises(ValueError, match=f"the fused step does not apply on paper_simulation: .*{reason}"):
            FusedStep(paper_scenario, controller)
    assert why_not(paper_scenario, GradientProjection("gp", 1.0)) == ""


def test_the_fused_qp_merges_repeated_rows_as_the_plain_path_does(paper_scenario):
    """A ball link at the elbow, of the upper arm's radius, and a sphere beyond the elbow on the upper arm's axis:
    both pairs give the same distance row. The fused QP merges it as the plain path does (before, it sent both: a
    degenerate set, which daqp may call infeasible) and takes the plain path's step."""
    from geoavoid import FusedStep, QPController, QPSettings, evaluate
    from geoavoid.controllers.qp_problem import distance_rows
    from geoavoid.limits.distance_rows import DistanceRows
    from geoavoid.geometry import Sphere
    from geoavoid.model import LinkSpec, Robot
    from geoavoid.scenario import Scenario

    base = paper_scenario.robot
    robot = Robot(base.model, [*base.links, LinkSpec("elbow", "frame_3", "frame_3", base.links[0].radius)],
                  base.end_effector, base.home)  # fmt: skip
    kin = robot.kinematics(paper_scenario.q0)
    a, b = kin.segment_start[0], kin.segment_end[0]
    centre = b + (b - a) / np.linalg.norm(b - a) * (0.04 + 0.05 + 0.05)  # 50 mm beyond the elbow, on the axis
    scenario = Scenario("repeated", robot, (Sphere("s", centre, 0.05),), paper_scenario.q0, paper_scenario.task,
                        replace(paper_scenario.potential, weights=np.ones(3)), 0.005, 0.05)  # fmt: skip
    settings = QPSettings(solver="daqp", k=1.0, rows=DistanceRows("linearized", 0.005, 0.1))
    ctx, _ = evaluate(scenario, scenario.q0)
    G, h, pairs, row_pairs = distance_rows(ctx, settings.rows, scenario.pairs.names)
    assert "elbow-s" in pairs and "elbow-s" not in row_pairs  # merged into the upper arm's row (the same row)
    assert len(row_pairs) < len(pairs)
    qp = QPController("qp", settings)
    fused = FusedStep(scenario, qp).step(scenario.q0, 0.0, xdot=ctx.xdot)
    assert fused is not None and fused.active_rows == pairs
    np.testing.assert_allclose(fused.qdot, qp.step(ctx).qdot, atol=1e-9)


def test_the_fused_qp_relaxes_compiled_as_the_python_path_does(paper_scenario, monkeypatch):
    """Linearized rows 60 mm out and 1 rad/s speed limits make the hard QP infeasible in some samples. Where the QP
    with the task slack solves, the fused step takes on_failure's relax compiled (status relaxed, the first solve's
    daqp exit as the reason); where it does not, the Python path takes the rest of the policy. Bit for bit the run
    of the Python path (every step handed back), statuses, reasons, iterations and slack included."""
    from geoavoid.controllers.qp import DistanceRows, QPController, QPSettings
    from geoavoid.engine.fused import FusedStep

    controller = QPController("qp", QPSettings(k=1.0, rows=DistanceRows("linearized", 0.06, 0.12),
                                               default_speed_limit=1.0))  # fmt: skip
    compiled = simulate(paper_scenario, controller)
    with monkeypatch.context() as patch:  # every step on the Python path, with the same compiled routines
        patch.setattr(FusedStep, "step", lambda self, q, t, **kw: setattr(self, "handed_back", "refused") or None)
        python = simulate(paper_scenario, controller)
    relaxed = compiled.status == "relaxed"
    assert relaxed.sum() >= 1 and set(compiled.python_reason[relaxed]) == {""}  # relax ran compiled
    assert set(compiled.reason[relaxed]) <= {"infeasible (daqp exit flag -1)"}, set(compiled.reason[relaxed])
    assert np.abs(compiled.q - python.q).max() == 0.0
    for column in ("status", "fallback", "reason", "iterations", "slack_norm", "active_pairs"):
        assert list(getattr(compiled, column)) == list(getattr(python, column)), column
