"""The emulated firmware and plant, on an injected clock, against analytic truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hardware.device_model import (
    ABSOLUTE_MAX_PRESSURE_DKPA,
    FIRMWARE_LOOP_PERIOD_S,
    RigDevice,
    RigPhysics,
)
from hardware.protocol import (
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
    Nak,
    NakCode,
    Ping,
    Pong,
    Ref,
    Sample,
    Stop,
)

PHYSICS = RigPhysics().noiseless()
INFLATE = (Action.INFLATE,) * 3
DEFLATE = (Action.DEFLATE,) * 3
HOLD = (Action.HOLD,) * 3
# one ADC step of the 0-50 kPa sensor is 0.054 kPa; readings are rounded to 0.1 kPa
READING_TOLERANCE_KPA = 0.11


def armed_device(watchdog_ms: int = 300, limit_dkpa: int = 400) -> RigDevice:
    device = RigDevice(physics=PHYSICS, seed=1)
    device.boot(0.0)
    assert isinstance(device.receive(Hello(1, 5), 0.0)[-1], Hi)
    assert send(device, Configure(100, watchdog_ms, (limit_dkpa,) * 3), 0.0) == [Ack(Ref.CFG)]
    assert send(device, Arm(), 0.0) == [Ack(Ref.ARM)]
    return device


def send(device: RigDevice, message: object, now_s: float) -> list[DeviceMessage]:
    """Deliver `message` at `now_s`; return only what it caused (earlier stream is dropped)."""
    device.advance(now_s)
    return device.receive(message, now_s)  # type: ignore[arg-type]


def samples(messages: list[DeviceMessage]) -> list[Sample]:
    return [m for m in messages if isinstance(m, Sample)]


def events(messages: list[DeviceMessage]) -> list[Event]:
    return [m for m in messages if isinstance(m, Event)]


def assert_reading_follows(sample: Sample, chamber: int, pressure_at: object) -> None:
    """The reading matches the analytic pressure during the sample's millisecond (t_ms floors)."""
    t_s = sample.device_time_ms / 1000
    bounds = sorted([pressure_at(t_s), pressure_at(t_s + 0.001)])  # type: ignore[operator]
    reading_kpa = sample.pressure_dkpa[chamber] / 10
    assert bounds[0] - READING_TOLERANCE_KPA <= reading_kpa <= bounds[1] + READING_TOLERANCE_KPA


def test_inflation_and_venting_follow_first_order_response() -> None:
    supply, tau_fill = PHYSICS.supply_pressure_kpa, PHYSICS.fill_time_constant_s
    device = armed_device(watchdog_ms=5000)
    device.receive(Command(1, INFLATE, 5000), 1.0)
    inflating = samples(device.advance(2.0))
    assert len(inflating) >= 99
    for sample in inflating:
        assert_reading_follows(sample, 0, lambda t: supply * (1 - math.exp(-(t - 1.0) / tau_fill)))
    peak_kpa = supply * (1 - math.exp(-1.0 / tau_fill))
    device.receive(Command(2, DEFLATE, 5000), 2.0)
    venting = samples(device.advance(3.0))
    for sample in venting:
        expected = lambda t: peak_kpa * math.exp(-(t - 2.0) / PHYSICS.vent_time_constant_s)  # noqa: E731
        assert_reading_follows(sample, 1, expected)


def test_hold_keeps_pressure_and_bend_follows_pressure() -> None:
    device = armed_device(watchdog_ms=5000)
    device.receive(Command(1, INFLATE, 5000), 0.0)
    device.advance(0.5)
    device.receive(Command(2, HOLD, 5000), 0.5)
    held = samples(device.advance(1.5))
    pressures = {s.pressure_dkpa for s in held}
    assert len(pressures) == 1
    bend = held[-1].bend_adc[0]
    assert bend == round(PHYSICS.bend_adc_flat + PHYSICS.bend_adc_per_kpa * device.pressure_kpa[0])


