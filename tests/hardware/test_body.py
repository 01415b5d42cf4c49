"""RigBody on the emulated rig: the shared conformance suite, units, pacing, and faults mid-run.

For each failure case the rig must be vented within the watchdog time, the step must raise a
typed error (the session reports it), and every step returned before must be unaffected.
"""

from __future__ import annotations

import dataclasses
import math
import os
import pty
import threading
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from hardware.body import RigBody, motors_to_actions
from hardware.device_model import RigPhysics
from hardware.driver import RigDriver
from hardware.driver_types import RigConfig
from hardware.emulator import EmulatedRig
from hardware.errors import (
    EStopActiveError,
    FirmwareMismatchError,
    RigError,
    RigFaultError,
    StaleSensorsError,
    StepInterruptedError,
)
from hardware.protocol import Action
from tests.conformance import check_body_conformance
from tests.hardware.conftest import (
    CONTROL_INTERVAL_S,
    FAST_CONFIG,
    WATCHDOG_S,
    WATCHDOG_TOLERANCE_S,
    poll_until,
)

PHYSICS = RigPhysics().noiseless()
INFLATE_ALL = np.ones(3)


def make_body(rig: EmulatedRig, config: RigConfig = FAST_CONFIG, **options: object) -> RigBody:
    driver = RigDriver(rig.port, config, locate=rig.locate)
    settings = {"control_interval_s": CONTROL_INTERVAL_S, "settle_s": 0.1, "command_margin_s": 0.1}
    return RigBody(driver, **(settings | options))  # type: ignore[arg-type]


@pytest.fixture
def body(rig: EmulatedRig) -> Iterator[RigBody]:
    rig_body = make_body(rig)
    yield rig_body
    rig_body.close()


class Recorder:
    """Keeps every returned step and a private copy, to prove later that none was altered."""

    def __init__(self) -> None:
        self.steps: list[tuple[np.ndarray, dict, np.ndarray, np.ndarray]] = []

    def record(self, result: tuple[np.ndarray, dict]) -> None:
        sensors, info = result
        self.steps.append((sensors, info, sensors.copy(), info["sensor_samples"].copy()))

    def assert_unaffected(self) -> None:
        assert self.steps
        for sensors, info, sensors_copy, samples_copy in self.steps:
            np.testing.assert_array_equal(sensors, sensors_copy)
            np.testing.assert_array_equal(info["sensor_samples"], samples_copy)


def vented_within_watchdog(rig: EmulatedRig) -> bool:
    return rig.wait_for(
        lambda s: all(a is Action.DEFLATE for a in s.actions), WATCHDOG_S + WATCHDOG_TOLERANCE_S
    )


def run_steps(body: RigBody, recorder: Recorder, n_steps: int = 2) -> None:
    recorder.record(body.reset(seed=0))
    for _ in range(n_steps):
        recorder.record(body.step(INFLATE_ALL))


def in_background(action: Callable[[], object], after_s: float) -> threading.Thread:
    """Run `action` once `after_s` has passed, from another thread (the fault mid-step)."""
    fire = threading.Event()
    thread = threading.Thread(target=lambda: (fire.wait(after_s), action()))
    thread.start()
    return thread


def test_conformance(rig: EmulatedRig) -> None:
    check_body_conformance(lambda: make_body(rig), deterministic=False)


def test_channel_tables_and_units_at_rest(body: RigBody) -> None:
    assert [c[0] for c in body.sensor_channels] == [
        "accel_x",
        "accel_y",
        "accel_z",
        "bend_1",
        "bend_2",
        "bend_3",
    ]
    sensors, info = body.reset()
    np.testing.assert_allclose(sensors, [0, 0, 1, 0, 0, 0], atol=0.01)
    assert info["firmware"] == "voxplore-rig 100"
    assert info["valve_actions"] == "DDD"


def test_motor_mapping_deadband() -> None:
    actions = motors_to_actions(np.array([0.5, 0.2, 0.0, -0.2, -0.21, 1.0]), deadband=0.2)
    assert "".join(actions) == "IHHHDI"


