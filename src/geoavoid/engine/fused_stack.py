r"""The fused step of a task stack: min-norm, gradient projection and the QP cascade.

:class:`FusedStackStep` does what :func:`~geoavoid.engine.simulation.evaluate` and
the controller's ``step`` do for a ``tasks:`` scenario, in one compiled call
after the Pinocchio calls: the pair distances and gradients and eq. 16 (the
routines of :mod:`geoavoid.engine.fused`); then either the recursive null-space
scheme (:func:`~geoavoid.controllers.null_space.stacked_null_space`, the
routine the plain path calls; a stack of one level compiles only eq. 17,
:func:`~geoavoid.controllers.null_space.one_level_solve`, ``task:``'s solve,
and hands a level that is rank deficient without damping back to the plain
path's scheme) or, for the QP on daqp, the box, the distance
rows and the cascade (:func:`~geoavoid.controllers.cascade.cascade_on_daqp`:
the stages of :func:`~geoavoid.controllers.cascade.solve_cascade` from the
same routines, each QP handed to daqp's C entry point from compiled code);
and every task's residual, error norms and level met. The pose and posture
rows are filled in the kernel too (:func:`~geoavoid.tasks.compiled.fill_tasks`).
Only the Pinocchio calls, the rows of tasks without a compiled fill (the
centre of mass; :meth:`~geoavoid.tasks.TaskStack.fill_in_python`), the
obstacle poses and the integration stay in Python.

The cascade's failure policy runs in the kernel too (daqp's second attempt
at a level QP with a larger ``eps_prox``, relaxing hard rows, skipping a level:
the state of :mod:`geoavoid.controllers.cascade_state`, the one the plain path
walks). A step the kernel does not finish (a cascade that fails under that
policy, a non-finite velocity) is handed back: the plain path takes it and
applies the rest of the controller's ``on_failure`` (least violation, gradient
projection, stop). Any other QP (another
solver, solver settings, a warm start) runs on :meth:`FusedStackStep.context`:
the :class:`~geoavoid.controllers.base.ControlContext` of
:func:`~geoavoid.engine.simulation.evaluate` from the same compiled kinematics,
distances and potential, faster.
"""

from __future__ import annotations

import time

import numpy as np

from .._compiled import HAVE_NUMBA, monotonic_clock, njit
from ..controllers.base import Controller, FusedPlan
from ..controllers.cascade import RETRIED, cascade_on_daqp, most_attempts, retried_message, stage_name
from ..controllers.linalg import sigma_min_of
from ..controllers.null_space import one_level_solve, stacked_null_space
from ..controllers.qp_problem import compiled_box_and_weights
from ..limits.distance_rows import merge_repeated_rows
from ..limits.joint_box import joint_box, set_previous_command
from ..scenario import Scenario
from ..solvers import daqp_c
from ..solvers.daqp import exit_message, level_settings
from ..tasks.compiled import fill_tasks, unpack_layout
from ..tasks.stack import MET_ABS, MET_REL
from .capabilities import HANDED_BACK, capabilities
from .fused import CompiledScene, _all_finite, _distance_rows, _distances_and_potential
from .record import StepRecord, own_pairs


@njit
def _task_report(J, x, error, qdot, level_rows, task_rows, row_linear, report, met):  # pragma: no cover - compiled
    """Per task (in stack order) residual :math:`|J_t \\dot q - \\dot x_t|`, linear and angular error; per level met.

    Writes them into ``report`` (3, T): residual, linear, angular, and ``met``
    (L,); a task without linear (angular) rows has NaN there. The caller's
    buffers: boxing a returned array costs about a microsecond each, per step.
    """
    T = len(task_rows) - 1
    residual, linear, angular = report[0], report[1], report[2]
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
        linear[n] = np.sqrt(l2) if has_l else np.nan
        angular[n] = np.sqrt(a2) if has_a else np.nan
    L = len(level_rows) - 1
    for n in range(L):
        met[n] = True
    level = 0
    for n in range(T):
        while task_rows[n] >= level_rows[level + 1]:
            level += 1
        met[level] = met[level] and met_task[n]


