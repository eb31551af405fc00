"""Reading a config file (YAML 1.2 with bounds, validation with one-line errors), and the files it names."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError
from ruamel.yaml import YAML, YAMLError
from ruamel.yaml.constructor import DuplicateKeyError

from ..exceptions import ConfigError
from .errors import MAX_DEPTH, MAX_FILE_BYTES, check_bounds, format_error
from .models import ExperimentConfig
from .paths import collision_meshes, resolve_urdf


def _yaml() -> YAML:
    """A safe YAML 1.2 reader (ruamel.yaml): ``1e-9`` is a float, ``yes`` a string, a repeated key an error."""
    reader = YAML(typ="safe", pure=True)
    reader.allow_duplicate_keys = False
    return reader


def read_yaml(path: str | Path) -> Any:
    """Read a YAML 1.2 file; raise :class:`ConfigError` if missing, unreadable or invalid.

    Numbers are read as YAML 1.2 reads them (``1e-9`` and ``1.0e-4`` are
    floats; PyYAML's YAML 1.1 would make the first a string); a key given twice
    in one mapping is refused with its line.
    """
    p = Path(path)
    try:
        if p.exists() and not p.is_file():
            raise ConfigError(str(path), "", "not a regular file; expected a YAML config file")
        if p.is_file() and p.stat().st_size > MAX_FILE_BYTES:
            raise ConfigError(str(path), "", f"{p.stat().st_size:,} bytes; a config is at most {MAX_FILE_BYTES:,}")
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise ConfigError(str(path), "", "file not found") from err
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(str(path), "", f"cannot read the file ({err.__class__.__name__}: {err})") from err
    try:
        data = _yaml().load(text)
    except RecursionError as err:
        raise ConfigError(
            str(path), "", f"nested deeper than the YAML reader follows (at most {MAX_DEPTH} levels)"
        ) from err
    except DuplicateKeyError as err:
        mark = err.problem_mark
        key = str(err.problem).split('"')[1] if '"' in str(err.problem) else "?"
        raise ConfigError(str(path), "", f"duplicate key {key!r} at line {mark.line + 1}") from err
    except YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "somewhere"
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ConfigError(str(path), "", f"invalid YAML at {where}: {problem}") from err
    if data is None:
        raise ConfigError(str(path), "", "the file is empty (or only comments); expected a mapping of config keys")
    if not isinstance(data, dict):
        raise ConfigError(str(path), "", f"expected a mapping of config keys; got {type(data).__name__}")
    check_bounds(data, path)
    return data


def validate(model: type[BaseModel], data: Any, path: str | Path) -> Any:
    """Validate ``data`` against ``model``; the first error becomes a :class:`ConfigError`."""
    try:
        return model.model_validate(data)
    except ValidationError as err:
        errors = err.errors()
        # An unknown key usually explains a missing one (a typo): report it first.
        errors.sort(key=lambda e: e["type"] != "extra_forbidden")
        key, expected = format_error(errors[0], model)
        raise ConfigError(str(path), key, expected) from None


def load_config(path: str | Path) -> ExperimentConfig:
    """Read and validate a ``geoavoid run`` config.

    Raises:
        ConfigError: Also for a comparison config, saying so.
    """
    data = read_yaml(path)
    if "scenarios" in data and "robot" not in data:
        raise ConfigError(
            str(path), "", "this is a comparison config (it has 'scenarios'); run it with geoavoid compare, "
            "or give geoavoid run a config with 'robot', 'task', 'potential' and 'controllers'",
        )  # fmt: skip
    sweep_key = next((k for k in ("axes", "generator", "base") if k in data), None)
    if sweep_key is not None and "robot" not in data:
        raise ConfigError(
            str(path), "", f"this is a sweep config (it has {sweep_key!r}); run it with geoavoid sweep, "
            "or give geoavoid run a config with 'robot', 'task', 'potential' and 'controllers'",
        )  # fmt: skip
    return validate(ExperimentConfig, data, path)


def resolved_config(cfg: ExperimentConfig, path: str | Path) -> dict[str, Any]:
    """The config with every default filled and its file paths absolute: it loads from anywhere as the run did.

    ``example-robot-data:`` paths stay as they are (they name a package, not a place).
    """
    data = cfg.model_dump(mode="json", exclude_none=True, warnings=False)
    robot = data.get("robot", {})

    def absolute(value: str) -> str:
        if value.startswith("example-robot-data:"):
            return value
        p = Path(value)
        return str(p if p.is_absolute() else (Path(path).parent / p).resolve())

    if "urdf" in robot:
        robot["urdf"]["path"] = absolute(robot["urdf"]["path"])
    if "srdf" in robot:
        robot["srdf"] = absolute(robot["srdf"])
    for entry in data.get("obstacles_from", []):
        entry["urdf"] = absolute(entry["urdf"])
    for obstacle in data.get("obstacles", []):
        if obstacle.get("file"):  # a mesh's or a cloud's file
            obstacle["file"] = absolute(obstacle["file"])
    return data


def input_files(cfg: ExperimentConfig, path: str | Path) -> tuple[Path, ...]:
    """Every file a run of the config reads.

    The config, its URDF and SRDF, the meshes ``fit`` fits capsules to, scene
    URDFs with their meshes, and the files of mesh and point-cloud obstacles.

    What a resumed comparison or sweep keys its rows on
    (:func:`~geoavoid._version.inputs_digest`). A file that does not exist is
    left out (loading the config names it).
    """
    files = [Path(path)]
    rc = cfg.robot
    urdf = resolve_urdf(rc.urdf.path, path) if rc.urdf is not None else None
    if urdf is not None:
        files.append(urdf)
    if rc.srdf is not None:
        files.append(resolve_urdf(rc.srdf, path))
    for entry in cfg.obstacles_from:
        scene = resolve_urdf(entry.urdf, path)
        files.append(scene)
        files.extend(collision_meshes(scene) if scene.is_file() else [])
    files.extend(resolve_urdf(oc.file, path) for oc in cfg.obstacles if getattr(oc, "file", None))
    fitted = any(getattr(lk, "capsules_per_link", 0) for lk in rc.links)  # from_urdf_collision with fit
    if urdf is not None and fitted and urdf.is_file():
        files.extend(collision_meshes(urdf))
    return tuple(dict.fromkeys(f for f in files if f.is_file()))
