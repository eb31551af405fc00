"""Meshcat drawing commands recorded for an offline page: objects, poses, visibility and one animation.

:class:`MeshcatScene` lowers meshcat's commands to dicts (deterministic
uuids: the same run gives the same page) and keeps the keyframes of each
animated path; :meth:`MeshcatScene.encoded` packs them (msgpack, float32, base64)
for the page's viewer. Lengths in [m].
"""

from __future__ import annotations

import base64
import importlib.util
import pkgutil
import sys
import warnings
from collections.abc import Sequence

import numpy as np


def rounded(values: Sequence[float] | np.ndarray) -> list[float]:
    """Poses on the page to 10 um (and 1e-5 for quaternions): small pages, and the same page from the saved CSVs."""
    return [round(float(v), 5) + 0.0 for v in values]  # + 0.0: no negative zero


def rounded_array(values: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    """:func:`rounded` for many values at once: to 1e-5, no negative zero (NumPy's rounding: half to even)."""
    return np.round(np.asarray(values, dtype=float), 5) + 0.0


def import_meshcat() -> None:
    """Import the meshcat modules the page uses (``commands``, ``geometry``, ``path``), not meshcat's ``__init__``.

    That ``__init__`` imports meshcat's Visualizer and with it its zmq and
    tornado server (about 0.15 s, and a deprecation warning), none of which
    an offline page uses. So while meshcat is not imported, its package is
    first a module that holds only these submodules; the first attribute
    asked of it that is not one of them (``meshcat.Visualizer``, a user's
    ``from meshcat import ...``) runs the real ``__init__`` in it, which finds
    the submodules loaded: to its users meshcat is then the package itself.
    """
    if "meshcat.commands" in sys.modules:
        return
    if "meshcat" not in sys.modules:
        spec = importlib.util.find_spec("meshcat")
        if spec is None or spec.loader is None or not spec.submodule_search_locations:
            raise ImportError("meshcat is not installed (pip install meshcat)")
        package = importlib.util.module_from_spec(spec)
        submodules = {m.name for m in pkgutil.iter_modules(spec.submodule_search_locations)}

        def complete(name: str) -> object:
            if name in submodules or name.startswith("__"):  # imported as a module, as usual
                raise AttributeError(name)
            del package.__getattr__  # type: ignore[attr-defined]  # its own __init__, once
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)
                spec.loader.exec_module(package)  # type: ignore[union-attr]
            return getattr(package, name)

        package.__getattr__ = complete  # type: ignore[attr-defined]  # PEP 562: only for names it lacks
        sys.modules["meshcat"] = package
    import meshcat.commands
    import meshcat.geometry
    import meshcat.path  # noqa: F401


