"""Writing some of a run's files in other processes: the figures are drawn while the parent writes the rest.

On Linux with more than one CPU, :func:`start` forks children that run the
writers they are given, one per CPU beside the parent's (the writers dealt out
in turn: each reads the run and writes its own files, nothing else), and each
reports the paths it wrote, or the error that stopped it, through a pipe;
:meth:`Pending.paths` waits for them. A child shares the parent's memory as
it was at the fork (the run, the loaded modules, the compiled kernels), so
nothing is pickled. What every writer needs first (the figures: importing
matplotlib) can be done once in a first child that then forks the others
(``prepare``), so the parent does not wait for it. Elsewhere (another platform, one CPU, Python 3.12 or
later, where forking a process that has threads is deprecated, or other
Python threads running) the writers run in the parent, one after the other,
when :meth:`Pending.paths` is called: the files are the same.
"""

from __future__ import annotations

import functools
import json
import os
import pickle
import signal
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


def fork() -> int:
    """``os.fork()`` with Ctrl-C held back across it (the output flushed first, so that no line is written twice).

    Python runs its at-fork callbacks inside ``os.fork()`` and ignores what
    they raise (it prints the traceback): a SIGINT that landed there was
    lost, and ``geoavoid run`` went on to the end (seen in CI, once).
    Blocked in this thread while forking, the signal is delivered right
    after, in the parent's own code. A Ctrl-C is sent to the process, and
    the kernel gives it to a thread that does not block it (a BLAS worker):
    Python may then handle it inside a callback all the same, so while
    forking its handler only records it, and the parent calls the handler
    it had once the fork is done (the default raises ``KeyboardInterrupt``).
    """
    sys.stdout.flush()
    sys.stderr.flush()
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - every platform that forks has it
        return os.fork()
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda number, frame: caught.append(number))  # noqa: ARG005
    held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        pid = os.fork()
    finally:
        signal.signal(signal.SIGINT, previous)
        signal.pthread_sigmask(signal.SIG_SETMASK, held)  # a SIGINT held for this thread is handled here
    if caught and pid and callable(previous):
        previous(signal.SIGINT, None)
    elif caught and pid and previous == signal.SIG_DFL:  # the default action (the process ends), now
        signal.raise_signal(signal.SIGINT)
    return pid


