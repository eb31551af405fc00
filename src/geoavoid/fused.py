r"""The fused fast path: one closed-loop step in one compiled kernel.

:class:`FusedStep` does what :func:`~geoavoid.simulation.evaluate` and the
controller's ``step`` do by composing the *same* compiled routines in one
numba call: the pair distances and two-sided gradients
(:func:`~geoavoid.collision.evaluate_pairs`, every registered shape and the
self pairs), eq. 16 (:func:`~geoavoid.potential.potential_sum`), and either
the damped solve (:func:`~geoavoid.controllers.linalg.damped_solve`) or the
QP's box and rows (:func:`~geoavoid.controllers.rows.velocity_box`,
:func:`~geoavoid.controllers.rows.fill_distance_rows`), written straight into
daqp's own buffers (:class:`~geoavoid.daqp_c.DenseQP`) before daqp's C solver
is called through ctypes. Only the Pinocchio calls, the task twist, the
obstacle poses and that call stay in Python.

Which controllers it runs is the controller's answer
(:meth:`~geoavoid.controllers.base.Controller.fused_plan`). A step the kernel
cannot take as the plain path would (a rank-deficient J without damping, a QP
that daqp does not solve at the first attempt, a non-finite velocity) is
handed back to the plain path, so failure policies behave exactly as
documented there.
"""

from __future__ import annotations

import time

import numpy as np

from . import daqp_c
from ._compiled import njit
from .collision import evaluate_pairs
from .controllers.base import Controller, FusedPlan
from .controllers.linalg import damped_solve, sigma_min_of
from .controllers.qp import compiled_box_and_weights, set_previous_command
from .controllers.rows import fill_distance_rows, joint_box, merge_repeated_rows
from .potential import potential_sum
from .record import StepRecord
from .scenario import Scenario
from .step_paths import HANDED_BACK, capabilities


@njit
def _all_finite(x):  # pragma: no cover - compiled
    """Whether every entry of x is finite."""
    for v in x.flat:
        if not np.isfinite(v):
            return False
    return True


@njit
def _distances_and_potential(P, JP, scene, lam, use_centre, gap, centre, grad, centre_grad, witness, ff):  # noqa: D417
    """Every pair (:func:`~geoavoid.collision.evaluate_pairs`) and eq. 16; returns (H, grad H [1/rad])."""
    table, radius, body_params, shape_data, body_velocity, wk, per_pair, cutoff, pair_links, body_bound, margin, counts = scene  # noqa: E501
    evaluate_pairs(P, JP, table, radius, body_params, shape_data, body_velocity, cutoff,
                   gap, centre, grad, centre_grad, witness, ff, pair_links, body_bound, margin, counts)  # fmt: skip
    if use_centre:
        return potential_sum(centre, centre_grad, wk, lam, per_pair)
    return potential_sum(gap, grad, wk, lam, per_pair)


@njit
def _solve_kernel(P, JP, J, scene, lam, use_centre, xdot, k, damping, gap, centre, grad, centre_grad, witness, ff):
    """Distances, eq. 16 and :math:`J^\\#(\\dot x + k J g) - k g` in one call (k = 0: min-norm).

    ``scene`` is :attr:`FusedStep.scene`; ``damping`` is
    :meth:`~geoavoid.controllers.linalg.Damping.packed`. Returns (qdot, H,
    sigma_min, code): code 0 ok, 2 rank deficient, 3 a non-finite velocity.
    """  # pragma: no cover - compiled
    H, g = _distances_and_potential(P, JP, scene, lam, use_centre, gap, centre, grad, centre_grad, witness, ff)
    x, sigma_min, _, ok = damped_solve(J, xdot + k * (J @ g), int(damping[0]), damping[1], damping[2])
    if not ok:
        return np.empty(0), H, sigma_min, 2
    qdot = x - k * g
    if not _all_finite(qdot):
        return np.empty(0), H, sigma_min, 3
    return qdot, H, sigma_min, 0


