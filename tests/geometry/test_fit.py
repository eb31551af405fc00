"""Capsules fitted to collision meshes: every vertex inside, near the least volume, and configs that run on them."""

from __future__ import annotations

import io
import json

import numpy as np
import pinocchio as pin
import pytest
from conftest import CONFIGS, portable
from ruamel.yaml import YAML

from geoavoid.cli import main
from geoavoid.config import build_scenario, load_config
from geoavoid.geometry.fit import distance_to_capsule, enclosing_circle, fit_capsule, fit_capsules


def test_enclosing_circle_is_the_smallest():
    rng = np.random.default_rng(0)
    xy = rng.normal(size=(400, 2))
    centre, r = enclosing_circle(xy)
    d = np.linalg.norm(xy - centre, axis=1)
    assert d.max() <= r + 1e-12
    assert np.sum(d > r - 1e-9) >= 2  # it touches at least two points: no smaller circle has that centre
    shrunk = [np.linalg.norm(xy - (centre + 1e-3 * np.array([np.cos(a), np.sin(a)])), axis=1).max() for a in
              np.linspace(0, 2 * np.pi, 16, endpoint=False)]  # fmt: skip
    assert min(shrunk) >= r - 1e-12  # moving the centre never lowers the radius


def _capsule_surface(rng, a, b, r, n):
    u = (b - a) / np.linalg.norm(b - a)
    x = np.cross(u, [1.0, 0, 0])
    x /= np.linalg.norm(x)
    y = np.cross(u, x)
    s = rng.uniform(0, 1, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    side = a + s[:, None] * (b - a) + r * (np.cos(phi)[:, None] * x + np.sin(phi)[:, None] * y)
    caps = rng.normal(size=(n, 3))
    caps = r * caps / np.linalg.norm(caps, axis=1, keepdims=True)
    caps += np.where((caps @ u)[:, None] > 0, b, a)
    return np.vstack([side, caps])


def test_a_capsule_is_fitted_back_to_itself():
    """Points on a known capsule's surface: the fit contains them all and has about its volume (at most 2 % more)."""
    rng = np.random.default_rng(1)
    a, b, r = np.array([0.1, -0.2, 0.3]), np.array([0.3, 0.1, 0.2]), 0.05
    points = _capsule_surface(rng, a, b, r, 3000)
    cap = fit_capsule(points)
    assert distance_to_capsule(points, cap).max() <= 0.0

    def volume(c):
        return np.pi * c.radius**2 * np.linalg.norm(c.end - c.start) + 4 / 3 * np.pi * c.radius**3

    true = np.pi * r**2 * np.linalg.norm(b - a) + 4 / 3 * np.pi * r**3
    assert volume(cap) <= 1.02 * true
    assert cap.radius == pytest.approx(r, rel=0.02)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_every_point_is_inside_one_of_k_capsules(k):
    rng = np.random.default_rng(k)
    for _ in range(20):
        points = rng.normal(size=(int(rng.integers(5, 400)), 3)) * rng.uniform(0.01, 0.3, 3)
        caps = fit_capsules(points, k)
        inside = np.min([distance_to_capsule(points, c) for c in caps], axis=0)
        assert inside.max() <= 0.0 and len(caps) <= k


def test_a_single_point_and_a_flat_set():
    assert fit_capsule(np.array([[0.1, 0.2, 0.3]])).radius == pytest.approx(0.0, abs=1e-8)
    flat = np.random.default_rng(3).uniform(-1, 1, (50, 3)) * [0.2, 0.1, 0.0]
    assert distance_to_capsule(flat, fit_capsule(flat)).max() <= 0.0
    with pytest.raises(ValueError, match="cannot fit a capsule to 0 points"):
        fit_capsule(np.zeros((0, 3)))


@pytest.mark.parametrize("config", ["xarm7_meshes", "ur5_meshes"])
def test_every_vertex_of_every_collision_mesh_is_inside_its_links_capsules(config):
    """Independent of the fitting code: Pinocchio places each collision mesh at q0; every vertex is inside one of
    the fitted capsules of its URDF link, placed by the robot's own kinematics.
    """
    path = CONFIGS / f"{config}.yaml"
    scenario = build_scenario(load_config(path), path)
    robot = scenario.robot
    from geoavoid.config import resolve_urdf

    urdf = resolve_urdf(load_config(path).robot.urdf.path, path)
    model = pin.buildModelFromUrdf(str(urdf))
    geometry = pin.buildGeomFromUrdf(model, str(urdf), pin.COLLISION,
                                     package_dirs=[str(urdf.parent), *map(str, urdf.parents)])  # fmt: skip
    data, gdata = model.createData(), geometry.createData()
    q = np.asarray(scenario.q0)  # no locked joints: the same configuration vector
    pin.framesForwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, geometry, gdata, q)
    kin = robot.kinematics(q)
    by_body: dict[str, list[int]] = {}
    for n, lk in enumerate(robot.links):
        by_body.setdefault(lk.body, []).append(n)
    checked = 0
    for g, obj in enumerate(geometry.geometryObjects):
        shape = obj.geometry
        if hasattr(shape, "vertices"):
            local = np.asarray(shape.vertices())
        elif hasattr(shape, "halfSide"):  # a box: its corners
            local = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * shape.halfSide
        else:
            continue
        body = model.frames[obj.parentFrame].name
        placement = gdata.oMg[g]
        world = local @ placement.rotation.T + placement.translation
        from geoavoid.geometry.fit import FittedCapsule

        caps = [FittedCapsule(kin.segment_start[n], kin.segment_end[n], robot.link_radii[n]) for n in by_body[body]]
        assert np.min([distance_to_capsule(world, c) for c in caps], axis=0).max() <= 1e-9, obj.name
        checked += len(world)
    assert checked > 2_000


