"""Real-time bounds that hold on a busy machine: measure how late this process gets the CPU.

A test of a real-time component (the rig's driver, body and emulator, each in its own thread)
can bound a delay only by what the machine allows at that moment: on an idle machine a thread
wakes within a millisecond, beside a CPU hog (load 6 on 2 cores) it may wait 100 ms and more. A
fixed allowance holds on one machine and not on the other, and a longer fixed sleep only makes
the suite slower. `LagProbe` measures instead: a thread that sleeps two milliseconds at a time
records how much longer each sleep took, i.e. how long a thread of this process, ready to run,
waited for a CPU and the interpreter lock. A bound adds `slack_s(hops)`, the worst wait seen so
far times the number of thread hand-offs the measured path takes; on an idle machine that is
nearly nothing, so the bound stays as tight as it was.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

PROBE_PERIOD_S = 0.002


class LagProbe:
    """The worst wake-up lateness of a thread of this process, measured while it runs."""

    def __init__(self, period_s: float = PROBE_PERIOD_S) -> None:
        self.period_s = period_s
        self._worst_s = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="lag-probe", daemon=True)

    def start(self) -> LagProbe:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

    @property
    def worst_s(self) -> float:
        """The longest a sleep overran so far (s)."""
        return self._worst_s

    def slack_s(self, hops: int = 1) -> float:
        """What a real-time bound adds: the worst lateness seen, once per thread hand-off."""
        return hops * self._worst_s

    def _run(self) -> None:
        while not self._stop.is_set():
            started_s = time.monotonic()
            time.sleep(self.period_s)
            self._worst_s = max(self._worst_s, time.monotonic() - started_s - self.period_s)


@contextmanager
def lag_probe(period_s: float = PROBE_PERIOD_S) -> Iterator[LagProbe]:
    """A running `LagProbe`, stopped on exit."""
    probe = LagProbe(period_s).start()
    try:
        yield probe
    finally:
        probe.stop()
