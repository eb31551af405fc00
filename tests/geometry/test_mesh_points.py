"""Mesh obstacles (a convex hull) against coal's Convex, point clouds against brute force, and their files.

Every gap goes through the compiled routine the steps call
(:func:`geoavoid.geometry.distance.capsule_obstacle`, the registry's
``pair_distance``); the references are independent: coal's GJK/EPA on its own
hull of the same vertices, and numpy's distance to every point of a cloud.
"""

from __future__ import annotations

import struct

import numpy as np
import pytest
from conftest import CONFIGS

from geoavoid.collision.pairs import PairModel
from geoavoid.exceptions import ModelError
from geoavoid.geometry.distance import capsule_obstacle
from geoavoid.geometry.mesh import Mesh, read_mesh_vertices
from geoavoid.geometry.motion import ConstantVelocity
from geoavoid.geometry.points import Points, read_points
from geoavoid.studies.verify import capsule, cloud_gap

ROCK = CONFIGS / "scenes" / "meshes" / "rock.stl"
SHELF = CONFIGS / "scenes" / "clouds" / "shelf.npy"


def _coal_convex(vertices):
    import coal

    vs = coal.StdVec_Vec3s()
    for v in vertices:
        vs.append(np.asarray(v, dtype=float))
    return coal.Convex.convexHull(vs, False, "")


def _coal(shape, a, b, r0):
    """Coal's signed distance, the witness on the hull and the normal from the capsule to the hull."""
    import coal

    req = coal.DistanceRequest()
    req.gjk_tolerance = 1e-13
    req.epa_tolerance = 1e-12
    req.gjk_max_iterations = 1000
    res = coal.DistanceResult()
    coal.distance(*capsule(a, b, r0), shape, coal.Transform3s(), req, res)
    return res.min_distance, np.asarray(res.getNearestPoint2()), np.asarray(res.normal)


@pytest.mark.slow
def test_mesh_gaps_equal_coals_convex_on_10000_random_cases():
    """10,000 capsules against 20 random hulls (8 to 500 vertices, rotated, placed): the gap equals coal's to
    1e-9 m where separated, with the witness on the hull and a normal along coal's; in penetration the depth
    is coal's (EPA) and the normal points the same way."""
    rng = np.random.default_rng(7)
    separated = penetrating = 0
    for trial in range(20):
        V = rng.normal(size=(int(rng.integers(8, 500)), 3)) * rng.uniform(0.03, 0.2, 3)
        R, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        R *= np.sign(np.linalg.det(R))
        mesh = Mesh(f"m{trial}", V, rng.uniform(-0.2, 0.2, 3), R)
        world = mesh.vertices @ R.T + mesh.position
        shape = _coal_convex(world)
        a = mesh.position + rng.normal(size=(500, 3)) * 0.3
        b = a + rng.normal(size=(500, 3)) * 0.15
        r0 = rng.uniform(0.0, 0.05, 500)
        ours = capsule_obstacle(a, b, r0, mesh)
        for k in range(500):
            d, q, n = _coal(shape, a[k], b[k], r0[k])
            if d > 1e-6:
                separated += 1
                assert abs(ours.distance[k] - d) < 1e-9, (trial, k, ours.distance[k], d)
                assert np.linalg.norm(ours.point_obstacle[k] - q) < 1e-4 or abs(  # a face parallel to the axis
                    np.linalg.norm(ours.point_obstacle[k] - ours.point_link[k]) - d) < 1e-9
                assert ours.normal[k] @ n > 1 - 1e-6
            elif d < -1e-6:
                penetrating += 1
                assert abs(ours.distance[k] - d) < 1e-7, (trial, k, ours.distance[k], d)
                assert ours.normal[k] @ n > 1 - 1e-6
    assert separated + penetrating > 9900 and penetrating > 500


