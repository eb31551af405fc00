r"""daqp's C solver, ``daqp_quadprog``, on buffers allocated once.

:func:`daqp.solve`, daqp's Python wrapper, spends about 3 µs per call on
argument handling and fresh output arrays around a C solve of about 1 µs for
the QPs of this library (7 variables, 6 equalities, a few rows). A
:class:`DenseQP` keeps daqp's problem, result and settings structs in numpy
arrays that live as long as it does, pointing at its problem buffers; the
caller writes the problem into those buffers and either calls
:meth:`DenseQP.solve` (through ctypes) or, from compiled code,
:func:`solve_in_place` on :attr:`DenseQP.handle` (compiled code calls the C
function at its address, :func:`~geoavoid._compiled.call_void_ppp`):

.. math:: \min_x \tfrac12 x^T H x + f^T x \quad \text{s.t.} \quad
          b_l \le [x_{0..m_s};\; A x] \le b_u,

rows with ``sense`` 5 being equalities, exactly as :func:`daqp.solve` takes them.
A solve may use fewer variables than the buffers hold: H and A are then read
row-major with the smaller row length (``n`` of the solve).

The struct layouts are those of daqp's ``types.h`` and ``api.h``, which are the
same in every version of :data:`VERIFIED` (headers compared); with any other
daqp installed, :func:`library` is None and callers keep to :func:`daqp.solve`.
The settings are daqp's defaults, written by ``daqp_default_settings``; the one
setting changed here, ``eps_prox`` (the proximal-point weight, for
semi-definite costs), sits after five tolerances, two ints and ``fval_bound``
in every verified version (byte 56). :func:`library` checks that the defaults
read back there, and refuses the library if they do not.
"""

from __future__ import annotations

import ctypes
import functools
import logging
from importlib import metadata

import numpy as np

from .._compiled import call_void_ppp, njit, njit_inline

logger = logging.getLogger(__name__)

#: daqp releases whose ``DAQPProblem``, ``DAQPResult`` and the start of ``DAQPSettings`` match the layout here.
VERIFIED = ("0.9.1", "0.10.0", "0.10.1", "0.10.2", "0.10.3", "0.11.0")

_SETTINGS_BYTES = 1024  # > sizeof(DAQPSettings) (136 bytes in 0.11.0)
#: Index of ``eps_prox`` among the settings read as doubles (byte 56), and the defaults around it.
EPS_PROX = 7
_DEFAULTS_AT = {6: 1e30, 7: -1e-6, 8: -1.0}  # fval_bound, eps_prox, eta_prox (constants.h)
#: ``problem`` and ``result`` as int32 words: n, m, ms of DAQPProblem; exitflag, iter of DAQPResult.
_N, _M, _MS = 0, 1, 2
_EXITFLAG, _ITER = 8, 9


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


assert _Problem.n.offset // 4 == _N and _Problem.m.offset // 4 == _M and _Problem.ms.offset // 4 == _MS
assert _Result.exitflag.offset // 4 == _EXITFLAG and _Result.iter.offset // 4 == _ITER

