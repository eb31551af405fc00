r"""The 3-D page of a run, ``scene.html``: the robot as it looks, played back in meshcat's three.js viewer, offline.

The page is meshcat's viewer (``meshcat`` ships its built three.js client,
``main.min.js``) and the scene as meshcat drawing commands, msgpack-encoded
inside the page: no server, no network. What it holds:

* **the robot as it looks**: the URDF's visual meshes (through Pinocchio's
  visual GeometryModel, each mesh stored once, its pose per frame), under
  ``<controller>/robot``; the collision capsules under
  ``<controller>/capsules``, shown for a robot without visual meshes (D-H)
  and a toggle otherwise (meshcat's *Scene* panel: every object by name,
  with a visibility box);
* every obstacle under ``obstacles/<kind>/<name>``, coloured by kind (the
  legend), a moving one moving; a point cloud as points;
* each task's target (a small sphere at its desired position at the end) and
  its desired path, and each controller's path of that frame;
* the closest pair's segment between its witness points, drawn on top of the
  bodies (no depth test), red in contact, orange within 10 mm, green beyond;
* one camera that frames the whole run, set once (the animation moves
  bodies, never the camera).

Each controller is a group; all but the first start hidden (toggle them in
the *Scene* panel). Poses are sampled at no more than ``max_frames`` frames
(the *Animations* panel plays them in real time), and the page says how many.
A visual mesh above :data:`MAX_MESH_VERTICES` vertices is simplified for the
page by vertex clustering (its vertices merged on a grid, the cell grown
until it fits), so that a page stays at a few MB. Lengths in [m].
"""

from __future__ import annotations

import html as html_lib
import string
from collections.abc import Sequence
from importlib.resources import files
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..geometry import registry
from ..geometry.base import PagePart, rotation_quaternion, y_to
from ..results import SimulationResult, samples_text
from ..scenario import Scenario
from .meshcat_scene import MeshcatScene, import_meshcat, lambert, rounded
from .visual_meshes import element_name, visual_meshes

#: At most this many frames per page (``--html-frames``).
MAX_FRAMES = 500
#: At most this many points of a cloud are drawn.
MAX_CLOUD_POINTS = 2000
#: Colours (0xRRGGBB) of the page: the capsules, the obstacle kinds (the robot's meshes: ROBOT_COLOR).
CAPSULE_COLOR = 0x1F77B4
KIND_COLORS = {"sphere": 0xD62728, "cylinder": 0x9467BD, "capsule": 0x8C564B, "box": 0xE377C2, "plane": 0x7F7F7F,
               "mesh": 0xFF7F0E, "points": 0x17BECF}  # fmt: skip
TARGET_COLOR = 0x2CA02C
PATH_COLORS = (0x1F77B4, 0xFF7F0E, 0x2CA02C, 0x9467BD, 0x8C564B, 0xE377C2)
GAP_COLORS = {"contact": 0xD62728, "within_10mm": 0xFF7F0E, "clear": 0x2CA02C}


