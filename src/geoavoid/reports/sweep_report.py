"""The report of a sweep: ``report.md`` and its figures, from the table of every run."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..files import write_text  # noqa: E402
from .figures import save_figure  # noqa: E402


def _axis_columns(table: Any) -> list[str]:
    return [c for c in table.columns if c.startswith("axis:")]


def _scalar(value: Any) -> float | None:
    """An axis cell as a number, or None (a list, a string)."""
    v = value
    if isinstance(value, str):  # a JSON text (a mapping), or a plain string
        try:
            v = json.loads(value)
        except ValueError:
            return None
    numeric = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))
    return float(v) if numeric else None


#: The unit of a swept key by its last name, in the base config's length unit L (``units``); keys not listed
#: are shown without one.
_UNITS = {"threshold": "L", "radius": "L", "safe_distance": "L", "influence_distance": "L", "center": "L",
          "half_extents": "L", "base": "L", "top": "L", "start": "L", "end": "L", "point": "L", "offset": "L",
          "margin": "L", "kp": "L^-2", "xi": "L/s", "velocity": "L/s, rad/s", "gamma": "1/s", "feedback_gain": "1/s",
          "k": "rad^2/s", "dt": "s", "duration": "s", "initial_joints": "rad", "weight": "-", "mu": "-",
          "epsilon": "-", "jitter": "L", "amplitude": "L", "frequency": "Hz"}  # fmt: skip


def axis_label(column: str, units: str) -> str:
    """``axis:potential.kp`` as ``potential.kp [mm^-2]`` in the base config's length unit ``units``."""
    key = column.removeprefix("axis:")
    last = key.split(".")[-1].split("[")[0]
    unit = _UNITS.get(last)
    return f"{key} [{unit.replace('L', units)}]" if unit else key


def log_spaced(values: Sequence[float]) -> bool:
    """Whether an axis reads best on a log scale.

    Positive values spanning at least a decade, spaced more evenly in log than
    linearly (a grid of 1e-5, 1e-4, 1e-3; random draws from ``log: true``).
    """
    x = np.unique(np.asarray(values, dtype=float))
    if len(x) < 3 or x[0] <= 0 or x[-1] / x[0] < 10:
        return False
    lin, log = np.diff(x), np.diff(np.log(x))
    return float(np.std(log) / np.mean(log)) < float(np.std(lin) / np.mean(lin))


def colour_range(values: np.ndarray, centred: bool) -> tuple[float, float, bool]:
    """(vmin, vmax, constant) of a heat map's colour bar.

    Symmetric about 0 when ``centred``; a constant field gets a range of
    +-10 % around its value (+-1 around 0), which keeps the sign of the value
    (a constant speed's bar shows no negative speeds), and is said to be
    constant.
    """
    lo, hi = float(np.nanmin(values)), float(np.nanmax(values))
    if hi - lo <= 1e-12 * max(1.0, abs(hi)):
        pad = abs(hi) * 0.1 if hi != 0.0 else 1.0
        return lo - pad, hi + pad, True
    if centred:
        span = max(abs(lo), abs(hi))
        return -span, span, False
    return lo, hi, False


def _shown_path(path: Path) -> str:
    """``path`` from the working directory when it lies under it, else absolute."""
    resolved = path.resolve()
    try:
        return resolved.relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return str(resolved)


def _stat(f: Any, x: Any, *args: Any) -> float:
    return float(f(x, *args)) if len(x) else float("nan")


