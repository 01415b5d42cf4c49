"""Value types of the rig driver: its configuration, link states, samples, events and status.

All are immutable, so they can cross threads (the service reads `RigStatus` while a session
steps; `dataclasses.asdict(status)` is JSON-ready).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Literal

from hardware.errors import RigConfigError
from hardware.protocol import (
    FIRMWARE_NAME,
    STREAM_RATE_RANGE_HZ,
    WATCHDOG_RANGE_MS,
    Configure,
    Sample,
)


class LinkState(StrEnum):
    """Where the driver's link to the device stands."""

    DISCONNECTED = "disconnected"  # never connected, or disconnected on request
    CONNECTING = "connecting"
    READY = "ready"  # handshaken and configured; commands need `arm()` first
    RECONNECTING = "reconnecting"
    FAILED = "failed"  # gave up; call disconnect() then connect() again


class HostEvent(StrEnum):
    """Events the driver itself logs beside the device's `EventCode`s."""

    LINK_LOST = "LINK_LOST"
    DEVICE_RESET = "DEVICE_RESET"
    DEVICE_SILENT = "DEVICE_SILENT"
    ERROR_RATE = "ERROR_RATE"
    RECONNECTED = "RECONNECTED"
    ESTOP_REQUESTED = "ESTOP_REQUESTED"
    GAVE_UP = "GAVE_UP"


@dataclass(frozen=True)
class RigConfig:
    """Timing, limits and recovery policy of the driver (seconds, kPa)."""

    stream_rate_hz: int = 50
    watchdog_s: float = 1.0
    heartbeat_s: float = 0.25
    chamber_max_pressure_kpa: tuple[float, ...] = (35.0, 35.0, 35.0)
    firmware_name: str = FIRMWARE_NAME
    baudrate: int = 115200
    handshake_timeout_s: float = 5.0
    hello_interval_s: float = 0.5
    reply_timeout_s: float = 0.2
    command_attempts: int = 3
    stale_after_s: float = 0.5
    silence_timeout_s: float = 1.0
    error_rate_limit: float = 0.05
    error_window_s: float = 2.0
    error_min_frames: int = 20
    reconnect_initial_delay_s: float = 0.1
    reconnect_max_delay_s: float = 2.0
    reconnect_timeout_s: float = 30.0
    read_timeout_s: float = 0.02
    history_samples: int = 4096

    def __post_init__(self) -> None:
        low_hz, high_hz = STREAM_RATE_RANGE_HZ
        if not low_hz <= self.stream_rate_hz <= high_hz:
            raise RigConfigError(f"stream_rate_hz must be in [{low_hz}, {high_hz}]")
        low_ms, high_ms = WATCHDOG_RANGE_MS
        if not low_ms <= round(self.watchdog_s * 1000) <= high_ms:
            raise RigConfigError(f"watchdog_s must be in [{low_ms / 1000}, {high_ms / 1000}] s")
        if not 0 < self.heartbeat_s <= self.watchdog_s / 2:
            raise RigConfigError("heartbeat_s must be at most half of watchdog_s, or it vents")
        if not all(0.1 <= p <= 999.9 for p in self.chamber_max_pressure_kpa):
            raise RigConfigError("chamber_max_pressure_kpa values must be in [0.1, 999.9] kPa")
        if self.command_attempts < 1 or self.stale_after_s <= 0 or self.silence_timeout_s <= 0:
            raise RigConfigError("command_attempts, stale_after_s, silence_timeout_s must be > 0")

    @property
    def n_chambers(self) -> int:
        return len(self.chamber_max_pressure_kpa)

    def configure_message(self) -> Configure:
        return Configure(
            self.stream_rate_hz,
            round(self.watchdog_s * 1000),
            tuple(round(p * 10) for p in self.chamber_max_pressure_kpa),
        )


@dataclass(frozen=True)
class ReceivedSample:
    """One S message with its host receive time (monotonic s) and link identity."""

    sample: Sample
    host_time_s: float
    boot_id: int
    link_epoch: int


@dataclass(frozen=True)
class RigEvent:
    """A device event (`EventCode`) or a host-side one (`HostEvent`), in arrival order."""

    index: int
    code: str
    detail: int
    source: Literal["device", "host"]
    host_time_s: float
    link_epoch: int
    message: str


@dataclass(frozen=True)
class RigStatus:
    """A consistent snapshot of the driver and the last sample; safe to hand to other threads."""

    state: LinkState
    port: str | None
    firmware_name: str | None
    firmware_version: int | None
    boot_id: int | None
    n_chambers: int
    link_epoch: int
    armed: bool
    estop_latched: bool
    latched_reason: str | None
    last_fault: str | None
    sensors_stale: bool
    last_sample_age_s: float | None
    pressure_kpa: tuple[float, ...] | None
    accel_g: tuple[float, float, float] | None
    bend_adc: tuple[int, ...] | None
    device_flags: tuple[str, ...]  # latest sample's, updated by the device's events since
    samples_received: int
    samples_lost: int
    stream_gap_warnings: int
    frames_bad: int
    noise_lines: int
    overlong_lines: int
    command_resends: int
    reconnects: int
    device_resets: int
    round_trip_s: float | None
