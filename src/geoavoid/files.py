"""Atomic file output: write to a temporary file beside the target, then rename."""

from __future__ import annotations

import contextlib
import datetime
import functools
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any


@functools.cache
def _new_file_mode() -> int:
    """The mode ``open()`` gives a new file: 0o666 less the process's umask (read once: reading it sets it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write(path: str | Path, write: Callable[[str], None]) -> Path:
    """Call ``write(tmp_path)`` and rename the result onto ``path``.

    An interrupted write leaves ``path`` as it was (absent or the previous
    version), never half-written, and no temporary file: the data is fsynced
    before the rename and the folder after it, so that a crash after the
    call finds the new file whole. The file gets the mode a plain ``open()``
    would give it (``mkstemp``'s temporary file is private, 0o600).
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, _new_file_mode())
        _fsync(tmp)  # the bytes on disk before the name points at them
        os.replace(tmp, target)
        _fsync(target.parent)  # and the rename itself
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def _fsync(path: str | Path) -> None:
    """``fsync`` a file or a folder (where the platform allows a folder to be opened)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` atomically."""

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)

    return atomic_write(path, write)


def write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented JSON atomically; NaN and infinities are refused."""
    return write_text(path, json.dumps(data, indent=2, allow_nan=False) + "\n")


LOCK_NAME = ".geoavoid.lock"


@contextlib.contextmanager
def folder_lock(folder: str | Path, command: str) -> Iterator[Path]:
    """Hold the output folder for one writer: ``geoavoid run``, ``compare`` and ``sweep`` each take it.

    The folder is created (and so checked writable) before any work; a second
    writer is refused with one line naming the holder (its pid, command and
    start time, kept in ``.geoavoid.lock`` while it writes). The lock is an
    ``flock`` on that file: the system releases it when the holder ends,
    however it ends; a holder that ends normally removes the file.

    Raises:
        ConfigError: When the folder cannot be created or written, or another
            process holds it.
    """
    from .exceptions import ConfigError

    out = Path(folder)
    try:
        created = not out.exists()
        out.mkdir(parents=True, exist_ok=True)
        fd = os.open(out / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as err:
        raise ConfigError(str(out), "", f"cannot write the results here ({err.strerror or err})") from None
    failed, held = True, False
    try:
        try:
            import fcntl

            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except ImportError:  # no flock on this platform: one writer is the user's to ensure
            pass
        except BlockingIOError:
            holder = os.pread(fd, 300, 0).decode("utf-8", errors="replace").strip() or "another process"
            raise ConfigError(str(out), "", f"another geoavoid is writing here ({holder}); wait for it to end "
                              "or choose another --out") from None  # fmt: skip
        if os.fstat(fd).st_ino != os.stat(out / LOCK_NAME).st_ino:  # its holder removed it as we took it
            raise ConfigError(str(out), "", "another geoavoid finished writing here just now; run again")
        since = datetime.datetime.now().isoformat(timespec="seconds")
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()}, geoavoid {command}, since {since}\n".encode(), 0)
        held = True
        yield out
        failed = False
    finally:
        if held:  # removed while still held: a writer that opens it now sees a new file (the inode check above)
            with contextlib.suppress(OSError):
                (out / LOCK_NAME).unlink()
        os.close(fd)  # releases the flock
        if held and failed and created:
            with contextlib.suppress(OSError):
                out.rmdir()  # a folder this call made and nothing was written to: gone again


@contextlib.contextmanager
def c_stderr_captured():  # noqa: ANN201
    """What C++ code (urdfdom, Pinocchio) prints on file descriptor 2 inside the block, as ``[text]`` once it ends."""
    printed: list[str] = []
    try:
        saved = os.dup(2)
    except OSError:  # no descriptor 2 to take over: nothing is captured
        yield printed
        return
    with tempfile.TemporaryFile(mode="w+b") as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield printed
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            printed.append(sink.read(4096).decode("utf-8", errors="replace"))
