"""Rig stack figures against the emulated rig on a pty: latencies, stream timing, recovery.

Run: ``uv run python bench/bench_rig.py``. Prints one line per figure; takes about 10 s.
The emulator answers within its 2 ms loop, so these are host-stack figures, not a real board's.
"""

from __future__ import annotations

import os
import pty
import statistics
import time

import numpy as np

from hardware.body import RigBody
from hardware.driver import RigDriver
from hardware.driver_types import RigConfig
from hardware.emulator import EmulatedRig
from hardware.protocol import Action

CONFIG = RigConfig(stream_rate_hz=100, watchdog_s=0.5, heartbeat_s=0.1, reconnect_timeout_s=5.0)
INFLATE = (Action.INFLATE,) * 3


def report(name: str, values_s: list[float]) -> None:
    values_ms = np.array(values_s) * 1000
    median_ms, p95_ms = np.median(values_ms), np.percentile(values_ms, 95)
    print(
        f"{name:<34} median {median_ms:7.2f} ms   p95 {p95_ms:7.2f} ms"
        f"   max {values_ms.max():7.2f} ms   (n={len(values_ms)})"
    )


def timed(action: object) -> float:
    started_s = time.perf_counter()
    action()  # type: ignore[operator]
    return time.perf_counter() - started_s


def wait_for_recovery(driver: RigDriver, epoch: int) -> None:
    """Until the driver has noticed the fault (new link epoch) and is READY again."""
    deadline_s = time.monotonic() + 5.0
    while driver.status().link_epoch == epoch and time.monotonic() < deadline_s:
        driver.wait_for_events(driver.event_count, 0.01)
    driver.wait_until_ready(5.0)


def bench_link(rig: EmulatedRig) -> None:
    driver = RigDriver(rig.port, CONFIG, locate=rig.locate)
    report("connect (HELLO..ACK CFG)", [timed(driver.connect)])
    driver.arm()
    report("command -> ACK", [timed(lambda: driver.command(INFLATE, 1.0)) for _ in range(200)])
    round_trips = []
    for _ in range(30):
        driver.wait_for_sample(driver.sample_count + 10, 1.0)
        round_trips.append(driver.status().round_trip_s or 0.0)
    report("PING -> PONG", round_trips)
    start = driver.sample_count
    driver.wait_for_sample(start + 300, 5.0)
    arrivals = [s.host_time_s for s in driver.samples_after(start)]
    report("S inter-arrival (100 Hz)", list(np.diff(arrivals)))
    device_ms = [s.sample.device_time_ms for s in driver.samples_after(start)]
    print(f"{'S device period':<34} mean {statistics.mean(np.diff(device_ms)):.2f} ms")
    latencies = []
    for _ in range(20):
        driver.arm(clear_estop=True)
        driver.command(INFLATE, 1.0)
        started_s = time.perf_counter()
        driver.estop()
        rig.wait_for(lambda s: s.estop_latched, 1.0)
        latencies.append(time.perf_counter() - started_s)
    report("estop() -> device vented", latencies)
    driver.arm(clear_estop=True)
    recoveries = []
    for _ in range(5):
        epoch = driver.status().link_epoch
        started_s = time.perf_counter()
        rig.reset(boot_delay_s=0.0)
        wait_for_recovery(driver, epoch)
        recoveries.append(time.perf_counter() - started_s)
    report("device reset -> READY", recoveries)
    epoch = driver.status().link_epoch
    started_s = time.perf_counter()
    rig.unplug()
    placeholder = pty.openpty()  # so that the rig comes back under another name
    rig.replug()
    wait_for_recovery(driver, epoch)
    report("unplug+replug -> READY", [time.perf_counter() - started_s])
    for fd in placeholder:
        os.close(fd)
    status = driver.status()
    print(
        f"{'counters':<34} lost {status.samples_lost}, bad {status.frames_bad}, "
        f"resends {status.command_resends}, reconnects {status.reconnects}"
    )
    driver.disconnect()


def bench_body(rig: EmulatedRig) -> None:
    interval_s = 0.2
    body = RigBody(RigDriver(rig.port, CONFIG), control_interval_s=interval_s, settle_s=0.2)
    body.reset()
    rng = np.random.default_rng(0)
    overruns = []
    for _ in range(20):
        overruns.append(timed(lambda: body.step(rng.uniform(-1, 1, 3))) - interval_s)
    report("RigBody.step overrun (0.2 s)", overruns)
    body.close()


def main() -> None:
    with EmulatedRig(seed=1) as rig:
        bench_link(rig)
    with EmulatedRig(seed=2) as rig:
        bench_body(rig)


if __name__ == "__main__":
    main()
