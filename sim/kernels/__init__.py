"""Numba kernels of the voxel engine: one concept per module, no Python objects inside.

Each function here is compiled with `KERNEL_OPTIONS`: `@njit(cache=True, nogil=True)` plus
NumPy's error model, so a float division is a plain IEEE division (a zero divisor gives inf/NaN,
which the divergence check catches, instead of a per-division branch raising ZeroDivisionError),
and LLVM's `contract` fast-math flag alone, which fuses a multiply and an add into one FMA (one
rounding instead of two) but keeps IEEE semantics otherwise: NaN and inf still propagate.
Kernels take arrays, scalars and the model / state NamedTuples of arrays, and raise nothing;
`sim.advance` is the Python shell that validates, allocates and checks the result.

Importing this package also makes every numba library compiled afterwards in the process
self-contained (`SelfContainedLibrary`), so that a run gives the same bits with a cold or a warm
numba cache.
"""

import hashlib
import re
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any, Literal, TypedDict

import llvmlite.binding
from numba import njit
from numba.core import cgutils
from numba.core.caching import FunctionCache
from numba.core.codegen import JITCodeLibrary
from numba.core.cpu import CPUTargetOptions
from numba.core.options import TargetOptions
from numba.core.registry import cpu_target
from numba.core.serialize import dumps

# A loop that reads and writes many arrays whose separation LLVM only knows at run time needs
# many overlap checks before it vectorises (done once per call, not per iteration); LLVM's
# default limit of 128 leaves such a loop scalar. The link kernel no longer needs it (it is a
# `noalias_kernel`), but the option is process-wide and other loops, the controller's too, were
# tuned and recorded with it: it stays, so that they compile as before.
llvmlite.binding.set_option("voxplore", "-vectorize-memory-check-threshold=1024")


def _preferred_vector_width_bits() -> int:
    """512 where the CPU has AVX-512 (F and VL) and 0 (LLVM's own choice) elsewhere.

    LLVM's tuning for Intel's AVX-512 cores prefers 256-bit vectors, against the frequency drop
    that 512-bit ones cost some of them; the link and voxel loops do enough arithmetic per load
    that 512-bit vectors pay on this code (bench/bench_kernels_ab.py measures it).
    """
    features = cpu_target.target_context.codegen()._tm_features
    return 512 if {"+avx512f", "+avx512vl"} <= set(features.split(",")) else 0


def _with_vector_width(ir_text: str) -> str:
    """The IR with a `prefer-vector-width` attribute on each function of this package."""
    attribute = f'"prefer-vector-width"="{VECTOR_WIDTH_BITS}"'
    return _KERNEL_DEFINITION.sub(lambda match: f"{match[1]} {attribute} {{", ir_text)


# A function definition of this package: numba mangles a function's name with its module's.
_PACKAGE = __name__.split(".")[0]
_KERNEL_DEFINITION = re.compile(
    rf'^(define [^\n]*@"(?:cfunc\.)?_ZN{len(_PACKAGE)}{_PACKAGE}[^\n]*\)[^\n{{]*)\n?\{{$',
    re.MULTILINE,
)


class SelfContainedLibrary(JITCodeLibrary):
    """A numba code library whose machine code calls only its own copies of the kernels it uses.

    numba links each kernel that a kernel calls into the caller's LLVM module as a weak
    (`linkonce_odr`) copy, and LLVM optimises each copy with its caller, so the copies of one
    kernel are different instructions; with `contract` they fuse different multiply-adds and
    differ in the last bit. Where LLVM does not inline a copy (`evaluate_links` and
    `turn_voxels` are too big), the call goes through the symbol, and the JIT binds a weak
    symbol to the first definition the process loaded: the kernel's own library where this
    process compiled it (a cold cache compiles callees first), a caller's copy where the
    callers came from the cache (a warm cache loads no library it does not need). So one seed
    gave two runs, one with a cold cache and one with a warm one, 1e-16 apart after the first
    step. Here the copies get internal linkage: every call binds to the caller's own copy
    whatever else is loaded, and a library's machine code, compiled or cached, depends on its
    own IR alone (the IR of the interval kernel is the same with either cache).
    """

    def __init__(self, codegen, name):
        super().__init__(codegen, name)
        self._own_functions: set[str] = set()

    def add_ir_module(self, ir_module):
        if VECTOR_WIDTH_BITS:
            # numba's IR builder knows no string attributes: add the width to the IR text.
            self._raise_if_finalized()
            text = cgutils.normalize_ir_text(str(ir_module))
            ll_module = llvmlite.binding.parse_assembly(_with_vector_width(text))
            ll_module.name = ir_module.name
            ll_module.verify()
            self.add_llvm_module(ll_module)
            return
        super().add_ir_module(ir_module)

    def add_llvm_module(self, ll_module):
        self._own_functions.update(f.name for f in ll_module.functions if not f.is_declaration)
        super().add_llvm_module(ll_module)

    def _optimize_final_module(self):
        # Called by `finalize` once the libraries this one calls are linked in, before LLVM
        # optimises and compiles the whole module.
        for function in self._final_module.functions:
            if (
                not function.is_declaration
                and function.name not in self._own_functions
                and function.linkage == llvmlite.binding.Linkage.linkonce_odr
            ):
                function.linkage = llvmlite.binding.Linkage.internal
        super()._optimize_final_module()


