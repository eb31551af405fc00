r"""daqp's C solver, ``daqp_quadprog``, on buffers allocated once.

:func:`daqp.solve`, daqp's Python wrapper, spends about 3 µs per call on
argument handling and fresh output arrays around a C solve of about 1 µs for
the QPs of this library (7 variables, 6 equalities, a few rows). A
:class:`DenseQP` keeps daqp's problem and result structs pointing at numpy
arrays that live as long as it does; the caller writes the problem into those
arrays (the fused kernel does so in compiled code) and :meth:`DenseQP.solve`
calls ``daqp_quadprog`` through ctypes:

.. math:: \min_x \tfrac12 x^T H x + f^T x \quad \text{s.t.} \quad
          b_l \le [x_{0..m_s};\; A x] \le b_u,

rows with ``sense`` 5 being equalities, exactly as :func:`daqp.solve` takes them.

The struct layouts are those of daqp's ``types.h`` and ``api.h``, which are the
same in every version of :data:`VERIFIED`; with any other daqp installed,
:func:`library` is None and callers keep to :func:`daqp.solve`. The settings
are daqp's defaults, written by ``daqp_default_settings`` into a buffer larger
than the struct, so their layout is never read here.
"""

from __future__ import annotations

import ctypes
import functools
import logging
from importlib import metadata

import numpy as np

logger = logging.getLogger(__name__)

#: daqp releases whose ``DAQPProblem`` and ``DAQPResult`` match the structs below (headers compared).
VERIFIED = ("0.9.1", "0.10.0", "0.10.1", "0.10.2", "0.10.3", "0.11.0")

_SETTINGS_BYTES = 1024  # > sizeof(DAQPSettings) (136 bytes in 0.11.0)


class _Problem(ctypes.Structure):
    """``DAQPProblem`` (types.h)."""

    _fields_ = [
        ("n", ctypes.c_int),
        ("m", ctypes.c_int),
        ("ms", ctypes.c_int),
        ("H", ctypes.c_void_p),
        ("f", ctypes.c_void_p),
        ("A", ctypes.c_void_p),
        ("bupper", ctypes.c_void_p),
        ("blower", ctypes.c_void_p),
        ("sense", ctypes.c_void_p),
        ("break_points", ctypes.c_void_p),
        ("nh", ctypes.c_int),
        ("problem_type", ctypes.c_int),
    ]


class _Result(ctypes.Structure):
    """``DAQPResult`` (api.h)."""

    _fields_ = [
        ("x", ctypes.c_void_p),
        ("lam", ctypes.c_void_p),
        ("fval", ctypes.c_double),
        ("soft_slack", ctypes.c_double),
        ("exitflag", ctypes.c_int),
        ("iter", ctypes.c_int),
        ("nodes", ctypes.c_int),
        ("solve_time", ctypes.c_double),
        ("setup_time", ctypes.c_double),
    ]


@functools.cache
def library() -> ctypes.CDLL | None:
    """The daqp extension module as a C library, or None (daqp missing or not in :data:`VERIFIED`)."""
    try:
        import daqp

        version = metadata.version("daqp")
    except Exception:  # noqa: BLE001 - daqp absent or broken: callers keep to the Python path
        return None
    if version not in VERIFIED:
        logger.info("daqp %s: struct layout not verified; daqp.solve is used instead of its C entry point", version)
        return None
    lib = ctypes.CDLL(daqp.__file__)
    lib.daqp_quadprog.argtypes = [ctypes.c_void_p] * 3
    lib.daqp_quadprog.restype = None
    lib.daqp_default_settings.argtypes = [ctypes.c_void_p]
    lib.daqp_default_settings.restype = None
    return lib


class DenseQP:
    """daqp's problem of ``n`` variables and up to ``max_constraints`` constraints, in fixed buffers.

    daqp's problem struct holds the addresses of the buffers, so they are
    read-only attributes: write into them (``qp.f[:] = ...``), never rebind them.

    Args:
        n: Number of variables.
        max_constraints: Largest ``m`` (simple bounds plus rows of ``A``) to be solved.

    Attributes (written by the caller before :meth:`solve`):
        H: Cost matrix (n, n), C order.
        f: Cost vector (n,).
        A: Rows (max_constraints, n); the first ``m - ms`` are used.
        bupper, blower: Bounds (max_constraints,): ``ms`` simple bounds, then the rows.
        sense: daqp constraint types (max_constraints,) int32: 0 inequality, 5 equality.
        x: The solution (n,), written by :meth:`solve`.
    """

    __slots__ = ("_lib", "_buffers", "_problem", "_result", "_settings", "_args", "n", "max_constraints")

    def __init__(self, n: int, max_constraints: int) -> None:
        lib = library()
        if lib is None:
            raise RuntimeError("daqp's C entry point is not available (see geoavoid.daqp_c.VERIFIED)")
        self._lib = lib
        self.n, self.max_constraints = n, max_constraints
        m = max_constraints
        self._buffers = (
            np.zeros((n, n)),  # H
            np.zeros(n),  # f
            np.zeros((m, n)),  # A
            np.zeros(m),  # bupper
            np.zeros(m),  # blower
            np.zeros(m, dtype=np.int32),  # sense
            np.zeros(n),  # x
            np.zeros(m),  # lam
        )
        self._problem = _Problem(n, 0, 0, *(a.ctypes.data for a in self._buffers[:6]), None, 0, 0)
        self._result = _Result(self._buffers[6].ctypes.data, self._buffers[7].ctypes.data)
        self._settings = ctypes.create_string_buffer(_SETTINGS_BYTES)
        lib.daqp_default_settings(self._settings)
        self._args = (ctypes.addressof(self._result), ctypes.addressof(self._problem), ctypes.addressof(self._settings))

    H = property(lambda self: self._buffers[0], doc="Cost matrix (n, n).")
    f = property(lambda self: self._buffers[1], doc="Cost vector (n,).")
    A = property(lambda self: self._buffers[2], doc="Constraint rows (max_constraints, n).")
    bupper = property(lambda self: self._buffers[3], doc="Upper bounds (max_constraints,).")
    blower = property(lambda self: self._buffers[4], doc="Lower bounds (max_constraints,).")
    sense = property(lambda self: self._buffers[5], doc="Constraint types (max_constraints,) int32.")
    x = property(lambda self: self._buffers[6], doc="The solution (n,).")

    def solve(self, m: int, ms: int) -> tuple[int, int]:
        """Solve with the first ``m`` constraints, of which the first ``ms`` are simple bounds.

        Returns:
            ``(exitflag, iterations)`` as daqp reports them (exitflag 1 or 2: solved); the
            solution is in :attr:`x`.
        """
        if not 0 <= ms <= m <= self.max_constraints or ms > self.n:
            raise ValueError(f"DenseQP.solve: need 0 <= ms <= m <= {self.max_constraints}, ms <= n; got m={m}, ms={ms}")
        problem = self._problem
        problem.m, problem.ms = m, ms
        self._lib.daqp_quadprog(*self._args)
        return self._result.exitflag, self._result.iter
