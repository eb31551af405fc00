"""numba's ``njit`` (cached) where numba is installed, else the function itself.

Code under :func:`njit` is plain Python on floats and arrays, so without numba
it runs as written, only slower.

Where numba caches them, and why an edit of any module recompiles them all,
is :mod:`geoavoid._kernel_cache`.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ._kernel_cache import drop_stale_caches
from ._kernel_cache import install as install_kernel_cache

try:
    import numba

    HAVE_NUMBA = True
    install_kernel_cache()
    drop_stale_caches()

    def njit(f: Callable[..., Any]) -> Callable[..., Any]:
        """``numba.njit(cache=True)``."""
        return numba.njit(cache=True)(f)

    def njit_inline(f: Callable[..., Any]) -> Callable[..., Any]:
        """``numba.njit(cache=True, inline="always")``: small routines called in loops, and thin layers.

        numba inlines them into each caller's IR. A small scalar routine
        called as a separate function costs about 5 times more (measured:
        49 ns against 11 ns per capsule-sphere pair), mostly in the call and
        its tuple return. A thin layer (a wrapper, or a routine with one
        compiled caller, such as the damped solve under eq. 17's) is inlined
        for the compile time: numba links each compiled function's callees
        into it and generates their machine code again, so every layer of a
        call chain compiles the whole chain beneath it once more; inlined, a
        layer is not compiled on its own (the paper run's cold compile: 1.6-2.3 s
        of CPU less, in alternating cold runs). Large routines stay separate
        functions: inlined into a kernel they made its compile longer than the
        copies they saved (numba's passes grow faster than the code).
        Called from Python, an inlined routine is compiled on its own as usual.
        """
        return numba.njit(cache=True, inline="always")(f)

    from llvmlite import ir
    from numba.core import types as _types
    from numba.extending import intrinsic

    @intrinsic
    def call_void_ppp(typingctx, address, a, b, c):  # noqa: ANN001, ANN201, ARG001 - numba typing
        """In compiled code: ``((void (*)(void *, void *, void *)) address)(a, b, c)``, the addresses as integers.

        A C function passed to compiled code as a ctypes object is converted on
        every call (about 2.5 us); as its address, an integer, it is not.
        """

        def codegen(context, builder, signature, args):  # noqa: ANN001, ANN202, ARG001
            pointer = ir.IntType(8).as_pointer()
            function = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), [pointer] * 3).as_pointer())
            builder.call(function, [builder.inttoptr(x, pointer) for x in args[1:]])
            return context.get_dummy_value()

        return _types.void(address, a, b, c), codegen

    @intrinsic
    def call_int_ip(typingctx, address, i, p):  # noqa: ANN001, ANN201, ARG001 - numba typing
        """In compiled code: ``((int (*)(int, void *)) address)(i, p)``, as :func:`call_void_ppp`."""

        def codegen(context, builder, signature, args):  # noqa: ANN001, ANN202, ARG001
            c_int = ir.IntType(32)
            pointer = ir.IntType(8).as_pointer()
            function = builder.inttoptr(args[0], ir.FunctionType(c_int, [c_int, pointer]).as_pointer())
            result = builder.call(function, [builder.trunc(args[1], c_int), builder.inttoptr(args[2], pointer)])
            return builder.sext(result, ir.IntType(64))

        return _types.int64(address, i, p), codegen

except ImportError:  # pragma: no cover - exercised only without numba
    HAVE_NUMBA = False

    def njit(f: Callable[..., Any]) -> Callable[..., Any]:
        """The function itself (numba is not installed)."""
        return f

    njit_inline = njit

    def call_void_ppp(address: int, a: int, b: int, c: int) -> None:
        """``((void (*)(void *, void *, void *)) address)(a, b, c)`` through ctypes."""
        ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p)(address)(a, b, c)

    def call_int_ip(address: int, i: int, p: int) -> int:
        """``((int (*)(int, void *)) address)(i, p)`` through ctypes."""
        return int(ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int, ctypes.c_void_p)(address)(i, p))


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


@functools.cache
def monotonic_clock() -> tuple | None:
    """``(clock_gettime's address, CLOCK_MONOTONIC, timespec buffer)`` for :func:`clock_seconds`, or None without one.

    ``time.perf_counter`` reads the same clock on Linux; compiled code cannot
    call it, so the fused steps time their solver calls with this one.
    """
    clock_id = getattr(time, "CLOCK_MONOTONIC", None)
    name = ctypes.util.find_library("c")
    if clock_id is None or name is None:
        return None
    try:
        address = ctypes.cast(ctypes.CDLL(name).clock_gettime, ctypes.c_void_p).value
    except (OSError, AttributeError):
        return None
    if not address:
        return None
    function = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int, ctypes.c_void_p)(address)
    timespec = np.zeros(2, dtype=np.int64)
    if ctypes.sizeof(_Timespec) != timespec.nbytes or function(clock_id, timespec.ctypes.data) != 0:
        return None
    return int(address), int(clock_id), timespec


@njit
def clock_seconds(clock):  # noqa: ANN001, ANN201 - compiled
    """The monotonic clock of :func:`monotonic_clock` [s], from compiled code."""
    address, clock_id, timespec = clock
    call_int_ip(address, clock_id, timespec.ctypes.data)
    return timespec[0] + 1e-9 * timespec[1]
