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
    kernel = root / "engine" / "__pycache__" / "fused._qp_kernel-1.py311.nbi"
    routine = root / "geometry" / "__pycache__" / "cylinder._brent_scalar-1.py311.1.nbc"
    other = root / "engine" / "__pycache__" / "fused.cpython-311.pyc"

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


TIER_PROBE = """
import numba
import numpy as np
from geoavoid.geometry import box, cylinder, mesh, points, registry

@numba.njit
def gap_of(data):
    prm = (0.5, 0.5, 0.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # a sphere
    return registry.pair_distance(0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 0.1, prm, data)[2]

long_ones = (cylinder.pair, box.pair, mesh.pair, points.pair)
for kinds in ((0, None, None, None, None, None, None), (0, 0, None, None, None, None, None)):
    print(round(gap_of((np.zeros(1), kinds)), 12), [len(f.signatures) for f in long_ones])
"""


@pytest.mark.slow
def test_the_pair_dispatch_compiles_only_the_kinds_of_the_scene():
    """Compile tiers: numba types the routines of the kinds in ShapeData's type only.

    In a fresh process: a compiled caller of the dispatch with the sphere alone
    types none of the cylinder, box, mesh and cloud routines; with the cylinder
    added it types the cylinder's and no other. Both gaps are
    0.5 - 0.2 - 0.1 = 0.2 m. The tiers: a sphere scene compiles the sphere,
    capsule and plane; a mesh brings every kind in.
    """
    import subprocess
    import sys

    from geoavoid.geometry.registry import compiled_kinds

    out = subprocess.run([sys.executable, "-c", TIER_PROBE], capture_output=True, text=True, check=True).stdout
    assert out.splitlines() == ["0.2 [0, 0, 0, 0]", "0.2 [1, 0, 0, 0]"]
    assert compiled_kinds(["sphere"]) == (0, None, 0, None, 0, None, None)
    assert compiled_kinds(["sphere", "mesh"]) == (0,) * 7
