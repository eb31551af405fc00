"""Figures from results: the gaps by panel and the gap matrix, the tasks, Fig. 5 of the paper, the scene."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402
from matplotlib.ticker import FormatStrFormatter  # noqa: E402

from ..files import atomic_write  # noqa: E402
from ..geometry import registry  # noqa: E402
from ..results import SimulationResult  # noqa: E402
from ..scenario import Scenario  # noqa: E402

#: Line styles of the pairs of one panel: ten that can be told apart, each named in the panel's legend.
_STYLES = [("-", None), ("--", None), ("-.", None), (":", None), ("-", "o"), ("-", "s"), ("-", "^"), ("--", "o"),
           ("--", "s"), ("--", "^")]  # fmt: skip
#: The gap figure draws at most this many panels (the bodies that come closest) ...
MAX_PANELS = 6
#: ... and at most about this many curves per panel (its closest pairs, each for every controller).
MAX_CURVES = 10
#: The min-gap matrix shows at most this many links and bodies (the closest) ...
MATRIX_SIZE = 40
#: ... with colours from -this to +this [m] (or to the deepest contact), larger gaps saturated.
MATRIX_SCALE = 0.1
#: A panel of at most this many cells writes each pair's smallest gap [mm] in its cell (a larger one: colours only).
MATRIX_LABELLED = 64

#: The shade of the band above the broad phase's margin in the gap figures (recorded gaps there are lower bounds).
BOUND_SHADE = "0.92"
#: The hatch of a min-gap matrix cell that holds a lower bound (above the broad phase's margin, within the colours).
BOUND_HATCH = "////"


def save_figure(fig: plt.Figure, path: str | Path, dpi: int = 120) -> Path:
    """``fig`` as a PNG at ``path`` (written atomically: a reader never sees half a file), then closed."""
    out = atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"))
    plt.close(fig)
    return out


def panels_by_body(pair_names: Sequence[str], link_names: Sequence[str]) -> dict[str, list[int]]:
    """Pairs grouped by their body B: one group per obstacle, one for every self (link-link) pair."""
    groups: dict[str, list[int]] = {}
    for j, name in enumerate(pair_names):
        body = name.split("-", 1)[1]
        groups.setdefault("self-collision" if body in link_names else body, []).append(j)
    return groups


def _smallest_gaps(series: dict[str, tuple[np.ndarray, np.ndarray]], n_pairs: int) -> np.ndarray:
    """Each pair's smallest gap [m] over every controller's run (inf for a pair no run has samples of)."""
    out = np.full(n_pairs, np.inf)
    for _, gap in series.values():
        if len(gap):
            out = np.minimum(out, gap.min(axis=0))
    return out


#: A controller's curves hide under a later one's when their gaps differ by at most this fraction of the smallest
#: panel's height at every sample (about one pixel of a panel 3.4 in high).
HIDDEN_FRACTION = 0.004


def hidden_under(series: dict[str, tuple[np.ndarray, np.ndarray]], tol: float) -> dict[str, tuple[str, float]]:
    """Controller -> (the controller drawn on top of it, the largest gap difference [m]) where that is within ``tol``.

    Curves are drawn in the order of ``series``, so of a group of runs whose
    gaps differ by less than a line's width only the last shows; its legend
    entry names the others as under it, and by how much they differ, so that
    a run whose curves hide (gradient projection under the QP without rows,
    which solves the same problem) is not read as missing.
    """
    names = list(series)
    out: dict[str, tuple[str, float]] = {}
    for i, name in enumerate(names):
        t, gap = series[name]
        for later in reversed(names[i + 1 :]):
            t2, gap2 = series[later]
            if len(t) and t.shape == t2.shape and gap.shape == gap2.shape and np.array_equal(t, t2):
                worst = float(np.max(np.abs(gap - gap2))) if gap.size else 0.0
                if worst <= tol:  # NaN (a stopped run's rows) is never within
                    out[name] = (later, worst)
                    break
    return out


def under_text(later: str, worst: float) -> str:
    """The legend's note for a controller drawn under ``later``, whose gaps differ from it by ``worst`` [m]."""
    return f"(under {later}: the same gaps)" if worst < 1e-5 else f"(under {later}: gaps within {worst * 1e3:.2g} mm)"


