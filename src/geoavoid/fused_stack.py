r"""The fused step of a task stack for min-norm and gradient projection.

:class:`FusedStackStep` does what :func:`~geoavoid.simulation.evaluate` and
the controller's ``step`` do for a ``tasks:`` scenario, in one compiled call
after the Pinocchio calls: the pair distances and gradients and eq. 16 (the
routines of :mod:`geoavoid.fused`), the recursive null-space scheme
(:func:`~geoavoid.controllers.null_space.stacked_null_space`, the routine the
plain path calls), and every task's residual, error norms and level met. Only
the Pinocchio calls, each task's rows (:meth:`~geoavoid.tasks.Task.fill`),
the obstacle poses and the integration stay in Python.

The QP cascade has no fused kernel (its QPs go through
:func:`geoavoid.solvers.solve`), but :meth:`FusedStackStep.context` gives it
the same compiled kinematics, distances and potential: the
:class:`~geoavoid.controllers.base.ControlContext` of
:func:`~geoavoid.simulation.evaluate`, faster.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from ._compiled import HAVE_NUMBA, njit
from .collision import PairDistances
from .controllers.base import ControlContext, Controller, FusedPlan
from .controllers.null_space import stacked_null_space
from .fused import _all_finite, _distances_and_potential
from .potential import PotentialValue
from .robot import KinematicState
from .scenario import Scenario
from .tasks.stack import MET_ABS, MET_REL


@njit
def _stack_kernel(P, JP, scene, lam, use_centre, J, x, error, level_rows, task_rows, row_weight, row_linear, k,
                  damping, gap, centre, grad, centre_grad, witness, ff):  # fmt: skip  # pragma: no cover - compiled
    """Distances, eq. 16, the scheme, and per task (in stack order) residual, linear and angular error; per level met.

    Returns (qdot, H, sigma_min, residual (T,), linear (T,), angular (T,), met (L,), code): code 0 ok, 3 a
    non-finite velocity.
    """
    H, g = _distances_and_potential(P, JP, scene, lam, use_centre, gap, centre, grad, centre_grad, witness, ff)
    qdot, sigma = stacked_null_space(J, x, level_rows, row_weight, g, k, int(damping[0]), damping[1], damping[2])
    T = len(task_rows) - 1
    residual, linear, angular = np.empty(T), np.full(T, np.nan), np.full(T, np.nan)
    met_task = np.empty(T, dtype=np.bool_)
    for n in range(T):
        r2 = c2 = l2 = a2 = 0.0
        has_l = has_a = False
        for i in range(task_rows[n], task_rows[n + 1]):
            r = -x[i]
            for j in range(J.shape[1]):
                r += J[i, j] * qdot[j]
            r2 += r * r
            c2 += x[i] * x[i]
            if row_linear[i]:
                l2 += error[i] * error[i]
                has_l = True
            else:
                a2 += error[i] * error[i]
                has_a = True
        residual[n] = np.sqrt(r2)
        met_task[n] = residual[n] <= MET_ABS + MET_REL * np.sqrt(c2)
        if has_l:
            linear[n] = np.sqrt(l2)
        if has_a:
            angular[n] = np.sqrt(a2)
    L = len(level_rows) - 1
    met = np.ones(L, dtype=np.bool_)
    level = 0
    for n in range(T):
        while task_rows[n] >= level_rows[level + 1]:
            level += 1
        met[level] = met[level] and met_task[n]
    code = 0 if _all_finite(qdot) else 3
    return qdot, H, sigma, residual, linear, angular, met, code


class FusedStackResult(NamedTuple):
    """One fused stack step, as the plain path records it; per-task arrays in the stack's task order."""

    qdot: np.ndarray
    gap: np.ndarray
    centre: np.ndarray
    H: float
    sigma_min: float
    residual: np.ndarray
    linear_error: np.ndarray
    angular_error: np.ndarray
    level_met: np.ndarray
    solve_time: float
    status: str = "ok"
    build_time: float = 0.0
    iterations: int = -1
    active_rows: tuple[str, ...] = ()
    slack_norm: float = 0.0
    fallback: str = ""
    reason: str = ""


def why_not_stack(scenario: Scenario, controller: Controller) -> str:
    """Why :meth:`FusedStackStep.step` cannot run ``controller`` on ``scenario`` ("" when it can).

    Where it cannot, :meth:`FusedStackStep.context` still serves any controller
    on a stack scenario (with numba).
    """
    if not HAVE_NUMBA:
        return "numba is not installed"
    if scenario.stack is None:
        return "the scenario has the one-task shorthand (task:); geoavoid.fused runs it"
    plan = controller.fused_plan()
    if isinstance(plan, str):
        return plan
    if plan.kind != "solve":
        return "a task stack's QP is a cascade of QPs: its context is fused, its solves are not"
    return ""


