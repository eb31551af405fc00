r"""Point-cloud obstacles: N points, each a ball of one radius, searched through a ball tree built once.

``{type: points, name, file | points, radius, position}``: ``file`` is a ``.npy``
(N x 3), ``.ply`` or ``.pcd`` (ASCII or binary, fields x y z) in the config's
length unit, or ``points`` lists them inline; ``radius`` (e.g. the voxel size)
makes each point a ball. One pair per link and cloud: the gap is to the
**nearest** point,

.. math:: d = \min_i |x_i - p(t_i^*)| - r - r_0,

exact (the sphere routine's clamped projection per point), found by a
branch-and-bound search of a ball tree (node balls of centre m and radius
R: a node is skipped when :math:`\mathrm{dist}(S, m) - R` is no less than the
best distance so far). The tree is built once, about the cloud's bounding
centre; a moving cloud (a ``motion`` block) moves as one body, so the
segment is moved into the cloud's frame instead of rebuilding the tree.

Packed row: ``[cx, cy, cz, r, offset, R_ball]`` [m]; the scene's shape data
holds, from ``offset``, ``[n, nodes, points (n x 3, about c), nodes x
(mx, my, mz, R, start, count, left, right)]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import model_validator

from .._compiled import njit
from ..exceptions import ModelError
from ..schema import Positive, Vec3
from .base import ObstacleConfigBase, PagePart, any_perpendicular, check_positive, packed
from .motion import Motion, Static

TIER = 2  # compiled into the kernels of scenes with any shape but a sphere, capsule or plane (registry: compile tiers)
POINT_SLOTS = (0,)
#: The packed row's slot holding the offset of the tree in the scene's shape data.
DATA_SLOT = 4
#: Points per leaf of the ball tree.
LEAF = 8
NODE = 8  # floats per node


def read_points(path: str | Path) -> np.ndarray:
    """The points (N, 3) of a ``.npy``, ``.ply`` or ``.pcd`` file (fields x, y, z).

    Raises:
        ModelError: One line naming the file and what is wrong.
    """
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"point file {str(path)!r} not found")
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            pts = np.load(path, allow_pickle=False)
        elif suffix == ".ply":
            pts = _read_ply(path)
        elif suffix == ".pcd":
            pts = _read_pcd(path)
        else:
            raise ModelError(f"point file {str(path)!r}: unknown format {suffix!r}; expected .npy, .ply or .pcd")
    except (OSError, ValueError, KeyError, IndexError) as err:
        raise ModelError(f"cannot read points {str(path)!r}: {' '.join(str(err).split())[:200]}") from None
    pts = np.asarray(pts, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise ModelError(f"point file {str(path)!r}: expected N x 3 points; got shape {list(pts.shape)}")
    return pts


_PLY_TYPES = {"char": "i1", "uchar": "u1", "short": "i2", "ushort": "u2", "int": "i4", "uint": "u4",
              "float": "f4", "double": "f8", "int8": "i1", "uint8": "u1", "int16": "i2", "uint16": "u2",
              "int32": "i4", "uint32": "u4", "float32": "f4", "float64": "f8"}  # fmt: skip


def _read_ply(path: Path) -> np.ndarray:
    """x, y, z of a PLY file's vertex element (ascii or binary little/big endian)."""
    raw = path.read_bytes()
    end = raw.find(b"end_header")
    if not raw.startswith(b"ply") or end < 0:
        raise ValueError("not a PLY file (no 'ply' ... 'end_header')")
    header = raw[:end].decode("ascii", "replace").splitlines()
    body = raw[raw.index(b"\n", end) + 1 :]
    fmt, count, props, in_vertex = "ascii", 0, [], False
    for line in header:
        words = line.split()
        if words[:1] == ["format"]:
            fmt = words[1]
        elif words[:1] == ["element"]:
            in_vertex = words[1] == "vertex"
            if in_vertex:
                count = int(words[2])
        elif words[:1] == ["property"] and in_vertex:
            if words[1] == "list":
                raise ValueError("a list property in the vertex element")
            props.append((words[2], _PLY_TYPES[words[1]]))
    names = [p[0] for p in props]
    if fmt == "ascii":
        rows = np.loadtxt(body.decode("ascii").splitlines()[:count], ndmin=2)
        return rows[:, [names.index(c) for c in "xyz"]]
    order = "<" if fmt == "binary_little_endian" else ">"
    table = np.frombuffer(body, dtype=np.dtype([(n, order + t) for n, t in props]), count=count)
    return np.column_stack([table[c] for c in "xyz"])


