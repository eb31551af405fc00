r"""Minimum-norm resolved-rate control, the paper's run without avoidance (u1, f1).

.. math:: \dot q = J^\# \dot x

A task stack takes the recursive null-space scheme of :mod:`.null_space` with k = 0.
"""

from __future__ import annotations

import time
from typing import Literal

from ..schema import Name, StrictModel
from .base import ControlContext, Controller, FusedPlan, StepResult, scale_into_speed_limits
from .linalg import Damping, DampingConfig, apply_damped_pseudoinverse, damped_pseudoinverse
from .null_space import recursive_null_space


class MinimumNorm(Controller):
    """:math:`\\dot q = J^\\# \\dot x`, with optional damped least squares."""

    mode = "minimum_norm"

    def __init__(self, name: str, damping: Damping | None = None, fast: bool = True,
                 speed_scaling: bool = False) -> None:  # fmt: skip
        super().__init__(name)
        self.damping = damping or Damping()
        self.fast = fast
        self.speed_scaling = speed_scaling

    def fused_plan(self, stack: bool = False) -> FusedPlan | str:
        """The damped solve of the fused step, unless ``fast`` is off."""
        if not self.fast:
            return f"controller {self.name!r} has fast=False (the plain path, by request)"
        if self.speed_scaling:
            return f"controller {self.name!r} has speed_scaling (the plain path scales its command)"
        return FusedPlan("solve", 0.0, self.damping)

    def step(self, ctx: ControlContext) -> StepResult:
        """The command of :meth:`_step`, scaled into the speed limits when ``speed_scaling`` is on."""
        result = self._step(ctx)
        return scale_into_speed_limits(result, ctx.qdot_max) if self.speed_scaling else result

    def _step(self, ctx: ControlContext) -> StepResult:
        """Minimum-norm joint velocity [rad/s] (of the stack without potential, :mod:`.null_space`)."""
        start = time.perf_counter()
        if ctx.stack is not None:
            stacked = recursive_null_space(ctx.stack.levels, ctx.potential.gradient, 0.0, self.damping)
            return StepResult(stacked.qdot, sigma_min=stacked.sigma_min, solve_time=time.perf_counter() - start)
        if self.fast:
            solved = apply_damped_pseudoinverse(ctx.kin.J, ctx.xdot, self.damping)
            return StepResult(solved.x, sigma_min=solved.sigma_min, solve_time=time.perf_counter() - start)
        pinv = damped_pseudoinverse(ctx.kin.J, self.damping)
        qdot = pinv.J_pinv @ ctx.xdot  # [rad/s]
        return StepResult(qdot, sigma_min=pinv.sigma_min, solve_time=time.perf_counter() - start)


class MinimumNormConfig(StrictModel):
    """:math:`\\dot q = J^\\# \\dot x`."""

    mode: Literal["minimum_norm"]
    name: Name
    damping: DampingConfig = DampingConfig()
    speed_scaling: bool = False  # scale the command into the joint speed limits, direction kept

    def build(self, units: str = "m", solver: str | None = None) -> MinimumNorm:
        """The controller (no lengths to scale, no solver)."""
        return MinimumNorm(self.name, self.damping.build(), speed_scaling=self.speed_scaling)


CONFIG = MinimumNormConfig
