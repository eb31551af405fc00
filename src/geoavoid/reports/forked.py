"""Writing some of a run's files in other processes: the figures are drawn while the parent writes the rest.

On Linux with more than one CPU, :func:`start` forks children that run the
writers they are given, one per CPU beside the parent's (the writers dealt out
in turn: each reads the run and writes its own files, nothing else), and each
reports the paths it wrote, or the error that stopped it, through a pipe;
:meth:`Pending.paths` waits for them. A child shares the parent's memory as
it was at the fork (the run, the loaded modules, the compiled kernels), so
nothing is pickled. Elsewhere (another platform, one CPU, Python 3.12 or
later, where forking a process that has threads is deprecated, or other
Python threads running) the writers run in the parent, one after the other,
when :meth:`Pending.paths` is called: the files are the same.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

Writer = Callable[[Any, Path], list[Path]]


def can_fork() -> bool:
    """Whether :func:`start` forks (Linux, more than one CPU, Python before 3.12, no other Python thread)."""
    return (sys.platform.startswith("linux") and hasattr(os, "fork") and (os.cpu_count() or 1) > 1
            and sys.version_info < (3, 12) and threading.active_count() == 1)  # fmt: skip


class _Child:
    """One forked child: its pid, the read end of its pipe, and the indices of the writers it runs."""

    def __init__(self, pid: int, pipe: int, indices: list[int]) -> None:
        self.pid, self.pipe, self.indices = pid, pipe, indices

    def report(self) -> dict[str, Any]:
        """The child's report (paths per writer, or its error), once it has ended."""
        with os.fdopen(self.pipe, "r", encoding="utf-8") as f:
            message = f.read()
        _, status = os.waitpid(self.pid, 0)
        try:
            return json.loads(message)
        except ValueError:
            return {"error": f"the process drawing the figures ended without a word (wait status {status})"}

    def abandon(self) -> None:
        os.close(self.pipe)
        os.waitpid(self.pid, 0)


class Pending:
    """The writers started by :func:`start`; :meth:`paths` returns what they wrote."""

    def __init__(self, writers: Sequence[Writer], run: Any, out: Path, children: list[_Child]) -> None:
        self._writers, self._run, self._out, self._children = list(writers), run, out, children

    @property
    def processes(self) -> int:
        """How many children draw (0: the writers run here, in :meth:`paths`)."""
        return len(self._children)

    def paths(self) -> list[Path]:
        """Wait for the writers and return the paths they wrote, in the writers' order.

        Raises:
            Whatever a writer raised when they ran here; when they ran in a
            child, KeyboardInterrupt if a child was interrupted (Ctrl-C reaches
            the children too: the run stops as it would in one process), else a
            RuntimeError with the child's error and traceback (the first
            child's error, after every child has ended).
        """
        if not self._children:
            return [p for write in self._writers for p in write(self._run, self._out)]
        children, self._children = self._children, []
        by_writer: dict[int, list[str]] = {}
        errors = []
        interrupted = False
        for child in children:
            report = child.report()
            if "error" in report:
                errors.append(f"{report['error']}\n{report.get('traceback', '')}".rstrip())
                interrupted = interrupted or bool(report.get("interrupted"))
            else:
                by_writer.update(zip(child.indices, report["paths"], strict=True))
        if interrupted:
            raise KeyboardInterrupt
        if errors:
            raise RuntimeError(errors[0])
        return [Path(p) for i in range(len(self._writers)) for p in by_writer[i]]

    def abandon(self) -> None:
        """Wait for the children without reading their reports: the parent failed, and its error is the one to raise.

        (Left running, a child would hold the folder's files open, and an
        exited child not waited for stays a zombie.)
        """
        children, self._children = self._children, []
        for child in children:
            child.abandon()


def start(writers: Sequence[Writer], run: Any, out: Path, processes: int | None = None) -> Pending:
    """Start ``writers`` (each ``write(run, out) -> [paths]``) in forked children where :func:`can_fork`, else later.

    ``processes`` children (default: one per CPU but the parent's, at least
    one; at most one per writer); writer ``i`` runs in child ``i mod
    children``. On two CPUs that is one child: with a second, ``geoavoid run``
    of the Talos config took 5.37 s against 4.84 s and the paper's 2.69 s
    against 2.97 s (medians of 5 interleaved runs), the parent writing the
    page on the same two cores.
    """
    if not writers or not can_fork():
        return Pending(writers, run, out, [])
    count = max(1, min(len(writers), processes or (os.cpu_count() or 2) - 1))
    children: list[_Child] = []
    for c in range(count):
        indices = list(range(c, len(writers), count))
        read, write = os.pipe()
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid:  # the parent
            os.close(write)
            children.append(_Child(pid, read, indices))
            continue
        _run_child(read, write, [writers[i] for i in indices], run, out, [child.pipe for child in children])
    return Pending(writers, run, out, children)


def _run_child(read: int, write: int, writers: list[Writer], run: Any, out: Path, siblings: list[int]) -> None:
    """The child: run its writers, report through ``write``, and leave without running the parent's exit handlers."""
    code = 0
    try:
        for fd in (read, *siblings):  # the read ends of the pipes of the children forked before this one
            os.close(fd)
        report: dict[str, Any] = {"paths": [[str(p) for p in w(run, out)] for w in writers]}
    except BaseException as err:  # noqa: BLE001 - every error goes back to the parent
        report, code = {"error": f"{type(err).__name__}: {err}", "traceback": traceback.format_exc(),
                        "interrupted": isinstance(err, KeyboardInterrupt)}, 1  # fmt: skip
    try:
        with os.fdopen(write, "w", encoding="utf-8") as f:
            f.write(json.dumps(report))
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        os._exit(code)
