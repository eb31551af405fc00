"""Capsule against capsule, box and plane: coal on 10,000 random cases each, degenerate cases, witnesses."""

from __future__ import annotations

import coal
import numpy as np
import pytest
from test_geometry import TOL, _coal_capsule, _coal_distance, _compare, _random_segments

from geoavoid.exceptions import ModelError
from geoavoid.geometry import Box, Plane, capsule_box, capsule_capsule, capsule_plane

N = 10_000


def _rotations(rng, n):
    """N random rotation matrices (QR of Gaussian matrices, determinant +1)."""
    Q, R = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    Q = Q * np.sign(np.diagonal(R, axis1=1, axis2=2))[:, None, :]
    Q[np.linalg.det(Q) < 0, :, 0] *= -1
    return Q


def _coal_box(a, b, r0, center, R, h):
    return _coal_distance(*_coal_capsule(a, b, r0), coal.Box(*(2 * h)), coal.Transform3s(R, center))


def _coal_capsules(a, b, r0, c, e, r1):
    return _coal_distance(*_coal_capsule(a, b, r0), *_coal_capsule(c, e, r1))


def _coal_plane(a, b, r0, p, n):
    return _coal_distance(*_coal_capsule(a, b, r0), coal.Halfspace(n, float(n @ p)), coal.Transform3s())


@pytest.mark.slow
def test_capsule_capsule_against_coal():
    rng = np.random.default_rng(40)
    a, b, r0 = _random_segments(rng, N)
    c = a + rng.uniform(0, 1, (N, 1)) * (b - a) + rng.uniform(-0.4, 0.4, (N, 3))
    e = c + rng.uniform(-1, 1, (N, 3)) * rng.uniform(0.05, 1, (N, 1))
    r1 = rng.uniform(0.01, 0.2, N)
    ours = capsule_capsule(a, b, r0, c, e, r1).distance
    theirs = [_coal_capsules(a[i], b[i], r0[i], c[i], e[i], r1[i]) for i in range(N)]
    assert 0.1 < np.mean(np.array(theirs) > 0) < 0.95  # both statuses are exercised
    _compare(ours, theirs)


@pytest.mark.slow
def test_capsule_box_against_coal():
    rng = np.random.default_rng(41)
    a, b, r0 = _random_segments(rng, N)
    center, R, h = rng.uniform(-1, 1, (N, 3)), _rotations(rng, N), rng.uniform(0.02, 0.5, (N, 3))
    ours = capsule_box(a, b, r0, center, R, h).distance
    theirs = [_coal_box(a[i], b[i], r0[i], center[i], R[i], h[i]) for i in range(N)]
    assert 0.1 < np.mean(np.array(theirs) > 0) < 0.95
    _compare(ours, theirs)


