r"""Capsules fitted to a point set (a link's collision mesh vertices): every point inside, the volume small.

For an axis direction :math:`u`, the axis line goes through the centre of the
smallest circle enclosing the points projected on the plane normal to
:math:`u` (Welzl's algorithm), whose radius :math:`r_0` is the least radius any
capsule of that direction can have. For a radius :math:`r \ge r_0`, a point at
axial coordinate :math:`t_v` and distance :math:`\rho_v` from the line is inside
the capsule with segment :math:`[a, b]` iff :math:`\rho_v \le r` and

.. math:: b \ge t_v - \sqrt{r^2 - \rho_v^2}, \qquad a \le t_v + \sqrt{r^2 - \rho_v^2}

so the shortest segment is :math:`a = \min_v (t_v + s_v)`, :math:`b = \max_v (t_v - s_v)`
(a single point where :math:`a > b`). The radius minimises the volume
:math:`\pi r^2 (b - a) + \tfrac43 \pi r^3` (a bounded scalar search), and the
direction is the best of the point set's three principal axes. Containment is
exact by construction (the radius gets ``CONTAINMENT_MARGIN`` for rounding).

``k`` capsules split the points along the principal axis into ``k`` slabs of
equal length, each fitted alone: each point is in the capsule of its slab.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .base import perpendicular_basis

#: Added to every fitted radius [m]: the rounding of the containment test, never more.
CONTAINMENT_MARGIN = 1e-9


class FittedCapsule(NamedTuple):
    """A capsule: segment ``start``-``end`` (3,) [m] and ``radius`` [m], in the points' frame."""

    start: np.ndarray
    end: np.ndarray
    radius: float


def _circle_from(points: list[np.ndarray]) -> tuple[np.ndarray, float]:
    """The smallest circle through 0-3 boundary points (2-D)."""
    if not points:
        return np.zeros(2), -1.0
    if len(points) == 1:
        return points[0], 0.0
    if len(points) == 2:
        centre = 0.5 * (points[0] + points[1])
        return centre, float(np.linalg.norm(points[0] - centre))
    a, b, c = points
    d = 2.0 * (a[0] * (b[1] - c[1]) + b[0] * (c[1] - a[1]) + c[0] * (a[1] - b[1]))
    if abs(d) < 1e-18:  # collinear: the circle of the farthest pair
        pairs = [(a, b), (a, c), (b, c)]
        p, q = max(pairs, key=lambda pq: float(np.linalg.norm(pq[0] - pq[1])))
        return _circle_from([p, q])
    aa, bb, cc = a @ a, b @ b, c @ c
    ux = (aa * (b[1] - c[1]) + bb * (c[1] - a[1]) + cc * (a[1] - b[1])) / d
    uy = (aa * (c[0] - b[0]) + bb * (a[0] - c[0]) + cc * (b[0] - a[0])) / d
    centre = np.array([ux, uy])
    return centre, float(np.linalg.norm(a - centre))


def enclosing_circle(xy: np.ndarray, seed: int = 0) -> tuple[np.ndarray, float]:
    """The smallest circle (centre (2,), radius) enclosing the 2-D points ``xy`` (n, 2): Welzl, iterative."""
    pts = np.asarray(xy, dtype=float)[np.random.default_rng(seed).permutation(len(xy))]
    centre, radius = _circle_from([])
    tol = 1e-12

    def inside(p: np.ndarray, c: np.ndarray, r: float) -> bool:
        return r >= 0 and float(np.linalg.norm(p - c)) <= r + tol

    for i in range(len(pts)):
        if inside(pts[i], centre, radius):
            continue
        centre, radius = pts[i], 0.0
        for j in range(i):
            if inside(pts[j], centre, radius):
                continue
            centre, radius = _circle_from([pts[i], pts[j]])
            for m in range(j):
                if not inside(pts[m], centre, radius):
                    centre, radius = _circle_from([pts[i], pts[j], pts[m]])
    return centre, max(radius, 0.0)


