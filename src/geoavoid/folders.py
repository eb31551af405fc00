"""Results folders: complete exactly when their manifest is there, and the state of a compare or sweep folder.

A run, compare or sweep writes its folder's ``manifest.json`` last (the old one
goes first, :func:`begin_folder`), listing its files; readers (``view``,
``verify``, resumes) check it (:func:`read_manifest`), so a folder that an
interrupt left half-written is never read as complete.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

from . import _version
from .files import write_json

MANIFEST = "manifest.json"


def begin_folder(out_dir: str | Path) -> None:
    """Mark a results folder incomplete: its manifest goes first, before any file of the new run is written."""
    (Path(out_dir) / MANIFEST).unlink(missing_ok=True)


def finish_folder(out_dir: str | Path, written: Sequence[str | Path], patterns: Sequence[str]) -> None:
    """Complete a results folder: remove what an older run left, then write the manifest, last.

    The files matching ``patterns`` that this run did not write are removed; the
    manifest lists ``written`` (paths relative to the folder, ``runs/a.csv`` included).
    """
    out = Path(out_dir)
    names = {Path(p).resolve().relative_to(out.resolve()).as_posix() for p in written}
    for pattern in patterns:
        for old in out.glob(pattern):
            if old.relative_to(out).as_posix() not in names and old.is_file():
                old.unlink()
    write_json(out / MANIFEST, {"files": sorted(names), "geoavoid": _version.__version__,
                                "source": _version.source_digest()[:16]})


def read_manifest(out_dir: str | Path, needed: Sequence[str] = ()) -> list[str]:
    """The files of a complete run folder.

    A ConfigError when it has no manifest, or one of ``needed`` (default: every
    listed file) is not listed or not there.
    """
    import json

    from .exceptions import ConfigError

    folder = Path(out_dir)
    path = folder / MANIFEST
    if not path.is_file():
        raise ConfigError(str(folder), "", f"no {MANIFEST}: the run that wrote this folder did not finish (or is from "
                          "a geoavoid older than the manifest); run it again")  # fmt: skip
    try:
        files = list(json.loads(path.read_text())["files"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ConfigError(str(path), "files", f"cannot read the manifest ({err})") from None
    missing = [name for name in (needed or files) if name not in files or not (folder / name).is_file()]
    if missing:
        raise ConfigError(str(folder), "", f"incomplete run folder: {', '.join(missing)} not there as its "
                          f"{MANIFEST} says")  # fmt: skip
    return files


def add_to_manifest(out_dir: str | Path, name: str) -> None:
    """List one more file (``scene.html`` from ``geoavoid view``, ``verify.json``) in a complete folder's manifest."""
    import json

    path = Path(out_dir) / MANIFEST
    data = json.loads(path.read_text())
    data["files"] = sorted(set(data["files"]) | {name})
    write_json(path, data)


def say_resumed(
    unit: str, stale: Mapping[str, int], kept: int, total: int, where: Path, inputs: str, folder: Path
) -> None:
    """What a resumed compare or sweep discards and serves, on stderr (the one wording of both).

    One line per group of ``stale`` (its name, or "" for none) of ``unit``
    (rows, batches) whose inputs digest changed, with the reason
    :func:`why_stale` reads from ``folder``'s manifest (``inputs`` naming the
    files the digest covers); then, when ``kept`` of the ``total`` are
    served, where from.
    """
    why = why_stale(folder, inputs) if stale else ""
    for group, count in sorted(stale.items()):
        of = f" of {group}" if group else ""
        print(f"discarding {count} {unit}{of}: their inputs changed ({why})", file=sys.stderr)
    if kept:
        print(f"resuming: {kept} of {total} {unit} already in {where}", file=sys.stderr)


def why_stale(folder: str | Path, files: str) -> str:
    """Why a complete folder's inputs digest no longer matches today's, as far as its manifest tells.

    The manifest records the geoavoid version and source digest that wrote the
    folder: when either differs from today's, that is the reason said (an
    upgrade, or an edit of geoavoid's code); otherwise one of ``files`` (the
    files the digest covers, in words) changed.
    """
    import json

    try:
        manifest = json.loads((Path(folder) / MANIFEST).read_text())
        version, source = str(manifest["geoavoid"]), str(manifest["source"])
    except (OSError, ValueError, KeyError, TypeError):
        return f"{files}, or geoavoid's version or code"
    now = _version.source_digest()[:16]
    if version != _version.__version__:
        return f"geoavoid's version: {version} then, {_version.__version__} now"
    if source != now:
        return f"geoavoid's code: source {source} then, {now} now"
    return files


def read_study_state(folder: Path, kind: str) -> dict:
    """A compare or sweep folder's ``state.json`` (its config's absolute path), checked complete by its manifest."""
    import json

    from .exceptions import ConfigError

    state_path = folder / "state.json"
    if not state_path.is_file():
        raise ConfigError(str(folder), "", "expected the output folder of geoavoid run (summary.json), compare or "
                          "sweep (state.json)")  # fmt: skip
    read_manifest(folder, ["results.csv"] if kind == "compare" else ["results.parquet"])
    try:
        state = json.loads(state_path.read_text())
        config = Path(state["config"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ConfigError(str(state_path), "config", f"cannot read the config path ({err})") from None
    if not config.is_file():
        raise ConfigError(str(state_path), "config", f"the {kind}'s config {str(config)!r} is not found from here")
    return state


def choose_row(names: Sequence[str], row: str | None, folder: Path, form: str) -> str:
    """The row of ``names`` that ``row`` names (itself, or a unique prefix ending at a ``/``); one line otherwise."""
    from .exceptions import ConfigError

    shown = ", ".join(names[:12]) + (f" and {len(names) - 12} more" if len(names) > 12 else "")
    if row is None:
        raise ConfigError(str(folder), "--row", f"choose a row ({form}): {shown}")
    matches = [n for n in names if n == row] or [n for n in names if n.startswith(row + "/")]
    if len(matches) != 1:
        what = "no row is" if not matches else f"{len(matches)} rows are"
        raise ConfigError(str(folder), "--row", f"{what} {row!r}; rows ({form}): {shown}")
    return matches[0]
