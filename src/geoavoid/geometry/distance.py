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
  Brent's method to :math:`10^{-13}`, pair by pair in compiled code (numba;
  the fused step calls the same routine). Where separated this is the exact
  distance; where the capsule penetrates, the gap is
  :math:`\min_t \mathrm{sdf}(p(t)) - r_0`, the depth of the deepest point of the
  segment (exact for spheres, a consistent signed measure for cylinders).

All lengths are in [m].
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._compiled import njit

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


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
    zero-length cases handled (:func:`segment_segment_pair`, compiled, row by
    row). Shapes (N, 3) -> (N,), (N,).
    """
    a, b, c, e = np.broadcast_arrays(*(np.atleast_2d(np.asarray(x, dtype=float)) for x in (a, b, c, e)))
    out = np.empty((a.shape[0], 2))
    _segment_segment_batch(*(np.ascontiguousarray(x) for x in (a, b, c, e)), out)
    return out[:, 0], out[:, 1]


@njit
def segment_segment_pair(a, b, c, e):  # noqa: ANN001, ANN201 - compiled
    """Closest-point parameters (s, t) of one pair of segments a-b, c-e (points (3,))."""
    d1x, d1y, d1z = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    d2x, d2y, d2z = e[0] - c[0], e[1] - c[1], e[2] - c[2]
    rx, ry, rz = a[0] - c[0], a[1] - c[1], a[2] - c[2]
    aa = d1x * d1x + d1y * d1y + d1z * d1z
    ee = d2x * d2x + d2y * d2y + d2z * d2z
    f = d2x * rx + d2y * ry + d2z * rz
    cc = d1x * rx + d1y * ry + d1z * rz
    bb = d1x * d2x + d1y * d2y + d1z * d2z
    denom = aa * ee - bb * bb
    s = (bb * f - cc * ee) / denom if denom > 1e-14 * max(aa * ee, 1e-300) else 0.0
    s = min(max(s, 0.0), 1.0)
    t = (bb * s + f) / (ee if ee > 0 else 1.0)
    if t < 0:
        s = min(max(-cc / (aa if aa > 0 else 1.0), 0.0), 1.0)
    elif t > 1:
        s = min(max((bb - cc) / (aa if aa > 0 else 1.0), 0.0), 1.0)
    t = min(max(t, 0.0), 1.0)
    if aa <= 0 and ee > 0:
        t = min(max(f / ee, 0.0), 1.0)
    if aa <= 0:
        s = 0.0
    if ee <= 0 and aa > 0:
        s = min(max(-cc / aa, 0.0), 1.0)
    if ee <= 0:
        t = 0.0
    return s, t


@njit
def _segment_segment_batch(a, b, c, e, out):  # noqa: ANN001, ANN202 - compiled
    """:func:`segment_segment_pair` for every row, into ``out`` (N, 2)."""
    for k in range(a.shape[0]):
        out[k, 0], out[k, 1] = segment_segment_pair(a[k], b[k], c[k], e[k])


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


@njit
def _line_sdf(t, za, zu, A, B, C, half, radius):  # noqa: ANN001, ANN202 - compiled
    """Signed distance to the cylinder at p(t), from z(t) = za + t zu and rho(t)^2 = A + 2 B t + C t^2."""
    rho2 = A + (2.0 * B + C * t) * t
    dr = (math.sqrt(rho2) if rho2 > 0.0 else 0.0) - radius
    dz = abs(za + zu * t) - half
    if dr > 0.0 or dz > 0.0:
        dr, dz = (dr if dr > 0.0 else 0.0), (dz if dz > 0.0 else 0.0)
        return math.sqrt(dr * dr + dz * dz)
    return dr if dr > dz else dz


@njit
def _polish(t, za, zu, A, B, C, half, radius):  # noqa: ANN001, ANN202 - compiled
    r"""Refine an interior minimiser where the line sdf is smooth there.

    Function values resolve a smooth minimum only to about
    :math:`\sqrt{\varepsilon}` in t (1e-8), and the gradient of the gap, taken
    at :math:`t^*`, would inherit that. Where the nearest face is the lateral
    surface (outside, or inside nearer to it than to a cap) the sdf is
    :math:`\rho(t) - r`, minimal at :math:`t = -B/C`; at an edge (outside
    both) it is :math:`\sqrt{\Delta\rho^2 + \Delta z^2}`, and Newton's method
    on the derivative of its square converges in a few steps. Elsewhere the
    minimum is a kink or a cap, which Brent's method resolves to 1e-13. A
    refined t is kept only if it stays in the same region, within 1e-6 of
    Brent's, and does not raise the sdf beyond rounding.
    """
    if t <= 0.0 or t >= 1.0:
        return t

    def region(t):
        rho = math.sqrt(max(A + (2.0 * B + C * t) * t, 0.0))
        dr, dz = rho - radius, abs(za + zu * t) - half
        if dr > 0.0 and dz > 0.0:
            return 2  # edge
        if (dr > 0.0 and dz <= 0.0) or (dr <= 0.0 and dz <= 0.0 and dr > dz):
            return 1  # lateral surface nearest
        return 0

    kind = region(t)
    candidate = t
    if kind == 1 and C > 0.0:
        candidate = -B / C
    elif kind == 2:
        for _ in range(8):
            rho = math.sqrt(A + (2.0 * B + C * candidate) * candidate)
            z = za + zu * candidate
            dr, dz = rho - radius, abs(z) - half
            d_rho = (B + C * candidate) / rho
            d_dz = zu if z >= 0.0 else -zu
            slope = dr * d_rho + dz * d_dz  # half the derivative of dr^2 + dz^2
            curvature = d_rho * d_rho + dr * (C - d_rho * d_rho) / rho + zu * zu
            if not curvature > 0.0:
                return t
            step = slope / curvature
            candidate -= step
            if abs(step) < 1e-16 or not 0.0 < candidate < 1.0:
                break
    if not (0.0 < candidate < 1.0) or abs(candidate - t) > 1e-6 or region(candidate) != kind:
        return t
    # Not higher than at Brent's t, up to rounding (at a flat minimum the two differ by ulps).
    f_t, f_c = _line_sdf(t, za, zu, A, B, C, half, radius), _line_sdf(candidate, za, zu, A, B, C, half, radius)
    return candidate if f_c <= f_t + 1e-15 * (1.0 + abs(f_t)) else t


@njit
def _brent_scalar(za, zu, A, B, C, half, radius) -> float:
    """Minimiser of the line sdf on [0, 1] by Brent's method, in plain floats.

    Parabolic steps where the function is smooth, golden-section steps
    otherwise (Brent 1973, as in Numerical Recipes ``brent``); stops when the
    bracket is below ``1e-13``. The end points are checked last, since the
    minimum of a convex function may sit there; a smooth interior minimum is
    then refined (:func:`_polish`).
    """

    def f(t):
        return _line_sdf(t, za, zu, A, B, C, half, radius)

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
    return _polish(best, za, zu, A, B, C, half, radius)


@njit
def _any_perpendicular_scalar(ux: float, uy: float, uz: float) -> tuple[float, float, float]:
    """:func:`_any_perpendicular` for one vector."""
    tx, ty = (1.0, 0.0) if abs(ux) < 0.9 else (0.0, 1.0)
    px, py, pz = -uz * ty, uz * tx, ux * ty - uy * tx  # u x (tx, ty, 0)
    norm = math.sqrt(px * px + py * py + pz * pz)
    if norm > 1e-12:
        return px / norm, py / norm, pz / norm
    return 0.0, 0.0, 1.0


@njit
def capsule_cylinder_pair(a, b, base, top, radius):  # noqa: ANN001, ANN201 - compiled
    r"""Nearest axis point of segment a-b to a solid cylinder, for one pair.

    :math:`t^* = \arg\min_t \mathrm{sdf}(a + t(b-a))` by :func:`_brent_scalar`,
    then the sdf there, the nearest point q of the cylinder's surface and the
    gradient of the sdf (the outward unit normal of the nearest face; any
    perpendicular to the axis for a point on it). Points (3,) [m], radius [m].

    Returns:
        ``(t, sdf, qx, qy, qz, gx, gy, gz)``.
    """
    ex, ey, ez = top[0] - base[0], top[1] - base[1], top[2] - base[2]
    length = math.sqrt(ex * ex + ey * ey + ez * ez)
    kx, ky, kz = ex / length, ey / length, ez / length  # the axis
    mx, my, mz = 0.5 * (base[0] + top[0]), 0.5 * (base[1] + top[1]), 0.5 * (base[2] + top[2])
    half = 0.5 * length
    ux, uy, uz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    wx, wy, wz = a[0] - mx, a[1] - my, a[2] - mz
    za, zu = wx * kx + wy * ky + wz * kz, ux * kx + uy * ky + uz * kz
    rax, ray, raz = wx - za * kx, wy - za * ky, wz - za * kz  # radial parts, perpendicular to the axis
    rux, ruy, ruz = ux - zu * kx, uy - zu * ky, uz - zu * kz
    A = rax * rax + ray * ray + raz * raz
    B = rax * rux + ray * ruy + raz * ruz
    C = rux * rux + ruy * ruy + ruz * ruz
    t = _brent_scalar(za, zu, A, B, C, half, radius)
    # The nearest point of the surface and the sdf gradient at p(t*)
    px, py, pz = a[0] + t * ux, a[1] + t * uy, a[2] + t * uz
    vx, vy, vz = px - mx, py - my, pz - mz
    z = vx * kx + vy * ky + vz * kz
    sx, sy, sz = vx - z * kx, vy - z * ky, vz - z * kz
    rho = math.sqrt(sx * sx + sy * sy + sz * sz)
    if rho > 1e-15:
        rx, ry, rz = sx / rho, sy / rho, sz / rho
    else:
        rx, ry, rz = _any_perpendicular_scalar(kx, ky, kz)
    dr, dz = rho - radius, abs(z) - half
    sign_z = 1.0 if z >= 0 else -1.0
    outside = dr > 0 or dz > 0
    if outside:  # clamp to the solid
        rho_c, z_c = min(rho, radius), min(max(z, -half), half)
    elif dr > dz:  # inside: push to the nearest face
        rho_c, z_c = radius, z
    else:
        rho_c, z_c = rho, sign_z * half
    qx, qy, qz = mx + z_c * kx + rho_c * rx, my + z_c * ky + rho_c * ry, mz + z_c * kz + rho_c * rz
    if dr > dz:
        gx, gy, gz = rx, ry, rz
    else:
        gx, gy, gz = sign_z * kx, sign_z * ky, sign_z * kz
    if outside:
        dr_out, dz_out = max(dr, 0.0), max(dz, 0.0)
        sdf = math.sqrt(dr_out * dr_out + dz_out * dz_out)
        ox, oy, oz = px - qx, py - qy, pz - qz
        norm = math.sqrt(ox * ox + oy * oy + oz * oz)
        if norm > 1e-15:
            gx, gy, gz = ox / norm, oy / norm, oz / norm
    else:
        sdf = max(dr, dz)
    return t, sdf, qx, qy, qz, gx, gy, gz


@njit
def _capsule_cylinder_batch(a, b, base, top, radius, out):  # noqa: ANN001, ANN202 - compiled
    """:func:`capsule_cylinder_pair` for every row, into ``out`` (N, 8)."""
    for k in range(a.shape[0]):
        row = capsule_cylinder_pair(a[k], b[k], base[k], top[k], radius[k])
        for i in range(8):
            out[k, i] = row[i]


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
    Brent's method finds :math:`t^*` to :math:`10^{-13}`
    (:func:`capsule_cylinder_pair`, compiled). Along the line :math:`z(t)` is
    affine and :math:`\rho(t)^2` quadratic, so each evaluation is a handful of
    operations. Shapes: points (N, 3), radii (N,).
    """
    a, b, base, top = (np.ascontiguousarray(np.atleast_2d(x), dtype=float) for x in (a, b, base, top))
    a, b, base, top = np.broadcast_arrays(a, b, base, top)
    n = a.shape[0]
    radius = np.ascontiguousarray(np.broadcast_to(radius, (n,)), dtype=float)
    out = np.empty((n, 8))
    _capsule_cylinder_batch(*(np.ascontiguousarray(x) for x in (a, b, base, top)), radius, out)
    t, sdf, q, n_obstacle = out[:, 0], out[:, 1], out[:, 2:5], -out[:, 5:8]
    p = a + t[:, None] * (b - a)
    r0 = np.broadcast_to(r0, (n,))
    return Proximity(sdf - r0, p + r0[:, None] * n_obstacle, q, n_obstacle, t)
