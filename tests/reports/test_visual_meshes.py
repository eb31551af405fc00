"""The robots' visual meshes for the page, and their cache: the same meshes, read again whenever a file changed."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest


@pytest.fixture
def xarm_copy(tmp_path):
    """A copy of example-robot-data's xArm7 description (its URDF and meshes), which a test may touch."""
    from geoavoid.exceptions import ModelError
    from geoavoid.model import example_robot_data_dir

    try:
        root = example_robot_data_dir()
    except ModelError:
        pytest.skip("example-robot-data not installed (pip install 'geoavoid[robots]')")
    copy = tmp_path / "example-robot-data" / "robots" / "xarm_description"  # its meshes' package:// path
    shutil.copytree(root / "xarm_description", copy)
    return copy / "urdf" / "xarm7.urdf"


def _same(a, b):
    return len(a) == len(b) and all(
        x[0] == y[0] and x[1] == y[1] and x[5] == y[5]
        and all(np.array_equal(x[k], y[k]) and x[k].dtype == y[k].dtype for k in (2, 3, 4))
        for x, y in zip(a, b, strict=True)
    )


def test_the_cache_gives_the_meshes_read_and_reads_again_when_a_mesh_changes(xarm_copy, tmp_path, monkeypatch):
    """Reading the visual meshes took 0.2-0.8 s of every run of a mesh robot (the xArm7 0.19 s, Talos 0.83 s);
    cached, the next runs read them in milliseconds. A cache entry gives exactly the meshes read (names, frames,
    vertices, faces, placements, colours: the same page), and is not used once a mesh file changed."""
    import geoavoid.reports.visual_meshes as vm

    reads = []
    real = vm.read_meshes
    monkeypatch.setattr(vm, "read_meshes", lambda urdf: reads.append(urdf) or real(urdf))
    cache = tmp_path / "cache"
    first = vm.cached_meshes(xarm_copy, cache)
    assert len(first) >= 8 and len(reads) == 1 and len(list(cache.glob("*.npz"))) == 1
    again = vm.cached_meshes(xarm_copy, cache)
    assert len(reads) == 1 and _same(again, first)  # from the cache
    assert _same(again, real(xarm_copy.resolve())[0])  # the meshes as read
    mesh = next((xarm_copy.parent.parent / "meshes").rglob("*.stl"))
    st = mesh.stat()
    os.utime(mesh, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # a mesh file rewritten
    vm.cached_meshes(xarm_copy, cache)
    assert len(reads) == 2  # read again, and the entry replaced
    vm.cached_meshes(xarm_copy, cache)
    assert len(reads) == 2
    next(cache.glob("*.npz")).write_bytes(b"half a file")  # a damaged entry is read again, not an error
    assert _same(vm.cached_meshes(xarm_copy, cache), first) and len(reads) == 3


def test_a_changed_urdf_is_a_new_entry(xarm_copy, tmp_path):
    import geoavoid.reports.visual_meshes as vm

    cache = tmp_path / "cache"
    vm.cached_meshes(xarm_copy, cache)
    xarm_copy.write_text(xarm_copy.read_text() + "\n<!-- edited -->\n")
    vm.cached_meshes(xarm_copy, cache)
    assert len(list(cache.glob("*.npz"))) == 2


def test_the_meshes_cache_keeps_its_most_recently_used_entries(tmp_path):
    from geoavoid.reports.visual_meshes import _prune

    for age in range(5):
        entry = tmp_path / f"{age}.npz"
        entry.write_bytes(b"x")
        os.utime(entry, (1e9 - age, 1e9 - age))
    _prune(tmp_path, keep=3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["0.npz", "1.npz", "2.npz"]
