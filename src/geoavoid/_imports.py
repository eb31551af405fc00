"""Heavy optional imports, loaded on first use (``importlib.util.LazyLoader``).

``qpsolvers`` imports SciPy's sparse module and every solver it wraps (about
0.5 s here, ``scipy.sparse`` 0.15 s of it); a run without a QP controller never
touches them.
"""

from __future__ import annotations

import importlib.util
import sys
from types import ModuleType


def lazy_module(name: str) -> ModuleType:
    """``name``, imported when one of its attributes is first read (at once if it is imported already)."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.find_spec(name)
    if spec is None or spec.loader is None:
        raise ModuleNotFoundError(f"No module named {name!r}", name=name)
    loader = importlib.util.LazyLoader(spec.loader)
    spec.loader = loader
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    loader.exec_module(module)
    return module


qpsolvers = lazy_module("qpsolvers")
sparse = lazy_module("scipy.sparse")
