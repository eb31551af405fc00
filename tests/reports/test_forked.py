"""Figures drawn in forked children: an interrupt in a child stops the run as it would in one process."""

from __future__ import annotations

import subprocess
import sys

import pytest

#: The start of every probe: run in a fresh interpreter (a pytest worker has threads, and is not forked), it
#: prints "skip" where the platform does not fork the figures.
_HEADER = """
import os, sys
from pathlib import Path
from geoavoid.reports import forked

if not forked.can_fork():
    print("skip")
    sys.exit(0)
"""


def _probe(script: str, *args: str) -> subprocess.CompletedProcess:
    """``script`` in a fresh interpreter (skipped where the platform does not fork the figures)."""
    done = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, check=True)
    if done.stdout.startswith("skip"):
        pytest.skip("this platform does not fork the figures")
    return done


_PROBE = _HEADER + """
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
    out = _probe(_PROBE, str(tmp_path)).stdout.split("\n")
    assert out[:2] == ["interrupted", "interrupted"], out


_SHARED = _HEADER + """out = Path(sys.argv[1])
prepared = []

def prepare():
    prepared.append(os.getpid())
    with open(out / "prepared.txt", "a") as f:
        f.write(f"{os.getpid()}\\n")

def writer(k):
    def write(run, folder):
        assert prepared, "prepare did not run before the writer, here or in the process this one was forked from"
        path = folder / f"{k}_{os.getpid()}.txt"
        path.write_text(str(k))
        return [path]
    return write

def broken(run, folder):
    raise ValueError("no room")

pending = forked.start([writer(k) for k in range(5)], None, out, processes=1, prepare=prepare)
paths = pending.paths()
print([p.name.split("_")[0] for p in paths])
print(len({p.name.split("_")[1] for p in paths}), os.getpid() in {int(p.stem.split("_")[1]) for p in paths})
print(len((out / "prepared.txt").read_text().split()))
try:
    forked.start([writer(0), broken], None, out, processes=1, prepare=prepare).paths()
except RuntimeError as err:
    print(str(err).splitlines()[0])
"""


def test_prepare_runs_once_and_the_helpers_inherit_it(tmp_path):
    """With ``prepare`` (importing matplotlib for the figures), one child runs it, then shares its writers with a
    helper it forks: the paper run's figures took 0.9 s after the fork against 1.3 s when one child imported
    and drew them all. The paths come back in the writers' order, and a helper's error reaches the parent."""
    out = _probe(_SHARED, str(tmp_path)).stdout.split("\n")
    assert out[0] == str(["0", "1", "2", "3", "4"])
    assert out[1] == "2 False"  # two processes wrote them, neither the parent
    assert out[2] == "1"  # prepared once, in the first child
    assert out[3] == "ValueError: no room"


_DRAWER = _HEADER + """out = Path(sys.argv[1])
prepared = []

def prepare():
    prepared.append(os.getpid())

def bad_prepare():
    raise ImportError("no matplotlib here")

def write(run, folder):
    assert prepared and os.getpid() != run["parent"], "a writer ran before prepare, or in the parent"
    path = folder / f"{len(list(folder.iterdir()))}_{os.getpid()}.txt"
    path.write_text("x")
    return [path]

parent = os.getpid()
drawer = forked.Drawer(prepare, processes=1)
print(drawer.forked, prepared == [])  # forked; prepare ran in the child, not here
pending = drawer.start([write, write, write], {"parent": parent}, out)
print(len(pending.paths()), drawer.forked)
unused = forked.Drawer(prepare, processes=1)
unused.close()  # nothing sent: the child ends, and is waited for
try:
    os.waitpid(-1, os.WNOHANG)
    print(unused.forked, "a child was left")
except ChildProcessError:
    print(unused.forked, "no child left")
failing = forked.Drawer(bad_prepare, processes=1)
try:
    failing.start([write], {"parent": parent}, out).paths()
except RuntimeError as err:
    print(str(err).splitlines()[0])
lam = forked.Drawer(prepare, processes=1)
prepared.append("parent")  # the fallback runs prepare here, and the writer here: allowed below
try:
    lam.start([lambda run, folder: [folder]], {"parent": -1}, out).paths()  # a lambda does not pickle
    print("fell back")
except Exception as err:
    print("no fallback", type(err).__name__, err)
"""


def test_the_drawer_prepares_early_and_draws_what_it_is_sent(tmp_path):
    """``geoavoid run`` forks the figures' child before loading the config, so matplotlib is imported beside the
    loading and the simulations. What it is sent runs there (never in the parent); unused, it ends when closed; a
    failed ``prepare`` reaches the parent as the child's error; writers that do not pickle run as before."""
    out = _probe(_DRAWER, str(tmp_path)).stdout.split("\n")
    assert out[0] == "True True"
    assert out[1] == "3 False"
    assert out[2] == "False no child left"
    assert out[3] == "ImportError: no matplotlib here"
    assert out[4] == "fell back"


_AT_FORK = _HEADER + """
import signal, threading
main = threading.main_thread().ident
ctrl_c = {  # Ctrl-C inside os.fork(): held for the forking thread, or handled inside the callback itself
    "held": lambda: signal.pthread_kill(main, signal.SIGINT),
    "handled": lambda: (signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT}), os.kill(os.getpid(),
                                                                                             signal.SIGINT)),
}[sys.argv[1]]
os.register_at_fork(after_in_parent=ctrl_c)
try:
    forked.Drawer(lambda: None).close()
    print("went on")
except KeyboardInterrupt:
    print("interrupted")
"""


@pytest.mark.parametrize("how", ["held", "handled"])
def test_a_ctrl_c_while_forking_stops_the_parent(how):
    """A SIGINT that lands in Python's at-fork callbacks is ignored there (printed as a traceback): the figures'
    fork lost it, and ``geoavoid run`` ran to the end with exit 0 (CI, once). Held back across the fork, it
    stops the parent right after; handled inside a callback all the same (a Ctrl-C reaches the process, and a
    BLAS thread that does not block it may take it), it is recorded there and raised after the fork.

    The signals are sent so that the kernel gives them to the main thread: one sent to the process could go to a
    BLAS thread that the scheduler runs only after this short script has ended (seen once: "went on")."""
    done = _probe(_AT_FORK, how)
    assert done.stdout.split() == ["interrupted"], (done.stdout, done.stderr)
    assert "Exception ignored" not in done.stderr, done.stderr
