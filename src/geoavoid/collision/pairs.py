r"""Collision pairs (A, B) of a scenario and their batched evaluation, with two-sided gradients.

A pair is (A, B): A a capsule link of the robot, B an obstacle of any
registered kind (an *environment* pair) or another link (a *self* pair). For
each pair this evaluates, with the compiled routine of B's shape
(:func:`~geoavoid.geometry.registry.pair_distance`):

* the **surface gap** ``gap`` [m], negative when the bodies penetrate;
* the **centre distance** ``centre`` [m], from A's axis to B's core (the
  sphere centre, the cylinder's axis segment, the capsule's axis; the surface
  of a box or a plane): the paper's :math:`d_1, d_2` for spheres;
* their gradients in q [m/rad], two-sided,

  .. math:: \nabla_q d = n^T \big(J_B(p_B) - J_A(p_A)\big),\qquad
            J_A(p_A) = (1 - t^*) J_{a} + t^* J_{b}

  with n the unit normal from A to B, the witness parameters held fixed, and
  :math:`J_B = 0` for an obstacle (its motion does not depend on q);
* the **feed-forward** rate :math:`n \cdot v_B` [m/s] that a moving obstacle
  adds to :math:`\dot d` (zero for fixed obstacles and links).

Moving obstacles are refreshed in one buffer, :attr:`PairModel.body_params`,
that the plain path and the fused step both read (:meth:`PairModel.obstacle_state`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .._compiled import njit, njit_inline
from ..exceptions import ModelError
from ..geometry import registry
from ..geometry.base import PARAM_WIDTH
from ..geometry.distance import Proximity
from ..geometry.registry import pair_distance, shape_data
from ..geometry.shapes import Obstacle
from ..geometry.sphere import ball_contact, segment_to_point

if TYPE_CHECKING:
    from ..model import KinematicState, Robot

#: Columns of :attr:`PairModel.table`.
KIND, A_START, A_END, B_START, B_END, B_ROW = range(6)

#: The broad phase's skin [m]: :attr:`PairModel.skin`.
SKIN = 0.05

#: Columns of a pair's witness row (:func:`evaluate_pairs`): the gap's t, u, B's witness point [m] and normal,
#: then the centre distance's t and normal.
WITNESS_WIDTH = 12


class PairWitness(NamedTuple):
    """What eq. 16's gradient, accumulated per link point, reads of the pairs (:func:`~.potential.potential_sum`).

    Attributes:
        rows: Each pair's witness row (P, 12): :data:`WITNESS_WIDTH`, written where its gap is within the cutoff.
        table: :attr:`PairModel.table` (P, 6): the link points of each pair's sides.
        J_points: The link points' Jacobians (K, 3, nv) [m/rad].
    """

    rows: np.ndarray
    table: np.ndarray
    J_points: np.ndarray


class PairDistances(NamedTuple):
    """Distances of every pair at one configuration (the order of :attr:`PairModel.names`).

    Attributes:
        gap: Surface gap [m], shape (P,).
        gap_gradient: :math:`\\nabla_q` gap [m/rad], shape (P, nv).
        centre: Centre distance [m], shape (P,).
        centre_gradient: :math:`\\nabla_q` centre [m/rad], shape (P, nv).
        gap_proximity: Witness points (A's, B's), normals from A to B and parameters of the gaps.
        feedforward: :math:`n \\cdot v_B` [m/s], the gap's rate from the obstacle's motion, shape (P,).
        witness: The witness rows, the pair table and the link points' Jacobians, from which
            :meth:`~.potential.QuadraticPotential.evaluate` sums eq. 16's gradient.
    """

    gap: np.ndarray
    gap_gradient: np.ndarray
    centre: np.ndarray
    centre_gradient: np.ndarray
    gap_proximity: Proximity
    feedforward: np.ndarray
    witness: PairWitness


@njit_inline
def _along(nx, ny, nz, t, JP, i, j, v):  # noqa: ANN001, ANN202 - compiled
    """Column v of ``n^T ((1-t) J_i + t J_j)`` [m/rad]: the rate of the point at t along n."""
    ja = nx * JP[i, 0, v] + ny * JP[i, 1, v] + nz * JP[i, 2, v]
    jb = nx * JP[j, 0, v] + ny * JP[j, 1, v] + nz * JP[j, 2, v]
    return (1.0 - t) * ja + t * jb


@njit_inline
def _point(P, i):  # noqa: ANN001, ANN202 - compiled
    """Row i of P as a tuple (no array view: views inside the dispatch cost a reference count each)."""
    return P[i, 0], P[i, 1], P[i, 2]


@njit
def evaluate_pairs(P, table, radius, body_params, shape_data, cutoff, gap, centre, witness,  # noqa: ANN001, ANN201
                   pair_links, body_bound, margin, counts, exact, kept):  # fmt: skip
    """Every pair of ``table`` at the link points ``P`` (K, 3) [m]: gaps, centre distances and witness rows.

    ``body_params`` (O + S, 16) holds B's packed row of every pair (the
    obstacles, then one capsule row per self pair, written here from the link
    points; the self pairs come last in ``table``); ``shape_data`` is the scene's
    :data:`~geoavoid.geometry.registry.ShapeData` (meshes' hulls, clouds' trees, and the kinds compiled in).
    Writes ``gap``, ``centre`` (P,) [m] and ``witness`` (P, 12) = (t, u, B's witness point [m], normal, then the
    centre distance's t and normal: :data:`WITNESS_WIDTH`); ``radius`` (P, 2) holds (r_A, r_B) [m].
    The witness rows are written only for pairs with ``gap <= cutoff`` [m]
    (left as they were elsewhere): eq. 16 reads them within lambda
    (:func:`~geoavoid.collision.potential.potential_sum`, gap <= centre always),
    and :func:`pair_gradients` within the QP rows' influence distance. The
    gradient rows are that second pass, apart: a step without distance rows
    (gradient projection, min-norm) never compiles them, which took about
    0.7 s of a cold paper run (traced) inside this routine.
    Points and packed rows reach the shape routines as tuples:
    array views there would cost a reference count each (about 40 ns per
    pair, measured).

    The broad phase: with ``pair_links`` given (None: off) and a finite ``margin`` [m], a pair whose bounds
    (``pair_links`` (P, 2): A's link and B's, -1 for an obstacle, whose ball
    is its column of ``body_bound`` (4, O + S): centre [m], radius [m]) are
    more than ``margin`` apart is *culled*: its exact distance is not
    computed and ``gap`` holds a lower bound, ``centre`` that bound plus
    r_A (both below the true values, both above ``margin``). A link against
    an obstacle: A's capsule against B's ball, the bound
    ``dist(segment_A, m_B) - r_A - R_B``; a self pair: the two links' balls
    (around each segment's middle, half its length plus its radius), the
    bound ``|m_A - m_B| - R_A - R_B``. Every pair within ``margin`` is exact, so with
    ``margin`` at least the largest distance a step reads, nothing a step
    reads changes. A sphere's ball is the sphere, so its bound is its gap: the cull computes a sphere
    within ``margin`` itself, witness row included, from the routines ``geometry.sphere.pair`` is made of
    (the same bits), and the pair routines run only the other exact pairs. Among 10,000 spheres this took
    the gradient projection step from about 55-59 to 44-45 us. ``counts[0]``: the pairs computed exactly, and with the
    broad phase ``exact[:counts[0]]`` (P,) their indices, ascending. With an
    infinite margin every distance is exact.

    ``kept`` (:meth:`PairModel.cull_state`; None without the broad phase) is what the cull keeps between
    calls that write the same buffers: each link's near list (a Verlet list).
    A full pass over the obstacles' balls keeps the obstacles within
    ``margin + skin`` of the link (and every moving one) and records for the
    others ``bound - skin``; later calls bound only the near list, until one
    of the link's segment ends has moved ``skin`` [m] from where it was at the
    pass. Since every point of the segment moved less than ``skin``, a
    skipped pair's gap is still above ``bound - skin`` (a lower bound, above
    the margin), and the pairs computed exactly are the same as with a full
    pass at every call.
    """
    q = body_params
    p = table.shape[0] - 1
    while p >= 0 and table[p, 3] >= 0:  # the self pairs, last in the table: the other link's capsule row
        k, m, o = table[p, 3], table[p, 4], table[p, 5]
        for x in range(3):
            q[o, x] = P[k, x]
            q[o, 3 + x] = P[m, x]
        q[o, 6] = radius[p, 1]
        p -= 1
    n_pairs = table.shape[0]
    cull = pair_links is not None
    run = exact  # with the broad phase: the exact pairs the cull left to compute
    n_run = n_exact = n_pairs
    if pair_links is not None:  # None without the broad phase: a type, so numba compiles none of it (1.7 s)
        n_exact, n_run = _cull(P, table, radius, pair_links, body_bound, margin, n_pairs - 1 - p, cutoff, gap, centre,
                               witness, exact, kept)  # fmt: skip
        run = kept[5]
    for k in range(n_run):  # every exact distance; the witness rows for the near pairs only
        p = run[k] if cull else k
        t, u, g, qx, qy, qz, nx, ny, nz, c, tc, cx, cy, cz = _pair(p, P, table, radius, q, shape_data)
        gap[p], centre[p] = g, c
        if g <= cutoff:
            _near_pair(p, t, u, qx, qy, qz, nx, ny, nz, tc, cx, cy, cz, witness)
    counts[0] = n_exact


@njit
def pair_gradients(JP, table, body_velocity, row_cutoff, gap, witness, pairs, grad, centre_grad, ff):  # noqa: ANN001, ANN201
    """Both gradient rows (P, nv) [m/rad] and the rate (P,) [m/s] of each pair of ``pairs`` within ``row_cutoff``.

    From each pair's witness row (:func:`evaluate_pairs`, with a cutoff of at least ``row_cutoff`` [m]).
    ``JP`` (K, 3, nv) [m/rad]: the link points' Jacobians; ``body_velocity`` (O + S, 3) [m/s]: B's velocity (zero
    for a link); ``pairs``: the pairs that may be within ``row_cutoff`` (every pair, or the broad phase's exact
    ones). The rows of the other pairs are left as they were: the QP's distance rows read these pairs alone.
    """
    for p in pairs:
        if gap[p] <= row_cutoff:
            _pair_gradients(p, witness[p, 0], witness[p, 1], witness[p, 5], witness[p, 6], witness[p, 7],
                            witness[p, 8], witness[p, 9], witness[p, 10], witness[p, 11], JP, table, body_velocity,
                            grad, centre_grad, ff)  # fmt: skip (no row view: a view costs a reference count)


@njit
def _cull(P, table, radius, pair_links, body_bound, margin, n_self, cutoff, gap, centre, witness, todo, kept):  # noqa: ANN001, ANN202, E501
    """The broad phase of :func:`evaluate_pairs`: bounds for the culled pairs, the exact ones' indices in ``todo``.

    The environment pairs are link-major (pair ``n O + o`` is link n against
    obstacle o), so each link's capsule meets the obstacles' balls in one tight
    loop (the segment-to-centre distance, branch-free) at a full pass, and its
    near list (``kept``: see :func:`evaluate_pairs`) at every call; the self
    pairs follow, one by one, ball against ball. A sphere's ball is the sphere: its bound is its gap
    (:func:`~geoavoid.geometry.sphere.segment_to_point`), so a sphere within ``margin`` is computed here,
    witness row included (within ``cutoff`` [m]), with the bits of its pair routine; the other exact pairs
    go to the pending list (``kept``). Returns (the exact pairs, the pending ones).
    """
    ends, n_near, near, moving, ball, pending, skin = kept
    n_pairs = table.shape[0]
    n_env = n_pairs - n_self
    n_obs = body_bound.shape[1] - n_self
    step = max(n_obs, 1)
    n_first = (n_env + step - 1) // step
    firsts = np.empty(n_first + n_self, dtype=np.int64)  # a row of every link (plain loops: they compile fast)
    for f in range(n_first):
        firsts[f] = f * step
    for f in range(n_self):
        firsts[n_first + f] = n_env + f
    n_links = 0
    for p in firsts:
        n_links = max(n_links, pair_links[p, 0] + 1, pair_links[p, 1] + 1)
    links = np.empty((n_links, 4))
    for n in range(n_links):
        links[n, 3] = np.nan
    for p in firsts:  # each link's ball (centre, half length + radius)
        for side in range(2):
            n = pair_links[p, side]
            if n >= 0 and np.isnan(links[n, 3]):
                i, j = table[p, 1 + 2 * side], table[p, 2 + 2 * side]
                h2 = 0.0
                for x in range(3):
                    links[n, x] = 0.5 * (P[i, x] + P[j, x])
                    h2 += (P[j, x] - P[i, x]) ** 2
                links[n, 3] = 0.5 * np.sqrt(h2) + radius[p, side]
    k = n_pending = 0
    bx, by, bz, rb = body_bound[0], body_bound[1], body_bound[2], body_bound[3]
    reach = margin + skin
    moved = (skin * (1.0 - 1e-9)) ** 2  # the full pass again from here (the bound's rounding kept clear of it)
    for f in range(n_first):
        first = f * step
        i, j, r0 = table[first, 1], table[first, 2], radius[first, 0]
        ax, ay, az = P[i, 0], P[i, 1], P[i, 2]
        ux, uy, uz = P[j, 0] - ax, P[j, 1] - ay, P[j, 2] - az  # the link's segment a + s u, s in [0, 1]
        uu = ux * ux + uy * uy + uz * uz
        inv = 1.0 / uu if uu > 0.0 else 0.0
        da = (ax - ends[f, 0]) ** 2 + (ay - ends[f, 1]) ** 2 + (az - ends[f, 2]) ** 2
        db = (P[j, 0] - ends[f, 3]) ** 2 + (P[j, 1] - ends[f, 4]) ** 2 + (P[j, 2] - ends[f, 5]) ** 2
        if not max(da, db) < moved:  # the full pass (NaN ends: the first call on these buffers)
            for o in range(n_obs):  # branch-free, so that it vectorizes
                # the distance from the segment to the ball's centre, less both radii (an infinite ball: -inf)
                dist = segment_to_point(ax, ay, az, ux, uy, uz, inv, bx[o], by[o], bz[o])[4]
                gap[first + o] = dist - rb[o] - r0
            # One store stream in the loop above: with more streams beside the gaps there, the stores and the
            # balls' four load streams met 4K aliasing at some of the arrays' relative offsets, which the
            # allocator decides: the cull took 2.4x as long at 33 of 64 placements of gap and centre in about
            # half the processes of a 10,000-sphere scene; none in 12 processes this way, and no slower
            # (experiments/cull_layout.py).
            n = 0
            for o in range(n_obs):
                bound = gap[first + o]
                if bound > reach and not moving[o]:  # skipped until the next full pass: a lower bound until then
                    gap[first + o] = bound - skin
                    centre[first + o] = bound - skin + r0
                else:  # within margin + skin, moving, or NaN: bounded at every call
                    near[first + n] = o
                    n += 1
            n_near[f] = n
            ends[f, 0], ends[f, 1], ends[f, 2] = ax, ay, az
            ends[f, 3], ends[f, 4], ends[f, 5] = P[j, 0], P[j, 1], P[j, 2]
        for c in range(n_near[f]):  # ascending: the near list is in obstacle order
            o = near[first + c]
            p = first + o
            s, dx, dy, dz, dist = segment_to_point(ax, ay, az, ux, uy, uz, inv, bx[o], by[o], bz[o])
            bound = dist - rb[o] - r0
            if not bound > margin:  # within margin of the capsule: exact (NaN too)
                todo[k] = p
                k += 1
                if ball[o]:  # a sphere: the bound is its gap, and here is the rest of its pair
                    t, u, g, qx, qy, qz, nx, ny, nz, cd, tc, cx, cy, cz = ball_contact(
                        s, dx, dy, dz, dist, ux, uy, uz, bx[o], by[o], bz[o], rb[o], bound
                    )
                    gap[p], centre[p] = g, cd
                    if g <= cutoff:
                        _near_pair(p, t, u, qx, qy, qz, nx, ny, nz, tc, cx, cy, cz, witness)
                    continue
                pending[n_pending] = p
                n_pending += 1
            gap[p], centre[p] = bound, bound + r0
    for p in range(n_env, n_pairs):
        a, b = pair_links[p, 0], pair_links[p, 1]
        dx, dy, dz = links[b, 0] - links[a, 0], links[b, 1] - links[a, 1], links[b, 2] - links[a, 2]
        # the other link's ball: its row of body_bound is not read
        bound = np.sqrt(dx * dx + dy * dy + dz * dz) - links[a, 3] - links[b, 3]
        if bound > margin:
            gap[p], centre[p] = bound, bound + radius[p, 0] + radius[p, 1]
        else:
            todo[k] = p
            k += 1
            pending[n_pending] = p
            n_pending += 1
    return k, n_pending


@njit_inline
def _pair(p, P, table, radius, q, data):  # noqa: ANN001, ANN202 - compiled
    """The uniform pair tuple of pair p, B's packed row read from ``q`` as a tuple."""
    kind, i, j, o = table[p, 0], table[p, 1], table[p, 2], table[p, 5]
    prm = (q[o, 0], q[o, 1], q[o, 2], q[o, 3], q[o, 4], q[o, 5], q[o, 6], q[o, 7],
           q[o, 8], q[o, 9], q[o, 10], q[o, 11], q[o, 12], q[o, 13], q[o, 14], q[o, 15])  # fmt: skip
    return pair_distance(kind, _point(P, i), _point(P, j), radius[p, 0], prm, data)


@njit_inline
def _near_pair(p, t, u, qx, qy, qz, nx, ny, nz, tc, cx, cy, cz, witness):  # noqa: ANN001, ANN202 - compiled
    """The witness row of pair p."""
    witness[p, 0], witness[p, 1], witness[p, 2], witness[p, 3], witness[p, 4] = t, u, qx, qy, qz
    witness[p, 5], witness[p, 6], witness[p, 7] = nx, ny, nz
    witness[p, 8], witness[p, 9], witness[p, 10], witness[p, 11] = tc, cx, cy, cz


@njit_inline
def _pair_gradients(p, t, u, nx, ny, nz, tc, cx, cy, cz, JP, table, body_velocity, grad, centre_grad, ff):  # noqa: ANN001, ANN202, E501
    """Both gradient rows of pair p [m/rad] and its feed-forward rate [m/s]: what the QP's distance rows read."""
    i, j, k, m, o = table[p, 1], table[p, 2], table[p, 3], table[p, 4], table[p, 5]
    ff[p] = nx * body_velocity[o, 0] + ny * body_velocity[o, 1] + nz * body_velocity[o, 2]
    # Each entry stored once, from registers: zeroing the rows first and adding into them took a near pair
    # 70 ns among 10,000 spheres, this 30 (1,088 near pairs). 0.0 - x, not -x: a zero keeps the sign it had.
    same = tc == t and cx == nx and cy == ny and cz == nz  # every kind but the cylinder: the same gradient
    for v in range(JP.shape[2]):
        g = 0.0 - _along(nx, ny, nz, t, JP, i, j, v)
        if k >= 0:
            g += _along(nx, ny, nz, u, JP, k, m, v)
        grad[p, v] = g
        if same:
            centre_grad[p, v] = g
    if not same:
        for v in range(JP.shape[2]):
            c = 0.0 - _along(cx, cy, cz, tc, JP, i, j, v)
            if k >= 0:
                c += _along(cx, cy, cz, u, JP, k, m, v)
            centre_grad[p, v] = c


class PairModel:
    """The collision pairs of a scenario: links x obstacles (link-major), then the self pairs.

    Public packed arrays, read by :meth:`evaluate` and by the fused step:

    * :attr:`table` (P, 6) int64: B's kind code, A's start and end point
      (indices into the robot's link points), B's start and end point (-1 for
      an obstacle), B's row in :attr:`body_params`;
    * :attr:`radius` (P, 2) [m]: the capsule radii r_A and r_B (0 for an obstacle);
    * :attr:`body_params` (O + S, 16) [m]: each obstacle's packed row (its
      kind's layout) at the last :meth:`obstacle_state` time, then one capsule
      row per self pair (written at each evaluation), and
      :attr:`body_velocity` (O + S, 3) [m/s]; :attr:`obstacle_params` and
      :attr:`obstacle_velocity` are their first O rows.

    Args:
        robot: The robot; its links are the A sides.
        obstacles: Obstacles of any registered kind.
        self_pairs: Link pairs ``(a, b)`` for self-collision (see
            :func:`geoavoid.collision.self_pairs.self_collision_pairs`).

    Raises:
        ModelError: For an unregistered obstacle kind or an unknown link.
    """

    def __init__(self, robot: Robot, obstacles: Sequence[Obstacle], self_pairs: Sequence[tuple[str, str]] = ()) -> None:
        # Environment pairs first, then the self pairs: evaluate_pairs finds the self pairs at the end.
        self.links = tuple(robot.links)
        self.obstacles = tuple(obstacles)
        self.self_pairs = tuple((str(a), str(b)) for a, b in self_pairs)
        codes = [registry.code(ob.kind) for ob in self.obstacles]
        ends = robot.link_point_index
        index = {name: n for n, name in enumerate(robot.link_names)}
        rows, radii, names, link_a, link_b, obstacle = [], [], [], [], [], []
        for n, lk in enumerate(self.links):
            for o, ob in enumerate(self.obstacles):
                rows.append([codes[o], ends[n, 0], ends[n, 1], -1, -1, o])  # B's row: the obstacle's
                radii.append([lk.radius, 0.0])
                names.append(f"{lk.name}-{ob.name}")
                link_a.append(n), link_b.append(-1), obstacle.append(o)
        for s_index, (a, b) in enumerate(self.self_pairs):
            if a not in index or b not in index:
                raise ModelError(f"self pair {a}-{b}: unknown link; links: {list(index)}")
            na, nb = index[a], index[b]
            row = len(self.obstacles) + s_index  # B's row: after the obstacles
            rows.append([registry.CAPSULE, ends[na, 0], ends[na, 1], ends[nb, 0], ends[nb, 1], row])
            radii.append([self.links[na].radius, self.links[nb].radius])
            names.append(f"{a}-{b}")
            link_a.append(na), link_b.append(nb), obstacle.append(-1)
        if len(set(names)) != len(names):
            raise ModelError(f"pair names must be unique; got {names}")
        self.names = tuple(names)
        self.n_pairs = len(names)
        self.table = np.array(rows, dtype=np.int64).reshape(-1, 6)
        self.radius = np.array(radii, dtype=float).reshape(-1, 2)
        self.link_index = np.array(link_a, dtype=np.int64)
        self.other_link = np.array(link_b, dtype=np.int64)
        self.obstacle_index = np.array(obstacle, dtype=np.int64)
        self.shape_data, rows_of = shape_data(self.obstacles, ("capsule",) if self.self_pairs else ())
        self.base_params = np.array(rows_of, dtype=float).reshape(-1, PARAM_WIDTH)
        n_obs, n_self = len(self.obstacles), len(self.self_pairs)
        self.body_params = np.zeros((n_obs + n_self, PARAM_WIDTH))
        self.body_params[:n_obs] = self.base_params
        self.body_velocity = np.zeros((n_obs + n_self, 3))
        self.obstacle_params = self.body_params[:n_obs]  # views: refreshed in place
        self.obstacle_velocity = self.body_velocity[:n_obs]
        self.moving = tuple(o for o, ob in enumerate(self.obstacles) if ob.motion.moving)
        self._slots = [registry.shape(ob.kind).POINT_SLOTS for ob in self.obstacles]
        self._bounding = [registry.shape(ob.kind).bounding_sphere for ob in self.obstacles]
        #: The broad phase (:func:`evaluate_pairs`): A's link and B's (-1 for an obstacle) per pair, the
        #: obstacles' bounding balls (4, O + S) [m], refreshed with them, and the margin [m] (inf: off).
        self.pair_links = np.column_stack([self.link_index, self.other_link]).astype(np.int64).reshape(-1, 2)
        self.body_bound = np.zeros((4, n_obs + n_self))  # columns: x, y, z, R (contiguous rows vectorize)
        for o in range(n_obs):
            self.body_bound[:, o] = self._bounding[o](self.base_params[o])
        self.margin = np.inf
        #: How far [m] a link's segment ends may move before the cull passes over every obstacle again
        #: (:func:`evaluate_pairs`): 5 cm, about a hundred steps of a link end at 0.1 m/s and 5 ms.
        self.skin = SKIN
        #: How many pairs the last evaluation computed exactly (the others were culled), and which (ascending).
        self.exact_count = np.zeros(1, dtype=np.int64)
        self.exact_index = np.zeros(len(self.table), dtype=np.int64)
        self._buffers: dict[int, tuple[np.ndarray, ...]] = {}

    @property
    def r0(self) -> np.ndarray:
        """The sum of the capsule radii of each pair, r_A (+ r_B for a self pair) [m], shape (P,)."""
        return self.radius.sum(axis=1)

    @property
    def obstacle_radius(self) -> np.ndarray:
        """B's radius where B is a sphere, cylinder or capsule obstacle, else 0 [m], shape (P,).

        ``obstacle_radius + r0`` is the centre distance at contact for spheres
        and capsules (and for cylinders where the lateral surface is nearest).
        """
        out = np.zeros(self.n_pairs)
        for p, o in enumerate(self.obstacle_index):
            ob = self.obstacles[o] if o >= 0 else None
            out[p] = getattr(ob, "radius", 0.0) if ob is not None else 0.0
        return out

    def params_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Fresh packed rows (O, 16) [m] and velocities (O, 3) [m/s] of the obstacles at time ``t`` [s]."""
        params, velocity = self.base_params.copy(), np.zeros((len(self.obstacles), 3))
        for o in self.moving:
            motion = self.obstacles[o].motion
            offset = motion.offset(t)
            for slot in self._slots[o]:
                params[o, slot : slot + 3] += offset
            velocity[o] = motion.velocity(t)
        return params, velocity

    def obstacle_state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Refresh :attr:`obstacle_params` and :attr:`obstacle_velocity` to time ``t`` [s] and return them."""
        if self.moving:
            params, velocity = self.params_at(t)
            self.obstacle_params[:] = params
            self.obstacle_velocity[:] = velocity
            for o in self.moving:
                self.body_bound[:, o] = self._bounding[o](params[o])
        return self.obstacle_params, self.obstacle_velocity

    def buffers(self, nv: int) -> tuple[np.ndarray, ...]:
        """Fresh output arrays of :func:`evaluate_pairs` (gap, centre, grad, centre_grad, witness, ff) for nv joints.

        Zeros: a culled pair (broad phase) keeps zero gradients, witness and rate.
        """
        P = self.n_pairs
        return (np.zeros(P), np.zeros(P), np.zeros((P, nv)), np.zeros((P, nv)), np.zeros((P, WITNESS_WIDTH)),
                np.zeros(P))  # fmt: skip

    def culling(self, skin: float | None = None) -> tuple:
        """The broad phase's arguments of :func:`evaluate_pairs`: links, balls, margin, counts, exact, kept state.

        The state is a fresh :meth:`cull_state` with ``skin`` [m] (None:
        :attr:`skin`). The pair links and the state are None while the broad
        phase is off (an infinite margin): the kernels are then compiled
        without it, and a step hands over none of its arrays. Whoever keeps the
        output buffers between calls keeps this tuple with them (the fused
        steps); :meth:`evaluate`, with fresh buffers, takes a fresh one with no
        skin, so that each culled pair records the bound of its full pass.
        """
        on = self.margin < np.inf
        links, kept = (self.pair_links, self.cull_state(skin)) if on else (None, None)
        return links, self.body_bound, float(self.margin), self.exact_count, self.exact_index, kept

    def computed(self, culled: bool) -> np.ndarray:
        """The indices of the pairs the last :func:`evaluate_pairs` computed exactly.

        Every pair, or with the broad phase on (``culled``) its exact pairs.
        """
        return self.exact_index[: self.exact_count[0]] if culled else np.arange(self.n_pairs)

    def cull_state(self, skin: float | None = None) -> tuple:
        """What the cull keeps between calls on the same buffers (:func:`evaluate_pairs`), before the first call.

        Per link (row of the link-major environment pairs): its segment's ends
        at its last full pass (L, 6) [m] (NaN: none yet), the length of its
        near list (L,) and the lists (O per link); which obstacles move (O,);
        which are spheres (O,), whose exact pairs the cull computes itself; the
        exact pairs it leaves to the pair routines (P,: the first of them);
        the skin [m] (None: :attr:`skin`; 0: a full pass at every call).
        """
        skin = self.skin if skin is None else skin
        if not (skin >= 0 and np.isfinite(skin)):
            raise ModelError(f"the broad phase's skin must be a finite length >= 0 [m]; got {skin!r}")
        n_obs = len(self.obstacles)
        n_env = len(self.links) * n_obs
        moving = np.zeros(n_obs, dtype=np.bool_)
        moving[list(self.moving)] = True
        ball = np.array([ob.kind == "sphere" for ob in self.obstacles], dtype=np.bool_)
        return (np.full((len(self.links) if n_obs else 0, 6), np.nan), np.zeros(len(self.links), dtype=np.int64),
                np.zeros(n_env, dtype=np.int64), moving, ball, np.zeros(len(self.table), dtype=np.int64),
                float(skin))  # fmt: skip

    def evaluate(self, kin: KinematicState, t: float = 0.0, gradients: bool = True) -> PairDistances:
        """Gaps, centre distances, two-sided gradients and feed-forward rates of every pair at ``kin`` and ``t`` [s].

        ``gradients=False`` leaves ``gap_gradient``, ``centre_gradient`` and
        ``feedforward`` zero, not computed: for a caller that reads the gaps and
        witness points alone (the load checks, the scene page), which then does
        not compile :func:`pair_gradients` (about 0.6 s of a cold run).
        """
        self.obstacle_state(t)
        gap, centre, grad, centre_grad, witness, ff = self.buffers(kin.J.shape[1])
        if self.n_pairs:
            culling = self.culling(0.0)
            evaluate_pairs(kin.points, self.table, self.radius, self.body_params, self.shape_data, np.inf, gap,
                           centre, witness, *culling)  # fmt: skip
            if gradients:
                pair_gradients(kin.J_points, self.table, self.body_velocity, np.inf, gap, witness,
                               self.computed(culling[0] is not None), grad, centre_grad, ff)  # fmt: skip
        t_a, n = witness[:, 0], witness[:, 5:8]
        a = kin.points[self.table[:, A_START]]
        b = kin.points[self.table[:, A_END]]
        point_a = a + t_a[:, None] * (b - a) + self.radius[:, :1] * n
        proximity = Proximity(gap, point_a, witness[:, 2:5].copy(), n.copy(), t_a.copy(), witness[:, 1].copy())
        witness_of = PairWitness(witness, self.table, kin.J_points)
        return PairDistances(gap, grad, centre, centre_grad, proximity, ff, witness_of)
