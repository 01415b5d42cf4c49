"""Numba kernels of the voxel engine: one concept per module, no Python objects inside.

Each function here is compiled with `KERNEL_OPTIONS`: `@njit(cache=True, nogil=True)` plus
NumPy's error model, so a float division is a plain IEEE division (a zero divisor gives inf/NaN,
which the divergence check catches, instead of a per-division branch raising ZeroDivisionError),
and LLVM's `contract` fast-math flag alone, which fuses a multiply and an add into one FMA (one
rounding instead of two) but keeps IEEE semantics otherwise: NaN and inf still propagate.
Kernels take arrays, scalars and the model / state NamedTuples of arrays, and raise nothing;
`sim.advance` is the Python shell that validates, allocates and checks the result.
"""

from typing import Literal, TypedDict

import llvmlite.binding
from numba import njit

# The link kernel's vectorised loop reads and writes ~40 table rows whose separation LLVM only
# knows at run time, so it needs a few hundred overlap checks before the loop (done once per call,
# not per link); LLVM's default limit of 128 would leave the loop scalar, 2-3× slower. The option
# is process-wide: it lets any numba loop vectorise with more checks, and changes nothing else.
llvmlite.binding.set_option("voxplore", "-vectorize-memory-check-threshold=1024")


class KernelOptions(TypedDict):
    """The keyword arguments of `njit` that every kernel shares (typed so `njit(**…)` checks)."""

    cache: bool
    nogil: bool
    error_model: Literal["python", "numpy"]
    fastmath: set[str]


KERNEL_OPTIONS: KernelOptions = {
    "cache": True,
    "nogil": True,
    "error_model": "numpy",
    "fastmath": {"contract"},
}

# Links or voxels per task of a parallel kernel: small enough to balance two threads on a
# 1,000-voxel robot, large enough that the vectorised inner loops run long.
PARALLEL_BLOCK = 128

kernel = njit(**KERNEL_OPTIONS)
"""Decorator of a serial kernel."""

parallel_kernel = njit(parallel=True, **KERNEL_OPTIONS)
"""Decorator of a kernel whose `prange` loops run on all numba threads. It must be a function
of its own name: numba's on-disk cache keys a function by its name and source, not by
`parallel=True`, so one function compiled both ways would load one variant's code for both."""
