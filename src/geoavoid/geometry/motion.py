r"""Obstacle motion: a translation of the obstacle's whole pose over time.

Every point of a moving obstacle shares one displacement :math:`o(t)` [m] from
the pose written in the config, and so one velocity :math:`v(t) = \dot o(t)`
[m/s]; obstacles do not rotate.

* :class:`Static`: :math:`o = 0`.
* :class:`ConstantVelocity`: :math:`o(t) = v t`.
* :class:`Waypoints`: piecewise linear through :math:`(t_k, o_k)`, held at the
  first before :math:`t_0` and at the last after :math:`t_N`.
* :class:`Oscillation`: :math:`o(t) = a \sin(2\pi f t)`,
  :math:`v(t) = 2\pi f a \cos(2\pi f t)`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Union

import numpy as np
from pydantic import Field, model_validator

from ..exceptions import ModelError
from ..schema import Positive, StrictModel, Vec3


@dataclass(frozen=True)
class Static:
    """An obstacle that stays where it is."""

    moving = False

    def offset(self, t: float) -> np.ndarray:
        """Displacement [m] at time ``t`` [s]: zero."""
        return np.zeros(3)

    def velocity(self, t: float) -> np.ndarray:
        """Velocity [m/s]: zero."""
        return np.zeros(3)


@dataclass(frozen=True)
class ConstantVelocity:
    """Translation at a constant ``v`` [m/s]."""

    v: np.ndarray
    moving = True

    def __post_init__(self) -> None:
        v = np.asarray(self.v, dtype=float)
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise ModelError(f"motion velocity must be 3 finite numbers; got {self.v!r}")
        object.__setattr__(self, "v", v)

    def offset(self, t: float) -> np.ndarray:
        """:math:`v t` [m]."""
        return self.v * t

    def velocity(self, t: float) -> np.ndarray:
        """:math:`v` [m/s]."""
        return self.v


@dataclass(frozen=True)
class Waypoints:
    """Piecewise-linear displacement through ``times`` [s] (strictly increasing) and ``offsets`` (K, 3) [m]."""

    times: np.ndarray
    offsets: np.ndarray
    moving = True

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=float)
        offsets = np.asarray(self.offsets, dtype=float)
        if times.ndim != 1 or len(times) < 1 or offsets.shape != (len(times), 3):
            raise ModelError(f"waypoints: expected K times and K x 3 offsets; got {times.shape}, {offsets.shape}")
        if not (np.all(np.isfinite(times)) and np.all(np.isfinite(offsets))):
            raise ModelError("waypoints must be finite")
        if np.any(np.diff(times) <= 0):
            raise ModelError(f"waypoint times must be strictly increasing; got {times.tolist()}")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "offsets", offsets)

    def offset(self, t: float) -> np.ndarray:
        """Linear interpolation of the offsets [m], held outside the table."""
        return np.array([np.interp(t, self.times, self.offsets[:, i]) for i in range(3)])

    def velocity(self, t: float) -> np.ndarray:
        """Slope of the segment that holds ``t`` [m/s]; zero outside the table (the right-hand slope at a knot)."""
        k = int(np.searchsorted(self.times, t, side="right"))
        if k == 0 or k >= len(self.times):
            return np.zeros(3)
        return (self.offsets[k] - self.offsets[k - 1]) / (self.times[k] - self.times[k - 1])


@dataclass(frozen=True)
class Oscillation:
    """:math:`a \\sin(2 \\pi f t)`, ``amplitude`` a [m] and ``frequency`` f [Hz]."""

    amplitude: np.ndarray
    frequency: float
    moving = True

    def __post_init__(self) -> None:
        a = np.asarray(self.amplitude, dtype=float)
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise ModelError(f"oscillation amplitude must be 3 finite numbers; got {self.amplitude!r}")
        if not (math.isfinite(self.frequency) and self.frequency > 0):
            raise ModelError(f"oscillation frequency must be > 0 [Hz]; got {self.frequency!r}")
        object.__setattr__(self, "amplitude", a)

    def offset(self, t: float) -> np.ndarray:
        """:math:`a \\sin(2\\pi f t)` [m]."""
        return self.amplitude * math.sin(2.0 * math.pi * self.frequency * t)

    def velocity(self, t: float) -> np.ndarray:
        """:math:`2\\pi f a \\cos(2\\pi f t)` [m/s]."""
        w = 2.0 * math.pi * self.frequency
        return self.amplitude * w * math.cos(w * t)


Motion = Union[Static, ConstantVelocity, Waypoints, Oscillation]


# ---------------------------------------------------------------- config


class OscillationMotionConfig(StrictModel):
    """``amplitude`` [length] and ``frequency`` [Hz] of a sinusoidal translation."""

    amplitude: Vec3
    frequency: Positive


Waypoint = Annotated[list[float], Field(min_length=4, max_length=4)]


class MotionConfig(StrictModel):
    """Exactly one of ``velocity`` [length/s], ``waypoints`` ``[[t, x, y, z], ...]`` and ``oscillation``."""

    velocity: Vec3 | None = None
    waypoints: Annotated[list[Waypoint], Field(min_length=1)] | None = None
    oscillation: OscillationMotionConfig | None = None

    @model_validator(mode="after")
    def _one_kind(self) -> MotionConfig:
        given = [k for k in ("velocity", "waypoints", "oscillation") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"expected exactly one of 'velocity', 'waypoints', 'oscillation'; got {given or 'none'}")
        if self.waypoints is not None:
            times = [w[0] for w in self.waypoints]
            for k in range(1, len(times)):
                if times[k] <= times[k - 1]:
                    raise ValueError(
                        f"waypoint times must be strictly increasing; waypoint {k} has t = {times[k]} "
                        f"after {times[k - 1]}"
                    )
        return self

    def build(self, scale: float) -> Motion:
        """The SI :data:`Motion` (``scale`` converts lengths to [m])."""
        if self.velocity is not None:
            return ConstantVelocity(np.array(self.velocity) * scale)
        if self.waypoints is not None:
            table = np.array(self.waypoints, dtype=float)
            return Waypoints(table[:, 0], table[:, 1:] * scale)
        assert self.oscillation is not None
        return Oscillation(np.array(self.oscillation.amplitude) * scale, self.oscillation.frequency)