def frame_indices(n_samples: int, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """At most ``max_frames`` sample indices, evenly spread, first and last included."""
    if n_samples <= max_frames:
        return np.arange(n_samples)
    return np.unique(np.linspace(0, n_samples - 1, max_frames).round().astype(int))


def _quaternion(R: np.ndarray) -> list[float]:
    """Three.js's (x, y, z, w) of a rotation matrix."""
    return list(rotation_quaternion(R))


def _y_quaternion(u: np.ndarray) -> list[float]:
    """Three.js's (x, y, z, w) of the shortest rotation taking its cylinder axis y to the unit vector ``u``."""
    return list(y_to(u))


def _add_part(scene: MeshcatScene, path: str, part: PagePart, color: int) -> None:
    """One :class:`~geoavoid.geometry.base.PagePart` as meshcat geometry at ``path``."""
    import meshcat.geometry as g

    mat = lambert(color, part.opacity)
    if part.kind == "sphere":
        scene.add(path, g.Sphere(part.size[0]), mat)
    elif part.kind == "cylinder":
        scene.add(path, g.Cylinder(part.size[0], part.size[1]), mat)
    elif part.kind == "box":
        scene.add(path, g.Box(list(part.size)), mat)
    elif part.kind == "mesh":
        scene.add(path, g.TriangularMeshGeometry(part.size[0], part.size[1]), mat)
    elif part.kind == "points":
        pts = part.size[0]
        if len(pts) > MAX_CLOUD_POINTS:
            pts = pts[np.linspace(0, len(pts) - 1, MAX_CLOUD_POINTS).astype(int)]
        # meshcat's PointsMaterial colours each point by the geometry's vertex colours (vertexColors) times the
        # material's colour: without them every point is black. So the material is white and each point gets
        # the kind's colour.
        material = g.PointsMaterial(size=part.size[1], color=0xFFFFFF)
        rgb = np.array([(color >> shift) & 0xFF for shift in (16, 8, 0)], dtype=np.float32) / 255.0
        shade = np.repeat(rgb[:, None], len(pts), axis=1)
        scene.add_object(path, g.Points(g.PointsGeometry(np.asarray(pts, dtype=np.float32).T, shade), material))
    else:
        raise ValueError(f"the scene page cannot draw a part of kind {part.kind!r} ({path})")


def _obstacle_objects(scene: MeshcatScene, scenario: Scenario, drawn: Sequence[int]) -> list[tuple[int, str]]:
    """The obstacles ``drawn``, each once (moving ones are keyed later); returns (index, path) of the moving ones."""
    pairs, moving = scenario.pairs, []
    params = pairs.base_params
    for o in drawn:
        ob = scenario.obstacles[o]
        path = f"obstacles/{ob.kind}/{ob.name}"
        color, prm = KIND_COLORS.get(ob.kind, 0x7F7F7F), params[o]
        parts = registry.shape(ob.kind).page_parts(prm, pairs.shape_data[0])  # each shape says how it looks
        if len(parts) == 1 and not parts[0].name:  # one part: the shape's own node
            _add_part(scene, path, parts[0], color)
            scene.pose(path, prm[0:3] + parts[0].position, parts[0].quaternion)
        else:
            for part in parts:
                _add_part(scene, f"{path}/{part.name}", part, color)
                scene.pose(f"{path}/{part.name}", part.position, part.quaternion)
            scene.pose(path, prm[0:3])
        if o in pairs.moving:
            moving.append((o, path))
    return moving


def _frame_positions(robot: object, q: np.ndarray, frame: str) -> np.ndarray:
    """The positions [m] of ``frame`` at the configurations ``q`` (k, nq)."""
    model = robot.model  # type: ignore[attr-defined]
    data = model.createData()
    fid = model.getFrameId(frame)
    out = np.empty((len(q), 3))
    for k, qk in enumerate(q):
        pin.framesForwardKinematics(model, data, qk)
        out[k] = data.oMf[fid].translation
    return out


def _tracked_frames(scenario: Scenario) -> list[tuple[str, str, object]]:
    """(task name, frame, desired-position function of (t, start)) of each task with a desired point."""
    out = []
    if scenario.stack is not None:
        for task in scenario.stack.tasks:
            trajectory = getattr(task, "trajectory", None)
            frame = getattr(task, "frame", None)
            if trajectory is not None and isinstance(frame, str):
                out.append((task.name, frame, trajectory.position))
    elif scenario.task is not None and scenario.robot.end_effector:
        task = scenario.task
        R0 = np.eye(3)
        out.append(("task", scenario.robot.end_effector, lambda t, p0: task.desired_pose(t, p0, R0)[0]))
    return out


def _bounds(points: list[np.ndarray]) -> tuple[np.ndarray, float]:
    """The centre [m] and radius [m] of the box around every point given."""
    allp = np.vstack([p.reshape(-1, 3) for p in points if len(p)])
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    return 0.5 * (lo + hi), max(float(np.linalg.norm(hi - lo)) / 2.0, 0.2)


def scene_page(scenario: Scenario, results: Sequence[SimulationResult], max_frames: int = MAX_FRAMES,
               label: str = "") -> str:  # fmt: skip
    """The HTML of the page (meshcat's viewer and the scene inside: it opens offline).

    ``label``: what the page shows beyond the scenario's name, after it in the title (a sweep row's values).
    """
    import_meshcat()
    import meshcat.geometry as g

    results = [r for r in results if len(r.t)]
    robot, pairs = scenario.robot, scenario.pairs
    scene = MeshcatScene()
    n_samples = max((len(r.t) for r in results), default=0)
    indices = frame_indices(n_samples, max_frames)
    fps = 1.0 / scenario.dt
    visuals = visual_meshes(robot)
    from ..results import closest_obstacles

    drawn = closest_obstacles(pairs.obstacle_index, results) if results else list(range(len(scenario.obstacles)))
    moving = _obstacle_objects(scene, scenario, drawn)
    extents: list[np.ndarray] = [pairs.base_params[o, 0:3][None] for o in drawn
                                 if scenario.obstacles[o].kind in ("sphere", "box", "mesh")]  # fmt: skip
    tracked = _tracked_frames(scenario)
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.asarray(scenario.q0))
    # What rides on each joint: the visual meshes, and the capsules whose two ends move with that joint, at fixed
    # placements in its frame; the page animates one pose per joint, and the capsules spanning two joints apiece.
    joint_of = {fid: model.frames[fid].parentJoint for fid in range(model.nframes)}
    ends = [(robot.frame_id(lk.frame_start), robot.frame_id(lk.frame_end)) for lk in robot.links]
    rigid = [joint_of[i] == joint_of[j] for i, j in ends]
    carried = sorted({joint_of[fid] for _, fid, *_ in visuals}
                     | {joint_of[i] for (i, _), r in zip(ends, rigid, strict=True) if r})  # fmt: skip
    carried = [j for j in carried if j > 0]  # the universe does not move
    kin0 = robot.kinematics(np.asarray(scenario.q0))
    local_ends = {}  # a rigid capsule's ends in its joint's frame [m]
    for n, (i, _) in enumerate(ends):
        if rigid[n]:
            inverse = data.oMi[joint_of[i]].inverse() if joint_of[i] > 0 else pin.SE3.Identity()
            local_ends[n] = inverse.act(kin0.segment_start[n]), inverse.act(kin0.segment_end[n])
    scene.fps = fps
    scene.frames = [int(k) for k in indices]
    for c, res in enumerate(results):
        group = f"run/{element_name(res.controller)}"
        q = np.asarray(res.q)
        kq = np.minimum(indices, len(res.t) - 1)

        def node(joint: int, group: str = group) -> str:
            return f"{group}/joints/{element_name(model.names[joint])}" if joint > 0 else f"{group}/joints/world"

        for name, fid, V, F, M, color in visuals:  # each mesh at its fixed placement in its joint's frame
            path = f"{node(joint_of[fid])}/{name}"
            if c == 0:
                scene.add(path, g.TriangularMeshGeometry(V, F), lambert(color))
            else:  # stored once: the page clones the first controller's mesh (sharing its geometry)
                first = f"run/{element_name(results[0].controller)}/joints/{path.split('/joints/', 1)[1]}"
                scene.clones.append((first, path))
            local = model.frames[fid].placement.homogeneous @ M
            scene.pose(path, local[:3, 3], _quaternion(local[:3, :3]))
        floating = []
        for n, (name, link) in enumerate(zip(robot.link_names, robot.links, strict=True)):
            mat = lambert(CAPSULE_COLOR, 0.5 if visuals else 0.85)
            joint = joint_of[ends[n][0]]
            if rigid[n]:  # fixed in its joint's frame: placed once
                a, b = local_ends[n]
                base = f"{node(joint)}/capsule_{name}"
            else:
                a, b = kin0.segment_start[n], kin0.segment_end[n]
                base = f"{group}/capsules/{name}"
                floating.append(n)
            scene.add(f"{base}/body", g.Cylinder(1.0, link.radius), mat)
            scene.add(f"{base}/start", g.Sphere(link.radius), mat)
            scene.add(f"{base}/end", g.Sphere(link.radius), mat)
            for part, pos, quat_p, scale in _capsule_parts(a, b):
                scene.pose(f"{base}/{part}", pos, quat_p, scale)
            if visuals:
                scene.visible(base, False)
        for state, color in GAP_COLORS.items():
            scene.add(f"{group}/closest/{state}", g.Cylinder(1.0, 0.003), lambert(color, 1.0, depthTest=False))
        for i_frame, k in enumerate(kq):
            qk = q[k]
            t = float(res.t[k])
            pin.forwardKinematics(model, data, qk)
            for joint in carried:
                M = data.oMi[joint]
                scene.key(node(joint), M.translation, _quaternion(M.rotation))
                if i_frame == 0:
                    scene.pose(node(joint), M.translation, _quaternion(M.rotation))
            kin = robot.kinematics(qk)
            extents.append(kin.points)
            for n in floating:
                for part, pos, quat_p, scale in _capsule_parts(kin.segment_start[n], kin.segment_end[n]):
                    scene.key(f"{group}/capsules/{robot.link_names[n]}/{part}", pos, quat_p, scale)
                    if i_frame == 0:
                        scene.pose(f"{group}/capsules/{robot.link_names[n]}/{part}", pos, quat_p, scale)
            if pairs.n_pairs:
                prox = pairs.evaluate(kin, t, gradients=False)
                j = int(np.argmin(prox.gap))
                a, b = prox.gap_proximity.point_link[j], prox.gap_proximity.point_obstacle[j]
                gap = float(prox.gap[j])
                state = "contact" if gap < 0 else ("within_10mm" if gap < 0.01 else "clear")
                length = float(np.linalg.norm(b - a))
                quat = _y_quaternion((b - a) / length) if length > 1e-12 else [0.0, 0.0, 0.0, 1.0]
                for s_name in GAP_COLORS:
                    size = [1.0, max(length, 1e-6), 1.0] if s_name == state else [0.0, 0.0, 0.0]
                    scene.key(f"{group}/closest/{s_name}", 0.5 * (a + b), quat, size)
                    if i_frame == 0:
                        scene.pose(f"{group}/closest/{s_name}", 0.5 * (a + b), quat, size)
        if visuals and floating:
            scene.visible(f"{group}/capsules", False)
        # each tracked frame's path in this run, and (once) its desired path and target
        for i, (task_name, frame, desired) in enumerate(tracked):
            trace = _frame_positions(robot, q[kq], frame)
            color = PATH_COLORS[i % len(PATH_COLORS)]
            scene.add_object(f"{group}/paths/{task_name}",
                             g.Line(g.PointsGeometry(np.round(trace, 5).T.astype(np.float32)),
                                    g.LineBasicMaterial(color=color)))  # fmt: skip
            if c == 0:
                p0 = _frame_positions(robot, q[:1], frame)[0]
                want = np.array([desired(float(res.t[k]), p0) for k in kq])
                line = g.PointsGeometry(np.round(want, 5).T.astype(np.float32))
                scene.add_object(f"targets/{task_name}/path", g.Line(line, g.LineBasicMaterial(color=TARGET_COLOR)))
                scene.add(f"targets/{task_name}/end", g.Sphere(0.012), lambert(TARGET_COLOR))
                scene.pose(f"targets/{task_name}/end", want[-1])
                extents.append(want)
        if c > 0:
            scene.visible(group, False)
    if results:
        for o, path in moving:
            for k in np.minimum(indices, len(results[0].t) - 1):
                params, _ = pairs.params_at(float(results[0].t[k]))
                scene.key(path, params[o, 0:3])  # the anchor moves; the parts sit relative to it
    centre, radius = _bounds(extents) if extents else (np.zeros(3), 1.0)
    duration = float(results[0].t[indices[-1]] - results[0].t[0]) if results else 0.0
    note = ""
    if len(drawn) < len(scenario.obstacles):
        note = f"; the {len(drawn)} closest of {len(scenario.obstacles)} obstacles drawn"
    return _html(scenario, results, scene, indices, n_samples, bool(visuals), _camera(centre, radius), duration, note,
                 label)  # fmt: skip


