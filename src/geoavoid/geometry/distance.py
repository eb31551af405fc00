r"""Exact distances between link capsules and obstacles, batched over pairs.

Every kernel takes arrays with a leading batch dimension N and returns a
:class:`Proximity` of arrays. Signs and names follow one rule: ``normal`` is the
unit vector from the link towards the obstacle, so that the gradient of the
surface gap with respect to the joints is

.. math:: \nabla_q d = -n^T J_p(p(t^*)),\qquad p(t) = a + t (b - a),

with :math:`t^*` held fixed (Danskin's theorem), :math:`J_p` the translational
Jacobian of the segment point.

* Sphere: closed form, clamped projection of the centre on the segment.
* Cylinder: the signed distance function of a solid finite cylinder is convex,
  so is its restriction to the segment; the minimiser :math:`t^*` is found by
  golden-section search to :math:`10^{-13}`. Where separated this is the exact
  distance; where the capsule penetrates, the gap is
  :math:`\min_t \mathrm{sdf}(p(t)) - r_0`, the depth of the deepest point of the
  segment (exact for spheres, a consistent signed measure for cylinders).

All lengths are in [m].
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

_GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0
_GOLDEN_ITERATIONS = 64  # 0.618**64 < 1e-13 of the segment length


class Proximity(NamedTuple):
    """Distance between a link capsule and an obstacle (arrays over a batch).

    Attributes:
        distance: Signed surface gap [m]; negative when penetrating, shape (N,).
        point_link: Witness point on the link surface [m], shape (N, 3).
        point_obstacle: Witness point on the obstacle surface [m], shape (N, 3).
        normal: Unit vector from the link towards the obstacle, shape (N, 3).
        t: Segment parameter of the closest axis point, in [0, 1], shape (N,).
    """

    distance: np.ndarray
    point_link: np.ndarray
    point_obstacle: np.ndarray
    normal: np.ndarray
    t: np.ndarray


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", u, v)


def _any_perpendicular(u: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to each row of ``u`` (any one if u = 0)."""
    u = np.atleast_2d(u)
    trial = np.where(np.abs(u[:, [0]]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    p = np.cross(u, trial)
    norm = np.linalg.norm(p, axis=1, keepdims=True)
    p = np.where(norm > 1e-12, p / np.where(norm > 0, norm, 1.0), np.array([[0, 0, 1.0]]))
    return p


def _unit(v: np.ndarray, fallback) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``v`` normalised, and their norms.

    Rows of (near) zero norm take the rows of ``fallback``, an array or a
    callable returning one (called only then).
    """
    norm = np.sqrt(_dot(v, v))
    safe = norm > 1e-15
    if safe.all():
        return v / norm[:, None], norm
    fallback = fallback() if callable(fallback) else fallback
    out = np.where(safe[:, None], v / np.where(safe, norm, 1.0)[:, None], fallback)
    return out, norm


def closest_segment_parameter(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    r"""Parameter of the point of segment a-b closest to p.

    .. math:: t^* = \mathrm{clip}\left(\frac{(p-a)\cdot(b-a)}{|b-a|^2}, 0, 1\right)

    A zero-length segment gives t = 0. Shapes (N, 3) -> (N,).
    """
    u = b - a
    uu = _dot(u, u)
    t = _dot(p - a, u) / np.where(uu > 0, uu, 1.0)
    return np.where(uu > 0, np.clip(t, 0.0, 1.0), 0.0)


def segment_segment_parameters(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, e: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Parameters (s, t) of the closest points of segments a-b and c-e.

    Ericson, *Real-Time Collision Detection*, 5.1.9, with the parallel and the
    zero-length cases handled. Shapes (N, 3) -> (N,), (N,).
    """
    d1 = b - a
    d2 = e - c
    r = a - c
    aa = _dot(d1, d1)
    ee = _dot(d2, d2)
    f = _dot(d2, r)
    cc = _dot(d1, r)
    bb = _dot(d1, d2)
    denom = aa * ee - bb * bb
    tiny = 1e-300
    # General case: s from the infinite-line solution, clamped.
    s = np.where(denom > 1e-14 * np.maximum(aa * ee, tiny), (bb * f - cc * ee) / np.where(denom > 0, denom, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    t = (bb * s + f) / np.where(ee > 0, ee, 1.0)
    # Re-clamp t and recompute s.
    t_low = t < 0
    t_high = t > 1
    s = np.where(t_low, np.clip(-cc / np.where(aa > 0, aa, 1.0), 0, 1), s)
    s = np.where(t_high, np.clip((bb - cc) / np.where(aa > 0, aa, 1.0), 0, 1), s)
    t = np.clip(t, 0.0, 1.0)
    # Degenerate segments.
    only_second = (aa <= 0) & (ee > 0)
    t = np.where(only_second, np.clip(f / np.where(ee > 0, ee, 1.0), 0, 1), t)
    s = np.where(aa <= 0, 0.0, s)
    only_first = (ee <= 0) & (aa > 0)
    s = np.where(only_first, np.clip(-cc / np.where(aa > 0, aa, 1.0), 0, 1), s)
    t = np.where(ee <= 0, 0.0, t)
    return s, t


def segment_segment_distance(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, e: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance [m] between segments a-b and c-e, with the parameters (s, t)."""
    s, t = segment_segment_parameters(a, b, c, e)
    p = a + s[:, None] * (b - a)
    q = c + t[:, None] * (e - c)
    return np.linalg.norm(q - p, axis=1), s, t


def capsule_sphere(a: np.ndarray, b: np.ndarray, r0: np.ndarray, center: np.ndarray, radius: np.ndarray) -> Proximity:
    r"""Signed gap between capsules (a, b, r0) and spheres (center, radius).

    .. math:: d = |c - p(t^*)| - r - r_0  \quad\text{(paper eq. 1)}

    When the centre lies on the segment axis the normal is any unit vector
    perpendicular to the segment (the gap is then exactly :math:`-r-r_0`).
    Shapes: points (N, 3), radii (N,).
    """
    t = closest_segment_parameter(a, b, center)
    p = a + t[:, None] * (b - a)
    n, centre_distance = _unit(center - p, lambda: _any_perpendicular(b - a))
    gap = centre_distance - radius - r0
    return Proximity(gap, p + r0[:, None] * n, center - radius[:, None] * n, n, t)


def _cylinder_sdf(
    p: np.ndarray, center: np.ndarray, axis: np.ndarray, half: np.ndarray, radius: np.ndarray
) -> np.ndarray:
    """Signed distance from points p to solid cylinders, shapes (..., 3) -> (...)."""
    v = p - center
    z = _dot(v, axis)
    rho = np.linalg.norm(v - z[..., None] * axis, axis=-1)
    dr = rho - radius
    dz = np.abs(z) - half
    outside = np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0))
    inside = np.minimum(np.maximum(dr, dz), 0.0)
    return outside + inside


def point_cylinder(
    p: np.ndarray, center: np.ndarray, axis: np.ndarray, half: np.ndarray, radius: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Signed distance, nearest surface point and sdf gradient of points p to cylinders.

    Returns:
        ``(sdf, q, grad)``: the signed distance (N,) [m], the nearest point of
        the cylinder's surface (N, 3) [m], and the gradient of the sdf at p
        (N, 3), the outward unit normal of the nearest face.
    """
    v = p - center
    z = _dot(v, axis)
    radial = v - z[:, None] * axis
    e_r, rho = _unit(radial, lambda: _any_perpendicular(axis))
    dr = rho - radius
    dz = np.abs(z) - half
    sign_z = np.where(z >= 0, 1.0, -1.0)
    is_outside = (dr > 0) | (dz > 0)
    # Outside: clamp to the solid; inside: push to the nearest face.
    rho_c = np.where(is_outside, np.minimum(rho, radius), np.where(dr > dz, radius, rho))
    z_c = np.where(is_outside, np.clip(z, -half, half), np.where(dr > dz, z, sign_z * half))
    q = center + z_c[:, None] * axis + rho_c[:, None] * e_r
    sdf = np.where(
        is_outside,
        np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0)),
        np.maximum(dr, dz),
    )
    inside_normal = np.where((dr > dz)[:, None], e_r, sign_z[:, None] * axis)
    outward, _ = _unit(p - q, inside_normal)
    gradient = np.where(is_outside[:, None], outward, inside_normal)
    return sdf, q, gradient


def _line_sdf(t, za, zu, A, B, C, half, radius):
    """Signed distance to the cylinder along the line p(t).

    From z(t) = za + t zu and rho(t)^2 = A + 2 B t + C t^2; works on floats and
    on arrays.
    """
    rho2 = A + (2.0 * B + C * t) * t
    dr = np.sqrt(np.maximum(rho2, 0.0)) - radius
    dz = np.abs(za + zu * t) - half
    return np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0)) + np.minimum(np.maximum(dr, dz), 0.0)


def _brent_scalar(za, zu, A, B, C, half, radius) -> float:
    """Minimiser of the line sdf on [0, 1] by Brent's method, in plain floats (small batches).

    Parabolic steps where the function is smooth, golden-section steps
    otherwise (Brent 1973, as in Numerical Recipes ``brent``); stops when the
    bracket is below ``1e-13``. The end points are checked last, since the
    minimum of a convex function may sit there.
    """
    sqrt = math.sqrt

    def f(t):
        rho2 = A + (2.0 * B + C * t) * t
        dr = (sqrt(rho2) if rho2 > 0.0 else 0.0) - radius
        dz = abs(za + zu * t) - half
        if dr > 0.0 or dz > 0.0:
            return math.hypot(dr if dr > 0.0 else 0.0, dz if dz > 0.0 else 0.0)
        return dr if dr > dz else dz

    # Convexity: if f clearly rises from an end point, the minimiser lies within
    # eps of it (its value within eps |f'| < 1e-10 of the end's), and Brent's
    # method, only linear at an end point, is not needed. "Clearly": by more
    # than the rounding of f, so a nearly flat start still gets the full search.
    eps, margin = 1e-10, 1e-14
    f0, f1 = f(0.0), f(1.0)
    if f(eps) > f0 + margin:
        return 0.0
    if f(1.0 - eps) > f1 + margin:
        return 1.0
    cgold = 1.0 - _GOLDEN  # 0.381966...
    lo, hi = 0.0, 1.0
    x = w = v = lo + cgold * (hi - lo)
    fx = fw = fv = f(x)
    d = e = 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        tol1 = 1e-14 + 1e-12 * abs(x)
        tol2 = 2.0 * tol1
        if abs(x - mid) <= tol2 - 0.5 * (hi - lo) or hi - lo < 1e-13:
            break
        parabolic = False
        if abs(e) > tol1:
            r = (x - w) * (fx - fv)
            q = (x - v) * (fx - fw)
            p = (x - v) * q - (x - w) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            if abs(p) < abs(0.5 * q * e) and q * (lo - x) < p < q * (hi - x):
                e, d = d, p / q
                u = x + d
                if u - lo < tol2 or hi - u < tol2:
                    d = tol1 if mid >= x else -tol1
                parabolic = True
        if not parabolic:
            e = (hi - x) if x < mid else (lo - x)
            d = cgold * e
        u = x + (d if abs(d) >= tol1 else (tol1 if d > 0 else -tol1))
        fu = f(u)
        if fu <= fx:
            if u >= x:
                lo = x
            else:
                hi = x
            v, w, x = w, x, u
            fv, fw, fx = fw, fx, fu
        else:
            if u < x:
                lo = u
            else:
                hi = u
            if fu <= fw or w == x:
                v, w = w, u
                fv, fw = fw, fu
            elif fu <= fv or v == x or v == w:
                v, fv = u, fu
    best, f_best = x, fx
    for end, f_end in ((0.0, f0), (1.0, f1)):
        if f_end < f_best:
            best, f_best = end, f_end
    return best


#: Below this many pairs the golden-section search runs in plain floats (less overhead).
SCALAR_BATCH = 16


def capsule_cylinder(
    a: np.ndarray,
    b: np.ndarray,
    r0: np.ndarray,
    base: np.ndarray,
    top: np.ndarray,
    radius: np.ndarray,
) -> Proximity:
    r"""Signed gap between capsules (a, b, r0) and finite solid cylinders (base, top, radius).

    .. math:: d = \min_{t\in[0,1]} \mathrm{sdf}_{cyl}(a + t(b-a)) - r_0

    The sdf of a convex set is convex, so is its restriction to the segment;
    golden-section search (batches) or Brent's method (small batches) finds
    :math:`t^*` to :math:`10^{-13}`. Along the line,
    :math:`z(t)` is affine and :math:`\rho(t)^2` quadratic, so each evaluation
    is a handful of operations. Shapes: points (N, 3), radii (N,).
    """
    length = np.linalg.norm(top - base, axis=1)
    axis = (top - base) / length[:, None]
    center = 0.5 * (base + top)
    half = 0.5 * length
    u = b - a
    w = a - center
    za = _dot(w, axis)
    zu = _dot(u, axis)
    ra = w - za[:, None] * axis  # radial parts, perpendicular to the axis
    ru = u - zu[:, None] * axis
    A, B, C = _dot(ra, ra), _dot(ra, ru), _dot(ru, ru)
    if len(a) <= SCALAR_BATCH:
        t = np.array(
            [
                _brent_scalar(*args)
                for args in zip(
                    za.tolist(),
                    zu.tolist(),
                    A.tolist(),
                    B.tolist(),
                    C.tolist(),
                    half.tolist(),
                    radius.tolist(),
                    strict=True,
                )
            ]
        )
    else:
        lo = np.zeros(len(a))
        hi = np.ones(len(a))
        x1 = hi - _GOLDEN * (hi - lo)
        x2 = lo + _GOLDEN * (hi - lo)
        f1 = _line_sdf(x1, za, zu, A, B, C, half, radius)
        f2 = _line_sdf(x2, za, zu, A, B, C, half, radius)
        for _ in range(_GOLDEN_ITERATIONS):
            left = f1 <= f2  # minimiser in [lo, x2]
            hi = np.where(left, x2, hi)
            lo = np.where(left, lo, x1)
            x2_new = np.where(left, x1, lo + _GOLDEN * (hi - lo))
            x1_new = np.where(left, hi - _GOLDEN * (hi - lo), x2)
            f_new = _line_sdf(np.where(left, x1_new, x2_new), za, zu, A, B, C, half, radius)
            f1, f2 = np.where(left, f_new, f2), np.where(left, f1, f_new)
            x1, x2 = x1_new, x2_new
        t = 0.5 * (lo + hi)
        # The minimum of a convex function on [0, 1] may sit at an end point.
        candidates = np.stack([t, np.zeros_like(t), np.ones_like(t)], axis=1)
        values = _line_sdf(
            candidates, za[:, None], zu[:, None], A[:, None], B[:, None], C[:, None], half[:, None], radius[:, None]
        )
        t = candidates[np.arange(len(t)), np.argmin(values, axis=1)]
    p = a + t[:, None] * u
    sdf, q, gradient = point_cylinder(p, center, axis, half, radius)
    n = -gradient
    return Proximity(sdf - r0, p + r0[:, None] * n, q, n, t)
