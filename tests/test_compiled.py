"""The numba cache is dropped when a module changes (numba alone would keep fused.py's stale kernels)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

import geoavoid
from geoavoid._compiled import compiled_sources, drop_stale_caches


def test_caches_are_dropped_when_a_compiled_source_changes(tmp_path):
    root = tmp_path / "geoavoid"
    for name in compiled_sources():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(Path(geoavoid.__file__).parent / name, root / name)
    kernel = root / "__pycache__" / "fused._qp_kernel-1.py311.nbi"
    routine = root / "geometry" / "__pycache__" / "cylinder._brent_scalar-1.py311.1.nbc"
    other = root / "__pycache__" / "fused.cpython-311.pyc"

    def write_caches():
        for path in (kernel, routine, other):
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(b"cache")

    write_caches()
    assert drop_stale_caches(root)  # no stamp yet: dropped
    assert not kernel.exists() and not routine.exists() and other.exists()
    write_caches()
    assert not drop_stale_caches(root) and kernel.exists()  # nothing changed: kept
    shape = root / "geometry" / "box.py"
    shape.write_text(shape.read_text() + "\n# edited\n")
    assert drop_stale_caches(root)  # one shape module alone changed: fused.py's kernels go too
    assert not kernel.exists() and not routine.exists() and other.exists()


def test_the_compiled_clock_is_perf_counters_clock():
    """clock_seconds (the fused steps' solve times) reads the clock time.perf_counter reads, to microseconds."""
    import time

    from geoavoid._compiled import clock_seconds, monotonic_clock

    clock = monotonic_clock()
    if clock is None:
        pytest.skip("no clock_gettime in this platform's C library")
    clock_seconds(clock)  # compile
    before = time.perf_counter()
    now = clock_seconds(clock)
    after = time.perf_counter()
    assert before - 1e-6 <= now <= after + 1e-6