def test_mesh_witness_lies_on_the_hull_and_the_gap_is_their_distance():
    """The obstacle's witness is on the hull's surface (no facet plane below it, one at it) and the gap is the
    distance between the two witness points."""
    rng = np.random.default_rng(1)
    mesh = Mesh("rock", read_mesh_vertices(ROCK), [0.3, 0.1, 0.2])
    a = mesh.position + rng.normal(size=(300, 3)) * 0.3
    b = a + rng.normal(size=(300, 3)) * 0.1
    prox = capsule_obstacle(a, b, 0.02, mesh)
    facets = mesh.hull[3 + 3 * int(mesh.hull[0]) :][: 4 * int(mesh.hull[1])].reshape(-1, 4)
    centre = mesh.position + mesh.rotation @ mesh.ball_centre
    sep = prox.distance > 0
    assert sep.sum() > 100
    q = prox.point_obstacle[sep] - centre
    plane = q @ facets[:, :3].T - facets[:, 3]
    np.testing.assert_allclose(plane.max(axis=1), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(prox.point_obstacle - prox.point_link, axis=1)[sep],
                               prox.distance[sep], atol=1e-12)  # fmt: skip


def test_the_triangle_routine_of_gjk_is_compiled_for_integer_indices_alone():
    """The simplex routine calls the triangle routine with indices it computes, never literal ones: a literal
    call compiled a second specialization of it in every run with a mesh or a box (0.4 s of a cold compile)."""
    import numba

    from geoavoid.geometry import convex

    simplex = numba.njit(convex._closest_on_simplex.py_func)  # typed here: its callee is compiled for what it passes
    W, lam = np.random.default_rng(0).normal(size=(4, 3)), np.zeros(4)
    for n in (3, 4):  # a triangle, then a tetrahedron's faces
        simplex(W, n, lam)
    signatures = convex._closest_on_triangle.signatures
    assert signatures and not any(isinstance(t, numba.types.Literal) for sig in signatures for t in sig), signatures


def test_a_mesh_file_round_trips_and_bad_meshes_are_one_line(tmp_path):
    V = read_mesh_vertices(ROCK, 2.0)
    on_ellipsoid = ((V / (2.0 * np.array([0.06, 0.045, 0.05]))) ** 2).sum(axis=1)  # the rock's semi-axes, doubled
    np.testing.assert_allclose(on_ellipsoid, 1.0, atol=1e-6)  # STL's float32
    with pytest.raises(ModelError, match="mesh file .*nowhere.stl' not found"):
        read_mesh_vertices(tmp_path / "nowhere.stl")
    flat = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.0]])
    with pytest.raises(ModelError, match="mesh 'flat': its vertices span no volume"):
        Mesh("flat", flat)
    (tmp_path / "junk.stl").write_text("not a mesh")
    with pytest.raises(ModelError, match="junk.stl"):
        read_mesh_vertices(tmp_path / "junk.stl")


@pytest.mark.slow
def test_cloud_nearest_point_is_the_brute_force_minimum():
    """2,000 capsules against the shelf's 10,000 points: the tree's gap equals numpy's minimum over every point
    to 1e-12 m, also after the cloud moved (the segment goes into the cloud's frame)."""
    pts = np.load(SHELF) + [0.4, 0.0, 0.05]
    rng = np.random.default_rng(3)
    motion = ConstantVelocity(np.array([0.05, -0.1, 0.02]))
    cloud = Points("shelf", pts, 0.005, motion)
    a = rng.uniform([0.2, -0.5, -0.1], [1.0, 0.5, 0.7], size=(2000, 3))
    b = a + rng.normal(size=(2000, 3)) * 0.1
    ours = capsule_obstacle(a, b, 0.03, cloud)
    for k in range(0, 2000, 1):
        assert abs(ours.distance[k] - cloud_gap(a[k], b[k], 0.03, cloud, 0.0)) < 1e-12
    p = ours.point_link - ours.point_obstacle
    np.testing.assert_allclose(np.linalg.norm(p, axis=1)[ours.distance > 0], ours.distance[ours.distance > 0],
                               atol=1e-12)  # fmt: skip


def test_a_moving_cloud_and_mesh_in_the_pair_model_match_their_references(paper_robot):
    """The pair model at t = 2 s moves a cloud's tree and a mesh's hull with their motions: gaps equal the brute
    force and coal's at the moved poses."""
    from geoavoid.studies.verify import coal_gap, obstacle_shape

    robot = paper_robot
    pts = np.random.default_rng(0).uniform(-0.1, 0.1, size=(3000, 3)) + [-0.25, 0.35, 0.05]
    cloud = Points("cloud", pts, 0.004, ConstantVelocity(np.array([-0.1, 0.0, 0.0])))
    mesh = Mesh("rock", read_mesh_vertices(ROCK), [-0.1, 0.3, 0.15], motion=ConstantVelocity(np.array([0, 0.1, 0])))
    pairs = PairModel(robot, [cloud, mesh])
    kin = robot.kinematics(np.full(robot.nv, 0.2))
    got = pairs.evaluate(kin, 2.0)
    for p, name in enumerate(pairs.names):
        n, o = int(pairs.link_index[p]), int(pairs.obstacle_index[p])
        a, b = kin.segment_start[n], kin.segment_end[n]
        if o == 0:
            want = cloud_gap(a, b, robot.link_radii[n], cloud, 2.0)
            assert abs(got.gap[p] - want) < 1e-12, name
        else:
            want = coal_gap(*capsule(a, b, robot.link_radii[n]), *obstacle_shape(mesh, 2.0))
            assert abs(got.gap[p] - want) < 1e-9, name


