r"""The QP of one step, built from a control context: cost, task equality, joint box and distance rows.

The problem of :mod:`.qp`'s module docstring, in the one QP layout
(:class:`~geoavoid.solvers.layout.QPLayout`, :func:`build_qp`), and the box and weights the fused steps pack for
compiled code (:func:`compiled_box_and_weights`): the limits of :mod:`geoavoid.limits` and the cost of
:mod:`geoavoid.objectives` for the step at hand. Units: the decision
variable is :math:`\dot q` [rad/s] (and the task slack [m/s, rad/s]); rows in [m/s].
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..exceptions import ModelError
from ..limits.distance_rows import ROW_FORMS, DistanceRows, fill_distance_rows, merge_rows_into
from ..limits.joint_box import acceleration_bounds, has_acceleration_limits, unlimited, velocity_bounds
from ..objectives import cost_matrix, potential_cost
from ..solvers.layout import UNBOUNDED, QPLayout, qp_layout
from .base import ControlContext
from .qp_settings import QPSettings


class QPProblem(NamedTuple):
    """A step's QP and what its rows mean.

    Attributes:
        layout: The QP: the joint box, the distance rows, then the task equality.
        row_names: Names of the pairs inside the influence distance (their rows are sent).
        nv: Number of joint velocities; ``x[:nv]`` is :math:`\\dot q`.
        relaxed: Whether ``x[nv:]`` is the task slack.
        row_pairs: The pair of each inequality row (repeated rows merged).
    """

    layout: QPLayout
    row_names: tuple[str, ...]
    nv: int
    relaxed: bool
    row_pairs: tuple[str, ...] = ()


def joint_velocity_bounds(ctx: ControlContext, qdot_max: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Box bounds on the joint velocity [rad/s] at the step ``ctx``.

    The position and speed box of :func:`velocity_bounds`, intersected with the
    acceleration box :func:`acceleration_bounds` where the joints have
    acceleration limits (``ctx.qddot_max``).
    """
    q = ctx.q if ctx.q_box is None else ctx.q_box
    lb, ub = velocity_bounds(q, ctx.q_min, ctx.q_max, ctx.qdot_max if qdot_max is None else qdot_max, ctx.dt)
    if has_acceleration_limits(ctx.qddot_max):
        assert ctx.qddot_max is not None
        lb, ub = acceleration_bounds(lb, ub, ctx.qdot_previous, ctx.qddot_max, ctx.dt)
    return lb, ub


def distance_rows(
    ctx: ControlContext, rows: DistanceRows, names: tuple[str, ...]
) -> tuple[np.ndarray, np.ndarray, tuple[str, ...], tuple[str, ...]]:
    r"""Inequalities :math:`G \dot q \le h` [m/s] of the pairs inside the influence distance (see :mod:`.rows`).

    Returns ``(G, h, pairs, row_pairs)``: ``pairs`` names every pair inside the
    influence distance, ``row_pairs`` the pair of each row (repeated rows are
    merged, so a row may stand for several pairs; it is named after the first).
    """
    nv = ctx.kin.J.shape[1]
    pairs = ctx.pairs
    P = len(pairs.gap)
    G, h, row_pairs = np.empty((P, nv)), np.empty(P), np.empty(P, dtype=np.int64)
    if rows.compiled:
        r = fill_distance_rows(rows.packed(ctx.dt), pairs.gap, np.ascontiguousarray(pairs.gap_gradient),
                               pairs.feedforward, G, h, row_pairs)  # fmt: skip
    else:  # a registered form: its Python bound, the same rows otherwise
        inside = pairs.gap < rows.influence_distance
        r = int(inside.sum())
        row_pairs[:r] = np.flatnonzero(inside)
        G[:r] = -pairs.gap_gradient[inside]
        h[:r] = ROW_FORMS[rows.form].bound(pairs.gap[inside], rows, ctx.dt) + pairs.feedforward[inside]
    origin = np.empty(r, dtype=np.int64)
    kept = merge_rows_into(G, h, r, origin)  # repeated rows (see there) make active-set solvers fail
    pair_of_row = row_pairs[origin[:kept]]  # each kept row is named after its first pair
    return G[:kept], h[:kept], tuple(names[i] for i in row_pairs[:r]), tuple(names[i] for i in pair_of_row)


def compiled_box_and_weights(settings: QPSettings, robot, name: str) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
    """What the fused steps' QPs read: W's diagonal (nv,) and the box's limits (3 or 5, nv), or (0, nv) without a box.

    The limits are (q_min, q_max, qdot_max) in the box's coordinates, with the
    speed limits of :meth:`QPSettings.speed_limits`, as the plain path's
    :func:`joint_velocity_bounds` reads them; with acceleration limits also
    qddot_max and the previous command, which the step writes in
    (:func:`set_previous_command`) before each QP (:func:`~.rows.joint_box`).

    Raises:
        ModelError: If the weight vector does not have one entry per joint.
    """
    nv = robot.nv
    W = np.asarray(settings.weight, dtype=float)
    if W.ndim and W.shape != (nv,):
        raise ModelError(f"{name}: QP weight has {W.size} values for {nv} joints")
    qdot_max = settings.speed_limits(robot.qdot_max)
    accelerations = settings.joint_limits and has_acceleration_limits(robot.qddot_max)
    box = accelerations or (settings.joint_limits and not unlimited(robot.box_lower, robot.box_upper, qdot_max))
    rows = [robot.box_lower, robot.box_upper, qdot_max] + ([robot.qddot_max, np.zeros(nv)] if accelerations else [])
    limits = np.vstack(rows) if box else np.zeros((0, nv))
    return np.broadcast_to(W, (nv,)).copy(), limits


def build_qp(
    ctx: ControlContext, settings: QPSettings, pair_names: tuple[str, ...], relaxed: bool | None = None
) -> QPProblem:
    """Assemble the QP of one step (see the module docstring)."""
    J = ctx.kin.J
    nv = J.shape[1]
    relaxed = settings.task == "relaxed" if relaxed is None else relaxed
    n = nv + 6 if relaxed else nv
    P = cost_matrix(nv, relaxed, settings.weight, settings.rho)
    q = potential_cost(settings.k, ctx.potential.gradient, n)
    A = np.hstack([J, np.eye(6)]) if relaxed else J
    G_q, h, names, row_pairs = distance_rows(ctx, settings.rows, pair_names)
    G = np.zeros((len(h), n))
    G[:, :nv] = G_q
    box = None
    qdot_max = settings.speed_limits(ctx.qdot_max)
    if settings.joint_limits and (
        not unlimited(ctx.q_min, ctx.q_max, qdot_max) or has_acceleration_limits(ctx.qddot_max)
    ):
        lb_q, ub_q = joint_velocity_bounds(ctx, qdot_max)
        if relaxed:
            lb, ub = np.full(n, -UNBOUNDED), np.full(n, UNBOUNDED)
            lb[:nv], ub[:nv] = lb_q, ub_q
            box = (lb, ub)
        else:
            box = (lb_q, ub_q)
    layout = qp_layout(P, q, box, (G, None, h), (A, ctx.xdot))
    return QPProblem(layout, names, nv, relaxed, row_pairs)
