"""Atomic file output: write to a temporary file beside the target, then rename."""

from __future__ import annotations

import functools
import json
import os
import tempfile
from collections.abc import Callable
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
