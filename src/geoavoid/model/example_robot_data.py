"""Robot models shipped by packages (optional extras): the URDFs of ``example-robot-data``."""

from __future__ import annotations

import importlib.util
import site
import sys
from pathlib import Path

from ..exceptions import ModelError

_SUBDIR = Path("cmeel.prefix") / "share" / "example-robot-data" / "robots"


def example_robot_data_dir() -> Path:
    """Folder of the URDFs of the ``example-robot-data`` wheel.

    Raises:
        ModelError: When the package is not installed
            (``pip install 'geoavoid[robots]'``).
    """
    roots = list(site.getsitepackages()) + [site.getusersitepackages()] + sys.path
    spec = importlib.util.find_spec("example_robot_data")
    if spec is not None and spec.origin:
        roots.insert(0, str(Path(spec.origin).parents[4]))
    for root in roots:
        candidate = Path(root) / _SUBDIR
        if candidate.is_dir():
            return candidate
    raise ModelError("the example-robot-data package is not installed; install it with pip install 'geoavoid[robots]'")
