r"""The fused fast path: one closed-loop step of an all-sphere scene in one compiled kernel.

For scenes whose obstacles are all spheres, with a minimum-norm, gradient
projection or daqp QP controller, :class:`FusedStep` does what
:func:`~geoavoid.simulation.evaluate` and the controller's ``step`` do, with
the same formulas, but the distances, the potential (eq. 16) and the damped
pseudo-inverse run in one numba-compiled function, and the QP goes straight
to daqp. Only the Pinocchio calls and the daqp call stay in Python.

The plain path stays the reference: ``tests/test_fast_path.py`` checks that
both give the same trajectories to 1e-10 on the paper scenarios. A QP step
that daqp does not solve at the first attempt is handed back to the plain
controller, so failure policies behave exactly as documented there.
"""

from __future__ import annotations

import logging
import math
import time
from typing import NamedTuple

import numpy as np

from .controllers.base import Controller
from .controllers.gradient_projection import GradientProjection
from .controllers.linalg import Damping
from .controllers.minimum_norm import MinimumNorm
from .controllers.qp import UNBOUNDED, QPController, velocity_bounds
from .scenario import Scenario

logger = logging.getLogger(__name__)

try:  # numba is a dependency; without it the plain path runs.
    import numba

    _njit = numba.njit(cache=True)
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only without numba
    HAVE_NUMBA = False

    def _njit(f):  # type: ignore[no-untyped-def]
        return f


_METHOD = {"none": 0, "constant": 1, "adaptive": 2}
_FORM = {"none": 0, "linearized": 1, "damper": 2}


@_njit
def _sphere_pairs(P, JP, si, ei, c, R, r0, gap, centre, grad):  # pragma: no cover - compiled
    """Clamped projection of each sphere centre on its link segment (paper eq. 1).

    Written with scalar loops: no temporary arrays per pair.
    """
    nv = JP.shape[2]
    for p in range(si.shape[0]):
        i, j = si[p], ei[p]
        ux, uy, uz = P[j, 0] - P[i, 0], P[j, 1] - P[i, 1], P[j, 2] - P[i, 2]
        wx, wy, wz = c[p, 0] - P[i, 0], c[p, 1] - P[i, 1], c[p, 2] - P[i, 2]
        uu = ux * ux + uy * uy + uz * uz
        t = (wx * ux + wy * uy + wz * uz) / uu if uu > 0.0 else 0.0
        t = min(max(t, 0.0), 1.0)
        dx, dy, dz = wx - t * ux, wy - t * uy, wz - t * uz
        dist = np.sqrt(dx * dx + dy * dy + dz * dz)
        if dist < 1e-15:
            return False  # centre on the axis: the plain path picks the normal
        nx, ny, nz = dx / dist, dy / dist, dz / dist
        for v in range(nv):
            ja = nx * JP[i, 0, v] + ny * JP[i, 1, v] + nz * JP[i, 2, v]
            jb = nx * JP[j, 0, v] + ny * JP[j, 1, v] + nz * JP[j, 2, v]
            grad[p, v] = -(ja + t * (jb - ja))  # -n^T ((1-t) J_a + t J_b) [m/rad]
        centre[p] = dist
        gap[p] = dist - R[p] - r0[p]
    return True


@_njit
def _potential(d, grad_d, wk, lam):  # pragma: no cover - compiled
    """Eq. 16 summed over pairs: H and its gradient [1/rad]."""
    H = 0.0
    g = np.zeros(grad_d.shape[1])
    for p in range(d.shape[0]):
        ex = d[p] - lam
        if ex <= 0.0:
            H += wk[p] * ex * ex
            g += (2.0 * wk[p] * ex) * grad_d[p]
    return H, g


@_njit
def _damped_solve(J, v, method, mu, epsilon):  # pragma: no cover - compiled
    """:math:`J^\\# v` as in :func:`~geoavoid.controllers.linalg.apply_damped_pseudoinverse`."""
    JJt = J @ J.T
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
    return J.T @ np.linalg.solve(JJt, v), sigma_min, True


