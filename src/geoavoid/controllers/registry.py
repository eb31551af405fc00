"""The controller registry: every controller ``mode`` is one module with its class and config model (``CONFIG``).

A config model has ``mode: Literal["<mode>"]``, ``name`` and
``build(units, solver)``, which returns the SI controller (``solver``
overrides a QP's solver, as a comparison's solver axis does). The run
config's ``controllers:`` union is built from :data:`CONTROLLERS`; adding a
mode is one module plus one entry here.
"""

from __future__ import annotations

from types import ModuleType

from . import gradient_projection, minimum_norm, qp

#: The controller modules, in the order the configuration reference lists them.
CONTROLLERS: tuple[ModuleType, ...] = (minimum_norm, gradient_projection, qp)


def config_models() -> tuple[type, ...]:
    """Each registered mode's config model (the members of the ``controllers:`` union)."""
    return tuple(m.CONFIG for m in CONTROLLERS)
