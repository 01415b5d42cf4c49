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
from hardware.driver_types import ReceivedSample, RigConfig
from hardware.emulator import EmulatedRig
from hardware.errors import (
    EStopActiveError,
    FirmwareMismatchError,
    RigDisconnectedError,
    RigError,
    RigFaultError,
    StaleSensorsError,
    StepInterruptedError,
)
from hardware.protocol import Action, actions_from_valve_bits
from tests.conformance import check_body_conformance
from tests.hardware.conftest import (
    CONTROL_INTERVAL_S,
    FAST_CONFIG,
    STALE_CONFIG,
    WATCHDOG_S,
    WATCHDOG_TOLERANCE_S,
    poll_until,
)
from tests.timing import LagProbe

PHYSICS = RigPhysics().noiseless()
INFLATE_ALL = np.ones(3)
DEADLINE_S = 10.0  # how long a wait may take at most; it returns as soon as its event happens
MAX_STEPS = 20  # steps until an injected fault surfaces (the first, unless it lands late)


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
    """Whether every chamber vented by the watchdog time from now, on the device's clock (the
    wait may last longer where the emulator's thread runs late; the time checked is the
    device's)."""
    now_s = time.monotonic()
    if not rig.wait_for(lambda s: s.vented_since_s is not None, DEADLINE_S):
        return False
    vented_since_s = rig.snapshot().vented_since_s
    return (
        vented_since_s is not None and vented_since_s <= now_s + WATCHDOG_S + WATCHDOG_TOLERANCE_S
    )


def run_steps(body: RigBody, recorder: Recorder, n_steps: int = 2) -> None:
    recorder.record(body.reset(seed=0))
    for _ in range(n_steps):
        recorder.record(body.step(INFLATE_ALL))


class MidStepFault(threading.Thread):
    """Run `action` from another thread `after_s` after the device applied the next command (a
    step's), so mid-step; `fired_s` says when. On a busy machine it may land later, in another
    step or between two: `step_until_it_surfaces` steps until the body reports it."""

    def __init__(self, rig: EmulatedRig, action: Callable[[], object], after_s: float) -> None:
        super().__init__()
        self.fired_s: float | None = None
        applied = rig.snapshot().commands_applied
        self._applied = lambda: rig.wait_for(lambda s: s.commands_applied > applied, DEADLINE_S)
        self._action, self._after_s = action, after_s
        self.start()

    def run(self) -> None:
        if self._applied():
            threading.Event().wait(self._after_s)
            self.fired_s = time.monotonic()
            self._action()


def step_until_it_surfaces(body: RigBody, recorder: Recorder) -> None:
    """Step (recording each step) until one raises; fail if none does in `MAX_STEPS`."""
    for _ in range(MAX_STEPS):
        recorder.record(body.step(INFLATE_ALL))
    pytest.fail(f"no step raised in {MAX_STEPS}")


def in_background(action: Callable[[], object], after_s: float) -> threading.Thread:
    """Run `action` once `after_s` has passed, from another thread."""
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


def inflated_kpa(elapsed_s: float) -> float:
    """The plant's pressure `elapsed_s` after an empty chamber's inlet opened."""
    tau_s = PHYSICS.fill_time_constant_s
    return PHYSICS.supply_pressure_kpa * (1 - math.exp(-max(elapsed_s, 0.0) / tau_s))


def opened_between_ms(samples: list[ReceivedSample], chamber: int) -> tuple[int, int]:
    """Device times (ms) of the last sample before chamber `chamber` inflated, and of the first
    one while it did: its inlet opened in between."""
    actions = [actions_from_valve_bits(s.sample.valves, 3)[chamber] for s in samples]
    first = actions.index(Action.INFLATE)
    assert first > 0, "a sample from before the inflation"
    return samples[first - 1].sample.device_time_ms, samples[first].sample.device_time_ms