def write_report(cfg: Any, table: Any, out_dir: Path, rejected: Sequence[tuple] = (),
                 base_path: Path | None = None) -> list[Path]:  # fmt: skip
    """``report.md`` (per controller: runs, collision-free rate, distributions) and the figures; their paths.

    ``rejected``: the draws a ``moving_spheres`` generator rejected as
    unavoidable, (scene, draw, sphere, link, time [s], overlap [m]) each.
    ``base_path``: the base config as the sweep resolved it, named in the
    report from the working directory (``cfg.base`` is relative to the sweep
    config, which a reader of the report does not have beside it).
    """
    ok = table[table["status"] != "error"]
    verified = "verified_penetrates" in table.columns
    gap_column = "verified_min_gap_m" if verified else "min_gap_m"
    contact_column = "verified_penetrates" if verified else "penetrates"
    tolerance = getattr(cfg, "target_tolerance", None)
    success_head = " success |" if tolerance is not None else ""
    # A reach's largest error is its distance at the start, the same for every controller: its final one tells
    # them apart (and is what success reads); a followed path's largest error is its tracking error.
    error_column, error_label = (("final_ee_error_m", "final ee err") if tolerance is not None
                                 else ("max_ee_error_m", "max ee err"))  # fmt: skip
    generator = cfg.generator
    base = cfg.base if base_path is None else _shown_path(base_path)
    if generator is not None and generator.kind == "moving_spheres":
        source = (f"- base config: `{base}`; generator moving_spheres: {generator.scenarios} scenes, seed "
                  f"{generator.seed}, centres jittered by up to {generator.jitter:g} per axis, speeds "
                  f"{generator.speed[0]:g}-{generator.speed[1]:g}, directions within {generator.cone_deg:g} deg")
    elif cfg.base:
        source = f"- base config: `{base}`; {cfg.mode} over {', '.join(f'`{a.key}`' for a in cfg.axes)}"
    else:
        source = (f"- generator: {generator.kind}, {generator.scenarios} scenarios, "
                  f"seed {generator.seed}, {generator.duration} s each")
    lines = [f"# Sweep {cfg.name or ''}".rstrip(), "", cfg.description, "", source,
             f"- {table['run'].nunique()} variations x controllers = {len(table)} rows; "
             f"{int((table['status'] == 'error').sum())} error rows", "",
             f"| controller | runs | collision-free | rate | min gap p5 / median [mm] | {error_label} median [mm] "
             "| peak qdot norm median [rad/s] | solve time median [us] |" + success_head,
             "|---|---:|---:|---:|---:|---:|---:|---:|" + "---:|" * bool(success_head)]  # fmt: skip
    for controller, group in ok.groupby("controller", sort=False):
        gap = group[gap_column].astype(float).dropna() * 1e3  # runs without a pair have no gap
        contact = group[contact_column].astype(bool)
        free = int((~contact).sum())
        success = ""
        if tolerance is not None:
            reached = group["final_ee_error_m"].astype(float) <= tolerance
            success = f" {int((reached & ~contact).sum())} ({(reached & ~contact).mean():.1%}) |"
        lines.append(
            f"| {controller} | {len(group)} | {free} | {free / max(len(group), 1):.1%} | "
            f"{_stat(np.percentile, gap, 5):.1f} / {_stat(np.median, gap):.1f} | "
            f"{np.median(group[error_column].astype(float)) * 1e3:.2f} | "
            f"{np.median(group['max_qdot_norm_rad_s'].astype(float)):.2f} | "
            f"{np.median(group['solve_time_median_s'].astype(float)) * 1e6:.0f} |{success}"
        )
    lines += ["", "Solve time: per run, the median over its steps of the step's `solve_time` (as in the run's time "
                  "series): for a QP the solver's call (daqp's C entry where the step runs compiled), for min-norm and "
                  "gradient projection the compiled step (distances, eq. 16 and the solve; on the Python path the "
                  "solve alone): the modes' times are not the same measure."]  # fmt: skip
    if verified:
        disagreement = ok["verified_disagreement_m"].astype(float).max()
        lines += ["", f"Contacts and gaps as coal measures them on the replayed trajectories, between samples too "
                      f"(`geoavoid verify`); coal and the recorded gaps agree to {disagreement:.1e} m at the samples."]
    if tolerance is not None:
        lines += ["", f"Success: no contact in the run and the first task's final error within "
                      f"{tolerance * 1e3:g} mm."]
    if generator is not None and generator.kind == "moving_spheres":
        if generator.avoidable_only:
            lines += ["", f"Unavoidable draws redrawn: {len(rejected)}" + (":" if rejected else " (every first draw "
                      "was avoidable).")]  # fmt: skip
            lines += [f"- scene {i} draw {k}: sphere `{sphere}` certainly touches `{link}` at t = {t:.3f} s (at "
                      f"least {overlap * 1e3:.1f} mm of overlap: its centre passes a point of that capsule that no "
                      "joint moves), drawn again" for i, k, sphere, link, t, overlap in rejected]  # fmt: skip
        else:
            lines += ["", "Every draw kept (avoidable_only: false): some scenes may be unavoidable for any controller."]
    errors = table[table["status"] == "error"]
    if len(errors):
        lines += ["", "## Errors", ""]
        lines += [f"- run {r['run']} {r['controller']}: {r['error']}" for _, r in errors.iterrows()]
    figures = [save_figure(fig, out_dir / f"{name}.png") for name, fig in draw_figures(cfg, ok)]
    if figures:
        lines += ["", "## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figures]
    return [write_text(out_dir / "report.md", "\n".join(lines) + "\n"), *figures]


def _distribution(ok: Any, column: str = "min_gap_m") -> Any:
    """The minimum gap of every run (``column``), per controller (box and whiskers p1-p99), with the contact line."""
    controllers = list(dict.fromkeys(ok["controller"]))
    data = [ok[ok["controller"] == c][column].astype(float).dropna().to_numpy() * 1e3 for c in controllers]
    fig, ax = plt.subplots(figsize=(1.4 * len(controllers) + 2, 4))
    ax.boxplot(data, whis=(1, 99))
    ax.set_xticks(range(1, len(controllers) + 1), controllers, rotation=20, ha="right", fontsize=8)
    ax.axhline(0.0, color="k", linewidth=0.8)
    ax.set_ylabel("minimum gap of a run [mm] (0 = contact)")
    if column.startswith("verified"):
        ax.set_title("measured by coal on the replayed runs, between samples too", fontsize=9)
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    return fig


def draw_figures(cfg: Any, ok: Any) -> list[tuple[str, Any]]:
    """The report's figures as (file stem, matplotlib Figure), drawn from ``ok`` (the table's rows that ran).

    A generated family: ``min_gap_by_controller`` (each run's minimum gap, coal's
    where verified). A grid of two or more numeric axes: ``heatmap_min_gap`` and
    ``heatmap_peak_speed`` over the first two (the worst over the others). Any
    numeric axis: ``collision_free_rate`` against the first (a log axis when its
    values are log-spaced).
    """
    if ok.empty:
        return []
    if getattr(cfg, "generator", None) is not None:  # random scenarios: the distribution is the figure
        column = "verified_min_gap_m" if "verified_min_gap_m" in ok.columns else "min_gap_m"
        return [("min_gap_by_controller", _distribution(ok, column))]
    axes = _axis_columns(ok)
    numeric = [a for a in axes if all(_scalar(v) is not None for v in ok[a])]
    out: list[tuple[str, Any]] = []
    if not numeric or ok.empty:
        return out
    controllers = list(dict.fromkeys(ok["controller"]))
    units = str(ok["units"].iloc[0]) if "units" in ok.columns else "m"
    if cfg.mode == "grid" and len(numeric) >= 2:  # heat maps of the first two numeric axes
        ax_x, ax_y = numeric[:2]
        xs = sorted({_scalar(v) for v in ok[ax_x]})
        ys = sorted({_scalar(v) for v in ok[ax_y]})
        for column, label, name in (("min_gap_m", "min gap [mm]", "heatmap_min_gap"),
                                    ("max_qdot_norm_rad_s", "peak |qdot| [rad/s]", "heatmap_peak_speed")):  # fmt: skip
            fig, grid = plt.subplots(1, len(controllers), figsize=(4 * len(controllers) + 1, 3.6), squeeze=False)
            for c, controller in enumerate(controllers):
                group = ok[ok["controller"] == controller]
                values = np.full((len(ys), len(xs)), np.nan)
                for _, row in group.iterrows():
                    v = float(row[column]) * (1e3 if column == "min_gap_m" else 1.0)
                    i, j = ys.index(_scalar(row[ax_y])), xs.index(_scalar(row[ax_x]))
                    worst = min if column == "min_gap_m" else max  # over the other axes: the worst case
                    values[i, j] = v if np.isnan(values[i, j]) else worst(values[i, j], v)
                ax = grid[0][c]
                cmap = "RdYlGn" if column == "min_gap_m" else "viridis"
                vmin, vmax, constant = colour_range(values, centred=column == "min_gap_m")  # gap 0 in the middle
                im = ax.imshow(values, origin="lower", aspect="auto", cmap=cmap, vmin=vmin, vmax=vmax)
                ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs], rotation=45, fontsize=7)
                ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys], fontsize=7)
                ax.set_xlabel(axis_label(ax_x, units) + (" (log-spaced)" if log_spaced(xs) else ""), fontsize=8)
                ax.set_ylabel(axis_label(ax_y, units) + (" (log-spaced)" if log_spaced(ys) else ""), fontsize=8)
                ax.set_title(controller + (f": constant, {np.nanmax(values):.3g} everywhere" if constant else ""),
                             fontsize=9)  # fmt: skip
                for i in range(len(ys)):
                    for j in range(len(xs)):
                        if not np.isnan(values[i, j]):
                            r, g, b, _ = im.cmap(im.norm(values[i, j]))  # white on dark cells, black on light
                            ink = "white" if 0.299 * r + 0.587 * g + 0.114 * b < 0.5 else "black"
                            ax.text(j, i, f"{values[i, j]:.0f}" if column == "min_gap_m" else f"{values[i, j]:.1f}",
                                    ha="center", va="center", fontsize=7, color=ink)  # fmt: skip
                fig.colorbar(im, ax=ax, label=label)
            others = f" (worst over {', '.join(a[5:] for a in numeric[2:])})" if len(numeric) > 2 else ""
            fig.suptitle(f"{label} per controller{others}", fontsize=10)
            fig.tight_layout()
            out.append((name, fig))
    axis = numeric[0]  # the collision-free rate against the first numeric axis
    fig, ax = plt.subplots(figsize=(6, 4))
    for controller in controllers:
        group = ok[ok["controller"] == controller]
        x = np.array([_scalar(v) for v in group[axis]])
        free = ~group["penetrates"].astype(bool).to_numpy()
        values = sorted(set(x))
        if len(values) > 12:  # random axes: bins (log-spaced bins on a log axis)
            if log_spaced(values):
                edges = np.geomspace(min(values), max(values), 9)
                centre = np.sqrt(edges[1:] * edges[:-1])
            else:
                edges = np.linspace(min(values), max(values), 9)
                centre = 0.5 * (edges[1:] + edges[:-1])
            rate = [free[(x >= lo) & (x <= hi)].mean() if np.any((x >= lo) & (x <= hi)) else np.nan
                    for lo, hi in zip(edges[:-1], edges[1:], strict=True)]  # fmt: skip
            ax.plot(centre, rate, "o-", label=controller)
        else:
            ax.plot(values, [free[x == v].mean() for v in values], "o-", label=controller)
    all_x = [_scalar(v) for v in ok[axis]]
    if log_spaced(all_x):
        ax.set_xscale("log")
    ax.set_xlabel(axis_label(axis, units))
    ax.set_ylabel("collision-free rate [-]")
    ax.set_ylim(-0.05, 1.05)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out.append(("collision_free_rate", fig))
    return out