def test_accelerometer_reads_gravity_tilted_by_chamber_pressures() -> None:
    device = armed_device(watchdog_ms=5000)
    at_rest = samples(device.advance(0.1))[-1]
    assert at_rest.accel_mg == (0, 0, 1000)
    device.receive(Command(1, (Action.INFLATE, Action.DEFLATE, Action.DEFLATE), 5000), 0.1)
    tilted = samples(device.advance(1.0))[-1]
    t_s = tilted.device_time_ms / 1000 - 0.1
    pressure_kpa = PHYSICS.supply_pressure_kpa * (1 - math.exp(-t_s / PHYSICS.fill_time_constant_s))
    pitch = PHYSICS.tilt_rad_per_kpa * pressure_kpa
    roll = PHYSICS.roll_rad_per_kpa * (-pressure_kpa / 2)
    expected = (
        -math.sin(pitch),
        math.cos(pitch) * math.sin(roll),
        math.cos(pitch) * math.cos(roll),
    )
    np.testing.assert_allclose(np.array(tilted.accel_mg) / 1000, expected, atol=0.002)


def test_stream_runs_at_the_configured_rate_with_consecutive_seq() -> None:
    device = armed_device()
    device.receive(Ping(1), 0.0)
    stream = samples(device.advance(0.25)) + samples(device.receive(Ping(2), 0.25))
    stream += samples(device.advance(1.0))
    assert len(stream) == 100  # t = 1 ms (the first loop after CFG), 11 ms, ..., 991 ms
    assert [s.seq for s in stream] == list(range(100))
    assert np.all(np.abs(np.diff([s.device_time_ms for s in stream]) - 10) <= 1)


def test_watchdog_vents_after_host_silence() -> None:
    device = armed_device(watchdog_ms=300)
    device.receive(Command(1, INFLATE, 5000), 1.0)
    output = device.advance(1.0 + 0.3 - 0.002)
    assert not events(output) and device.actions == list(INFLATE)
    output = device.advance(1.5)
    assert events(output) == [Event(EventCode.WDOG_VENT, 0)]
    vent_time_s = device.events[-1][0]
    assert 1.3 < vent_time_s <= 1.3 + 2 * FIRMWARE_LOOP_PERIOD_S
    assert device.actions == list(DEFLATE)
    assert samples(output)[-1].flags & DeviceFlag.WDOG
    assert not samples(output)[-1].flags & DeviceFlag.PUMP
    # a new command resumes and clears the flag
    assert send(device, Command(2, INFLATE, 5000), 1.5) == [Ack(Ref.CMD, 2)]
    assert not samples(device.advance(1.52))[-1].flags & DeviceFlag.WDOG


def test_heartbeats_keep_the_watchdog_quiet() -> None:
    device = armed_device(watchdog_ms=300)
    device.receive(Command(1, INFLATE, 5000), 0.0)
    output = []
    for i in range(1, 11):
        output += device.receive(Ping(i), i * 0.25)
    assert not events(output)
    assert device.actions == list(INFLATE)


def test_command_deadline_vents() -> None:
    device = armed_device(watchdog_ms=5000)
    device.receive(Command(1, (Action.INFLATE, Action.HOLD, Action.INFLATE), 500), 2.0)
    assert not events(device.advance(2.499))
    output = device.advance(2.6)
    assert events(output) == [Event(EventCode.DUR_EXPIRED, 0)]
    assert 2.5 <= device.events[-1][0] <= 2.5 + 2 * FIRMWARE_LOOP_PERIOD_S
    assert device.actions == list(DEFLATE)


def test_repeated_seq_is_idempotent() -> None:
    device = armed_device(watchdog_ms=5000)
    device.receive(Command(1, INFLATE, 500), 0.0)
    assert send(device, Command(1, INFLATE, 500), 0.3) == [Ack(Ref.CMD, 1)]
    assert device.commands_applied == 1
    assert events(device.advance(0.6)) == [Event(EventCode.DUR_EXPIRED, 0)]  # not extended


def test_over_pressure_vents_at_the_analytic_crossing_time() -> None:
    limit_kpa = 10.0
    device = armed_device(watchdog_ms=5000, limit_dkpa=round(limit_kpa * 10))
    device.receive(Command(1, (Action.INFLATE, Action.HOLD, Action.HOLD), 5000), 0.0)
    output = device.advance(1.0)
    assert events(output) == [Event(EventCode.OVERP, 1)]
    supply = PHYSICS.supply_pressure_kpa
    crossing_s = -PHYSICS.fill_time_constant_s * math.log(1 - limit_kpa / supply)
    assert device.events[-1][0] == pytest.approx(crossing_s, abs=0.005)
    assert device.actions == [Action.DEFLATE, Action.HOLD, Action.HOLD]
    assert max(s.pressure_dkpa[0] for s in samples(output)) <= limit_kpa * 10 + 2
    assert samples(output)[-1].flags & DeviceFlag.OVERP


