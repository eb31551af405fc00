"""numba's ``njit`` (cached) where numba is installed, else the function itself.

Code under :func:`njit` is plain Python on floats and arrays, so without numba
it runs as written, only slower.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

try:
    import numba

    HAVE_NUMBA = True

    def njit(f: Callable[..., Any]) -> Callable[..., Any]:
        """``numba.njit(cache=True)``."""
        return numba.njit(cache=True)(f)

except ImportError:  # pragma: no cover - exercised only without numba
    HAVE_NUMBA = False

    def njit(f: Callable[..., Any]) -> Callable[..., Any]:
        """The function itself (numba is not installed)."""
        return f
