r"""The 3-D page of a run: ``scene.html``, self-contained, animated, with a time slider and a play button.

Written with plotly (maintained, writes one HTML file with its JavaScript
inside, so the page opens offline; WebGL 3-D, animation frames and sliders
built in). One 3-D panel per controller: the link capsules with their radii,
every obstacle at its pose of the moment (moving ones move), and the witness
segment of the closest pair, coloured by its gap (red in contact, orange
within 10 mm, green beyond). Long runs are subsampled to at most
``max_frames`` frames, and the page says so. Lengths in the page are in [mm].
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .files import write_text
from .results import SimulationResult
from .scenario import Scenario

#: Colours of the page (the robot's is what the browser test looks for).
LINK_COLOR = "#1f77b4"
OBSTACLE_COLOR = "#d62728"
MAX_FRAMES = 500


def _sphere_mesh(c: np.ndarray, r: float, n: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and triangles (T, 3) of a sphere."""
    u, v = np.meshgrid(np.linspace(0, 2 * math.pi, 2 * n, endpoint=False), np.linspace(0, math.pi, n))
    pts = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1).reshape(-1, 3) * r + c
    return pts, _grid_triangles(n, 2 * n, wrap=True)


@functools.cache
def _grid_triangles(rows: int, cols: int, wrap: bool) -> np.ndarray:
    """Triangles of a rows x cols vertex grid (cached: the same few grids recur in every frame; not to be written)."""
    tris = []
    for i in range(rows - 1):
        for j in range(cols if wrap else cols - 1):
            a, b = i * cols + j, i * cols + (j + 1) % cols
            c, d = a + cols, b + cols
            tris += [(a, b, d), (a, d, c)]
    return np.array(tris, dtype=int)


def _cross(u: np.ndarray, v: Sequence[float] | np.ndarray) -> np.ndarray:
    return np.array([u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]])


