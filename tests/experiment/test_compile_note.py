"""The command line says "compiling physics kernels (first run only)…" as numba begins to compile
(real compilations of small fresh functions), once per command, and only while the command runs."""

from __future__ import annotations

import io
from collections.abc import Callable

from numba import njit

from experiment.kernels import announce_compilation
from sim.compilation import COMPILING_NOTE


def fresh_kernel() -> Callable[[float], float]:
    """A numba function not compiled yet (a new one at each call)."""

    @njit(cache=False)
    def kernel(x: float) -> float:
        return 3.0 * x

    return kernel


def test_the_note_is_said_once_as_compiling_begins() -> None:
    out = io.StringIO()
    first, second, later = fresh_kernel(), fresh_kernel(), fresh_kernel()
    with announce_compilation(out):
        assert out.getvalue() == ""  # nothing compiled yet
        first(1.0)
        assert out.getvalue() == COMPILING_NOTE + "\n"
        second(1.0)
    later(1.0)  # after the command: not its business
    assert out.getvalue() == COMPILING_NOTE + "\n"


def test_nothing_is_said_without_a_compilation_or_when_quiet() -> None:
    compiled = fresh_kernel()
    compiled(1.0)
    out = io.StringIO()
    with announce_compilation(out):
        compiled(2.0)  # already compiled: numba does not compile again
    assert out.getvalue() == ""
    with announce_compilation(out, quiet=True):
        fresh_kernel()(1.0)
    assert out.getvalue() == ""
