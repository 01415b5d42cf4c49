"""Numba kernels of the voxel engine: one concept per module, no Python objects inside.

Each function here is `@njit(cache=True, nogil=True)`, takes arrays, scalars and the model /
state NamedTuples of arrays, and raises nothing; `sim.advance` is the Python shell that validates,
allocates and checks the result.
"""