def test_inflate_hold_deflate_follow_the_plant(rig: EmulatedRig, body: RigBody) -> None:
    body.reset()
    _, info = body.step(np.array([1.0, 0.0, -1.0]))
    assert info["valve_actions"] == "IHD"
    pressure_kpa = info["pressure_kpa"][-1]

    def inflated_kpa(elapsed_s: float) -> float:
        tau_s = PHYSICS.fill_time_constant_s
        return PHYSICS.supply_pressure_kpa * (1 - math.exp(-elapsed_s / tau_s))

    # the last sample of the step is at most one stream period (10 ms) + latency before its end
    assert inflated_kpa(CONTROL_INTERVAL_S - 0.02) - 0.1 <= pressure_kpa[0]
    assert pressure_kpa[0] <= inflated_kpa(CONTROL_INTERVAL_S) + 0.1
    assert pressure_kpa[1] == pytest.approx(0.0, abs=0.1)
    assert pressure_kpa[2] == pytest.approx(0.0, abs=0.1)
    sensors, info = body.step(np.array([0.0, 1.0, -1.0]))  # hold chamber 1, inflate chamber 2
    bend = sensors[3:]
    held_kpa = info["pressure_kpa"][-1][0]
    assert np.all(info["pressure_kpa"][-5:, 0] == held_kpa)  # holding
    adc_per_unit_bend = 650.0 - 350.0  # RigCalibration defaults
    assert bend[0] == pytest.approx(
        held_kpa * PHYSICS.bend_adc_per_kpa / adc_per_unit_bend, abs=0.01
    )
    assert bend[1] > 0.05 and bend[2] == pytest.approx(0.0, abs=0.01)


def test_steps_are_paced_in_real_time(body: RigBody) -> None:
    body.reset()
    durations = []
    for _ in range(3):
        started_s = time.monotonic()
        _, info = body.step(np.zeros(3))
        durations.append(time.monotonic() - started_s)
    assert all(CONTROL_INTERVAL_S <= d < CONTROL_INTERVAL_S + 0.05 for d in durations)
    assert info["time_s"] == pytest.approx(3 * CONTROL_INTERVAL_S, abs=0.05)
    assert len(info["sensor_samples"]) == pytest.approx(CONTROL_INTERVAL_S * 100, abs=3)


def test_over_pressure_marks_the_step(rig: EmulatedRig) -> None:
    config = dataclasses.replace(FAST_CONFIG, chamber_max_pressure_kpa=(3.0,) * 3)
    with make_body(rig, config) as body:
        body.reset()
        _, info = body.step(INFLATE_ALL)
        assert any(f.startswith("OVERP") for f in info["faults"])
        assert info["pressure_kpa"].max() < 3.5


def test_unplug_mid_step(rig: EmulatedRig, body: RigBody) -> None:
    recorder = Recorder()
    run_steps(body, recorder)
    unplug = in_background(rig.unplug, after_s=CONTROL_INTERVAL_S / 2)
    with pytest.raises(StepInterruptedError, match="LINK_LOST"):
        body.step(INFLATE_ALL)
    unplug.join()
    assert vented_within_watchdog(rig)
    assert "LINK_LOST" in (body.driver.status().last_fault or "")
    recorder.assert_unaffected()
    with pytest.raises(RigFaultError, match="reset"):
        body.step(INFLATE_ALL)  # refuses until reset
    placeholder = pty.openpty()
    try:
        rig.replug()
        body.driver.wait_until_ready(3.0)
    finally:
        for fd in placeholder:
            os.close(fd)
    run_steps(body, recorder)
    recorder.assert_unaffected()


def test_device_reset_mid_step(rig: EmulatedRig, body: RigBody) -> None:
    recorder = Recorder()
    run_steps(body, recorder)
    reset = in_background(lambda: rig.reset(boot_delay_s=0.02), after_s=CONTROL_INTERVAL_S / 4)
    with pytest.raises(StepInterruptedError):
        for _ in range(3):  # the reset may land just after a step ends: then the next one fails
            recorder.record(body.step(INFLATE_ALL))
    reset.join()
    assert vented_within_watchdog(rig)
    recorder.assert_unaffected()
    body.driver.wait_until_ready(3.0)
    run_steps(body, recorder, n_steps=1)
    assert body.driver.status().device_resets == 1


def test_link_stall_mid_step_vents_by_watchdog(rig: EmulatedRig, body: RigBody) -> None:
    recorder = Recorder()
    run_steps(body, recorder)
    stall = in_background(lambda: rig.stall(WATCHDOG_S + 0.3), after_s=0.01)
    with pytest.raises(RigError):  # which one depends on where in the step the stall falls
        for _ in range(10):
            recorder.record(body.step(INFLATE_ALL))
    stall.join()
    assert rig.wait_for(lambda s: any(e.code == "WDOG_VENT" for _, e in s.events), 1.0)
    snapshot = rig.snapshot()
    vent_s = next(t for t, e in snapshot.events if e.code == "WDOG_VENT")
    assert vent_s - (snapshot.last_valid_rx_s or 0) <= WATCHDOG_S + WATCHDOG_TOLERANCE_S
    assert all(a is Action.DEFLATE for a in snapshot.actions)
    recorder.assert_unaffected()