@functools.cache
def library() -> ctypes.CDLL | None:
    """The daqp extension module as a C library, or None (daqp missing, not in :data:`VERIFIED`, or other defaults)."""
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
    settings = np.zeros(_SETTINGS_BYTES // 8)
    lib.daqp_default_settings(settings.ctypes.data)
    read = {i: float(settings[i]) for i in _DEFAULTS_AT}
    if read != _DEFAULTS_AT:
        logger.info("daqp %s: default settings %s, expected %s; daqp.solve is used", version, read, _DEFAULTS_AT)
        return None
    return lib


class DenseQP:
    """daqp's problem of up to ``n`` variables and ``max_constraints`` constraints, in fixed buffers.

    daqp's problem struct holds the addresses of the buffers, so they are
    read-only attributes: write into them (``qp.f[:] = ...``), never rebind them.

    Args:
        n: Number of variables (the largest, when solves use fewer).
        max_constraints: Largest ``m`` (simple bounds plus rows of ``A``) to be solved.

    Attributes (written by the caller before :meth:`solve`):
        H: Cost matrix (n, n), C order.
        f: Cost vector (n,).
        A: Rows (max_constraints, n); the first ``m - ms`` are used.
        bupper, blower: Bounds (max_constraints,): ``ms`` simple bounds, then the rows.
        sense: daqp constraint types (max_constraints,) int32: 0 inequality, 5 equality.
        x: The solution (n,), written by :meth:`solve`.
        default_eps_prox: daqp's default ``eps_prox`` (negative: automatic).
    """

    __slots__ = ("_lib", "_buffers", "_structs", "_problem", "_result", "_args", "n", "max_constraints", "handle",
                 "default_eps_prox")  # fmt: skip

    def __init__(self, n: int, max_constraints: int) -> None:
        lib = library()
        if lib is None:
            raise RuntimeError("daqp's C entry point is not available (see geoavoid.solvers.daqp_c.VERIFIED)")
        self._lib = lib
        self.n, self.max_constraints = n, max_constraints
        m = max_constraints
        self._buffers = (
            np.zeros(n * n),  # H, flat: row-major with the n of each solve
            np.zeros(n),  # f
            np.zeros(m * n),  # A, flat likewise
            np.zeros(m),  # bupper
            np.zeros(m),  # blower
            np.zeros(m, dtype=np.int32),  # sense
            np.zeros(n),  # x
            np.zeros(m),  # lam
        )
        problem = np.zeros(ctypes.sizeof(_Problem) // 4, dtype=np.int32)
        result = np.zeros(ctypes.sizeof(_Result) // 4, dtype=np.int32)
        settings = np.zeros(_SETTINGS_BYTES // 8)
        self._structs = (problem, result, settings)  # the structs' memory, as numpy arrays
        self._problem = _Problem.from_buffer(problem)  # type: ignore[arg-type]  # numpy arrays are buffers
        self._problem.n = n
        for name, buffer in zip(("H", "f", "A", "bupper", "blower", "sense"), self._buffers[:6], strict=True):
            setattr(self._problem, name, np.asarray(buffer).ctypes.data)
        self._result = _Result.from_buffer(result)  # type: ignore[arg-type]
        self._result.x, self._result.lam = self._buffers[6].ctypes.data, self._buffers[7].ctypes.data
        lib.daqp_default_settings(settings.ctypes.data)
        self.default_eps_prox = float(settings[EPS_PROX])
        self._args = (result.ctypes.data, problem.ctypes.data, settings.ctypes.data)
        quadprog = int(ctypes.cast(lib.daqp_quadprog, ctypes.c_void_p).value or 0)
        #: What :func:`solve_in_place` takes: the C function's address, the three structs and the buffers.
        self.handle = (quadprog, problem, result, settings, *self._buffers[:7])

    H = property(lambda self: self._buffers[0].reshape(self.n, self.n), doc="Cost matrix (n, n).")
    f = property(lambda self: self._buffers[1], doc="Cost vector (n,).")
    A = property(lambda self: self._buffers[2].reshape(self.max_constraints, self.n), doc="Rows (max_constraints, n).")
    bupper = property(lambda self: self._buffers[3], doc="Upper bounds (max_constraints,).")
    blower = property(lambda self: self._buffers[4], doc="Lower bounds (max_constraints,).")
    sense = property(lambda self: self._buffers[5], doc="Constraint types (max_constraints,) int32.")
    x = property(lambda self: self._buffers[6], doc="The solution (n,).")

    def solve(self, m: int, ms: int, eps_prox: float | None = None) -> tuple[int, int]:
        """Solve with the first ``m`` constraints, of which the first ``ms`` are simple bounds.

        ``eps_prox``: daqp's proximal weight for this solve (default: daqp's default).

        Returns:
            ``(exitflag, iterations)`` as daqp reports them (exitflag 1 or 2: solved); the
            solution is in :attr:`x`.
        """
        if not 0 <= ms <= m <= self.max_constraints or ms > self.n:
            raise ValueError(f"DenseQP.solve: need 0 <= ms <= m <= {self.max_constraints}, ms <= n; got m={m}, ms={ms}")
        problem, result, settings = self._structs
        problem[_N], problem[_M], problem[_MS] = self.n, m, ms
        settings[EPS_PROX] = self.default_eps_prox if eps_prox is None else eps_prox
        self._lib.daqp_quadprog(*self._args)
        return int(result[_EXITFLAG]), int(result[_ITER])


@njit_inline
def dense_buffers(handle, n):  # noqa: ANN001, ANN201 - compiled
    """In compiled code, the buffers of a :attr:`DenseQP.handle` of ``n`` variables as :class:`DenseQP` gives them.

    ``(H (n, n), f (n,), A (max_constraints, n), bupper, blower, sense)``, views of ``handle[4:10]``.
    """  # pragma: no cover - compiled
    bupper = handle[7]
    return handle[4].reshape((n, n)), handle[5], handle[6].reshape((len(bupper), n)), bupper, handle[8], handle[9]


@njit
def solve_in_place(handle, n, m, ms, eps_prox):  # noqa: ANN001, ANN201 - compiled
    """:meth:`DenseQP.solve` from compiled code, on ``n`` variables: returns (exitflag, iterations).

    The caller has written H (n x n, row-major) into ``handle[4]``, f into
    ``handle[5]``, A (m - ms rows of n) into ``handle[6]``, the bounds and
    senses into ``handle[7:10]``; the solution is in ``handle[10][:n]``.
    The sizes are the caller's to keep within the buffers.
    """  # pragma: no cover - compiled
    quadprog, problem, result, settings = handle[0], handle[1], handle[2], handle[3]
    problem[_N], problem[_M], problem[_MS] = n, m, ms
    settings[EPS_PROX] = eps_prox
    call_void_ppp(quadprog, result.ctypes.data, problem.ctypes.data, settings.ctypes.data)
    return result[_EXITFLAG], result[_ITER]
