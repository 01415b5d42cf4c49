"""The command line's kernel warm-up: compile (or load) the numba kernels in the main process
before a command's work, saying "compiling physics kernels (first run only)…" on stderr while
numba compiles (a cold cache: the first run, or after a change of numba or of the kernels).

Done before a process pool forks, so that its workers inherit the kernels instead of each
compiling its own.

    with announce_compilation():   # says the note as the first compilation begins
        warm_up()                   # exploration.warmup
        run_exploration(...)        # a kernel the warm-up missed is announced too
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TextIO

from exploration.warmup import warm_up
from sim.compilation import COMPILING_NOTE, compile_watch


@contextmanager
def announce_compilation(stream: TextIO | None = None, quiet: bool = False) -> Iterator[None]:
    """While the block runs, say `COMPILING_NOTE` on `stream` (stderr) as numba's first
    compilation begins, once."""
    out = stream if stream is not None else sys.stderr
    watch = compile_watch()
    said: list[bool] = []

    def say() -> None:
        if not said:
            said.append(True)
            if not quiet:
                print(COMPILING_NOTE, file=out, flush=True)

    watch.on_start(say)
    try:
        yield
    finally:
        watch.remove(say)


def prepare_kernels(stream: TextIO | None = None, quiet: bool = False) -> float:
    """Compile or load the kernels of an exploration in this process, announcing a compilation
    (`announce_compilation`) and, after one, how long it took; the wall time (s)."""
    out = stream if stream is not None else sys.stderr
    watch = compile_watch()
    before = watch.compilations
    with announce_compilation(out, quiet):
        seconds = warm_up()
    if watch.compilations > before and not quiet:
        print(f"physics kernels compiled in {seconds:.0f} s and cached", file=out, flush=True)
    return seconds
