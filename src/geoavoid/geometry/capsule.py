r"""Capsule obstacles and link-link pairs: a segment c-e swept by a ball of radius r1.

Packed row: ``[cx, cy, cz, ex, ey, ez, r1]`` [m]. Against a capsule (a, b, r0),
the closest points of the two segments (Ericson, *Real-Time Collision
Detection*, 5.1.9, with the parallel and zero-length cases):

.. math:: (s^*, u^*) = \arg\min_{s, u \in [0, 1]} |c + u (e - c) - a - s (b - a)|,
          \qquad d = |q - p| - r_0 - r_1

with :math:`p = a + s^*(b - a)`, :math:`q = c + u^*(e - c)` and the normal
:math:`n = (q - p)/|q - p|` from the first capsule to the second. Where the
axes cross (:math:`|q - p| = 0`) n is the unit normal of both axes (any
normal of the first when they are parallel too). The centre distance is the
axis distance :math:`|q - p|`. The same routine serves self-collision pairs,
whose second capsule is a link (its end points are read from the robot).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from .._compiled import njit, njit_inline
from ..schema import Positive, Vec3
from .base import (
    ObstacleConfigBase,
    PagePart,
    any_perpendicular,
    check_point,
    check_positive,
    draw_capsule_surface,
    packed,
    y_to,
)
from .motion import Motion, Static

TIER = 1  # compiled into the kernels of scenes with a capsule obstacle or self pairs (registry: compile tiers)
POINT_SLOTS = (0, 3)


@dataclass(frozen=True)
class Capsule:
    """A capsule obstacle: segment ``start``-``end`` [m] swept by a ball of ``radius`` [m]."""

    name: str
    start: np.ndarray
    end: np.ndarray
    radius: float
    motion: Motion = field(default_factory=Static)
    kind: str = field(default="capsule", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", check_point(self.start, f"capsule {self.name!r} start"))
        object.__setattr__(self, "end", check_point(self.end, f"capsule {self.name!r} end"))
        object.__setattr__(self, "radius", check_positive(self.radius, f"capsule {self.name!r} radius"))

    def params(self) -> np.ndarray:
        """The packed row ``[start, end, radius]``."""
        return packed(self.start, self.end, self.radius)


class CapsuleConfig(ObstacleConfigBase):
    """``{type: capsule, name, start, end, radius}`` (start = end is a sphere)."""

    type: Literal["capsule"]
    start: Vec3
    end: Vec3
    radius: Positive

    def build(self, scale: float, motion: Motion) -> Capsule:
        """The SI obstacle (``scale`` converts lengths to [m])."""
        return Capsule(self.name, np.array(self.start) * scale, np.array(self.end) * scale, self.radius * scale, motion)


@njit
def segment_segment_pair(a, b, c, e):  # noqa: ANN001, ANN201 - compiled
    """Closest-point parameters (s, u) of one pair of segments a-b, c-e (points (3,)).

    Compiled on its own, not inlined into its callers' IR (:func:`~geoavoid._compiled.njit_inline`): inlined,
    the shape dispatch of every kernel took about 1.3 s more to compile (a cold paper run 16.6-18.4 s of CPU
    against 15.2-15.5 s), for about 4 ns less per capsule pair (22 against 26 ns, measured).
    """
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


@njit_inline
def pair(a, b, r0, prm):  # noqa: ANN001, ANN201 - compiled
    """Capsule (a, b, r0) against the capsule ``prm``; the uniform pair tuple (see :mod:`.registry`)."""
    c, e = prm[0:3], prm[3:6]
    s, u = segment_segment_pair(a, b, c, e)
    ux, uy, uz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    vx, vy, vz = e[0] - c[0], e[1] - c[1], e[2] - c[2]
    px, py, pz = a[0] + s * ux, a[1] + s * uy, a[2] + s * uz
    cx, cy, cz = c[0] + u * vx, c[1] + u * vy, c[2] + u * vz
    dx, dy, dz = cx - px, cy - py, cz - pz
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist > 1e-15:
        nx, ny, nz = dx / dist, dy / dist, dz / dist
    else:  # crossing axes: the common normal, or any normal of the first axis
        nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        norm = math.sqrt(nx * nx + ny * ny + nz * nz)
        if norm > 1e-12 * max(math.sqrt(ux * ux + uy * uy + uz * uz) * math.sqrt(vx * vx + vy * vy + vz * vz), 1e-300):
            nx, ny, nz = nx / norm, ny / norm, nz / norm
        else:
            nx, ny, nz = any_perpendicular(ux, uy, uz)
    r1 = prm[6]
    qx, qy, qz = cx - r1 * nx, cy - r1 * ny, cz - r1 * nz
    return s, u, dist - r0 - r1, qx, qy, qz, nx, ny, nz, dist, s, nx, ny, nz


def draw(ax, prm: np.ndarray, color: str = "tab:red", data: np.ndarray | None = None) -> None:  # noqa: ANN001, ARG001
    """The capsule ``prm`` (its tube and half balls, one surface) on a 3-D matplotlib axis, in [mm]."""
    draw_capsule_surface(ax, np.asarray(prm[0:3], dtype=float), np.asarray(prm[3:6], dtype=float), float(prm[6]), color)



def page_parts(prm: np.ndarray, data: np.ndarray | None = None) -> list[PagePart]:  # noqa: ARG001
    """The capsule on the 3-D page: a cylinder between its ends (the first is the anchor) and a ball on each."""
    axis = np.asarray(prm[3:6], dtype=float) - prm[0:3]
    length, r = float(np.linalg.norm(axis)), float(prm[6])
    return [PagePart("body", "cylinder", (length, r), 0.5 * axis, y_to(axis / length)),
            PagePart("start", "sphere", (r,), np.zeros(3)), PagePart("end", "sphere", (r,), axis)]  # fmt: skip


#: The registry reads these two names of every shape module.
OBSTACLE = Capsule
CONFIG = CapsuleConfig


def bounding_sphere(prm: np.ndarray) -> tuple[float, float, float, float]:
    """(centre [m], radius [m]) of a ball holding the capsule: around the axis' middle, half its length plus r."""
    a, b = np.asarray(prm[0:3], dtype=float), np.asarray(prm[3:6], dtype=float)
    m = 0.5 * (a + b)
    return float(m[0]), float(m[1]), float(m[2]), float(0.5 * np.linalg.norm(b - a) + prm[6])
