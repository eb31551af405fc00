"""Command line: ``geoavoid run CONFIG [--out DIR]``, ``geoavoid compare CONFIG [--out DIR]``.

Exit status: 0 on success, 2 on invalid input (one line on stderr naming the
file, the key and what was expected), 1 on any other failure.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ._version import __version__
from .exceptions import ConfigError, GeoavoidError

# The commands import what they use when they run (numba, Pinocchio, the figures): `geoavoid --help` and a
# mistyped command answer at once, and an interrupt during those imports is one line like any other.

logger = logging.getLogger(__name__)


def run(config: str, out: str | None, quiet: bool = False, html: bool = True, verify: bool = False,
        html_frames: int | None = None, html_controllers: list[str] | None = None) -> int:  # fmt: skip
    """``geoavoid run``: every controller of the config on its scenario."""
    from ._kernel_cache import cache_is_cold
    from .config import build_controllers, build_scenario, load_config, load_warnings
    from .files import folder_lock
    from .reports.forked import Drawer
    from .reports.output import import_figures
    from .reports.view import select_controllers

    drawer = Drawer(import_figures)  # imports matplotlib beside the loading and the simulations (reports/forked.py)
    try:
        cfg = load_config(config)
        scenario = build_scenario(cfg, config)
        controllers = build_controllers(cfg, config, scenario.robot.nv)
        if html:  # a page option that names no controller of the config ends here, before any simulation
            select_controllers([c.name for c in controllers], html_controllers)
        out_dir = Path(out) if out else Path("results") / Path(config).stem
        with folder_lock(out_dir, f"run {config}"):  # the folder is writable and ours before any compile or run
            if cache_is_cold():  # said before the warnings: their pair evaluation is the first to compile
                print("compiling kernels (first run: about 8-13 s on two cores for the paper's scene, up to about a "
                      "minute for task stacks, QPs and every shape; cached for later runs)...", file=sys.stderr,
                      flush=True)  # fmt: skip
            for line in load_warnings(cfg, scenario, config):
                print(f"warning: {line}", file=sys.stderr)
            return _run_into(out_dir, cfg, scenario, controllers, config, quiet, html, verify,
                             {"html_frames": html_frames, "html_controllers": html_controllers}, drawer)  # fmt: skip
    finally:
        drawer.close()


def _run_into(out_dir: Path, cfg: Any, scenario: Any, controllers: list, config: str, quiet: bool, html: bool,
              verify: bool, page: dict[str, Any] | None = None, drawer: Any = None) -> int:  # fmt: skip
    """The simulations of ``geoavoid run`` and their files, in the locked ``out_dir``."""
    from .engine.simulation import simulate
    from .progress import Progress
    from .reports.output import write_run
    from .reports.summary_table import summary_table

    results = []
    for controller in controllers:
        results.append(simulate(scenario, controller, Progress(controller.name, quiet=quiet)))
    write_run(out_dir, scenario, results, config, paper_figure=cfg.paper_figure, html=html, drawer=drawer,
              **(page or {}))  # fmt: skip
    print(summary_table(results))
    for res in results:
        note = res.notes()
        if note and not res.stopped:
            print(f"note: {res.controller}: {note}")
    print(f"results written to {out_dir}/")
    if verify:
        verify_command(str(out_dir))
    stopped = [res for res in results if res.stopped]
    for res in stopped:
        print(f"error: {res.controller}: {res.stopped}", file=sys.stderr)
    return 1 if stopped else 0


def compare(config: str, out: str | None, quiet: bool = False) -> int:
    """``geoavoid compare``: the matrix of a comparison config, resumable."""
    from .files import folder_lock
    from .studies.comparison import prepare
    from .studies.comparison_folder import write_comparison

    comparison = prepare(config)
    out_dir = Path(out) if out else Path("results") / Path(config).stem
    with folder_lock(out_dir, f"compare {config}"):
        return write_comparison(comparison, config, out_dir, quiet)


def view(out_dir: str, open_browser: bool = True, row: str | None = None, frames: int | None = None,
         controllers: list[str] | None = None) -> int:  # fmt: skip
    """``geoavoid view RESULTS_DIR [--row NAME]``: write (or refresh) the 3-D page of a run, compare or sweep folder.

    A run folder gives ``scene.html`` from its saved time series; a compare
    folder the page of one row (``scenario/controller[/solver[/settings]]``)
    from its saved trajectory, ``scene_<row>.html``; a sweep folder the page
    of one row (``run:controller``), simulated again from the sweep's config
    (a sweep keeps metrics, not trajectories), ``scene_<run>_<controller>.html``.
    """
    from .folders import add_to_manifest
    from .reports.view import MAX_FRAMES, load_run, write_scene_html
    from .studies.comparison_folder import load_compare_row

    folder = Path(out_dir)
    label = ""  # what a sweep row varies, in the page's title
    if (folder / "summary.json").is_file():
        scenario, results, warnings = load_run(folder)
        name = "scene.html"
    elif (folder / "results.parquet").is_file() or (folder / "rows").is_dir():
        from .studies.sweep import load_sweep_row

        scenario, results, warnings, name, label = load_sweep_row(folder, row)
    else:
        scenario, results, warnings, name = load_compare_row(folder, row)
    for line in warnings:
        print(f"warning: {line}", file=sys.stderr)
    page = write_scene_html(folder / name, scenario, results, frames or MAX_FRAMES, controllers, label)
    if (folder / "manifest.json").is_file():
        add_to_manifest(folder, page.name)
    print(f"wrote {page}" + (f" ({label})" if label else ""))
    if open_browser:
        import webbrowser

        try:
            opened = webbrowser.get() is not None and webbrowser.open(page.resolve().as_uri())
        except webbrowser.Error:
            opened = False
        if not opened:
            print("no browser found here: open the page by hand", file=sys.stderr)
    return 0


def verify_command(results: str) -> int:
    """``geoavoid verify``: the run's trajectories replayed and every pair measured with coal (``verify.json``)."""
    from .studies.verify import verify_run, verify_table

    report = verify_run(results)
    for line in report["warnings"]:
        print(f"warning: {line}", file=sys.stderr)
    print(verify_table(report))
    for name, v in report["controllers"].items():
        if v["penetrates"]:
            print(f"note: {name}: coal finds {v['min_gap_pair']} in contact ({v['min_gap_m'] * 1e3:.3f} mm at "
                  f"t = {v['min_gap_t']:.3f} s)")  # fmt: skip
        over = sorted({j for what in ("speed", "acceleration") if v["joints"][what]
                       for j in v["joints"][what]["joints_over_limit"]})  # fmt: skip
        if over:
            print(f"note: {name}: joints over a speed or acceleration limit in the trajectory: {', '.join(over)}")
    print(f"verification written to {Path(results) / 'verify.json'}")
    return 0


