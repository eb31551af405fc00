r"""The kinematic loop: explicit Euler through ``pinocchio.integrate``.

.. math:: q_{k+1} = q_k \oplus \dot q_k\, \Delta t

Samples are taken at :math:`t_k = k \Delta t`, k = 0..N, with N = duration/dt:
each row holds the state at :math:`t_k` and the joint velocity commanded
there (the last row's velocity is computed but not integrated).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pinocchio as pin

from ..controllers.base import Controller
from ..exceptions import NoSolutionFound
from ..limits.joint_box import has_acceleration_limits
from ..results import SimulationResult
from ..scenario import Scenario
from .step import Step, evaluate
from .step_log import StepLog

__all__ = ["evaluate", "simulate"]


def simulate(
    scenario: Scenario,
    controller: Controller,
    progress: Callable[[int, int], None] | None = None,
    fast: bool = True,
) -> SimulationResult:
    """Run ``controller`` on ``scenario`` and record every sample.

    Args:
        scenario: The scenario.
        controller: Any :class:`~geoavoid.controllers.base.Controller`.
        progress: Called as ``progress(samples_done, n_samples)`` after each sample.
        fast: The fused kernel of :mod:`geoavoid.engine.fused` (of
            :mod:`geoavoid.engine.fused_stack` for a task stack) where the controller
            allows it (controllers have their own ``fast`` flag for their
            linear algebra); False runs the plain path throughout. Both call
            the same compiled distance, potential and row routines.

    The wall time covers the loop alone: a first, untimed step compiles or
    loads the kernels (``compile_time``), the log's memory is touched when it
    is allocated (:class:`~geoavoid.engine.step_log.StepLog`), and the ``progress``
    callbacks are not counted.

    Returns:
        The :class:`~geoavoid.results.SimulationResult` of the run. When the
        controller raises :class:`~geoavoid.exceptions.NoSolutionFound` (a QP
        whose policy is ``stop``) the run ends there: the result holds the
        samples before that step and ``stopped`` says why.
    """
    robot = scenario.robot
    n = scenario.n_steps
    stack = scenario.stack
    log = StepLog(n + 1, robot.nq, robot.nv, scenario.pairs.names,
                  stack.names if stack else (), stack.priorities if stack else ())  # fmt: skip
    controller.reset()
    accelerations = has_acceleration_limits(robot.qddot_max)  # only then does a step read the previous command
    q = np.array(scenario.q0, dtype=float)
    step = Step(scenario, controller, fast)
    step.start(q)
    compile_time = step.warm_up(q)  # numba compiles or loads its kernels here, not in the timed loop
    progress_time = 0.0
    start = time.perf_counter()
    stopped = ""
    for k in range(n + 1):
        t = k * scenario.dt
        previous = log.qdot[k - 1] if k and accelerations else None  # the previous command (the robot starts at rest)
        try:
            record = step.take(q, t, k, previous, out=(log.gap[k], log.centre[k]))  # the pairs written in the log
        except NoSolutionFound as err:
            stopped = str(err)
            log.truncate(k)
            break
        log.record(k, t, q, record, pairs_written=True)
        log.exact_pairs[k] = scenario.pairs.exact_count[0]
        if k < n:
            q = pin.integrate(robot.model, q, record.qdot * scenario.dt)
        if progress is not None:
            tick = time.perf_counter()
            progress(k + 1, n + 1)  # samples done, of all samples
            progress_time += time.perf_counter() - tick  # not the controller's time
    if scenario.task is not None:
        log.fill_errors(step.pose_errors)  # deferred ones, in the wall time
    wall = time.perf_counter() - start - progress_time
    run = replace(log.finish(scenario.name, controller.name, controller.mode, wall, stopped), compile_time=compile_time,
                  velocity_names=robot.velocity_names, qdot_max=robot.qdot_max.copy(),
                  qddot_max=robot.qddot_max.copy(), dt=scenario.dt,
                  broad_phase_margin=scenario.pairs.margin)  # fmt: skip
    moving = scenario.pairs.moving
    if not moving:
        return run
    # Where the moving obstacles were at each sample (for the record; outside the timed loop).
    position = np.array([scenario.pairs.params_at(float(t))[0][list(moving), :3] for t in run.t]).reshape(
        len(run.t), len(moving), 3
    )
    names = tuple(scenario.obstacles[o].name for o in moving)
    return replace(run, moving_obstacles=names, obstacle_position=position)