def test_cloud_and_mesh_gap_gradients_match_finite_differences(paper_robot):
    """Each pair's gradient in q is the central difference of its gap (1e-6 rad) to 1e-6 m/rad, for a cloud and
    a mesh (away from the non-differentiable switches of the nearest point or face)."""
    robot = paper_robot
    pts = np.random.default_rng(0).uniform(-0.1, 0.1, size=(500, 3)) + [-0.25, 0.35, 0.05]
    pairs = PairModel(robot, [Points("cloud", pts, 0.004), Mesh("rock", read_mesh_vertices(ROCK), [-0.1, 0.3, 0.15])])
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(20):
        q = rng.uniform(-1.0, 1.0, robot.nv)
        got = pairs.evaluate(robot.kinematics(q))
        for v in range(robot.nv):
            dq = np.zeros(robot.nv)
            dq[v] = 1e-6
            plus, minus = pairs.evaluate(robot.kinematics(q + dq)).gap, pairs.evaluate(robot.kinematics(q - dq)).gap
            fd = (plus - minus) / 2e-6
            for p in range(pairs.n_pairs):
                if abs(fd[p] - got.gap_gradient[p, v]) > 1e-6:  # a switch between points or faces inside dq
                    second = (plus[p] + minus[p] - 2 * got.gap[p]) / 1e-12
                    assert abs(second) > 1e3, (p, v, fd[p], got.gap_gradient[p, v])
                else:
                    checked += 1
    assert checked > 300


def _write_ply(path, pts, binary):
    header = f"ply\nformat {'binary_little_endian' if binary else 'ascii'} 1.0\nelement vertex {len(pts)}\n"
    header += "property float x\nproperty float y\nproperty float z\nproperty uchar red\nend_header\n"
    if binary:
        body = b"".join(struct.pack("<fffB", *p, 7) for p in pts)
        path.write_bytes(header.encode() + body)
    else:
        path.write_text(header + "".join(f"{p[0]} {p[1]} {p[2]} 7\n" for p in pts))


def _write_pcd(path, pts, binary):
    header = (f"# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {len(pts)}\n"
              f"HEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(pts)}\nDATA {'binary' if binary else 'ascii'}\n")
    if binary:
        path.write_bytes(header.encode() + np.asarray(pts, dtype="<f4").tobytes())
    else:
        path.write_text(header + "".join(f"{p[0]} {p[1]} {p[2]}\n" for p in pts))


@pytest.mark.parametrize("suffix,binary", [(".ply", False), (".ply", True), (".pcd", False), (".pcd", True),
                                           (".npy", True)])  # fmt: skip
def test_point_files_read_back(tmp_path, suffix, binary):
    pts = np.random.default_rng(2).uniform(-1, 1, size=(50, 3)).astype(np.float32).astype(float)
    path = tmp_path / f"cloud{suffix}"
    if suffix == ".ply":
        _write_ply(path, pts, binary)
    elif suffix == ".pcd":
        _write_pcd(path, pts, binary)
    else:
        np.save(path, pts)
    np.testing.assert_allclose(read_points(path), pts, atol=1e-6)


def test_bad_point_files_are_one_line(tmp_path):
    with pytest.raises(ModelError, match="point file .*none.npy' not found"):
        read_points(tmp_path / "none.npy")
    np.save(tmp_path / "flat.npy", np.zeros((5, 2)))
    with pytest.raises(ModelError, match=r"flat.npy': expected N x 3 points; got shape \[5, 2\]"):
        read_points(tmp_path / "flat.npy")
    (tmp_path / "x.xyz").write_text("1 2 3\n")
    with pytest.raises(ModelError, match="unknown format '.xyz'; expected .npy, .ply or .pcd"):
        read_points(tmp_path / "x.xyz")
    (tmp_path / "bad.ply").write_text("hello")
    with pytest.raises(ModelError, match="cannot read points .*bad.ply"):
        read_points(tmp_path / "bad.ply")