@pytest.mark.slow
def test_capsule_plane_against_coal():
    rng = np.random.default_rng(42)
    a, b, r0 = _random_segments(rng, N)
    p = rng.uniform(-1, 1, (N, 3))
    n = rng.normal(size=(N, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    ours = capsule_plane(a, b, r0, p, n).distance
    theirs = np.array([_coal_plane(a[i], b[i], r0[i], p[i], n[i]) for i in range(N)])
    assert 0.1 < np.mean(theirs > 0) < 0.95
    _compare(ours, theirs)
    # coal's half-space also gives the depth: ours is exact in penetration too
    depth = [coal.distance(*_coal_capsule(a[i], b[i], r0[i]), coal.Halfspace(n[i], float(n[i] @ p[i])),
                           coal.Transform3s(), coal.DistanceRequest(), coal.DistanceResult()) for i in range(200)]
    np.testing.assert_allclose(ours[:200], depth, atol=TOL)


DEGENERATE_CAPSULES = {
    # a, b, c, e
    "parallel": ([0, 0, 0], [1, 0, 0], [0.2, 0.3, 0], [1.4, 0.3, 0]),
    "parallel, overlapping in reverse": ([0, 0, 0], [1, 0, 0], [0.9, 0, 0.25], [-0.5, 0, 0.25]),
    "collinear, apart": ([0, 0, 0], [1, 0, 0], [1.5, 0, 0], [2.5, 0, 0]),
    "crossing": ([-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0]),
    "skew, crossing above": ([-1, 0, 0], [1, 0, 0], [0, -1, 0.3], [0, 1, 0.3]),
    "end to end": ([0, 0, 0], [1, 0, 0], [1.3, 0.2, 0], [2, 1, 0]),
    "zero-length first": ([0.3, 0.4, 0.2], [0.3, 0.4, 0.2], [0, 0, 0], [1, 0, 0]),
    "zero-length both": ([0.3, 0.4, 0.2], [0.3, 0.4, 0.2], [0, 0, 0], [0, 0, 0]),
    "touching": ([0, 0, 0], [1, 0, 0], [0.5, 0.2, 0], [0.5, 1, 0]),
}


@pytest.mark.parametrize("case", DEGENERATE_CAPSULES, ids=list(DEGENERATE_CAPSULES))
def test_capsule_capsule_degenerate_cases(case):
    a, b, c, e = (np.array(x, dtype=float) for x in DEGENERATE_CAPSULES[case])
    r0, r1 = 0.05, 0.05
    prox = capsule_capsule(a, b, r0, c, e, r1)
    # brute force: the least distance over a fine grid of both segments (exact at the grid's optimum here)
    s = np.linspace(0, 1, 2001)
    P, Q = a + s[:, None] * (b - a), c + s[:, None] * (e - c)
    brute = np.min(np.linalg.norm(P[:, None] - Q[None], axis=2)) - r0 - r1
    assert prox.distance[0] == pytest.approx(brute, abs=1e-3 * np.linalg.norm(b - a) + 1e-12)
    assert np.linalg.norm(prox.normal[0]) == pytest.approx(1.0)
    theirs = _coal_capsules(a, b, r0, c, e, r1)
    if theirs > 0:
        assert prox.distance[0] == pytest.approx(theirs, abs=TOL)
    else:
        assert prox.distance[0] <= 1e-12


BOX = (np.array([0.1, -0.2, 0.3]), np.eye(3), np.array([0.2, 0.1, 0.3]))
DEGENERATE_BOXES = {
    # a, b (box frame = world frame here, centre (0.1, -0.2, 0.3)); what is nearest
    "face, parallel to it": ([-0.05, -0.2, 0.7], [0.25, -0.2, 0.7], 0.1),
    "edge": ([0.5, 0.1, 0.8], [0.5, 0.1, 0.9], None),
    "corner": ([0.5, 0.2, 0.8], [0.9, 0.6, 1.2], None),
    "edge, segment crossing its normal plane": ([0.5, -0.6, 0.8], [0.5, 0.4, 0.8], None),
    "touching a face": ([0.3, -0.2, 0.1], [0.3, -0.2, 0.0], 0.0),
    "entering a face": ([0.25, -0.2, 0.3], [0.5, -0.2, 0.3], -0.05),
    "inside, off centre": ([0.05, -0.22, 0.2], [0.15, -0.18, 0.25], None),
    "through the box": ([-1.0, -0.2, 0.3], [1.0, -0.2, 0.3], -0.1),
    "zero-length outside": ([0.6, 0.3, 0.9], [0.6, 0.3, 0.9], None),
}


@pytest.mark.parametrize("case", DEGENERATE_BOXES, ids=list(DEGENERATE_BOXES))
def test_capsule_box_degenerate_cases(case):
    a, b, sdf = DEGENERATE_BOXES[case]
    a, b = np.array(a, dtype=float), np.array(b, dtype=float)
    center, R, h = BOX
    r0 = 0.02
    prox = capsule_box(a, b, r0, center, R, h)
    gap = prox.distance[0]
    # brute force: the signed distance of many points of the segment, least of them
    s = np.linspace(0, 1, 20001)
    x = a + s[:, None] * (b - a) - center
    outside = np.linalg.norm(np.maximum(np.abs(x) - h, 0.0), axis=1)
    inside = np.minimum(np.max(np.abs(x) - h, axis=1), 0.0)
    brute = np.min(outside + inside) - r0
    assert gap == pytest.approx(brute, abs=1e-4 * np.linalg.norm(b - a) + 1e-12)
    assert gap <= brute + 1e-12  # exact: never above a sampled point
    if sdf is not None:
        assert gap == pytest.approx(sdf - r0, abs=1e-12)
    theirs = _coal_box(a, b, r0, center, R, h)
    if theirs > 0:
        assert gap == pytest.approx(theirs, abs=TOL)
    else:
        assert gap <= 1e-12
    # the witness on the box lies on its surface, and the normal is a unit vector
    q = prox.point_obstacle[0] - center
    assert np.max(np.abs(q) - h) == pytest.approx(0.0, abs=1e-12)
    assert np.linalg.norm(prox.normal[0]) == pytest.approx(1.0)


def test_capsule_plane_cases():
    point, normal = np.zeros(3), np.array([0.0, 0.0, 2.0])  # any length: normalised
    r0 = 0.05
    cases = {  # a, b, expected gap, expected t
        "above, tilted": ([0, 0, 0.5], [1, 0, 0.2], 0.2 - r0, 1.0),
        "parallel": ([0, 0, 0.3], [1, 0, 0.3], 0.3 - r0, 0.0),
        "crossing": ([0, 0, 0.3], [0, 0, -0.1], -0.1 - r0, 1.0),
        "below": ([0, 0, -0.4], [1, 1, -0.2], -0.4 - r0, 0.0),
    }
    for name, (a, b, gap, t) in cases.items():
        prox = capsule_plane(np.array(a, float), np.array(b, float), r0, point, normal)
        assert prox.distance[0] == pytest.approx(gap, abs=1e-15), name
        assert prox.t[0] == t, name
        np.testing.assert_allclose(prox.normal[0], [0, 0, -1])  # from the link into the solid
        assert prox.point_obstacle[0][2] == pytest.approx(0.0, abs=1e-15), name


@pytest.mark.parametrize("kind", ["capsule", "box", "plane"])
def test_witness_points_and_normals_are_consistent(kind):
    """Where separated: point_obstacle - point_link = gap * normal, both points on their surfaces."""
    rng = np.random.default_rng(43)
    n = 2000
    a, b, r0 = _random_segments(rng, n)
    if kind == "capsule":
        c, e, r1 = _random_segments(rng, n)
        prox = capsule_capsule(a, b, r0, c, e, r1)
    elif kind == "box":
        prox = capsule_box(a, b, r0, rng.uniform(-1, 1, (n, 3)), _rotations(rng, n), rng.uniform(0.02, 0.5, (n, 3)))
    else:
        normal = rng.normal(size=(n, 3))
        prox = capsule_plane(a, b, r0, rng.uniform(-1, 1, (n, 3)), normal)
    sep = prox.distance > 1e-6
    assert sep.sum() > n // 10
    np.testing.assert_allclose(np.linalg.norm(prox.normal, axis=1), 1.0, atol=1e-12)
    diff = prox.point_obstacle[sep] - prox.point_link[sep]
    np.testing.assert_allclose(diff, prox.distance[sep, None] * prox.normal[sep], atol=1e-12)
    axis_point = a + prox.t[:, None] * (b - a)
    np.testing.assert_allclose(np.linalg.norm(prox.point_link - axis_point, axis=1), r0, atol=1e-12)


def test_invalid_new_shapes():
    with pytest.raises(ModelError, match="half_extents must all be > 0"):
        Box("b", [0, 0, 0], np.eye(3), [0.1, 0.0, 0.1])
    with pytest.raises(ModelError, match="rotation must be a 3 x 3 rotation matrix"):
        Box("b", [0, 0, 0], 2 * np.eye(3), [0.1, 0.1, 0.1])
    with pytest.raises(ModelError, match="determinant"):
        Box("b", [0, 0, 0], np.diag([1.0, 1.0, -1.0]), [0.1, 0.1, 0.1])
    with pytest.raises(ModelError, match="normal must not be zero"):
        Plane("p", [0, 0, 0], [0, 0, 0])
    from geoavoid.geometry import registry

    with pytest.raises(ModelError, match="unknown obstacle kind 'torus'"):
        registry.code("torus")


@pytest.mark.parametrize("length", [0.3, 0.0])
def test_a_drawn_capsule_is_its_surface_pole_to_pole(length):
    """scene.png's capsule: every vertex at the radius from the segment, the poles at -r and L + r along the axis,
    the equators at both ends (the tube between them), one surface; a zero-length capsule is a ball."""
    from geoavoid.geometry.base import draw_capsule_surface

    surfaces = []

    class Axis:
        def plot_surface(self, x, y, z, **_):
            surfaces.append(np.stack([x, y, z], axis=-1) / 1e3)  # [mm] -> [m]

    rng = np.random.default_rng(3)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    start, r = rng.normal(size=3), 0.07
    end = start + length * axis
    draw_capsule_surface(Axis(), start, end, r, around=16, per_cap=5)
    assert len(surfaces) == 1 and surfaces[0].shape == (10, 17, 3)  # 16 x 9 quads
    pts = surfaces[0].reshape(-1, 3)
    s = np.clip((pts - start) @ axis, 0.0, length)
    gap = np.linalg.norm(pts - (start + s[:, None] * axis), axis=1)
    assert np.max(np.abs(gap - r)) < 1e-12
    along = (pts - start) @ axis if length else (pts - start) @ np.array([0.0, 0.0, 1.0])
    assert abs(along.min() + r) < 1e-12 and abs(along.max() - (length + r)) < 1e-12
    rings = (surfaces[0] - start) @ (axis if length else np.array([0.0, 0.0, 1.0]))
    assert np.allclose(rings[4], 0.0, atol=1e-12) and np.allclose(rings[5], length, atol=1e-12)  # the equators
