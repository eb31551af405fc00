"""Progress on stderr: a tqdm bar on a terminal, one final line elsewhere, nothing with --quiet."""

from __future__ import annotations

import io

import pytest
from conftest import CONFIGS

from geoavoid.cli import main
from geoavoid.progress import Progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_terminal_gets_a_tqdm_bar_with_what_runs_now(monkeypatch):
    monkeypatch.setenv("COLUMNS", "120")  # a terminal wide enough for the description (not the one running pytest)
    stream = _Terminal()
    progress = Progress("compare", unit="runs", stream=stream)
    for done in range(1, 5):
        progress.describe(f"paper / qp / solver{done}")
        progress(done, 4)
    text = stream.getvalue()
    assert "\r" in text and "4/4" in text and "100%" in text  # tqdm's bar, refreshed in place
    assert "paper / qp / solver4" in text


def test_no_terminal_one_final_line_and_quiet_nothing():
    stream = io.StringIO()
    progress = Progress("gradient_projection", stream=stream)
    for done in range(1, 402):
        progress(done, 401)
    assert stream.getvalue() == f"{'gradient_projection':<28} done (401 samples)\n"
    quiet = io.StringIO()
    silent = Progress("gp", stream=quiet, quiet=True)
    for done in range(1, 4):
        silent(done, 3)
    assert quiet.getvalue() == ""


@pytest.mark.slow
def test_quiet_run_prints_no_progress(tmp_path, capsys):
    assert main(["run", str(CONFIGS / "paper_simulation.yaml"), "--out", str(tmp_path), "--quiet"]) == 0
    err = capsys.readouterr().err
    # Nothing on stderr but, on a cold numba cache, the one compile note (no bar, no per-controller line).
    lines = [line for line in err.splitlines() if not line.startswith("compiling kernels (first run")]
    assert lines == [], err


@pytest.mark.slow
def test_the_compile_note_comes_before_the_first_compile(tmp_path, capsys, monkeypatch):
    """On a cold numba cache the note is on stderr before anything compiles: the load warnings' pair evaluation is
    the first compiled call of a run (it compiled about 12 s without a word before the note moved up)."""
    import geoavoid._kernel_cache as compiled
    import geoavoid.config as config

    monkeypatch.setattr(compiled, "cache_is_cold", lambda folder=None: True)
    seen: list[str] = []
    real = config.load_warnings

    def warnings(*args, **kwargs):
        seen.append(capsys.readouterr().err)  # what stderr had said when the first compiled call was made
        return real(*args, **kwargs)

    monkeypatch.setattr(config, "load_warnings", warnings)
    assert main(["run", str(CONFIGS / "paper_simulation.yaml"), "--out", str(tmp_path), "--quiet", "--no-html"]) == 0
    assert len(seen) == 1 and seen[0].startswith("compiling kernels (first run"), seen
    assert "compiling kernels" not in capsys.readouterr().err  # said once


def test_a_bar_leaves_no_thread_behind():
    """tqdm's monitor thread is off: a run on a terminal still forks its figures (a process with threads does not)."""
    import threading

    before = threading.active_count()
    progress = Progress("gp", stream=_Terminal())
    for done in range(1, 4):
        progress(done, 3)
    assert "tqdm_monitor" not in [t.name for t in threading.enumerate()]
    assert threading.active_count() == before


def test_the_cold_cache_probe_looks_where_numba_caches_the_pair_kernel(tmp_path):
    """``cache_is_cold`` looks for the index file numba itself names for ``evaluate_pairs`` (a module moved into a
    folder moved its cache: the probe then said cold on every run and printed the compile note each time)."""
    numba = pytest.importorskip("numba")
    from pathlib import Path

    from geoavoid._kernel_cache import cache_folder, cache_is_cold
    from geoavoid.collision.pairs import evaluate_pairs

    assert isinstance(evaluate_pairs, numba.core.dispatcher.Dispatcher)
    index = Path(evaluate_pairs._cache._cache_file._index_path)  # numba's own name for the kernel's cache index
    assert index.is_relative_to(cache_folder())  # the user's cache folder of this code, not __pycache__
    assert cache_is_cold(tmp_path)  # nothing there
    copy = tmp_path / index.relative_to(cache_folder())
    copy.parent.mkdir(parents=True)
    copy.write_bytes(b"")
    assert not cache_is_cold(tmp_path)  # the same file under another root: the probe found it
