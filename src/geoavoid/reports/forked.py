"""Writing some of a run's files in a second process: the figures are drawn while the parent writes the rest.

On Linux with more than one CPU, :func:`start` forks a child that runs the
writers it is given (each reads the run and writes its own files, nothing
else) and reports the paths it wrote, or the error that stopped it, through a
pipe; :meth:`Pending.paths` waits for it. The child shares the parent's
memory as it was at the fork (the run, the loaded modules, the compiled
kernels), so nothing is pickled. Elsewhere (another platform, one CPU,
Python 3.12 or later, where forking a process that has threads is deprecated,
or other Python threads running) the writers run in the parent, one after
the other, when :meth:`Pending.paths` is called: the files are the same.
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


class Pending:
    """The writers started by :func:`start`; :meth:`paths` returns what they wrote."""

    def __init__(self, writers: Sequence[Writer], run: Any, out: Path, pid: int | None, pipe: int | None) -> None:
        self._writers, self._run, self._out = list(writers), run, out
        self._pid, self._pipe = pid, pipe

    def paths(self) -> list[Path]:
        """Wait for the writers and return the paths they wrote, in their order.

        Raises:
            Whatever a writer raised when they ran here; a RuntimeError with the
            child's error and traceback when they ran in the child.
        """
        if self._pid is None:
            return [p for write in self._writers for p in write(self._run, self._out)]
        assert self._pipe is not None
        with os.fdopen(self._pipe, "r", encoding="utf-8") as f:
            message = f.read()
        _, status = os.waitpid(self._pid, 0)
        self._pid = None
        try:
            report = json.loads(message)
        except ValueError:
            report = {"error": f"the process drawing the figures ended without a word (wait status {status})"}
        if "error" in report:
            raise RuntimeError(f"{report['error']}\n{report.get('traceback', '')}".rstrip())
        return [Path(p) for p in report["paths"]]

    def abandon(self) -> None:
        """Wait for the child without reading its report: the parent failed, and its error is the one to raise.

        (Left running, the child would hold the folder's files open, and an
        exited child not waited for stays a zombie.)
        """
        if self._pid is None:
            return
        assert self._pipe is not None
        os.close(self._pipe)
        os.waitpid(self._pid, 0)
        self._pid = None


def start(writers: Sequence[Writer], run: Any, out: Path) -> Pending:
    """Start ``writers`` (each ``write(run, out) -> [paths]``) in a forked child where :func:`can_fork`, else later."""
    if not writers or not can_fork():
        return Pending(writers, run, out, None, None)
    read, write = os.pipe()
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid:  # the parent
        os.close(write)
        return Pending(writers, run, out, pid, read)
    code = 0  # the child: run the writers, report, and leave without running the parent's exit handlers
    try:
        os.close(read)
        report: dict[str, Any] = {"paths": [str(p) for w in writers for p in w(run, out)]}
    except BaseException as err:  # noqa: BLE001 - every error goes back to the parent
        report, code = {"error": f"{type(err).__name__}: {err}", "traceback": traceback.format_exc()}, 1
    try:
        with os.fdopen(write, "w", encoding="utf-8") as f:
            f.write(json.dumps(report))
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        os._exit(code)
