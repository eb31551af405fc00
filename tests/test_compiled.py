"""Where numba caches the kernels: a folder per code digest, reused by a reinstall, dropped on an edit."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import geoavoid
from geoavoid._kernel_cache import drop_stale_caches
from geoavoid._version import package_modules


def test_caches_are_dropped_when_a_compiled_source_changes(tmp_path):
    root = tmp_path / "geoavoid"
    for name in package_modules():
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
    0.5 - 0.2 - 0.1 = 0.2 m. The tiers: a sphere scene compiles the sphere and
    the plane, self pairs (capsule) add the capsule, a mesh brings every kind in.
    """
    import subprocess
    import sys

    from geoavoid.geometry.registry import compiled_kinds

    out = subprocess.run([sys.executable, "-c", TIER_PROBE], capture_output=True, text=True, check=True).stdout
    assert out.splitlines() == ["0.2 [0, 0, 0, 0]", "0.2 [1, 0, 0, 0]"]
    assert compiled_kinds(["sphere"]) == (0, None, None, None, 0, None, None)
    assert compiled_kinds(["sphere", "capsule"]) == (0, None, 0, None, 0, None, None)
    assert compiled_kinds(["sphere", "mesh"]) == (0,) * 7


REINSTALL_PROBE = """
import numpy as np
from geoavoid.geometry.capsule import segment_segment_pair

segment_segment_pair(np.zeros(3), np.ones(3), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
stats = segment_segment_pair.stats
print(sum(stats.cache_hits.values()), sum(stats.cache_misses.values()), segment_segment_pair._cache._cache_path)
"""


def _install_copy(site: Path) -> None:
    """A fresh copy of the package's modules under ``site`` (new files, new times, no ``__pycache__``)."""
    shutil.rmtree(site / "geoavoid", ignore_errors=True)
    package = Path(geoavoid.__file__).parent
    for name in package_modules():
        (site / "geoavoid" / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(package / name, site / "geoavoid" / name)


def _probe(site: Path, cache: Path) -> tuple[int, int, Path]:
    env = {**os.environ, "PYTHONPATH": str(site), "GEOAVOID_CACHE_DIR": str(cache)}
    env.pop("NUMBA_CACHE_DIR", None)
    out = subprocess.run([sys.executable, "-c", REINSTALL_PROBE], env=env, capture_output=True, text=True,
                         check=True, cwd=site).stdout.split()  # fmt: skip
    return int(out[0]), int(out[1]), Path(out[2])


def test_a_reinstall_of_the_same_code_reuses_the_compiled_kernels(tmp_path):
    """The kernels are cached in the user's cache folder of the code's digest, not in the package's ``__pycache__``:
    a reinstall (the README's second command into the first's venv) rewrote the package and its caches went with
    it, so the next run compiled again (about 30 s)."""
    pytest.importorskip("numba")
    site, cache = tmp_path / "site", tmp_path / "cache"
    _install_copy(site)
    hits, misses, path = _probe(site, cache)
    assert (hits, misses) == (0, 1)  # compiled, and cached
    assert path.is_relative_to(cache) and not any((site / "geoavoid").rglob("*.nbi"))
    _install_copy(site)  # the reinstall
    assert _probe(site, cache) == (1, 0, path)
    moved = tmp_path / "elsewhere"
    _install_copy(moved)  # the same code in another folder: its digest is the same
    assert _probe(moved, cache) == (1, 0, path)
    (moved / "geoavoid" / "geometry" / "box.py").write_text(
        (moved / "geoavoid" / "geometry" / "box.py").read_text() + "\n# edited\n"
    )
    hits, misses, edited = _probe(moved, cache)  # any module edited: a folder of its own, compiled again
    assert (hits, misses) == (0, 1) and edited.parent != path.parent


def test_the_folders_of_older_code_are_pruned(tmp_path):
    from geoavoid._kernel_cache import prune

    for age, name in enumerate(["newest", "second", "third", "old", "older"]):
        (tmp_path / name / "collision").mkdir(parents=True)
        os.utime(tmp_path / name, (1e9 - age * 100, 1e9 - age * 100))
    assert sorted(p.name for p in prune(tmp_path, keep=3)) == ["old", "older"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["newest", "second", "third"]
