"""The rig's firmware state machine and plant in Python, on an injected clock.

`RigDevice` re-states ``hardware/firmware/voxplore_rig`` (valves, host-silence watchdog,
per-command deadline, pressure limits, sensor plausibility, e-stop latch) over a simple plant:
two 2/2 valves per chamber (exhaust normally open, so unpowered = vent) and a first-order
pressure model. Every method takes the current time, so tests compare it with analytic
responses exactly; `hardware.emulator` serves it on a pseudo-terminal in real time.
Deterministic for a given seed and call sequence.

Plant model (all gauge pressures, kPa):

* inflate (inlet open): ``dp/dt = (supply - p) / fill_time_constant``
* deflate (exhaust open): ``dp/dt = -p / vent_time_constant``
* hold (both shut): ``dp/dt = -p / leak_time_constant`` (no leak by default)
* bend ADC = ``bend_adc_flat + bend_adc_per_kpa * p`` (+ noise)
* body pitch = ``tilt_rad_per_kpa * (p_first - p_last)``, roll = ``roll_rad_per_kpa *
  (p_middle - mean(p_first, p_last))``; the accelerometer reads gravity in the body frame
  (``-sin pitch, cos pitch sin roll, cos pitch cos roll``, in g) (+ noise).
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, replace

import numpy as np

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
class RigPhysics:
    """Parameters of the emulated plant and sensors (SI-ish units as named)."""

    supply_pressure_kpa: float = 30.0
    fill_time_constant_s: float = 0.4
    vent_time_constant_s: float = 0.3
    leak_time_constant_s: float = math.inf
    sensor_full_scale_kpa: float = 50.0  # MPX5050-class gauge sensor, ratiometric
    sensor_adc_at_zero: float = 41.0  # 0.2 V of 5 V
    sensor_adc_at_full_scale: float = 962.0  # 4.7 V of 5 V
    bend_adc_flat: float = 350.0
    bend_adc_per_kpa: float = 10.0
    tilt_rad_per_kpa: float = 0.01
    roll_rad_per_kpa: float = 0.005
    accel_noise_g: float = 0.005
    bend_noise_adc: float = 1.0

    def noiseless(self) -> RigPhysics:
        """The same plant with noise-free sensors (for tests against analytic responses)."""
        return replace(self, accel_noise_g=0.0, bend_noise_adc=0.0)

    def pressure_to_adc(self, pressure_kpa: float) -> int:
        """The raw 10-bit reading of the pressure sensor."""
        span = self.sensor_adc_at_full_scale - self.sensor_adc_at_zero
        raw = self.sensor_adc_at_zero + pressure_kpa / self.sensor_full_scale_kpa * span
        return int(np.clip(round(raw), 0, 1023))

    def adc_to_pressure_dkpa(self, adc: int) -> int:
        """The firmware's linear calibration from ADC to 0.1 kPa."""
        span = self.sensor_adc_at_full_scale - self.sensor_adc_at_zero
        return round((adc - self.sensor_adc_at_zero) / span * self.sensor_full_scale_kpa * 10)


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
        self._power_off_state()

    # -- power -------------------------------------------------------------------------------

    def power_off(self, now_s: float) -> None:
        """Lose power: the firmware stops; unpowered valves vent."""
        self._integrate_to(now_s)
        self.powered = False
        self._power_off_state()

    def boot(self, now_s: float) -> list[DeviceMessage]:
        """Power on (or reset): vent first, then announce with a fresh boot id."""
        self._integrate_to(now_s)
        self._power_off_state()
        self.powered = True
        self.boot_id = int(self._rng.integers(1, 2**32))
        self._boot_time_s = now_s
        self._next_loop_s = now_s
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
        return output + self._emit(self._handle(message, now_s), now_s)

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
        return int((now_s - self._boot_time_s) * 1000) & 0xFFFF_FFFF

    def advance(self, now_s: float) -> list[DeviceMessage]:
        """Run the plant and the firmware main loop (every millisecond) up to `now_s`."""
        output: list[DeviceMessage] = []
        while self.powered and self._next_loop_s <= now_s:
            self._integrate_to(self._next_loop_s)
            self._next_loop_s += FIRMWARE_LOOP_PERIOD_S
            output += self._emit(self._firmware_loop(self.time_s), self.time_s)
        self._integrate_to(now_s)
        return output

    def _integrate_to(self, now_s: float) -> None:
        duration_s = now_s - self.time_s
        if duration_s <= 0:
            return
        physics = self.physics
        for chamber, action in enumerate(self.actions):
            if action is Action.INFLATE:
                target, tau = physics.supply_pressure_kpa, physics.fill_time_constant_s
            elif action is Action.DEFLATE:
                target, tau = 0.0, physics.vent_time_constant_s
            else:
                target, tau = 0.0, physics.leak_time_constant_s
            decay = math.exp(-duration_s / tau)
            self.pressure_kpa[chamber] = target + (self.pressure_kpa[chamber] - target) * decay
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
        pressure = self.pressure_kpa
        pitch = physics.tilt_rad_per_kpa * (pressure[0] - pressure[-1])
        middle = pressure[len(pressure) // 2] - (pressure[0] + pressure[-1]) / 2
        roll = physics.roll_rad_per_kpa * middle
        gravity_g = np.array(
            [-math.sin(pitch), math.cos(pitch) * math.sin(roll), math.cos(pitch) * math.cos(roll)]
        )
        accel_g = gravity_g + physics.accel_noise_g * self._rng.standard_normal(3)
        bend = physics.bend_adc_flat + physics.bend_adc_per_kpa * pressure
        bend = bend + physics.bend_noise_adc * self._rng.standard_normal(self.n_chambers)
        return Sample(
            seq=self.sample_seq,
            device_time_ms=self.device_time_ms(now_s),
            accel_mg=tuple(int(v) for v in np.clip(np.round(accel_g * 1000), -16000, 16000)),
            bend_adc=tuple(int(v) for v in np.clip(np.round(bend), 0, 1023)),
            pressure_dkpa=tuple(physics.adc_to_pressure_dkpa(adc) for adc in pressure_adc),
            valves=valve_bits(self.actions),
            flags=int(self.flags()),
        )

    # -- helpers -----------------------------------------------------------------------------

    def flags(self) -> DeviceFlag:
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

    def _emit(self, messages: list[DeviceMessage], now_s: float) -> list[DeviceMessage]:
        self.events += [(now_s, m) for m in messages if isinstance(m, Event)]
        return messages

    def snapshot(self) -> DeviceSnapshot:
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
        )
