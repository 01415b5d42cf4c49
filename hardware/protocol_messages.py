"""The rig protocol's messages: one frozen dataclass per message type, validating its fields.

A message that can be built can be sent: `__post_init__` checks every field against the ranges
of `hardware.protocol_fields`, and `from_fields` (used by `hardware.protocol_wire.decode`) parses
the wire's text fields strictly and rejects exactly what `__post_init__` rejects.

Every message class has a `TYPE` (the wire's type token), `to_fields()` (its fields as the
wire's text, in order) and `from_fields(fields)` (the inverse; raises `FrameError` for a wrong
field count, `ValueError` for a bad value).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import ClassVar

from hardware.errors import FrameError, FrameReject
from hardware.protocol_fields import (
    ACCEL_RANGE_MG,
    ADC_RANGE,
    DURATION_RANGE_MS,
    MAX_CHAMBERS,
    PRESSURE_LIMIT_RANGE_DKPA,
    PRESSURE_READING_RANGE_DKPA,
    STREAM_RATE_RANGE_HZ,
    U16_MAX,
    U32_MAX,
    WATCHDOG_RANGE_MS,
    Action,
    EventCode,
    NakCode,
    Ref,
)

_INTEGER = re.compile(r"-?(0|[1-9][0-9]{0,10})\Z")
_NAME = re.compile(r"[A-Za-z0-9_.-]{1,16}\Z")


def _check_int(name: str, value: int, low: int, high: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ValueError(f"{name}={value!r} must be an integer in [{low}, {high}]")


def _check_chambers(name: str, values: Sequence[object]) -> None:
    if not 1 <= len(values) <= MAX_CHAMBERS:
        raise ValueError(f"{name} has {len(values)} chambers, expected 1..{MAX_CHAMBERS}")


def _parse_int(text: str) -> int:
    if not _INTEGER.match(text):
        raise ValueError(f"{text!r} is not a decimal integer")
    return int(text)


def _parse_ints(texts: Sequence[str]) -> tuple[int, ...]:
    return tuple(_parse_int(text) for text in texts)


def _expect_count(fields: Sequence[str], count: int) -> None:
    if len(fields) != count:
        raise FrameError(FrameReject.FIELD_COUNT, f"{len(fields)} fields, expected {count}")


@dataclass(frozen=True)
class Hello:
    """Host → device: start a session. The device vents, disarms and answers `Hi`."""

    TYPE: ClassVar[str] = "HELLO"
    protocol_version: int
    nonce: int

    def __post_init__(self) -> None:
        _check_int("protocol_version", self.protocol_version, 1, 99)
        _check_int("nonce", self.nonce, 0, U16_MAX)

    def to_fields(self) -> list[str]:
        return [str(self.protocol_version), str(self.nonce)]

    @classmethod
    def from_fields(cls, fields: list[str]) -> Hello:
        _expect_count(fields, 2)
        return cls(*_parse_ints(fields))


@dataclass(frozen=True)
class Configure:
    """Host → device: stream rate, host-silence watchdog and per-chamber pressure limit."""

    TYPE: ClassVar[str] = "CFG"
    rate_hz: int
    watchdog_ms: int
    max_pressure_dkpa: tuple[int, ...]

    def __post_init__(self) -> None:
        _check_int("rate_hz", self.rate_hz, *STREAM_RATE_RANGE_HZ)
        _check_int("watchdog_ms", self.watchdog_ms, *WATCHDOG_RANGE_MS)
        _check_chambers("max_pressure_dkpa", self.max_pressure_dkpa)
        for value in self.max_pressure_dkpa:
            _check_int("max_pressure_dkpa", value, *PRESSURE_LIMIT_RANGE_DKPA)

    def to_fields(self) -> list[str]:
        return [str(self.rate_hz), str(self.watchdog_ms), *map(str, self.max_pressure_dkpa)]

    @classmethod
    def from_fields(cls, fields: list[str]) -> Configure:
        if not 3 <= len(fields) <= 2 + MAX_CHAMBERS:
            raise FrameError(FrameReject.FIELD_COUNT, f"{len(fields)} fields in CFG")
        rate_hz, watchdog_ms, *limits = _parse_ints(fields)
        return cls(rate_hz, watchdog_ms, tuple(limits))


@dataclass(frozen=True)
class Command:
    """Host → device: chamber actions for at most `duration_ms`, then the device vents."""

    TYPE: ClassVar[str] = "CMD"
    seq: int
    actions: tuple[Action, ...]
    duration_ms: int

    def __post_init__(self) -> None:
        _check_int("seq", self.seq, 0, U16_MAX)
        _check_chambers("actions", self.actions)
        if not all(isinstance(action, Action) for action in self.actions):
            raise ValueError(f"actions {self.actions!r} must all be Action values")
        _check_int("duration_ms", self.duration_ms, *DURATION_RANGE_MS)

    def to_fields(self) -> list[str]:
        return [str(self.seq), "".join(self.actions), str(self.duration_ms)]

    @classmethod
    def from_fields(cls, fields: list[str]) -> Command:
        _expect_count(fields, 3)
        letters = fields[1]
        if not letters or any(letter not in "IDH" for letter in letters):
            raise ValueError(f"actions {letters!r} must be letters I, D or H")
        return cls(_parse_int(fields[0]), tuple(Action(c) for c in letters), _parse_int(fields[2]))


@dataclass(frozen=True)
class Ping:
    """Host → device: heartbeat; feeds the host-silence watchdog."""

    TYPE: ClassVar[str] = "PING"
    seq: int

    def __post_init__(self) -> None:
        _check_int("seq", self.seq, 0, U16_MAX)

    def to_fields(self) -> list[str]:
        return [str(self.seq)]

    @classmethod
    def from_fields(cls, fields: list[str]) -> Ping:
        _expect_count(fields, 1)
        return cls(_parse_int(fields[0]))


@dataclass(frozen=True)
class Stop:
    """Host → device: soft e-stop: vent all, pump off, disarm, latch until `Arm`."""

    TYPE: ClassVar[str] = "STOP"

    def to_fields(self) -> list[str]:
        return []

    @classmethod
    def from_fields(cls, fields: list[str]) -> Stop:
        _expect_count(fields, 0)
        return cls()


@dataclass(frozen=True)
class Arm:
    """Host → device: clear latched faults and accept commands (needs a prior `Configure`)."""

    TYPE: ClassVar[str] = "ARM"

    def to_fields(self) -> list[str]:
        return []

    @classmethod
    def from_fields(cls, fields: list[str]) -> Arm:
        _expect_count(fields, 0)
        return cls()


@dataclass(frozen=True)
class Hi:
    """Device → host: identity, answering `Hello`; `boot_id` changes at every device reset."""

    TYPE: ClassVar[str] = "HI"
    protocol_version: int
    firmware_name: str
    firmware_version: int
    boot_id: int
    n_chambers: int
    nonce: int

    def __post_init__(self) -> None:
        _check_int("protocol_version", self.protocol_version, 1, 99)
        if not isinstance(self.firmware_name, str) or not _NAME.match(self.firmware_name):
            raise ValueError(f"firmware_name {self.firmware_name!r} must match {_NAME.pattern}")
        _check_int("firmware_version", self.firmware_version, 0, U16_MAX)
        _check_int("boot_id", self.boot_id, 1, U32_MAX)
        _check_int("n_chambers", self.n_chambers, 1, MAX_CHAMBERS)
        _check_int("nonce", self.nonce, 0, U16_MAX)

    def to_fields(self) -> list[str]:
        return [
            str(self.protocol_version),
            self.firmware_name,
            str(self.firmware_version),
            str(self.boot_id),
            str(self.n_chambers),
            str(self.nonce),
        ]

    @classmethod
    def from_fields(cls, fields: list[str]) -> Hi:
        _expect_count(fields, 6)
        proto, name, version, boot_id, n_chambers, nonce = fields
        return cls(
            _parse_int(proto),
            name,
            _parse_int(version),
            _parse_int(boot_id),
            _parse_int(n_chambers),
            _parse_int(nonce),
        )


@dataclass(frozen=True)
class Ack:
    """Device → host: request `ref` accepted (`seq` is the CMD's, else 0)."""

    TYPE: ClassVar[str] = "ACK"
    ref: Ref
    seq: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.ref, Ref):
            raise ValueError(f"ref {self.ref!r} must be a Ref")
        _check_int("seq", self.seq, 0, U16_MAX)

    def to_fields(self) -> list[str]:
        return [self.ref.value, str(self.seq)]

    @classmethod
    def from_fields(cls, fields: list[str]) -> Ack:
        _expect_count(fields, 2)
        return cls(Ref(fields[0]), _parse_int(fields[1]))


