"""Figures drawn in forked children: an interrupt in a child stops the run as it would in one process."""

from __future__ import annotations

import subprocess
import sys

import pytest

_PROBE = """
import sys
from pathlib import Path
from geoavoid.reports import forked

if not forked.can_fork():
    print("skip")
    sys.exit(0)

def interrupted(run, out):
    raise KeyboardInterrupt

def broken(run, out):
    raise ValueError("no room")

for writers in ([interrupted], [broken, interrupted]):
    pending = forked.start(writers, None, Path(sys.argv[1]), processes=len(writers))
    assert pending.processes == len(writers)
    try:
        pending.paths()
    except KeyboardInterrupt:
        print("interrupted")
    except RuntimeError as err:
        print("error", str(err).splitlines()[0])
"""


def test_an_interrupted_child_raises_keyboard_interrupt_in_the_parent(tmp_path):
    """Ctrl-C reaches the children too; a child's KeyboardInterrupt became a RuntimeError in the parent, so
    ``geoavoid run`` ended with an error (exit 1) instead of its interrupt (130), depending on whether it had
    forked (it does not while other threads run). Every child is waited for first, another child's error too."""
    out = subprocess.run([sys.executable, "-c", _PROBE, str(tmp_path)], capture_output=True, text=True,
                         check=True).stdout.split("\n")  # fmt: skip
    if out[0] == "skip":
        pytest.skip("this platform does not fork the figures")
    assert out[:2] == ["interrupted", "interrupted"], out
