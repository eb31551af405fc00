"""Exceptions raised by geoavoid; every one derives from :class:`GeoavoidError`."""

from __future__ import annotations


class GeoavoidError(Exception):
    """Base class of every error geoavoid raises on purpose."""


class ConfigError(GeoavoidError):
    """A configuration file is unreadable or invalid.

    Attributes:
        file: Path of the file, as given.
        key: Key path inside the file, e.g. ``controllers[1].mode`` ("" for the
            whole file).
        expected: What was expected there, and what was received.
    """

    def __init__(self, file: str, key: str, expected: str) -> None:
        self.file = str(file)
        self.key = key
        self.expected = expected
        where = f"{self.file}: {key}" if key else self.file
        super().__init__(f"{where}: {expected}")


class ModelError(GeoavoidError):
    """A robot model, link or obstacle description is inconsistent."""


class UnknownFrame(ModelError):
    """A frame name that the robot model does not have.

    Attributes:
        frame: The name asked for.
    """

    def __init__(self, frame: str, known: list[str]) -> None:
        self.frame = frame
        super().__init__(f"frame {frame!r} is not in the model; known frames: {known}")


class SolverError(GeoavoidError):
    """A QP solver is unknown, not installed, or failed."""


class NoSolutionFound(SolverError):
    """The QP of one step has no solution and the fallback policy says stop.

    Attributes:
        step: Index of the step.
        reason: Solver status or message.
        rows: Names of the distance rows that were active.
        layout: The QP that failed, for investigation, in the one QP layout
            (:class:`~geoavoid.solvers.layout.QPLayout`; ``to_problem`` makes it a
            ``qpsolvers.Problem``): the single-task QP, or the cascade's failing
            stage; None when not known.
    """

    def __init__(self, step: int, reason: str, rows: tuple[str, ...] = (), layout: object | None = None) -> None:
        self.step = step
        self.reason = reason
        self.rows = rows
        self.layout = layout
        active = ", ".join(rows) if rows else "none"
        super().__init__(f"step {step}: QP has no solution ({reason}); active distance rows: {active}")
