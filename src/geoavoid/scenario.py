"""A scenario: robot, obstacles, task, potential and timing, ready to simulate."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .geometry.shapes import Obstacle
from .potential import QuadraticPotential
from .proximity import PairModel
from .robot import Robot
from .task import EndEffectorVelocityTask


@dataclass(frozen=True)
class Scenario:
    """Everything a simulation needs besides the controller.

    Attributes:
        name: Scenario name.
        robot: The robot and its capsule links.
        obstacles: The obstacles.
        q0: Initial configuration, shape (nq,) [rad].
        task: End-effector task.
        potential: The criterion H (eq. 16).
        dt: Integration period [s].
        duration: Simulated time [s].
        pairs: The (link, obstacle) pairs, derived.
    """

    name: str
    robot: Robot
    obstacles: tuple[Obstacle, ...]
    q0: np.ndarray
    task: EndEffectorVelocityTask
    potential: QuadraticPotential
    dt: float
    duration: float
    pairs: PairModel = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "pairs", PairModel(self.robot.links, self.obstacles))

    @property
    def n_steps(self) -> int:
        """Number of integration steps, ``round(duration / dt)``."""
        return int(round(self.duration / self.dt))