def plot_gaps(
    title: str,
    pair_names: Sequence[str],
    link_names: Sequence[str],
    series: dict[str, tuple[np.ndarray, np.ndarray]],
    path: str | Path,
    margin: float = math.inf,
    matrix: str = "gap_matrix.png",
) -> Path:
    """The signed surface gap [mm] against time of the pairs that come closest, one panel per body.

    ``series`` maps a controller's name to ``(t [s], gap (N, P) [m])``. Gap 0 is
    contact for every shape. At most ``MAX_PANELS`` panels, the bodies (an
    obstacle, or every self pair together) whose pairs come closest, and in each
    its ``MAX_CURVES // controllers`` closest pairs, drawn for every controller:
    the figure's size does not grow with the number of obstacles or pairs, and
    the titles say how many are left out and name ``matrix``, the file of the
    same folder where :func:`plot_gap_matrix` shows them all. Colour: the
    controller; line style: the pair, named in the panel's legend; a
    controller whose curves a later one's cover (within :data:`HIDDEN_FRACTION`
    of the smallest panel's height) says so there, and by how much they differ
    (:func:`hidden_under`).
    With a broad phase (a finite ``margin`` [m]) the band above the margin is
    shaded where a panel reaches it: a gap recorded there is a culled pair's
    lower bound, not its gap (it stays below the true gap, above the margin).
    """
    groups = panels_by_body(pair_names, link_names)
    smallest = _smallest_gaps(series, len(pair_names))
    ranked = sorted(groups, key=lambda body: float(smallest[groups[body]].min()))
    shown = ranked[:MAX_PANELS]
    n = max(len(shown), 1)
    cols = min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.4 * cols + 2.0, 3.4 * rows), squeeze=False, sharex=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    per_panel = max(1, MAX_CURVES // max(len(series), 1))
    for k, body in enumerate(shown):
        ax = axes[k // cols][k % cols]
        members = sorted(groups[body], key=lambda j: float(smallest[j]))
        chosen = members[:per_panel]
        for s_index, j in enumerate(chosen):
            line, marker = _STYLES[s_index % len(_STYLES)]
            for i, (t, gap) in enumerate(series.values()):
                if not len(t):
                    continue
                ax.plot(t, gap[:, j] * 1e3, linestyle=line, marker=marker, markevery=max(len(t) // 8, 1),
                        markersize=3, color=colors[i % len(colors)], linewidth=1.3)  # fmt: skip
            label = pair_names[j] if body == "self-collision" else pair_names[j].split("-", 1)[0]
            ax.plot([], [], linestyle=line, marker=marker, markersize=3, color="0.3", label=label)
        ax.axhline(0.0, color="k", linewidth=0.8)
        low, high = ax.get_ylim()
        if high > margin * 1e3:  # the band of lower bounds (broad phase), under the curves
            ax.axhspan(max(margin * 1e3, low), high, color=BOUND_SHADE, zorder=0, linewidth=0)
            ax.set_ylim(low, high)
        more = f" (its {len(chosen)} closest of {len(members)} pairs)" if len(chosen) < len(members) else ""
        ax.set_title(f"{body}{more}", fontsize=9)
        # on a white ground: a legend frameless over the zero line read struck through
        ax.legend(fontsize=6, loc="best", frameon=True, framealpha=0.85, edgecolor="none",
                  ncol=2 if len(chosen) > 5 else 1)  # fmt: skip
        ax.grid(True, alpha=0.3)
        if k % cols == 0:
            ax.set_ylabel("gap [mm]")
        if k // cols == rows - 1:
            ax.set_xlabel("t [s]")
    for k in range(len(shown), rows * cols):
        axes[k // cols][k % cols].set_visible(False)
    heights = [abs(np.subtract(*ax.get_ylim())) for ax in axes.ravel()[: len(shown)]]
    under = hidden_under(series, HIDDEN_FRACTION * min(heights, default=0.0) * 1e-3)  # the panels are in mm
    handles = [plt.Line2D([], [], color=colors[i % len(colors)], linewidth=2,
                          label=c + (f"\n{under_text(*under[c])}" if c in under else ""))
               for i, c in enumerate(series)]  # fmt: skip
    fig.legend(handles=handles, loc="center right", fontsize=8, frameon=False, title="controller", title_fontsize=8)
    left_out = f"; the {len(shown)} closest of {len(groups)} bodies ({matrix} has every pair)" \
        if len(shown) < len(groups) else ""  # fmt: skip
    band = (f"\nshaded: above the broad phase's margin ({margin * 1e3:g} mm), where a recorded gap is a culled "
            "pair's lower bound") if math.isfinite(margin) else ""  # fmt: skip
    fig.suptitle((title or "surface gap of each pair (0 = contact)") + left_out + band, fontsize=10)
    longest = max((len(line) for h in handles for line in h.get_label().split("\n")), default=0)
    legend = max(1.8, 0.075 * longest + 0.3)  # [in] for the controllers' legend, at 8 pt (about 0.075 in a character)
    fig.set_size_inches(4.4 * cols + legend + 0.2, fig.get_size_inches()[1])
    fig.tight_layout(rect=(0, 0, 1 - legend / (4.4 * cols + legend + 0.2), 0.95))
    return save_figure(fig, path)


def plot_gap_matrix(
    title: str,
    pair_names: Sequence[str],
    link_names: Sequence[str],
    series: dict[str, tuple[np.ndarray, np.ndarray]],
    path: str | Path,
    margin: float = math.inf,
) -> Path:
    """Each pair's smallest gap of the run [mm] as a matrix: links (rows) x bodies (obstacles, then links), per controller.

    Colour: red for contact, green for clear, centred on 0; grey where a link and
    a body form no pair; a panel of at most ``MATRIX_LABELLED`` cells also writes
    each pair's value in its cell. At most ``MATRIX_SIZE`` rows and columns, those with the
    smallest gaps (the title says how many are left out). With a broad phase (a
    finite ``margin`` [m]) a cell whose smallest gap is above the margin holds a
    culled pair's lower bound, not its gap: such a cell is hatched where its
    colour would read as a value (below the saturated green; at or above it the
    green's "and more" holds for the true gap as well).
    """
    bodies: list[str] = []
    cells: dict[tuple[str, str], int] = {}
    for j, name in enumerate(pair_names):
        link, body = name.split("-", 1)
        if body not in bodies:
            bodies.append(body)
        cells[(link, body)] = j
    smallest = _smallest_gaps(series, len(pair_names))
    rank_link = {lk: min((smallest[j] for (a, _), j in cells.items() if a == lk), default=np.inf) for lk in link_names}
    rank_body = {b: min(smallest[j] for (_, c), j in cells.items() if c == b) for b in bodies}
    rows_shown = sorted(rank_link, key=rank_link.get)[:MATRIX_SIZE]
    cols_shown = sorted(bodies, key=rank_body.get)[:MATRIX_SIZE]
    if not cols_shown:  # no obstacle and no self pair: a page that says so
        fig, ax = plt.subplots(figsize=(4, 1.5))
        ax.axis("off")
        ax.text(0.5, 0.5, f"{title}: no pairs in this scene", ha="center", va="center", fontsize=9)
        return save_figure(fig, path)
    n = max(len(series), 1)
    width = max(3.0, 1.8 + 0.14 * len(cols_shown))
    fig, axes = plt.subplots(1, n, figsize=(width * n + 1.6, max(3.2, 2.4 + 0.14 * len(rows_shown))), squeeze=False,
                             layout="constrained")  # fmt: skip
    finite = smallest[np.isfinite(smallest)]
    # The colour scale: +-MATRIX_SCALE, or the deepest contact if deeper; larger gaps are all green.
    span = max(MATRIX_SCALE, -float(finite.min()) if len(finite) else 0.0) * 1e3
    image = None
    hatched = False
    for c, (name, (_, gap)) in enumerate(series.items()):
        ax = axes[0][c]
        values = np.full((len(rows_shown), len(cols_shown)), np.nan)
        for r, link in enumerate(rows_shown):
            for k, body in enumerate(cols_shown):
                j = cells.get((link, body), cells.get((body, link)))
                if j is not None and len(gap):
                    values[r, k] = gap[:, j].min() * 1e3
        cmap = plt.get_cmap("RdYlGn").with_extremes(bad="0.85")
        image = ax.imshow(values, cmap=cmap, vmin=-span, vmax=span, aspect="auto")
        for r, k in zip(*np.nonzero((values > margin * 1e3) & (values < span)), strict=True):  # lower bounds
            ax.add_patch(Rectangle((k - 0.5, r - 0.5), 1.0, 1.0, fill=False, hatch=BOUND_HATCH, linewidth=0,
                                   edgecolor="white"))  # fmt: skip
            hatched = True
        if values.size <= MATRIX_LABELLED:
            _label_cells(ax, values, span)
        ax.set_xticks(range(len(cols_shown)), cols_shown, rotation=90, fontsize=6)
        if c == 0:  # the same rows in every panel: named once, on the left (a third of the text to lay out at 3)
            ax.set_yticks(range(len(rows_shown)), rows_shown, fontsize=6)
        else:
            ax.set_yticks(range(len(rows_shown)), [""] * len(rows_shown))
        ax.set_title(name, fontsize=9)
    if image is not None:
        fig.colorbar(image, ax=axes[0].tolist(), shrink=0.8, extend="max", label="smallest gap [mm]")
    left = []
    if len(rows_shown) < len(link_names):
        left.append(f"the {len(rows_shown)} closest of {len(link_names)} links")
    if len(cols_shown) < len(bodies):
        left.append(f"the {len(cols_shown)} closest of {len(bodies)} bodies")
    bounds = (f"; hatched: above the broad phase's margin ({margin * 1e3:g} mm), a culled pair's lower bound"
              if hatched else "")  # fmt: skip
    fig.suptitle(title + (f" ({', '.join(left)})" if left else "") + f"\n< 0: contact; {span:g} mm and more: "
                 f"the same green; grey: no such pair{bounds}", fontsize=9)  # fmt: skip
    return save_figure(fig, path)


def plot_distances(scenario: Scenario, results: Sequence[SimulationResult], path: str | Path, title: str = "") -> Path:
    """The signed gap of the closest pairs for every controller (:func:`plot_gaps`): the main figure of a run."""
    series = {res.controller: (res.t, res.gap) for res in results}
    names = scenario.pairs.names
    return plot_gaps(title or f"{scenario.name}: surface gap of the closest pairs (0 = contact)", names,
                     scenario.robot.link_names, series, path, scenario.pairs.margin)  # fmt: skip


def _label_cells(ax: plt.Axes, values: np.ndarray, span: float) -> None:
    """Each pair's value [mm] in its cell (none in a grey one), white on the deep reds and greens of +-``span``."""
    for r, k in zip(*np.nonzero(np.isfinite(values)), strict=True):
        v = float(values[r, k])
        text = f"{v:.0f}" if abs(v) >= 9.95 else f"{v:.1f}"
        ax.text(k, r, text, ha="center", va="center", fontsize=7, color="white" if abs(v) > 0.7 * span else "black")


def plot_distance_matrix(scenario: Scenario, results: Sequence[SimulationResult], path: str | Path) -> Path:
    """Every pair's smallest gap of the run (:func:`plot_gap_matrix`)."""
    series = {res.controller: (res.t, res.gap) for res in results}
    return plot_gap_matrix(f"{scenario.name}: smallest gap of each pair", scenario.pairs.names,
                           scenario.robot.link_names, series, path, scenario.pairs.margin)  # fmt: skip


def under_widths(n: int, widest: float = 2.8, thinnest: float = 1.2) -> np.ndarray:
    """Line widths [pt] of ``n`` controllers drawn in turn, the first widest.

    A curve that a later one covers (min-norm's task error under gradient
    projection's) still shows at its edges.
    """
    return np.linspace(widest, thinnest, n) if n > 1 else np.full(n, thinnest)


def plot_tasks(scenario: Scenario, results: Sequence[SimulationResult], path: str | Path) -> Path:
    """Per task its error against time, and the closest pair's gap beside them: the figure of a task stack.

    One panel per task: the linear error [mm] (solid, left axis) and the
    angular error, or a posture's turning joints' error, [deg] (dashed, right
    axis; the left one of a task with no linear rows); the ticks along the
    bottom of a panel mark the samples in which the task's level was not met,
    one row per controller. The last panel is the smallest gap over every pair [mm].
    Controllers are drawn in turn, each thinner than the one before
    (:func:`under_widths`), so that equal curves all show.
    """
    stack = scenario.stack
    assert stack is not None
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    n = len(stack.tasks) + 1
    cols = min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.2 * rows), squeeze=False, sharex=True)
    level_of = {i: stack.priorities.index(task.priority) for i, task in enumerate(stack.tasks)}
    widths = under_widths(len(results))
    for j, task in enumerate(stack.tasks):
        ax = axes[j // cols][j % cols]
        # a task with no linear rows (a posture, an orientation) draws its angular error on the left axis
        linear = any(not np.all(np.isnan(res.task_linear_error[:, j])) for res in results)
        twin = None
        for c, res in enumerate(results):
            color = colors[c % len(colors)]
            lin, ang = res.task_linear_error[:, j], res.task_angular_error[:, j]
            if not np.all(np.isnan(lin)):
                ax.plot(res.t, lin * 1e3, "-", color=color, linewidth=widths[c])
            if not np.all(np.isnan(ang)):
                twin = twin or (ax.twinx() if linear else ax)
                twin.plot(res.t, np.degrees(ang), "--", color=color, linewidth=widths[c])
        for c, res in enumerate(results):
            missed = ~res.level_met[:, level_of[j]]
            if missed.any():  # a strip along the bottom of the panel, one row per controller
                ax.plot(res.t[missed], np.full(missed.sum(), 0.03 + 0.05 * c), "|", color=colors[c % len(colors)],
                        markersize=4, transform=ax.get_xaxis_transform())  # fmt: skip
        kind = "hard" if task.hard else f"w {task.weight:g}"
        ax.set_title(f"{task.name} ({task.kind}, priority {task.priority}, {kind})", fontsize=9)
        if linear:
            ax.set_ylabel("linear error [mm]")
        if twin is not None:  # a posture's angular rows are its turning joints
            # "%g" ticks: a met posture's errors of 1e-5 deg had an exponent label over the panel's title
            twin.yaxis.set_major_formatter(FormatStrFormatter("%g"))
            twin.set_ylabel("joint error [deg]" if task.kind == "posture" else "angular error [deg]",
                            fontsize=8 if linear else None)  # fmt: skip
        ax.grid(True, alpha=0.3)
    ax = axes[(n - 1) // cols][(n - 1) % cols]
    for c, res in enumerate(results):
        if res.gap.shape[1]:
            ax.plot(res.t, res.gap.min(axis=1) * 1e3, color=colors[c % len(colors)], linewidth=widths[c])
    ax.axhline(0.0, color="k", linewidth=0.8)
    ax.set_title("closest pair: smallest gap (0 = contact)", fontsize=9)
    ax.set_ylabel("gap [mm]")
    ax.grid(True, alpha=0.3)
    for k in range(n, rows * cols):
        axes[k // cols][k % cols].set_visible(False)
    for k in range(n):
        axes[k // cols][k % cols].tick_params(labelbottom=True)
        axes[k // cols][k % cols].set_xlabel("t [s]", fontsize=8)
    handles = [plt.Line2D([], [], color=colors[i % len(colors)], linewidth=2, label=r.controller)
               for i, r in enumerate(results)]  # fmt: skip
    handles += [plt.Line2D([], [], color="0.3", label="linear [mm]"),
                plt.Line2D([], [], color="0.3", linestyle="--", label="angular [deg]"),
                plt.Line2D([], [], color="0.3", marker="|", linestyle="", label="level not met")]  # fmt: skip
    width, height = fig.get_size_inches()
    per_row = max(1, min(len(handles), int(width / 1.6)))  # entries of about 1.6 in at 8 pt: none off the figure
    lines = -(-len(handles) // per_row)
    fig.legend(handles=handles, loc="lower center", ncol=per_row, fontsize=8, frameon=False)
    fig.suptitle(f"{scenario.name}: task errors and the closest pair", fontsize=11)
    fig.tight_layout(rect=(0, (0.22 * lines + 0.05) / height, 1, 0.95))
    return save_figure(fig, path)


def plot_fig5(scenario: Scenario, results: Sequence[SimulationResult], path: str | Path) -> Path:
    """The paper's Fig. 5: centre distance [mm] of each (link, sphere) pair against time, per controller.

    For the paper configs (``paper_figure: true``), whose obstacles are spheres:
    the dotted line is the contact distance :math:`r + r_0`, and the curves of
    the paper's links and modes carry its labels u1, f1 (upper arm, forearm,
    minimum norm) and u2, f2 (gradient projection).
    """
    fig, ax = plt.subplots(figsize=(7, 4.5))
    pairs = scenario.pairs
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    paper_index = {"minimum_norm": 1, "gradient_projection": 2}
    paper_link = {"upper_arm": "u", "forearm": "f"}
    smallest = _smallest_gaps({res.controller: (res.t, res.gap) for res in results}, pairs.n_pairs)
    shown = sorted(np.argsort(smallest, kind="stable")[: max(1, MAX_CURVES // max(len(results), 1))].tolist())
    for i, res in enumerate(results):
        for j in shown:  # the paper's two pairs; in a larger scene, the closest ones
            name = res.pair_names[j]
            link = scenario.robot.links[int(pairs.link_index[j])].name
            label = f"{name} ({res.controller})"
            if res.mode in paper_index and link in paper_link:
                label = f"{paper_link[link]}{paper_index[res.mode]}: {label}"
            ax.plot(res.t, res.centre[:, j] * 1e3, _STYLES[j % 4][0], color=colors[i % len(colors)],
                    label=label)  # fmt: skip
    contact = sorted(set(np.round((pairs.obstacle_radius[shown] + pairs.r0[shown]) * 1e3, 9)))
    for value in contact:
        ax.axhline(value, color="k", linestyle=":", linewidth=1)
        ax.annotate(f"r + r0 = {value:g} mm", (0, value), textcoords="offset points", xytext=(4, 3), fontsize=8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("distance from sphere centre to link [mm]")
    more = f", the {len(shown)} closest of {pairs.n_pairs} pairs" if len(shown) < pairs.n_pairs else ""
    ax.set_title(f"{scenario.name}: link-sphere distances (Fig. 5{more})")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return save_figure(fig, path)


def _draw_obstacles(ax, scenario: Scenario, t: float, color: str, only: Sequence[int] | None = None) -> None:
    """The obstacles (all, or those of ``only``) at time ``t`` [s], each with its kind's drawing (the registry's)."""
    params, _ = scenario.pairs.params_at(t)
    for o in range(len(scenario.obstacles)) if only is None else only:
        registry.shape(scenario.obstacles[o].kind).draw(ax, params[o], color, data=scenario.pairs.shape_data[0])


def plot_scene(scenario: Scenario, results: Sequence[SimulationResult], path: str | Path) -> Path:
    """3-D view [mm] of the link capsules (with their radii) at t = 0 and at the end, one panel per controller.

    Obstacles are drawn where they are at t = 0 (red); moving ones also where
    they are at the end (orange); both are in the legend. The robot's frames
    are named at t = 0 (up to 8), none closer than :data:`LABEL_SPACING_PX`
    to one named before it (:func:`spread_labels`).
    """
    from ..geometry import capsule
    from ..results import closest_obstacles

    n = max(len(results), 1)
    fig = plt.figure(figsize=(5 * n, 5.4))
    robot = scenario.robot
    labels: list[tuple[Any, np.ndarray, Sequence[str]]] = []  # (panel, points [mm], names), placed once laid out
    drawn = closest_obstacles(scenario.pairs.obstacle_index, results)
    moving = [o for o in scenario.pairs.moving if o in set(drawn)]
    for i, res in enumerate(results):
        ax = fig.add_subplot(1, n, i + 1, projection="3d")
        # Limits once, from every artist's data, after the drawing: each surface and line rescaled the view
        # otherwise (a third of the figure's time for the Panda's 15 capsules; the same limits).
        ax.set_autoscale_on(False)
        _draw_obstacles(ax, scenario, 0.0, "tab:red", drawn)
        if moving and len(res.t):  # moving obstacles: also where they are at the end
            _draw_obstacles(ax, scenario, float(res.t[-1]), "tab:orange", moving)
        if len(res.t) == 0:
            ax.set_title(f"{res.controller}: stopped before the first step", fontsize=10)
            ax.set_autoscale_on(True)
            ax.autoscale_view()
            continue
        for q, color, label in ((res.q[0], "tab:blue", "t = 0"), (res.q[-1], "tab:green", f"t = {res.t[-1]:g} s")):
            kin = robot.kinematics(q)
            if label == "t = 0" and len(robot.point_names) <= 8:  # more labels would hide the robot
                labels.append((ax, kin.points * 1e3, robot.point_names))
            for a, b, link in zip(kin.segment_start, kin.segment_end, robot.links, strict=True):
                capsule.draw(ax, np.concatenate([a, b, [link.radius]]), color)
                seg = np.array([a, b]) * 1e3
                ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], "-", color=color, linewidth=1)
            ax.plot([], [], "-", color=color, linewidth=6, alpha=0.4, label=label)
        ax.plot([], [], "o", color="tab:red", alpha=0.4, label="obstacles at t = 0")
        if moving:
            ax.plot([], [], "o", color="tab:orange", alpha=0.4, label=f"moving obstacles at t = {res.t[-1]:g} s")
        left_out = len(scenario.obstacles) - len(drawn)
        ax.set_title(res.controller + (f" (the {len(drawn)} closest of {len(scenario.obstacles)} obstacles)"
                                       if left_out else ""), fontsize=10)  # fmt: skip
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_zlabel("z [mm]")
        ax.legend(fontsize=8, loc="upper left")
        ax.set_autoscale_on(True)
        ax.autoscale_view()
        try:
            ax.set_box_aspect((1, 1, 1))
            limits = np.array([ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()])
            centre, half = limits.mean(axis=1), (limits[:, 1] - limits[:, 0]).max() / 2
            ax.set_xlim3d(centre[0] - half, centre[0] + half)
            ax.set_ylim3d(centre[1] - half, centre[1] + half)
            ax.set_zlim3d(centre[2] - half, centre[2] + half)
        except AttributeError:  # pragma: no cover - old matplotlib
            pass
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.04, top=0.92, wspace=0.08)  # titles inside the figure
    for ax, points, names in labels:  # the frames' names, but none on top of another (the Panda's hand and tcp)
        for k in spread_labels(_on_screen(ax, points), LABEL_SPACING_PX):
            ax.text(*points[k], f" {names[k]}", fontsize=7, color="tab:blue")
    return save_figure(fig, path)


#: The least distance [px, at the figure's own dpi of 100; 120 in the saved file] between two frame labels of scene.png.
LABEL_SPACING_PX = 30.0


def _on_screen(ax: Any, points: np.ndarray) -> np.ndarray:
    """Where 3-D ``points`` (K, 3) of a 3-D panel land on the figure [px] (at the figure's dpi)."""
    from mpl_toolkits.mplot3d import proj3d

    x, y, _ = proj3d.proj_transform(points[:, 0], points[:, 1], points[:, 2], ax.get_proj())
    return ax.transData.transform(np.column_stack([x, y]))


def spread_labels(xy: np.ndarray, spacing: float) -> list[int]:
    """The labels kept, in order: each at least ``spacing`` from every one kept before it (``xy`` (K, 2))."""
    kept: list[int] = []
    for k, p in enumerate(xy):
        if all(np.hypot(*(p - xy[j])) >= spacing for j in kept):
            kept.append(k)
    return kept
