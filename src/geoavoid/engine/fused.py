r"""The fused fast path: one closed-loop step in one compiled kernel.

:class:`FusedStep` does what :func:`~geoavoid.engine.simulation.evaluate` and the
controller's ``step`` do by composing the *same* compiled routines in one
numba call: the pair distances (:func:`~geoavoid.collision.pairs.evaluate_pairs`,
every registered shape and the self pairs), eq. 16
(:func:`~geoavoid.collision.potential.potential_sum`), and either eq. 17 by one damped
solve (:func:`~geoavoid.controllers.linalg.gradient_projection_solve`) or the QP's box,
the near pairs' two-sided gradients (:func:`~geoavoid.collision.pairs.pair_gradients`)
and the rows (:func:`~geoavoid.limits.joint_box.velocity_box`,
:func:`~geoavoid.limits.distance_rows.fill_distance_rows`), written straight into
daqp's own buffers (:class:`~geoavoid.solvers.daqp_c.DenseQP`) before daqp's C solver
is called through ctypes. Only the Pinocchio calls, the task twist, the
obstacle poses and that call stay in Python.

Which controllers it runs is the controller's answer
(:meth:`~geoavoid.controllers.base.Controller.fused_plan`). A QP that daqp
does not solve is solved again with the task slack when ``on_failure`` starts
with ``relax`` (:func:`relaxed_qp`, the plain path's relaxed QP in daqp's
layout), compiled. A step the kernel cannot take as the plain path would (a
rank-deficient J without damping, a QP that neither attempt solves, a
non-finite velocity) is handed back to the plain path, so the rest of the
failure policy behaves exactly as documented there.
"""

from __future__ import annotations

import time

import numpy as np

from .._compiled import clock_seconds, monotonic_clock, njit, njit_inline
from ..collision.pairs import PairDistances, PairWitness, evaluate_pairs, pair_gradients
from ..collision.potential import PotentialValue, potential_sum
from ..controllers.base import ControlContext, Controller, FusedPlan
from ..controllers.linalg import gradient_projection_solve, sigma_min_of
from ..controllers.qp_problem import compiled_box_and_weights
from ..limits.distance_rows import fill_distance_rows, fill_distance_rows_of, merge_repeated_rows
from ..limits.joint_box import joint_box, set_previous_command
from ..model import KinematicState
from ..scenario import Scenario
from ..solvers import daqp_c
from ..solvers.daqp import exit_message
from ..solvers.daqp_c import dense_buffers, solve_in_place
from ..solvers.layout import UNBOUNDED
from .capabilities import HANDED_BACK, capabilities, check_margin
from .record import StepRecord, own_pairs


@njit_inline
def _all_finite(x):  # pragma: no cover - compiled
    """Whether every entry of x is finite."""
    for v in x.flat:
        if not np.isfinite(v):
            return False
    return True


@njit_inline
def _pairs_within(scene, reach):  # noqa: ANN001, ANN202 - compiled
    """The pairs that may lie within ``reach`` [m]: the broad phase's exact pairs if its margin covers it, else all.

    A culled pair's gap and centre distance are above the margin, so with a
    margin of at least ``reach`` the exact pairs hold every pair within it.
    """
    _, _, _, _, _, _, _, every, _, _, _, _, margin, counts, exact, _ = scene
    return exact[: counts[0]] if margin < np.inf and margin >= reach else every


@njit_inline
def _distances_and_potential(P, JP, scene, lam, use_centre, gap, centre, witness):  # noqa: ANN001, ANN202 - compiled
    """Every pair (:func:`~geoavoid.collision.pairs.evaluate_pairs`) and eq. 16; returns (H, grad H [1/rad]).

    Eq. 16 sums the pairs of :func:`_pairs_within` lambda
    (:func:`~geoavoid.collision.potential.potential_sum` over their indices):
    with the broad phase, the exact pairs alone, which give the full sum bit for bit.
    """
    (table, radius, body_params, shape_data, _, wk, per_pair, _, cutoff, _, pair_links, body_bound, margin, counts,
     exact, kept) = scene  # fmt: skip
    evaluate_pairs(P, table, radius, body_params, shape_data, cutoff, gap, centre, witness, pair_links, body_bound,
                   margin, counts, exact, kept)  # fmt: skip
    summed = _pairs_within(scene, lam)
    return potential_sum(centre if use_centre else gap, witness, table, JP, wk, lam, use_centre, per_pair, summed)


