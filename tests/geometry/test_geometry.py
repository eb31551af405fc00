"""Distances against coal, brute-force sampling and the paper's case analysis."""

from __future__ import annotations

import coal
import numpy as np
import pytest

from geoavoid.exceptions import ModelError
from geoavoid.geometry import Cylinder, Sphere, capsule_cylinder, capsule_sphere, segment_segment_distance
from geoavoid.geometry.paper import (
    paper_elbow_cylinder_gap,
    paper_sphere_gaps,
    paper_vertical_cylinder_gap,
)

TOL = 1e-9  # [m] = 1e-6 mm


def _cylinder_sdf(p, center, axis, half, radius):
    """Signed distance from points p to solid cylinders, in numpy: the brute-force reference."""
    v = p - center
    z = np.einsum("...i,...i->...", v, axis)
    rho = np.linalg.norm(v - z[..., None] * axis, axis=-1)
    dr = rho - radius
    dz = np.abs(z) - half
    outside = np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0))
    inside = np.minimum(np.maximum(dr, dz), 0.0)
    return outside + inside


def _frame_along(p0, p1):
    """Coal transform whose z axis runs from p0 to p1, origin at the mid-point."""
    u = p1 - p0
    length = np.linalg.norm(u)
    z = u / length if length > 0 else np.array([0.0, 0, 1])
    x = np.cross(z, [1.0, 0, 0])
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, [0, 1.0, 0])
    x /= np.linalg.norm(x)
    return coal.Transform3s(np.column_stack([x, np.cross(z, x), z]), 0.5 * (p0 + p1)), length


_VARIANTS = (
    coal.GJKVariant.DefaultGJK,
    coal.GJKVariant.PolyakAcceleration,
    coal.GJKVariant.NesterovAcceleration,
)


def _coal_distance(shape1, tf1, shape2, tf2):
    """Coal's distance: collision status from ``coal.collide``; where separated,
    the median of the distances of coal's three GJK variants.

    Each variant alone is off on a few capsule-cylinder cases in 10,000 (the
    default stops up to 7e-5 m short, Nesterov's reports a false contact), never
    two on the same case: the median of the three is coal's consensus.
    """
    collision = coal.collide(shape1, tf1, shape2, tf2, coal.CollisionRequest(), coal.CollisionResult())
    if collision:
        return -1.0
    distances = []
    for variant in _VARIANTS:
        request = coal.DistanceRequest()
        request.gjk_tolerance = 1e-12
        request.gjk_variant = variant
        request.gjk_max_iterations = 1000
        distances.append(coal.distance(shape1, tf1, shape2, tf2, request, coal.DistanceResult()))
    return float(np.median(distances))


def _coal_capsule(a, b, r0):
    tf, length = _frame_along(a, b)
    shape = coal.Capsule(r0, length) if length > 0 else coal.Sphere(r0)
    return shape, tf


def _compare(ours, theirs):
    ours, theirs = np.asarray(ours), np.asarray(theirs)
    assert np.array_equal(ours > 0, theirs > 0), "collision status differs"
    separated = theirs > 0
    assert np.max(np.abs(ours[separated] - theirs[separated]), initial=0.0) < TOL


def _random_segments(rng, n, zero_length=False):
    a = rng.uniform(-1, 1, (n, 3))
    b = a if zero_length else a + rng.uniform(-1, 1, (n, 3)) * rng.uniform(0.05, 1, (n, 1))
    return a, b.copy(), rng.uniform(0.01, 0.2, n)


def _random_cylinders(rng, n):
    """N cylinders: base in [-1, 1]^3, axis up to 1.7 m, radius 0.05-0.5 m."""
    base = rng.uniform(-1, 1, (n, 3))
    top = base + rng.uniform(-1, 1, (n, 3))
    return base, top, rng.uniform(0.05, 0.5, n)


