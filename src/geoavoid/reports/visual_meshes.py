"""The robot's visual meshes for the 3-D page, read through Pinocchio and simplified to a few thousand vertices."""

from __future__ import annotations

import hashlib
import json
import os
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
    clustered to :data:`MAX_MESH_VERTICES`; kept in the user's cache
    (:func:`cached_meshes`), so that the next run of a robot reads them in
    milliseconds (reading them took 0.2-0.8 s for the shipped robots).
    """
    urdf = getattr(robot, "urdf_path", None)
    if urdf is None:
        return []
    meshes = cached_meshes(Path(urdf))
    model = robot.model  # type: ignore[attr-defined]
    return [(name, model.getFrameId(frame), V, F, M, color) for name, frame, V, F, M, color in meshes
            if model.existFrame(frame)]  # fmt: skip


#: What a cache entry of :func:`cached_meshes` is keyed on beyond the URDF (a change of the reading starts anew).
CACHE_FORMAT = f"geoavoid visual meshes 1, clustered to {MAX_MESH_VERTICES}"

Mesh = tuple[str, str, np.ndarray, np.ndarray, np.ndarray, int]


def cached_meshes(urdf: Path, cache: Path | None = None) -> list[Mesh]:
    """:func:`read_meshes` of ``urdf``, from ``cache`` (default: the ``meshes`` folder of geoavoid's cache) if there.

    An entry is keyed on the URDF's path and content and :data:`CACHE_FORMAT`,
    and holds the size and modification time of every mesh file read: it is
    used only while each of them is unchanged, else read again and replaced.
    An entry that cannot be read is read again; a cache that cannot be
    written is skipped. The :data:`KEEP_ENTRIES` most recently used entries
    are kept.
    """
    from .._kernel_cache import cache_root

    urdf = urdf.resolve()
    try:
        key = hashlib.sha256(f"{CACHE_FORMAT}\0{urdf}\0".encode() + urdf.read_bytes()).hexdigest()[:32]
    except OSError:
        return []
    entry = (cache if cache is not None else cache_root() / "meshes") / f"{key}.npz"
    meshes = _load(entry)
    if meshes is not None:
        try:
            os.utime(entry)  # most recently used: kept by the pruning
        except OSError:
            pass
        return meshes
    meshes, files = read_meshes(urdf)
    if files:
        try:
            _store(entry, meshes, files)
            _prune(entry.parent)
        except OSError:
            pass
    return meshes


#: Entries kept in the meshes cache (1-5 MB each for the shipped robots): the most recently used.
KEEP_ENTRIES = 32


def _prune(folder: Path, keep: int = KEEP_ENTRIES) -> None:
    entries = sorted(folder.glob("*.npz"), key=lambda p: p.stat().st_mtime, reverse=True)
    for old in entries[keep:]:
        old.unlink(missing_ok=True)


def _stamp(path: str) -> list:
    st = os.stat(path)
    return [path, st.st_size, st.st_mtime_ns]


def _load(entry: Path) -> list[Mesh] | None:
    """The meshes of a cache entry, or None if it is missing, unreadable or any of its mesh files changed."""
    try:
        with np.load(entry, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            if any(_stamp(path) != [path, size, mtime] for path, size, mtime in meta["files"]):
                return None
            return [(m["name"], m["frame"], data[f"V{i}"], data[f"F{i}"], data[f"M{i}"], int(m["color"]))
                    for i, m in enumerate(meta["meshes"])]  # fmt: skip
    except (OSError, ValueError, KeyError, TypeError):  # missing, half-written by an older crash, another format
        return None


def _store(entry: Path, meshes: list[Mesh], files: list[str]) -> None:
    from ..files import atomic_write

    meta = {"meshes": [{"name": name, "frame": frame, "color": color} for name, frame, _, _, _, color in meshes],
            "files": [_stamp(path) for path in files]}  # fmt: skip
    arrays = {"meta": np.array(json.dumps(meta))}
    for i, (_, _, V, F, M, _) in enumerate(meshes):
        arrays |= {f"V{i}": V, f"F{i}": F, f"M{i}": M}

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)

    atomic_write(entry, write)


def read_meshes(urdf: Path) -> tuple[list[Mesh], list[str]]:
    """Every visual mesh of ``urdf`` as (name, parent frame name, vertices, faces, placement, color), and the files.

    Through Pinocchio (``buildGeomFromUrdf``, the URDF's folder and those
    above it as package folders); nothing (and no files) for a URDF Pinocchio
    cannot read: the page falls back to the capsules and says so.
    """
    from ..files import c_stderr_captured

    above = [str(p) for p in (urdf.parent, *urdf.parents)]
    try:
        with c_stderr_captured():
            full = pin.buildModelFromUrdf(str(urdf))
            geometry = pin.buildGeomFromUrdf(full, str(urdf), pin.VISUAL, package_dirs=above)
    except (ValueError, RuntimeError):
        return [], []
    out: list[Mesh] = []
    files = []
    for obj in geometry.geometryObjects:
        if obj.meshPath and os.path.isfile(obj.meshPath):  # primitives have none
            files.append(str(obj.meshPath))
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
        out.append((element_name(obj.name), full.frames[obj.parentFrame].name, V, F.reshape(-1, 3), M, color))
    return out, sorted(set(files) | {str(urdf)})