@dataclass(frozen=True)
class Nak:
    """Device → host: request `ref` refused for reason `code`."""

    TYPE: ClassVar[str] = "NAK"
    ref: Ref
    seq: int
    code: NakCode

    def __post_init__(self) -> None:
        if not isinstance(self.ref, Ref) or not isinstance(self.code, NakCode):
            raise ValueError(f"NAK needs a Ref and a NakCode, got {self.ref!r}, {self.code!r}")
        _check_int("seq", self.seq, 0, U16_MAX)

    def to_fields(self) -> list[str]:
        return [self.ref.value, str(self.seq), self.code.value]

    @classmethod
    def from_fields(cls, fields: list[str]) -> Nak:
        _expect_count(fields, 3)
        return cls(Ref(fields[0]), _parse_int(fields[1]), NakCode(fields[2]))


@dataclass(frozen=True)
class Pong:
    """Device → host: heartbeat answer with the device clock."""

    TYPE: ClassVar[str] = "PONG"
    seq: int
    device_time_ms: int

    def __post_init__(self) -> None:
        _check_int("seq", self.seq, 0, U16_MAX)
        _check_int("device_time_ms", self.device_time_ms, 0, U32_MAX)

    def to_fields(self) -> list[str]:
        return [str(self.seq), str(self.device_time_ms)]

    @classmethod
    def from_fields(cls, fields: list[str]) -> Pong:
        _expect_count(fields, 2)
        return cls(*_parse_ints(fields))


