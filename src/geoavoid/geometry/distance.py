r"""Exact distances between capsules and every obstacle shape, batched over pairs (the numpy API).

Every function takes arrays with a leading batch dimension N (points (N, 3),
radii (N,); a single row broadcasts) and returns a :class:`Proximity`. Each
runs, row by row, the compiled routine of its shape module through
:func:`~geoavoid.geometry.registry.pair_distance`, the same call the pair
model and the fused step make: there is no second implementation.

Signs follow one rule: ``normal`` is the unit vector from A (the capsule
a-b) to B (the obstacle), so that for a fixed obstacle

.. math:: \nabla_q d = -n^T J_p(p(t^*)),\qquad p(t) = a + t (b - a),

with :math:`t^*` held fixed (Danskin's theorem), and for two moving bodies
:math:`\nabla_q d = n^T (J_B(p_B) - J_A(p_A))`. All lengths in [m].
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._compiled import njit
from .base import PARAM_WIDTH
from .capsule import segment_segment_pair
from .registry import code, compiled_kinds, pair_distance, shape_data


class Proximity(NamedTuple):
    """Distance between a capsule A and a body B (arrays over a batch).

    Attributes:
        distance: Signed surface gap [m]; negative when penetrating, shape (N,).
        point_link: Witness point on A's surface [m], shape (N, 3).
        point_obstacle: Witness point on B's surface [m], shape (N, 3).
        normal: Unit vector from A towards B, shape (N, 3).
        t: Parameter of A's axis point nearest B, in [0, 1], shape (N,).
        u: Parameter of B's axis point for a capsule B (0 for other shapes), shape (N,).
    """

    distance: np.ndarray
    point_link: np.ndarray
    point_obstacle: np.ndarray
    normal: np.ndarray
    t: np.ndarray
    u: np.ndarray | None = None


@njit
def _pair_batch(kind, a, b, r0, prm, data, out):  # noqa: ANN001, ANN202 - compiled
    """:func:`pair_distance` for every row, into ``out`` (N, 14).

    Points and packed rows go in as tuples, as the pair model passes them: the
    shape routines are then compiled for one signature, not two.
    """
    for k in range(a.shape[0]):
        q = prm[k]
        row = pair_distance(kind, (a[k, 0], a[k, 1], a[k, 2]), (b[k, 0], b[k, 1], b[k, 2]), r0[k],
                            (q[0], q[1], q[2], q[3], q[4], q[5], q[6], q[7], q[8], q[9], q[10], q[11], q[12], q[13],
                             q[14], q[15]), data)  # fmt: skip
        for i in range(14):
            out[k, i] = row[i]


def _rows(n: int, x: np.ndarray | float, width: int) -> np.ndarray:
    return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=float).reshape(-1, width), (n, width)))


def pair_batch(kind: str, a: np.ndarray, b: np.ndarray, r0: np.ndarray, params: np.ndarray,
               data: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
    """The uniform pair tuples (N, 14) of capsules (a, b, r0) against packed shapes ``params`` (N, <=16) of ``kind``.

    ``data`` is the flat shape data the rows point into (meshes, clouds; the values of
    :func:`~.registry.shape_data`). The batch compiles the routines of ``kind``'s tier only.
    """
    a2, b2 = np.atleast_2d(np.asarray(a, dtype=float)), np.atleast_2d(np.asarray(b, dtype=float))
    params = np.atleast_2d(np.asarray(params, dtype=float))
    n = max(a2.shape[0], b2.shape[0], params.shape[0])
    prm = np.zeros((n, PARAM_WIDTH))
    prm[:, : params.shape[1]] = params
    out = np.empty((n, 14))
    values = np.zeros(1) if data is None else np.ascontiguousarray(data, dtype=float)
    data = (values, compiled_kinds([kind]))
    _pair_batch(code(kind), _rows(n, a2, 3), _rows(n, b2, 3), _rows(n, r0, 1)[:, 0].copy(), prm, data, out)
    return out


def _proximity(a: np.ndarray, b: np.ndarray, r0: np.ndarray, out: np.ndarray) -> Proximity:
    t, u, gap, q, n = out[:, 0], out[:, 1], out[:, 2], out[:, 3:6], out[:, 6:9]
    a2, b2 = np.atleast_2d(np.asarray(a, dtype=float)), np.atleast_2d(np.asarray(b, dtype=float))
    p = a2 + t[:, None] * (b2 - a2)
    r0 = np.broadcast_to(np.asarray(r0, dtype=float), t.shape)
    return Proximity(gap, p + r0[:, None] * n, q, n, t, u)


def _stack(*parts: np.ndarray | float, widths: tuple[int, ...]) -> np.ndarray:
    """The parts side by side as rows (N, sum(widths)), each broadcast over the batch."""
    rows = [np.asarray(x, dtype=float).reshape(-1, w) for x, w in zip(parts, widths, strict=True)]
    n = max(r.shape[0] for r in rows)
    return np.hstack([np.broadcast_to(r, (n, r.shape[1])) for r in rows])


def capsule_sphere(a: np.ndarray, b: np.ndarray, r0: np.ndarray, center: np.ndarray, radius: np.ndarray) -> Proximity:
    r"""Capsules (a, b, r0) against spheres (center, radius): :math:`d = |c - p(t^*)| - r - r_0` (eq. 1)."""
    out = pair_batch("sphere", a, b, r0, _stack(center, radius, widths=(3, 1)))
    return _proximity(a, b, r0, out)


def capsule_cylinder(
    a: np.ndarray, b: np.ndarray, r0: np.ndarray, base: np.ndarray, top: np.ndarray, radius: np.ndarray
) -> Proximity:
    r"""Capsules (a, b, r0) against finite solid cylinders (base, top, radius), any axis.

    .. math:: d = \min_{t\in[0,1]} \mathrm{sdf}_{cyl}(a + t(b-a)) - r_0
    """
    out = pair_batch("cylinder", a, b, r0, _stack(base, top, radius, widths=(3, 3, 1)))
    return _proximity(a, b, r0, out)


def capsule_capsule(
    a: np.ndarray, b: np.ndarray, r0: np.ndarray, c: np.ndarray, e: np.ndarray, r1: np.ndarray
) -> Proximity:
    r"""Capsules (a, b, r0) against capsules (c, e, r1): :math:`d = \min_{s,u} |c + u(e-c) - a - s(b-a)| - r_0 - r_1`.

    Exact, including parallel and crossing axes; ``t`` is s* on a-b and ``u`` is u* on c-e.
    """
    out = pair_batch("capsule", a, b, r0, _stack(c, e, r1, widths=(3, 3, 1)))
    return _proximity(a, b, r0, out)


def capsule_box(
    a: np.ndarray, b: np.ndarray, r0: np.ndarray, center: np.ndarray, rotation: np.ndarray, half_extents: np.ndarray
) -> Proximity:
    r"""Capsules (a, b, r0) against solid oriented boxes: ``rotation`` (N, 3, 3) box frame to world.

    Exact where separated; the depth of the deepest segment point minus r0 where
    the segment enters the box (see :mod:`.box`).
    """
    out = pair_batch("box", a, b, r0, _stack(center, rotation, half_extents, widths=(3, 9, 3)))
    return _proximity(a, b, r0, out)


def capsule_plane(a: np.ndarray, b: np.ndarray, r0: np.ndarray, point: np.ndarray, normal: np.ndarray) -> Proximity:
    r"""Capsules (a, b, r0) against the half-spaces :math:`n \cdot (x - p) \le 0` (normal out of the solid).

    .. math:: d = \min(n \cdot (a - p), n \cdot (b - p)) / |n| - r_0
    """
    normal = np.asarray(normal, dtype=float).reshape(-1, 3)
    unit = normal / np.linalg.norm(normal, axis=1, keepdims=True)
    out = pair_batch("plane", a, b, r0, _stack(point, unit, widths=(3, 3)))
    return _proximity(a, b, r0, out)


def capsule_obstacle(a: np.ndarray, b: np.ndarray, r0: np.ndarray | float, obstacle: object) -> Proximity:
    """Capsules (a, b, r0) against one obstacle of any registered kind (a mesh's hull, a cloud, ...) at its start."""
    data, rows = shape_data([obstacle])
    out = pair_batch(obstacle.kind, a, b, r0, rows[0], data[0])  # type: ignore[attr-defined]
    return _proximity(a, b, r0, out)


def closest_segment_parameter(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    r"""Parameter of the point of segment a-b closest to p (the sphere routine's t*).

    .. math:: t^* = \mathrm{clip}\left(\frac{(p-a)\cdot(b-a)}{|b-a|^2}, 0, 1\right)

    A zero-length segment gives t = 0. Shapes (N, 3) -> (N,).
    """
    return capsule_sphere(a, b, 0.0, p, 1.0).t


@njit
def _segment_segment_batch(a, b, c, e, out):  # noqa: ANN001, ANN202 - compiled
    """:func:`~.capsule.segment_segment_pair` for every row, into ``out`` (N, 2)."""
    for k in range(a.shape[0]):
        out[k, 0], out[k, 1] = segment_segment_pair(a[k], b[k], c[k], e[k])


def segment_segment_parameters(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, e: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Parameters (s, t) of the closest points of segments a-b and c-e, shapes (N, 3) -> (N,), (N,)."""
    a, b, c, e = np.broadcast_arrays(*(np.atleast_2d(np.asarray(x, dtype=float)) for x in (a, b, c, e)))
    out = np.empty((a.shape[0], 2))
    _segment_segment_batch(*(np.ascontiguousarray(x) for x in (a, b, c, e)), out)
    return out[:, 0], out[:, 1]


def segment_segment_distance(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, e: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance [m] between segments a-b and c-e, with the parameters (s, t)."""
    s, t = segment_segment_parameters(a, b, c, e)
    p = a + s[:, None] * (b - a)
    q = c + t[:, None] * (e - c)
    return np.linalg.norm(q - p, axis=1), s, t
