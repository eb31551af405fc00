r"""Gradient projection in the null space of the task (paper eq. 17, sign as in docs/design.md).

A task stack uses the recursive scheme of :mod:`.null_space`, which is this
formula when the stack has one level.

.. math:: \dot q = J^\# \dot x - k\,(I - J^\# J)\,\nabla_q H

with :math:`k > 0` [rad^2/s] so that the self-motion descends the potential
H. (The paper writes :math:`+k` with :math:`v = \nabla H`, which needs
:math:`k < 0`.)
"""

from __future__ import annotations

import time
from typing import Literal

import numpy as np

from ..exceptions import ModelError
from ..schema import Name, Positive, StrictModel
from .base import ControlContext, Controller, FusedPlan, StepResult, scale_into_speed_limits
from .linalg import (
    METHOD_CODE,
    Damping,
    DampingConfig,
    apply_damped_pseudoinverse,
    damped_pseudoinverse,
    gradient_projection_solve,
)
from .null_space import recursive_null_space


class ResolvedRate(Controller):
    """Eq. 17 with a gain ``k`` >= 0 [rad^2/s]: the one implementation of gradient projection and, at k = 0, min-norm.

    ``fast`` (default) computes :math:`J^\\#(\\dot x + k J \\nabla H) - k \\nabla H` with one
    solve, the fused step's routine; ``fast=False`` forms the pseudo-inverse by SVD (the plain path).
    """

    def __init__(self, name: str, k: float, damping: Damping | None = None, fast: bool = True,
                 speed_scaling: bool = False) -> None:  # fmt: skip
        super().__init__(name)
        self.k = float(k)
        self.damping = damping or Damping()
        self.fast = fast
        self.speed_scaling = speed_scaling

    def fused_plan(self, stack: bool = False) -> FusedPlan | str:
        """The damped solve of the fused step, unless ``fast`` is off."""
        if not self.fast:
            return f"controller {self.name!r} has fast=False (the plain path, by request)"
        if self.speed_scaling:
            return f"controller {self.name!r} has speed_scaling (the plain path scales its command)"
        return FusedPlan("solve", self.k, self.damping)

    def step(self, ctx: ControlContext) -> StepResult:
        """The command of :meth:`_step`, scaled into the speed limits when ``speed_scaling`` is on."""
        result = self._step(ctx)
        return scale_into_speed_limits(result, ctx.qdot_max) if self.speed_scaling else result

    def _step(self, ctx: ControlContext) -> StepResult:
        """Joint velocity [rad/s] following the task (or the stack, :mod:`.null_space`), descending H at k > 0."""
        start = time.perf_counter()
        if ctx.stack is not None:
            stacked = recursive_null_space(ctx.stack.levels, ctx.potential.gradient, self.k, self.damping)
            return StepResult(stacked.qdot, sigma_min=stacked.sigma_min, solve_time=time.perf_counter() - start)
        J = ctx.kin.J
        grad = ctx.potential.gradient  # [1/rad]
        if self.fast and J.shape[0] <= J.shape[1]:  # the fused step's routine: J# (xdot + k J g) - k g
            d = self.damping
            qdot, sigma_min, _, ok = gradient_projection_solve(
                np.ascontiguousarray(J), np.ascontiguousarray(ctx.xdot, dtype=float), np.ascontiguousarray(grad),
                self.k, METHOD_CODE[d.method], d.mu, d.epsilon,
            )  # fmt: skip
            if ok:
                return StepResult(qdot, sigma_min=float(sigma_min), solve_time=time.perf_counter() - start)
        if self.fast:  # rank deficient without damping: the SVD drops the singular directions
            solved = apply_damped_pseudoinverse(J, ctx.xdot + self.k * (J @ grad), self.damping)
            qdot = solved.x - self.k * grad  # [rad/s]
            return StepResult(qdot, sigma_min=solved.sigma_min, solve_time=time.perf_counter() - start)
        pinv = damped_pseudoinverse(J, self.damping)
        null_step = grad - pinv.J_pinv @ (J @ grad)  # (I - J# J) grad H
        qdot = pinv.J_pinv @ ctx.xdot - self.k * null_step  # [rad/s]
        return StepResult(qdot, sigma_min=pinv.sigma_min, solve_time=time.perf_counter() - start)


class GradientProjection(ResolvedRate):
    """Null-space descent of H; ``k`` [rad^2/s] must be > 0 (:class:`ResolvedRate`)."""

    mode = "gradient_projection"

    def __init__(self, name: str, k: float, damping: Damping | None = None, fast: bool = True,
                 speed_scaling: bool = False) -> None:  # fmt: skip
        if not (np.isfinite(k) and k > 0):
            raise ModelError(f"gradient projection gain k must be > 0; got {k}")
        super().__init__(name, k, damping, fast, speed_scaling)


class GradientProjectionConfig(StrictModel):
    """Eq. 17 with ``k`` > 0 [rad^2/s]."""

    mode: Literal["gradient_projection"]
    name: Name
    k: Positive
    damping: DampingConfig = DampingConfig()
    speed_scaling: bool = False  # scale the command into the joint speed limits, direction kept

    def build(self, units: str = "m", solver: str | None = None) -> GradientProjection:
        """The controller (k needs no scale, no solver)."""
        return GradientProjection(self.name, self.k, self.damping.build(), speed_scaling=self.speed_scaling)


CONFIG = GradientProjectionConfig