def _capsule_parts(a: np.ndarray, b: np.ndarray) -> list[tuple[str, np.ndarray, list | None, list | None]]:
    """The poses of a capsule's three parts from its ends: the cylinder (y along a-b, scaled), the two caps."""
    length = float(np.linalg.norm(b - a))
    quat = _y_quaternion((b - a) / length) if length > 1e-12 else [0.0, 0.0, 0.0, 1.0]
    body = ("body", 0.5 * (a + b), quat, [1.0, max(length, 1e-9), 1.0])
    return [body, ("start", a, None, None), ("end", b, None, None)]


def _camera(centre: np.ndarray, radius: float) -> tuple[list[float], list[float]]:
    """Eye and target of the one camera, in three.js's y-up world: 3 radii from the run's centre, front right above."""
    direction = np.array([1.0, -0.8, 0.55])
    eye = centre + 3.0 * radius * direction / np.linalg.norm(direction)
    to_three = (lambda p: rounded([p[0], p[2], -p[1]]))  # noqa: E731 - z-up (x, y, z) -> (x, z, -y)
    return to_three(eye), to_three(centre)


def _legend(scenario: Scenario, results: Sequence[SimulationResult], visuals: bool) -> str:
    kinds = sorted({ob.kind for ob in scenario.obstacles})
    rows = [(f"#{KIND_COLORS.get(k, 0x7F7F7F):06x}", f"{k}: " + ", ".join(
        ob.name for ob in scenario.obstacles if ob.kind == k)[:80]) for k in kinds]  # fmt: skip
    rows.append((f"#{CAPSULE_COLOR:06x}", "link capsules" + (" (hidden: toggle run/&lt;controller&gt;/capsules)"
                                                              if visuals else "")))  # fmt: skip
    rows += [(f"#{TARGET_COLOR:06x}", "targets and desired paths")]
    rows += [(f"#{c:06x}", f"closest pair: {s.replace('_', ' ')}") for s, c in GAP_COLORS.items()]
    items = "".join(f'<div><span style="background:{c}"></span>{html_lib.escape(t) if "&lt;" not in t else t}</div>'
                    for c, t in rows)  # fmt: skip
    return items


