"""numba's ``njit`` (cached) where numba is installed, else the function itself.

Code under :func:`njit` is plain Python on floats and arrays, so without numba
it runs as written, only slower.

numba keys each cached function on its own source file only, and compiled
functions call one another across files (the fused kernels inline the shape
routines of ``geometry/``): an edit of one shape module alone would leave the
kernels of another file with the old code. So the cache files of the package
are dropped whenever the content of any of its modules changes
(:func:`drop_stale_caches`, run once at import).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any


def compiled_sources(root: Path = Path(__file__).parent) -> tuple[str, ...]:
    """Every module of the package (relative paths, sorted): any of them may hold compiled code."""
    return tuple(sorted(p.relative_to(root).as_posix() for p in root.rglob("*.py")))

_STAMP = "geoavoid-numba-sources.sha256"


def drop_stale_caches(root: Path = Path(__file__).parent) -> bool:
    """Delete numba's cache files under ``root`` if any of :func:`compiled_sources` changed since the last call.

    The SHA-256 of the sources is kept in ``root/__pycache__``. A read-only
    install keeps its caches (numba then caches elsewhere, and an install
    rewrites every file). Returns whether caches were dropped.
    """
    try:
        sha = hashlib.sha256()
        for name in compiled_sources(root):
            sha.update(name.encode() + b"\0" + (root / name).read_bytes())
        digest = sha.hexdigest()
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


def cache_is_cold(root: Path = Path(__file__).parent) -> bool:
    """Whether the pair kernel has no cache file yet: the next run compiles the kernels (tens of seconds)."""
    return HAVE_NUMBA and not any((root / "__pycache__").glob("collision.evaluate_pairs-*.nbi"))


try:
    import numba

    HAVE_NUMBA = True
    drop_stale_caches()

    def njit(f: Callable[..., Any]) -> Callable[..., Any]:
        """``numba.njit(cache=True)``."""
        return numba.njit(cache=True)(f)

    def njit_inline(f: Callable[..., Any]) -> Callable[..., Any]:
        """``numba.njit(cache=True, inline="always")``: for small scalar routines called in loops.

        numba inlines them into each caller's IR; called as separate functions
        they cost about 5 times more (measured: 49 ns against 11 ns per
        capsule-sphere pair), mostly in the call and its tuple return.
        """
        return numba.njit(cache=True, inline="always")(f)

except ImportError:  # pragma: no cover - exercised only without numba
    HAVE_NUMBA = False

    def njit(f: Callable[..., Any]) -> Callable[..., Any]:
        """The function itself (numba is not installed)."""
        return f

    njit_inline = njit
