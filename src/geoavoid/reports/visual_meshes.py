"""The robot's visual meshes for the 3-D page, read through Pinocchio and simplified to a few thousand vertices."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

#: A visual mesh above this many vertices is simplified (vertex clustering) for the page.
MAX_MESH_VERTICES = 3000
#: The colour of a robot mesh whose URDF gives none (Pinocchio's default grey).
ROBOT_COLOR = 0xB8C4D0


def element_name(name: str) -> str:
    """``name`` as one element of a meshcat path (a compare row's ``qp/daqp/default`` becomes ``qp_daqp_default``)."""
    return name.replace("/", "_")


def clustered(vertices: np.ndarray, faces: np.ndarray,
              target: int = MAX_MESH_VERTICES) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The mesh with its vertices merged on a grid (vertex clustering) to at most about ``target`` vertices.

    Each vertex moves to the mean of its grid cell; triangles whose corners
    fall in fewer than three cells are dropped. The cell starts at 1/200 of
    the mesh's size and grows by 1.3 until the count fits.
    """
    V = np.asarray(vertices, dtype=float)
    F = np.asarray(faces, dtype=np.int64)
    if len(V) <= target:
        return V, F
    lo = V.min(axis=0)
    cell = float(np.max(V.max(axis=0) - lo)) / 200.0 or 1e-3
    while True:
        keys = np.floor((V - lo) / cell).astype(np.int64)  # >= 0, at most about 200 per axis
        m = int(keys.max()) + 1  # one integer per cell, in the cells' lexicographic order: a 1-D unique (rows: 4x)
        _, inverse, counts = np.unique((keys[:, 0] * m + keys[:, 1]) * m + keys[:, 2], return_inverse=True,
                                       return_counts=True)  # fmt: skip
        inverse = inverse.ravel()
        if len(counts) <= target:
            break
        cell *= 1.3
    merged = np.zeros((len(counts), 3))
    np.add.at(merged, inverse, V)
    merged /= counts[:, None]
    G = inverse[F]
    keep = (G[:, 0] != G[:, 1]) & (G[:, 1] != G[:, 2]) & (G[:, 0] != G[:, 2])
    return merged, G[keep]


def visual_meshes(robot: object) -> list[tuple[str, int, np.ndarray, np.ndarray, np.ndarray, int]]:
    """The robot's visual meshes: (name, parent frame id in ``robot.model``, vertices [m], faces, placement, color).

    The placement (4 x 4) is the mesh's in its parent frame (Pinocchio gives
    it in the parent joint's frame, which a reduced model may change).

    Read through Pinocchio's visual GeometryModel of the URDF the robot came
    from (none for a D-H robot or a URDF without visual meshes), scaled, and
    clustered to :data:`MAX_MESH_VERTICES`.
    """
    urdf = getattr(robot, "urdf_path", None)
    if urdf is None:
        return []
    from ..files import c_stderr_captured

    above = [str(p) for p in (Path(urdf).resolve().parent, *Path(urdf).resolve().parents)]
    try:
        with c_stderr_captured():
            full = pin.buildModelFromUrdf(str(urdf))
            geometry = pin.buildGeomFromUrdf(full, str(urdf), pin.VISUAL, package_dirs=above)
    except (ValueError, RuntimeError):
        return []  # the page falls back to the capsules (said on the page)
    model = robot.model  # type: ignore[attr-defined]
    out = []
    for obj in geometry.geometryObjects:
        frame_name = full.frames[obj.parentFrame].name
        if not model.existFrame(frame_name):
            continue
        shape = obj.geometry
        if not hasattr(shape, "vertices"):
            continue  # a primitive visual element: the capsules show the link
        V = np.asarray(shape.vertices(), dtype=float).reshape(-1, 3)
        triangles = map(shape.tri_indices, range(shape.num_tris))  # one call per triangle: coal has no array
        F = np.array([(tri[0], tri[1], tri[2]) for tri in triangles], dtype=np.int64).reshape(-1, 3)
        V, F = clustered(V, F)
        r, gr, b, _ = (float(c) for c in obj.meshColor)
        color = ROBOT_COLOR if (r, gr, b) == (0.9, 0.9, 0.9) else int(r * 255) << 16 | int(gr * 255) << 8 | int(b * 255)
        M = (full.frames[obj.parentFrame].placement.inverse() * obj.placement).homogeneous  # frame -> mesh
        out.append((element_name(obj.name), model.getFrameId(frame_name), V, F.reshape(-1, 3), M, color))
    return out