class MeshcatScene:
    """Meshcat commands (lowered dicts) and the animation being recorded."""

    def __init__(self) -> None:
        import_meshcat()
        self.commands: list[dict] = []
        #: The animation: the frame numbers (sample indices), and per path the values of each property per frame.
        self.frames: list[int] = []
        self.fps = 30.0
        self.tracks: dict[str, dict[str, list[list[float]]]] = {}
        #: (source, destination) paths of objects the page copies (sharing their geometry) before the animation.
        self.clones: list[tuple[str, str]] = []

    def _named(self, *elements: object) -> None:
        """Deterministic uuids (meshcat draws them from the clock): the same run gives the same page."""
        for element in elements:
            element.uuid = f"geoavoid-{len(self.commands)}-{type(element).__name__}"  # type: ignore[attr-defined]

    def add(self, path: str, geometry: object, material: object) -> None:
        """An object of ``geometry`` and ``material`` at ``path``."""
        import meshcat.commands as mc
        from meshcat.path import Path as MeshcatPath

        command = mc.SetObject(geometry, material, MeshcatPath(tuple(path.split("/"))))
        self._named(geometry, material, command.object)
        self.commands.append(command.lower())

    def add_object(self, path: str, obj: object) -> None:
        """A meshcat object (points, a line) at ``path``."""
        import meshcat.commands as mc
        from meshcat.path import Path as MeshcatPath

        self._named(obj, obj.geometry, obj.material)  # type: ignore[attr-defined]
        self.commands.append(mc.SetObject(obj, path=MeshcatPath(tuple(path.split("/")))).lower())

    def pose(self, path: str, position: Sequence[float] | np.ndarray, quaternion: Sequence[float] | None = None,
             scale: Sequence[float] | None = None) -> None:  # fmt: skip
        """The pose at the start (set directly, so that the page shows it before playing)."""
        from meshcat.path import Path as MeshcatPath

        p = MeshcatPath(tuple(path.split("/"))).lower()
        self.commands.append({"type": "set_property", "path": p, "property": "position", "value": rounded(position)})
        if quaternion is not None:
            self.commands.append({"type": "set_property", "path": p, "property": "quaternion",
                                  "value": rounded(quaternion)})  # fmt: skip
        if scale is not None:
            self.commands.append({"type": "set_property", "path": p, "property": "scale", "value": rounded(scale)})

    def key(self, path: str, position: Sequence[float] | np.ndarray, quaternion: Sequence[float] | None = None,
            scale: Sequence[float] | None = None) -> None:  # fmt: skip
        """The pose of ``path`` at the next frame of :attr:`frames` (each animated path is keyed at every frame).

        Kept as given; :meth:`encoded` rounds every track at once, as
        :func:`rounded_array` (rounding each value here took most of the
        page's time: 0.35 of 0.53 s on ``panda_table_scene.yaml``).
        """
        track = self.tracks.setdefault(path, {})
        for name, value in (("position", position), ("quaternion", quaternion), ("scale", scale)):
            if value is not None:
                track.setdefault(name, []).append(value)

    def visible(self, path: str, value: bool) -> None:
        """Show or hide ``path`` at the start."""
        from meshcat.path import Path as MeshcatPath

        self.commands.append({"type": "set_property", "path": MeshcatPath(tuple(path.split("/"))).lower(),
                              "property": "visible", "value": bool(value)})  # fmt: skip

    def encoded(self) -> tuple[list[str], str]:
        """Every command, and the animation ("" without one), msgpack-encoded in base64."""
        import umsgpack

        def code(command: dict) -> str:  # floats as float32 (poses to 1e-7 of their size): half the bytes
            return base64.b64encode(umsgpack.packb(command, force_float_precision="single")).decode("ascii")

        from meshcat.geometry import threejs_type

        def pack_numpy_array(x: np.ndarray) -> object:  # a bare typed array (meshcat's msgpack extension)
            return umsgpack.Ext(threejs_type(x.dtype)[1], np.ascontiguousarray(x).tobytes())

        animation = ""
        if self.tracks:  # three.js keyframe tracks with flat times and values (float32 arrays: 4 bytes a number)
            times = pack_numpy_array(np.asarray(self.frames, dtype=np.float32))
            kinds = {"position": "vector3", "quaternion": "quaternion", "scale": "vector3"}
            clips = []
            for path, track in self.tracks.items():
                assert all(len(v) == len(self.frames) for v in track.values()), path
                tracks = [{"name": f".{name}", "type": kinds[name], "times": times,
                           "values": pack_numpy_array(rounded_array(values).astype(np.float32).ravel())}
                          for name, values in track.items()]  # fmt: skip
                clips.append({"path": "/" + path, "clip": {"fps": self.fps, "name": "default", "tracks": tracks}})
            animation = code({"type": "set_animation", "animations": clips,
                              "options": {"play": False, "repetitions": 1}, "path": ""})  # fmt: skip
        return [code(c) for c in self.commands], animation


def lambert(color: int, opacity: float = 1.0, **extra: object) -> object:
    """A meshcat Lambert material of ``color`` (0xRRGGBB), transparent below opacity 1."""
    import meshcat.geometry as g

    return g.MeshLambertMaterial(color=color, opacity=opacity, transparent=opacity < 1.0, **extra)