@_njit
def _qp_arrays(W, k, g, J, xdot, gap, grad, form, d_safe, d_in, xi, dt, box, lb, ub):  # pragma: no cover
    """The daqp arrays of the QP of :func:`~geoavoid.controllers.qp.build_qp` (hard task).

    Simple bounds first, then the distance rows of the pairs inside ``d_in``,
    then the task equality (sense 5).
    """
    nv = J.shape[1]
    active = np.zeros(gap.shape[0], dtype=np.bool_)
    if form != 0:
        active = gap < d_in
    m_ineq = int(active.sum())
    ms = nv if box else 0
    m = ms + m_ineq + J.shape[0]
    H = np.zeros((nv, nv))
    for i in range(nv):
        H[i, i] = W[i]
    f = k * g
    A = np.empty((m_ineq + J.shape[0], nv))
    bupper = np.empty(m)
    blower = np.full(m, -1e30)
    sense = np.zeros(m, dtype=np.int32)
    if box:
        for i in range(nv):
            bupper[i] = ub[i]
            blower[i] = lb[i]  # velocity_bounds keeps lb <= ub
    r = 0
    for p in range(gap.shape[0]):
        if active[p]:
            A[r] = -grad[p]
            if form == 1:
                bupper[ms + r] = (gap[p] - d_safe) / dt  # [m/s]
            else:
                bupper[ms + r] = xi * (gap[p] - d_safe) / (d_in - d_safe)  # [m/s]
            r += 1
    for i in range(J.shape[0]):
        A[m_ineq + i] = J[i]
        bupper[ms + m_ineq + i] = xdot[i]
        blower[ms + m_ineq + i] = xdot[i]
        sense[ms + m_ineq + i] = 5
    sigma_min = np.sqrt(max(np.linalg.eigvalsh(J @ J.T)[0], 0.0))
    return H, f, A, bupper, blower, sense, active, sigma_min


@_njit
def _gp_kernel(P, JP, J, si, ei, c, R, r0, wk, lam, use_centre, xdot, k, method, mu, epsilon, gap, centre, grad):
    """Distances, eq. 16 and :math:`J^\\#(\\dot x + k J g) - k g` in one call (k = 0: min-norm).

    Returns (qdot, H, sigma_min, code): code 0 ok, 1 centre on an axis, 2 rank deficient.
    """  # pragma: no cover - compiled
    if not _sphere_pairs(P, JP, si, ei, c, R, r0, gap, centre, grad):
        return np.empty(0), 0.0, 0.0, 1
    H, g = _potential(centre if use_centre else gap, grad, wk, lam)
    x, sigma_min, ok = _damped_solve(J, xdot + k * (J @ g), method, mu, epsilon)
    if not ok:
        return np.empty(0), H, sigma_min, 2
    return x - k * g, H, sigma_min, 0


@_njit
def _qp_kernel(
    P,
    JP,
    J,
    si,
    ei,
    c,
    R,
    r0,
    wk,
    lam,
    use_centre,
    xdot,
    k,
    W,
    form,
    d_safe,
    d_in,
    xi,
    dt,
    box,
    lb,
    ub,
    gap,
    centre,
    grad,
):  # pragma: no cover - compiled
    """Distances, eq. 16 and daqp's arrays (:func:`_qp_arrays`) in one call."""
    if not _sphere_pairs(P, JP, si, ei, c, R, r0, gap, centre, grad):
        return (
            False,
            0.0,
            np.empty((0, 0)),
            np.empty(0),
            np.empty((0, 0)),
            np.empty(0),
            np.empty(0),
            np.empty(0, dtype=np.int32),
            np.empty(0, dtype=np.bool_),
            0.0,
        )
    H, g = _potential(centre if use_centre else gap, grad, wk, lam)
    Hq, f, A, bupper, blower, sense, active, sigma_min = _qp_arrays(
        W, k, g, J, xdot, gap, grad, form, d_safe, d_in, xi, dt, box, lb, ub
    )
    return True, H, Hq, f, A, bupper, blower, sense, active, sigma_min


