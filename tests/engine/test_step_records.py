"""A step's record owns its gaps on every path, or writes them where the caller says (a log's rows)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from geoavoid import FusedStackStep, FusedStep, Step
from geoavoid.controllers.gradient_projection import GradientProjection
from geoavoid.controllers.qp import DistanceRows, QPController, QPSettings

ROWS = DistanceRows("damper", 0.01, 0.1, 0.05)


def _walk(step, scenario, n=3, out=False):
    """``n`` records of ``step.take`` along the trajectory it commands, each with its gaps as taken then."""
    q, records, taken = scenario.q0.copy(), [], []
    for k in range(n):
        rows = (np.empty(scenario.pairs.n_pairs), np.empty(scenario.pairs.n_pairs)) if out else None
        record = step.take(q, k * scenario.dt * 20, k, out=rows)
        records.append(record)
        taken.append((record.gap.copy(), record.centre.copy()))
        if rows is not None:
            assert record.gap is rows[0] and record.centre is rows[1]
        q = pin.integrate(scenario.robot.model, q, record.qdot * scenario.dt * 20)
    return records, taken


def _ee_frame(scenario):
    robot = scenario.robot
    return robot.model.frames[robot.ee_frame_id].name


@pytest.mark.parametrize("solver", ["osqp", "daqp"])  # the Python path on the compiled context, the fused step
def test_a_record_keeps_its_gaps_after_the_next_step(paper_scenario, solver):
    """The Python path of a compiled plan read the compiled buffers: its records changed at the next step."""
    step = Step(paper_scenario, QPController("qp", QPSettings(solver=solver, k=1.0, rows=ROWS)))
    step.start(paper_scenario.q0)
    records, taken = _walk(step, paper_scenario)
    assert bool(records[0].python_reason) == (solver == "osqp")
    assert not np.array_equal(taken[0][0], taken[-1][0])  # the gaps moved along the walk
    for record, (gap, centre) in zip(records, taken, strict=True):
        np.testing.assert_array_equal(record.gap, gap)
        np.testing.assert_array_equal(record.centre, centre)


@pytest.mark.parametrize("solver", ["osqp", "daqp"])
def test_out_takes_the_records_gaps_and_changes_nothing_else(paper_scenario, solver):
    walks = []
    for out in (False, True):  # a controller each: osqp's is persistent (warm started)
        step = Step(paper_scenario, QPController("qp", QPSettings(solver=solver, k=1.0, rows=ROWS)))
        step.start(paper_scenario.q0)
        walks.append(_walk(step, paper_scenario, out=out))
    for a, b in zip(*(records for records, _ in walks), strict=True):
        np.testing.assert_array_equal(a.qdot, b.qdot)
        np.testing.assert_array_equal(a.gap, b.gap)
        np.testing.assert_array_equal(a.centre, b.centre)
    for record, (gap, _) in zip(*walks[1], strict=True):
        np.testing.assert_array_equal(record.gap, gap)  # the caller's rows, not overwritten by later steps


def test_the_fused_steps_write_into_out(paper_scenario):
    P = paper_scenario.pairs.n_pairs
    fused = FusedStep(paper_scenario, GradientProjection("gp", 1.0))
    copied = fused.step(paper_scenario.q0, 0.0)
    rows = (np.full(P, np.nan), np.full(P, np.nan))
    written = fused.step(paper_scenario.q0, 0.0, out=rows)
    assert written.gap is rows[0] and written.centre is rows[1]
    assert not np.shares_memory(copied.gap, fused.gap) and not np.shares_memory(written.gap, fused.gap)
    np.testing.assert_array_equal(written.gap, copied.gap)
    np.testing.assert_array_equal(written.centre, copied.centre)
    from dataclasses import replace

    from geoavoid.tasks import PositionTask, TaskStack, Trajectory

    stack = TaskStack([PositionTask("wrist", _ee_frame(paper_scenario), Trajectory(np.array([0.02, 0.0, 0.0])))])
    stacked = replace(paper_scenario, task=None, stack=stack)
    stack.start(stacked.robot, stacked.q0)
    fused_stack = FusedStackStep(stacked, GradientProjection("gp", 1.0))
    copied = fused_stack.step(stacked.q0, 0.0)
    written = fused_stack.step(stacked.q0, 0.0, out=(np.empty(P), np.empty(P)))
    assert copied is not None and written is not None
    np.testing.assert_array_equal(written.gap, copied.gap)
    assert not np.shares_memory(written.gap, fused_stack.gap)
