"""The rig's firmware state machine and plant in Python, on an injected clock.

`RigDevice` re-states ``hardware/firmware/voxplore_rig`` (valves, host-silence watchdog,
per-command deadline, pressure limits, sensor plausibility, e-stop latch) over a simple plant
(`hardware.plant`: two 2/2 valves per chamber, exhaust normally open so unpowered = vent, and a
first-order pressure model). Every method takes the current time, so tests compare it with
analytic responses exactly; `hardware.emulator` serves it on a pseudo-terminal in real time.
Deterministic for a given seed and call sequence.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from hardware.plant import (  # callers import RigPhysics from here too
    RigPhysics,
    accelerometer_g,
    bend_sensor_adc,
    relax_pressure,
)
from hardware.protocol import (
    FIRMWARE_NAME,
    PROTOCOL_VERSION,
    Ack,
    Action,
    Arm,
    Command,
    Configure,
    DeviceFlag,
    DeviceMessage,
    Event,
    EventCode,
    Hello,
    Hi,
    Message,
    Nak,
    NakCode,
    Ping,
    Pong,
    Ref,
    Sample,
    Stop,
    valve_bits,
)

FIRMWARE_VERSION = 100  # 1.0.0, as major*100 + minor*10 + patch
ABSOLUTE_MAX_PRESSURE_DKPA = 450  # the firmware's own limit; CFG cannot raise it
FIRMWARE_LOOP_PERIOD_S = 0.001
ADC_IMPLAUSIBLE_LOW = 2  # a pressure ADC at or beyond these is a broken or shorted sensor
ADC_IMPLAUSIBLE_HIGH = 1021


@dataclass(frozen=True)
class DeviceSnapshot:
    """An immutable view of the emulated device, for tests and the command-line tool."""

    powered: bool
    boot_id: int
    armed: bool
    configured: bool
    estop_latched: bool
    flags: int
    actions: tuple[Action, ...]
    pressure_kpa: tuple[float, ...]
    commands_applied: int
    frames_rejected: int
    received: dict[str, int]
    events: tuple[tuple[float, Event], ...]  # (host monotonic time, event)
    last_valid_rx_s: float | None
    vented_since_s: float | None  # since when every chamber vents; None while one does not


class RigDevice:
    """The firmware state machine plus plant; every method takes the current time `now_s`.

    Time is any monotonic clock in seconds; the device clock `t_ms` counts from `boot`.
    """

    def __init__(
        self,
        *,
        n_chambers: int = 3,
        physics: RigPhysics | None = None,
        seed: int = 0,
        firmware_name: str = FIRMWARE_NAME,
        firmware_version: int = FIRMWARE_VERSION,
        protocol_version: int = PROTOCOL_VERSION,
    ) -> None:
        self.n_chambers = n_chambers
        self.physics = physics or RigPhysics()
        self.firmware_name = firmware_name
        self.firmware_version = firmware_version
        self.protocol_version = protocol_version
        self._rng = np.random.default_rng(seed)
        self.pressure_kpa = np.zeros(n_chambers)
        self.time_s = 0.0
        self.powered = False
        self.boot_id = 0
        self.commands_applied = 0
        self.frames_rejected = 0
        self.received: Counter[str] = Counter()
        self.events: list[tuple[float, Event]] = []
        self.stuck_pressure_adc: dict[int, int] = {}
        self.vented_since_s: float | None = None
        self._power_off_state()
        self._note_valves(self.time_s)

    # -- power -------------------------------------------------------------------------------

    def power_off(self, now_s: float) -> None:
        """Lose power: the firmware stops; unpowered valves vent."""
        self._integrate_to(now_s)
        self.powered = False
        self._power_off_state()
        self._note_valves(now_s)

    def boot(self, now_s: float) -> list[DeviceMessage]:
        """Power on (or reset): vent first, then announce with a fresh boot id."""
        self._integrate_to(now_s)
        self._power_off_state()
        self.powered = True
        self.boot_id = int(self._rng.integers(1, 2**32))
        self._boot_time_s = now_s
        self._next_loop_s = now_s
        self._note_valves(now_s)
        return self._emit([Event(EventCode.BOOT, 0)], now_s)

    def _power_off_state(self) -> None:
        self.actions = [Action.DEFLATE] * self.n_chambers
        self.config: Configure | None = None
        self.armed = False
        self.estop_latched = False
        self.sensor_fault = False
        self.flags_sticky = DeviceFlag(0)
        self.deadline_s: float | None = None
        self.last_valid_rx_s: float | None = None
        self.watchdog_fired = False
        self.last_command_seq: int | None = None
        self.next_sample_s: float | None = None
        self.sample_seq = 0
        self._boot_time_s = self.time_s
        self._next_loop_s = self.time_s

    # -- input -------------------------------------------------------------------------------

    def receive(self, message: Message, now_s: float) -> list[DeviceMessage]:
        """Handle one valid message at `now_s`; return what the device sends."""
        output = self.advance(now_s)
        if not self.powered:
            return output
        self.received[message.TYPE] += 1
        self.last_valid_rx_s = now_s
        output += self._emit(self._handle(message, now_s), now_s)
        self._note_valves(now_s)
        return output

    def reject_frame(self, now_s: float) -> list[DeviceMessage]:
        """Count an invalid line; it does not feed the watchdog."""
        self.frames_rejected += 1
        return self.advance(now_s)

    def _handle(self, message: Message, now_s: float) -> list[DeviceMessage]:
        match message:
            case Hello(nonce=nonce):
                self._vent()
                self.armed, self.config, self.next_sample_s = False, None, None
                self.last_command_seq = None
                return [self._hi(nonce)]
            case Configure():
                return [self._configure(message, now_s)]
            case Command():
                return [self._command(message, now_s)]
            case Ping(seq=seq):
                return [Pong(seq, self.device_time_ms(now_s))]
            case Stop():
                self._vent()
                self.armed, self.estop_latched = False, True
                return [Ack(Ref.STOP), Event(EventCode.ESTOP, 0)]
            case Arm():
                return [self._arm()]
        return []  # a device message sent to the device: ignored, like the firmware does

    def _hi(self, nonce: int) -> Hi:
        return Hi(
            self.protocol_version,
            self.firmware_name,
            self.firmware_version,
            self.boot_id,
            self.n_chambers,
            nonce,
        )

    def _configure(self, message: Configure, now_s: float) -> Ack | Nak:
        if len(message.max_pressure_dkpa) != self.n_chambers:
            return Nak(Ref.CFG, 0, NakCode.CHAMBERS)
        if max(message.max_pressure_dkpa) > ABSOLUTE_MAX_PRESSURE_DKPA:
            return Nak(Ref.CFG, 0, NakCode.RANGE)
        self.config = message
        self.next_sample_s = now_s
        return Ack(Ref.CFG)

    def _command(self, message: Command, now_s: float) -> Ack | Nak:
        refusal = self._command_refusal(message)
        if refusal is not None:
            return Nak(Ref.CMD, message.seq, refusal)
        if message.seq != self.last_command_seq:  # a repeated seq is a resend: ACK only
            self.last_command_seq = message.seq
            self.actions = list(message.actions)
            self.deadline_s = now_s + message.duration_ms / 1000
            self.flags_sticky &= ~(DeviceFlag.WDOG | DeviceFlag.OVERP)
            self.watchdog_fired = False
            self.commands_applied += 1
        return Ack(Ref.CMD, message.seq)

    def _command_refusal(self, message: Command) -> NakCode | None:
        if self.config is None:
            return NakCode.NOCFG
        if self.estop_latched:
            return NakCode.ESTOP
        if self.sensor_fault:
            return NakCode.FAULT
        if not self.armed:
            return NakCode.NOTARMED
        if len(message.actions) != self.n_chambers:
            return NakCode.CHAMBERS
        return None

    def _arm(self) -> Ack | Nak:
        if self.config is None:
            return Nak(Ref.ARM, 0, NakCode.NOCFG)
        if any(not self._plausible(adc) for adc in self._pressure_adc()):
            return Nak(Ref.ARM, 0, NakCode.FAULT)
        self.estop_latched = self.sensor_fault = False
        self.armed = True
        self.last_command_seq = None
        return Ack(Ref.ARM)

    # -- time --------------------------------------------------------------------------------

    def device_time_ms(self, now_s: float) -> int:
        """The device clock at `now_s`: ms since boot, wrapping at 2**32 like `millis()`."""
        return int((now_s - self._boot_time_s) * 1000) & 0xFFFF_FFFF

    def advance(self, now_s: float) -> list[DeviceMessage]:
        """Run the plant and the firmware main loop (every millisecond) up to `now_s`."""
        output: list[DeviceMessage] = []
        while self.powered and self._next_loop_s <= now_s:
            self._integrate_to(self._next_loop_s)
            self._next_loop_s += FIRMWARE_LOOP_PERIOD_S
            output += self._emit(self._firmware_loop(self.time_s), self.time_s)
            self._note_valves(self.time_s)
        self._integrate_to(now_s)
        return output

    def _integrate_to(self, now_s: float) -> None:
        duration_s = now_s - self.time_s
        if duration_s <= 0:
            return
        relax_pressure(self.pressure_kpa, self.actions, self.physics, duration_s)
        self.time_s = now_s

    # -- firmware main loop ------------------------------------------------------------------

    def _firmware_loop(self, now_s: float) -> list[DeviceMessage]:
        pressure_adc = self._pressure_adc()
        events = self._check_sensors(pressure_adc)
        events += self._check_pressure_limits(pressure_adc)
        events += self._check_watchdog(now_s)
        events += self._check_deadline(now_s)
        return events + self._stream(now_s, pressure_adc)

    def _check_sensors(self, pressure_adc: list[int]) -> list[DeviceMessage]:
        for chamber, adc in enumerate(pressure_adc):
            if not self._plausible(adc) and not self.sensor_fault:
                self.sensor_fault = True
                self._vent()
                return [Event(EventCode.SENSOR_FAULT, chamber + 1)]
        return []

    def _check_pressure_limits(self, pressure_adc: list[int]) -> list[DeviceMessage]:
        events: list[DeviceMessage] = []
        for chamber, adc in enumerate(pressure_adc):
            limit = ABSOLUTE_MAX_PRESSURE_DKPA
            if self.config is not None:
                limit = min(limit, self.config.max_pressure_dkpa[chamber])
            over = self.physics.adc_to_pressure_dkpa(adc) > limit
            if over and self.actions[chamber] is not Action.DEFLATE:
                self.actions[chamber] = Action.DEFLATE
                self.flags_sticky |= DeviceFlag.OVERP
                events.append(Event(EventCode.OVERP, chamber + 1))
        return events

    def _check_watchdog(self, now_s: float) -> list[DeviceMessage]:
        if self.config is None or self.watchdog_fired or self.last_valid_rx_s is None:
            return []
        if now_s - self.last_valid_rx_s <= self.config.watchdog_ms / 1000:
            return []
        self.watchdog_fired = True
        self._vent()
        self.flags_sticky |= DeviceFlag.WDOG
        return [Event(EventCode.WDOG_VENT, 0)]

    def _check_deadline(self, now_s: float) -> list[DeviceMessage]:
        if self.deadline_s is None or now_s < self.deadline_s:
            return []
        self.deadline_s = None
        if all(action is Action.DEFLATE for action in self.actions):
            return []
        self._vent()
        return [Event(EventCode.DUR_EXPIRED, 0)]

    def _stream(self, now_s: float, pressure_adc: list[int]) -> list[DeviceMessage]:
        if self.config is None or self.next_sample_s is None or now_s < self.next_sample_s:
            return []
        period_s = 1 / self.config.rate_hz
        self.next_sample_s = max(self.next_sample_s + period_s, now_s)
        sample = self._sample(now_s, pressure_adc)
        self.sample_seq = (self.sample_seq + 1) & 0xFFFF
        return [sample]

    def _sample(self, now_s: float, pressure_adc: list[int]) -> Sample:
        physics = self.physics
        # accelerometer first: the order of the draws from the seeded generator is the trace
        accel_g = accelerometer_g(self.pressure_kpa, physics, self._rng)
        bend = bend_sensor_adc(self.pressure_kpa, physics, self._rng)
        ax, ay, az = (int(v) for v in np.clip(np.round(accel_g * 1000), -16000, 16000))
        return Sample(
            seq=self.sample_seq,
            device_time_ms=self.device_time_ms(now_s),
            accel_mg=(ax, ay, az),
            bend_adc=tuple(int(v) for v in np.clip(np.round(bend), 0, 1023)),
            pressure_dkpa=tuple(physics.adc_to_pressure_dkpa(adc) for adc in pressure_adc),
            valves=valve_bits(self.actions),
            flags=int(self.flags()),
        )

    # -- helpers -----------------------------------------------------------------------------

    def flags(self) -> DeviceFlag:
        """The S message's flags now: the sticky WDOG/OVERP bits plus the current state."""
        flags = self.flags_sticky
        if self.estop_latched:
            flags |= DeviceFlag.ESTOP
        if self.sensor_fault:
            flags |= DeviceFlag.SENSOR_FAULT
        if self.armed:
            flags |= DeviceFlag.ARMED
        if Action.INFLATE in self.actions:
            flags |= DeviceFlag.PUMP  # the pump runs only while some chamber inflates
        return flags

    def _pressure_adc(self) -> list[int]:
        return [
            self.stuck_pressure_adc.get(chamber, self.physics.pressure_to_adc(pressure))
            for chamber, pressure in enumerate(self.pressure_kpa)
        ]

    @staticmethod
    def _plausible(adc: int) -> bool:
        return ADC_IMPLAUSIBLE_LOW < adc < ADC_IMPLAUSIBLE_HIGH

    def _vent(self) -> None:
        self.actions = [Action.DEFLATE] * self.n_chambers
        self.deadline_s = None

    def _note_valves(self, now_s: float) -> None:
        """Keep `vented_since_s`: when every chamber last began to vent (checked after each
        change of the valves, each at its time: a message's, a main loop's, a power change's)."""
        if any(action is not Action.DEFLATE for action in self.actions):
            self.vented_since_s = None
        elif self.vented_since_s is None:
            self.vented_since_s = now_s

    def _emit(self, messages: list[DeviceMessage], now_s: float) -> list[DeviceMessage]:
        self.events += [(now_s, m) for m in messages if isinstance(m, Event)]
        return messages

    def snapshot(self) -> DeviceSnapshot:
        """An immutable copy of the device state, safe to hand to another thread."""
        return DeviceSnapshot(
            powered=self.powered,
            boot_id=self.boot_id,
            armed=self.armed,
            configured=self.config is not None,
            estop_latched=self.estop_latched,
            flags=int(self.flags()),
            actions=tuple(self.actions),
            pressure_kpa=tuple(float(p) for p in self.pressure_kpa),
            commands_applied=self.commands_applied,
            frames_rejected=self.frames_rejected,
            received=dict(self.received),
            events=tuple(self.events),
            last_valid_rx_s=self.last_valid_rx_s,
            vented_since_s=self.vented_since_s,
        )