def test_mesh_and_cloud_are_drawn_on_the_page_and_in_the_figure(paper_scenario, tmp_path):
    """scene.html holds the rock as a mesh of its hull and the moving cloud as points that move in the animation;
    scene.png shows them (it differs from the same figure without them)."""
    from dataclasses import replace

    import matplotlib.image as mpimg
    from conftest import assert_drawn, page_commands, track

    from geoavoid import MinimumNorm, simulate
    from geoavoid.reports.figures import plot_scene
    from geoavoid.reports.scene_page import KIND_COLORS, MAX_CLOUD_POINTS
    from geoavoid.reports.view import scene_page

    sphere = paper_scenario.obstacles[0]
    pts = np.random.default_rng(0).normal(size=(3000, 3)) * 0.03 + sphere.center
    cloud = Points("cloud", pts, 0.004, ConstantVelocity(np.array([0.0, 0.0, -0.2])))
    rock = Mesh("rock", read_mesh_vertices(ROCK), [-0.45, 0.3, 0.1])
    links = len(paper_scenario.robot.links)
    scenario = replace(paper_scenario, obstacles=(cloud, rock), duration=0.2,
                       potential=replace(paper_scenario.potential, weights=np.ones(2 * links)))  # fmt: skip
    result = simulate(scenario, MinimumNorm("mn"))
    commands, animation = page_commands(scene_page(scenario, [result], max_frames=5))
    objects = {c["path"]: c["object"] for c in commands if c["type"] == "set_object"}
    mesh = objects["/obstacles/mesh/rock"]
    vertices = np.frombuffer(mesh["geometries"][0]["data"]["attributes"]["position"]["array"].data, np.float32)
    assert len(vertices) == 3 * len(rock.hull_vertices) and mesh["materials"][0]["color"] == KIND_COLORS["mesh"]
    points = objects["/obstacles/points/cloud"]
    assert points["object"]["type"] == "Points"
    assert len(points["geometries"][0]["data"]["attributes"]["position"]["array"].data) == 3 * 4 * MAX_CLOUD_POINTS
    moved = track(animation, "/obstacles/points/cloud")
    np.testing.assert_allclose(moved[-1] - moved[0], [0, 0, -0.2 * 0.2], atol=1e-5)
    with_obstacles = plot_scene(scenario, [result], tmp_path / "with.png")
    assert_drawn(with_obstacles)
    bare = replace(scenario, obstacles=(), potential=replace(scenario.potential, weights=np.ones(0)))
    without = plot_scene(bare, [simulate(bare, MinimumNorm("mn"))], tmp_path / "without.png")
    a, b = mpimg.imread(str(with_obstacles))[..., :3], mpimg.imread(str(without))[..., :3]
    assert a.shape == b.shape and np.mean(np.abs(a - b).sum(axis=2) > 0.1) > 0.005


@pytest.mark.slow
def test_a_cloud_and_a_mesh_run_resolve_their_files_and_verify(tmp_path):
    """The run folder's config.resolved.yaml names the cloud's file by its absolute path, so that geoavoid verify
    (coal's Convex for the mesh, brute force for the cloud) works from the folder alone."""
    import yaml

    from geoavoid.cli import main

    data = yaml.safe_load((CONFIGS / "panda_point_cloud.yaml").read_text())
    data["simulation"]["duration"] = 0.05
    data["obstacles"].append({"type": "mesh", "name": "rock", "file": str(ROCK), "position": [0.3, -0.3, 0.4]})
    data["controllers"] = data["controllers"][1:2]
    folder = tmp_path / "cfg"
    folder.mkdir()
    (folder / "scenes").symlink_to(CONFIGS / "scenes")  # the config's relative file, beside it
    config = folder / "cloud.yaml"
    config.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    assert main(["run", str(config), "--out", str(out), "--quiet", "--no-html"]) == 0
    resolved = yaml.safe_load((out / "config.resolved.yaml").read_text())
    assert resolved["obstacles"][0]["file"] == str((folder / "scenes" / "clouds" / "shelf.npy").resolve())
    assert main(["verify", str(out)]) == 0
