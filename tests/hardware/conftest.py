"""Fixtures for the rig tests: an emulated rig on a real pty and fast driver settings.

Intervals are short (0.1 s steps, 0.3 s watchdog, 100 Hz stream) so the suite runs in seconds;
waits are on events or polls with a deadline, never fixed sleeps.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import pytest

from hardware.device_model import RigPhysics
from hardware.driver import RigDriver
from hardware.driver_types import RigConfig
from hardware.emulator import EmulatedRig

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
    stale_after_s=0.15,
    silence_timeout_s=0.5,
    error_window_s=1.0,
    reconnect_initial_delay_s=0.05,
    reconnect_max_delay_s=0.3,
    reconnect_timeout_s=3.0,
)


def poll_until(predicate: Callable[[], bool], timeout_s: float, period_s: float = 0.005) -> bool:
    """Poll `predicate` until it holds or `timeout_s` passes; return whether it held."""
    deadline_s = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline_s:
            return False
        time.sleep(period_s)
    return True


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
