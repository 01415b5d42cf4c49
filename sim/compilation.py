"""Whether numba is compiling now: one process-wide watch on numba's compile events.

numba announces each compilation it makes with its `numba:compile` event (its documented Event
API), start and end, in the compiling thread; a kernel found in numba's disk cache is loaded
without one. Loading voxplore's kernels takes about a second; compiling them, on a cold cache
(the first run, or after a change of numba or of the kernels), takes tens of seconds, which is
what a user should be told about (`COMPILING_NOTE`).

    watch = compile_watch()       # installs the listener once per process
    watch.compiling               # True while numba compiles something, in any thread
    watch.compilations            # compilations begun so far in this process
    watch.on_start(callback)      # called as each compilation (not a nested one) begins
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from numba.core import event

COMPILING_NOTE = "compiling physics kernels (first run only)…"
"""What the service, the viewer and the command line say while the kernels compile."""

COMPILE_EVENT = "numba:compile"


class CompileWatch:
    """Counts numba's compilations, nested ones (a kernel compiling the kernels it calls) once."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._depth: dict[int, int] = {}  # thread id → nesting of its compilations in flight
        self._compilations = 0
        self._callbacks: list[Callable[[], None]] = []

    @property
    def compiling(self) -> bool:
        """Whether a compilation is in flight in any thread of this process."""
        with self._lock:
            return bool(self._depth)

    @property
    def compilations(self) -> int:
        """Outermost compilations begun in this process since the watch was installed."""
        with self._lock:
            return self._compilations

    def on_start(self, callback: Callable[[], None]) -> None:
        """Call `callback()` (in the compiling thread) as each outermost compilation begins."""
        with self._lock:
            self._callbacks.append(callback)

    def remove(self, callback: Callable[[], None]) -> None:
        """Stop calling a callback given to `on_start` (no error if it is not there)."""
        with self._lock:
            if callback in self._callbacks:
                self._callbacks.remove(callback)

    def began(self) -> None:
        """A compilation began in the calling thread (numba's event, through `_Relay`)."""
        thread = threading.get_ident()
        with self._lock:
            depth = self._depth.get(thread, 0)
            self._depth[thread] = depth + 1
            outermost = depth == 0
            if outermost:
                self._compilations += 1
            callbacks = list(self._callbacks) if outermost else []
        for callback in callbacks:
            callback()

    def ended(self) -> None:
        """A compilation of the calling thread ended, compiled or failed."""
        thread = threading.get_ident()
        with self._lock:
            depth = self._depth.get(thread, 0) - 1
            if depth > 0:
                self._depth[thread] = depth
            else:
                self._depth.pop(thread, None)


_install_lock = threading.Lock()
_watch: CompileWatch | None = None


def compile_watch() -> CompileWatch:
    """The process's watch, installed on numba's compile event at the first call (numba's
    events, like its compiler, are process-wide)."""
    global _watch
    with _install_lock:
        if _watch is None:
            _watch = CompileWatch()
            event.register(COMPILE_EVENT, _Relay(_watch))
        return _watch


class _Relay(event.Listener):
    """numba's listener: hands the start and the end of each compilation to the watch."""

    def __init__(self, watch: CompileWatch) -> None:
        self._watch = watch

    def on_start(self, ev: event.Event) -> None:
        self._watch.began()

    def on_end(self, ev: event.Event) -> None:
        self._watch.ended()
