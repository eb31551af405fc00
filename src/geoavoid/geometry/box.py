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
def pair(a, b, r0, prm):  # noqa: ANN001, ANN201 - compiled
    """Capsule (a, b, r0) against the box ``prm``; the uniform pair tuple (see :mod:`.registry`)."""
    c, R, h = prm[0:3], prm[3:12], prm[12:15]
    x0 = np.empty(3)
    u = np.empty(3)
    for j in range(3):  # R^T (a - c), R^T (b - a); R[i, j] = prm[3 + 3 i + j]
        x0[j] = R[j] * (a[0] - c[0]) + R[3 + j] * (a[1] - c[1]) + R[6 + j] * (a[2] - c[2])
        u[j] = R[j] * (b[0] - a[0]) + R[3 + j] * (b[1] - a[1]) + R[6 + j] * (b[2] - a[2])
    # Breakpoints of f in (0, 1), sorted, between 0 and 1.
    ts = np.empty(8)
    ts[0] = 0.0
    n = 1
    for j in range(3):
        if u[j] != 0.0:
            for sign in (-1.0, 1.0):
                tb = (sign * h[j] - x0[j]) / u[j]
                if 0.0 < tb < 1.0:
                    ts[n] = tb
                    n += 1
    ts[n] = 1.0
    n += 1
    ts[:n].sort()
    best_t, best_f = 0.0, _outside_sq(x0, u, h, 0.0)
    for k in range(n - 1):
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
    q = np.empty(3)  # the nearest box point, box frame
    nb = np.empty(3)  # the normal from the link to the box, box frame
    if best_f > 0.0:
        t = best_t
        dist2 = 0.0
        for j in range(3):
            x = x0[j] + t * u[j]
            q[j] = min(max(x, -h[j]), h[j])
            nb[j] = q[j] - x
            dist2 += nb[j] * nb[j]
        dist = math.sqrt(dist2)
        for j in range(3):
            nb[j] /= dist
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
        for j in range(3):
            q[j] = x0[j] + t * u[j]
            nb[j] = 0.0
        q[axis] = side * h[axis]
        nb[axis] = -side
    qx = c[0] + R[0] * q[0] + R[1] * q[1] + R[2] * q[2]
    qy = c[1] + R[3] * q[0] + R[4] * q[1] + R[5] * q[2]
    qz = c[2] + R[6] * q[0] + R[7] * q[1] + R[8] * q[2]
    nx = R[0] * nb[0] + R[1] * nb[1] + R[2] * nb[2]
    ny = R[3] * nb[0] + R[4] * nb[1] + R[5] * nb[2]
    nz = R[6] * nb[0] + R[7] * nb[1] + R[8] * nb[2]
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