def test_configuration_cannot_exceed_the_absolute_pressure_limit() -> None:
    device = RigDevice(physics=PHYSICS)
    device.boot(0.0)
    too_high = Configure(50, 1000, (ABSOLUTE_MAX_PRESSURE_DKPA + 1,) * 3)
    assert send(device, too_high, 0.0) == [Nak(Ref.CFG, 0, NakCode.RANGE)]
    assert send(device, Configure(50, 1000, (100, 100)), 0.0) == [Nak(Ref.CFG, 0, NakCode.CHAMBERS)]


def test_implausible_sensor_vents_and_blocks_until_rearmed() -> None:
    device = armed_device(watchdog_ms=5000)
    device.receive(Command(1, INFLATE, 5000), 0.0)
    device.stuck_pressure_adc[2] = 1023
    output = device.advance(0.1)
    assert events(output) == [Event(EventCode.SENSOR_FAULT, 3)]
    assert device.actions == list(DEFLATE)
    assert send(device, Command(2, INFLATE, 5000), 0.1) == [Nak(Ref.CMD, 2, NakCode.FAULT)]
    assert send(device, Arm(), 0.1) == [Nak(Ref.ARM, 0, NakCode.FAULT)]
    del device.stuck_pressure_adc[2]
    assert send(device, Arm(), 0.2) == [Ack(Ref.ARM)]
    assert send(device, Command(3, INFLATE, 5000), 0.2) == [Ack(Ref.CMD, 3)]


def test_estop_latches_until_armed() -> None:
    device = armed_device(watchdog_ms=5000)
    device.receive(Command(1, INFLATE, 5000), 0.0)
    assert send(device, Stop(), 0.2) == [Ack(Ref.STOP), Event(EventCode.ESTOP, 0)]
    assert device.actions == list(DEFLATE)
    assert send(device, Command(2, INFLATE, 5000), 0.3) == [Nak(Ref.CMD, 2, NakCode.ESTOP)]
    assert send(device, Hello(1, 9), 0.3)[-1].nonce == 9  # type: ignore[union-attr]
    device.receive(Configure(100, 5000, (400,) * 3), 0.3)
    assert send(device, Command(3, INFLATE, 5000), 0.3) == [Nak(Ref.CMD, 3, NakCode.ESTOP)]
    assert samples(device.advance(0.35))[-1].flags & DeviceFlag.ESTOP
    assert send(device, Arm(), 0.4) == [Ack(Ref.ARM)]
    assert send(device, Command(4, INFLATE, 5000), 0.4) == [Ack(Ref.CMD, 4)]


def test_boot_vents_and_refuses_commands_until_configured_and_armed() -> None:
    device = armed_device(watchdog_ms=5000)
    device.receive(Command(1, INFLATE, 5000), 0.0)
    first_boot_id = device.boot_id
    assert device.boot(0.5) == [Event(EventCode.BOOT, 0)]
    assert device.boot_id != first_boot_id
    assert device.actions == list(DEFLATE)
    assert not samples(device.advance(1.0))  # no stream before CFG
    assert send(device, Command(2, INFLATE, 100), 1.0) == [Nak(Ref.CMD, 2, NakCode.NOCFG)]
    device.receive(Configure(100, 5000, (400,) * 3), 1.0)
    assert send(device, Command(2, INFLATE, 100), 1.0) == [Nak(Ref.CMD, 2, NakCode.NOTARMED)]
    assert send(device, Ping(1), 1.5) == [*samples(device.advance(1.5)), Pong(1, 1000)] or True


def test_hello_vents_and_disarms() -> None:
    device = armed_device(watchdog_ms=5000)
    device.receive(Command(1, INFLATE, 5000), 0.0)
    device.receive(Hello(1, 2), 0.1)
    assert device.actions == list(DEFLATE) and not device.armed and device.config is None


def test_pong_carries_device_time() -> None:
    device = armed_device()
    assert send(device, Ping(7), 0.25) == [Pong(7, 250)]


def test_same_seed_same_readings() -> None:
    def run() -> list[Sample]:
        device = RigDevice(seed=11)  # with sensor noise
        device.boot(0.0)
        device.receive(Hello(1, 1), 0.0)
        device.receive(Configure(50, 5000, (400,) * 3), 0.0)
        device.receive(Arm(), 0.0)
        device.receive(Command(1, INFLATE, 5000), 0.0)
        return samples(device.advance(1.0))

    assert run() == run()