@njit_inline
def _gradients(scene, JP, gap, witness, grad, centre_grad, ff):  # noqa: ANN001, ANN202 - compiled
    """The rows' cutoff's pairs' gradient rows and rates (:func:`~geoavoid.collision.pairs.pair_gradients`)."""
    table, _, _, _, body_velocity, _, _, _, _, row_cutoff, _, _, _, _, _, _ = scene
    pair_gradients(JP, table, body_velocity, row_cutoff, gap, witness, _pairs_within(scene, row_cutoff), grad,
                   centre_grad, ff)  # fmt: skip


@njit_inline
def _distance_rows(rows, scene, JP, gap, witness, grad, centre_grad, ff, G, h, row_pairs):  # noqa: ANN001, ANN202
    """The near pairs' gradient rows (:func:`_gradients`), then the distance rows; returns their number.

    The rows are :func:`~geoavoid.limits.distance_rows.fill_distance_rows`'s. With the broad phase and a margin
    of at least the influence distance, only the exact pairs can have a row: they alone are read
    (:func:`~geoavoid.limits.distance_rows.fill_distance_rows_of`, the same rows).
    """
    _gradients(scene, JP, gap, witness, grad, centre_grad, ff)
    _, _, _, _, _, _, _, _, _, _, _, _, margin, counts, exact, _ = scene
    if margin < np.inf and margin >= rows[2]:
        return fill_distance_rows_of(rows, gap, grad, ff, G, h, row_pairs, exact[: counts[0]])
    return fill_distance_rows(rows, gap, grad, ff, G, h, row_pairs)


@njit
def _solve_kernel(P, JP, J, scene, lam, use_centre, xdot, k, damping, gap, centre, witness):
    """Distances, eq. 16 and :math:`J^\\#(\\dot x + k J g) - k g` in one call (k = 0: min-norm).

    ``scene`` is :attr:`FusedStep.scene`; ``damping`` is
    :meth:`~geoavoid.controllers.linalg.Damping.packed`. Returns (qdot, H,
    sigma_min, code): code 0 ok, 2 rank deficient, 3 a non-finite velocity.
    """  # pragma: no cover - compiled
    H, g = _distances_and_potential(P, JP, scene, lam, use_centre, gap, centre, witness)
    qdot, sigma_min, _, ok = gradient_projection_solve(J, xdot, g, k, int(damping[0]), damping[1], damping[2])
    if not ok:
        return np.empty(0), H, sigma_min, 2
    if not _all_finite(qdot):
        return np.empty(0), H, sigma_min, 3
    return qdot, H, sigma_min, 0


@njit
def _qp_kernel(P, JP, J, scene, lam, use_centre, xdot, k, W, rows, q, limits, gap, centre, grad, centre_grad, witness,
               ff, row_pairs, handle, eps_prox, clock):  # fmt: skip  # pragma: no cover
    """Distances, eq. 16 and the QP of :func:`~geoavoid.controllers.qp.build_qp` (hard task) in daqp's buffers.

    Simple bounds first when ``limits`` is the box's (3 or 5, nv)
    (:func:`~geoavoid.limits.joint_box.joint_box`; a (0, nv) array: no box),
    then the distance rows, then the task equality (sense 5). ``rows`` is
    :meth:`~geoavoid.limits.distance_rows.DistanceRows.packed`. Then daqp's C
    entry on those buffers (``handle``: :attr:`~geoavoid.solvers.daqp_c.DenseQP.handle`),
    timed by ``clock`` (:func:`~geoavoid._compiled.monotonic_clock`).
    Returns (H, sigma_min, m constraints, ms simple bounds, number of distance
    rows, number of pairs with a row (before repeated rows merge: their indices
    are the first of ``row_pairs``), daqp's exit flag, iterations, solve time
    [s], solved with a finite x).
    """
    H, g = _distances_and_potential(P, JP, scene, lam, use_centre, gap, centre, witness)
    nv = J.shape[1]
    Hq, f, A, bupper, blower, sense = dense_buffers(handle, nv)
    for i in range(nv):
        for j in range(nv):
            Hq[i, j] = 0.0
        Hq[i, i] = W[i]
        f[i] = k * g[i]
    ms = nv if limits.shape[0] else 0
    if ms:
        joint_box(q, limits, rows[4], blower[:ms], bupper[:ms])
    n_paired = _distance_rows(rows, scene, JP, gap, witness, grad, centre_grad, ff, A, bupper[ms:], row_pairs)
    r = merge_repeated_rows(A, bupper[ms:], n_paired)  # as the plain path and the cascade: repeated rows make daqp fail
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
    m = ms + r + J.shape[0]
    start = clock_seconds(clock)
    exitflag, iterations = solve_in_place(handle, nv, m, ms, eps_prox)
    solve_time = clock_seconds(clock) - start
    found = exitflag > 0 and _all_finite(handle[10][:nv])
    return H, sigma_min_of(J), m, ms, r, n_paired, exitflag, iterations, solve_time, found


