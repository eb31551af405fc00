"""Progress of long runs on stderr, with tqdm.

On a terminal a tqdm bar (samples of a simulation, runs of a comparison, with
what is running now); otherwise no bar and one final line; with ``quiet``
nothing. The simulation does not count the time spent here (see
:func:`~geoavoid.engine.simulation.simulate`).
"""

from __future__ import annotations

import shutil
import sys
from typing import Any, TextIO

from tqdm import tqdm

_PENDING_INTERRUPT: list[bool] = []


def interrupt_at_next_report(pending: bool = True) -> None:
    """Have the next report of any :class:`Progress` raise KeyboardInterrupt (False: no longer).

    For a Ctrl-C that landed where Python ignores what is raised (a finalizer,
    an at-fork callback): :mod:`geoavoid.cli` raises it again here, in the
    command's own code, between two samples.
    """
    _PENDING_INTERRUPT.clear()
    if pending:
        _PENDING_INTERRUPT.append(True)


class _Bar(tqdm):
    """tqdm without its monitor thread.

    The thread outlives the bar, and a process with other threads does not
    fork the figures (:mod:`~geoavoid.reports.forked`).
    """

    monitor_interval = 0


class Progress:
    """A progress reporter, called as ``progress(done, total)``.

    Args:
        label: What is being done (a controller's name, ``compare``).
        unit: What is counted (``samples``, ``runs``).
        quiet: Report nothing.
        stream: Where to write; default stderr.
    """

    def __init__(self, label: str, unit: str = "samples", quiet: bool = False, stream: TextIO | None = None) -> None:
        self.label = label
        self.unit = unit
        self.quiet = quiet
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._bar: Any = None

    def describe(self, text: str) -> None:
        """Show ``text`` (what runs now) beside the bar."""
        if self._bar is not None:
            self._bar.set_postfix_str(text, refresh=False)

    def __call__(self, done: int, total: int) -> None:
        """Report that ``done`` of ``total`` are done.

        Raises:
            KeyboardInterrupt: If an interrupt is pending (:func:`interrupt_at_next_report`).
        """
        if _PENDING_INTERRUPT:
            _PENDING_INTERRUPT.clear()
            raise KeyboardInterrupt
        if self.quiet:
            return
        if self.tty:
            if self._bar is None:
                width = shutil.get_terminal_size((100, 20)).columns  # 100 where the terminal says 0
                self._bar = _Bar(total=total, desc=f"{self.label:<24}", unit=self.unit[:-1] or self.unit,
                                 file=self.stream, leave=True, ncols=width, mininterval=0.2)  # fmt: skip
            self._bar.n = done
            self._bar.refresh() if done == total else self._bar.update(0)
            if done == total:
                self._bar.close()
                self._bar = None
        elif done == total:
            self.stream.write(f"{self.label:<28} done ({total} {self.unit})\n")
            self.stream.flush()