@pytest.mark.slow
def test_capsule_sphere_against_coal():
    rng = np.random.default_rng(10)
    n = 10_000
    a, b, r0 = _random_segments(rng, n)
    c = a + rng.uniform(0, 1, (n, 1)) * (b - a) + rng.uniform(-0.6, 0.6, (n, 3))
    R = rng.uniform(0.05, 0.5, n)
    ours = capsule_sphere(a, b, r0, c, R).distance
    theirs = [
        _coal_distance(*_coal_capsule(a[i], b[i], r0[i]), coal.Sphere(R[i]), coal.Transform3s(np.eye(3), c[i]))
        for i in range(n)
    ]
    assert 0.1 < np.mean(np.array(theirs) > 0) < 0.95  # both statuses are exercised
    _compare(ours, theirs)


def _coal_cylinder_case(a, b, r0, base, top, R):
    tf, length = _frame_along(base, top)
    return _coal_distance(*_coal_capsule(a, b, r0), coal.Cylinder(R, length), tf)


@pytest.mark.slow
def test_capsule_cylinder_arbitrary_axis_against_coal():
    rng = np.random.default_rng(11)
    n = 10_000
    a, b, r0 = _random_segments(rng, n)
    base, top, R = _random_cylinders(rng, n)
    ours = capsule_cylinder(a, b, r0, base, top, R).distance
    theirs = [_coal_cylinder_case(a[i], b[i], r0[i], base[i], top[i], R[i]) for i in range(n)]
    assert 0.1 < np.mean(np.array(theirs) > 0) < 0.95
    _compare(ours, theirs)


@pytest.mark.parametrize("case", ["parallel", "on_axis", "zero_length", "perpendicular_through_axis"])
def test_capsule_cylinder_degenerate_cases_against_coal(case):
    rng = np.random.default_rng({"parallel": 12, "on_axis": 13, "zero_length": 14}.get(case, 15))
    n = 1_000
    base = rng.uniform(-1, 1, (n, 3))
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    top = base + axis * rng.uniform(0.1, 1.0, (n, 1))
    R = rng.uniform(0.05, 0.3, n)
    r0 = rng.uniform(0.01, 0.1, n)
    if case == "parallel":  # segment parallel to the axis, beside or beyond it
        offset = np.cross(axis, rng.normal(size=(n, 3)))
        a = base + offset * rng.uniform(0, 1.5, (n, 1)) + axis * rng.uniform(-1, 1, (n, 1))
        b = a + axis * rng.uniform(-0.8, 0.8, (n, 1))
    elif case == "on_axis":  # segment end point on the cylinder axis line
        a = base + axis * rng.uniform(-1.5, 2.5, (n, 1))
        b = a + rng.uniform(-1, 1, (n, 3))
    elif case == "zero_length":
        a = rng.uniform(-1, 1, (n, 3))
        b = a.copy()
    else:  # segment crossing the axis line at a right angle
        mid = base + axis * rng.uniform(-1, 2, (n, 1))
        side = np.cross(axis, rng.normal(size=(n, 3)))
        side /= np.linalg.norm(side, axis=1, keepdims=True)
        a = mid - side * rng.uniform(0.3, 1, (n, 1))
        b = mid + side * rng.uniform(0.3, 1, (n, 1))
    ours = capsule_cylinder(a, b, r0, base, top, R).distance
    theirs = [_coal_cylinder_case(a[i], b[i], r0[i], base[i], top[i], R[i]) for i in range(n)]
    _compare(ours, theirs)


def test_sphere_centre_on_link_axis_and_zero_length_link():
    a = np.array([[0.0, 0, 0], [0.1, 0.2, 0.3]])
    b = np.array([[1.0, 0, 0], [0.1, 0.2, 0.3]])
    c = np.array([[0.4, 0, 0], [0.5, 0.2, 0.3]])
    prox = capsule_sphere(a, b, np.array([0.04, 0.04]), c, np.array([0.1, 0.1]))
    np.testing.assert_allclose(prox.distance, [-0.14, 0.4 - 0.14], atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(prox.normal, axis=1), 1.0)
    assert abs(prox.normal[0] @ (b[0] - a[0])) < 1e-12  # perpendicular to the link
    assert np.all(np.isfinite(prox.point_link)) and np.all(np.isfinite(prox.point_obstacle))


