"""The rig line protocol: messages, CRC, framing, strict encode and decode.

One message per line, ``$<TYPE>,<f1>,...,<fn>*<CRC>\\n``: CRC is four upper-case hex digits of
CRC-16/CCITT-FALSE over the bytes strictly between ``$`` and ``*``; fields are decimal integers
in fixed units (mg, 0.1 kPa, ms, raw ADC) or short upper-case tokens. At most
`MAX_LINE_BYTES` bytes per line including the newline. See ``hardware/PROTOCOL.md``.

Every message is a frozen dataclass that validates its own fields, so a message that can be built
can be sent, and `decode` rejects exactly what `__post_init__` rejects.
"""

from __future__ import annotations

import binascii
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import IntFlag, StrEnum
from typing import ClassVar

from hardware.errors import FrameError, FrameReject

PROTOCOL_VERSION = 1
FIRMWARE_NAME = "voxplore-rig"
MAX_LINE_BYTES = 120
MAX_CHAMBERS = 4

U16_MAX = 0xFFFF
U32_MAX = 0xFFFF_FFFF
STREAM_RATE_RANGE_HZ = (10, 100)
WATCHDOG_RANGE_MS = (300, 5000)
DURATION_RANGE_MS = (1, 10_000)
PRESSURE_LIMIT_RANGE_DKPA = (1, 9999)
PRESSURE_READING_RANGE_DKPA = (-999, 9999)
ACCEL_RANGE_MG = (-16_000, 16_000)
ADC_RANGE = (0, 1023)

_INTEGER = re.compile(r"-?(0|[1-9][0-9]{0,10})\Z")
_NAME = re.compile(r"[A-Za-z0-9_.-]{1,16}\Z")
_BODY_CHARS = re.compile(r"[A-Z][A-Za-z0-9_.,-]*\Z")


def crc16_ccitt_false(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection); check value 0x29B1."""
    return binascii.crc_hqx(data, 0xFFFF)


class Action(StrEnum):
    """What one chamber's valves do: inlet open, exhaust open, or both shut."""

    INFLATE = "I"
    DEFLATE = "D"
    HOLD = "H"


class Ref(StrEnum):
    """Which request an ACK or NAK answers."""

    CFG = "CFG"
    CMD = "CMD"
    STOP = "STOP"
    ARM = "ARM"


class NakCode(StrEnum):
    """Why the device refused a valid request."""

    RANGE = "RANGE"  # a value beyond the firmware's absolute limits
    NOCFG = "NOCFG"  # CMD or ARM before CFG
    NOTARMED = "NOTARMED"  # CMD while disarmed (after boot, HELLO or STOP)
    ESTOP = "ESTOP"  # CMD while the e-stop is latched
    FAULT = "FAULT"  # CMD or ARM while a sensor fault persists
    CHAMBERS = "CHAMBERS"  # wrong number of chambers in CFG or CMD


class EventCode(StrEnum):
    """Device-side events, sent unsolicited as EV lines."""

    BOOT = "BOOT"
    WDOG_VENT = "WDOG_VENT"
    OVERP = "OVERP"
    ESTOP = "ESTOP"
    DUR_EXPIRED = "DUR_EXPIRED"
    SENSOR_FAULT = "SENSOR_FAULT"


class DeviceFlag(IntFlag):
    """Bits of the S message's `flags` field."""

    WDOG = 1  # vented by the host-silence watchdog; cleared by the next CMD
    OVERP = 2  # a chamber was vented for over-pressure; cleared by the next CMD
    ESTOP = 4  # e-stop latched; cleared by ARM
    SENSOR_FAULT = 8  # implausible sensor, vented; cleared by ARM once plausible
    ARMED = 16
    PUMP = 32


def valve_bits(actions: Sequence[Action]) -> int:
    """The S `valves` field: bit 2i = inlet of chamber i open, bit 2i+1 = its exhaust open."""
    bits = 0
    for index, action in enumerate(actions):
        if action is Action.INFLATE:
            bits |= 1 << (2 * index)
        elif action is Action.DEFLATE:
            bits |= 1 << (2 * index + 1)
    return bits


