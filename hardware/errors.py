"""Typed errors of the rig stack; each message says what to do next.

```
RigError
├── FrameError                   not a valid protocol message (also a ValueError)
├── RigConfigError               inconsistent host-side configuration (also a ValueError)
├── HandshakeError               no valid HI from the device
│   └── FirmwareMismatchError    HI came, but from another firmware or protocol version
├── RigDisconnectedError         the serial link is down, or the driver gave up on it
├── CommandNotAcknowledgedError  a CMD stayed unacknowledged after all resends
├── StaleSensorsError            the sensor stream stopped; no step may use old data
└── RigFaultError                the device reported a fault or refused a command
    ├── StepInterruptedError     device reset or link re-handshake during the step
    └── EStopActiveError         the e-stop is latched
```
"""

from __future__ import annotations

from enum import StrEnum


class RigError(Exception):
    """Base class of all rig errors."""


class FrameReject(StrEnum):
    """Why a received line was rejected."""

    NOT_FRAME = "not_frame"  # does not start with '$': boot noise or another sketch
    OVERLONG = "overlong"
    MALFORMED = "malformed"  # no '*CRC' trailer, bad characters
    BAD_CRC = "bad_crc"
    UNKNOWN_TYPE = "unknown_type"
    FIELD_COUNT = "field_count"
    FIELD_VALUE = "field_value"


class FrameError(RigError, ValueError):
    """A line that is not a valid protocol message; `reason` says which check failed."""

    def __init__(self, reason: FrameReject, detail: str) -> None:
        super().__init__(f"{reason.value}: {detail}")
        self.reason = reason


class RigConfigError(RigError, ValueError):
    """Host-side configuration that cannot work with this rig."""


class HandshakeError(RigError):
    """The device did not answer HELLO with a valid HI."""


class FirmwareMismatchError(HandshakeError):
    """The device answered, but runs another firmware or protocol version; no valve was driven."""


class RigDisconnectedError(RigError):
    """The serial link is down (unplugged, closed) or the driver gave up reconnecting."""


class CommandNotAcknowledgedError(RigError):
    """A command was resent and never acknowledged; the driver sent STOP to be safe."""


class StaleSensorsError(RigError):
    """No sensor sample arrived recently enough to step on."""


class RigFaultError(RigError):
    """The device reported a fault (or refused a command); `code` names it."""

    def __init__(self, message: str, code: str = "FAULT") -> None:
        super().__init__(message)
        self.code = code


class StepInterruptedError(RigFaultError):
    """The step was cut short by a device reset or a link re-handshake; do not analyse it."""


class EStopActiveError(RigFaultError):
    """The e-stop is latched: the rig is vented and refuses commands until re-armed."""
