"""A scenario: robot, obstacles, task, potential and timing, ready to simulate."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .collision.pairs import PairModel
from .collision.potential import QuadraticPotential
from .exceptions import ModelError
from .geometry.shapes import Obstacle
from .model import Robot
from .tasks import TaskStack
from .tasks.end_effector import EndEffectorVelocityTask


@dataclass(frozen=True)
class Scenario:
    """Everything a simulation needs besides the controller.

    Attributes:
        name: Scenario name.
        robot: The robot and its capsule links.
        obstacles: The obstacles.
        q0: Initial configuration, shape (nq,) [rad].
        task: End-effector task (the ``task:`` shorthand), or None with ``stack``.
        potential: The criterion H (eq. 16).
        dt: Integration period [s].
        duration: Simulated time [s].
        self_pairs: Link pairs ``(a, b)`` checked for self-collision.
        stack: The task stack (``tasks:``), or None with ``task``.
        broad_phase_margin: Pairs whose bounds (a link's capsule against an
            obstacle's bounding ball) are farther apart than this [m] are
            culled (:func:`~geoavoid.collision.pairs.evaluate_pairs`: a lower bound
            of their gap is recorded); inf (the default) computes every pair
            exactly.
        pairs: The collision pairs (links x obstacles, then the self pairs), derived.
        pair_weights: Each pair's weight in eq. 16 (P,), derived: the
            potential's per-pair weights, or its link weights spread over the pairs
            (:meth:`~geoavoid.collision.potential.QuadraticPotential.pair_weights`).

    Raises:
        ModelError: If the potential's per-pair weights are not one per pair (or
            its link weights name a link or self pair the scenario does not have), dt or
            the duration is not > 0, or q0 has the wrong size.
    """

    name: str
    robot: Robot
    obstacles: tuple[Obstacle, ...]
    q0: np.ndarray
    task: EndEffectorVelocityTask | None
    potential: QuadraticPotential
    dt: float
    duration: float
    self_pairs: tuple[tuple[str, str], ...] = ()
    stack: TaskStack | None = None
    broad_phase_margin: float = math.inf
    pairs: PairModel = field(init=False)
    pair_weights: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if (self.task is None) == (self.stack is None):
            raise ModelError(f"scenario {self.name!r}: expected exactly one of an end-effector task and a task stack")
        if self.stack is not None and self.robot.nq == len(self.q0):
            self.stack.start(self.robot, np.asarray(self.q0, dtype=float))  # resolves frames and joints early
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        object.__setattr__(self, "self_pairs", tuple(tuple(p) for p in self.self_pairs))
        pairs = PairModel(self.robot, self.obstacles, self.self_pairs)
        if not (self.broad_phase_margin >= 0):
            raise ModelError(f"scenario {self.name!r}: the broad phase margin must be >= 0 [m]; got "
                             f"{self.broad_phase_margin!r}")  # fmt: skip
        if self.broad_phase_margin < self.potential.threshold:  # a culled pair's bound would enter eq. 16 as its gap
            raise ModelError(f"scenario {self.name!r}: the broad phase margin must be at least the potential's "
                             f"threshold lambda, {self.potential.threshold:g} m, so that culling changes nothing eq. "
                             f"16 reads; got {self.broad_phase_margin:g} m")  # fmt: skip
        pairs.margin = float(self.broad_phase_margin)
        object.__setattr__(self, "pairs", pairs)
        try:
            weights = self.potential.pair_weights(self.robot.link_names, len(self.obstacles), self.self_pairs)
        except ModelError as err:
            raise ModelError(f"scenario {self.name!r}: {err}; the pairs: {list(pairs.names)}") from None
        object.__setattr__(self, "pair_weights", weights)
        for what, value in (("dt", self.dt), ("duration", self.duration)):
            if not (np.isfinite(value) and value > 0):
                raise ModelError(f"scenario {self.name!r}: {what} must be a finite number > 0 [s]; got {value!r}")
        if np.shape(self.q0) != (self.robot.nq,):
            raise ModelError(
                f"scenario {self.name!r}: q0 must have {self.robot.nq} values; got shape {np.shape(self.q0)}"
            )

    @property
    def scaled_weights(self) -> np.ndarray:
        """:math:`w_i k_p` [m^-2] per pair, as :func:`~geoavoid.collision.potential.potential_sum` takes them."""
        return np.ascontiguousarray(self.pair_weights * self.potential.kp)

    @property
    def n_steps(self) -> int:
        """Number of integration steps, ``round(duration / dt)``."""
        return int(round(self.duration / self.dt))
