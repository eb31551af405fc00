r"""YAML configuration: schema, validation with one-line errors, and unit conversion.

A config file is read (:mod:`.loader`: YAML 1.2, bounded), validated by the
pydantic models (strict types, no unknown keys, finite numbers; the root in
:mod:`.models`, ``robot:`` in :mod:`.robot`, and each shape, task kind and
controller mode in its own module through its registry), then turned into SI
objects (:mod:`.build`: :func:`build_scenario`, :func:`build_controllers`);
:mod:`.warnings` says what looks wrong in a valid config. Every error is a
:class:`~geoavoid.exceptions.ConfigError` naming the file, the key path and
what was expected (:mod:`.errors`).

Units: ``units: mm`` (or ``m``) applies to every length (D-H d and a, link
and obstacle radii, points, thresholds), to the linear part of the task
velocity, and to :math:`k_p` [length^-2]. Angles of the D-H table are in
``angle_unit`` (``deg`` or ``rad``); joint vectors are in [rad] and may be
written as expressions of ``pi`` (``"9*pi/10"``). The gain :math:`k` is in
[rad^2/s], the feedback gain in [1/s], damping in the units of J's singular
values (SI), whatever ``units`` says.
"""

from ..schema import LENGTH_SCALE, parse_angle
from .build import (
    broad_phase_margin,
    build_controller,
    build_controllers,
    build_obstacles,
    build_scenario,
    build_stack,
    build_task,
    load_scenario,
    scene_obstacles,
)
from .loader import input_files, load_config, read_yaml, resolved_config, validate
from .models import (
    ControllerConfig,
    ExperimentConfig,
    ObstacleConfig,
    rebuild_unions,
    register_task_kind,
)
from .paths import resolve_urdf
from .robot import build_robot, build_self_pairs, potential_weights
from .warnings import PAIRS_LISTED, arm_reach, load_warnings

__all__ = [
    "LENGTH_SCALE",
    "PAIRS_LISTED",
    "ControllerConfig",
    "ExperimentConfig",
    "ObstacleConfig",
    "arm_reach",
    "broad_phase_margin",
    "build_controller",
    "build_controllers",
    "build_obstacles",
    "build_robot",
    "build_scenario",
    "build_self_pairs",
    "build_stack",
    "build_task",
    "input_files",
    "load_config",
    "load_scenario",
    "load_warnings",
    "parse_angle",
    "potential_weights",
    "read_yaml",
    "rebuild_unions",
    "register_task_kind",
    "resolve_urdf",
    "resolved_config",
    "scene_obstacles",
    "validate",
]
