"""The rig protocol's field vocabulary: identity, limits and units, and the token enums.

What the fields of `hardware.protocol_messages` may hold: the protocol version and firmware
name, the ranges the firmware accepts (integers in fixed units: mg, 0.1 kPa, ms, raw ADC), the
short upper-case tokens (`Action`, `Ref`, `NakCode`, `EventCode`) and the S message's bit fields
(`DeviceFlag`, `valve_bits`). Shared by the messages, the driver and the device model.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import IntFlag, StrEnum

PROTOCOL_VERSION = 1
FIRMWARE_NAME = "voxplore-rig"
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
