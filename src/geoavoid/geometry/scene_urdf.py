"""Obstacles from a scene URDF: every box, cylinder, sphere, capsule and mesh collision element at its pose.

``obstacles_from: {urdf: scene.urdf, position: [...], rpy: [...]}`` places the
URDF's root at that pose in the world (metres and radians in the URDF as
always; ``position`` in the config's length unit). Pinocchio reads the file
(``buildGeomFromUrdf``, the joints at their neutral values); each collision
element becomes the obstacle of its shape at its world pose, named after its
link (``<link>`` for a link's only element, else ``<link>_<k>``). A mesh
element becomes a :class:`~.mesh.Mesh` obstacle (its convex hull, with the
URDF's ``scale``); any other kind is counted and said in one line.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..exceptions import ModelError
from ..files import c_stderr_captured
from .box import Box
from .capsule import Capsule
from .cylinder import Cylinder
from .mesh import Mesh
from .motion import Motion, Static
from .sphere import Sphere


def obstacles_from_urdf(path: str | Path, position: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
                        rotation: np.ndarray | None = None, motion: Motion | None = None,
                        package_dirs: Sequence[str | Path] | None = None) -> tuple[list, dict[str, int]]:  # fmt: skip
    """The obstacles of a scene URDF placed at (``position`` [m], ``rotation``), and the skipped elements per kind.

    Args:
        path: The scene URDF.
        position: Where its root goes in the world [m].
        rotation: Its root's rotation (3, 3); identity by default.
        motion: One motion for every obstacle of the scene (default: static).
        package_dirs: Where ``package://`` mesh paths are looked up; default the
            URDF's folder and every folder above it.

    Raises:
        ModelError: When the file cannot be read (one line, with the parser's words).
    """
    above = [Path(path).resolve().parent, *Path(path).resolve().parents]
    dirs = [str(d) for d in (above if package_dirs is None else package_dirs)]
    try:
        with c_stderr_captured() as printed:
            model = pin.buildModelFromUrdf(str(path))
            geometry = pin.buildGeomFromUrdf(model, str(path), pin.COLLISION, package_dirs=dirs)
    except (ValueError, RuntimeError) as err:
        parser = " ".join(printed[0].split()) if printed and printed[0].strip() else ""
        raise ModelError(f"cannot read scene URDF {str(path)!r}: {' '.join(str(err).split())}"
                         + (f" (the URDF parser: {parser[:200]})" if parser else "")) from err  # fmt: skip
    data = model.createData()
    gdata = geometry.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    pin.updateGeometryPlacements(model, data, geometry, gdata)
    root = pin.SE3(np.eye(3) if rotation is None else np.asarray(rotation, dtype=float), np.asarray(position, float))
    motion = motion or Static()
    cls: type[Cylinder] | type[Capsule]
    per_link: dict[str, int] = {}
    for obj in geometry.geometryObjects:
        link = model.frames[obj.parentFrame].name if obj.parentFrame < len(model.frames) else obj.name
        per_link[link] = per_link.get(link, 0) + 1
    seen: dict[str, int] = {}
    obstacles: list[Box | Sphere | Cylinder | Capsule | Mesh] = []
    skipped: dict[str, int] = {}
    for obj, placement in zip(geometry.geometryObjects, gdata.oMg, strict=True):
        link = model.frames[obj.parentFrame].name if obj.parentFrame < len(model.frames) else obj.name
        seen[link] = seen.get(link, 0) + 1
        name = link if per_link[link] == 1 else f"{link}_{seen[link] - 1}"
        world = root * placement
        R, p, shape = world.rotation, world.translation, obj.geometry
        kind = type(shape).__name__
        if kind == "Box":
            half = np.asarray(shape.halfSide, dtype=float)
            obstacles.append(Box(name, p.copy(), R.copy(), half, motion))
        elif kind == "Sphere":
            obstacles.append(Sphere(name, p.copy(), float(shape.radius), motion))
        elif kind in ("Cylinder", "Capsule"):
            axis = R[:, 2] * float(shape.halfLength)
            cls = Cylinder if kind == "Cylinder" else Capsule
            obstacles.append(cls(name, p - axis, p + axis, float(shape.radius), motion))
        elif hasattr(shape, "vertices"):  # coal's BVHModel* and Convex: a mesh, its hull the obstacle
            vertices = np.asarray(shape.vertices(), dtype=float).reshape(-1, 3)
            try:
                obstacles.append(Mesh(name, vertices, p.copy(), R.copy(), motion, source=str(obj.meshPath)))
            except ModelError as err:
                raise ModelError(f"scene URDF {str(path)!r}, element {name!r}: {err}") from None
        else:
            skipped[kind] = skipped.get(kind, 0) + 1
    return obstacles, skipped
