r"""Cylinder obstacles: a finite solid cylinder of radius r whose axis runs from ``base`` to ``top``.

Packed row: ``[base x, y, z, top x, y, z, r]`` [m]. Any axis; the paper's
column (Fig. 2) has ``base = O1`` and ``top = O2``. Against a capsule (a, b, r0):

.. math:: d = \min_{t\in[0,1]} \mathrm{sdf}_{cyl}(a + t(b-a)) - r_0

The sdf of a convex set is convex, so is its restriction to the segment;
Brent's method finds :math:`t^*` to :math:`10^{-13}`, then :func:`_polish`
refines a smooth interior minimum. Along the line :math:`z(t)` is affine and
:math:`\rho(t)^2` quadratic, so each evaluation is a handful of operations.
Where separated this is the exact distance; where the capsule penetrates, the
gap is the depth of the deepest point of the segment minus r0 (a consistent
signed measure, not the exact penetration depth). The *centre distance* is
the distance between the link segment and the axis segment (the paper's
:math:`O_3 D_1`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .._compiled import njit
from ..exceptions import ModelError
from ..schema import Positive, Vec3
from .base import ObstacleConfigBase, PagePart, any_perpendicular, check_point, check_positive, draw_tube, packed, y_to
from .capsule import segment_segment_pair
from .motion import Motion, Static

TIER = 2  # compiled into the kernels of scenes with any shape but a sphere, capsule or plane (registry: compile tiers)
POINT_SLOTS = (0, 3)
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


@dataclass(frozen=True)
class Cylinder:
    """Finite solid cylinder of ``radius`` [m] whose axis runs from ``base`` to ``top`` [m]."""

    name: str
    base: np.ndarray
    top: np.ndarray
    radius: float
    motion: Motion = field(default_factory=Static)
    kind: str = field(default="cylinder", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "base", check_point(self.base, f"cylinder {self.name!r} base"))
        object.__setattr__(self, "top", check_point(self.top, f"cylinder {self.name!r} top"))
        object.__setattr__(self, "radius", check_positive(self.radius, f"cylinder {self.name!r} radius"))
        if not np.linalg.norm(self.top - self.base) > 0:
            raise ModelError(f"cylinder {self.name!r}: base and top coincide (zero axis)")

    @property
    def length(self) -> float:
        """Axis length [m]."""
        return float(np.linalg.norm(self.top - self.base))

    @property
    def axis(self) -> np.ndarray:
        """Unit axis from base to top."""
        return (self.top - self.base) / self.length

    @property
    def center(self) -> np.ndarray:
        """Mid-point of the axis [m]."""
        return 0.5 * (self.base + self.top)

    def params(self) -> np.ndarray:
        """The packed row ``[base, top, radius]``."""
        return packed(self.base, self.top, self.radius)


class CylinderConfig(ObstacleConfigBase):
    """``{type: cylinder, name, base, top, radius}``: any axis."""

    type: Literal["cylinder"]
    base: Vec3
    top: Vec3
    radius: Positive

    def build(self, scale: float, motion: Motion) -> Cylinder:
        """The SI obstacle (``scale`` converts lengths to [m])."""
        return Cylinder(self.name, np.array(self.base) * scale, np.array(self.top) * scale, self.radius * scale, motion)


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
        rx, ry, rz = any_perpendicular(kx, ky, kz)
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
def pair(a, b, r0, prm):  # noqa: ANN001, ANN201 - compiled
    """Capsule (a, b, r0) against the cylinder ``prm``; the uniform pair tuple (see :mod:`.registry`).

    The normal is minus the sdf gradient at :math:`p(t^*)`; the centre part is
    the closest pair of points of the link segment and the axis segment.
    """
    base, top = prm[0:3], prm[3:6]
    t, sdf, qx, qy, qz, gx, gy, gz = capsule_cylinder_pair(a, b, base, top, prm[6])
    s, r = segment_segment_pair(a, b, base, top)
    dx = base[0] + r * (top[0] - base[0]) - (a[0] + s * (b[0] - a[0]))
    dy = base[1] + r * (top[1] - base[1]) - (a[1] + s * (b[1] - a[1]))
    dz = base[2] + r * (top[2] - base[2]) - (a[2] + s * (b[2] - a[2]))
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist > 1e-15:
        cx, cy, cz = dx / dist, dy / dist, dz / dist
    else:  # the link crosses the axis: any normal of the link
        cx, cy, cz = any_perpendicular(b[0] - a[0], b[1] - a[1], b[2] - a[2])
    return t, 0.0, sdf - r0, qx, qy, qz, -gx, -gy, -gz, dist, s, cx, cy, cz


def draw(ax, prm: np.ndarray, color: str = "tab:red", data: np.ndarray | None = None) -> None:  # noqa: ANN001, ARG001
    """The cylinder ``prm`` on a 3-D matplotlib axis, in [mm]."""
    draw_tube(ax, prm[0:3], prm[3:6], prm[6], color)



def page_parts(prm: np.ndarray, data: np.ndarray | None = None) -> list[PagePart]:  # noqa: ARG001
    """The cylinder on the 3-D page: its body from the base (the anchor) to the top."""
    axis = np.asarray(prm[3:6], dtype=float) - prm[0:3]
    length = float(np.linalg.norm(axis))
    return [PagePart("body", "cylinder", (length, float(prm[6])), 0.5 * axis, y_to(axis / length))]


#: The registry reads these two names of every shape module.
OBSTACLE = Cylinder
CONFIG = CylinderConfig


def bounding_sphere(prm: np.ndarray) -> tuple[float, float, float, float]:
    """(centre [m], radius [m]) of a ball holding the cylinder: around the axis' middle, to the rims."""
    a, b = np.asarray(prm[0:3], dtype=float), np.asarray(prm[3:6], dtype=float)
    m = 0.5 * (a + b)
    return float(m[0]), float(m[1]), float(m[2]), float(math.hypot(0.5 * np.linalg.norm(b - a), prm[6]))
