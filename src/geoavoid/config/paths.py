"""Where a config's files are (``example-robot-data:<path>`` or relative to the config) and a URDF's meshes."""

from __future__ import annotations

from pathlib import Path


def resolve_urdf(path: str, config_path: str | Path) -> Path:
    """Find a URDF: ``example-robot-data:<relative path>`` or a path relative to the config."""
    prefix = "example-robot-data:"
    if path.startswith(prefix):
        from ..model import example_robot_data_dir

        return example_robot_data_dir() / path[len(prefix) :]
    p = Path(path)
    return p if p.is_absolute() else Path(config_path).parent / p


def collision_meshes(urdf: Path) -> list[Path]:
    """The mesh files of a URDF's ``<collision>`` elements, found as Robot.from_urdf finds them.

    ``package://`` under the URDF's folder or any folder above it, else relative to the URDF.
    """
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(urdf).getroot()
    except (ET.ParseError, OSError):
        return []  # loading the robot says what is wrong with the file
    above = [urdf.resolve().parent, *urdf.resolve().parents]
    found = []
    for mesh in root.iterfind(".//collision/geometry/mesh"):
        name = mesh.get("filename", "")
        if name.startswith("package://"):
            candidates = [d / name[len("package://") :] for d in above]
        else:
            name = name.removeprefix("file://")
            candidates = [Path(name) if Path(name).is_absolute() else urdf.parent / name]
        found.extend([c for c in candidates if c.is_file()][:1])
    return found