@pytest.mark.slow
def test_cylinder_against_brute_force_sampling():
    rng = np.random.default_rng(16)
    n = 300
    a, b, r0 = _random_segments(rng, n)
    base, top, R = _random_cylinders(rng, n)
    prox = capsule_cylinder(a, b, r0, base, top, R)
    t = np.linspace(0, 1, 20001)
    length = np.linalg.norm(top - base, axis=1)
    axis = (top - base) / length[:, None]
    pts = a[:, None] + t[None, :, None] * (b - a)[:, None]
    sdf = _cylinder_sdf(pts, 0.5 * (base + top)[:, None], axis[:, None], 0.5 * length[:, None], R[:, None])
    brute = sdf.min(axis=1) - r0
    assert np.all(prox.distance <= brute + 1e-12)  # ours is the true minimum
    seg_len = np.linalg.norm(b - a, axis=1)
    assert np.all(brute - prox.distance <= seg_len * (t[1] - t[0]) + 1e-12)


def test_witness_points_and_normals_are_consistent():
    rng = np.random.default_rng(17)
    n = 2000
    a, b, r0 = _random_segments(rng, n)
    base, top, R = _random_cylinders(rng, n)
    c = rng.uniform(-1, 1, (n, 3))
    for prox in (capsule_cylinder(a, b, r0, base, top, R), capsule_sphere(a, b, r0, c, R)):
        np.testing.assert_allclose(np.linalg.norm(prox.normal, axis=1), 1.0, atol=1e-12)
        sep = prox.distance > 0
        link_to_obstacle = prox.point_obstacle - prox.point_link
        np.testing.assert_allclose(np.linalg.norm(link_to_obstacle[sep], axis=1), prox.distance[sep], atol=1e-9)
        # separated: the normal points from the link towards the obstacle
        assert np.all(np.einsum("ij,ij->i", link_to_obstacle[sep], prox.normal[sep]) > 0)
        axis_point = a + prox.t[:, None] * (b - a)
        np.testing.assert_allclose(prox.point_link, axis_point + r0[:, None] * prox.normal, atol=1e-12)


def test_segment_segment_distance_against_coal():
    rng = np.random.default_rng(18)
    n = 2000
    a, b, _ = _random_segments(rng, n)
    c, e, _ = _random_segments(rng, n)
    e[:200] = c[:200] + (b[:200] - a[:200]) * 0.7  # parallel segments
    b[200:300] = a[200:300]  # a point
    ours, _, _ = segment_segment_distance(a, b, c, e)
    radius = 1e-3
    theirs = [
        _coal_distance(*_coal_capsule(a[i], b[i], radius), *_coal_capsule(c[i], e[i], radius)) + 2 * radius
        for i in range(n)
    ]
    theirs = np.array(theirs)
    sep = theirs > 2 * radius
    np.testing.assert_allclose(ours[sep], theirs[sep], atol=1e-9)


def _paper_points(rng):
    S = np.zeros(3)
    E = rng.uniform(-0.4, 0.4, 3)
    W = E + rng.uniform(-0.4, 0.4, 3)
    return S, E, W


def test_paper_sphere_cases_equal_general_routine():
    rng = np.random.default_rng(19)
    seen = set()
    for _ in range(4000):
        S, E, W = _paper_points(rng)
        O1 = rng.uniform(-0.8, 0.8, 3)
        r, r0 = 0.1, 0.04
        paper = paper_sphere_gaps(S, E, W, O1, r, r0)
        seen.add(paper.case)
        general = capsule_sphere(np.array([S, E]), np.array([E, W]), np.full(2, r0), np.array([O1, O1]), np.full(2, r))
        np.testing.assert_allclose([paper.d_u, paper.d_f], general.distance, atol=1e-12)
        if paper.case == 4 and general.t[0] == 1.0 and general.t[1] == 0.0:
            np.testing.assert_allclose(paper.d_u, np.linalg.norm(O1 - E) - r - r0, atol=1e-12)  # eq. 4
    assert seen == {1, 2, 3, 4}