class FusedResult(NamedTuple):
    """What one fused step measured and commanded (as the plain path records it).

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


def eligible(scenario: Scenario, controller: Controller) -> bool:
    """Whether :class:`FusedStep` can run ``controller`` on ``scenario``."""
    if not HAVE_NUMBA or len(scenario.pairs.cylinder_pairs) or scenario.pairs.n_pairs == 0:
        return False
    if isinstance(controller, (MinimumNorm, GradientProjection)):
        return controller.fast
    if isinstance(controller, QPController):
        s = controller.settings
        return s.fast and s.solver == "daqp" and s.task == "hard" and not s.solver_settings
    return False


class FusedStep:
    """One closed-loop step of an eligible (scenario, controller), fused.

    Args:
        scenario: An all-sphere scenario.
        controller: A fast :class:`MinimumNorm`, :class:`GradientProjection`, or
            :class:`QPController` on daqp with a hard task.
        p0: Initial end-effector position [m] (the task's desired pose starts there).
        R0: Initial end-effector rotation.
    """

    def __init__(self, scenario: Scenario, controller: Controller, p0: np.ndarray, R0: np.ndarray) -> None:
        robot, pairs = scenario.robot, scenario.pairs
        self.scenario, self.controller = scenario, controller
        self.si = robot._start_index[pairs.link_index].astype(np.int64)
        self.ei = robot._end_index[pairs.link_index].astype(np.int64)
        self.c, self.R, self.r0 = pairs._sphere_center, pairs._sphere_radius, pairs.r0
        potential = scenario.potential
        self.wk = potential.weights * potential.kp
        self.lam = potential.threshold
        # For spheres the centre distance is gap + r + r0: same gradient, shifted threshold.
        use_centre = potential.threshold_on == "centre"
        self.p0, self.R0 = p0, R0
        self.names = pairs.names
        # The scene arguments every kernel call takes, in order.
        self._scene = (self.si, self.ei, self.c, self.R, self.r0, self.wk, self.lam, use_centre)
        P = len(self.si)
        self.gap, self.centre, self.grad = np.empty(P), np.empty(P), np.empty((P, robot.nv))
        self.unlimited = bool(
            robot.qdot_max.min() >= UNBOUNDED and robot.q_max.min() >= UNBOUNDED and robot.q_min.max() <= -UNBOUNDED
        )
        if isinstance(controller, QPController):
            self.k = controller.settings.k
            self.W = np.broadcast_to(np.asarray(controller.settings.weight, dtype=float), (robot.nv,)).copy()
            self._no_bounds = np.zeros(robot.nv)
            self._form = _FORM[controller.settings.rows.form]
            damping = Damping()
        else:
            self.k = controller.k if isinstance(controller, GradientProjection) else 0.0
            damping = controller.damping  # type: ignore[attr-defined]
        self.method, self.mu, self.epsilon = _METHOD[damping.method], damping.mu, damping.epsilon

    def step(self, q: np.ndarray, t: float) -> FusedResult | None:
        """The step at ``q``, time ``t`` [s]; None when the plain path must take it."""
        P, JP, J, p_ee, R_ee = self.scenario.robot.kinematic_arrays(q)
        task = self.scenario.task
        if task.feedback_gain == 0.0:
            error = None  # open loop: computed afterwards, for the record only
            xdot = task.desired_twist(t)
        else:
            error = task.pose_error(t, p_ee, R_ee, self.p0, self.R0)
            xdot = task.command(t, error)
        if isinstance(self.controller, QPController):
            return self._qp(q, P, JP, J, xdot, error, p_ee, R_ee)
        start = time.perf_counter()
        qdot, H, sigma_min, code = _gp_kernel(
            P, JP, J, *self._scene, xdot, self.k, self.method, self.mu, self.epsilon, self.gap, self.centre, self.grad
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
        """The daqp QP of :func:`~geoavoid.controllers.qp.build_qp`, hard task, straight to daqp."""
        import daqp

        controller = self.controller
        assert isinstance(controller, QPController)
        s = controller.settings
        start = time.perf_counter()
        nv = J.shape[1]
        rows = s.rows
        box = bool(s.joint_limits and not self.unlimited)
        if box:
            robot = self.scenario.robot
            lb, ub = velocity_bounds(q, robot.q_min, robot.q_max, robot.qdot_max, self.scenario.dt)
        else:
            lb = ub = self._no_bounds
        ok, H, Hq, f, A, bupper, blower, sense, active, sigma_min = _qp_kernel(
            P, JP, J, *self._scene, xdot, s.k, self.W, self._form, rows.safe_distance, rows.influence_distance,
            rows.xi, self.scenario.dt, box, lb, ub, self.gap, self.centre, self.grad,
        )  # fmt: skip
        if not ok:
            return None
        previous = controller._previous
        initvals = previous if s.use_warm_start and previous is not None and len(previous) == nv else None
        build = time.perf_counter() - start
        start = time.perf_counter()
        try:
            x, _, exitflag, info = daqp.solve(Hq, f, A, bupper, blower, sense, primal_start=initvals)
        except Exception:  # noqa: BLE001 - the plain path applies the policy
            return None
        solve_time = time.perf_counter() - start
        if exitflag <= 0 or not math.isfinite(float(x.sum())):  # a sum is finite iff its terms are (or it overflows)
            return None
        controller._previous = x
        names = tuple(map(self.names.__getitem__, np.flatnonzero(active).tolist()))
        iterations = int(info.get("iterations", -1)) if isinstance(info, dict) else -1
        return FusedResult(
            x, self.gap.copy(), self.centre.copy(), H, error, p_ee, R_ee, sigma_min, "ok", build, solve_time,
            iterations, names,
        )  # fmt: skip
