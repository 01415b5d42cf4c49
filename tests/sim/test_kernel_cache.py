"""numba's disk cache gives every process the kernels of the current source: the interval
kernel, a closure over the stage kernels, is found by every process (its key must not depend on
anything drawn anew per process), and a kernel's entry changes with the source of any kernel
module, since a kernel holds its own copies of the kernels it calls."""

import numba
import numpy as np
import pytest

import sim.kernels
from sim.kernels import ClosureCache, KernelCache, kernel


def _double(x):
    return 2.0 * x


def _triple(x):
    return 3.0 * x


def _applying(stage):
    def apply(x):
        return stage(x) + 1.0

    return apply


def _key(cache_class, function) -> tuple:
    signature = (numba.float64,)
    codegen = numba.core.registry.cpu_target.target_context.codegen()
    return cache_class(function)._index_key(signature, codegen)


def test_a_closure_over_a_kernel_has_the_same_key_whichever_dispatcher_holds_it() -> None:
    # Two dispatchers of one function are what two processes have: numba gives each a new uuid.
    first, second = numba.njit(_double), numba.njit(_double)
    assert first._uuid != second._uuid
    assert _key(ClosureCache, _applying(first)) == _key(ClosureCache, _applying(second))


def test_a_closure_over_another_kernel_has_another_key() -> None:
    doubling, tripling = _applying(numba.njit(_double)), _applying(numba.njit(_triple))
    assert _key(ClosureCache, doubling) != _key(ClosureCache, tripling)


def _scaling(factor):
    def scale(x):
        return factor * x

    return scale


def test_a_closure_over_closures_of_one_factory_has_the_key_of_their_cells() -> None:
    """Kernels one factory builds share their name and bytecode: a closure over one of them is
    keyed by that kernel's own cells too (else the batch's colliding kernel, built over the
    colliding body kernel, loaded the entry of the one without the contact pass)."""
    over_two = _applying(kernel(_scaling(2.0)))
    over_three = _applying(kernel(_scaling(3.0)))
    assert _key(ClosureCache, over_two) != _key(ClosureCache, over_three)
    assert _key(ClosureCache, over_two) == _key(ClosureCache, _applying(kernel(_scaling(2.0))))
    assert kernel(over_two)(np.float64(1.0)) == 3.0
    assert kernel(over_three)(np.float64(1.0)) == 4.0


def test_an_edit_of_any_kernel_module_changes_every_kernel_key(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    before = _key(KernelCache, _double)
    monkeypatch.setattr(sim.kernels, "kernel_sources_digest", lambda: "edited")
    assert _key(KernelCache, _double) != before


def test_the_sources_digest_covers_the_stage_kernels_and_the_interval() -> None:
    names = {path.name for path in sim.kernels.KERNEL_SOURCES}
    assert {"links.py", "voxels.py", "quaternion.py", "sensors.py", "advance.py"} <= names


def test_a_closure_kernel_computes_with_the_kernel_it_closes_over() -> None:
    apply_triple = kernel(_applying(numba.njit(_triple)))
    assert isinstance(apply_triple._cache, ClosureCache)
    assert apply_triple(np.float64(2.0)) == 7.0


def test_the_vector_width_is_part_of_every_kernel_key(monkeypatch: pytest.MonkeyPatch) -> None:
    before = _key(KernelCache, _double)
    other_width = 0 if sim.kernels.VECTOR_WIDTH_BITS else 512
    monkeypatch.setattr(sim.kernels, "VECTOR_WIDTH_BITS", other_width)
    assert _key(KernelCache, _double) != before


def test_the_vector_width_is_asked_of_this_packages_functions_only(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(sim.kernels, "VECTOR_WIDTH_BITS", 512)
    ours = 'define i32 @"_ZN3sim7kernels5links3fooB2v1"(i8* %".1") noinline\n{'
    wrapper = 'define i8* @"cfunc._ZN3sim7advance3barB2v2"(i8* %".1")\n{'
    foreign = 'define i32 @"_ZN5numba7cpython3maxB2v3"(i8* %".1")\n{'
    marked = sim.kernels._with_vector_width("\n".join((ours, wrapper, foreign)))
    assert marked.count('"prefer-vector-width"="512" {') == 2
    assert marked.endswith(foreign)


def _scatter_add(values, indices, out):
    for i in range(indices.shape[0]):
        out[i] = values[indices[i]] + 1.0


def test_a_noalias_kernel_vectorises_reads_at_computed_indices_and_computes_the_same() -> None:
    plain, noalias = kernel(_scatter_add), sim.kernels.noalias_kernel(_scatter_add)
    assert noalias.targetoptions["noalias"] is True
    rng = np.random.default_rng(0)
    values, indices = rng.normal(size=100), rng.integers(0, 100, 1000)
    want, got = np.zeros(1000), np.zeros(1000)
    plain(values, indices, want)
    noalias(values, indices, got)
    assert np.array_equal(got, values[indices] + 1.0) and np.array_equal(got, want)
