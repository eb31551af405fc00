"""Writes the mesh and point-cloud files the shipped configs read (deterministic; run from the repository root).

* ``configs/scenes/meshes/rock.stl``: a convex rock, the hull of 500 points
  on an ellipsoid (semi-axes 60, 45, 50 mm), binary STL in metres;
* ``configs/scenes/clouds/shelf.npy``: 10,000 points (N x 3, metres) sampled
  on the faces of a shelf (two boards and a back wall) with 2 mm of noise, as
  a depth camera would see it.

    python experiments/scene_assets.py
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull

ROOT = Path(__file__).resolve().parents[1] / "configs" / "scenes"


def fibonacci_sphere(n: int) -> np.ndarray:
    """Nearly even unit vectors, n of them (the Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = np.pi * (1.0 + 5**0.5) * k
    r = np.sqrt(1.0 - z * z)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def write_stl(path: Path, vertices: np.ndarray, triangles: np.ndarray) -> None:
    """A binary STL of the triangles (outward normals computed)."""
    with path.open("wb") as f:
        f.write(b"geoavoid scene asset".ljust(80, b" "))
        f.write(struct.pack("<I", len(triangles)))
        centre = vertices.mean(axis=0)
        for tri in triangles:
            a, b, c = vertices[tri]
            n = np.cross(b - a, c - a)
            if n @ (a - centre) < 0:  # outward, counter-clockwise
                b, c, n = c, b, -n
            n = n / np.linalg.norm(n)
            f.write(struct.pack("<12fH", *n, *a, *b, *c, 0))


def rock() -> None:
    """The rock's STL."""
    pts = fibonacci_sphere(500) * np.array([0.06, 0.045, 0.05])
    write_stl(ROOT / "meshes" / "rock.stl", pts, ConvexHull(pts).simplices)


def shelf() -> None:
    """The shelf's cloud."""
    rng = np.random.default_rng(0)
    faces = [  # (corner, edge u, edge v) of each face seen by the camera [m]
        (np.array([0.0, -0.3, 0.0]), np.array([0.3, 0.0, 0.0]), np.array([0.0, 0.6, 0.0])),  # bottom board
        (np.array([0.0, -0.3, 0.45]), np.array([0.3, 0.0, 0.0]), np.array([0.0, 0.6, 0.0])),  # top board
        (np.array([0.3, -0.3, 0.0]), np.array([0.0, 0.6, 0.0]), np.array([0.0, 0.0, 0.45])),  # back wall
    ]
    area = np.array([np.linalg.norm(np.cross(u, v)) for _, u, v in faces])
    which = rng.choice(len(faces), size=10_000, p=area / area.sum())
    st = rng.uniform(size=(10_000, 2))
    pts = np.array([faces[w][0] + s * faces[w][1] + t * faces[w][2] for w, (s, t) in zip(which, st, strict=True)])
    pts += rng.normal(scale=0.002, size=pts.shape)
    np.save(ROOT / "clouds" / "shelf.npy", pts)


if __name__ == "__main__":
    rock()
    shelf()
    print("wrote", ROOT / "meshes" / "rock.stl", "and", ROOT / "clouds" / "shelf.npy")
