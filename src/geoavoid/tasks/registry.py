"""The task registry: every task kind is one module with a task class and its config model (``CONFIG``).

Adding a kind: one module with a :class:`~geoavoid.tasks.base.Task` subclass
(``kind = "<name>"``, ``value(robot, data, q, t)``) and a config model derived
from :class:`~geoavoid.tasks.schema.TaskConfigBase` with ``kind:
Literal["<name>"]`` and ``build(scale, default_frame)``, plus one entry in
:data:`TASKS`. The ``tasks:`` key of a run config, the configuration
reference test and the stack take every registered kind (a kind without a
compiled fill runs on the Python path, :mod:`geoavoid.step_paths` says why).
"""

from __future__ import annotations

from types import ModuleType

from . import centre_of_mass, frame, orientation, position, posture

#: The task modules, in the order the configuration reference lists them.
TASKS: tuple[ModuleType, ...] = (frame, position, orientation, posture, centre_of_mass)


def config_models() -> tuple[type, ...]:
    """Each registered kind's config model (the members of the ``tasks:`` union)."""
    return tuple(m.CONFIG for m in TASKS)