def test_inflate_hold_deflate_follow_the_plant(body: RigBody) -> None:
    """Each sample against the plant, on the device's clock: its pressure, at its device time,
    since its valve opened (the valve bits of the samples around). A late host or emulator
    thread moves when things happen on the host's clock, not on the device's."""
    body.reset()
    start = body.driver.sample_count - 1  # the reset's last sample: vented
    _, first = body.step(np.array([1.0, 0.0, -1.0]))
    assert first["valve_actions"] == "IHD"
    _, second = body.step(np.array([0.0, 1.0, -1.0]))  # hold chamber 1, inflate chamber 2
    assert second["valve_actions"] == "HID"

    def second_step_seen() -> bool:  # so every sample of the first step has arrived
        samples = body.driver.samples_after(start)
        return any(
            actions_from_valve_bits(s.sample.valves, 3)[1] is Action.INFLATE for s in samples
        )

    assert poll_until(second_step_seen, DEADLINE_S)
    samples = body.driver.samples_after(start)
    actions = [actions_from_valve_bits(s.sample.valves, 3) for s in samples]
    pressure_kpa = np.array([s.sample.pressure_dkpa for s in samples]) / 10.0
    time_s = np.array([s.sample.device_time_ms for s in samples]) / 1000.0
    tolerance_kpa = 0.1  # ADC and 0.1 kPa rounding
    for chamber, done in ((0, Action.HOLD), (1, None)):
        before_ms, after_ms = opened_between_ms(samples, chamber)
        inflating = [i for i, a in enumerate(actions) if a[chamber] is Action.INFLATE]
        assert len(inflating) >= 3
        for i in inflating:  # the inlet opened between the two samples: bounds on the time
            low = inflated_kpa(time_s[i] - after_ms / 1000 - 0.001) - tolerance_kpa
            high = inflated_kpa(time_s[i] - before_ms / 1000 + 0.001) + tolerance_kpa
            assert low <= pressure_kpa[i, chamber] <= high, (i, chamber, pressure_kpa[i])
        if done is not None:  # chamber 1 holds what it had when its inlet shut
            held = [i for i, a in enumerate(actions) if a[chamber] is done]
            assert held and held[0] == inflating[-1] + 1
            assert np.all(pressure_kpa[held, chamber] == pressure_kpa[held[0], chamber])
            assert pressure_kpa[held[0], chamber] >= pressure_kpa[inflating[-1], chamber]
    vented = [i for i, a in enumerate(actions) if a[2] is Action.DEFLATE]
    assert np.all(np.abs(pressure_kpa[vented, 2]) <= tolerance_kpa)
    # what the body returned: bend in its units, for the pressure of the same sample
    adc_per_unit_bend = 650.0 - 350.0  # RigCalibration defaults
    for info in (first, second):
        bend = info["sensor_samples"][:, 3:]
        expected = info["pressure_kpa"] * PHYSICS.bend_adc_per_kpa / adc_per_unit_bend
        np.testing.assert_allclose(bend, expected, atol=0.01)


def test_steps_are_paced_in_real_time(body: RigBody, lag: LagProbe) -> None:
    body.reset()
    durations, infos = [], []
    for _ in range(3):
        started_s = time.monotonic()
        _, info = body.step(np.zeros(3))
        durations.append(time.monotonic() - started_s)
        infos.append(info)
    # never early; late by its own work and by how late its thread woke (measured meanwhile)
    overrun_s = 0.05 + lag.slack_s(hops=2)
    assert all(CONTROL_INTERVAL_S <= d < CONTROL_INTERVAL_S + overrun_s for d in durations)
    # body time: a control interval a step, plus the time between steps (`late_s`)
    body_time_s = 0.0
    for info in infos:
        body_time_s += info["late_s"] + CONTROL_INTERVAL_S
        assert info["time_s"] == pytest.approx(body_time_s, abs=0.002 + lag.slack_s())
    # samples by host receive time: each boundary of a step moves by how late the emulator
    # wrote and the driver read just then (two threads at each end)
    per_step = CONTROL_INTERVAL_S * FAST_CONFIG.stream_rate_hz
    moved = 3 + FAST_CONFIG.stream_rate_hz * lag.slack_s(hops=4)
    counts = [len(info["sensor_samples"]) for info in infos]
    assert all(count == pytest.approx(per_step, abs=moved) for count in counts), (counts, moved)