@njit
def relaxed_qp(J, xdot, rho, m, ms, r, Hq, f, A, bupper, blower, sense, Hr, fr, Ar, bur, blr, sr):  # noqa: ANN001, ANN201
    """The relaxed QP of :func:`~geoavoid.controllers.qp_problem.build_qp` from the hard one in daqp's buffers.

    x = (qdot, s) (nv + 6): cost diag(W, rho I) with f = (k g, 0); the box of
    qdot, and +-``UNBOUNDED`` on s; the same ``r`` distance rows (zero on s);
    the task ``J qdot + s = xdot`` (sense 5). The layout is the one
    :func:`~geoavoid.solvers.daqp` gives ``daqp.solve`` from the plain path's
    problem, lower bounds of equalities included, so both solve the same QP.
    Returns (m, ms) of the relaxed QP.
    """  # pragma: no cover - compiled
    nv = J.shape[1]
    n = nv + 6
    for i in range(n):
        fr[i] = f[i] if i < nv else 0.0
        for j in range(n):
            Hr[i, j] = 0.0
    for i in range(nv):
        for j in range(nv):
            Hr[i, j] = Hq[i, j]
    for i in range(6):
        Hr[nv + i, nv + i] = rho
    ms_r = n if ms else 0
    for i in range(ms):
        bur[i], blr[i], sr[i] = bupper[i], blower[i], 0
    for i in range(ms, ms_r):
        bur[i], blr[i], sr[i] = UNBOUNDED, -UNBOUNDED, 0
    for i in range(r):
        for v in range(n):
            Ar[i, v] = A[i, v] if v < nv else 0.0
        bur[ms_r + i], blr[ms_r + i], sr[ms_r + i] = bupper[ms + i], -1e30, 0
    for i in range(6):
        for v in range(nv):
            Ar[r + i, v] = J[i, v]
        for j in range(6):
            Ar[r + i, nv + j] = 1.0 if i == j else 0.0
        bur[ms_r + r + i], blr[ms_r + r + i], sr[ms_r + r + i] = xdot[i], -1e30, 5
    return ms_r + r + 6, ms_r