def _along(points: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """For direction u: a point of the best axis line, the least radius r0, the axial coordinates, the distances."""
    x, y = perpendicular_basis(u)
    xy = np.column_stack([points @ x, points @ y])
    centre, r0 = enclosing_circle(xy)
    origin = centre[0] * x + centre[1] * y
    t = points @ u
    rho = np.linalg.norm(xy - centre, axis=1)
    return origin, float(max(r0, rho.max())), t, rho


def _segment(t: np.ndarray, rho: np.ndarray, r: float) -> tuple[float, float]:
    """The shortest [a, b] along the axis for radius r (module docstring)."""
    s = np.sqrt(np.maximum(r * r - rho * rho, 0.0))
    a, b = float(np.min(t + s)), float(np.max(t - s))
    if a > b:
        mid = 0.5 * (a + b)
        return mid, mid
    return a, b


def _best_radius(t: np.ndarray, rho: np.ndarray, r0: float) -> tuple[float, float, float]:
    """The radius in [r0, r0 + extent] of least volume, and its segment (a scalar search on a grid, then refined)."""
    extent = float(t.max() - t.min())

    def volume(r: float) -> float:
        a, b = _segment(t, rho, r)
        return np.pi * r * r * (b - a) + 4.0 / 3.0 * np.pi * r**3

    lo, hi = r0, r0 + max(extent, 1e-9)
    for _ in range(4):  # grid of 25, then narrow around the best, four times
        grid = np.linspace(lo, hi, 25)
        values = [volume(r) for r in grid]
        k = int(np.argmin(values))
        lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    r = float(grid[k])
    a, b = _segment(t, rho, r)
    return r, a, b


def hull_vertices(points: np.ndarray) -> np.ndarray:
    """The vertices of the points' convex hull (scipy's Qhull); the points themselves when they span no volume."""
    if len(points) < 5:
        return points
    from scipy.spatial import ConvexHull, QhullError

    try:
        return points[ConvexHull(points).vertices]
    except (QhullError, ValueError):  # flat or degenerate: every point stays
        return points


def fit_capsule(points: np.ndarray) -> FittedCapsule:
    """The capsule of least volume (over the three principal directions) containing every point (n, 3) [m].

    Raises:
        ValueError: For no points, or non-finite ones.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if not len(pts) or not np.all(np.isfinite(pts)):
        raise ValueError(f"cannot fit a capsule to {len(pts)} points (expected at least one, all finite)")
    pts = hull_vertices(pts)  # a capsule is convex: it holds the points iff it holds their hull's vertices
    centre = pts.mean(axis=0)
    local = pts - centre
    _, vectors = np.linalg.eigh(local.T @ local + 1e-300 * np.eye(3))
    best: tuple[float, FittedCapsule] | None = None
    for u in vectors.T[::-1]:  # the principal axis first
        origin, r0, t, rho = _along(local, u)
        r, a, b = _best_radius(t, rho, r0)
        vol = np.pi * r * r * (b - a) + 4.0 / 3.0 * np.pi * r**3
        cap = FittedCapsule(centre + origin + a * u, centre + origin + b * u, r + CONTAINMENT_MARGIN)
        if best is None or vol < best[0]:
            best = (vol, cap)
    assert best is not None
    return best[1]


def fit_capsules(points: np.ndarray, k: int = 1) -> list[FittedCapsule]:
    """``k`` capsules covering every point: slabs of equal length along the principal axis, each fitted alone."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if k <= 1 or len(pts) < 2 * k:
        return [fit_capsule(pts)]
    local = pts - pts.mean(axis=0)
    u = np.linalg.eigh(local.T @ local)[1][:, -1]
    t = local @ u
    edges = np.linspace(t.min(), t.max(), k + 1)
    out = []
    for i in range(k):
        chosen = (t >= edges[i]) & (t <= edges[i + 1]) if i == k - 1 else (t >= edges[i]) & (t < edges[i + 1])
        if chosen.any():
            out.append(fit_capsule(pts[chosen]))
    return out


def distance_to_capsule(points: np.ndarray, capsule: FittedCapsule) -> np.ndarray:
    """Each point's distance to the capsule's segment minus its radius [m] (<= 0: inside)."""
    a, b = capsule.start, capsule.end
    ab = b - a
    length2 = float(ab @ ab)
    s = np.zeros(len(points)) if length2 == 0 else np.clip((points - a) @ ab / length2, 0.0, 1.0)
    return np.linalg.norm(points - (a + s[:, None] * ab), axis=1) - capsule.radius
