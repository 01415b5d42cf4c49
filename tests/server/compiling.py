"""A real numba compilation that a test holds open as long as it needs: a small fresh function
whose typing (numba's `overload` hook, run inside the compilation) waits for the test's signal.
It stands in for the minute the physics kernels take to compile on a cold cache."""

from __future__ import annotations

import threading
from collections.abc import Callable

from numba import njit
from numba.extending import overload

HOLD_LIMIT_S = 60.0
"""A held compilation ends by itself after this, should a test fail before it lets it go."""


def held_compilation(release: threading.Event, inside: threading.Event) -> Callable[[], None]:
    """A function that compiles a new numba function; its compilation sets `inside` and then
    waits for `release`."""

    def probe() -> None:  # stands for work numba types while it compiles
        pass

    @overload(probe)
    def _typing_probe() -> Callable[[], None]:
        inside.set()
        release.wait(HOLD_LIMIT_S)
        return lambda: None

    @njit(cache=False)
    def kernel(x: float) -> float:
        probe()
        return x + 1.0

    def compile_it() -> None:
        kernel(1.0)

    return compile_it
