"""Numba kernels of the voxel engine: one concept per module, no Python objects inside.

Each function here is compiled with `KERNEL_OPTIONS`: `@njit(cache=True, nogil=True)` plus
NumPy's error model, so a float division is a plain IEEE division (a zero divisor gives inf/NaN,
which the divergence check catches, instead of a per-division branch raising ZeroDivisionError),
and LLVM's `contract` fast-math flag alone, which fuses a multiply and an add into one FMA (one
rounding instead of two) but keeps IEEE semantics otherwise: NaN and inf still propagate.
Kernels take arrays, scalars and the model / state NamedTuples of arrays, and raise nothing;
`sim.advance` is the Python shell that validates, allocates and checks the result.
"""

import types
from collections.abc import Callable

import llvmlite.binding
from numba import njit

# The link kernel's vectorised loop reads and writes ~40 table rows whose separation LLVM only
# knows at run time, so it needs a few hundred overlap checks before the loop (done once per call,
# not per link); LLVM's default limit of 128 would leave the loop scalar, 2-3× slower.
llvmlite.binding.set_option("voxplore", "-vectorize-memory-check-threshold=1024")

KERNEL_OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy", "fastmath": {"contract"}}

kernel = njit(**KERNEL_OPTIONS)
"""Decorator of a serial kernel."""

parallel_kernel = njit(parallel=True, **KERNEL_OPTIONS)
"""Decorator of a kernel whose `prange` loops run on all numba threads."""


def parallel_variant(function: Callable) -> Callable:
    """`function` compiled with its `prange` loops on all numba threads, as a copy of its own
    name. numba's on-disk cache keys a function by its name and source, not by `parallel=True`:
    compiling the same function both ways would make one variant load the other's code."""
    clone = types.FunctionType(
        function.__code__,
        function.__globals__,
        function.__name__ + "_parallel",
        function.__defaults__,
        function.__closure__,
    )
    clone.__qualname__ = function.__qualname__ + "_parallel"
    clone.__module__ = function.__module__
    clone.__doc__ = function.__doc__
    return parallel_kernel(clone)
