"""geoavoid: velocity-level obstacle avoidance for redundant robot arms.

Exact geometric distances between capsule links and obstacles of every
registered shape (and between links), the quadratic potential of Liu et al.
(eq. 16), gradient projection in the null space of the end-effector Jacobian,
and the same step as a QP.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._version import __version__

#: Where each public name lives: imported on first use (PEP 562), so that ``import geoavoid`` costs
#: nothing and a name loads only the modules it needs (the figures, Dask and pandas only where used).
_LAZY = {
    "Box": ".geometry",
    "Capabilities": ".engine.capabilities",
    "Capsule": ".geometry",
    "ConfigError": ".exceptions",
    "ControlContext": ".controllers.base",
    "Controller": ".controllers.base",
    "Cylinder": ".geometry",
    "DHRow": ".model",
    "Damping": ".controllers.linalg",
    "DistanceRows": ".controllers.qp",
    "EndEffectorVelocityTask": ".tasks.end_effector",
    "FusedStackStep": ".engine.fused_stack",
    "FusedStep": ".engine.fused",
    "GeoavoidError": ".exceptions",
    "GradientProjection": ".controllers.gradient_projection",
    "KinematicState": ".model",
    "LinkSpec": ".model",
    "Mesh": ".geometry",
    "MinimumNorm": ".controllers.minimum_norm",
    "ModelError": ".exceptions",
    "NoSolutionFound": ".exceptions",
    "Plane": ".geometry",
    "Points": ".geometry",
    "Proximity": ".geometry",
    "QPController": ".controllers.qp",
    "QPSettings": ".controllers.qp",
    "QuadraticPotential": ".collision.potential",
    "Robot": ".model",
    "Scenario": ".scenario",
    "SolverError": ".exceptions",
    "Sphere": ".geometry",
    "Step": ".engine.step",
    "StepRecord": ".engine.record",
    "StepResult": ".controllers.base",
    "build_controllers": ".config",
    "capabilities": ".engine.capabilities",
    "build_qp": ".controllers.qp",
    "build_scenario": ".config",
    "evaluate": ".engine.step",
    "load_config": ".config",
    "load_scenario": ".config",
    "simulate": ".engine.simulation",
    "write_run": ".reports.output",
}

if TYPE_CHECKING:  # the names as type checkers and editors see them
    from .collision.potential import QuadraticPotential
    from .config import build_controllers, build_scenario, load_config, load_scenario
    from .controllers.base import ControlContext, Controller, StepResult
    from .controllers.gradient_projection import GradientProjection
    from .controllers.linalg import Damping
    from .controllers.minimum_norm import MinimumNorm
    from .controllers.qp import DistanceRows, QPController, QPSettings, build_qp
    from .engine.capabilities import Capabilities, capabilities
    from .engine.fused import FusedStep
    from .engine.fused_stack import FusedStackStep
    from .engine.record import StepRecord
    from .engine.simulation import simulate
    from .engine.step import Step, evaluate
    from .exceptions import ConfigError, GeoavoidError, ModelError, NoSolutionFound, SolverError
    from .geometry import Box, Capsule, Cylinder, Mesh, Plane, Points, Proximity, Sphere
    from .model import DHRow, KinematicState, LinkSpec, Robot
    from .reports.output import write_run
    from .scenario import Scenario
    from .tasks.end_effector import EndEffectorVelocityTask


def __getattr__(name: str) -> Any:
    """Import ``name`` from its module on first use and keep it here."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'geoavoid' has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])


__all__ = [
    "Box",
    "Capabilities",
    "Capsule",
    "ConfigError",
    "ControlContext",
    "Controller",
    "Cylinder",
    "DHRow",
    "Damping",
    "DistanceRows",
    "EndEffectorVelocityTask",
    "FusedStackStep",
    "FusedStep",
    "GeoavoidError",
    "GradientProjection",
    "KinematicState",
    "LinkSpec",
    "Mesh",
    "MinimumNorm",
    "ModelError",
    "NoSolutionFound",
    "Plane",
    "Points",
    "Proximity",
    "QPController",
    "QPSettings",
    "QuadraticPotential",
    "Robot",
    "Scenario",
    "SolverError",
    "Sphere",
    "Step",
    "StepRecord",
    "StepResult",
    "__version__",
    "build_controllers",
    "capabilities",
    "build_qp",
    "build_scenario",
    "evaluate",
    "load_config",
    "load_scenario",
    "simulate",
    "write_run",
]