@njit
def _qp_kernel(P, JP, J, scene, lam, use_centre, xdot, k, W, rows, q, limits, gap, centre, grad, centre_grad, witness,
               ff, active, Hq, f, A, bupper, blower, sense):  # fmt: skip  # pragma: no cover - compiled
    """Distances, eq. 16 and the QP of :func:`~geoavoid.controllers.qp.build_qp` (hard task) in daqp's buffers.

    Simple bounds first when ``limits`` is the box's (3 or 5, nv)
    (:func:`~geoavoid.controllers.rows.joint_box`; a (0, nv) array: no box),
    then the distance rows, then the task equality (sense 5). ``rows`` is
    :meth:`~geoavoid.controllers.rows.DistanceRows.packed`.
    Returns (H, sigma_min, m constraints, ms simple bounds, number of distance rows).
    """
    H, g = _distances_and_potential(P, JP, scene, lam, use_centre, gap, centre, grad, centre_grad, witness, ff)
    nv = J.shape[1]
    for i in range(nv):
        for j in range(nv):
            Hq[i, j] = 0.0
        Hq[i, i] = W[i]
        f[i] = k * g[i]
    ms = nv if limits.shape[0] else 0
    if ms:
        joint_box(q, limits, rows[4], blower[:ms], bupper[:ms])
    r = fill_distance_rows(rows, gap, grad, ff, A, bupper[ms:], active)
    r = merge_repeated_rows(A, bupper[ms:], r)  # as the plain path and the cascade: repeated rows make daqp fail
    for i in range(ms + r):
        sense[i] = 0
    for i in range(ms, ms + r):
        blower[i] = -1e30
    for i in range(J.shape[0]):
        for v in range(nv):
            A[r + i, v] = J[i, v]
        bupper[ms + r + i] = xdot[i]
        blower[ms + r + i] = xdot[i]
        sense[ms + r + i] = 5
    return H, sigma_min_of(J), ms + r + J.shape[0], ms, r