class FusedStackStep:
    """One closed-loop step of a task stack (min-norm or gradient projection), fused.

    Raises:
        ValueError: With the reason, if it does not apply (:func:`why_not_stack`).
    """

    def __init__(self, scenario: Scenario, controller: Controller) -> None:
        if not HAVE_NUMBA or scenario.stack is None:
            raise ValueError(f"{controller.name}: the fused stack step does not apply on {scenario.name}: "
                             f"{why_not_stack(scenario, controller)}")  # fmt: skip
        plan = controller.fused_plan()
        self.fused = not why_not_stack(scenario, controller)  # step() applies; else only context()
        robot, pairs, potential = scenario.robot, scenario.pairs, scenario.potential
        self.scenario, self.stack, self.controller = scenario, scenario.stack, controller
        cutoff = potential.threshold  # gradients only where they are read (see geoavoid.fused)
        settings = getattr(controller, "settings", None)
        if settings is not None and settings.rows.form != "none":
            cutoff = max(cutoff, settings.rows.influence_distance)
        self.scene = (pairs.table, pairs.radius, pairs.body_params, pairs.body_velocity, potential.scaled_weights,
                      np.empty(pairs.n_pairs), float(cutoff))  # fmt: skip
        self._threshold = (potential.threshold, potential.threshold_on == "centre")
        n_points = len(robot.point_frame_ids)
        self._kinematics = (np.empty((n_points, 3)), np.empty((n_points, 3, robot.nv)))
        self.gap, self.centre, self.grad, self.centre_grad, self.witness, self.ff = pairs.buffers(robot.nv)
        self.k = plan.k if isinstance(plan, FusedPlan) else 0.0
        self.damping = plan.damping.packed() if isinstance(plan, FusedPlan) else np.zeros(3)
        self._to_config_order = np.argsort(np.array(self.stack.order))

    def context(self, q: np.ndarray, t: float, step: int) -> ControlContext:
        """The :class:`~geoavoid.controllers.base.ControlContext` at ``q``, time ``t`` [s], from the compiled routines.

        The same values as :func:`~geoavoid.simulation.evaluate` (gradients and
        rates only for the pairs within the potential's threshold or the QP's
        influence distance, the only ones read; no witness points).
        """
        scenario, stack, robot = self.scenario, self.stack, self.scenario.robot
        scenario.pairs.obstacle_state(t)
        P, JP, J, p_ee, R_ee = robot.kinematic_arrays(q, self._kinematics)
        H, g = _distances_and_potential(P, JP, self.scene, *self._threshold, self.gap, self.centre, self.grad,
                                        self.centre_grad, self.witness, self.ff)  # fmt: skip
        per_pair = self.scene[5]
        kin = KinematicState(q, p_ee, R_ee, J, P, JP, robot._start_index, robot._end_index)
        pairs = PairDistances(self.gap, self.grad, self.centre, self.centre_grad, None, self.ff)  # type: ignore[arg-type]
        potential = PotentialValue(float(H), g, per_pair, per_pair > 0)
        return ControlContext(
            step=step, t=t, dt=scenario.dt, q=q, kin=kin, pairs=pairs, potential=potential, xdot=np.zeros(0),
            q_min=robot.box_lower, q_max=robot.box_upper, qdot_max=robot.qdot_max, pair_names=scenario.pairs.names,
            stack=stack.evaluate(robot, q, t), q_box=robot.box_coordinates(q),
        )  # fmt: skip

    def step(self, q: np.ndarray, t: float) -> FusedStackResult | None:
        """The step at ``q``, time ``t`` [s]; None when the plain path must take it (a non-finite velocity)."""
        scenario, stack = self.scenario, self.stack
        scenario.pairs.obstacle_state(t)
        P, JP, _, _, _ = scenario.robot.kinematic_arrays(q, self._kinematics)
        stack.fill(scenario.robot, q, t)
        start = time.perf_counter()
        qdot, H, sigma, residual, linear, angular, met, code = _stack_kernel(
            P, JP, self.scene, *self._threshold, stack.J, stack.command, stack.error, stack.level_rows,
            stack.task_rows, stack.row_weight, stack.row_linear, self.k, self.damping, self.gap, self.centre,
            self.grad, self.centre_grad, self.witness, self.ff,
        )  # fmt: skip
        solve_time = time.perf_counter() - start
        if code:
            return None
        back = self._to_config_order
        return FusedStackResult(qdot, self.gap.copy(), self.centre.copy(), H, sigma, residual[back], linear[back],
                                angular[back], met, solve_time)  # fmt: skip
