"""Which path each step took, and why: capabilities() for task and stack, per-sample reasons, summary counts."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import CONFIGS

from geoavoid import capabilities, simulate
from geoavoid.config import build_controllers, load_config, load_scenario
from geoavoid.controllers.gradient_projection import GradientProjection
from geoavoid.controllers.qp import DistanceRows, QPController, QPSettings
from geoavoid.engine.capabilities import HANDED_BACK
from geoavoid.geometry import Sphere
from geoavoid.scenario import Scenario


def test_a_compiled_run_says_every_sample_ran_compiled(paper_scenario):
    run = simulate(replace(paper_scenario, duration=0.2), GradientProjection("gp", 1.0))
    assert capabilities(paper_scenario, GradientProjection("gp", 1.0)) == (True, "fused", "")
    assert run.summary()["step_path"] == {"compiled_samples": len(run.t), "python_samples": 0, "python_reasons": {}}
    assert set(run.python_reason) == {""}


def test_a_python_run_says_why_in_every_sample(paper_scenario):
    scenario = replace(paper_scenario, duration=0.2)
    qp = QPController("qp", QPSettings(solver="osqp", k=1.0))
    plan = capabilities(scenario, qp)
    assert not plan.compiled and "uses solver 'osqp'; the fused QP runs daqp only" in plan.reason
    run = simulate(scenario, qp)
    n = len(run.t)
    assert run.summary()["step_path"] == {"compiled_samples": 0, "python_samples": n, "python_reasons": {plan.reason: n}}
    off = simulate(scenario, GradientProjection("gp", 1.0), fast=False).summary()["step_path"]
    assert off["python_reasons"] == {"fast=False: the Python path throughout": n}
    header = run.timeseries_csv().splitlines()[0].split(",")
    assert header[-1] == "python_path" and plan.reason.split(",")[0] in run.timeseries_csv().splitlines()[1]


def test_each_step_handed_back_is_counted_with_its_reason(paper_scenario):
    """The sphere over the elbow on a robot limited to 1 rad/s: rows and box have no common solution in the first
    samples, daqp's C entry reports it (relaxing the task does not help), and those steps (only those) take the rest
    of the failure policy on the Python path."""
    base = replace(paper_scenario, robot=paper_scenario.robot.with_limits(velocity=np.full(7, 1.0)))
    kin = base.robot.kinematics(base.q0)
    sphere = Sphere("sphere", kin.segment_end[0] + [0.0, 0.0, 0.05], 0.1)
    scenario = Scenario(base.name, base.robot, (sphere,), base.q0, base.task,
                        replace(base.potential, weights=np.ones(len(base.robot.links))), base.dt, 0.5)  # fmt: skip
    qp = QPController("qp", QPSettings(solver="daqp", k=1.0, rows=DistanceRows("linearized", 0.01, 0.1)))
    assert capabilities(scenario, qp).compiled
    run = simulate(scenario, qp)
    handed = run.python_reason != ""
    assert handed.any() and not handed.all()
    assert set(run.python_reason[handed]) == {HANDED_BACK[1]}
    # the rest of the policy ran on exactly those (least violation); relax runs compiled
    assert np.array_equal(handed, ~np.isin(run.status, ["ok", "relaxed"]))
    assert (run.status == "least_violation").sum() > 10
    path = run.summary()["step_path"]
    assert path["python_samples"] == int(handed.sum()) and path["compiled_samples"] == int((~handed).sum())


def test_a_stack_and_an_acceleration_box_are_answered_by_the_same_function():
    scenario = replace(load_scenario(CONFIGS / "talos_bimanual.yaml"), duration=0.05)
    controllers = build_controllers(load_config(CONFIGS / "talos_bimanual.yaml"))
    for controller in controllers:
        plan = capabilities(scenario, controller)
        assert plan.kernel == "fused_stack"
        run = simulate(scenario, controller)
        path = run.summary()["step_path"]
        if plan.compiled:
            assert path["python_samples"] == 0, (controller.name, path)
        else:
            assert path["python_reasons"] == {plan.reason: len(run.t)}
    moving = load_scenario(CONFIGS / "panda_moving_spheres.yaml")  # Franka's acceleration limits
    damper = next(c for c in build_controllers(load_config(CONFIGS / "panda_moving_spheres.yaml"))
                  if c.name == "qp_damper")  # fmt: skip
    plan = capabilities(moving, damper)
    assert plan.compiled and plan.reason == ""  # the compiled cascade has the acceleration box


@pytest.mark.slow
def test_the_compiled_cascade_with_acceleration_limits_is_the_python_cascade():
    """Franka's acceleration limits on the moving-spheres stack: every sample compiled, the Python path's trajectory."""
    moving = load_scenario(CONFIGS / "panda_moving_spheres.yaml")
    assert np.any(moving.robot.qddot_max < 1e6)
    damper = next(c for c in build_controllers(load_config(CONFIGS / "panda_moving_spheres.yaml"))
                  if c.name == "qp_damper")  # fmt: skip
    fast, plain = simulate(moving, damper), simulate(moving, damper, fast=False)
    assert fast.summary()["step_path"] == {"compiled_samples": len(fast.t), "python_samples": 0, "python_reasons": {}}
    assert len(fast.t) == len(plain.t) and set(fast.status) == set(plain.status) == {"ok"}
    np.testing.assert_allclose(fast.q, plain.q, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fast.qdot, plain.qdot, rtol=0, atol=1e-8)
    ratio = np.abs(fast.qddot) / moving.robot.qddot_max
    assert 0.99 < ratio.max() <= 1 + 1e-8  # the box binds, and holds to daqp's tolerance (measured: 1 + 1.3e-9)
