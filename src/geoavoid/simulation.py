r"""The kinematic loop: explicit Euler through ``pinocchio.integrate``.

.. math:: q_{k+1} = q_k \oplus \dot q_k\, \Delta t

Samples are taken at :math:`t_k = k \Delta t`, k = 0..N, with N = duration/dt:
each row holds the state at :math:`t_k` and the joint velocity commanded
there (the last row's velocity is computed but not integrated).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pinocchio as pin

from ._compiled import HAVE_NUMBA
from .controllers.base import ControlContext, Controller, StepResult
from .controllers.qp import has_acceleration_limits
from .exceptions import NoSolutionFound
from .fused import FusedResult, FusedStep
from .fused_stack import FusedStackResult, FusedStackStep
from .results import SimulationResult, StepLog
from .scenario import Scenario
from .step_paths import capabilities

logger = logging.getLogger(__name__)


def evaluate(
    scenario: Scenario,
    q: np.ndarray,
    t: float = 0.0,
    step: int = 0,
    p0: np.ndarray | None = None,
    R0: np.ndarray | None = None,
    xdot: np.ndarray | None = None,
) -> tuple[ControlContext, np.ndarray | None]:
    """The :class:`ControlContext` of one step at ``q``, and the task pose error.

    Args:
        scenario: The scenario (robot, obstacles, task, potential, dt).
        q: Configuration, shape (nq,) [rad].
        t: Time [s] of the step (for the desired pose).
        step: Index of the step.
        p0: Initial end-effector position [m]; default the current one (zero error).
        R0: Initial end-effector rotation; default the current one.
        xdot: Task twist to command [m/s, rad/s]; default the scenario task's command.

    Returns:
        ``(ctx, error)`` with ``error`` the pose error (6,) [m, rad] of the
        end-effector task; for a task stack ``error`` is None and ``ctx.stack``
        holds every task's error.
    """
    robot = scenario.robot
    kin = robot.kinematics(q)
    pairs = scenario.pairs.evaluate(kin, t)  # the obstacles at time t
    potential = scenario.potential.evaluate(pairs)
    if scenario.stack is not None:  # a task stack: every task reads the kinematics just computed
        stack = scenario.stack.evaluate(robot, q, t)
        ctx = ControlContext(
            step=step, t=t, dt=scenario.dt, q=q, kin=kin, pairs=pairs, potential=potential, xdot=np.zeros(0),
            q_min=robot.box_lower, q_max=robot.box_upper, qdot_max=robot.qdot_max, pair_names=scenario.pairs.names,
            stack=stack, q_box=robot.box_coordinates(q), qddot_max=robot.qddot_max,
        )  # fmt: skip
        return ctx, None
    task = scenario.task
    assert task is not None  # a scenario has a task or a stack
    if p0 is None or R0 is None:
        p_now, _ = task.desired_pose(t, np.zeros(3), np.eye(3))
        p0 = kin.ee_position - p_now
        R0 = pin.exp3(-task.velocity[3:] * t) @ kin.ee_rotation
    error = task.error(t, kin, p0, R0)
    ctx = ControlContext(
        step=step,
        t=t,
        dt=scenario.dt,
        q=q,
        kin=kin,
        pairs=pairs,
        potential=potential,
        xdot=task.command(t, error) if xdot is None else np.asarray(xdot, dtype=float),
        q_min=robot.box_lower,
        q_max=robot.box_upper,
        qdot_max=robot.qdot_max,
        pair_names=scenario.pairs.names,
        q_box=robot.box_coordinates(q),
        qddot_max=robot.qddot_max,
    )
    return ctx, error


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
        fast: The fused kernel of :mod:`geoavoid.fused` (of
            :mod:`geoavoid.fused_stack` for a task stack) where the controller
            allows it (controllers have their own ``fast`` flag for their
            linear algebra); False runs the plain path throughout. Both call
            the same compiled distance, potential and row routines.

    The wall time covers the loop alone: a first, untimed step compiles or
    loads the kernels (``compile_time``), and the ``progress`` callbacks are
    not counted.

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
    if stack is not None:
        stack.start(robot, q)
    kin0 = robot.kinematics(q)
    p0, R0 = kin0.ee_position.copy(), kin0.ee_rotation.copy()
    plan = capabilities(scenario, controller) if fast else None
    fused = FusedStep(scenario, controller, p0, R0) if plan and plan.compiled and stack is None else None
    stack_step = FusedStackStep(scenario, controller) if fast and stack is not None and HAVE_NUMBA else None
    fused_stack = stack_step if stack_step is not None and stack_step.fused else None
    compiled = fused or fused_stack
    python_reason = "fast=False: the Python path throughout" if plan is None else plan.reason
    context = stack_step.context if stack_step is not None else None  # a stack's QP: the compiled context
    # One untimed first step: numba compiles (or loads from its cache) the kernels
    # here, not inside the first controller's timed loop.
    start = time.perf_counter()
    if fused_stack is not None:
        fused_stack.step(q, 0.0)
    if (fused is None or fused.step(q, 0.0) is None) and fused_stack is None:
        ctx = context(q, 0.0, 0) if context is not None else evaluate(scenario, q, 0.0, 0, p0, R0)[0]
        try:
            controller.step(ctx)
        except NoSolutionFound:
            pass  # the timed loop meets it again and records it
    controller.reset()
    compile_time = time.perf_counter() - start
    progress_time = 0.0
    start = time.perf_counter()
    stopped = ""
    for k in range(n + 1):
        t = k * scenario.dt
        previous = log.qdot[k - 1] if k and accelerations else None  # the previous command (the robot starts at rest)
        step = fused.step(q, t, qdot_previous=previous) if fused is not None else None
        stacked = fused_stack.step(q, t, qdot_previous=previous) if fused_stack is not None else None
        result: StepResult | FusedResult | FusedStackResult
        if stacked is not None:  # the fused stack step: finite, with the fields of a StepResult
            result = stacked
            log.record_values(k, t, q, stacked.gap, stacked.centre, stacked.H, np.zeros(6), stacked)
            log.record_task_values(k, stacked.linear_error, stacked.angular_error, stacked.residual, stacked.level_met)
        elif step is not None:  # its qdot is finite; it has the fields of a StepResult
            result = step
            ee_pose = (step.ee_position, step.ee_rotation)
            log.record_values(k, t, q, step.gap, step.centre, step.H, step.error, step, ee_pose)
        else:  # the plain path, also for any step the fused kernel hands back
            log.python_reason[k] = compiled.handed_back if compiled is not None else python_reason
            if context is not None:
                ctx, error = context(q, t, k), None
            else:
                ctx, error = evaluate(scenario, q, t, k, p0, R0)
            if previous is not None:
                ctx = replace(ctx, qdot_previous=previous)
            try:
                result = controller.step(ctx)
            except NoSolutionFound as err:
                stopped = str(err)
                log.truncate(k)
                break
            if not np.all(np.isfinite(result.qdot)):
                # Never integrate or record a non-finite velocity: hold still and say so.
                logger.warning("%s: step %d: non-finite joint velocity; holding still", controller.name, k)
                result = replace(result, qdot=np.zeros(robot.nv), status="nonfinite", fallback="hold")
            log.record(k, t, ctx, error, result)
        log.exact_pairs[k] = scenario.pairs.exact_count[0]
        if k < n:
            q = pin.integrate(robot.model, q, result.qdot * scenario.dt)
        if progress is not None:
            tick = time.perf_counter()
            progress(k + 1, n + 1)  # samples done, of all samples
            progress_time += time.perf_counter() - tick  # not the controller's time
    task = scenario.task
    if task is not None:
        log.fill_errors(lambda t, p, R: task.pose_error(t, p, R, p0, R0))  # deferred ones, in the wall time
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