def test_over_pressure_marks_the_step(rig: EmulatedRig) -> None:
    config = dataclasses.replace(FAST_CONFIG, chamber_max_pressure_kpa=(3.0,) * 3)
    with make_body(rig, config) as body:
        body.reset()
        faults: list[str] = []
        for _ in range(MAX_STEPS):  # the device's OVERP may reach the host after the step
            _, info = body.step(INFLATE_ALL)
            faults += info["faults"]
            if any(f.startswith("OVERP") for f in faults):
                break
        assert any(f.startswith("OVERP") for f in faults)
        assert max(s.sample.pressure_dkpa[0] for s in body.driver.samples_after(0)) < 35


def test_unplug_mid_step(rig: EmulatedRig, body: RigBody) -> None:
    recorder = Recorder()
    run_steps(body, recorder)
    unplug = MidStepFault(rig, rig.unplug, after_s=CONTROL_INTERVAL_S / 2)
    # mid-wait: the link's LINK_LOST; in the command (a late fault): the failed write
    with pytest.raises((StepInterruptedError, RigDisconnectedError)):
        step_until_it_surfaces(body, recorder)
    unplug.join()
    assert vented_within_watchdog(rig)
    assert "LINK_LOST" in (body.driver.status().last_fault or "")
    recorder.assert_unaffected()
    with pytest.raises(RigFaultError, match="reset"):
        body.step(INFLATE_ALL)  # refuses until reset
    placeholder = pty.openpty()
    try:
        rig.replug()
        body.driver.wait_until_ready(DEADLINE_S)
    finally:
        for fd in placeholder:
            os.close(fd)
    run_steps(body, recorder)
    recorder.assert_unaffected()


def test_device_reset_mid_step(rig: EmulatedRig, body: RigBody) -> None:
    recorder = Recorder()
    run_steps(body, recorder)
    reset = MidStepFault(rig, lambda: rig.reset(boot_delay_s=0.02), CONTROL_INTERVAL_S / 4)
    with pytest.raises(StepInterruptedError):  # a reset between steps: the next one reports it
        step_until_it_surfaces(body, recorder)
    reset.join()
    assert vented_within_watchdog(rig)
    recorder.assert_unaffected()
    body.driver.wait_until_ready(DEADLINE_S)
    run_steps(body, recorder, n_steps=1)
    assert body.driver.status().device_resets == 1


def test_link_stall_mid_step_vents_by_watchdog(rig: EmulatedRig, body: RigBody) -> None:
    recorder = Recorder()
    run_steps(body, recorder)
    stall = in_background(lambda: rig.stall(WATCHDOG_S + 0.3), after_s=0.01)
    with pytest.raises(RigError):  # which one depends on where in the step the stall falls
        step_until_it_surfaces(body, recorder)
    stall.join()
    assert rig.wait_for(lambda s: any(e.code == "WDOG_VENT" for _, e in s.events), DEADLINE_S)
    snapshot = rig.snapshot()
    vent_s = next(t for t, e in snapshot.events if e.code == "WDOG_VENT")
    assert vent_s - (snapshot.last_valid_rx_s or 0) <= WATCHDOG_S + WATCHDOG_TOLERANCE_S
    # The host's writes of the stall arrive when it ends: a command resent then may inflate
    # again until its duration, or the STOP after it, runs out. The rig ends vented.
    assert rig.wait_for(lambda s: all(a is Action.DEFLATE for a in s.actions), DEADLINE_S)
    recorder.assert_unaffected()