def acm_command(config: str, samples: int, seed: int, out: str | None) -> int:
    """``geoavoid acm``: the allowed-collision matrix of the config's robot, written as SRDF."""
    from .config import build_scenario, load_config
    from .studies.acm import acm_summary, allowed_collisions, srdf_text, write_srdf

    if samples < 1:
        raise ConfigError(f"--samples {samples}", "", "expected at least 1 random configuration")
    cfg = load_config(config)
    scenario = build_scenario(cfg, config)
    robot = scenario.robot
    disabled = allowed_collisions(robot, scenario.q0, samples, seed)
    path = Path(out) if out else Path("results") / Path(config).stem / "acm.srdf"
    write_srdf(path, srdf_text(robot.model.name or scenario.name, disabled, samples, seed))
    print(acm_summary(disabled, len({lk.body or lk.name for lk in robot.links})))
    print(f"SRDF written to {path} (use it as robot.srdf with self_collision: {{pairs: auto}})")
    return 0


def links_command(config: str) -> int:
    """``geoavoid links``: the config's capsule links (those fitted to meshes included) as a ``links:`` block."""
    from .config import build_scenario, load_config
    from .reports.output import links_block

    cfg = load_config(config)
    scenario = build_scenario(cfg, config)
    print(links_block(scenario.robot, f"the capsules of {config} (fitted ones contain every vertex of their meshes)"))
    return 0


def sweep_command(config: str, out: str | None, scheduler: str | None, workers: int | None, quiet: bool) -> int:
    """``geoavoid sweep``: every variation of a sweep config on Dask; resumable."""
    from .progress import Progress
    from .studies.sweep import sweep

    out_dir = Path(out) if out else Path("results") / Path(config).stem
    summary = sweep(config, out_dir, scheduler, workers, progress=Progress("sweep", unit="batches", quiet=quiet))
    resumed = f" ({summary['resumed_batches']} batches were already there)" if summary["resumed_batches"] else ""
    print(f"{summary['runs']} variations, {summary['rows']} rows in {summary['batches']} batches{resumed}; "
          f"results written to {out_dir}/")  # fmt: skip
    return 0


