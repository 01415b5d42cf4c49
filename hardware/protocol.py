"""The rig line protocol: messages, CRC, framing, strict encode and decode.

One message per line, ``$<TYPE>,<f1>,...,<fn>*<CRC>\\n``: CRC is four upper-case hex digits of
CRC-16/CCITT-FALSE over the bytes strictly between ``$`` and ``*``; fields are decimal integers
in fixed units (mg, 0.1 kPa, ms, raw ADC) or short upper-case tokens. At most
`MAX_LINE_BYTES` bytes per line including the newline. See ``hardware/PROTOCOL.md``.

Every message is a frozen dataclass that validates its own fields, so a message that can be built
can be sent, and `decode` rejects exactly what `__post_init__` rejects.

This module is the protocol's one import path; it is made of three parts:

* `hardware.protocol_fields`: version, limits and units, the token enums and bit fields;
* `hardware.protocol_messages`: the message dataclasses and their field validation;
* `hardware.protocol_wire`: CRC, `encode`, `decode` and `LineFramer`.
"""

from __future__ import annotations

from hardware.protocol_fields import (
    ACCEL_RANGE_MG,
    ADC_RANGE,
    DURATION_RANGE_MS,
    FIRMWARE_NAME,
    MAX_CHAMBERS,
    PRESSURE_LIMIT_RANGE_DKPA,
    PRESSURE_READING_RANGE_DKPA,
    PROTOCOL_VERSION,
    STREAM_RATE_RANGE_HZ,
    U16_MAX,
    U32_MAX,
    WATCHDOG_RANGE_MS,
    Action,
    DeviceFlag,
    EventCode,
    NakCode,
    Ref,
    actions_from_valve_bits,
    valve_bits,
)
from hardware.protocol_messages import (
    MESSAGE_TYPES,
    Ack,
    Arm,
    Command,
    Configure,
    DeviceMessage,
    Event,
    Hello,
    Hi,
    HostMessage,
    Message,
    Nak,
    Ping,
    Pong,
    Sample,
    Stop,
)
from hardware.protocol_wire import (
    MAX_LINE_BYTES,
    LineFramer,
    crc16_ccitt_false,
    decode,
    encode,
)

__all__ = [
    "ACCEL_RANGE_MG",
    "ADC_RANGE",
    "DURATION_RANGE_MS",
    "FIRMWARE_NAME",
    "MAX_CHAMBERS",
    "MAX_LINE_BYTES",
    "MESSAGE_TYPES",
    "PRESSURE_LIMIT_RANGE_DKPA",
    "PRESSURE_READING_RANGE_DKPA",
    "PROTOCOL_VERSION",
    "STREAM_RATE_RANGE_HZ",
    "U16_MAX",
    "U32_MAX",
    "WATCHDOG_RANGE_MS",
    "Ack",
    "Action",
    "Arm",
    "Command",
    "Configure",
    "DeviceFlag",
    "DeviceMessage",
    "Event",
    "EventCode",
    "Hello",
    "Hi",
    "HostMessage",
    "LineFramer",
    "Message",
    "Nak",
    "NakCode",
    "Ping",
    "Pong",
    "Ref",
    "Sample",
    "Stop",
    "actions_from_valve_bits",
    "crc16_ccitt_false",
    "decode",
    "encode",
    "valve_bits",
]