def test_estop_from_another_thread_mid_step(rig: EmulatedRig, body: RigBody, lag: LagProbe) -> None:
    recorder = Recorder()
    run_steps(body, recorder)
    stop = MidStepFault(rig, body.driver.estop, after_s=CONTROL_INTERVAL_S / 2)
    with pytest.raises(EStopActiveError):
        step_until_it_surfaces(body, recorder)
    raised_s = time.monotonic()
    stop.join()
    # woke at the e-stop, not at the end of its interval (its thread wakes as late as measured)
    assert stop.fired_s is not None
    assert raised_s - stop.fired_s < CONTROL_INTERVAL_S / 2 + lag.slack_s(hops=2)
    assert rig.wait_for(lambda s: s.estop_latched, DEADLINE_S)
    assert vented_within_watchdog(rig)
    recorder.assert_unaffected()
    with pytest.raises(EStopActiveError, match="clear_estop"):
        body.reset()
    body.driver.arm(clear_estop=True)
    run_steps(body, recorder, n_steps=1)


def test_sensor_fault_mid_step(rig: EmulatedRig, body: RigBody) -> None:
    recorder = Recorder()
    run_steps(body, recorder)
    stick = MidStepFault(rig, lambda: rig.stick_pressure_sensor(1, 0), CONTROL_INTERVAL_S / 2)
    with pytest.raises(RigFaultError, match=r"SENSOR_FAULT|sensor") as caught:
        step_until_it_surfaces(body, recorder)
    # mid-step the device's SENSOR_FAULT event; between steps its refusal of the next command
    assert caught.value.code in ("SENSOR_FAULT", "FAULT")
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
    applied = rig.snapshot().commands_applied
    rig.drop_replies("ACK", 1)
    recorder.record(body.step(INFLATE_ALL))
    # resent (more than once if an ACK also came late), and applied once: the same seq
    assert body.driver.status().command_resends >= 1
    assert rig.snapshot().commands_applied == applied + 1
    recorder.assert_unaffected()


def test_stale_sensors_refuse_the_step(rig: EmulatedRig) -> None:
    with make_body(rig, STALE_CONFIG) as body:
        body.reset()
        rig.stall(STALE_CONFIG.watchdog_s / 2)  # until the test ends it (its limit: unused)
        try:
            assert poll_until(lambda: body.driver.status().sensors_stale, DEADLINE_S)
            with pytest.raises(StaleSensorsError):
                body.step(INFLATE_ALL)
        finally:
            rig.stall(0.0)
        assert poll_until(lambda: not body.driver.status().sensors_stale, DEADLINE_S)
        body.step(INFLATE_ALL)  # a stale refusal happens before any command: no reset needed


def test_a_step_in_which_no_sample_arrives_takes_the_last_fresh_one(
    rig: EmulatedRig, body: RigBody
) -> None:
    """A link late by more than a step (0.1 s) but less than `stale_after_s` is no stale link:
    the step returns the newest sample, received before it."""
    body.reset()
    rig.set_link_faults(drop_sample_probability=1.0)
    try:
        assert poll_until(lambda: rig.samples_dropped >= 3, DEADLINE_S)
        sensors, info = body.step(np.zeros(3))
    finally:
        rig.set_link_faults(drop_sample_probability=0.0)
    assert np.all(np.isfinite(sensors)) and len(info["sensor_samples"]) >= 1
    assert info["sample_time_s"][-1] <= info["time_s"]
    assert info["time_s"] - info["sample_time_s"][-1] <= FAST_CONFIG.stale_after_s


def test_close_vents_and_shared_driver_stays_connected(rig: EmulatedRig) -> None:
    driver = RigDriver(rig.port, FAST_CONFIG)
    body = RigBody(driver, control_interval_s=CONTROL_INTERVAL_S, settle_s=0.1, owns_driver=False)
    try:
        body.reset()
        body.step(INFLATE_ALL)
        applied = rig.snapshot().commands_applied
        body.close()
        # vented by close()'s own command (DEFLATE), not only by the step's running out
        assert rig.wait_for(
            lambda s: s.commands_applied > applied and all(a is Action.DEFLATE for a in s.actions),
            DEADLINE_S,
        )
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
