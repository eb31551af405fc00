r"""The pose tasks (frame, position, orientation) and the posture rows of a stack, in one compiled call.

:meth:`geoavoid.tasks.TaskStack.fill` calls :func:`fill_tasks` once for all
of them, on Pinocchio's frame placements (read in place,
:func:`geoavoid.model.placements_view`); the centre of mass, and a posture
task on a joint that is not one-dof (a free-flyer, a planar base, a
continuous joint), keep their Python ``fill``. The pose formulas are those
of :mod:`geoavoid.tasks.frame`, with the frame's
LOCAL_WORLD_ALIGNED Jacobian taken from the joint Jacobians Pinocchio has
computed (WORLD frame, at the world origin):
:math:`J = [v_c + \omega_c \times p;\ \omega_c]` over the columns that move
the frame. The Python ``full_value`` of each task (``pin.log3``,
``getFrameJacobian``) stays the reference it is tested against.
"""

from __future__ import annotations

import math

import numpy as np

from .._compiled import njit, njit_inline

#: Width of a pose task's packed parameter row (see :func:`pack_pose`).
WIDTH = 40


def pack_pose(task) -> np.ndarray:  # noqa: ANN001 - a FrameTask (or Position-, OrientationTask)
    """A pose task's parameters as one row: p0, v, amplitude, f, target p, R0, omega, target R, K."""
    row = np.zeros(WIDTH)
    tr = task.trajectory
    row[1:4] = task.start_position
    row[4:7] = tr.velocity[:3]
    if tr.amplitude is not None:
        row[7:10], row[10], row[11] = tr.amplitude, tr.frequency, 1.0
    if tr.target is not None:
        row[12:15], row[15] = tr.target, 1.0
    row[16:25] = np.asarray(task.start_rotation).ravel()
    row[25:28] = task.angular_velocity
    row[28] = float(task.rotating)
    if task.target_rotation is not None:
        row[29:38], row[38] = np.asarray(task.target_rotation).ravel(), 1.0
    row[39] = task.feedback_gain
    return row


@njit_inline
def _exp3(wx, wy, wz, out):  # noqa: ANN001, ANN202 - compiled
    """Rodrigues: out = exp([w]x) = I + a [w]x + b [w]x^2 (3, 3), with [w]x^2 = w w^T - |w|^2 I.

    Written entry by entry: a loop over a tuple of tuples compiled in about 0.2 s more.
    """
    t2 = wx * wx + wy * wy + wz * wz
    theta = math.sqrt(t2)
    if theta < 1e-12:
        a, b = 1.0, 0.5
    else:
        a, b = math.sin(theta) / theta, (1.0 - math.cos(theta)) / t2
    out[0, 0] = 1.0 + b * (wx * wx - t2)
    out[1, 1] = 1.0 + b * (wy * wy - t2)
    out[2, 2] = 1.0 + b * (wz * wz - t2)
    out[0, 1], out[1, 0] = b * wx * wy - a * wz, b * wx * wy + a * wz
    out[0, 2], out[2, 0] = b * wx * wz + a * wy, b * wx * wz - a * wy
    out[1, 2], out[2, 1] = b * wy * wz - a * wx, b * wy * wz + a * wx


@njit
def log3(R):  # noqa: ANN001, ANN201 - compiled
    r"""The rotation vector of R (3, 3) [rad]: the inverse of :func:`_exp3`, careful near 0 and pi.

    :math:`\theta = \mathrm{atan2}(|v|/2, (\mathrm{tr} R - 1)/2)` with v the skew part: an angle
    from ``acos`` alone, and its sine from that angle, lost up to 7e-8 rad just short of pi (where
    sin(theta) is 1e-4), against Pinocchio's ``log3``.
    """
    vx, vy, vz = R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]
    s = 0.5 * math.sqrt(vx * vx + vy * vy + vz * vz)  # sin(theta)
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)  # cos(theta)
    theta = math.atan2(s, c)
    if theta < 1e-5:  # theta / (2 sin theta) = 1/2 + theta^2 / 12 + ...
        k = 0.5 + theta * theta / 12.0
        return np.array([k * vx, k * vy, k * vz])
    if math.pi - theta > 1e-4:
        k = theta / (2.0 * s)
        return np.array([k * vx, k * vy, k * vz])
    # Near pi: (R + R^T) / 2 = c I + (1 - c) a a^T gives the axis a, the skew part its sign.
    c = min(1.0, max(-1.0, c))
    scale = 1.0 / (1.0 - c)
    i = 0
    best = -1.0
    for j in range(3):
        dj = (R[j, j] - c) * scale
        if dj > best:
            best, i = dj, j
    a = np.empty(3)
    a[i] = math.sqrt(max(best, 0.0))
    for j in range(3):
        if j != i:
            a[j] = 0.5 * (R[i, j] + R[j, i]) * scale / a[i]
    norm = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    sign = -1.0 if vx * a[0] + vy * a[1] + vz * a[2] < 0.0 else 1.0
    return np.array([sign * theta * a[0] / norm, sign * theta * a[1] / norm, sign * theta * a[2] / norm])


