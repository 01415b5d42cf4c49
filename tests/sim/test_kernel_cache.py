"""The interval kernel, a closure over the stage kernels, is found in numba's disk cache by
every process: its cache key must not depend on anything drawn anew per process."""

import numba
import numpy as np

from sim.kernels import ClosureCache, closure_kernel


def _double(x):
    return 2.0 * x


def _triple(x):
    return 3.0 * x


def _applying(stage):
    def apply(x):
        return stage(x) + 1.0

    return apply


def _key(function) -> tuple:
    signature = (numba.float64,)
    codegen = numba.core.registry.cpu_target.target_context.codegen()
    return ClosureCache(function)._index_key(signature, codegen)


def test_a_closure_over_a_kernel_has_the_same_key_whichever_dispatcher_holds_it() -> None:
    # Two dispatchers of one function are what two processes have: numba gives each a new uuid.
    first, second = numba.njit(_double), numba.njit(_double)
    assert first._uuid != second._uuid
    assert _key(_applying(first)) == _key(_applying(second))


def test_a_closure_over_another_kernel_has_another_key() -> None:
    assert _key(_applying(numba.njit(_double))) != _key(_applying(numba.njit(_triple)))


def test_a_closure_kernel_computes_with_the_kernel_it_closes_over() -> None:
    apply_triple = closure_kernel(_applying(numba.njit(_triple)))
    assert apply_triple(np.float64(2.0)) == 7.0
