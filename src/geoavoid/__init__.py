"""geoavoid: velocity-level obstacle avoidance for redundant robot arms.

Exact geometric distances between capsule links and obstacles of every
registered shape (and between links), the quadratic potential of Liu et al.
(eq. 16), gradient projection in the null space of the end-effector Jacobian,
and the same step as a QP.
"""

from ._version import __version__
from .config import build_controllers, build_scenario, load_config, load_scenario
from .controllers.base import ControlContext, Controller, StepResult
from .controllers.gradient_projection import GradientProjection
from .controllers.linalg import Damping
from .controllers.minimum_norm import MinimumNorm
from .controllers.qp import DistanceRows, QPController, QPSettings, build_qp
from .exceptions import ConfigError, GeoavoidError, ModelError, NoSolutionFound, SolverError
from .fused import FusedResult, FusedStep
from .fused_stack import FusedStackResult, FusedStackStep
from .geometry import Capsule, Cylinder, Proximity, Sphere
from .output import write_run
from .potential import QuadraticPotential
from .robot import DHRow, KinematicState, LinkSpec, Robot
from .scenario import Scenario
from .simulation import evaluate, simulate
from .task import EndEffectorVelocityTask

__all__ = [
    "Capsule",
    "ConfigError",
    "ControlContext",
    "Controller",
    "Cylinder",
    "DHRow",
    "Damping",
    "DistanceRows",
    "EndEffectorVelocityTask",
    "FusedResult",
    "FusedStackResult",
    "FusedStackStep",
    "FusedStep",
    "GeoavoidError",
    "GradientProjection",
    "KinematicState",
    "LinkSpec",
    "MinimumNorm",
    "ModelError",
    "NoSolutionFound",
    "Proximity",
    "QPController",
    "QPSettings",
    "QuadraticPotential",
    "Robot",
    "Scenario",
    "SolverError",
    "Sphere",
    "StepResult",
    "__version__",
    "build_controllers",
    "build_qp",
    "build_scenario",
    "evaluate",
    "load_config",
    "load_scenario",
    "simulate",
    "write_run",
]