def _is_file(path: Path) -> bool:
    """Whether ``path`` is there and not a folder (a name the system refuses is the folder lock's to report)."""
    try:
        return path.exists() and not path.is_dir()
    except OSError:
        return False


def _page_options(parser: argparse.ArgumentParser) -> None:
    """``--html-frames N`` and ``--html-controllers a,b``: what goes in the 3-D page (its size follows)."""
    parser.add_argument("--html-frames", type=_positive, help="the most frames of scene.html (default 500)")
    parser.add_argument("--html-controllers", type=lambda s: [n.strip() for n in s.split(",") if n.strip()],
                        help="the controllers drawn in scene.html, comma-separated (default all)")  # fmt: skip


def _positive(text: str) -> int:
    """An argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1; got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1; got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``geoavoid`` command."""
    parser = argparse.ArgumentParser(
        prog="geoavoid", description="Obstacle avoidance for redundant arms: run and compare controllers."
    )
    parser.add_argument("--version", action="version", version=f"geoavoid {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p_run = sub.add_parser("run", help="run every controller of a config on its scenario")
    p_run.add_argument("config", help="YAML config file")
    p_run.add_argument("--out", help="output folder (default results/<config stem>/)")
    p_run.add_argument("--quiet", action="store_true", help="no progress bars")
    p_run.add_argument("--no-html", action="store_true", help="do not write scene.html (the 3-D page)")
    _page_options(p_run)
    p_run.add_argument("--verify", action="store_true", help="then verify the run with coal (geoavoid verify)")
    p_cmp = sub.add_parser("compare", help="run a matrix of scenarios x controllers x solvers and report")
    p_cmp.add_argument("config", help="YAML comparison config")
    p_cmp.add_argument("--out", help="output folder (default results/<config stem>/)")
    p_cmp.add_argument("--quiet", action="store_true", help="no progress bars")
    p_sw = sub.add_parser("sweep", help="run every variation of a sweep config on Dask (resumable)")
    p_sw.add_argument("config", help="YAML sweep config")
    p_sw.add_argument("--out", help="output folder (default results/<config stem>/)")
    p_sw.add_argument("--scheduler", help="a Dask scheduler address, e.g. tcp://host:8786 (default "
                      "DASK_SCHEDULER_ADDRESS, else a local cluster)")  # fmt: skip
    p_sw.add_argument("--workers", type=_positive, help="workers of the local cluster (default: one per core)")
    p_sw.add_argument("--quiet", action="store_true", help="no progress bar")
    p_ver = sub.add_parser("verify", help="replay a run folder's trajectories and measure every pair with coal")
    p_ver.add_argument("results", help="the output folder of geoavoid run")
    p_acm = sub.add_parser("acm", help="compute the allowed-collision matrix of a config's robot, as SRDF")
    p_acm.add_argument("config", help="YAML config file")
    p_acm.add_argument("--samples", type=_positive, default=10_000, help="random configurations (default 10000)")
    p_acm.add_argument("--seed", type=int, default=0, help="seed of the random configurations (default 0)")
    p_acm.add_argument("--out", help="the SRDF file to write (default results/<config stem>/acm.srdf)")
    p_links = sub.add_parser("links", help="print a config's capsule links (fitted to meshes too) as a links: block")
    p_links.add_argument("config", help="YAML config file")
    p_view = sub.add_parser("view", help="write the 3-D page of a run, compare or sweep folder, and open it")
    p_view.add_argument("results", help="the output folder of geoavoid run, compare or sweep")
    p_view.add_argument("--row", help="compare: scenario/controller[/solver[/settings]]; sweep: run:controller "
                        "(without it, the rows are listed)")  # fmt: skip
    p_view.add_argument("--no-open", action="store_true", help="write the page, do not open a browser")
    _page_options(p_view)
    return parser


def _on_interrupt(signum: int, frame: Any) -> None:
    """SIGINT: note it, then interrupt as Python does (a library may turn the KeyboardInterrupt into its own error)."""
    _INTERRUPTED.append(signum)
    raise KeyboardInterrupt


_INTERRUPTED: list[int] = []

#: What an interrupted command prints, its one line (exit 130).
INTERRUPTED_LINE = "interrupted: files already written are complete; run the same command again to resume"


def _interrupt_again(previous: Any) -> Any:
    """``sys.unraisablehook`` for a command: a KeyboardInterrupt that Python ignored is raised again later.

    Python ignores what a finalizer (``__del__``, a weakref callback) or an
    at-fork callback raises and prints its traceback: a Ctrl-C that landed
    there was lost, and ``geoavoid run`` went on to the end with exit 0 (seen
    once under load in the test suite). This hook prints nothing for it and
    has the next progress report raise it (every sample of a simulation,
    :func:`~geoavoid.progress.interrupt_at_next_report`); :func:`main` says it
    at the end if no report came. Raising again from here, or sending SIGINT
    again, would land in this hook's own frame, where Python ignores it too.
    Every other unraisable exception goes to ``previous``.
    """
    from .progress import interrupt_at_next_report

    def hook(unraisable: Any) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            interrupt_at_next_report()
            return
        previous(unraisable)

    return hook


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``geoavoid`` command."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    _INTERRUPTED.clear()
    import signal
    import threading

    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, _on_interrupt) if main_thread else None
    unraisable = sys.unraisablehook
    if main_thread:
        sys.unraisablehook = _interrupt_again(unraisable)
    try:
        code = _command(args)
        if _INTERRUPTED and code == 0:  # an interrupt that was caught, or ignored, and the command went on: said
            print(INTERRUPTED_LINE, file=sys.stderr)
            return 130
        return code
    except Exception:
        # An interrupt that a library raised again as its own error (pydantic-core building a schema during the
        # imports turns it into a SchemaError): still one line and 130.
        if _INTERRUPTED:
            print(INTERRUPTED_LINE, file=sys.stderr)
            return 130
        raise
    finally:
        if main_thread:
            signal.signal(signal.SIGINT, previous)
            sys.unraisablehook = unraisable
            from .progress import interrupt_at_next_report

            interrupt_at_next_report(False)  # nothing pending for a later command in this process


