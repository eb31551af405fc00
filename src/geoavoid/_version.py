"""The package version and a digest of its code (one place: __init__, the outputs and the resumes read them)."""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Iterable
from pathlib import Path

__version__ = "0.1.0"

ROOT = Path(__file__).parent


def package_modules(root: Path = ROOT) -> tuple[str, ...]:
    """Every module of the package (relative paths, sorted)."""
    return tuple(sorted(p.relative_to(root).as_posix() for p in root.rglob("*.py")))


def modules_digest(root: Path = ROOT) -> str:
    """SHA-256 of every module's path and content under ``root``."""
    sha = hashlib.sha256()
    for name in package_modules(root):
        sha.update(name.encode() + b"\0" + (root / name).read_bytes())
    return sha.hexdigest()


@functools.cache
def source_digest() -> str:
    """:func:`modules_digest` of the installed package: what a result depends on beyond ``__version__``.

    Two checkouts of one version with different code differ here, so a resumed
    comparison or sweep does not serve rows the old code computed.
    """
    return modules_digest()


def inputs_digest(files: Iterable[str | Path], extra: bytes = b"") -> str:
    """SHA-256 of what a result depends on: the package (version and code), ``extra`` and every file in ``files``.

    Each file contributes its absolute path (the same file named from another
    directory gives the same digest) and its content, so an edited config,
    URDF, SRDF or mesh changes the digest; a resumed comparison or sweep keys
    every row on it and reruns the rows whose digest differs.
    """
    sha = hashlib.sha256(__version__.encode() + b"\0" + source_digest().encode() + b"\0" + extra)
    for file in files:
        sha.update(str(Path(file).resolve()).encode() + b"\0" + Path(file).read_bytes() + b"\0")
    return sha.hexdigest()