def actions_from_valve_bits(valves: int, n_chambers: int) -> tuple[Action, ...]:
    """Inverse of `valve_bits` (both bits set is reported as DEFLATE: the exhaust wins)."""
    actions = []
    for index in range(n_chambers):
        if valves >> (2 * index + 1) & 1:
            actions.append(Action.DEFLATE)
        elif valves >> (2 * index) & 1:
            actions.append(Action.INFLATE)
        else:
            actions.append(Action.HOLD)
    return tuple(actions)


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


def encode(message: Message) -> bytes:
    """The wire line of `message`, newline included."""
    body = ",".join([message.TYPE, *message.to_fields()]).encode("ascii")
    line = b"$%s*%04X\n" % (body, crc16_ccitt_false(body))
    if len(line) > MAX_LINE_BYTES:
        raise ValueError(f"{message.TYPE} line is {len(line)} bytes, limit {MAX_LINE_BYTES}")
    return line


def decode(line: bytes) -> Message:
    """Parse one line (with or without its newline); raise `FrameError` saying why it is invalid."""
    if len(line) > MAX_LINE_BYTES:
        raise FrameError(FrameReject.OVERLONG, f"{len(line)} bytes, limit {MAX_LINE_BYTES}")
    line = line.removesuffix(b"\n").removesuffix(b"\r")
    if not line.startswith(b"$"):
        raise FrameError(FrameReject.NOT_FRAME, f"line does not start with '$': {line[:20]!r}")
    try:
        text = line.decode("ascii")
    except UnicodeDecodeError as error:
        raise FrameError(FrameReject.MALFORMED, "non-ASCII byte") from error
    if len(text) < 7 or text[-5] != "*":
        raise FrameError(FrameReject.MALFORMED, "missing '*XXXX' CRC trailer")
    body, crc_text = text[1:-5], text[-4:]
    if not re.fullmatch(r"[0-9A-F]{4}", crc_text) or not _BODY_CHARS.match(body):
        raise FrameError(FrameReject.MALFORMED, f"bad characters in {text!r}")
    if int(crc_text, 16) != crc16_ccitt_false(body.encode("ascii")):
        raise FrameError(FrameReject.BAD_CRC, f"CRC {crc_text} does not match {text!r}")
    type_name, *fields = body.split(",")
    message_type = MESSAGE_TYPES.get(type_name)
    if message_type is None:
        raise FrameError(FrameReject.UNKNOWN_TYPE, f"unknown message type {type_name!r}")
    try:
        return message_type.from_fields(fields)
    except ValueError as error:
        if isinstance(error, FrameError):
            raise
        raise FrameError(FrameReject.FIELD_VALUE, f"{type_name}: {error}") from error


class LineFramer:
    """Splits a byte stream into complete lines; drops lines longer than `MAX_LINE_BYTES`.

    `feed` returns every complete line (newline stripped). Bytes after an overlong run are
    discarded up to the next newline, because the rest of that line cannot be trusted either.
    """

    def __init__(self, max_line_bytes: int = MAX_LINE_BYTES) -> None:
        self.max_line_bytes = max_line_bytes
        self.overlong_dropped = 0
        self._buffer = bytearray()
        self._discarding = False

    def feed(self, data: bytes) -> list[bytes]:
        """Append `data`; return the lines it completed."""
        lines = []
        *complete, tail = data.split(b"\n")
        for chunk in complete:
            self._append(chunk)
            if not self._discarding:
                lines.append(bytes(self._buffer))
            self.reset()
        self._append(tail)
        return lines

    def reset(self) -> None:
        """Forget any partial line (after reopening the port)."""
        self._buffer.clear()
        self._discarding = False

    def _append(self, chunk: bytes) -> None:
        if self._discarding:
            return
        self._buffer += chunk
        if len(self._buffer) >= self.max_line_bytes:  # the newline would make it overlong
            self.overlong_dropped += 1
            self._buffer.clear()
            self._discarding = True
