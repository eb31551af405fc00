r"""The fused fast path: one closed-loop step in one compiled kernel.

For any scene with at least one (link, obstacle) pair and a minimum-norm,
gradient projection or daqp QP controller, :class:`FusedStep` does what
:func:`~geoavoid.simulation.evaluate` and the controller's ``step`` do, with
the same formulas: the distances (spheres in closed form, cylinders with the
plain path's own compiled routine), the potential (eq. 16) and the damped
pseudo-inverse, or the QP's arrays, run in one numba-compiled function, which
writes the QP straight into daqp's own buffers (:class:`~geoavoid.daqp_c.DenseQP`);
the C solver is then called through ctypes. Only the Pinocchio calls, the task
twist and that call stay in Python.

The plain path stays the reference: ``tests/test_fast_path.py`` checks that
both give the same trajectories to 1e-10 on the paper scenarios, the cylinder
scenes and the Panda. A step the kernel cannot take as the plain path would (a
sphere centre on a link axis, a QP that daqp does not solve at the first
attempt) is handed back to the plain path, so failure policies behave exactly
as documented there.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from . import daqp_c
from ._compiled import HAVE_NUMBA, njit
from .controllers.base import Controller
from .controllers.gradient_projection import GradientProjection
from .controllers.linalg import Damping
from .controllers.minimum_norm import MinimumNorm
from .controllers.qp import UNBOUNDED, QPController
from .geometry.distance import _any_perpendicular_scalar, capsule_cylinder_pair, segment_segment_pair
from .scenario import Scenario

_METHOD = {"none": 0, "constant": 1, "adaptive": 2}
_FORM = {"none": 0, "linearized": 1, "damper": 2}


@njit
def _normal_gradient(out, nx, ny, nz, t, JP, i, j):  # pragma: no cover - compiled
    """``out[:] = -n^T ((1-t) J_i + t J_j)`` [m/rad]: the gradient of a distance along n at p(t)."""
    for v in range(JP.shape[2]):
        ja = nx * JP[i, 0, v] + ny * JP[i, 1, v] + nz * JP[i, 2, v]
        jb = nx * JP[j, 0, v] + ny * JP[j, 1, v] + nz * JP[j, 2, v]
        out[v] = -((1.0 - t) * ja + t * jb)


@njit
def _sphere_pairs(P, JP, pair_points, sphere_index, spheres, gap, centre, grad):  # pragma: no cover - compiled
    """Clamped projection of each sphere centre on its link segment (paper eq. 1).

    ``pair_points[p]`` are the indices of pair p's link end points in ``P``;
    ``sphere_index[s]`` is the pair of sphere row s, ``spheres[s]`` = (centre
    x, y, z [m], sphere radius [m], link radius r0 [m]). Written with scalar
    loops: no temporary arrays per pair. False: a centre on an axis.
    """
    for s in range(sphere_index.shape[0]):
        p = sphere_index[s]
        i, j = pair_points[p, 0], pair_points[p, 1]
        ux, uy, uz = P[j, 0] - P[i, 0], P[j, 1] - P[i, 1], P[j, 2] - P[i, 2]
        wx, wy, wz = spheres[s, 0] - P[i, 0], spheres[s, 1] - P[i, 1], spheres[s, 2] - P[i, 2]
        uu = ux * ux + uy * uy + uz * uz
        t = (wx * ux + wy * uy + wz * uz) / uu if uu > 0.0 else 0.0
        t = min(max(t, 0.0), 1.0)
        dx, dy, dz = wx - t * ux, wy - t * uy, wz - t * uz
        dist = np.sqrt(dx * dx + dy * dy + dz * dz)
        if dist < 1e-15:
            return False  # centre on the axis: the plain path picks the normal
        _normal_gradient(grad[p], dx / dist, dy / dist, dz / dist, t, JP, i, j)
        centre[p] = dist
        gap[p] = dist - spheres[s, 3] - spheres[s, 4]
    return True


@njit
def _cylinder_pairs(P, JP, pair_points, cylinder_index, cylinders, gap, centre, grad, centre_grad):  # noqa: D417
    """Capsule - finite solid cylinder pairs with the plain path's routines.

    The gap from :func:`~geoavoid.geometry.distance.capsule_cylinder_pair`
    (the routine of :func:`~geoavoid.geometry.distance.capsule_cylinder`),
    the centre distance from the link segment to the axis segment
    (:func:`~geoavoid.geometry.distance.segment_segment_pair`).
    ``cylinders[c]`` = (base x, y, z [m], top x, y, z [m], radius [m], link
    radius r0 [m]) of pair ``cylinder_index[c]``.
    """
    for c in range(cylinder_index.shape[0]):
        p = cylinder_index[c]
        i, j = pair_points[p, 0], pair_points[p, 1]
        a, b, base, top = P[i], P[j], cylinders[c, 0:3], cylinders[c, 3:6]
        t, sdf, _, _, _, gx, gy, gz = capsule_cylinder_pair(a, b, base, top, cylinders[c, 6])
        gap[p] = sdf - cylinders[c, 7]
        _normal_gradient(grad[p], -gx, -gy, -gz, t, JP, i, j)  # the normal is minus the sdf gradient
        s, r = segment_segment_pair(a, b, base, top)
        dx = base[0] + r * (top[0] - base[0]) - (a[0] + s * (b[0] - a[0]))
        dy = base[1] + r * (top[1] - base[1]) - (a[1] + s * (b[1] - a[1]))
        dz = base[2] + r * (top[2] - base[2]) - (a[2] + s * (b[2] - a[2]))
        dist = np.sqrt(dx * dx + dy * dy + dz * dz)
        if dist > 1e-15:
            nx, ny, nz = dx / dist, dy / dist, dz / dist
        else:  # the link crosses the axis: any normal of the link
            nx, ny, nz = _any_perpendicular_scalar(b[0] - a[0], b[1] - a[1], b[2] - a[2])
        centre[p] = dist
        _normal_gradient(centre_grad[p], nx, ny, nz, s, JP, i, j)


@njit
def _pairs(P, JP, pair_points, sphere_index, spheres, cylinder_index, cylinders, gap, centre, grad, centre_grad):
    """Every pair: gaps, centre distances and both gradients [m/rad]; False to hand the step back."""  # noqa: D417
    if not _sphere_pairs(P, JP, pair_points, sphere_index, spheres, gap, centre, grad):
        return False
    for s in range(sphere_index.shape[0]):  # for spheres both gradients are one
        centre_grad[sphere_index[s]] = grad[sphere_index[s]]
    _cylinder_pairs(P, JP, pair_points, cylinder_index, cylinders, gap, centre, grad, centre_grad)
    return True


@njit
def _potential(d, grad_d, wk, lam):  # pragma: no cover - compiled
    """Eq. 16 summed over pairs: H and its gradient [1/rad]."""
    H = 0.0
    g = np.zeros(grad_d.shape[1])
    for p in range(d.shape[0]):
        ex = d[p] - lam
        if ex <= 0.0:
            H += wk[p] * ex * ex
            for v in range(g.shape[0]):
                g[v] += 2.0 * wk[p] * ex * grad_d[p, v]
    return H, g


@njit
def _all_finite(x):  # pragma: no cover - compiled
    """Whether every entry of x is finite."""
    for v in x.flat:
        if not np.isfinite(v):
            return False
    return True


@njit
def _gram(J):  # pragma: no cover - compiled
    """:math:`J J^T` by loops (no BLAS call for a 6 x n product)."""
    m, n = J.shape
    G = np.empty((m, m))
    for i in range(m):
        for j in range(i + 1):
            acc = 0.0
            for k in range(n):
                acc += J[i, k] * J[j, k]
            G[i, j] = acc
            G[j, i] = acc
    return G


@njit
def _cholesky_solve(M, v):  # pragma: no cover - compiled
    """:math:`M^{-1} v` for a symmetric positive definite M, by Cholesky; None if a pivot is not > 0."""
    n = M.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        acc = M[j, j]
        for k in range(j):
            acc -= L[j, k] * L[j, k]
        if not acc > 0.0:
            return None
        L[j, j] = np.sqrt(acc)
        for i in range(j + 1, n):
            acc = M[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc / L[j, j]
    y = np.empty(n)
    for i in range(n):  # L y = v
        acc = v[i]
        for k in range(i):
            acc -= L[i, k] * y[k]
        y[i] = acc / L[i, i]
    for i in range(n - 1, -1, -1):  # L^T x = y
        acc = y[i]
        for k in range(i + 1, n):
            acc -= L[k, i] * y[k]
        y[i] = acc / L[i, i]
    return y


@njit
def _damped_solve(J, v, method, mu, epsilon):  # pragma: no cover - compiled
    """:math:`J^\\# v` as in :func:`~geoavoid.controllers.linalg.apply_damped_pseudoinverse`.

    :math:`J^T (J J^T + \\mu^2 I)^{-1} v`, the solve by Cholesky; rank
    deficiency (or a failed pivot) hands the step to the plain path's SVD.
    """
    JJt = _gram(J)
    eig = np.linalg.eigvalsh(JJt)
    sigma_min = np.sqrt(max(eig[0], 0.0))
    mu2 = 0.0
    if method == 1:
        mu2 = mu * mu
    elif method == 2 and sigma_min < epsilon:
        mu2 = (1.0 - (sigma_min / epsilon) ** 2) * mu * mu
    if mu2 == 0.0 and eig[0] <= 1e-12 * max(eig[-1], 1.0):
        return np.empty(0), sigma_min, False  # rank deficient: the plain path's SVD
    for i in range(JJt.shape[0]):
        JJt[i, i] += mu2
    y = _cholesky_solve(JJt, v)
    if y is None:
        return np.empty(0), sigma_min, False
    return J.T @ y, sigma_min, True


@njit
def _qp_fill(W, k, g, J, xdot, gap, grad, rows, q, limits, active, Hq, f, A, bupper, blower, sense):  # noqa: D417
    """Write the QP of :func:`~geoavoid.controllers.qp.build_qp` (hard task) into daqp's buffers.

    Simple bounds first when ``limits`` is (q_min [rad], q_max [rad], speed
    limit [rad/s]) per joint (no rows: no box), as in
    :func:`~geoavoid.controllers.qp.velocity_bounds`; then the distance rows
    of the pairs inside the influence distance; then the task equality (sense
    5). ``rows`` is (form 0 none / 1 linearised / 2 damper, d_safe [m],
    d_in [m], xi [m/s], dt [s]). Returns (number of constraints m, number of
    simple bounds ms, number of distance rows).
    """
    nv = J.shape[1]
    form, d_safe, d_in, xi, dt = rows[0], rows[1], rows[2], rows[3], rows[4]
    ms = nv if limits.shape[0] else 0
    for i in range(nv):
        for j in range(nv):
            Hq[i, j] = 0.0
        Hq[i, i] = W[i]
        f[i] = k * g[i]
    for i in range(ms):  # clip((q_lim - q) / dt, -v, v), and lb <= ub
        v = limits[2, i]
        lower = min(max((limits[0, i] - q[i]) / dt, -v), v)
        upper = min(max((limits[1, i] - q[i]) / dt, -v), v)
        blower[i] = min(lower, upper)
        bupper[i] = upper
        sense[i] = 0
    r = 0
    for p in range(gap.shape[0]):
        active[p] = form != 0.0 and gap[p] < d_in
        if active[p]:
            for v in range(nv):
                A[r, v] = -grad[p, v]
            if form == 1.0:
                bupper[ms + r] = (gap[p] - d_safe) / dt  # [m/s]
            else:
                bupper[ms + r] = xi * (gap[p] - d_safe) / (d_in - d_safe)  # [m/s]
            blower[ms + r] = -1e30
            sense[ms + r] = 0
            r += 1
    for i in range(J.shape[0]):
        for v in range(nv):
            A[r + i, v] = J[i, v]
        bupper[ms + r + i] = xdot[i]
        blower[ms + r + i] = xdot[i]
        sense[ms + r + i] = 5
    return ms + r + J.shape[0], ms, r


@njit
def _gp_kernel(P, JP, J, scene, lam, use_centre, xdot, k, damping, gap, centre, grad, centre_grad):
    """Distances, eq. 16 and :math:`J^\\#(\\dot x + k J g) - k g` in one call (k = 0: min-norm).

    ``scene`` is (pair_points, sphere_index, spheres, cylinder_index,
    cylinders, weights) as :class:`FusedStep` builds it; ``damping`` is
    (method 0 none / 1 constant / 2 adaptive, mu, epsilon). Returns (qdot, H,
    sigma_min, code): code 0 ok, 1 a degenerate pair, 2 rank deficient, 3 a
    non-finite velocity.
    """  # pragma: no cover - compiled
    pair_points, sphere_index, spheres, cylinder_index, cylinders, weights = scene
    if not _pairs(P, JP, pair_points, sphere_index, spheres, cylinder_index, cylinders, gap, centre, grad, centre_grad):
        return np.empty(0), 0.0, 0.0, 1
    H, g = _potential(centre, centre_grad, weights, lam) if use_centre else _potential(gap, grad, weights, lam)
    x, sigma_min, ok = _damped_solve(J, xdot + k * (J @ g), int(damping[0]), damping[1], damping[2])
    if not ok:
        return np.empty(0), H, sigma_min, 2
    qdot = x - k * g
    if not _all_finite(qdot):
        return np.empty(0), H, sigma_min, 3
    return qdot, H, sigma_min, 0


@njit
def _qp_kernel(
    P,
    JP,
    J,
    scene,
    lam,
    use_centre,
    xdot,
    k,
    W,
    rows,
    q,
    limits,
    gap,
    centre,
    grad,
    centre_grad,
    active,
    Hq,
    f,
    A,
    bupper,
    blower,
    sense,
):  # pragma: no cover - compiled
    """Distances, eq. 16 and the QP in daqp's buffers (:func:`_qp_fill`) in one call.

    Returns (ok, H, sigma_min, m, ms, n_rows); ok False: a degenerate pair.
    """
    pair_points, sphere_index, spheres, cylinder_index, cylinders, weights = scene
    if not _pairs(P, JP, pair_points, sphere_index, spheres, cylinder_index, cylinders, gap, centre, grad, centre_grad):
        return False, 0.0, 0.0, 0, 0, 0
    H, g = _potential(centre, centre_grad, weights, lam) if use_centre else _potential(gap, grad, weights, lam)
    m, ms, n_rows = _qp_fill(W, k, g, J, xdot, gap, grad, rows, q, limits, active, Hq, f, A, bupper, blower, sense)
    sigma_min = np.sqrt(max(np.linalg.eigvalsh(_gram(J))[0], 0.0))
    return True, H, sigma_min, m, ms, n_rows


class FusedResult(NamedTuple):
    """What one fused step measured and commanded (as the plain path records it).

    ``qdot`` is always finite (a step that would not be is handed back).
    ``error`` is None in open loop (no feedback): the command does not need it,
    so the record computes it afterwards from ``ee_position`` and ``ee_rotation``.
    """

    qdot: np.ndarray
    gap: np.ndarray
    centre: np.ndarray
    H: float
    error: np.ndarray | None
    ee_position: np.ndarray
    ee_rotation: np.ndarray
    sigma_min: float
    status: str
    build_time: float
    solve_time: float
    iterations: int
    active_rows: tuple[str, ...]
    slack_norm: float = 0.0  # the fused QP has a hard task
    fallback: str = ""  # a step that needs a fallback is handed back


def eligible(scenario: Scenario, controller: Controller) -> bool:
    """Whether :class:`FusedStep` can run ``controller`` on ``scenario``.

    The QP needs daqp's C entry point (:func:`geoavoid.daqp_c.library`), cold
    started and with its default settings.
    """
    if not HAVE_NUMBA or scenario.pairs.n_pairs == 0:
        return False
    if isinstance(controller, (MinimumNorm, GradientProjection)):
        return controller.fast
    if isinstance(controller, QPController):
        s = controller.settings
        return (
            s.fast
            and s.solver == "daqp"
            and s.task == "hard"
            and not s.solver_settings
            and not s.use_warm_start
            and daqp_c.library() is not None
        )
    return False


class FusedStep:
    """One closed-loop step of an eligible (scenario, controller), fused.

    Args:
        scenario: A scenario with at least one (link, obstacle) pair.
        controller: A fast :class:`MinimumNorm`, :class:`GradientProjection`, or
            :class:`QPController` on daqp with a hard task (see :func:`eligible`).
        p0: Initial end-effector position [m] (the task's desired pose starts
            there); default the pose at ``scenario.q0``.
        R0: Initial end-effector rotation; default the one at ``scenario.q0``.

    Raises:
        ValueError: If :func:`eligible` says no.
    """

    def __init__(
        self, scenario: Scenario, controller: Controller, p0: np.ndarray | None = None, R0: np.ndarray | None = None
    ) -> None:
        if not eligible(scenario, controller):
            raise ValueError(f"{controller.name}: the fused step does not apply on {scenario.name} (see eligible)")
        robot, pairs = scenario.robot, scenario.pairs
        if p0 is None or R0 is None:
            kin0 = robot.kinematics(scenario.q0)
            p0, R0 = kin0.ee_position, kin0.ee_rotation
        self.scenario, self.controller = scenario, controller
        potential = scenario.potential
        s_idx, c_idx = pairs.sphere_pairs, pairs.cylinder_pairs
        # The scene as the kernels take it: (pair_points, sphere_index, spheres, cylinder_index, cylinders, weights).
        link_ends = [robot._start_index[pairs.link_index], robot._end_index[pairs.link_index]]
        self.scene = (
            np.column_stack(link_ends).astype(np.int64),
            s_idx.astype(np.int64),
            np.column_stack([pairs._sphere_center, pairs._sphere_radius, pairs.r0[s_idx]]).astype(float),
            c_idx.astype(np.int64),
            np.column_stack([pairs._cyl_base, pairs._cyl_top, pairs._cyl_radius, pairs.r0[c_idx]]).astype(float),
            np.ascontiguousarray(potential.weights * potential.kp, dtype=float),
        )
        self._threshold = (potential.threshold, potential.threshold_on == "centre")  # lam, on the centre
        self.p0, self.R0 = p0, R0
        self.names = pairs.names
        n_points = len(robot._point_ids)
        self._kinematics = (np.empty((n_points, 3)), np.empty((n_points, 3, robot.nv)))  # filled every step
        n_pairs = pairs.n_pairs
        self.gap, self.centre = np.empty(n_pairs), np.empty(n_pairs)
        self.grad, self.centre_grad = np.empty((n_pairs, robot.nv)), np.empty((n_pairs, robot.nv))
        self.unlimited = bool(
            robot.qdot_max.min() >= UNBOUNDED and robot.q_max.min() >= UNBOUNDED and robot.q_min.max() <= -UNBOUNDED
        )
        if isinstance(controller, QPController):
            s = controller.settings
            self.k = s.k
            self.W = np.broadcast_to(np.asarray(s.weight, dtype=float), (robot.nv,)).copy()
            self.rows = np.array(
                [_FORM[s.rows.form], s.rows.safe_distance, s.rows.influence_distance, s.rows.xi, scenario.dt]
            )
            # The box of velocity_bounds: (q_min, q_max, speed limit), or no rows for no box.
            box = s.joint_limits and not self.unlimited
            self.limits = (
                np.vstack([robot.q_min, robot.q_max, np.minimum(robot.qdot_max, UNBOUNDED)])
                if box
                else np.zeros((0, robot.nv))
            )
            self.active = np.zeros(n_pairs, dtype=np.bool_)
            # Constraints: box, one row per pair at most, the task equality.
            self.qp = daqp_c.DenseQP(robot.nv, robot.nv + n_pairs + 6)
            self._qp_arrays = (self.qp.H, self.qp.f, self.qp.A, self.qp.bupper, self.qp.blower, self.qp.sense)
            self._row_names: dict[bytes, tuple[str, ...]] = {}
            damping = Damping()
        else:
            self.k = controller.k if isinstance(controller, GradientProjection) else 0.0
            damping = controller.damping  # type: ignore[attr-defined]
        self.damping = np.array([_METHOD[damping.method], damping.mu, damping.epsilon], dtype=float)

    def step(self, q: np.ndarray, t: float, xdot: np.ndarray | None = None) -> FusedResult | None:
        """The step at ``q``, time ``t`` [s]; None when the plain path must take it.

        Args:
            q: Configuration [rad].
            t: Time [s], for the scenario task's twist and pose.
            xdot: The task twist to command [m/s, rad/s] instead of the
                scenario task's; the result's ``error`` is then None.

        A velocity that would not be finite is handed back too: the plain path
        records it as ``nonfinite`` and holds still.
        """
        P, JP, J, p_ee, R_ee = self.scenario.robot.kinematic_arrays(q, self._kinematics)
        task = self.scenario.task
        if xdot is not None:
            error = None
            xdot = np.asarray(xdot, dtype=float)
        elif task.feedback_gain == 0.0:
            error = None  # open loop: computed afterwards, for the record only
            xdot = task.desired_twist(t)
        else:
            error = task.pose_error(t, p_ee, R_ee, self.p0, self.R0)
            xdot = task.command(t, error)
        if isinstance(self.controller, QPController):
            return self._qp(q, P, JP, J, xdot, error, p_ee, R_ee)
        start = time.perf_counter()
        qdot, H, sigma_min, code = _gp_kernel(
            P, JP, J, self.scene, *self._threshold, xdot, self.k, self.damping, self.gap, self.centre, self.grad,
            self.centre_grad,
        )  # fmt: skip
        if code:
            return None
        return FusedResult(
            qdot,
            self.gap.copy(),
            self.centre.copy(),
            H,
            error,
            p_ee,
            R_ee,
            sigma_min,
            "ok",
            0.0,
            time.perf_counter() - start,
            -1,
            (),
        )

    def _qp(self, q, P, JP, J, xdot, error, p_ee, R_ee) -> FusedResult | None:
        """The QP of :func:`~geoavoid.controllers.qp.build_qp`, hard task, solved by daqp's C entry point."""
        controller = self.controller
        assert isinstance(controller, QPController)
        start = time.perf_counter()
        qp = self.qp
        ok, H, sigma_min, m, ms, n_rows = _qp_kernel(
            P, JP, J, self.scene, *self._threshold, xdot, self.k, self.W, self.rows, q, self.limits, self.gap,
            self.centre, self.grad, self.centre_grad, self.active, *self._qp_arrays,
        )  # fmt: skip
        if not ok:
            return None
        build = time.perf_counter() - start
        start = time.perf_counter()
        exitflag, iterations = qp.solve(m, ms)
        solve_time = time.perf_counter() - start
        x = qp.x.copy()
        if exitflag <= 0 or not _all_finite(x):
            return None  # the plain controller takes the step and applies its failure policy
        return FusedResult(
            x, self.gap.copy(), self.centre.copy(), H, error, p_ee, R_ee, sigma_min, "ok", build, solve_time,
            iterations, self._active_names(n_rows),
        )  # fmt: skip

    def _active_names(self, n_rows: int) -> tuple[str, ...]:
        """Names of the pairs with a distance row this step (the same few sets recur: cached)."""
        if n_rows == 0:
            return ()
        key = self.active.tobytes()
        names = self._row_names.get(key)
        if names is None:
            names = self._row_names[key] = tuple(self.names[i] for i in np.flatnonzero(self.active))
        return names