@dataclass(frozen=True)
class Sample:
    """Device → host, streamed at the configured rate: one reading of every sensor.

    `accel_mg` body-frame acceleration (mg, gravity included), `bend_adc` raw 10-bit bend-sensor
    readings, `pressure_dkpa` gauge pressure per chamber (0.1 kPa), `valves` see `valve_bits`,
    `flags` a `DeviceFlag` bit field.
    """

    TYPE: ClassVar[str] = "S"
    seq: int
    device_time_ms: int
    accel_mg: tuple[int, int, int]
    bend_adc: tuple[int, ...]
    pressure_dkpa: tuple[int, ...]
    valves: int
    flags: int = field(default=0)

    def __post_init__(self) -> None:
        _check_int("seq", self.seq, 0, U16_MAX)
        _check_int("device_time_ms", self.device_time_ms, 0, U32_MAX)
        if len(self.accel_mg) != 3:
            raise ValueError(f"accel_mg needs 3 axes, got {len(self.accel_mg)}")
        for value in self.accel_mg:
            _check_int("accel_mg", value, *ACCEL_RANGE_MG)
        _check_chambers("bend_adc", self.bend_adc)
        if len(self.pressure_dkpa) != len(self.bend_adc):
            raise ValueError("bend_adc and pressure_dkpa must have one value per chamber each")
        for value in self.bend_adc:
            _check_int("bend_adc", value, *ADC_RANGE)
        for value in self.pressure_dkpa:
            _check_int("pressure_dkpa", value, *PRESSURE_READING_RANGE_DKPA)
        _check_int("valves", self.valves, 0, 0xFF)
        _check_int("flags", self.flags, 0, 0xFF)

    @property
    def n_chambers(self) -> int:
        """How many chambers the sample reports."""
        return len(self.bend_adc)

    def to_fields(self) -> list[str]:
        values = [
            self.seq,
            self.device_time_ms,
            *self.accel_mg,
            *self.bend_adc,
            *self.pressure_dkpa,
            self.valves,
            self.flags,
        ]
        return [str(value) for value in values]

    @classmethod
    def from_fields(cls, fields: list[str]) -> Sample:
        n_chambers, remainder = divmod(len(fields) - 7, 2)
        if remainder or not 1 <= n_chambers <= MAX_CHAMBERS:
            raise FrameError(FrameReject.FIELD_COUNT, f"{len(fields)} fields in S")
        values = _parse_ints(fields)
        seq, device_time_ms, ax, ay, az = values[:5]
        bends = values[5 : 5 + n_chambers]
        pressures = values[5 + n_chambers : 5 + 2 * n_chambers]
        return cls(seq, device_time_ms, (ax, ay, az), bends, pressures, values[-2], values[-1])


@dataclass(frozen=True)
class Event:
    """Device → host: something happened; `detail` is a chamber index (1-based) or 0."""

    TYPE: ClassVar[str] = "EV"
    code: EventCode
    detail: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.code, EventCode):
            raise ValueError(f"code {self.code!r} must be an EventCode")
        _check_int("detail", self.detail, 0, U16_MAX)

    def to_fields(self) -> list[str]:
        return [self.code.value, str(self.detail)]

    @classmethod
    def from_fields(cls, fields: list[str]) -> Event:
        _expect_count(fields, 2)
        return cls(EventCode(fields[0]), _parse_int(fields[1]))


HostMessage = Hello | Configure | Command | Ping | Stop | Arm
DeviceMessage = Hi | Ack | Nak | Pong | Sample | Event
Message = HostMessage | DeviceMessage

MESSAGE_TYPES: dict[str, type[Message]] = {
    cls.TYPE: cls
    for cls in (Hello, Configure, Command, Ping, Stop, Arm, Hi, Ack, Nak, Pong, Sample, Event)
}
