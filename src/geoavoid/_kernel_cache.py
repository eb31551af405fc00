"""Where numba caches the package's compiled kernels: the user's cache directory, keyed on the source digest.

numba caches a function next to its source, in ``__pycache__``, by default.
An install there is wiped by every reinstall (``pip install .`` again, the
README's second command into the same venv), and the next run compiles again
(tens of seconds). So the package's functions are cached under

    <cache root>/numba/<first 16 hex digits of the source digest>/<module's folder>/

with the cache root ``$GEOAVOID_CACHE_DIR`` if set, else the user's cache
directory (``~/.cache/geoavoid`` on Linux, under ``$XDG_CACHE_HOME`` if set;
numba's own rule elsewhere). The digest covers every module of the package
(:func:`~geoavoid._version.modules_digest`): compiled functions call one
another across files, so an edit of any module starts a new folder, and a
reinstall or a copy of the same code finds the old one. The folders of older
code are pruned, all but the :data:`KEEP` most recently used.

``NUMBA_CACHE_DIR``, if the user sets it, wins (numba's own rule), and where
the cache root cannot be written numba falls back to ``__pycache__``; there
:func:`drop_stale_caches` drops the cache files when the package's code
changes.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import shutil
import sys
from pathlib import Path

from ._version import ROOT, modules_digest, source_digest

KEEP = 4
"""Cache folders kept: the current code's and the three most recently used before it."""

_STAMP = "geoavoid-numba-sources.sha256"


def cache_root() -> Path:
    """The root of geoavoid's caches: ``$GEOAVOID_CACHE_DIR``, else the user's cache directory for geoavoid.

    The kernels go in its ``numba/`` folder (:func:`cache_folder`), the
    robots' simplified visual meshes in ``meshes/``
    (:mod:`geoavoid.reports.visual_meshes`).
    """
    if os.environ.get("GEOAVOID_CACHE_DIR"):
        return Path(os.environ["GEOAVOID_CACHE_DIR"])
    if sys.platform.startswith("linux") or os.environ.get("XDG_CACHE_HOME"):
        return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "geoavoid"
    from numba.misc.appdirs import AppDirs  # macOS and Windows: where numba itself would cache per user

    return Path(AppDirs(appname="geoavoid", appauthor=False).user_cache_dir)


def cache_folder(root: Path | None = None, digest: str | None = None) -> Path:
    """The folder of this code's kernels: ``root / digest[:16]`` (defaults: ``cache_root() / "numba"``, the code's)."""
    return (root or cache_root() / "numba") / (digest or source_digest())[:16]


def prune(root: Path, keep: int = KEEP) -> list[Path]:
    """Delete all but the ``keep`` most recently modified digest folders under ``root``; the deleted folders."""
    try:
        folders = sorted((p for p in root.iterdir() if p.is_dir()), key=lambda p: p.stat().st_mtime, reverse=True)
    except OSError:
        return []
    for old in folders[keep:]:
        shutil.rmtree(old, ignore_errors=True)
    return folders[keep:]


@functools.cache
def _file_digest(path: str, mtime: float, size: int) -> str:
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def install(package: Path = ROOT) -> bool:
    """Make numba cache the functions of ``package``'s modules in :func:`cache_folder`; whether it could.

    A numba cache locator, inserted after numba's ``NUMBA_CACHE_DIR`` one.
    Its source stamp is the file's content, not its modification time, so a
    reinstall of the same code (new files, new times) still hits the cache.
    Prunes the older folders the first time a folder is made.
    """
    try:
        from numba.core import caching
    except ImportError:  # pragma: no cover - exercised only without numba
        return False
    package = package.resolve()  # the modules' paths are resolved too: a symlinked install is still the package
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    base = getattr(caching, "_CacheLocator", None)
    if impl is None or base is None or not isinstance(getattr(impl, "_locator_classes", None), list):
        return False  # a numba whose cache internals differ: it caches in __pycache__ as it always did
    if any(getattr(cls, "package", None) == package for cls in impl._locator_classes):
        return True

    class PackageCacheLocator(base):  # type: ignore[misc, valid-type]
        """numba's cache for the functions of the package's modules: ``cache_folder() / <module's folder>``."""

        def __init__(self, py_func, py_file: str, folder: Path) -> None:  # noqa: ANN001 - numba's signature
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = str(folder / Path(py_file).resolve().parent.relative_to(package))

        def get_cache_path(self) -> str:
            return self._cache_path

        def get_source_stamp(self) -> str:
            st = os.stat(self._py_file)
            return _file_digest(self._py_file, st.st_mtime, st.st_size)

        def get_disambiguator(self) -> str:
            return str(self._lineno)

        @classmethod
        def from_function(cls, py_func, py_file: str):  # noqa: ANN001, ANN206 - numba's signature
            try:
                Path(py_file).resolve().relative_to(package)
            except (ValueError, OSError):
                return None  # not one of the package's modules: numba's own locators
            folder = cache_folder()
            new = not folder.is_dir()
            self = cls(py_func, py_file, folder)
            try:
                self.ensure_cache_path()
            except OSError:
                return None  # not writable: numba's __pycache__
            if new:
                prune(folder.parent)
            else:
                os.utime(folder)  # most recently used: kept by the pruning of other code's runs
            return self

    PackageCacheLocator.package = package
    classes = impl._locator_classes
    first = 1 if classes and classes[0].__name__.lstrip("_") == "UserProvidedCacheLocator" else 0
    classes.insert(first, PackageCacheLocator)
    return True


def drop_stale_caches(root: Path = ROOT) -> bool:
    """Delete numba's cache files under ``root``'s ``__pycache__`` if the package's code changed since the last call.

    Only for numba's fallback into ``__pycache__`` (a cache root that cannot
    be written). The SHA-256 of the sources is kept in ``root/__pycache__``.
    Returns whether caches were dropped.
    """
    try:
        digest = modules_digest(root)
        stamp = root / "__pycache__" / _STAMP
        if stamp.is_file() and stamp.read_text() == digest:
            return False
        for cache in root.rglob("__pycache__/*.nb[ic]"):
            cache.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(digest)
        return True
    except OSError:
        return False


def cache_is_cold(folder: Path | None = None) -> bool:
    """Whether ``collision/pairs.py``'s ``evaluate_pairs`` has no cache index in ``folder`` (default: this code's).

    Looks in :func:`cache_folder` and in the package's ``__pycache__`` (numba's
    fallback): cold means the next run compiles (tens of seconds).
    """
    if importlib.util.find_spec("numba") is None:
        return False
    places = [folder / "collision"] if folder is not None else [cache_folder() / "collision",
                                                                 ROOT / "collision" / "__pycache__"]  # fmt: skip
    return not any(any(place.glob("pairs.evaluate_pairs-*.nbi")) for place in places)