@njit
def end_effector_desired_pose(t, p0, R0, twist, amplitude, frequency):  # noqa: ANN001, ANN201 - compiled
    r"""``task:``'s desired pose at time ``t`` [s]: :math:`p_d` (3,) [m] and :math:`R_d` (3, 3).

    :math:`p_d = p_0 + v t + a \sin(2\pi f t)`, :math:`R_d = \exp(\hat\omega t) R_0`
    (:mod:`geoavoid.tasks.end_effector`); ``twist`` is :math:`[v; \omega]`, ``amplitude`` (3,) [m]
    (zeros: none), ``frequency`` [Hz].
    """
    pd = np.empty(3)
    s = math.sin(2.0 * math.pi * frequency * t)
    for i in range(3):
        pd[i] = p0[i] + twist[i] * t + amplitude[i] * s
    Rd = np.empty((3, 3))
    if twist[3] == 0.0 and twist[4] == 0.0 and twist[5] == 0.0:
        for i in range(3):
            for j in range(3):
                Rd[i, j] = R0[i, j]
    else:
        E = np.empty((3, 3))
        _exp3(twist[3] * t, twist[4] * t, twist[5] * t, E)
        for i in range(3):
            for j in range(3):
                Rd[i, j] = E[i, 0] * R0[0, j] + E[i, 1] * R0[1, j] + E[i, 2] * R0[2, j]
    return pd, Rd


@njit
def end_effector_pose_error(t, p, R, p0, R0, twist, amplitude, frequency):  # noqa: ANN001, ANN201 - compiled
    r"""``task:``'s pose error :math:`[p_d(t) - p;\ \log(R_d(t) R^T)]` (6,) [m, rad] at time ``t`` [s].

    The desired pose of :func:`end_effector_desired_pose`. In numpy and Pinocchio's Python API this took
    about 5 us a step.
    """
    pd, Rd = end_effector_desired_pose(t, p0, R0, twist, amplitude, frequency)
    e = np.empty(6)
    for i in range(3):
        e[i] = pd[i] - p[i]
    rotation_error(Rd, R, e)
    return e


@njit_inline
def rotation_error(Rd, R, e):  # noqa: ANN001, ANN201 - compiled
    r""":math:`\log(R_d R^T)` (3,) [rad] into ``e[3:6]``: the angular part of a pose error."""
    M = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            M[i, j] = Rd[i, 0] * R[j, 0] + Rd[i, 1] * R[j, 1] + Rd[i, 2] * R[j, 2]
    w = log3(M)
    e[3], e[4], e[5] = w[0], w[1], w[2]


#: Entries before the tables in the stack's packed integers (:func:`unpack_layout`).
HEADER = 6


@njit_inline
def unpack_layout(layout):  # noqa: ANN001, ANN201 - compiled
    """The stack's buffers and tables from :attr:`geoavoid.tasks.TaskStack.layout`, as views.

    ``layout`` is (J (M, nv), command (M,), error (M,), ints, floats, bools):
    ``ints`` holds the counts (L levels, K tasks, P pose tasks, R posture
    rows, M rows, nv), then level_rows (L + 1), task_rows (K + 1), the pose
    tasks' rows kept (P, 6; -1 padding) and first buffer rows (P,), and the
    posture rows' (buffer row, q index, v index) (R, 3); ``floats`` the row
    weights (M,), the pose parameters (P, WIDTH; :func:`pack_pose`) and the
    posture targets and gains (R, 2); ``bools`` row_linear (M,), row_hard
    (M,) and the columns that move each pose task (P, nv). Three arrays: a
    compiled call takes about 70 ns an array, grouped or not.

    Returns (J, command, error, level_rows, task_rows, row_weight, row_linear,
    row_hard, pose_rows, pose_offsets, posture, params, posture_values, support).
    """
    J, command, error, ints, floats, bools = layout
    L, K, P, R, M, nv = ints[0], ints[1], ints[2], ints[3], ints[4], ints[5]
    a = HEADER
    level_rows = ints[a : a + L + 1]
    a += L + 1
    task_rows = ints[a : a + K + 1]
    a += K + 1
    pose_rows = ints[a : a + 6 * P].reshape((P, 6))
    a += 6 * P
    pose_offsets = ints[a : a + P]
    a += P
    posture = ints[a : a + 3 * R].reshape((R, 3))
    params = floats[M : M + WIDTH * P].reshape((P, WIDTH))
    posture_values = floats[M + WIDTH * P : M + WIDTH * P + 2 * R].reshape((R, 2))
    support = bools[2 * M : 2 * M + P * nv].reshape((P, nv))
    return (J, command, error, level_rows, task_rows, floats[:M], bools[:M], bools[M : 2 * M], pose_rows, pose_offsets,
            posture, params, posture_values, support)  # fmt: skip