def test_estop_from_another_thread_mid_step(rig: EmulatedRig, body: RigBody) -> None:
    recorder = Recorder()
    run_steps(body, recorder)
    stop = in_background(body.driver.estop, after_s=CONTROL_INTERVAL_S / 2)
    started_s = time.monotonic()
    with pytest.raises(EStopActiveError):
        body.step(INFLATE_ALL)
    assert time.monotonic() - started_s < CONTROL_INTERVAL_S  # woke early, did not finish
    stop.join()
    assert rig.wait_for(lambda s: s.estop_latched, 0.5)
    assert vented_within_watchdog(rig)
    recorder.assert_unaffected()
    with pytest.raises(EStopActiveError, match="clear_estop"):
        body.reset()
    body.driver.arm(clear_estop=True)
    run_steps(body, recorder, n_steps=1)


def test_sensor_fault_mid_step(rig: EmulatedRig, body: RigBody) -> None:
    recorder = Recorder()
    run_steps(body, recorder)
    stick = in_background(lambda: rig.stick_pressure_sensor(1, 0), after_s=CONTROL_INTERVAL_S / 2)
    with pytest.raises(RigFaultError, match="SENSOR_FAULT") as caught:
        body.step(INFLATE_ALL)
    assert caught.value.code == "SENSOR_FAULT"
    stick.join()
    assert vented_within_watchdog(rig)
    recorder.assert_unaffected()
    with pytest.raises(RigFaultError, match="sensor"):
        body.reset()  # the device refuses to arm while the sensor is implausible
    rig.stick_pressure_sensor(1, None)
    run_steps(body, recorder, n_steps=1)


def test_lost_ack_mid_run_is_recovered(rig: EmulatedRig, body: RigBody) -> None:
    recorder = Recorder()
    run_steps(body, recorder)
    rig.drop_replies("ACK", 1)
    recorder.record(body.step(INFLATE_ALL))
    assert body.driver.status().command_resends == 1
    recorder.assert_unaffected()


def test_stale_sensors_refuse_the_step(rig: EmulatedRig, body: RigBody) -> None:
    body.reset()
    rig.stall(0.25)
    assert poll_until(lambda: body.driver.status().sensors_stale, 0.3)
    with pytest.raises(StaleSensorsError):
        body.step(INFLATE_ALL)
    assert poll_until(lambda: not body.driver.status().sensors_stale, 1.0)
    body.step(INFLATE_ALL)  # a stale refusal happens before any command: no reset needed


def test_close_vents_and_shared_driver_stays_connected(rig: EmulatedRig) -> None:
    driver = RigDriver(rig.port, FAST_CONFIG)
    body = RigBody(driver, control_interval_s=CONTROL_INTERVAL_S, settle_s=0.1, owns_driver=False)
    try:
        body.reset()
        body.step(INFLATE_ALL)
        body.close()
        assert rig.wait_for(lambda s: all(a is Action.DEFLATE for a in s.actions), 0.5)
        assert driver.status().state == "ready"
        with pytest.raises(RigError, match="closed"):
            body.step(INFLATE_ALL)
    finally:
        driver.disconnect()


def test_sustained_garbling_mid_run_interrupts_the_step(rig: EmulatedRig, body: RigBody) -> None:
    recorder = Recorder()
    run_steps(body, recorder)
    rig.set_link_faults(garble_line_probability=0.3)
    with pytest.raises(RigError):  # ERROR_RATE re-handshake, or a command lost in the noise
        for _ in range(20):
            recorder.record(body.step(INFLATE_ALL))
    rig.set_link_faults(garble_line_probability=0.0)
    assert vented_within_watchdog(rig)
    recorder.assert_unaffected()
    status = body.driver.status()
    assert status.last_fault is not None and status.frames_bad > 0


def test_wrong_firmware_is_refused_at_reset() -> None:
    with EmulatedRig(firmware_name="StandardFirmata") as other:
        body = make_body(other)
        with pytest.raises(FirmwareMismatchError, match="flash"):
            body.reset()
        body.close()
        assert set(other.snapshot().received) == {"HELLO"}
