r"""Box obstacles: a solid oriented box of half extents h around a centre c, rotated by R.

Packed row: ``[cx, cy, cz, R (9, row-major, box frame to world), hx, hy, hz]``
[m]. Against a capsule (a, b, r0), in the box frame
:math:`x(t) = R^T(a - c) + t R^T(b - a)`:

* **separated**: the squared distance to the box
  :math:`f(t) = \sum_j \max(|x_j(t)| - h_j, 0)^2` is convex and piecewise
  quadratic, with breakpoints where :math:`x_j(t) = \pm h_j` (at most six).
  On each piece it is one quadratic, minimised in closed form; the least of
  the pieces' minima is :math:`t^*`, exact. :math:`d = \sqrt{f(t^*)} - r_0`.
* **touching or entering** (:math:`\min f = 0`): the signed distance inside,
  :math:`g(t) = \max_{j, \pm}(\pm x_j(t) - h_j)`, is a maximum of six affine
  functions, so its minimum on [0, 1] lies at an end or where two of them
  cross (15 candidates): :math:`d = \min g - r_0`, the depth of the deepest
  point of the segment (exact for the segment's points, a consistent signed
  measure for the capsule).

The normal points from the link to the box: towards the nearest box point
where separated, minus the outward normal of the nearest face inside. The
centre distance is the distance from the axis to the box surface, :math:`d + r_0`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Annotated, Literal

import numpy as np
import pinocchio as pin
from pydantic import Field

from .._compiled import njit
from ..exceptions import ModelError
from ..schema import AngleVec3, Positive, Vec3
from .base import ObstacleConfigBase, PagePart, check_point, packed, rotation_quaternion
from .motion import Motion, Static

TIER = 2  # compiled into the kernels of scenes with any shape but a sphere, capsule or plane (registry: compile tiers)
POINT_SLOTS = (0,)


@dataclass(frozen=True)
class Box:
    """A solid box: ``center`` [m], ``rotation`` (3, 3) box frame to world, ``half_extents`` (3,) [m] all > 0."""

    name: str
    center: np.ndarray
    rotation: np.ndarray
    half_extents: np.ndarray
    motion: Motion = field(default_factory=Static)
    kind: str = field(default="box", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", check_point(self.center, f"box {self.name!r} center"))
        h = check_point(self.half_extents, f"box {self.name!r} half_extents")
        if not np.all(h > 0):
            raise ModelError(f"box {self.name!r}: half_extents must all be > 0; got {h.tolist()}")
        object.__setattr__(self, "half_extents", h)
        R = np.asarray(self.rotation, dtype=float)
        if R.shape != (3, 3) or not np.all(np.isfinite(R)) or not np.allclose(R.T @ R, np.eye(3), atol=1e-9):
            raise ModelError(f"box {self.name!r}: rotation must be a 3 x 3 rotation matrix")
        if np.linalg.det(R) < 0:
            raise ModelError(f"box {self.name!r}: rotation must have determinant +1 (not a reflection)")
        object.__setattr__(self, "rotation", R)

    def params(self) -> np.ndarray:
        """The packed row ``[center, rotation (row-major), half_extents]``."""
        return packed(self.center, self.rotation, self.half_extents)


class BoxConfig(ObstacleConfigBase):
    """``{type: box, name, center, half_extents, rpy}``; rpy [rad] (roll, pitch, yaw: R = Rz Ry Rx)."""

    type: Literal["box"]
    center: Vec3
    half_extents: Annotated[list[Positive], Field(min_length=3, max_length=3)]
    rpy: AngleVec3 = [0.0, 0.0, 0.0]

    def build(self, scale: float, motion: Motion) -> Box:
        """The SI obstacle (``scale`` converts lengths to [m])."""
        R = pin.rpy.rpyToMatrix(*(float(x) for x in self.rpy))
        return Box(self.name, np.array(self.center) * scale, R, np.array(self.half_extents) * scale, motion)


@njit
def _outside_sq(x0, u, h, t):  # noqa: ANN001, ANN202 - compiled
    """:math:`f(t) = \\sum_j \\max(|x0_j + t u_j| - h_j, 0)^2` [m^2]."""
    f = 0.0
    for j in range(3):
        e = abs(x0[j] + t * u[j]) - h[j]
        if e > 0.0:
            f += e * e
    return f


@njit
def _inside(x0, u, h, t):  # noqa: ANN001, ANN202 - compiled
    """:math:`g(t) = \\max_j (|x0_j + t u_j| - h_j)` [m] and its axis j and side (+1 or -1)."""
    best, axis, side = -1e300, 0, 1.0
    for j in range(3):
        x = x0[j] + t * u[j]
        e = abs(x) - h[j]
        if e > best:
            best, axis, side = e, j, (1.0 if x >= 0.0 else -1.0)
    return best, axis, side


@njit
def _sorted6(a, b, c, d, e, f):  # noqa: ANN001, ANN202 - compiled
    """Six floats in ascending order (an optimal 12-comparator sorting network; no array, no allocation)."""
    a, f = min(a, f), max(a, f)
    b, d = min(b, d), max(b, d)
    c, e = min(c, e), max(c, e)
    b, c = min(b, c), max(b, c)
    d, e = min(d, e), max(d, e)
    a, d = min(a, d), max(a, d)
    c, f = min(c, f), max(c, f)
    a, b = min(a, b), max(a, b)
    c, d = min(c, d), max(c, d)
    e, f = min(e, f), max(e, f)
    b, c = min(b, c), max(b, c)
    d, e = min(d, e), max(d, e)
    return a, b, c, d, e, f


@njit
def _breakpoint(x0, u, h, sign):  # noqa: ANN001, ANN202 - compiled
    """Where :math:`x0 + t u = sign \\cdot h` if that t is in (0, 1), else 1.0 (an empty piece [1, 1] follows)."""
    if u != 0.0:
        tb = (sign * h - x0) / u
        if 0.0 < tb < 1.0:
            return tb
    return 1.0


@njit
def pair(a, b, r0, prm):  # noqa: ANN001, ANN201 - compiled
    """Capsule (a, b, r0) against the box ``prm``; the uniform pair tuple (see :mod:`.registry`).

    Scalars and tuples only: five small arrays and a sort made a pair cost
    about 560 ns on the Talos scene, most of it allocation.
    """
    c, R, h = prm[0:3], prm[3:12], prm[12:15]
    # R^T (a - c), R^T (b - a); R[i, j] = prm[3 + 3 i + j]
    ax, ay, az = a[0] - c[0], a[1] - c[1], a[2] - c[2]
    ux, uy, uz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    x0 = (R[0] * ax + R[3] * ay + R[6] * az, R[1] * ax + R[4] * ay + R[7] * az, R[2] * ax + R[5] * ay + R[8] * az)
    u = (R[0] * ux + R[3] * uy + R[6] * uz, R[1] * ux + R[4] * uy + R[7] * uz, R[2] * ux + R[5] * uy + R[8] * uz)
    # The pieces of f between its breakpoints in (0, 1), in order; a breakpoint outside is 1.0: its piece is empty.
    s0, s1, s2, s3, s4, s5 = _sorted6(
        _breakpoint(x0[0], u[0], h[0], -1.0), _breakpoint(x0[0], u[0], h[0], 1.0),
        _breakpoint(x0[1], u[1], h[1], -1.0), _breakpoint(x0[1], u[1], h[1], 1.0),
        _breakpoint(x0[2], u[2], h[2], -1.0), _breakpoint(x0[2], u[2], h[2], 1.0),
    )  # fmt: skip
    ts = (0.0, s0, s1, s2, s3, s4, s5, 1.0)
    best_t, best_f = 0.0, _outside_sq(x0, u, h, 0.0)
    for k in range(7):
        t0, t1 = ts[k], ts[k + 1]
        if not t1 > t0:
            continue
        tm = 0.5 * (t0 + t1)
        A, B = 0.0, 0.0  # f = A t^2 + 2 B t + C on this piece
        for j in range(3):
            x = x0[j] + tm * u[j]
            if x > h[j]:
                A += u[j] * u[j]
                B += (x0[j] - h[j]) * u[j]
            elif x < -h[j]:
                A += u[j] * u[j]
                B += (x0[j] + h[j]) * u[j]
        cand = min(max(-B / A, t0), t1) if A > 0.0 else t0
        for tc in (cand, t1):
            fc = _outside_sq(x0, u, h, tc)
            if fc < best_f:
                best_t, best_f = tc, fc
    if best_f > 0.0:  # the nearest box point q and the normal nb from the link to the box, box frame
        t = best_t
        px, py, pz = x0[0] + t * u[0], x0[1] + t * u[1], x0[2] + t * u[2]
        q0, q1, q2 = min(max(px, -h[0]), h[0]), min(max(py, -h[1]), h[1]), min(max(pz, -h[2]), h[2])
        n0, n1, n2 = q0 - px, q1 - py, q2 - pz
        dist = math.sqrt(0.0 + n0 * n0 + n1 * n1 + n2 * n2)
        n0, n1, n2 = n0 / dist, n1 / dist, n2 / dist
        sdf = dist
    else:  # touching or inside: the least of g over its vertices
        t = 0.0
        sdf, _, _ = _inside(x0, u, h, 0.0)
        g1, _, _ = _inside(x0, u, h, 1.0)
        if g1 < sdf:
            t, sdf = 1.0, g1
        for k in range(6):
            jk, sk = k // 2, (1.0 if k % 2 else -1.0)
            for m in range(k + 1, 6):
                jm, sm = m // 2, (1.0 if m % 2 else -1.0)
                slope = sk * u[jk] - sm * u[jm]
                if slope == 0.0:
                    continue
                tc = ((sm * x0[jm] - h[jm]) - (sk * x0[jk] - h[jk])) / slope
                if 0.0 < tc < 1.0:
                    gc, _, _ = _inside(x0, u, h, tc)
                    if gc < sdf:
                        t, sdf = tc, gc
        sdf, axis, side = _inside(x0, u, h, t)
        q0 = side * h[0] if axis == 0 else x0[0] + t * u[0]
        q1 = side * h[1] if axis == 1 else x0[1] + t * u[1]
        q2 = side * h[2] if axis == 2 else x0[2] + t * u[2]
        n0 = -side if axis == 0 else 0.0
        n1 = -side if axis == 1 else 0.0
        n2 = -side if axis == 2 else 0.0
    qx = c[0] + R[0] * q0 + R[1] * q1 + R[2] * q2
    qy = c[1] + R[3] * q0 + R[4] * q1 + R[5] * q2
    qz = c[2] + R[6] * q0 + R[7] * q1 + R[8] * q2
    nx = R[0] * n0 + R[1] * n1 + R[2] * n2
    ny = R[3] * n0 + R[4] * n1 + R[5] * n2
    nz = R[6] * n0 + R[7] * n1 + R[8] * n2
    return t, 0.0, sdf - r0, qx, qy, qz, nx, ny, nz, sdf, t, nx, ny, nz


def draw(ax, prm: np.ndarray, color: str = "tab:red", data: np.ndarray | None = None) -> None:  # noqa: ANN001, ARG001
    """The box ``prm`` (its six faces) on a 3-D matplotlib axis, in [mm]."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    c, R, h = prm[0:3], prm[3:12].reshape(3, 3), prm[12:15]
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    world = (c + corners @ R.T) * 1e3
    faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
    ax.add_collection3d(Poly3DCollection([world[f] for f in faces], facecolor=color, alpha=0.2, edgecolor=color))
    ax.auto_scale_xyz(world[:, 0], world[:, 1], world[:, 2], had_data=True)



def page_parts(prm: np.ndarray, data: np.ndarray | None = None) -> list[PagePart]:  # noqa: ARG001
    """The box on the 3-D page: at its centre, rotated by its frame."""
    return [PagePart("", "box", tuple(float(v) for v in 2.0 * prm[12:15]), np.zeros(3),
                     rotation_quaternion(prm[3:12].reshape(3, 3)))]  # fmt: skip


#: The registry reads these two names of every shape module.
OBSTACLE = Box
CONFIG = BoxConfig


def bounding_sphere(prm: np.ndarray) -> tuple[float, float, float, float]:
    """(centre [m], radius [m]) of a ball holding the box: around its centre, to its corners."""
    return float(prm[0]), float(prm[1]), float(prm[2]), float(np.linalg.norm(prm[12:15]))
