"""The service's kernel warm-up: the numba kernels a session runs, compiled (on a cold cache) or
loaded (from numba's disk cache) once, in a background thread, before any session's first step.

`voxplore serve` starts it as the service starts (`VOXPLORE_WARM_UP_KERNELS`, on by default),
so that /health and the viewer answer at once while it runs; without that, the first session
to run starts it. A session that runs meanwhile waits for it (its worker still takes pause and
stop), and says why: `KernelWarmup.note` is the service's, the viewer's and the CLI's
"compiling physics kernels (first run only)…" while numba compiles, or "loading the physics
kernels…" while it only loads them (about a second).

    kernels = KernelWarmup()
    kernels.start()               # once; later calls do nothing
    kernels.wait(0.25)            # True once they are ready (compiled, loaded, or failed)
    kernels.note                  # what a waiting session says, None once ready
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from exploration.warmup import warm_up
from sim.compilation import COMPILING_NOTE, compile_watch

logger = logging.getLogger(__name__)

LOADING_NOTE = "loading the physics kernels…"
"""What a waiting session says while numba only loads the kernels from its cache."""


class KernelWarmup:
    """Runs `warm` (by default `exploration.warmup.warm_up`) once, in a daemon thread."""

    def __init__(self, warm: Callable[[], object] = warm_up) -> None:
        self._warm = warm
        self._watch = compile_watch()  # installed before anything compiles
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._compilations_before = 0  # the process's count as the warm-up began
        self._compiled = False
        self.wall_time_s: float | None = None
        """How long the warm-up took (s), once it has ended."""

    def start(self) -> None:
        """Begin the warm-up in the background (once; later calls do nothing)."""
        with self._lock:
            if self._thread is not None:
                return
            self._compilations_before = self._watch.compilations
            self._thread = threading.Thread(target=self._run, name="kernel-warm-up", daemon=True)
            self._thread.start()

    def wait(self, timeout_s: float) -> bool:
        """Start the warm-up if it has not begun; wait at most `timeout_s` for it; whether the
        kernels are ready."""
        self.start()
        return self._ready.wait(timeout_s)

    @property
    def ready(self) -> bool:
        """Whether the warm-up has ended (a failed one too: a session then compiles, or fails,
        by itself, and says so)."""
        return self._ready.is_set()

    @property
    def compiled(self) -> bool:
        """Whether numba has compiled anything since the warm-up began (a cold cache), rather
        than only loaded the kernels."""
        if self.ready:
            return self._compiled
        return self._watch.compiling or self._watch.compilations > self._compilations_before

    @property
    def compiling(self) -> bool:
        """Whether numba compiles something now, in any thread (e.g. a kernel the warm-up does
        not cover, in a session's first step)."""
        return self._watch.compiling

    @property
    def note(self) -> str | None:
        """What a session waiting for the warm-up says, or None once it has ended."""
        if self.ready:
            return None
        return COMPILING_NOTE if self.compiled else LOADING_NOTE

    def _run(self) -> None:
        started = time.perf_counter()
        try:
            self._warm()
        except Exception:  # a session would meet the same problem, and report it
            logger.exception("the kernel warm-up failed; sessions compile their own")
        finally:
            self.wall_time_s = time.perf_counter() - started
            self._compiled = self._watch.compilations > self._compilations_before
            self._ready.set()
        what = "compiled" if self._compiled else "loaded"
        logger.info("physics kernels %s in %.1f s", what, self.wall_time_s)
