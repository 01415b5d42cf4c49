"""Numba kernels of the voxel engine: one concept per module, no Python objects inside.

Each function here is compiled with `KERNEL_OPTIONS` (`@njit(cache=True, nogil=True)` plus
NumPy's error model, so a float division is a plain IEEE division: a zero divisor gives inf/NaN,
which the divergence check catches, instead of a per-division branch raising ZeroDivisionError).
Kernels take arrays, scalars and the model / state NamedTuples of arrays, and raise nothing;
`sim.advance` is the Python shell that validates, allocates and checks the result.
"""

from numba import njit

KERNEL_OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy"}

kernel = njit(**KERNEL_OPTIONS)
"""Decorator of a serial kernel."""

parallel_kernel = njit(parallel=True, **KERNEL_OPTIONS)
"""Decorator of a kernel whose `prange` loops run on all numba threads."""
