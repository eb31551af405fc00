r"""Mesh obstacles: the convex hull of a mesh file's vertices, placed at a pose.

``{type: mesh, name, file, scale, position, rpy}``: the mesh (STL, OBJ, PLY,
DAE; read by coal's mesh loader, the one Pinocchio uses for URDFs) is
scaled by ``scale`` (a number or 3 factors, from the file's unit to the
config's), and **its convex hull is the obstacle** (a non-convex mesh is
wrapped: a cup is a solid). Its vertices are stored in the mesh frame, about
the hull's bounding-ball centre m, so that the pose ``(c, R)`` of the packed
row is that of m: a moving mesh translates its row's first point.

Packed row: ``[cx, cy, cz, R (9, row-major, mesh frame to world), offset,
R_ball]``; the hull (vertices, facets, edge directions, :mod:`.convex`)
is stored from ``offset`` in the scene's shape data. Against a capsule
(a, b, r0), in the mesh frame :math:`A = R^T(a - c)`, :math:`B = R^T(b - c)`:
:math:`d = d_{convex}(A\!-\!B, \mathrm{hull}) - r_0`, exact where separated
(GJK), minus the least separating translation of the segment where it
enters the hull (SAT over the Minkowski difference's facet normals, as EPA).
The centre distance is :math:`d + r_0`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import pinocchio as pin
from pydantic import Field

from .._compiled import njit
from ..exceptions import ModelError
from ..schema import AngleVec3, Positive, Vec3
from .base import ObstacleConfigBase, PagePart, check_point, packed
from .convex import polytope_data, segment_polytope
from .motion import Motion, Static

TIER = 2  # compiled into the kernels of scenes with any shape but a sphere, capsule or plane (registry: compile tiers)
POINT_SLOTS = (0,)
#: The packed row's slot holding the offset of the hull in the scene's shape data.
DATA_SLOT = 12


def read_mesh_vertices(path: str | Path, scale: float | np.ndarray = 1.0) -> np.ndarray:
    """The vertices (n, 3) of a mesh file, times ``scale`` (coal's loader: STL, OBJ, PLY, DAE, ...).

    Raises:
        ModelError: One line naming the file, when it cannot be read or holds fewer than 4 vertices.
    """
    import coal

    from ..files import c_stderr_captured

    if not Path(path).is_file():
        raise ModelError(f"mesh file {str(path)!r} not found")
    try:
        with c_stderr_captured():
            bvh = coal.MeshLoader().load(str(path), np.ones(3))
        vertices = np.asarray(bvh.vertices(), dtype=float).reshape(-1, 3)
    except (RuntimeError, ValueError, AttributeError) as err:
        raise ModelError(f"cannot read mesh {str(path)!r}: {' '.join(str(err).split())[:200]}") from None
    if len(vertices) < 4 or not np.all(np.isfinite(vertices)):
        raise ModelError(f"mesh {str(path)!r}: {len(vertices)} finite vertices; a solid needs at least 4")
    return vertices * np.asarray(scale, dtype=float)


@dataclass(frozen=True)
class Mesh:
    """The convex hull of ``vertices`` (n, 3) [m, mesh frame], placed at ``position`` [m] and ``rotation`` (3, 3).

    ``source`` names the file it came from (for messages and the results).
    """

    name: str
    vertices: np.ndarray
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    motion: Motion = field(default_factory=Static)
    source: str = ""
    kind: str = field(default="mesh", init=False)

    def __post_init__(self) -> None:
        V = np.asarray(self.vertices, dtype=float).reshape(-1, 3)
        if len(V) < 4 or not np.all(np.isfinite(V)):
            raise ModelError(f"mesh {self.name!r}: needs at least 4 finite vertices; got {len(V)}")
        object.__setattr__(self, "position", check_point(self.position, f"mesh {self.name!r} position"))
        R = np.asarray(self.rotation, dtype=float)
        if R.shape != (3, 3) or not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise ModelError(f"mesh {self.name!r}: rotation must be a 3 x 3 rotation matrix")
        object.__setattr__(self, "rotation", R)
        centre = 0.5 * (V.min(axis=0) + V.max(axis=0))  # a ball around the box's centre holds the hull
        try:
            hull = polytope_data(V - centre)
        except Exception as err:  # noqa: BLE001 - Qhull's own error types
            what = f" ({self.source})" if self.source else ""
            raise ModelError(f"mesh {self.name!r}{what}: its vertices span no volume "
                             f"({' '.join(str(err).split())[:120]})") from None  # fmt: skip
        object.__setattr__(self, "vertices", V)
        object.__setattr__(self, "_centre", centre)
        object.__setattr__(self, "_hull", hull)

    @property
    def hull(self) -> np.ndarray:
        """The flat hull row of :func:`~.convex.polytope_data`, about :attr:`ball_centre` (mesh frame) [m]."""
        return self._hull  # type: ignore[attr-defined,no-any-return]

    @property
    def ball_centre(self) -> np.ndarray:
        """The centre of the vertices' bounding box (mesh frame) [m]: the hull row's origin, its ball's centre."""
        return self._centre  # type: ignore[attr-defined,no-any-return]

    @property
    def hull_vertices(self) -> np.ndarray:
        """The hull's vertices in the world at the start [m], shape (h, 3)."""
        nv = int(self.hull[0])
        local = self.hull[3 : 3 + 3 * nv].reshape(-1, 3)
        return local @ self.rotation.T + self.position + self.rotation @ self.ball_centre

    def data(self) -> np.ndarray:
        """The shape data this obstacle adds to the scene (its hull)."""
        return self.hull

    def params(self, offset: int = 0) -> np.ndarray:
        """The packed row ``[ball centre (world), rotation (row-major), offset, ball radius]``."""
        nv = int(self.hull[0])
        radius = float(np.max(np.linalg.norm(self.hull[3 : 3 + 3 * nv].reshape(-1, 3), axis=1)))
        centre = self.position + self.rotation @ self.ball_centre
        return packed(centre, self.rotation, float(offset), radius)


class MeshConfig(ObstacleConfigBase):
    """``{type: mesh, name, file, scale, position, rpy}``: the convex hull of a mesh file, rpy [rad] (R = Rz Ry Rx).

    ``file`` is relative to the config (or ``example-robot-data:...``);
    ``scale`` converts the file's numbers into the config's length unit.
    """

    type: Literal["mesh"]
    file: str
    scale: Positive | Annotated[list[Positive], Field(min_length=3, max_length=3)] = 1.0
    position: Vec3 = [0.0, 0.0, 0.0]
    rpy: AngleVec3 = [0.0, 0.0, 0.0]

    def build(self, scale: float, motion: Motion) -> Mesh:
        """The SI obstacle (``scale`` converts lengths to [m]; ``file`` already resolved)."""
        V = read_mesh_vertices(self.file, np.asarray(self.scale, dtype=float) * scale)
        R = pin.rpy.rpyToMatrix(*(float(x) for x in self.rpy))
        return Mesh(self.name, V, np.array(self.position) * scale, R, motion, source=self.file)


@njit
def pair(a, b, r0, prm, data):  # noqa: ANN001, ANN201 - compiled
    """Capsule (a, b, r0) against the mesh ``prm`` (hull in ``data``); the uniform pair tuple (see :mod:`.registry`)."""
    c0, c1, c2 = prm[0], prm[1], prm[2]
    R = (prm[3], prm[4], prm[5], prm[6], prm[7], prm[8], prm[9], prm[10], prm[11])
    A = np.empty(3)
    B = np.empty(3)
    for j in range(3):  # R^T (a - c), R^T (b - c); R[i, j] = R[3 i + j]
        A[j] = R[j] * (a[0] - c0) + R[3 + j] * (a[1] - c1) + R[6 + j] * (a[2] - c2)
        B[j] = R[j] * (b[0] - c0) + R[3 + j] * (b[1] - c1) + R[6 + j] * (b[2] - c2)
    d, t, q0, q1, q2, n0, n1, n2 = segment_polytope(A, B, data, int(prm[12]))
    qx = c0 + R[0] * q0 + R[1] * q1 + R[2] * q2
    qy = c1 + R[3] * q0 + R[4] * q1 + R[5] * q2
    qz = c2 + R[6] * q0 + R[7] * q1 + R[8] * q2
    nx = R[0] * n0 + R[1] * n1 + R[2] * n2
    ny = R[3] * n0 + R[4] * n1 + R[5] * n2
    nz = R[6] * n0 + R[7] * n1 + R[8] * n2
    return t, 0.0, d - r0, qx, qy, qz, nx, ny, nz, d, t, nx, ny, nz


def triangles(prm: np.ndarray, data: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The hull's surface at the pose of ``prm`` [m]: vertices (h, 3) and triangles (k, 3)."""
    from scipy.spatial import ConvexHull

    off = int(prm[DATA_SLOT])
    nv = int(data[off])
    local = data[off + 3 : off + 3 + 3 * nv].reshape(-1, 3)
    world = prm[0:3] + local @ prm[3:12].reshape(3, 3).T
    return world, ConvexHull(local).simplices


def draw(ax, prm: np.ndarray, color: str = "tab:red", data: np.ndarray | None = None) -> None:  # noqa: ANN001
    """The hull ``prm`` (its triangles) on a 3-D matplotlib axis, in [mm]."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    assert data is not None, "a mesh is drawn from the scene's shape data"
    world, tris = triangles(prm, data)
    world = world * 1e3
    ax.add_collection3d(Poly3DCollection(world[tris], facecolor=color, alpha=0.2, edgecolor=color, linewidth=0.2))
    ax.auto_scale_xyz(world[:, 0], world[:, 1], world[:, 2], had_data=True)



def page_parts(prm: np.ndarray, data: np.ndarray | None = None) -> list[PagePart]:
    """The mesh on the 3-D page: its hull's triangles (:func:`triangles`), relative to its position."""
    world, tris = triangles(prm, data)
    return [PagePart("", "mesh", (world - prm[0:3], tris), np.zeros(3))]


#: The registry reads these two names of every shape module.
OBSTACLE = Mesh
CONFIG = MeshConfig


def bounding_sphere(prm: np.ndarray) -> tuple[float, float, float, float]:
    """(centre [m], radius [m]) of a ball holding the hull: the row's centre and radius."""
    return float(prm[0]), float(prm[1]), float(prm[2]), float(prm[13])