def test_paper_start_is_case_2_despite_negative_x_e(paper_robot):
    """Errata 1, 2: at the paper's start x_e < 0, yet D1 lies on SE (0 <= t1 <= 1),
    which the test 0 <= x_D1 <= x_e would deny; D2 lies before E on EW (case 2,
    t2 < 0), where d_f = |O1 E| - r - r0, not OW - r.
    """
    from conftest import Q0_SIMULATION

    kin = paper_robot.kinematics(Q0_SIMULATION)
    S, E, W = kin.segment_start[0], kin.segment_end[0], kin.segment_end[1]
    result = paper_sphere_gaps(S, E, W, np.array([-0.23, 0.17, -0.1]), 0.1, 0.04)
    assert E[0] < 0 and result.case == 2
    O1 = np.array([-0.23, 0.17, -0.1])
    assert result.d_f == pytest.approx(np.linalg.norm(O1 - E) - 0.14, abs=1e-12)
    np.testing.assert_allclose([result.d_u, result.d_f], [0.16803 - 0.14, 0.17773 - 0.14], atol=1e-5)


def test_paper_vertical_cylinder_relations_equal_general_routine():
    rng = np.random.default_rng(20)
    n = 4000
    a = rng.uniform(-0.5, 0.5, (n, 3))
    b = a + rng.uniform(-0.6, 0.6, (n, 3))
    O1 = np.column_stack([rng.uniform(-0.5, 0.5, (n, 2)), np.zeros(n)])  # nether surface in oxy (Fig. 2)
    O2 = O1 + np.column_stack([np.zeros((n, 2)), rng.uniform(0.1, 0.8, n)])
    r, r0 = rng.uniform(0.02, 0.2, n), np.full(n, 0.04)
    general = capsule_cylinder(a, b, r0, O1, O2, r)
    lateral = elbow = 0
    for i in range(n):
        paper = paper_vertical_cylinder_gap(a[i], b[i], O1[i], O2[i], r[i], r0[i])
        if paper is not None and paper > 0:
            lateral += 1
            assert paper == pytest.approx(general.distance[i], abs=1e-9)  # eq. 7
        for end, t_end in ((a[i], 0.0), (b[i], 1.0)):
            at_end = paper_elbow_cylinder_gap(end, O1[i], O2[i], r[i], r0[i])
            if at_end is not None and at_end > 0 and general.t[i] == t_end:
                elbow += 1
                assert at_end == pytest.approx(general.distance[i], abs=1e-9)  # eq. 15
    assert lateral > 100 and elbow > 100


def test_invalid_shapes():
    with pytest.raises(ModelError, match="zero axis"):
        Cylinder("c", [0, 0, 0], [0, 0, 0], 0.1)
    with pytest.raises(ModelError, match="radius must be a finite number > 0"):
        Sphere("s", [0, 0, 0], -1.0)
    with pytest.raises(ModelError, match="center must be 3 finite numbers"):
        Sphere("s", [0, 0, np.nan], 1.0)


def test_cylinder_minimiser_is_well_conditioned():
    """An ulp-sized change of the segment moves t* by ulps, not by the 1e-8 to which function
    values alone resolve a smooth minimum (the gradient of the gap is taken at t*, so a noisy t*
    would make it a noisy function of q). Cases at an end point or a kink are included.
    """
    rng = np.random.default_rng(21)
    n = 3000
    a, b, r0 = _random_segments(rng, n)
    base, top, R = _random_cylinders(rng, n)
    t = capsule_cylinder(a, b, r0, base, top, R).t
    nudged = capsule_cylinder(a * (1 + 1e-14 * rng.standard_normal((n, 3))), b, r0, base, top, R).t
    interior = (t > 0) & (t < 1)
    assert interior.sum() > 400  # 582 of the 3000 have their minimiser inside the segment
    assert np.abs(nudged - t).max() < 1e-10