class CompiledScene:
    """The scene as the compiled routines take it, their buffers, and a step's context from them.

    The base of both fused steps, and the Python path of a compiled plan: its
    :meth:`context` calls the same routines one at a time (the point
    Jacobians from the joint Jacobians, the pairs, eq. 16), so a step the
    kernel hands back is taken on the same values. Witness rows are written
    only within lambda or the influence distance (eq. 16 reads them within
    lambda), and the gradient rows and rates only within the controller's
    influence distance (the QP's rows), the only ones read; there is no
    :class:`~geoavoid.geometry.distance.Proximity`
    (:func:`~geoavoid.engine.simulation.evaluate` gives it).
    """

    def __init__(self, scenario: Scenario, controller: Controller, p0: np.ndarray | None = None,
                 R0: np.ndarray | None = None) -> None:  # fmt: skip
        check_margin(scenario, controller)
        robot, pairs, potential = scenario.robot, scenario.pairs, scenario.potential
        self.scenario = scenario
        row_cutoff = -np.inf  # no pair's gradient rows are read without distance rows
        settings = getattr(controller, "settings", None)
        if settings is not None and settings.rows.form != "none":
            row_cutoff = settings.rows.influence_distance
        #: The scene as the kernels take it: the pair model's packed arrays (its
        #: obstacle buffers are refreshed in place each step), w_i kp, H_i, every pair's index, the witness
        #: cutoff and the gradient rows' cutoff [m] (:func:`~geoavoid.collision.pairs.evaluate_pairs`).
        self.scene = (
            pairs.table, pairs.radius, pairs.body_params, pairs.shape_data, pairs.body_velocity,
            scenario.scaled_weights, np.empty(pairs.n_pairs), np.arange(pairs.n_pairs),
            float(max(potential.threshold, row_cutoff)), float(row_cutoff),
            *pairs.culling(),
        )  # fmt: skip
        self._threshold = (potential.threshold, potential.threshold_on == "centre")  # lam, on the centre
        n_points = len(robot.point_frame_ids)
        self._kinematics = (np.empty((n_points, 3)), np.empty((n_points, 3, robot.nv)))  # filled every step
        self.gap, self.centre, self.grad, self.centre_grad, self.witness, self.ff = pairs.buffers(robot.nv)
        if scenario.task is not None and (p0 is None or R0 is None):  # its desired pose starts at the pose at q0
            kin0 = robot.kinematics(scenario.q0)
            p0, R0 = kin0.ee_position, kin0.ee_rotation
        self.p0, self.R0 = p0, R0
        self._row_names: dict[bytes, tuple[str, ...]] = {}  # the names of each set of pairs with a distance row

    def context(self, q: np.ndarray, t: float, step: int, xdot: np.ndarray | None = None,
                ) -> tuple[ControlContext, np.ndarray | None]:  # fmt: skip
        """The :class:`~geoavoid.controllers.base.ControlContext` at ``q``, time ``t`` [s], and the pose error.

        As :func:`~geoavoid.engine.simulation.evaluate` gives them, from the compiled
        routines: ``xdot`` [m/s, rad/s] instead of the task's command; for a
        task stack the error is None and the context holds every task's.
        """
        scenario, robot = self.scenario, self.scenario.robot
        scenario.pairs.obstacle_state(t)
        P, JP, J, p_ee, R_ee = robot.kinematic_arrays(q, self._kinematics)
        per_pair = self.scene[6]
        per_pair.fill(0.0)  # potential_sum writes the pairs it sums alone (the broad phase's exact pairs)
        H, g = _distances_and_potential(P, JP, self.scene, *self._threshold, self.gap, self.centre, self.witness)
        if self.scene[9] > -np.inf:  # the rows' cutoff: a controller with distance rows reads their gradients
            _gradients(self.scene, JP, self.gap, self.witness, self.grad, self.centre_grad, self.ff)
        kin = KinematicState(q, p_ee, R_ee, J, P, JP, robot.link_start_index, robot.link_end_index)
        witness = PairWitness(self.witness, self.scene[0], JP)
        pairs = PairDistances(self.gap, self.grad, self.centre, self.centre_grad, None, self.ff, witness)  # type: ignore[arg-type]
        common = {"step": step, "t": t, "dt": scenario.dt, "q": q, "kin": kin, "pairs": pairs,
                  "potential": PotentialValue(float(H), g, per_pair, per_pair > 0), "q_min": robot.box_lower,
                  "q_max": robot.box_upper, "qdot_max": robot.qdot_max, "pair_names": scenario.pairs.names,
                  "q_box": robot.box_coordinates(q), "qddot_max": robot.qddot_max}  # fmt: skip
        if scenario.stack is not None:
            return ControlContext(xdot=np.zeros(0), stack=scenario.stack.evaluate(robot, q, t), **common), None
        task = scenario.task
        assert task is not None
        error = task.pose_error(t, p_ee, R_ee, self.p0, self.R0)
        xdot = task.command(t, error) if xdot is None else np.asarray(xdot, dtype=float)
        return ControlContext(xdot=xdot, **common), error


    def _active_names(self, row_pairs: np.ndarray, n_paired: int) -> tuple[str, ...]:
        """Names of the pairs with a distance row this step, the first ``n_paired`` of ``row_pairs`` (cached).

        The kernels write the pairs' indices into ``row_pairs``; the same few sets recur.
        """
        if n_paired == 0:
            return ()
        row_pairs = row_pairs[:n_paired]
        key = row_pairs.tobytes()
        names = self._row_names.get(key)
        if names is None:
            names = self._row_names[key] = tuple(self.scenario.pairs.names[i] for i in row_pairs)
        return names