def _html(scenario: Scenario, results: Sequence[SimulationResult], scene: MeshcatScene, indices: np.ndarray,
          n_samples: int, visuals: bool, camera: tuple[list[float], list[float]], duration: float,
          obstacles_note: str, label: str) -> str:  # fmt: skip
    import meshcat.geometry  # its folder holds the viewer (meshcat's own __init__ is not needed: meshcat_scene.py)

    js = (Path(meshcat.geometry.__file__).parent / "viewer" / "dist" / "main.min.js").read_text()
    subsampled = len(indices) < n_samples
    ratio = n_samples / max(len(indices), 1)
    left = n_samples - len(indices)
    how = f"about one sample in {ratio:.0f}" if ratio >= 2 else f"{samples_text(left)} left out"
    note = f"{len(indices)} frames of {n_samples} samples (subsampled: {how})" if subsampled else ""
    note = note or (f"all {n_samples} samples" if n_samples else "no run: the obstacles alone")
    names = [r.controller for r in results]
    shown = f"shown: {names[0]}" + (f"; hidden: {', '.join(names[1:])} (toggle run/&lt;name&gt; in the Scene panel)"
                                     if len(names) > 1 else "") if names else "no samples"  # fmt: skip
    encoded, animation = scene.encoded()
    commands = ",\n".join(f'"{c}"' for c in encoded)
    import json

    clones = json.dumps(scene.clones)
    eye, target = camera
    title = html_lib.escape(f"{scenario.name}{f' ({label})' if label else ''}: {note}{obstacles_note}")
    robot_note = "the robot as its URDF draws it" if visuals else "the robot's link capsules"
    return string.Template((files("geoavoid") / "data" / "scene_page.html").read_text()).substitute(
        name=html_lib.escape(scenario.name),
        title=title,
        robot_note=robot_note,
        shown=shown,
        legend=_legend(scenario, results, visuals),
        duration=f"{duration:.6f}",
        dt=f"{scenario.dt:.6f}",
        viewer_js=js,
        commands=commands,
        clones=clones,
        animation=animation,
        eye0=eye[0],
        eye1=eye[1],
        eye2=eye[2],
        target0=target[0],
        target1=target[1],
        target2=target[2],
    )

