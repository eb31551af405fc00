"""The task registry: every task kind is one module with a task class and its config model (``CONFIG``).

Adding a kind: one module with a :class:`~geoavoid.tasks.base.Task` subclass
(``kind = "<name>"``, ``value(robot, data, q, t)``) and a config model derived
from :class:`~geoavoid.tasks.schema.TaskConfigBase` with ``kind:
Literal["<name>"]`` and ``build(scale, default_frame)``, plus one entry in
:data:`TASKS`. The ``tasks:`` key of a run config, the configuration
reference test and the stack take every registered kind (a kind without a
compiled fill runs on the Python path, :mod:`geoavoid.engine.capabilities` says why).
"""

from __future__ import annotations

import typing
from types import ModuleType

from ..exceptions import ModelError
from . import centre_of_mass, frame, orientation, position, posture

#: The task modules, in the order the configuration reference lists them.
TASKS: tuple[ModuleType, ...] = (frame, position, orientation, posture, centre_of_mass)


def config_models() -> tuple[type, ...]:
    """Each registered kind's config model (the members of the ``tasks:`` union)."""
    return tuple(m.CONFIG for m in TASKS)


def register(module: ModuleType) -> None:
    """Add a task module (a :class:`~geoavoid.tasks.base.Task` and its ``CONFIG``); a name is taken once.

    Use :func:`geoavoid.config.register_task_kind`, which also rebuilds the run
    config's ``tasks:`` union so that configs take the new ``kind``.

    Raises:
        ModelError: For a module without ``CONFIG`` or a kind already registered.
    """
    global TASKS
    config = getattr(module, "CONFIG", None)
    if config is None or "kind" not in getattr(config, "model_fields", {}):
        raise ModelError(f"task module {module.__name__!r} has no CONFIG model with a kind: field")
    kind = typing.get_args(config.model_fields["kind"].annotation)
    taken = {typing.get_args(m.CONFIG.model_fields["kind"].annotation) for m in TASKS}
    if kind in taken:
        raise ModelError(f"task kind {kind[0]!r} is already registered")
    TASKS = (*TASKS, module)


def unregister(module: ModuleType) -> None:
    """Remove a module :func:`register` added (then rebuild the config's union: ``geoavoid.config.rebuild_unions``)."""
    global TASKS
    TASKS = tuple(m for m in TASKS if m is not module)
