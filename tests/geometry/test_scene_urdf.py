"""Obstacles from a scene URDF: every primitive collision element at its pose, checked against coal on the URDF's
own geometry (Pinocchio's collision model, not geoavoid's conversion); the config's keys, names and messages."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import CONFIGS, ROOT

from geoavoid.cli import main
from geoavoid.config import input_files, load_config, load_scenario, load_warnings, resolved_config
from geoavoid.exceptions import ConfigError
from geoavoid.geometry.scene_urdf import obstacles_from_urdf
from geoavoid.studies.verify import capsule, coal_gap

TABLE = CONFIGS / "scenes" / "table.urdf"


def test_every_element_is_where_coal_puts_the_urdfs_own_geometry():
    """Random capsules against the table placed at a rotated pose: our gaps equal coal's on the shapes and
    placements Pinocchio reads from the URDF, to 1e-9 m where separated."""
    import coal

    R = pin.rpy.rpyToMatrix(0.1, -0.2, 0.7)
    p = np.array([0.4, -0.1, 0.05])
    obstacles, skipped = obstacles_from_urdf(TABLE, p, R)
    assert skipped == {} and sorted(o.name for o in obstacles) == ["lamp_0", "lamp_1", "legs_0", "legs_1",
                                                                   "legs_2", "legs_3", "rock", "top"]  # fmt: skip
    assert next(o for o in obstacles if o.name == "rock").kind == "mesh"  # coal below: its triangles, not a hull
    model = pin.buildModelFromUrdf(str(TABLE))
    geometry = pin.buildGeomFromUrdf(model, str(TABLE), pin.COLLISION, package_dirs=[str(TABLE.parent)])
    data, gdata = model.createData(), geometry.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    pin.updateGeometryPlacements(model, data, geometry, gdata)
    root = pin.SE3(R, p)
    truth = [(obj.geometry, coal.Transform3s((root * M).rotation, (root * M).translation))
             for obj, M in zip(geometry.geometryObjects, gdata.oMg, strict=True)]  # fmt: skip
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(200):
        a = p + rng.uniform([-0.6, -0.7, -0.1], [0.6, 0.7, 1.0])
        b = a + rng.normal(size=3) * 0.15
        r0 = float(rng.uniform(0.01, 0.06))
        ours = _gaps(obstacles, a, b, r0)
        for k, (shape, tf) in enumerate(truth):
            expected = coal_gap(*capsule(a, b, r0), shape, tf)
            if expected > 1e-6:
                assert abs(ours[k] - expected) < 1e-9, (k, ours[k], expected)
                checked += 1
            else:
                assert ours[k] < 1e-6
    assert checked > 1000


def _gaps(obstacles, a, b, r0):
    """Our gap of capsule (a, b, r0) to each obstacle, through the same compiled routines the steps call."""
    from geoavoid.geometry import registry
    from geoavoid.geometry.registry import pair_distance, shape_data

    data, rows = shape_data(obstacles)
    out = []
    for ob, row in zip(obstacles, rows, strict=True):
        prm = tuple(float(v) for v in row)
        out.append(pair_distance(registry.code(ob.kind), tuple(a), tuple(b), r0, prm, data)[2])
    return out


@pytest.mark.slow
def test_the_shipped_config_reads_the_scene_and_runs(tmp_path):
    path = CONFIGS / "panda_table_scene.yaml"
    scenario = load_scenario(path)
    names = {ob.name for ob in scenario.obstacles}
    assert names == {"top", "legs_0", "legs_1", "legs_2", "legs_3", "lamp_0", "lamp_1", "rock"}
    top = next(ob for ob in scenario.obstacles if ob.name == "top")
    np.testing.assert_allclose(top.center, [0.55, 0.0, 0.38], atol=1e-12)  # position [m] added to the URDF's
    cfg = load_config(path)
    read = [f.resolve() for f in input_files(cfg, path)]
    assert TABLE.resolve() in read and (TABLE.parent / "meshes" / "rock.stl").resolve() in read  # a resume keys on them
    assert resolved_config(cfg, path)["obstacles_from"][0]["urdf"] == str(TABLE.resolve())
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet", "--no-html"]) == 0


def _config(tmp_path, scene, extra_obstacles=()):
    data = yaml.safe_load((CONFIGS / "panda_table_scene.yaml").read_text())
    data["obstacles_from"] = [{"urdf": str(scene), "position": [550, 0, 0]}]
    data["units"] = "mm"
    for lk in data["robot"]["links"]:
        lk["radius"] = lk["radius"] * 1000
        for end in ("start", "end"):
            if isinstance(lk[end], dict):
                lk[end]["offset"] = [v * 1000 for v in lk[end]["offset"]]
    data["obstacles"] = list(extra_obstacles)
    data["potential"] = {"kp": 4e-4, "threshold": 80}
    data["controllers"] = [{"name": "mn", "mode": "minimum_norm"}]
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_units_names_meshes_and_missing_files_are_each_one_line(tmp_path):
    """A millimetre config places the scene in mm; a mesh element becomes a mesh obstacle (a flat one is one line
    naming it); a name clash and a missing file name their key."""
    scenario = load_scenario(_config(tmp_path, TABLE))
    top = next(ob for ob in scenario.obstacles if ob.name == "top")
    np.testing.assert_allclose(top.center, [0.55, 0.0, 0.38], atol=1e-12)  # 550 mm, the URDF in metres
    with_mesh = tmp_path / "with_mesh.urdf"
    (tmp_path / "meshes").mkdir()
    rock = (ROOT / "configs" / "scenes" / "meshes" / "rock.stl").read_bytes()
    (tmp_path / "meshes" / "rock.stl").write_bytes(rock)  # the table's own mesh, beside the copy
    with_mesh.write_text(TABLE.read_text().replace('<link name="floor_origin"/>', '<link name="floor_origin"/>\n'
                         '  <link name="vase"><collision><geometry><mesh filename="vase.stl"/></geometry></collision>'
                         '</link>\n  <joint name="vase_fixed" type="fixed"><parent link="floor_origin"/>'
                         '<child link="vase"/></joint>'))  # fmt: skip
    (tmp_path / "vase.stl").write_text("solid vase\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.1 0 0\n"
                                       "vertex 0 0.1 0\nendloop\nendfacet\nendsolid vase\n")  # fmt: skip
    path = _config(tmp_path, with_mesh)
    with pytest.raises(ConfigError, match=r"obstacles_from\[0\]: .*element 'vase': .*at least 4 finite vertices"):
        load_scenario(path)
    solid = tmp_path / "vase.stl"
    solid.write_bytes(rock)
    scenario = load_scenario(path)
    vase = next(ob for ob in scenario.obstacles if ob.name == "vase")
    assert vase.kind == "mesh" and len(vase.hull_vertices) == 500
    assert not [w for w in load_warnings(load_config(path), scenario, path) if "obstacles_from" in w]
    clash = _config(tmp_path, TABLE, [{"type": "sphere", "name": "top", "center": [0, 0, 0], "radius": 10}])
    with pytest.raises(ConfigError, match=r"obstacles_from\[0\]\.urdf: its element 'top' has the name of another"):
        load_scenario(clash)
    missing = _config(tmp_path, tmp_path / "nowhere.urdf")
    with pytest.raises(ConfigError, match=r"obstacles_from\[0\]\.urdf: file .*nowhere.urdf' not found"):
        load_scenario(missing)