@njit
def _stack_kernel(P, JP, scene, lam, use_centre, tables, q, t, layout, one_level, more_levels, k, damping, gap,
                  centre, witness, out):  # fmt: skip  # pragma: no cover
    """The compiled task rows, distances, eq. 16, the scheme, and per task residual, linear and angular error.

    ``tables`` is :meth:`~geoavoid.tasks.TaskStack.compiled_tables` at ``q``,
    time ``t`` [s] (:func:`~geoavoid.tasks.compiled.fill_tasks`), ``layout``
    :attr:`~geoavoid.tasks.TaskStack.layout`. A stack of one level passes ``one_level`` True and
    ``more_levels`` None (:func:`~geoavoid.controllers.null_space.one_level_solve`), a stack of more the
    reverse (:func:`~geoavoid.controllers.null_space.stacked_null_space`): numba prunes a branch only on an
    argument that is None, so each kernel compiles its own solve alone. Writes qdot, the report
    (3, T; in stack order) and per level met (L,) into ``out`` (:attr:`FusedStackStep.out`).
    Returns (H, sigma_min, code): code 0 ok, 2 one level rank deficient without damping, 3 a non-finite velocity.
    """
    J, x, error, level_rows, task_rows, row_weight, row_linear, _, _, _, _, _, _, _ = unpack_layout(layout)
    fill_tasks(tables, layout, q, t)
    H, g = _distances_and_potential(P, JP, scene, lam, use_centre, gap, centre, witness)
    method, mu, epsilon = int(damping[0]), damping[1], damping[2]
    qdot, sigma = out[0], np.nan  # both set below, on the branch numba keeps
    if more_levels is None:
        if one_level is not None:  # eq. 17 (the Python path takes a rank-deficient level: the scheme's eigenvectors)
            qdot, sigma, _, ok = one_level_solve(J, x, row_weight, g, k, method, mu, epsilon)
            if not ok:
                return H, sigma, 2
    else:
        qdot, sigma = stacked_null_space(J, x, level_rows, row_weight, g, k, method, mu, epsilon)
    for v in range(len(qdot)):  # by a loop: a slice assignment compiles a shape check's error message
        out[0][v] = qdot[v]
    _task_report(J, x, error, qdot, level_rows, task_rows, row_linear, out[1], out[2])
    return H, sigma, 0 if _all_finite(qdot) else 3


@njit
def _cascade_kernel(P, JP, scene, lam, use_centre, tables, q, t, layout, k, qp_scene, q_box, gap, centre, grad,
                    centre_grad, witness, ff, row_pairs, G, h, qp, clock, out, qp_out):  # fmt: skip  # pragma: no cover
    """The task rows, distances, eq. 16, the box and the distance rows, the cascade on daqp's C entry, the report.

    ``tables``, ``q``, ``t`` and ``layout`` as in :func:`_stack_kernel`; ``qp_scene`` is (w (nv,), rows
    packed, limits (3 or 5, nv; see :func:`~geoavoid.limits.joint_box.joint_box`) or (0, nv), dt, eps_prox
    (level QPs, final QP, a level QP's second attempt), the relax weight
    (NaN: none), the levels' priorities). Writes qdot, the report (3, T) and met
    (L,) into ``out``, the solve times per QP [s] and the events (k, 3) into ``qp_out``
    (:attr:`FusedStackStep.out`, ``FusedStackStep._qp_out``). Returns (H, sigma_min, code, pairs with a
    distance row (their indices the first of ``row_pairs``), QPs solved, their summed solve time [s],
    iterations, relaxed, events):
    code 0 ok (levels may be skipped), 1 a QP that daqp did not solve under
    the policy (the plain path's least-violation and later actions go on).
    """
    J, x, error, level_rows, task_rows, row_weight, row_linear, row_hard, _, _, _, _, _, _ = unpack_layout(layout)
    fill_tasks(tables, layout, q, t)
    H, g = _distances_and_potential(P, JP, scene, lam, use_centre, gap, centre, witness)
    w, rows, limits, dt, eps_prox, rho, priorities = qp_scene
    nv = J.shape[1]
    n_paired = _distance_rows(rows, scene, JP, gap, witness, grad, centre_grad, ff, G, h, row_pairs)
    r = merge_repeated_rows(G, h, n_paired)
    n_box = nv if limits.shape[0] else 0
    lb, ub = np.empty(n_box), np.empty(n_box)
    if n_box:
        joint_box(q_box, limits, dt, lb, ub)
    times, events = qp_out
    qdot, code, n_solved, iterations, relaxed, n_events = cascade_on_daqp(
        J, x, level_rows, row_weight, row_hard, priorities, w, k * g, G[:r], h[:r], lb, ub, qp, eps_prox, rho, clock,
        times, events,
    )  # fmt: skip
    a, b = level_rows[0], level_rows[1]
    sigma = 0.0
    if b - a <= nv:  # as the plain path: level 1's weighted rows
        J1 = np.empty((b - a, nv))
        for i in range(a, b):
            for j in range(nv):
                J1[i - a, j] = row_weight[i] * J[i, j]
        sigma = sigma_min_of(J1)
    for v in range(len(qdot)):  # by a loop: a slice assignment compiles a shape check's error message
        out[0][v] = qdot[v]
    _task_report(J, x, error, qdot, level_rows, task_rows, row_linear, out[1], out[2])
    if code == 0 and not _all_finite(qdot):
        code = 3
    solve_time = 0.0
    for i in range(n_solved):
        solve_time += times[i]
    return H, sigma, code, n_paired, n_solved, solve_time, iterations, relaxed, n_events