# numba's CPU target has one code generator for the process; every library it creates from now
# on, compiled or loaded from the cache, is self-contained (the kernels of this package compile
# lazily, after this line). Other numba code in the process (the controller's) gets the same:
# its calls too run the caller's own copy; what an IEEE kernel computes does not change.
cpu_target.target_context.codegen()._library_class = SelfContainedLibrary
VECTOR_WIDTH_BITS = _preferred_vector_width_bits()
"""The vector width (bits) the kernels ask LLVM to prefer; 0: the target's default."""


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

KERNEL_SOURCES = (
    *sorted(Path(__file__).parent.glob("*.py")),
    Path(__file__).parents[1] / "advance.py",
)
"""The modules whose kernels call one another: a kernel's cache entry is keyed by all of them."""


@cache
def kernel_sources_digest() -> str:
    """SHA-256 of the source of every module in `KERNEL_SOURCES`."""
    digest = hashlib.sha256()
    for path in KERNEL_SOURCES:
        digest.update(path.read_bytes())
    return digest.hexdigest()


class KernelCache(FunctionCache):
    """numba's on-disk cache of a kernel, keyed by the source of every kernel module as well.

    numba checks a cached function against its own source file only, but a kernel holds its own
    copies of the kernels it calls from other modules (`SelfContainedLibrary`): after an edit of
    a callee, the cached caller would still run the old callee, and a warm cache would give other
    bits than a cold one (or old physics). It is keyed by `VECTOR_WIDTH_BITS` too (numba keys
    it by the CPU's name and features, from which that width follows, but not by the attribute).
    """

    def _index_key(self, sig: Any, codegen: Any) -> tuple[Any, ...]:
        signature, magic, hashes = super()._index_key(sig, codegen)
        return signature, magic, (*hashes, kernel_sources_digest(), VECTOR_WIDTH_BITS)


class ClosureCache(KernelCache):
    """`KernelCache` for a kernel that a factory builds over other kernels (a closure).

    numba keys a closure's cache entries by the pickle of its cells, and a kernel pickles with a
    uuid drawn anew in every process: every process missed the cache, compiled the interval
    kernel again (3-7 s, longer under load) and added one more entry to the cache files. Here a
    cell that holds a kernel is keyed by the kernel's module, name and bytecode instead, which
    are the same in every process, and by its own cells if it is a closure too (the batch's
    kernels are built over kernels of one factory); any other cell by its pickle, as numba
    does.
    """

    def _index_key(self, sig: Any, codegen: Any) -> tuple[Any, ...]:
        signature, magic, (code_hash, _, *kernel_keys) = super()._index_key(sig, codegen)
        cells = b"".join(_cell_identity(cell.cell_contents) for cell in self._py_func.__closure__)
        return signature, magic, (code_hash, hashlib.sha256(cells).hexdigest(), *kernel_keys)


def _cell_identity(value: Any) -> bytes:
    py_func = getattr(value, "py_func", None)
    if py_func is None:
        return dumps(value)
    name = f"{py_func.__module__}.{py_func.__qualname__}:".encode()
    # A kernel that is itself a closure is the kernel of its cells too: two built by one
    # factory share name and bytecode, and only their cells tell them apart.
    cells = b"".join(_cell_identity(cell.cell_contents) for cell in py_func.__closure__ or ())
    return name + py_func.__code__.co_code + repr(py_func.__code__.co_consts).encode() + cells


def _cached(dispatcher: Any) -> Any:
    # What `Dispatcher.enable_caching` does for `cache=True`, with the keys above.
    function = dispatcher.py_func
    dispatcher._cache = (ClosureCache if function.__closure__ else KernelCache)(function)
    return dispatcher


def kernel(function: Callable[..., Any]) -> Any:
    """Decorator of a serial kernel (`KERNEL_OPTIONS`, cached with `KernelCache`)."""
    return _cached(njit(**KERNEL_OPTIONS)(function))


# numba has a `noalias` compiler flag (its parfors set it on the kernels of a prange) but no
# decorator option for it: this maps the option onto the flag.
CPUTargetOptions.noalias = TargetOptions.Mapping("noalias")


def noalias_kernel(function: Callable[..., Any]) -> Any:
    """Decorator of a serial kernel whose array arguments LLVM may take as disjoint (`noalias`):
    a loop that reads arrays at computed indices then vectorises (with vector gathers) with no
    run-time overlap checks. A promise of the caller: no array the kernel writes overlaps any
    other array it is given (reading overlapping arrays is fine)."""
    options: dict[str, Any] = {**KERNEL_OPTIONS, "noalias": True}  # not in numba's stubs
    return _cached(njit(**options)(function))


def parallel_kernel(function: Callable[..., Any]) -> Any:
    """Decorator of a kernel whose `prange` loops run on all numba threads. It must be a
    function of its own name: numba's on-disk cache keys a function by its name and source, not
    by `parallel=True`, so one function compiled both ways would load one variant's code for
    both."""
    return _cached(njit(parallel=True, **KERNEL_OPTIONS)(function))