def _read_pcd(path: Path) -> np.ndarray:
    """x, y, z of a PCD file (DATA ascii or binary)."""
    raw = path.read_bytes()
    at = raw.find(b"DATA")
    if at < 0:
        raise ValueError("not a PCD file (no DATA line)")
    header = raw[:at].decode("ascii", "replace").splitlines()
    data_line_end = raw.index(b"\n", at)
    mode = raw[at:data_line_end].decode().split()[1]
    fields: dict[str, list[str]] = {}
    for line in header:
        words = line.split()
        if words and words[0] in ("FIELDS", "SIZE", "TYPE", "COUNT", "POINTS"):
            fields[words[0]] = words[1:]
    names, n = fields["FIELDS"], int(fields["POINTS"][0])
    body = raw[data_line_end + 1 :]
    if mode == "ascii":
        rows = np.loadtxt(body.decode("ascii").splitlines()[:n], ndmin=2)
        return rows[:, [names.index(c) for c in "xyz"]]
    if mode != "binary":
        raise ValueError(f"DATA {mode}: only ascii and binary are read")
    kinds = {"F": "f", "I": "i", "U": "u"}
    dtype = np.dtype([(nm, f"<{kinds[t]}{s}") for nm, s, t in zip(names, fields["SIZE"], fields["TYPE"], strict=True)])
    table = np.frombuffer(body, dtype=dtype, count=n)
    return np.column_stack([table[c] for c in "xyz"]).astype(float)


