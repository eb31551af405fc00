r"""One closed-loop step, whichever path takes it: :class:`Step` composes the compiled and the Python path.

For each sample :meth:`Step.take` asks the fused kernel of the controller's
plan (:class:`~geoavoid.engine.fused.FusedStep` for ``task:``,
:class:`~geoavoid.engine.fused_stack.FusedStackStep` for a task stack); a plan that
does not run compiled, or a step the kernel hands back (with its reason),
runs on the Python path: the :class:`~geoavoid.controllers.base.ControlContext`
from the same compiled routines called one at a time
(:meth:`~geoavoid.engine.fused.CompiledScene.context`; :func:`evaluate`, which reads
every frame's Jacobian from Pinocchio, with ``fast=False``) and the
controller's ``step``. Either way the sample is one :class:`~geoavoid.engine.record.StepRecord`,
with ``python_reason`` saying why the Python path took it.
"""

from __future__ import annotations

import logging
import time
from dataclasses import replace

import numpy as np
import pinocchio as pin

from .._compiled import HAVE_NUMBA
from ..controllers.base import ControlContext, Controller
from ..exceptions import NoSolutionFound
from ..scenario import Scenario
from .capabilities import capabilities, check_margin
from .fused import CompiledScene, FusedStep
from .fused_stack import FusedStackStep
from .record import StepRecord, from_result, own_pairs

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
    potential = scenario.potential.evaluate(pairs, scenario.pair_weights)
    common = {"step": step, "t": t, "dt": scenario.dt, "q": q, "kin": kin, "pairs": pairs, "potential": potential,
              "q_min": robot.box_lower, "q_max": robot.box_upper, "qdot_max": robot.qdot_max,
              "pair_names": scenario.pairs.names, "q_box": robot.box_coordinates(q),
              "qddot_max": robot.qddot_max}  # fmt: skip
    if scenario.stack is not None:  # a task stack: every task reads the kinematics just computed
        return ControlContext(xdot=np.zeros(0), stack=scenario.stack.evaluate(robot, q, t), **common), None
    task = scenario.task
    assert task is not None  # a scenario has a task or a stack
    if p0 is None or R0 is None:
        p_now, _ = task.desired_pose(t, np.zeros(3), np.eye(3))
        p0 = kin.ee_position - p_now
        R0 = pin.exp3(-task.velocity[3:] * t) @ kin.ee_rotation
    error = task.error(t, kin, p0, R0)
    xdot = task.command(t, error) if xdot is None else np.asarray(xdot, dtype=float)
    return ControlContext(xdot=xdot, **common), error


class Step:
    """The closed-loop step of ``controller`` on ``scenario``: compiled where its plan allows, else on the Python path.

    Args:
        scenario: The scenario.
        controller: Any :class:`~geoavoid.controllers.base.Controller`.
        fast: False runs the Python path throughout.

    Raises:
        ModelError: If the scenario's broad phase margin is below the controller's influence distance.

    Call :meth:`start` with the initial configuration first (it fixes the
    task's initial pose and resolves the stack's frames).
    """

    def __init__(self, scenario: Scenario, controller: Controller, fast: bool = True) -> None:
        check_margin(scenario, controller)
        self.scenario, self.controller = scenario, controller
        self.plan = capabilities(scenario, controller) if fast else None
        #: Why the Python path takes the steps the plan does not run compiled.
        self.python_reason = "fast=False: the Python path throughout" if self.plan is None else self.plan.reason
        self._fused: FusedStep | FusedStackStep | None = None
        self._context = None  # the Python path of a fast plan: the compiled context (evaluate's values)
        self.p0 = self.R0 = None

    def start(self, q0: np.ndarray) -> None:
        """Set up at the initial configuration ``q0`` [rad] (the task's desired pose starts at its pose there)."""
        scenario = self.scenario
        if scenario.stack is not None:
            scenario.stack.start(scenario.robot, q0)
        kin0 = scenario.robot.kinematics(q0)
        self.p0, self.R0 = kin0.ee_position.copy(), kin0.ee_rotation.copy()
        if self.plan is None:
            return
        if not HAVE_NUMBA:
            return
        if scenario.stack is None and self.plan.compiled:
            self._fused = FusedStep(scenario, self.controller, self.p0, self.R0)
            self._context = self._fused.context
        elif scenario.stack is None:
            self._context = CompiledScene(scenario, self.controller, self.p0, self.R0).context
        else:
            stack_step = FusedStackStep(scenario, self.controller)
            self._context = stack_step.context
            self._fused = stack_step if stack_step.fused else None

    def warm_up(self, q: np.ndarray) -> float:
        """One untimed step at ``q``: numba compiles (or loads from its cache) the kernels here; its wall time [s].

        The controller is reset afterwards, so the run starts from the same state.
        """
        start = time.perf_counter()
        if self._fused is None or self._fused.step(q, 0.0) is None:
            try:
                self.controller.step(self._python_context(q, 0.0, 0, None)[0])
            except NoSolutionFound:
                pass  # the timed loop meets it again and records it
        self.controller.reset()
        return time.perf_counter() - start

    def take(self, q: np.ndarray, t: float, k: int, qdot_previous: np.ndarray | None = None,
             out: tuple[np.ndarray, np.ndarray] | None = None) -> StepRecord:
        """The record of step ``k`` at ``q``, time ``t`` [s]; ``qdot_previous`` the previous command [rad/s] or None.

        A velocity that is not finite is never returned: the step holds still
        (status ``nonfinite``) and says so in the log. The record's gaps and
        centre distances are arrays of its own on every path, or ``out``
        ((gap, centre) arrays (P,) of the caller's, such as a log's rows),
        written in place.

        Raises:
            NoSolutionFound: From the controller (a QP whose policy is ``stop``).
        """
        if self._fused is not None:
            record = self._fused.step(q, t, qdot_previous=qdot_previous, out=out)
            if record is not None:
                return record
            reason = self._fused.handed_back
        else:
            reason = self.python_reason
        ctx, error = self._python_context(q, t, k, qdot_previous)
        result = self.controller.step(ctx)
        if not np.all(np.isfinite(result.qdot)):
            logger.warning("%s: step %d: non-finite joint velocity; holding still", self.controller.name, k)
            result = replace(result, qdot=np.zeros(self.scenario.robot.nv), status="nonfinite", fallback="hold")
        record = from_result(ctx, result, error, reason)
        if out is None and self._context is None:  # evaluate's arrays: the record's own already
            return record
        gap, centre = own_pairs(record.gap, record.centre, out)  # not the compiled context's buffers
        return record._replace(gap=gap, centre=centre)

    def pose_errors(self, t: np.ndarray, p: np.ndarray, R: np.ndarray) -> np.ndarray:
        """The pose errors (N, 6) [m, rad] of ``task:`` at times ``t`` (N,) [s] of poses (p, R): deferred records."""
        task = self.scenario.task
        assert task is not None and self.p0 is not None
        return task.pose_errors(t, p, R, self.p0, self.R0)

    def _python_context(self, q, t, k, qdot_previous):  # noqa: ANN001, ANN202
        """The Python path's context (with the previous command, where the step reads it) and the pose error."""
        if self._context is not None:  # the compiled routines one at a time: the values of the compiled step
            ctx, error = self._context(q, t, k)
        else:
            ctx, error = evaluate(self.scenario, q, t, k, self.p0, self.R0)
        return (ctx if qdot_previous is None else replace(ctx, qdot_previous=qdot_previous)), error