def _frame(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e1 = _cross(axis, (1.0, 0.0, 0.0) if abs(axis[0]) < 0.9 else (0.0, 1.0, 0.0))
    e1 /= math.sqrt(float(e1 @ e1))
    return e1, _cross(axis, e1)


@functools.cache
def _capsule_template(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A capsule's vertices in its own frame, n around each ring (cached: one template per n).

    Per vertex: which end (0: a, 1: b), and the axial and two radial
    coordinates per unit radius; the hemisphere at a from its pole to the
    equator, then b's from the equator to its pole.
    """
    phi = np.linspace(0, 2 * math.pi, n, endpoint=False)
    ends, along, c1, c2 = [], [], [], []
    for end, thetas in ((0, [math.pi / 2 * (1 - k / (n // 2)) for k in range(n // 2 + 1)]),
                        (1, [math.pi / 2 * k / (n // 2) for k in range(n // 2 + 1)])):  # fmt: skip
        for th in thetas:
            ends += [end] * n
            along += [(-1.0 if end == 0 else 1.0) * math.sin(th)] * n
            c1 += list(math.cos(th) * np.cos(phi))
            c2 += list(math.cos(th) * np.sin(phi))
    return np.array(ends), np.array(along), np.array(c1), np.array(c2)


def capsule_mesh(a: np.ndarray, b: np.ndarray, r: float, n: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles of the capsule a-b of radius r: two hemispheres joined by the tube."""
    u = np.asarray(b, dtype=float) - a
    length = math.sqrt(float(u @ u))
    axis = u / length if length > 1e-12 else np.array([0.0, 0, 1])
    e1, e2 = _frame(axis)
    ends, along, c1, c2 = _capsule_template(n)
    base = np.where(ends[:, None] == 0, a, b)
    pts = base + r * (along[:, None] * axis + c1[:, None] * e1 + c2[:, None] * e2)
    return pts, _grid_triangles(len(ends) // n, n, wrap=True)


def _box_mesh(c: np.ndarray, R: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1), (2, 3, 7), (2, 7, 6),
             (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]  # fmt: skip
    return c + corners @ R.T, np.array(faces)


def _plane_mesh(p: np.ndarray, n: np.ndarray, half: float = 0.4) -> tuple[np.ndarray, np.ndarray]:
    e1, e2 = _frame(n)
    pts = np.array([p + half * (s * e1 + t * e2) for s, t in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    return pts, np.array([(0, 1, 2), (0, 2, 3)])


#: At most this many points of a cloud are drawn on the page.
MAX_CLOUD_POINTS = 2000


def obstacle_mesh(kind: str, prm: np.ndarray, data: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Vertices [m] and triangles of an obstacle from its packed row (``data``: the scene's shape data).

    A point cloud has no triangles (None): at most :data:`MAX_CLOUD_POINTS` of its points, drawn as markers.

    Raises:
        ValueError: For a kind this page cannot draw.
    """
    if kind == "mesh":
        from .geometry.mesh import triangles

        assert data is not None
        return triangles(prm, data)
    if kind == "points":
        from .geometry.points import cloud

        assert data is not None
        pts = cloud(prm, data)
        if len(pts) > MAX_CLOUD_POINTS:
            pts = pts[np.linspace(0, len(pts) - 1, MAX_CLOUD_POINTS).astype(int)]
        return pts, None
    if kind == "sphere":
        return _sphere_mesh(prm[0:3], prm[3])
    if kind in ("cylinder", "capsule"):
        if kind == "capsule":
            return capsule_mesh(prm[0:3], prm[3:6], prm[6])
        a, b, r = prm[0:3], prm[3:6], prm[6]
        e1, e2 = _frame((b - a) / np.linalg.norm(b - a))
        phi = np.linspace(0, 2 * math.pi, 16, endpoint=False)
        ring = r * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)
        pts = np.concatenate([a + ring, b + ring, [a, b]])
        tris = [(k, (k + 1) % 16, 16 + (k + 1) % 16) for k in range(16)]
        tris += [(k, 16 + (k + 1) % 16, 16 + k) for k in range(16)]
        tris += [(32, (k + 1) % 16, k) for k in range(16)] + [(33, 16 + k, 16 + (k + 1) % 16) for k in range(16)]
        return pts, np.array(tris)
    if kind == "box":
        return _box_mesh(prm[0:3], prm[3:12].reshape(3, 3), prm[12:15])
    if kind == "plane":
        return _plane_mesh(prm[0:3], prm[3:6])
    raise ValueError(f"the scene page cannot draw obstacle kind {kind!r}")


def gap_color(gap: float) -> str:
    """Red in contact (gap < 0), orange within 10 mm, green beyond."""
    return "#d62728" if gap < 0 else ("#ff7f0e" if gap < 0.01 else "#2ca02c")


def _mesh_trace(pts: np.ndarray, tris: np.ndarray | None, color: str, opacity: float, name: str, scene: str) -> dict:
    if tris is None:  # a cloud: markers
        return {"type": "scatter3d", "mode": "markers", **_xyz(pts), "marker": {"size": 1.5, "color": color},
                "opacity": opacity, "name": name, "scene": scene, "hoverinfo": "name"}  # fmt: skip
    return {
        "type": "mesh3d", **_xyz(pts), "i": tris[:, 0].tolist(), "j": tris[:, 1].tolist(), "k": tris[:, 2].tolist(),
        "color": color, "opacity": opacity, "name": name, "flatshading": True, "scene": scene, "hoverinfo": "name",
    }  # fmt: skip


def frame_indices(n_samples: int, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """At most ``max_frames`` sample indices, evenly spread, first and last included."""
    if n_samples <= max_frames:
        return np.arange(n_samples)
    return np.unique(np.linspace(0, n_samples - 1, max_frames).round().astype(int))


def _xyz(pts: np.ndarray) -> dict:
    p = np.round(pts * 1e3, 1)  # [mm], to 0.1 mm: the page stays small
    return {"x": p[:, 0].tolist(), "y": p[:, 1].tolist(), "z": p[:, 2].tolist()}


def scene_page(scenario: Scenario, results: Sequence[SimulationResult], max_frames: int = MAX_FRAMES) -> str:
    """The HTML of the page (plotly.js inside: it opens offline)."""
    import plotly.io as pio
    from plotly.subplots import make_subplots

    results = [r for r in results if len(r.t)]
    n = max(len(results), 1)
    fig = make_subplots(rows=1, cols=n, specs=[[{"type": "scene"}] * n],
                        subplot_titles=[r.controller for r in results] or ["(no samples)"])  # fmt: skip
    from .results import closest_obstacles

    robot, pairs = scenario.robot, scenario.pairs
    moving = set(pairs.moving)
    drawn = closest_obstacles(pairs.obstacle_index, results)
    n_samples = max((len(r.t) for r in results), default=0)
    indices = frame_indices(n_samples, max_frames)

    def traces_at(k: int, full: bool) -> tuple[list[dict], list[int]]:
        """The traces at sample k: everything (``full``) or only what moves, with their trace indices."""
        out, which, index = [], [], 0
        for c, res in enumerate(results):
            scene = "scene" if c == 0 else f"scene{c + 1}"
            kk = min(k, len(res.t) - 1)
            t = float(res.t[kk])
            kin = robot.kinematics(res.q[kk])
            for a, b, link in zip(kin.segment_start, kin.segment_end, robot.links, strict=True):
                pts, tris = capsule_mesh(a, b, link.radius, n=8)
                out.append(_mesh_trace(pts, tris, LINK_COLOR, 0.85, link.name, scene) if full else _xyz(pts))
                which.append(index)
                index += 1
            params, _ = pairs.params_at(t)
            for o in drawn:
                ob = scenario.obstacles[o]
                if full or o in moving:
                    pts, tris = obstacle_mesh(ob.kind, params[o], pairs.shape_data)
                    out.append(_mesh_trace(pts, tris, OBSTACLE_COLOR, 0.35, ob.name, scene) if full else _xyz(pts))
                    which.append(index)
                index += 1
            if pairs.n_pairs:
                prox = pairs.evaluate(kin, t)
                j = int(np.argmin(prox.gap))
                seg = np.array([prox.gap_proximity.point_link[j], prox.gap_proximity.point_obstacle[j]])
                color = gap_color(prox.gap[j])
                line = {**_xyz(seg), "line": {"color": color, "width": 6}, "marker": {"size": 3, "color": color},
                        "name": f"{pairs.names[j]}: gap {prox.gap[j] * 1e3:.1f} mm"}  # fmt: skip
                if full:
                    line.update(type="scatter3d", mode="lines+markers", scene=scene)
                out.append(line)
                which.append(index)
                index += 1
        return out, which

    figure = fig.to_dict()
    if results:
        figure["data"] = traces_at(0, True)[0]
        figure["frames"] = []
        for k in indices:
            data, which = traces_at(int(k), False)
            figure["frames"].append({"name": f"{k}", "data": data, "traces": which})
    dt = scenario.dt
    steps = [{"args": [[f"{k}"], {"frame": {"duration": 0, "redraw": True}, "mode": "immediate"}],
              "label": f"{k * dt:.2f}", "method": "animate"} for k in indices]  # fmt: skip
    subsampled = len(indices) < n_samples
    ratio = n_samples / max(len(indices), 1)
    left = n_samples - len(indices)
    how = f"about one sample in {ratio:.0f}" if ratio >= 2 else f"{left} sample{'s' * (left != 1)} left out"
    note = f"{len(indices)} frames of {n_samples} samples (subsampled: {how})" if subsampled else ""
    note = note or f"all {n_samples} samples"
    layout = figure["layout"]
    if len(drawn) < len(scenario.obstacles):
        note += f"; the {len(drawn)} closest of {len(scenario.obstacles)} obstacles drawn"
    layout.update(
        title={"text": f"{scenario.name}: {note}; the line joins the closest pair (red: contact, orange: < 10 mm)"},
        showlegend=False,
        height=620,
        updatemenus=[{"type": "buttons", "x": 0.0, "y": 0.0, "xanchor": "left", "yanchor": "top", "buttons": [
            {"label": "play", "method": "animate",
             "args": [None, {"frame": {"duration": 40, "redraw": True}, "fromcurrent": True}]},
            {"label": "pause", "method": "animate",
             "args": [[None], {"frame": {"duration": 0, "redraw": False}, "mode": "immediate"}]},
        ]}],  # fmt: skip
        sliders=[{"steps": steps, "currentvalue": {"prefix": "t [s] = "}, "x": 0.12, "len": 0.86}] if steps else [],
    )
    for c in range(n):
        key = "scene" if c == 0 else f"scene{c + 1}"
        axes = {f"{a}axis": {"title": {"text": f"{a} [mm]"}} for a in "xyz"}
        layout.setdefault(key, {}).update(aspectmode="data", **axes)
    return pio.to_html(figure, include_plotlyjs=True, full_html=True, auto_play=False, validate=False,
                       div_id="geoavoid-scene")  # fmt: skip


def write_scene_html(path: str | Path, scenario: Scenario, results: Sequence[SimulationResult],
                     max_frames: int = MAX_FRAMES, controllers: Sequence[str] | None = None) -> Path:  # fmt: skip
    """Write :func:`scene_page` to ``path`` (atomically) and return it.

    ``max_frames``: the most frames of the page (``--html-frames``);
    ``controllers``: the panels drawn, by controller name (``--html-controllers``; default all).
    """
    chosen = select_controllers([r.controller for r in results], controllers)
    return write_text(Path(path), scene_page(scenario, [r for r in results if r.controller in chosen], max_frames))


def select_controllers(names: Sequence[str], wanted: Sequence[str] | None) -> list[str]:
    """The controllers a page draws: ``wanted`` (checked against ``names``), or all of them.

    Raises:
        ConfigError: At ``--html-controllers`` for a name the run does not have.
    """
    from .exceptions import ConfigError

    if not wanted:
        return list(names)
    unknown = [w for w in wanted if w not in names]
    if unknown:
        raise ConfigError("--html-controllers", "", f"no controller {unknown[0]!r} in this run; its controllers: "
                          f"{list(names)}")  # fmt: skip
    return list(dict.fromkeys(wanted))


def load_run(out_dir: str | Path) -> tuple[Scenario, list, list[str]]:
    """The scenario and the saved trajectories of a ``geoavoid run`` folder, and warnings.

    Reads ``summary.json``, the run's own resolved config
    (``config.resolved.yaml``, in the folder: it reads from any directory and
    after the folder moved) and every ``timeseries_<controller>.csv`` (t and
    q). A folder without that copy (from an older geoavoid) reads the config
    that ``summary.json`` names, with a warning if it changed since the run.

    Raises:
        ConfigError: If the folder, its summary or its config cannot be read.
    """
    import csv
    import hashlib
    import json
    from types import SimpleNamespace

    from .config import build_scenario, load_config
    from .exceptions import ConfigError
    from .folders import read_manifest

    folder = Path(out_dir)
    summary_path = folder / "summary.json"
    if not summary_path.is_file():
        raise ConfigError(str(folder), "", "no summary.json here; expected the output folder of geoavoid run")
    read_manifest(folder, ["summary.json"])  # a folder whose run did not finish is not read
    try:
        summary = json.loads(summary_path.read_text())
        config = summary["config"]
    except (OSError, ValueError, KeyError) as err:
        raise ConfigError(str(summary_path), "config", f"cannot read the config path ({err})") from err
    warnings = []
    own = folder / summary.get("config_resolved", "config.resolved.yaml")
    if own.is_file():  # the run's own config, resolved: the scenario as it ran
        config = str(own)
    elif not Path(config).is_file():
        raise ConfigError(str(summary_path), "config", f"the run's config {config!r} is not found from here")
    elif hashlib.sha256(Path(config).read_bytes()).hexdigest() != summary.get("config_sha256"):
        warnings.append(f"{config} changed since the run: the page shows the saved trajectories in today's scenario")
    scenario = build_scenario(load_config(config), config)
    results = []
    read_manifest(folder, [f"timeseries_{controller}.csv" for controller in summary.get("controllers", {})])
    for controller in summary.get("controllers", {}):
        with open(folder / f"timeseries_{controller}.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        t = np.array([float(r["t"]) for r in rows])
        q = np.array([[float(r[f"q{i + 1}"]) for i in range(scenario.robot.nq)] for r in rows])
        results.append(SimpleNamespace(controller=controller, t=t, q=q))
    return scenario, results, warnings


def load_compare_row(out_dir: str | Path, row: str | None) -> tuple[Scenario, list, list[str], str]:
    """The scenario, the saved trajectory and warnings of one row of a ``geoavoid compare`` folder, and its page name.

    ``row``: ``scenario/controller[/solver[/settings]]`` (the shortest unique
    prefix is enough). A row whose inputs changed since the comparison (its
    ``inputs_sha256``) is drawn with a warning.
    """
    from types import SimpleNamespace

    from .comparison import prepare
    from .comparison_report import read_results_csv
    from .exceptions import ConfigError
    from .folders import choose_row, read_study_state

    folder = Path(out_dir)
    state = read_study_state(folder, "compare")
    rows = [r for r in read_results_csv(folder / "results.csv") if r["status"] != "error"]
    keys = {"/".join(k for k in (r["scenario"], r["controller"], r["solver"], r["settings"]) if k not in ("-",)): r
            for r in rows}  # fmt: skip
    chosen = keys[choose_row(list(keys), row, folder, "scenario/controller[/solver[/settings]]")]
    key = (chosen["scenario"], chosen["controller"], chosen["solver"], chosen["settings"])
    series = folder / "runs" / ("__".join(key) + ".npz")
    try:
        with np.load(series) as data:
            t, q = data["t"], data["q"]
    except (OSError, ValueError, KeyError):
        raise ConfigError(str(series), "q", "no saved trajectory (a comparison from before they were kept, or a "
                          "row that failed): run geoavoid compare again") from None  # fmt: skip
    comparison = prepare(state["config"])
    warnings = []
    if chosen.get("inputs_sha256") != comparison.inputs_digest(key[0]):
        warnings.append(f"the inputs of {key[0]} changed since the comparison: the page shows the saved trajectory "
                        "in today's scenario")  # fmt: skip
    label = "/".join(k for k in key[1:] if k not in ("-", "default"))
    name = "scene_" + "__".join(k for k in key if k not in ("-",)).replace("/", "_") + ".html"
    return comparison.scenarios[key[0]], [SimpleNamespace(controller=label, t=t, q=q)], warnings, name