class FusedStep:
    """One closed-loop step of an eligible (scenario, controller), fused.

    Args:
        scenario: Any scenario (every registered shape, self pairs, moving obstacles).
        controller: A controller whose :meth:`~geoavoid.controllers.base.Controller.fused_plan`
            is a plan: a fast min-norm or gradient projection, or a QP on daqp
            with a hard task, default settings and no warm start.
        p0: Initial end-effector position [m] (the task's desired pose starts
            there); default the pose at ``scenario.q0``.
        R0: Initial end-effector rotation; default the one at ``scenario.q0``.

    Raises:
        ValueError: With the reason, if the fused step does not apply.
        ModelError: If a QP weight vector does not have one entry per joint.
    """

    def __init__(
        self, scenario: Scenario, controller: Controller, p0: np.ndarray | None = None, R0: np.ndarray | None = None
    ) -> None:
        stack = "the fused step runs the one end-effector task of `task:`; this scenario has a task stack (`tasks:`)"
        reason = stack if scenario.stack is not None else capabilities(scenario, controller).reason
        if reason:
            raise ValueError(f"{controller.name}: the fused step does not apply on {scenario.name}: {reason}")
        plan = controller.fused_plan()
        assert isinstance(plan, FusedPlan)
        robot, pairs = scenario.robot, scenario.pairs
        if p0 is None or R0 is None:
            kin0 = robot.kinematics(scenario.q0)
            p0, R0 = kin0.ee_position, kin0.ee_rotation
        self.scenario, self.controller, self.plan = scenario, controller, plan
        self.handed_back = ""  # why the last step returned None
        potential = scenario.potential
        n_pairs, nv = pairs.n_pairs, robot.nv
        # The gradients are read only within lambda (the potential) and within the
        # influence distance (QP rows): far pairs get their distance, not their gradient.
        cutoff = potential.threshold
        if plan.kind == "qp" and plan.settings.rows.form != "none":
            cutoff = max(cutoff, plan.settings.rows.influence_distance)
        #: The scene as the kernels take it: the pair model's packed arrays (its
        #: obstacle buffers are refreshed in place each step), w_i kp, H_i and the gradient cutoff [m].
        self.scene = (
            pairs.table, pairs.radius, pairs.body_params, pairs.shape_data, pairs.body_velocity,
            potential.scaled_weights,
            np.empty(n_pairs), float(cutoff), *pairs.culling(),
        )  # fmt: skip
        self._threshold = (potential.threshold, potential.threshold_on == "centre")  # lam, on the centre
        self.p0, self.R0 = p0, R0
        self.names = pairs.names
        n_points = len(robot.point_frame_ids)
        self._kinematics = (np.empty((n_points, 3)), np.empty((n_points, 3, nv)))  # filled every step
        self.gap, self.centre, self.grad, self.centre_grad, self.witness, self.ff = pairs.buffers(nv)
        self.k = plan.k
        self.damping = plan.damping.packed()
        if plan.kind == "qp":
            s = plan.settings
            self.W, self.limits = compiled_box_and_weights(s, robot, controller.name)  # as build_qp reads them
            self.rows = s.rows.packed(scenario.dt)
            self.active = np.zeros(n_pairs, dtype=np.bool_)
            # Constraints: box, one row per pair at most, the task equality.
            self.qp = daqp_c.DenseQP(nv, nv + n_pairs + 6)
            self._qp_arrays = (self.qp.H, self.qp.f, self.qp.A, self.qp.bupper, self.qp.blower, self.qp.sense)
            self._row_names: dict[bytes, tuple[str, ...]] = {}

    def step(self, q: np.ndarray, t: float, xdot: np.ndarray | None = None,
             qdot_previous: np.ndarray | None = None) -> StepRecord | None:  # fmt: skip
        """The step's :class:`~geoavoid.record.StepRecord` at ``q``, time ``t`` [s]; None: the plain path takes it.

        Its ``error`` is None in open loop (no feedback): the command does not
        need it, so the record computes it afterwards from ``ee_position`` and
        ``ee_rotation``.

        Args:
            q: Configuration [rad].
            t: Time [s], for the task's twist and pose and the obstacles' poses.
            xdot: The task twist to command [m/s, rad/s] instead of the
                scenario task's; the result's ``error`` is then None.
            qdot_previous: The previous sample's command [rad/s] (None: at
                rest), for the QP's acceleration box where the robot has
                acceleration limits.

        A velocity that would not be finite is handed back too: the plain path
        records it as ``nonfinite`` and holds still.
        """
        scenario = self.scenario
        scenario.pairs.obstacle_state(t)  # refreshes the buffers of self.scene in place
        P, JP, J, p_ee, R_ee = scenario.robot.kinematic_arrays(q, self._kinematics)
        task = scenario.task
        assert task is not None  # __init__ refuses a task stack
        if xdot is not None:
            error = None
            xdot = np.asarray(xdot, dtype=float)
        elif task.feedback_gain == 0.0:
            error = None  # open loop: computed afterwards, for the record only
            xdot = task.desired_twist(t)
        else:
            error = task.pose_error(t, p_ee, R_ee, self.p0, self.R0)
            xdot = task.command(t, error)
        if self.plan.kind == "qp":
            set_previous_command(self.limits, qdot_previous)
            return self._qp(q, P, JP, J, xdot, error, p_ee, R_ee)
        start = time.perf_counter()
        qdot, H, sigma_min, code = _solve_kernel(
            P, JP, J, self.scene, *self._threshold, xdot, self.k, self.damping, self.gap, self.centre, self.grad,
            self.centre_grad, self.witness, self.ff,
        )  # fmt: skip
        if code:
            self.handed_back = HANDED_BACK[int(code)]
            return None
        solve_time = time.perf_counter() - start
        return StepRecord(qdot, self.gap.copy(), self.centre.copy(), H, sigma_min, solve_time=solve_time, error=error,
                          ee_position=p_ee, ee_rotation=R_ee)  # fmt: skip

    def _qp(self, q, P, JP, J, xdot, error, p_ee, R_ee) -> StepRecord | None:
        """The QP of :func:`~geoavoid.controllers.qp.build_qp`, hard task, solved by daqp's C entry point."""
        start = time.perf_counter()
        H, sigma_min, m, ms, n_rows = _qp_kernel(
            P, JP, J, self.scene, *self._threshold, xdot, self.k, self.W, self.rows, q, self.limits, self.gap,
            self.centre, self.grad, self.centre_grad, self.witness, self.ff, self.active, *self._qp_arrays,
        )  # fmt: skip
        build = time.perf_counter() - start
        start = time.perf_counter()
        exitflag, iterations = self.qp.solve(m, ms)
        solve_time = time.perf_counter() - start
        x = self.qp.x.copy()
        if exitflag <= 0 or not _all_finite(x):  # the plain controller takes the step and applies its failure policy
            self.handed_back = HANDED_BACK[1 if exitflag <= 0 else 3]
            return None
        return StepRecord(x, self.gap.copy(), self.centre.copy(), H, sigma_min, build_time=build, solve_time=solve_time,
                          iterations=iterations, active_rows=self._active_names(n_rows), error=error,
                          ee_position=p_ee, ee_rotation=R_ee)  # fmt: skip

    def _active_names(self, n_rows: int) -> tuple[str, ...]:
        """Names of the pairs with a distance row this step (the same few sets recur: cached)."""
        if n_rows == 0:
            return ()
        key = self.active.tobytes()
        names = self._row_names.get(key)
        if names is None:
            names = self._row_names[key] = tuple(self.names[i] for i in np.flatnonzero(self.active))
        return names
