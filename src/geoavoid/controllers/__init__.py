"""Controllers: one interface, one module per mode."""

from .base import ControlContext, Controller, StepResult
from .gradient_projection import GradientProjection
from .minimum_norm import MinimumNorm

__all__ = ["ControlContext", "Controller", "GradientProjection", "MinimumNorm", "StepResult"]
