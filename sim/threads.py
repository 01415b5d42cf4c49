"""The thread policy of `advance(..., parallel=True)`: threads where they pay, a bounded loss
where they do not.

Two rules, one per cause of slow threads:

1. **Size.** A parallel step opens two parallel regions and waits for every thread at the end of
   each; on a small body the waits cost more than the work shared out. A body of fewer than
   `SERIAL_BELOW_VOXELS` voxels runs the serial kernel even when `parallel=True` (the crossover
   of `bench/bench_physics.py`'s thread figures, docs/benchmarks.md). This depends on the
   model alone, so it is as deterministic as the rest of the engine.
2. **Busy cores.** When another process holds a core, every region waits for a thread that is
   not running, and two threads fall to a few percent of one. Above the size rule, a
   `ThreadChooser` runs each chunk of substeps of the parallel kernel on either all numba threads
   or one, times both now and then (wall clock per substep) and takes the faster.

Rule 2's floor is the parallel kernel on one thread, 0.75–0.8× of the serial kernel (measured,
docs/benchmarks.md), not 1×. The choice of rule 2 changes no bit: the parallel kernel splits
its loops into fixed blocks of `PARALLEL_BLOCK` links or voxels, each block is the same compiled
code whichever thread runs it, and the only cross-block sums are integer counts. The serial
kernel is *not* a candidate of rule 2: it is compiled separately, and for some sizes (the
72-voxel block, the inchworm) its results differ from the parallel kernel's in the last place,
so switching between the two by timing would make a run depend on the machine's load. A
`parallel=True` run is therefore bit-identical whatever the thread count and the load; below
`SERIAL_BELOW_VOXELS` it equals the serial run.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

import numba

SERIAL_BELOW_VOXELS = 1_000
"""Bodies smaller than this run serially even with `parallel=True`: about where two threads start
to beat one core on the benchmark block with both cores free (0.31× at 72 voxels, 0.85–1.22× at
1,000, 1.3–1.7× at 10,000; docs/benchmarks.md, 2026-12-17), while the parallel kernel on one
thread runs at 0.75–0.8× of the serial one, the floor of rule 2."""

CHUNK_TARGET_S = 0.02
"""Wall time a chunk of the parallel kernel is planned to last, so that a core that becomes busy
is noticed within about one chunk (a kernel call costs ~20 µs of Python: < 0.2 %)."""

PROBE_S = 0.004
"""Wall time a probe of the other thread count is planned to last."""

PROBE_INTERVAL_S = 0.5
"""Wall time between probes while they keep confirming the current choice; it doubles after each
confirming probe, up to `MAX_PROBE_INTERVAL_S`, and falls back when a probe wins."""

MAX_PROBE_INTERVAL_S = 8.0

SWITCH_MARGIN = 0.15
"""The other thread count must be this much faster (fraction) to become the choice: under load,
wall-clock timings of one thread scatter by tens of percent, and a needless switch to two threads
on a busy core costs a chunk of their collapse."""


@dataclass
class ThreadPolicy:
    """The policy's settings (`POLICY`); `bench/bench_physics.py` turns them off to measure the
    raw parallel kernel.

    Attributes:
        serial_below_voxels: rule 1's size.
        adaptive: rule 2 on; off, every chunk runs on all numba threads.
    """

    serial_below_voxels: int = SERIAL_BELOW_VOXELS
    adaptive: bool = True


POLICY = ThreadPolicy()


@contextmanager
def thread_policy(serial_below_voxels: int, adaptive: bool) -> Iterator[None]:
    """Run a block under other `POLICY` settings (for benchmarks and tests), then restore them."""
    saved = (POLICY.serial_below_voxels, POLICY.adaptive)
    POLICY.serial_below_voxels, POLICY.adaptive = serial_below_voxels, adaptive
    try:
        yield
    finally:
        POLICY.serial_below_voxels, POLICY.adaptive = saved


def uses_parallel_kernel(voxel_count: int, parallel: bool) -> bool:
    """Whether `advance` runs the parallel kernel: asked for, and the body big enough (rule 1)."""
    return parallel and voxel_count >= POLICY.serial_below_voxels


@dataclass
class ThreadChooser:
    """Picks the thread count of each chunk of the parallel kernel from timings (rule 2).

    The candidates are 1 and `available` threads. Each chunk runs on the current choice and
    updates its timing; now and then a short probe runs on the other count. A count that is
    `SWITCH_MARGIN` faster per substep (latest timing of each) becomes the choice; a new choice
    starts with probe-sized chunks that double up to `CHUNK_TARGET_S`, so that a wrong switch
    costs little.

    Attributes:
        guess_seconds_per_substep: the cost assumed before the first timing (s), to size the
            first chunk.
        clock: wall clock (s); injected by tests.
        best_threads: the current choice (None before the first chunk: all threads).
    """

    guess_seconds_per_substep: float = 1e-5
    clock: Callable[[], float] = time.perf_counter
    best_threads: int | None = None
    _seconds_per_substep: dict[int, float] = field(default_factory=dict)
    _probe_interval_s: float = PROBE_INTERVAL_S
    _next_probe_at: float = -math.inf
    _chunk_s: float = PROBE_S  # planned duration of the choice's next chunk
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def plan(self, available: int, substeps: int) -> tuple[int, int]:
        """(threads, substeps) for the next chunk, of at most `substeps` substeps."""
        if not POLICY.adaptive:
            return max(1, available), substeps
        with self._lock:
            candidates = sorted({1, max(1, available)})
            best = self.best_threads if self.best_threads in candidates else candidates[-1]
            self.best_threads = best
            known = self._seconds_per_substep.get(best)
            if known is None:
                return best, min(substeps, _substeps_for(PROBE_S, self.guess_seconds_per_substep))
            other = candidates[0] if best != candidates[0] else candidates[-1]
            if other != best and (
                other not in self._seconds_per_substep or self.clock() >= self._next_probe_at
            ):
                # Sized at the other count's last timing: a probe of two threads that collapsed
                # on a busy core stays short (a substep or two), and grows as they recover.
                cost = self._seconds_per_substep.get(other, known)
                return other, min(substeps, _substeps_for(PROBE_S, cost))
            return best, min(substeps, _substeps_for(self._chunk_s, known))

    def record(self, threads: int, substeps: int, seconds: float) -> None:
        """Note that a chunk of `substeps` substeps on `threads` threads took `seconds` (wall)."""
        if not POLICY.adaptive:  # chunks the policy did not plan teach it nothing
            return
        with self._lock:
            rate = max(seconds, 0.0) / max(substeps, 1)
            self._seconds_per_substep[threads] = rate
            best = self.best_threads
            if best is None:
                best = self.best_threads = threads
            if threads != best:  # a probe
                if rate < (1 - SWITCH_MARGIN) * self._seconds_per_substep.get(best, math.inf):
                    self._switch(threads)
                else:
                    self._probe_interval_s = min(2 * self._probe_interval_s, MAX_PROBE_INTERVAL_S)
                    self._next_probe_at = self.clock() + self._probe_interval_s
                return
            self._chunk_s = min(2 * self._chunk_s, CHUNK_TARGET_S)
            # The choice itself got slower than the other count's last timing: switch now.
            for other, other_rate in self._seconds_per_substep.items():
                if other != best and other_rate < (1 - SWITCH_MARGIN) * rate:
                    self._switch(other)
                    break

    def _switch(self, threads: int) -> None:
        """Make `threads` the choice: short chunks first, and probes from the short interval."""
        self.best_threads = threads
        self._chunk_s = PROBE_S
        self._probe_interval_s = PROBE_INTERVAL_S
        self._next_probe_at = self.clock() + self._probe_interval_s


def _substeps_for(duration_s: float, seconds_per_substep: float) -> int:
    """Substeps that last about `duration_s` at `seconds_per_substep` (at least 1)."""
    if seconds_per_substep <= 0:
        return 1 << 30
    return max(1, int(duration_s / seconds_per_substep))


_choosers: dict[tuple[int, int], ThreadChooser] = {}
_choosers_lock = threading.Lock()
MAX_CHOOSERS = 256


def chooser_for(voxel_count: int, link_count: int) -> ThreadChooser:
    """The process's `ThreadChooser` for bodies of this size (the load of the machine and the
    size decide the best thread count, so bodies of one size share their timings)."""
    key = (voxel_count, link_count)
    with _choosers_lock:
        chooser = _choosers.get(key)
        if chooser is None:
            if len(_choosers) >= MAX_CHOOSERS:
                _choosers.clear()
            # ~110 ns per voxel-substep on one core (docs/benchmarks.md)
            chooser = _choosers[key] = ThreadChooser(guess_seconds_per_substep=1.1e-7 * voxel_count)
        return chooser


class ThreadedKernel:
    """The parallel interval kernel under rule 2: `plan` picks the thread count and length of
    the next chunk, the call runs it on that many numba threads (numba's thread count is per
    calling thread; it is restored after) and reports the wall time to the chooser."""

    def __init__(self, kernel: Callable[..., int], voxel_count: int, link_count: int) -> None:
        self._kernel = kernel
        self._chooser = chooser_for(voxel_count, link_count)
        self._threads = 1
        self._substeps = 0

    def plan(self, substeps: int) -> int:
        """Plan the next chunk, of at most `substeps` substeps; return its substeps (the caller
        runs exactly that many: chunking changes no result)."""
        self._threads, self._substeps = self._chooser.plan(numba.get_num_threads(), substeps)
        return self._substeps

    def __call__(self, *args: object) -> int:
        """Run the kernel (`args` are the kernel's) for the chunk `plan` planned."""
        chooser = self._chooser
        previous = numba.get_num_threads()
        numba.set_num_threads(self._threads)
        started = chooser.clock()
        try:
            status = self._kernel(*args)
        finally:
            numba.set_num_threads(previous)
        chooser.record(self._threads, self._substeps, chooser.clock() - started)
        return status
