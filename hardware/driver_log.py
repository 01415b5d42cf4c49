"""The rig driver's logs: the sample history, the event log, and status snapshots built from them.

`DriverLog` keeps the latest `history_samples` samples and the latest `EVENT_LOG_SIZE` events,
each numbered from 0 since the driver was built, so a reader asks for "everything from index i"
and learns from the totals what it missed. The I/O thread appends (holding the driver's lock,
methods ending in ``_locked``); API threads read and wait on the same lock, which is the
driver's `threading.Condition`, so a waiter wakes when the I/O thread notifies it.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Literal, TypeVar

from hardware.driver_types import LinkState, ReceivedSample, RigConfig, RigEvent, RigStatus
from hardware.link_facts import LinkFacts
from hardware.protocol import DeviceFlag, EventCode

EVENT_LOG_SIZE = 1024

T = TypeVar("T")


class DriverLog:
    """Samples and events as received, on the driver's lock `lock`."""

    def __init__(self, lock: threading.Condition, history_samples: int) -> None:
        self._lock = lock
        self._samples: deque[ReceivedSample] = deque(maxlen=history_samples)
        self._events: deque[RigEvent] = deque(maxlen=EVENT_LOG_SIZE)
        self.sample_total = 0  # samples received so far: the index of the next one
        self.event_total = 0
        self._event_total_at_sample = 0  # events logged before the latest sample arrived

    # -- writing and peeking (the caller holds the lock) ---------------------------------------

    def add_sample_locked(self, received: ReceivedSample) -> None:
        """Append a sample (no notify: the I/O thread notifies once per read)."""
        self._samples.append(received)
        self.sample_total += 1
        self._event_total_at_sample = self.event_total

    def latest_sample_locked(self) -> ReceivedSample | None:
        """The newest sample in the history, if any."""
        return self._samples[-1] if self._samples else None

    def events_since_sample_locked(self) -> list[RigEvent]:
        """The events logged after the newest sample arrived, oldest first."""
        return _tail(self._events, self.event_total - self._event_total_at_sample)

    def add_event_locked(
        self,
        code: str,
        detail: int,
        source: Literal["device", "host"],
        text: str,
        link_epoch: int,
    ) -> None:
        """Append an event stamped now, and wake the waiters."""
        self._events.append(
            RigEvent(self.event_total, code, detail, source, time.monotonic(), link_epoch, text)
        )
        self.event_total += 1
        self._lock.notify_all()

    # -- reading and waiting (from any thread) -------------------------------------------------

    @property
    def sample_count(self) -> int:
        """How many samples were received so far (the index of the next one)."""
        with self._lock:
            return self.sample_total

    @property
    def event_count(self) -> int:
        """How many events were logged so far (the index of the next one)."""
        with self._lock:
            return self.event_total

    def samples_after(self, index: int) -> list[ReceivedSample]:
        """Samples with index >= `index` still in the history."""
        with self._lock:
            return _tail(self._samples, self.sample_total - index)

    def events_after(self, index: int) -> list[RigEvent]:
        """Events with index >= `index` still in the log."""
        with self._lock:
            return _tail(self._events, self.event_total - index)

    def wait_for_events(self, index: int, timeout_s: float) -> list[RigEvent]:
        """Wait up to `timeout_s` for events with index >= `index`; return them (maybe none)."""
        with self._lock:
            self._lock.wait_for(lambda: self.event_total > index, max(0.0, timeout_s))
            return _tail(self._events, self.event_total - index)

    def wait_for_sample(self, index: int, timeout_s: float) -> bool:
        """Wait until a sample with index >= `index` arrived."""
        with self._lock:
            return self._lock.wait_for(lambda: self.sample_total > index, max(0.0, timeout_s))


def build_status_locked(
    facts: LinkFacts, log: DriverLog, config: RigConfig, overlong_lines: int
) -> RigStatus:
    """The snapshot of the link and its latest sample (the caller holds the driver's lock)."""
    now_s = time.monotonic()
    latest = log.latest_sample_locked()
    sample = latest.sample if latest else None
    age_s = now_s - latest.host_time_s if latest else None
    fresh = latest is not None and latest.link_epoch == facts.link_epoch
    hi = facts.hi
    counters = facts.counters
    return RigStatus(
        state=facts.state,
        port=facts.port_path,
        firmware_name=hi.firmware_name if hi else None,
        firmware_version=hi.firmware_version if hi else None,
        boot_id=facts.boot_id,
        n_chambers=config.n_chambers,
        link_epoch=facts.link_epoch,
        armed=facts.armed,
        estop_latched=facts.estop_latched,
        latched_reason=facts.latched_reason,
        last_fault=facts.last_fault,
        sensors_stale=not fresh or age_s is None or age_s > config.stale_after_s,
        last_sample_age_s=age_s,
        pressure_kpa=tuple(p / 10 for p in sample.pressure_dkpa) if sample else None,
        accel_g=_accel_g(sample.accel_mg) if sample else None,
        bend_adc=sample.bend_adc if sample else None,
        device_flags=_flag_names(_device_flags_locked(facts, log, latest)),
        samples_received=log.sample_total,
        samples_lost=counters.samples_lost,
        stream_gap_warnings=counters.stream_gap_warnings,
        frames_bad=counters.frames_bad,
        noise_lines=counters.noise_lines,
        overlong_lines=overlong_lines,
        command_resends=counters.command_resends,
        reconnects=counters.reconnects,
        device_resets=counters.device_resets,
        round_trip_s=facts.round_trip_s,
    )


_VENTED = {
    EventCode.WDOG_VENT: DeviceFlag.WDOG,
    EventCode.SENSOR_FAULT: DeviceFlag.SENSOR_FAULT,
    EventCode.DUR_EXPIRED: DeviceFlag(0),
}
"""Device events that vent every chamber (the pump stops), with the flag each one sets."""


def _device_flags_locked(
    facts: LinkFacts, log: DriverLog, latest: ReceivedSample | None
) -> DeviceFlag:
    """The device's flags as far as the host knows them now: those of the latest sample of this
    link, updated by the device's events since (an event arrives before the sample that shows
    its effect, 1/stream rate later, or never if samples are lost); none while the link is
    down or before its first sample, when the device's state is unknown (it vents on host
    silence, and HELLO vents and disarms it)."""
    if latest is None or facts.state is not LinkState.READY:
        return DeviceFlag(0)
    if latest.link_epoch != facts.link_epoch:
        return DeviceFlag(0)
    flags = DeviceFlag(latest.sample.flags)
    for event in log.events_since_sample_locked():
        if event.source != "device":
            continue
        if event.code == EventCode.BOOT:
            flags = DeviceFlag(0)  # a reset: vented, disarmed, nothing latched
        elif event.code == EventCode.ESTOP:
            flags = (flags | DeviceFlag.ESTOP) & ~(DeviceFlag.ARMED | DeviceFlag.PUMP)
        elif event.code == EventCode.OVERP:
            flags |= DeviceFlag.OVERP  # one chamber vented; another may still inflate
        elif event.code in _VENTED:
            flags = (flags | _VENTED[EventCode(event.code)]) & ~DeviceFlag.PUMP
    return flags


def _tail(items: deque[T], count: int) -> list[T]:
    if count <= 0:
        return []
    return list(items)[-count:]


def _accel_g(accel_mg: tuple[int, int, int]) -> tuple[float, float, float]:
    x, y, z = accel_mg
    return (x / 1000, y / 1000, z / 1000)


def _flag_names(flags: int) -> tuple[str, ...]:
    return tuple(flag.name or "" for flag in DeviceFlag if flags & flag)
