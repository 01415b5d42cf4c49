"""Fixtures for the rig tests: an emulated rig on a real pty and fast driver settings.

Intervals are short (0.1 s steps, 0.3 s watchdog, 100 Hz stream) so the suite runs in seconds;
waits are on events or polls with a deadline, never fixed sleeps. The suite holds on a busy
machine (load 6 on 2 cores), where a thread may wait 100 ms and more for a CPU:

* what the device did is checked on its own clock (its events, `vented_since_s`, the samples'
  device times, the valve bits in them), which a late thread does not move;
* a bound on the host's side adds the lateness `lag` measured meanwhile (`tests.timing`);
* the driver's deadlines that a test does not test (`stale_after_s`, `silence_timeout_s`) are
  well above such waits; `STALE_CONFIG` is the one that tests staleness, with a stall that ends
  when the test says, not after a fixed time;
* a fault "mid-step" is injected once the step's command is applied, and a test steps until
  the fault surfaces (it may land between two steps, where the next one reports it).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterator

import pytest

from hardware.device_model import RigPhysics
from hardware.driver import RigDriver
from hardware.driver_types import RigConfig
from hardware.emulator import EmulatedRig
from tests.timing import LagProbe, lag_probe

WATCHDOG_S = 0.3
CONTROL_INTERVAL_S = 0.1
# the device checks the watchdog every millisecond; the emulator thread wakes every 2 ms
WATCHDOG_TOLERANCE_S = 0.02

FAST_CONFIG = RigConfig(
    stream_rate_hz=100,
    watchdog_s=WATCHDOG_S,
    heartbeat_s=0.08,
    handshake_timeout_s=2.0,
    hello_interval_s=0.2,
    reply_timeout_s=0.1,
    stale_after_s=0.5,
    silence_timeout_s=1.0,
    error_window_s=1.0,
    reconnect_initial_delay_s=0.05,
    reconnect_max_delay_s=0.3,
    # well above a busy machine's waits too: a test that unplugs the rig replugs it in its own
    # time (`test_giving_up_reconnecting_latches_and_reports` sets a short one to test it)
    reconnect_timeout_s=10.0,
)


STALE_CONFIG = dataclasses.replace(
    FAST_CONFIG,
    stale_after_s=0.1,
    watchdog_s=2.0,
    heartbeat_s=0.1,
    silence_timeout_s=3.0,
)
"""Stale after 0.1 s without a sample; a stall up to 2 s survives (watchdog, device silence)."""


def poll_until(predicate: Callable[[], bool], timeout_s: float, period_s: float = 0.005) -> bool:
    """Poll `predicate` until it holds or `timeout_s` passes; return whether it held."""
    deadline_s = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline_s:
            return False
        time.sleep(period_s)
    return True


@pytest.fixture
def lag() -> Iterator[LagProbe]:
    """How late this process's threads get the CPU during the test (`tests.timing`)."""
    with lag_probe() as probe:
        yield probe


@pytest.fixture
def rig() -> Iterator[EmulatedRig]:
    with EmulatedRig(physics=RigPhysics().noiseless(), seed=3) as emulated:
        yield emulated


@pytest.fixture
def make_driver(rig: EmulatedRig) -> Iterator[Callable[..., RigDriver]]:
    drivers: list[RigDriver] = []

    def make(config: RigConfig = FAST_CONFIG) -> RigDriver:
        driver = RigDriver(rig.port, config, locate=rig.locate)
        drivers.append(driver)
        return driver

    yield make
    for driver in drivers:
        driver.disconnect()


@pytest.fixture
def driver(make_driver: Callable[..., RigDriver]) -> RigDriver:
    connected = make_driver()
    connected.connect()
    return connected