def _command(args: argparse.Namespace) -> int:
    """The command of ``args``, its errors as one line and an exit status."""
    try:
        out = getattr(args, "out", None)
        if out is not None and args.command != "acm" and _is_file(Path(out)):
            raise ConfigError(f"--out {out}", "", "is a file; expected a folder (new or existing) for the results")
        if args.command == "run":
            return run(args.config, args.out, args.quiet, not args.no_html, args.verify, args.html_frames,
                       args.html_controllers)  # fmt: skip
        if args.command == "links":
            return links_command(args.config)
        if args.command == "acm":
            return acm_command(args.config, args.samples, args.seed, args.out)
        if args.command == "verify":
            return verify_command(args.results)
        if args.command == "sweep":
            return sweep_command(args.config, args.out, args.scheduler, args.workers, args.quiet)
        if args.command == "view":
            return view(args.results, not args.no_open, args.row, args.html_frames, args.html_controllers)
        if args.command == "compare":
            return compare(args.config, args.out, args.quiet)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(INTERRUPTED_LINE, file=sys.stderr)
        return 130
    except GeoavoidError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # the reader of stdout left (`geoavoid run ... | head`): the files are written
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # no second traceback when Python flushes stdout at exit
        return 141  # 128 + SIGPIPE, what a shell reports for a command whose pipe closed
    except OSError as err:  # a storage fault while writing (a full disk, a folder made read-only): one line
        where = err.filename or "the results"
        print(f"error: {where}: cannot write ({err.strerror or err}); the files written before are complete",
              file=sys.stderr)  # fmt: skip
        return 1
    return 1


def entry() -> None:
    """The ``geoavoid`` console script and ``python -m geoavoid``: :func:`main`, then a quick exit.

    Once the command has returned, the process ends without the interpreter's
    finalization of every module and object, which took about 0.6 s of a warm
    ``geoavoid run configs/paper_simulation.yaml`` (2.6 s against 3.2 s on the
    2-core machine of docs/first_result.md, alternating). What an exit must do
    is done first, as ``sys.exit`` would: the atexit handlers (logging's,
    multiprocessing's for its children, tempfile's and Dask's), then flushing
    stdout and stderr (a failed flush exits 120, as Python does). While a
    thread that is not a daemon still runs, or when the command raised, Python
    exits as usual.
    """
    import atexit
    import threading

    code = main()
    if any(t.is_alive() and not t.daemon for t in threading.enumerate() if t is not threading.main_thread()):
        sys.exit(code)  # Python waits for such a thread at its exit (daemon threads it does not wait for)
    atexit._run_exitfuncs()
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except OSError:
        code = 120
    os._exit(code)


if __name__ == "__main__":  # pragma: no cover
    entry()