class FusedStackStep(CompiledScene):
    """One closed-loop step of a task stack (min-norm, gradient projection or the QP cascade on daqp), fused.

    Raises:
        ValueError: With the reason, if it does not apply (:func:`~geoavoid.engine.capabilities.capabilities`).
        ModelError: If a QP weight vector does not have one entry per joint.
    """

    def __init__(self, scenario: Scenario, controller: Controller) -> None:
        if not HAVE_NUMBA or scenario.stack is None:
            reason = ("numba is not installed" if not HAVE_NUMBA else "the scenario has the one-task shorthand "
                      "(task:); geoavoid.engine.fused runs it")  # fmt: skip
            raise ValueError(f"{controller.name}: the fused stack step does not apply on {scenario.name}: {reason}")
        plan = controller.fused_plan(stack=True)
        self.fused = capabilities(scenario, controller).compiled  # step() applies; else only context()
        self.handed_back = ""  # why the last step returned None
        super().__init__(scenario, controller)
        pairs = scenario.pairs
        self.stack, self.controller = scenario.stack, controller
        self.k = plan.k if isinstance(plan, FusedPlan) else 0.0
        self.damping = plan.damping.packed() if isinstance(plan, FusedPlan) else np.zeros(3)
        order = np.array(self.stack.order)
        # the per-task values back in the config's order (None: the stack keeps that order)
        self._to_config_order = None if np.array_equal(order, np.arange(len(order))) else np.argsort(order)
        self.plan: FusedPlan | None = plan if self.fused and isinstance(plan, FusedPlan) else None
        n_tasks, n_levels = len(self.stack.order), len(self.stack.priorities)
        self._levels = (True, None) if n_levels == 1 else (None, True)  # (one_level, more_levels) of _stack_kernel
        #: The kernels' outputs, written in place each step: qdot (nv,), per task residual, linear and
        #: angular error (3, T), per level met (L,).
        self.out = (np.empty(scenario.robot.nv), np.empty((3, n_tasks)), np.empty(n_levels, dtype=np.bool_))
        # the cascade's: solve time per QP attempt [s] and its events, as many as cascade_on_daqp records
        attempts = most_attempts.py_func(n_levels)
        self._qp_out = (np.empty(attempts), np.zeros((attempts, 3), dtype=np.int64))
        if self.plan is not None and self.plan.kind == "qp":
            self._setup_qp(self.plan.settings, pairs.n_pairs)

    def _setup_qp(self, s, n_pairs: int) -> None:  # noqa: ANN001 - QPSettings
        """The QP's box, rows and daqp buffers, as the plain path builds them (``QPController._step_stack``)."""
        robot, nv = self.scenario.robot, self.scenario.robot.nv
        w, limits = compiled_box_and_weights(s, robot, self.controller.name)
        level, retry = level_settings(s.solver_settings)  # the fused plan has daqp's defaults: no settings
        self._retry = {k: v for k, v in (retry or {}).items() if level.get(k) != v}
        eps_prox = [level["eps_prox"], np.nan, retry["eps_prox"] if retry else np.nan]
        rho = s.rho if "relax" in s.on_failure else np.nan
        self._qp_scene = (w, s.rows.packed(self.scenario.dt), limits, float(self.scenario.dt), np.array(eps_prox),
                          float(rho), np.array(self.stack.priorities, dtype=np.int64))  # fmt: skip
        self._rows = (np.zeros(n_pairs, dtype=np.int64), np.empty((n_pairs, nv)), np.empty(n_pairs))  # row_pairs, G, h
        self._qp: daqp_c.DenseQP | None = None  # sized on the first step (the stack's rows are known after start)
        self._box_and_pairs = nv + n_pairs
        self._clock = monotonic_clock()

    def step(self, q: np.ndarray, t: float, qdot_previous: np.ndarray | None = None,
             out: tuple[np.ndarray, np.ndarray] | None = None) -> StepRecord | None:
        """The step's :class:`~.record.StepRecord` at ``q``, time ``t`` [s]; None: the plain path takes it.

        Per-task values in the config's task order. ``qdot_previous`` is the previous sample's command [rad/s] (None: at
        rest), for the QPs' acceleration box where the robot has acceleration limits; ``out`` (gap, centre) arrays
        to write the record's gaps and centre distances into (:func:`~.record.own_pairs`).

        The plain path takes a step whose velocity is not finite, and a QP of
        the cascade that daqp does not solve (its failure policy applies there).
        """
        scenario, stack = self.scenario, self.stack
        scenario.pairs.obstacle_state(t)
        P, JP, _, _, _ = scenario.robot.kinematic_arrays(q, self._kinematics, end_effector=False)
        stack.fill_in_python(scenario.robot, q, t)  # the kernels fill the compiled rows
        tables = stack.compiled_tables(scenario.robot)
        if self.plan is not None and self.plan.kind == "qp":
            set_previous_command(self._qp_scene[2], qdot_previous)
            return self._cascade(q, t, P, JP, tables, out)
        start = time.perf_counter()
        H, sigma, code = _stack_kernel(
            P, JP, self.scene, *self._threshold, tables, q, float(t), stack.layout, *self._levels, self.k, self.damping,
            self.gap, self.centre, self.witness, self.out,
        )  # fmt: skip
        solve_time = time.perf_counter() - start
        if code:
            self.handed_back = HANDED_BACK[int(code)]
            return None
        residual, linear, angular = self._in_config_order(self.out[1])
        gap, centre = own_pairs(self.gap, self.centre, out)
        return StepRecord(self.out[0].copy(), gap, centre, H, sigma, solve_time=solve_time,
                          linear_error=linear, angular_error=angular, residual=residual,
                          level_met=self.out[2].copy())  # fmt: skip

    def _cascade(self, q: np.ndarray, t: float, P: np.ndarray, JP: np.ndarray, tables: tuple,
                 out: tuple[np.ndarray, np.ndarray] | None) -> StepRecord | None:
        """The QP cascade of the step, in :func:`_cascade_kernel`."""
        assert self.plan is not None
        stack, robot = self.stack, self.scenario.robot
        most = self._box_and_pairs + len(stack.command)  # the box, a row per pair, the task rows
        if self._qp is None or self._qp.max_constraints != most:
            self._qp = daqp_c.DenseQP(robot.nv, most)
            self._qp_scene[4][1] = self._qp.default_eps_prox  # the final QP: daqp's defaults, as on the plain path
        row_pairs, G, h = self._rows
        start = time.perf_counter()
        H, sigma, code, n_paired, n_solved, solve_time, iterations, relaxed, n_events = _cascade_kernel(
            P, JP, self.scene, *self._threshold, tables, q, float(t), stack.layout, self.plan.k, self._qp_scene,
            robot.box_coordinates(q), self.gap, self.centre, self.grad, self.centre_grad, self.witness, self.ff,
            row_pairs, G, h, self._qp.handle, self._clock, self.out, self._qp_out,
        )  # fmt: skip
        elapsed = time.perf_counter() - start
        if code:
            self.handed_back = HANDED_BACK[int(code)]
            return None
        residual, linear, angular = self._in_config_order(self.out[1])
        skipped = reason = ""
        if n_events:  # a retried or skipped level (Python right after the kernel runs on cold caches: kept short)
            events = self._qp_out[1][:n_events]
            retried = [retried_message(int(p), exit_message(int(flag)), self._retry) for kind, p, flag in events
                       if kind == RETRIED]  # fmt: skip
            skipped = "; ".join(f"{stage_name(int(p))}: {exit_message(int(flag))}" for kind, p, flag in events
                                if kind != RETRIED)  # fmt: skip
            reason = "; ".join(m for m in (*retried, skipped) if m)
        status = "relaxed" if relaxed else ("level_skipped" if skipped else "ok")
        gap, centre = own_pairs(self.gap, self.centre, out)
        return StepRecord(
            self.out[0].copy(), gap, centre, H, sigma, status, elapsed - solve_time,
            solve_time, int(iterations), self._active_names(row_pairs, n_paired), fallback="relax" if relaxed else "",
            reason=reason, level_solve_times=self._solve_times(n_solved, solve_time),
            linear_error=linear, angular_error=angular, residual=residual, level_met=self.out[2].copy(),
        )  # fmt: skip

    def _solve_times(self, n_solved: int, solve_time: float) -> tuple[float, ...]:
        """Each QP's solve time [s]; one QP's is the kernel's sum (0 + t: the same float), with no slice or list."""
        return (solve_time,) if n_solved == 1 else tuple(self._qp_out[0][:n_solved].tolist())

    def _in_config_order(self, report: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The kernel's report (3, T), copied, as residual, linear and angular error (T,) in the config's task order.

        Rows by index: unpacking a (3, T) array iterates it, about 1.2 us against 0.1 here.
        """
        back = self._to_config_order
        report = report.copy() if back is None else report[:, back]
        return report[0], report[1], report[2]
