r"""Minimum-norm resolved-rate control, the paper's run without avoidance (u1, f1).

.. math:: \dot q = J^\# \dot x

A task stack takes the recursive null-space scheme of :mod:`.null_space` with k = 0.
"""

from __future__ import annotations

from typing import Literal

from ..schema import Name, StrictModel
from .gradient_projection import ResolvedRate
from .linalg import Damping, DampingConfig


class MinimumNorm(ResolvedRate):
    """:math:`\\dot q = J^\\# \\dot x`, with optional damped least squares: :class:`ResolvedRate` with k = 0."""

    mode = "minimum_norm"

    def __init__(self, name: str, damping: Damping | None = None, fast: bool = True,
                 speed_scaling: bool = False) -> None:  # fmt: skip
        super().__init__(name, 0.0, damping, fast, speed_scaling)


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