class FusedStep(CompiledScene):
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
        ModelError: If a QP weight vector does not have one entry per joint, or the broad phase margin is below
            the controller's influence distance.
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
        super().__init__(scenario, controller, p0, R0)
        robot, pairs = scenario.robot, scenario.pairs
        self.controller, self.plan = controller, plan
        self.handed_back = ""  # why the last step returned None
        n_pairs, nv = pairs.n_pairs, robot.nv
        self.k = plan.k
        self.damping = plan.damping.packed()
        if plan.kind == "qp":
            s = plan.settings
            self.W, self.limits = compiled_box_and_weights(s, robot, controller.name)  # as build_qp reads them
            self.rows = s.rows.packed(scenario.dt)
            self.row_pairs = np.zeros(n_pairs, dtype=np.int64)  # the pair of each distance row (the kernel's)
            # Constraints: box, one row per pair at most, the task equality.
            self.qp = daqp_c.DenseQP(nv, nv + n_pairs + 6)
            self._qp_arrays = (self.qp.H, self.qp.f, self.qp.A, self.qp.bupper, self.qp.blower, self.qp.sense)
            # on_failure's first action relax: the QP again with the task slack, compiled too (relaxed_qp)
            self.relaxed = None if s.on_failure[0] != "relax" else daqp_c.DenseQP(nv + 6, nv + 6 + n_pairs + 6)
            self.rho = s.rho
            self._clock = monotonic_clock()  # the solve is timed in the kernel (capabilities: there is one)

    def step(self, q: np.ndarray, t: float, xdot: np.ndarray | None = None,
             qdot_previous: np.ndarray | None = None,
             out: tuple[np.ndarray, np.ndarray] | None = None) -> StepRecord | None:  # fmt: skip
        """The step's :class:`~.record.StepRecord` at ``q``, time ``t`` [s]; None: the plain path takes it.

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
            out: (gap, centre) arrays (P,) to write the record's gaps and
                centre distances into (:func:`~.record.own_pairs`); None: copies.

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
            return self._qp(q, P, JP, J, xdot, error, p_ee, R_ee, out)
        start = time.perf_counter()
        qdot, H, sigma_min, code = _solve_kernel(
            P, JP, J, self.scene, *self._threshold, xdot, self.k, self.damping, self.gap, self.centre, self.witness,
        )  # fmt: skip
        if code:
            self.handed_back = HANDED_BACK[int(code)]
            return None
        solve_time = time.perf_counter() - start
        gap, centre = own_pairs(self.gap, self.centre, out)
        return StepRecord(qdot, gap, centre, H, sigma_min, solve_time=solve_time, error=error,
                          ee_position=p_ee, ee_rotation=R_ee)  # fmt: skip

    def _qp(self, q, P, JP, J, xdot, error, p_ee, R_ee, out) -> StepRecord | None:
        """The QP of :func:`~geoavoid.controllers.qp.build_qp`, hard task, solved by daqp's C entry point."""
        start = time.perf_counter()
        H, sigma_min, m, ms, n_rows, n_paired, exitflag, iterations, solve_time, found = _qp_kernel(
            P, JP, J, self.scene, *self._threshold, xdot, self.k, self.W, self.rows, q, self.limits, self.gap,
            self.centre, self.grad, self.centre_grad, self.witness, self.ff, self.row_pairs, self.qp.handle,
            self.qp.default_eps_prox, self._clock,
        )  # fmt: skip
        build = time.perf_counter() - start - solve_time
        if not found and self.relaxed is not None:  # on_failure's relax, as the plain path takes it
            start = time.perf_counter()
            r = self.relaxed
            m_r, ms_r = relaxed_qp(J, xdot, self.rho, m, ms, n_rows, *self._qp_arrays, r.H, r.f, r.A, r.bupper,
                                   r.blower, r.sense)  # fmt: skip
            build += time.perf_counter() - start
            start = time.perf_counter()
            exit_r, iterations_r = r.solve(m_r, ms_r)
            solve_time += time.perf_counter() - start
            x_r = r.x.copy()
            if exit_r > 0 and _all_finite(x_r):
                nv = J.shape[1]
                gap, centre = own_pairs(self.gap, self.centre, out)
                return StepRecord(x_r[:nv], gap, centre, H, sigma_min, "relaxed", build,
                                  solve_time, iterations_r, self._active_names(self.row_pairs, n_paired),
                                  float(np.linalg.norm(x_r[nv:])), "relax", exit_message(exitflag), error=error,
                                  ee_position=p_ee, ee_rotation=R_ee)  # fmt: skip
        if not found:  # the plain controller takes the step and applies the rest of its failure policy
            self.handed_back = HANDED_BACK[1 if exitflag <= 0 else 3]
            return None
        gap, centre = own_pairs(self.gap, self.centre, out)
        return StepRecord(self.qp.x.copy(), gap, centre, H, sigma_min, build_time=build,
                          solve_time=solve_time,
                          iterations=iterations, active_rows=self._active_names(self.row_pairs, n_paired), error=error,
                          ee_position=p_ee, ee_rotation=R_ee)  # fmt: skip