class ChildError(RuntimeError):
    """A writer's error in a child: its type, message and traceback there, as text."""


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
            :class:`ChildError` (a RuntimeError) with the child's error and
            traceback (the first child's error, after every child has ended).
        """
        return [p for paths in self.paths_by_writer() for p in paths]

    def paths_by_writer(self) -> list[list[Path]]:
        """:meth:`paths`, one list per writer."""
        if not self._children:
            return [list(write(self._run, self._out)) for write in self._writers]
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
            raise ChildError(errors[0])
        return [[Path(p) for p in by_writer[i]] for i in range(len(self._writers))]

    def abandon(self) -> None:
        """Wait for the children without reading their reports: the parent failed, and its error is the one to raise.

        (Left running, a child would hold the folder's files open, and an
        exited child not waited for stays a zombie.)
        """
        children, self._children = self._children, []
        for child in children:
            child.abandon()


def start(writers: Sequence[Writer], run: Any, out: Path, processes: int | None = None,
          prepare: Callable[[], None] | None = None) -> Pending:  # fmt: skip
    """Start ``writers`` (each ``write(run, out) -> [paths]``) in forked children where :func:`can_fork`, else later.

    Without ``prepare``: ``processes`` children (default: one per CPU but the
    parent's, at least one; at most one per writer); writer ``i`` runs in
    child ``i mod children``.

    With ``prepare`` (what every writer needs first, such as importing
    matplotlib, about 0.45 s): one child runs it, then shares its writers
    with ``processes`` helpers it forks (default: one per CPU but the
    parent's), so the helpers inherit what it loaded and the parent writes
    the rest meanwhile. On two CPUs the paper run's figures then took 0.9 s
    after the fork, against 1.3 s with one child importing matplotlib and
    drawing them all (medians of 4 interleaved runs); the whole run 2.1
    against 2.4 s.
    """
    if not writers or not can_fork():
        if prepare is not None and writers:
            return Pending([_prepared(prepare, w) for w in writers], run, out, [])
        return Pending(writers, run, out, [])
    helpers = _helpers(processes)
    count = 1 if prepare is not None else min(len(writers), helpers)
    children: list[_Child] = []
    for c in range(count):
        indices = list(range(c, len(writers), count))
        read, write = os.pipe()
        pid = fork()
        if pid:  # the parent
            os.close(write)
            children.append(_Child(pid, read, indices))
            continue
        work: Callable[[], list[list[str]]] = functools.partial(_write_all, [writers[i] for i in indices], run, out)
        if prepare is not None:
            work = functools.partial(_prepare_and_share, prepare, writers, run, out, helpers)
        _run_child(write, work, [read, *(child.pipe for child in children)])
    return Pending(writers, run, out, children)


def _helpers(processes: int | None) -> int:
    """``processes``, by default one per CPU but the parent's; at least one."""
    return max(1, processes or (os.cpu_count() or 2) - 1)


def _prepared(prepare: Callable[[], None], write: Writer) -> Writer:
    """``write`` preceded by ``prepare`` (which must be cheap the second time, as an import is)."""

    def run_prepared(run: Any, out: Path) -> list[Path]:
        prepare()
        return write(run, out)

    return run_prepared


def _write_all(writers: Sequence[Writer], run: Any, out: Path) -> list[list[str]]:
    return [[str(p) for p in w(run, out)] for w in writers]


def _prepare_and_share(prepare: Callable[[], None], writers: Sequence[Writer], run: Any, out: Path,
                       helpers: int) -> list[list[str]]:  # fmt: skip
    """In the first child: ``prepare``, then :func:`_share`."""
    prepare()
    return _share(writers, run, out, helpers)


def _share(writers: Sequence[Writer], run: Any, out: Path, helpers: int) -> list[list[str]]:
    """Writer ``i`` here if ``i mod (helpers + 1) == 0``, else in one of ``helpers`` children forked now."""
    share = helpers + 1
    theirs = [i for i in range(len(writers)) if i % share]
    pending = start([writers[i] for i in theirs], run, out, processes=helpers)
    try:
        mine = {i: [str(p) for p in writers[i](run, out)] for i in range(0, len(writers), share)}
    except BaseException:
        pending.abandon()
        raise
    mine.update(zip(theirs, ([str(p) for p in paths] for paths in pending.paths_by_writer()), strict=True))
    return [mine[i] for i in range(len(writers))]


def _run_child(write: int, work: Callable[[], list[list[str]]], inherited: Sequence[int]) -> None:
    """The child: run ``work`` (its writers' paths), report through ``write``, leave (no exit handlers).

    ``inherited``: the parent's pipe ends this child closes first.
    """
    code = 0
    try:
        for fd in inherited:  # its own pipe's read end, and those of the children forked before it
            os.close(fd)
        report: dict[str, Any] = {"paths": work()}
    except BaseException as err:  # noqa: BLE001 - every error goes back to the parent
        if isinstance(err, ChildError):  # a helper's error, already with its type and traceback
            report, code = {"error": str(err)}, 1
        else:
            report, code = {"error": f"{type(err).__name__}: {err}", "traceback": traceback.format_exc(),
                            "interrupted": isinstance(err, KeyboardInterrupt)}, 1  # fmt: skip
    try:
        with os.fdopen(write, "w", encoding="utf-8") as f:
            f.write(json.dumps(report))
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        os._exit(code)


class Drawer:
    """A child forked early that runs ``prepare`` at once and then waits for its writers (:meth:`start`).

    ``geoavoid run`` forks it before it loads the config and the compiled
    kernels, so matplotlib is imported (about 0.45 s) while the parent loads
    and simulates, not after. :meth:`start` sends the writers, the run and the
    folder to it pickled (the writers by reference: module-level functions or
    partials of them); it runs them as :func:`start` with ``prepare`` does,
    sharing them with helpers it forks. Where the platform does not fork, or
    the run does not pickle, :meth:`start` is :func:`start` with
    ``prepare``: the files are the same. :meth:`close` (also when unused) ends
    the child; a parent that exits without it closes the pipe, and the child
    ends as well.
    """

    def __init__(self, prepare: Callable[[], None], processes: int | None = None) -> None:
        self._prepare, self._processes = prepare, processes
        self._job: int | None = None
        self._child: _Child | None = None
        if not can_fork():
            return
        job_read, job_write = os.pipe()
        report_read, report_write = os.pipe()
        pid = fork()
        if pid:  # the parent
            os.close(job_read)
            os.close(report_write)
            self._job, self._child = job_write, _Child(pid, report_read, [])
            return
        _run_child(report_write, functools.partial(_wait_and_share, prepare, job_read, _helpers(processes)),
                   [job_write, report_read])  # fmt: skip

    @property
    def forked(self) -> bool:
        """Whether a child was forked and waits for writers."""
        return self._job is not None

    def start(self, writers: Sequence[Writer], run: Any, out: Path) -> Pending:
        """Hand ``writers`` to the child (or, without one, :func:`start` them); :meth:`Pending.paths` waits."""
        if self._job is None or self._child is None or not writers:
            self.close()
            return start(writers, run, out, self._processes, prepare=self._prepare)
        try:
            payload = pickle.dumps((list(writers), run, out))
        except (pickle.PicklingError, TypeError, AttributeError):  # a user's object that does not pickle
            self.close()
            return start(writers, run, out, self._processes, prepare=self._prepare)
        job, child = self._job, self._child
        self._job, self._child = None, None
        child.indices = list(range(len(writers)))
        try:
            with os.fdopen(job, "wb") as f:
                f.write(payload)
        except BrokenPipeError:  # the child ended before the job came (its prepare failed): its report says why
            pass
        return Pending(writers, run, out, [child])

    def close(self) -> None:
        """End the child if it still waits (nothing was started), and wait for it."""
        job, child = self._job, self._child
        self._job, self._child = None, None
        if job is not None:
            os.close(job)  # the child reads an empty job and leaves
        if child is not None:
            child.abandon()


def _wait_and_share(prepare: Callable[[], None], job: int, helpers: int) -> list[list[str]]:
    """In :class:`Drawer`'s child: ``prepare``, read the job (or leave at once if none comes) and share it out."""
    prepare()
    with os.fdopen(job, "rb") as f:
        payload = f.read()
    if not payload:
        os._exit(0)
    writers, run, out = pickle.loads(payload)
    return _share(writers, run, out, helpers)