def ball_tree(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The points reordered (N, 3) and the tree's nodes (M, 8): centre, radius, start, count, left, right (-1: leaf).

    Each node holds a contiguous range of the reordered points, split at the
    median of its longest box side; its ball is around its box's centre.
    """
    pts = np.array(points, dtype=float)
    nodes: list[list[float]] = []

    def build(start: int, stop: int) -> int:
        seg = pts[start:stop]
        lo, hi = seg.min(axis=0), seg.max(axis=0)
        centre = 0.5 * (lo + hi)
        radius = float(np.sqrt(((seg - centre) ** 2).sum(axis=1).max()))
        k = len(nodes)
        nodes.append([*centre, radius, start, stop - start, -1, -1])
        if stop - start > LEAF:
            axis = int(np.argmax(hi - lo))
            order = np.argsort(seg[:, axis], kind="stable")
            pts[start:stop] = seg[order]
            mid = (start + stop) // 2
            left = build(start, mid)
            right = build(mid, stop)
            nodes[k][6], nodes[k][7] = left, right
        return k

    build(0, len(pts))
    return pts, np.array(nodes, dtype=float)


@dataclass(frozen=True)
class Points:
    """A cloud of ``points`` (N, 3) [m], each a ball of ``radius`` [m], moving as one body with ``motion``."""

    name: str
    points: np.ndarray
    radius: float
    motion: Motion = field(default_factory=Static)
    source: str = ""
    kind: str = field(default="points", init=False)

    def __post_init__(self) -> None:
        P = np.asarray(self.points, dtype=float)
        if P.ndim != 2 or P.shape[1] != 3 or len(P) == 0 or not np.all(np.isfinite(P)):
            raise ModelError(f"points {self.name!r}: expected N x 3 finite points; got shape {list(P.shape)}")
        object.__setattr__(self, "points", P)
        object.__setattr__(self, "radius", check_positive(self.radius, f"points {self.name!r} radius"))
        centre = 0.5 * (P.min(axis=0) + P.max(axis=0))
        ordered, nodes = ball_tree(P - centre)
        object.__setattr__(self, "_centre", centre)
        object.__setattr__(self, "_data", np.concatenate([[len(P), len(nodes)], ordered.ravel(), nodes.ravel()]))
        object.__setattr__(self, "_ball", float(nodes[0, 3]))

    def data(self) -> np.ndarray:
        """The shape data this obstacle adds to the scene (its reordered points and tree)."""
        return self._data  # type: ignore[attr-defined,no-any-return]

    def params(self, offset: int = 0) -> np.ndarray:
        """The packed row ``[centre, radius, offset, ball radius of the points]``."""
        return packed(self._centre, self.radius, float(offset), self._ball)  # type: ignore[attr-defined]


class PointsConfig(ObstacleConfigBase):
    """``{type: points, name, file | points, radius, position}``: a point cloud (``file``: .npy N x 3, .ply or .pcd).

    ``position`` moves every point by that offset (config units).
    """

    type: Literal["points"]
    file: str | None = None
    points: list[Vec3] | None = None
    radius: Positive
    position: Vec3 = [0.0, 0.0, 0.0]

    @model_validator(mode="after")
    def _one_source(self) -> PointsConfig:
        if (self.file is None) == (self.points is None):
            raise ValueError("give exactly one of 'file' and 'points'")
        return self

    def build(self, scale: float, motion: Motion) -> Points:
        """The SI obstacle (``scale`` converts lengths to [m]; ``file`` already resolved)."""
        pts = read_points(self.file) if self.file is not None else np.asarray(self.points, dtype=float)
        pts = (pts + np.asarray(self.position, dtype=float)) * scale
        return Points(self.name, pts, self.radius * scale, motion, source=self.file or "")


@njit
def _segment_point(A, ux, uy, uz, uu, px, py, pz):  # noqa: ANN001, ANN202 - compiled
    """(squared distance, t) from point p to segment A + t u."""
    wx, wy, wz = px - A[0], py - A[1], pz - A[2]
    t = (wx * ux + wy * uy + wz * uz) / uu if uu > 0.0 else 0.0
    t = min(max(t, 0.0), 1.0)
    dx, dy, dz = wx - t * ux, wy - t * uy, wz - t * uz
    return dx * dx + dy * dy + dz * dz, t


@njit
def nearest_point(A, B, data, off):  # noqa: ANN001, ANN201 - compiled
    """(squared distance, t, point index) of the cloud point at ``data[off:]`` nearest to segment A-B (cloud frame)."""
    n, m = int(data[off]), int(data[off + 1])
    p0 = off + 2
    n0 = p0 + 3 * n
    ux, uy, uz = B[0] - A[0], B[1] - A[1], B[2] - A[2]
    uu = ux * ux + uy * uy + uz * uz
    best, best_t, best_i = math.inf, 0.0, 0
    stack = np.empty(64, dtype=np.int64)
    top = 1
    stack[0] = 0
    while top > 0:
        top -= 1
        k = stack[top]
        b = n0 + NODE * k
        d2, _ = _segment_point(A, ux, uy, uz, uu, data[b], data[b + 1], data[b + 2])
        lb = math.sqrt(d2) - data[b + 3]
        if lb > 0.0 and lb * lb >= best:
            continue
        left = int(data[b + 6])
        if left < 0:
            start, count = int(data[b + 4]), int(data[b + 5])
            for i in range(start, start + count):
                d2, t = _segment_point(A, ux, uy, uz, uu, data[p0 + 3 * i], data[p0 + 3 * i + 1], data[p0 + 3 * i + 2])
                if d2 < best:
                    best, best_t, best_i = d2, t, i
            continue
        right = int(data[b + 7])
        bl, br = n0 + NODE * left, n0 + NODE * right
        dl, _ = _segment_point(A, ux, uy, uz, uu, data[bl], data[bl + 1], data[bl + 2])
        dr, _ = _segment_point(A, ux, uy, uz, uu, data[br], data[br + 1], data[br + 2])
        if dl <= dr:  # the nearer child is searched first (pushed last)
            stack[top], stack[top + 1] = right, left
        else:
            stack[top], stack[top + 1] = left, right
        top += 2
    _ = m
    return best, best_t, best_i


@njit
def pair(a, b, r0, prm, data):  # noqa: ANN001, ANN201 - compiled
    """Capsule (a, b, r0) against the cloud ``prm`` (tree in ``data``): the uniform pair tuple (:mod:`.registry`)."""
    c0, c1, c2, r = prm[0], prm[1], prm[2], prm[3]
    off = int(prm[4])
    A = np.empty(3)
    B = np.empty(3)
    A[0], A[1], A[2] = a[0] - c0, a[1] - c1, a[2] - c2
    B[0], B[1], B[2] = b[0] - c0, b[1] - c1, b[2] - c2
    d2, t, i = nearest_point(A, B, data, off)
    p0 = off + 2 + 3 * i
    px, py, pz = data[p0] + c0, data[p0 + 1] + c1, data[p0 + 2] + c2
    sx, sy, sz = a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])
    dx, dy, dz = px - sx, py - sy, pz - sz
    dist = math.sqrt(d2)
    if dist > 1e-15:
        nx, ny, nz = dx / dist, dy / dist, dz / dist
    else:  # the point on the axis: any normal of the link
        nx, ny, nz = any_perpendicular(b[0] - a[0], b[1] - a[1], b[2] - a[2])
    return t, 0.0, dist - r - r0, px - r * nx, py - r * ny, pz - r * nz, nx, ny, nz, dist, t, nx, ny, nz


def cloud(prm: np.ndarray, data: np.ndarray) -> np.ndarray:
    """The cloud's points [m] at the pose of ``prm``, shape (N, 3)."""
    off = int(prm[DATA_SLOT])
    n = int(data[off])
    return data[off + 2 : off + 2 + 3 * n].reshape(-1, 3) + prm[0:3]


def draw(ax, prm: np.ndarray, color: str = "tab:red", data: np.ndarray | None = None) -> None:  # noqa: ANN001
    """The cloud ``prm`` (at most 5,000 of its points) on a 3-D matplotlib axis, in [mm]."""
    assert data is not None, "a cloud is drawn from the scene's shape data"
    pts = cloud(prm, data)
    if len(pts) > 5000:
        pts = pts[np.linspace(0, len(pts) - 1, 5000).astype(int)]
    pts = pts * 1e3
    ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=1.0, color=color, alpha=0.5, depthshade=False)
    ax.auto_scale_xyz(pts[:, 0], pts[:, 1], pts[:, 2], had_data=True)



def page_parts(prm: np.ndarray, data: np.ndarray | None = None) -> list[PagePart]:
    """The cloud on the 3-D page: its points relative to its position, drawn at least 4 mm wide."""
    return [PagePart("", "points", (cloud(prm, data) - prm[0:3], max(2.0 * float(prm[3]), 0.004)), np.zeros(3))]


#: The registry reads these two names of every shape module.
OBSTACLE = Points
CONFIG = PointsConfig


def bounding_sphere(prm: np.ndarray) -> tuple[float, float, float, float]:
    """(centre [m], radius [m]) of a ball holding every point's ball."""
    return float(prm[0]), float(prm[1]), float(prm[2]), float(prm[5] + prm[3])