def test_a_mesh_only_urdf_without_fit_is_one_line(tmp_path, capsys):
    data = YAML(typ="safe", pure=True).load((CONFIGS / "xarm7_meshes.yaml").read_text())
    data["robot"]["links"] = [{"from_urdf_collision": True}]
    buffer = io.StringIO()
    YAML(typ="safe", pure=True).dump(data, buffer)
    config = tmp_path / "c.yaml"
    config.write_text(buffer.getvalue())
    assert main(["run", str(config), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "robot.links[0]: from_urdf_collision found no capsule, cylinder or sphere " \
        "(8 mesh geometries); add fit: capsule" in err, err
    assert "Traceback" not in err


@pytest.mark.slow
def test_links_prints_a_block_that_gives_the_same_capsules(tmp_path, capsys):
    assert main(["links", str(CONFIGS / "xarm7_meshes.yaml")]) == 0
    block = capsys.readouterr().out
    data = portable(YAML(typ="safe", pure=True).load((CONFIGS / "xarm7_meshes.yaml").read_text()))
    data["robot"]["links"] = YAML(typ="safe", pure=True).load(block)["links"]
    buffer = io.StringIO()
    YAML(typ="safe", pure=True).dump(data, buffer)
    config = tmp_path / "kept.yaml"
    config.write_text(buffer.getvalue())
    fitted = build_scenario(load_config(CONFIGS / "xarm7_meshes.yaml"), CONFIGS / "xarm7_meshes.yaml")
    kept = build_scenario(load_config(config), config)
    a, b = fitted.robot.kinematics(fitted.q0), kept.robot.kinematics(kept.q0)
    np.testing.assert_allclose(a.segment_start, b.segment_start, atol=1e-8)
    np.testing.assert_allclose(a.segment_end, b.segment_end, atol=1e-8)
    np.testing.assert_allclose(fitted.robot.link_radii, kept.robot.link_radii, atol=1e-8)
    assert kept.self_pairs == fitted.self_pairs


@pytest.mark.slow
def test_the_fitted_links_are_in_the_summary(tmp_path):
    assert main(["run", str(CONFIGS / "xarm7_meshes.yaml"), "--out", str(tmp_path), "--quiet", "--no-html"]) == 0
    links = json.loads((tmp_path / "summary.json").read_text())["links"]
    assert [lk["name"] for lk in links] == ["link_base_fit"] + [f"link{i}_fit" for i in range(1, 8)]
    assert all(lk["radius"] > 0 and lk["body"] for lk in links)