@njit_inline
def fill_tasks(tables, layout, q, t):  # noqa: ANN001, ANN201 - compiled
    """Every pose task's masked rows and every compiled posture row at time ``t`` [s] into the stack buffers.

    ``tables`` is :meth:`geoavoid.tasks.TaskStack.compiled_tables`: ``Jw``
    (6, nv), Pinocchio's joint Jacobians (``data.J``); ``placements`` (F, 12):
    frame placements (:func:`geoavoid.model.placements_view`) and ``frames``
    (P,): each pose task's row there. ``layout`` is
    :attr:`geoavoid.tasks.TaskStack.layout` (:func:`unpack_layout`): the
    buffers written and the pose and posture tables. ``q`` (nq,) is the
    configuration.
    """  # pragma: no cover - compiled
    Jw, placements, frames = tables
    J_out, command, error, _, _, _, _, _, rows, offsets, posture, params, posture_values, support = unpack_layout(
        layout
    )
    fill_pose_tasks(Jw, placements, frames, support, params, rows, offsets, t, J_out, command, error)
    for n in range(posture.shape[0]):
        row, iq, iv = posture[n, 0], posture[n, 1], posture[n, 2]
        e = posture_values[n, 0] - q[iq]
        error[row] = e
        command[row] = 0.0 + posture_values[n, 1] * e  # the feed-forward (0) and the feedback, as Task.fill
        for c in range(J_out.shape[1]):
            J_out[row, c] = 0.0
        J_out[row, iv] = 1.0


@njit
def fill_pose_tasks(Jw, placements, frames, support, params, rows, offsets, t, J_out, command, error):  # noqa: ANN001, ANN201
    """Every pose task's masked rows at time ``t`` [s] into ``J_out``, ``command`` and ``error``.

    ``support`` (P, nv): the columns that move each pose task; ``params`` (P,
    WIDTH): :func:`pack_pose`; ``rows`` (P, 6): the full rows kept (-1
    padding); ``offsets`` (P,): each task's first row in the buffers; the rest
    as in :func:`fill_tasks`.
    """
    nv = Jw.shape[1]
    frame_R = np.empty((3, 3))
    Rd = np.empty((3, 3))
    E = np.empty((3, 3))
    e = np.empty(6)
    ff = np.empty(6)
    for k in range(params.shape[0]):
        prm = params[k]
        f = frames[k]
        px, py, pz = placements[f, 9], placements[f, 10], placements[f, 11]
        for i in range(3):
            for j in range(3):
                frame_R[i, j] = placements[f, i + 3 * j]  # column-major
        omega_f = 2.0 * math.pi * prm[10]
        s_osc = math.sin(omega_f * t) if prm[11] else 0.0
        c_osc = omega_f * math.cos(omega_f * t) if prm[11] else 0.0
        for i in range(3):
            base = prm[12 + i] if prm[15] else prm[1 + i]
            e[i] = base + prm[4 + i] * t + prm[7 + i] * s_osc - placements[f, 9 + i]
            ff[i] = prm[4 + i] + prm[7 + i] * c_osc
        if prm[38]:
            for i in range(3):
                for j in range(3):
                    Rd[i, j] = prm[29 + 3 * i + j]
            ff[3] = ff[4] = ff[5] = 0.0
        elif prm[28]:
            _exp3(prm[25] * t, prm[26] * t, prm[27] * t, E)
            for i in range(3):
                for j in range(3):
                    acc = 0.0
                    for m in range(3):
                        acc += E[i, m] * prm[16 + 3 * m + j]
                    Rd[i, j] = acc
            ff[3], ff[4], ff[5] = prm[25], prm[26], prm[27]
        else:
            for i in range(3):
                for j in range(3):
                    Rd[i, j] = prm[16 + 3 * i + j]
            ff[3] = ff[4] = ff[5] = 0.0
        rotation_error(Rd, frame_R, e)
        gain = prm[39]
        o = offsets[k]
        n = 0
        for r in rows[k]:
            if r < 0:
                break
            error[o + n] = e[r]
            command[o + n] = ff[r] + gain * e[r]
            for c in range(nv):
                if not support[k, c]:
                    J_out[o + n, c] = 0.0
                elif r >= 3:
                    J_out[o + n, c] = Jw[r, c]
                else:
                    wx, wy, wz = Jw[3, c], Jw[4, c], Jw[5, c]
                    if r == 0:
                        J_out[o + n, c] = Jw[0, c] + wy * pz - wz * py
                    elif r == 1:
                        J_out[o + n, c] = Jw[1, c] + wz * px - wx * pz
                    else:
                        J_out[o + n, c] = Jw[2, c] + wx * py - wy * px
            n += 1
