"""numba's ``njit`` (cached) where numba is installed, else the function itself.

Code under :func:`njit` is plain Python on floats and arrays, so without numba
it runs as written, only slower.

numba keys each cached function on its own source file only, and the kernels
of ``fused.py`` inline the routines of ``geometry/distance.py``: an edit of
``distance.py`` alone would leave them with the old code. So the cache files
of the package are dropped whenever the content of either file changes
(:func:`drop_stale_caches`, run once at import).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: The package's files with compiled functions that call one another.
COMPILED_SOURCES = ("geometry/distance.py", "fused.py")
_STAMP = "geoavoid-numba-sources.sha256"


def drop_stale_caches(root: Path = Path(__file__).parent) -> bool:
    """Delete numba's cache files under ``root`` if :data:`COMPILED_SOURCES` changed since the last call.

    The SHA-256 of the sources is kept in ``root/__pycache__``. A read-only
    install keeps its caches (numba then caches elsewhere, and an install
    rewrites every file). Returns whether caches were dropped.
    """
    try:
        digest = hashlib.sha256(b"".join((root / name).read_bytes() for name in COMPILED_SOURCES)).hexdigest()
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


try:
    import numba

    HAVE_NUMBA = True
    drop_stale_caches()

    def njit(f: Callable[..., Any]) -> Callable[..., Any]:
        """``numba.njit(cache=True)``."""
        return numba.njit(cache=True)(f)

except ImportError:  # pragma: no cover - exercised only without numba
    HAVE_NUMBA = False

    def njit(f: Callable[..., Any]) -> Callable[..., Any]:
        """The function itself (numba is not installed)."""
        return f
