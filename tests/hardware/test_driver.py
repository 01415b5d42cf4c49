"""The driver against the emulated rig over a real pty: handshake, streaming, rig.md §A.4 faults."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import pty
import threading
import time
from collections.abc import Callable
from types import SimpleNamespace

import pytest
import serial

from hardware import driver as driver_module
from hardware.device_model import RigPhysics
from hardware.driver import RigDriver, usb_locator
from hardware.driver_types import HostEvent, LinkState, RigConfig
from hardware.emulator import EmulatedRig
from hardware.errors import (
    CommandNotAcknowledgedError,
    EStopActiveError,
    FirmwareMismatchError,
    FrameError,
    HandshakeError,
    RigDisconnectedError,
    RigFaultError,
)
from hardware.protocol import (
    Action,
    Arm,
    Command,
    Configure,
    DeviceFlag,
    EventCode,
    Hello,
    LineFramer,
    Ping,
    decode,
    encode,
)
from tests.hardware.conftest import (
    FAST_CONFIG,
    STALE_CONFIG,
    WATCHDOG_S,
    WATCHDOG_TOLERANCE_S,
    poll_until,
)
from tests.timing import LagProbe

INFLATE = (Action.INFLATE,) * 3
# How long a wait for something that must happen may take at most; each returns as soon as it
# happens. On a busy machine (load 6 on 2 cores) a thread may wait 100 ms and more for a CPU
# each time it wakes, so an "eventually" gets seconds; what the device did is timed on its clock.
DEADLINE_S = 10.0
MakeDriver = Callable[..., RigDriver]


def vented(rig: EmulatedRig) -> bool:
    return all(action is Action.DEFLATE for action in rig.snapshot().actions)


def event_codes(driver: RigDriver) -> list[str]:
    return [event.code for event in driver.events_after(0)]


def assert_vented_by_a_message(rig: EmulatedRig) -> None:
    """The rig vented when it received the host's last message (its DEFLATE), on the device's
    clock: not by its watchdog, `watchdog_s` after that message, however late the wait."""
    snapshot = rig.snapshot()
    assert snapshot.vented_since_s is not None and snapshot.last_valid_rx_s is not None
    assert snapshot.vented_since_s <= snapshot.last_valid_rx_s


def test_handshake_configures_without_arming(rig: EmulatedRig, driver: RigDriver) -> None:
    status = driver.status()
    assert status.state is LinkState.READY
    assert (status.firmware_name, status.firmware_version) == ("voxplore-rig", 100)
    assert status.boot_id == rig.snapshot().boot_id
    assert driver.wait_for_sample(0, DEADLINE_S)
    snapshot = rig.snapshot()
    assert snapshot.configured and not snapshot.armed
    assert "CMD" not in snapshot.received
    with pytest.raises(RigFaultError, match="not armed"):
        driver.command(INFLATE, 1.0)


def test_command_inflates_and_samples_carry_both_time_bases(
    rig: EmulatedRig, driver: RigDriver
) -> None:
    driver.arm()
    start = driver.sample_count
    driver.command(INFLATE, 1.0)
    assert rig.snapshot().actions == INFLATE
    assert driver.wait_for_sample(start + 20, DEADLINE_S)
    received = driver.samples_after(start)
    device_ms = [s.sample.device_time_ms for s in received]
    host_s = [s.host_time_s for s in received]
    assert device_ms == sorted(device_ms) and host_s == sorted(host_s)
    assert received[-1].sample.pressure_dkpa[0] > received[0].sample.pressure_dkpa[0]
    assert DeviceFlag.PUMP.name in driver.status().device_flags


def test_stream_rate_matches_configuration(driver: RigDriver) -> None:
    """The reader thread keeps up (backpressure, §A.4.10) at 100 Hz with nobody calling it: every
    sample arrives, none is lost (the rate on the device's clock; the host's receive times
    bunch up where its thread runs late)."""
    start = driver.sample_count
    assert driver.wait_for_sample(start + 50, DEADLINE_S)
    received = driver.samples_after(start)[:51]
    span_s = (received[50].sample.device_time_ms - received[0].sample.device_time_ms) / 1000
    assert 50 / span_s == pytest.approx(FAST_CONFIG.stream_rate_hz, rel=0.05)
    assert driver.status().samples_lost == 0


def test_handshake_waits_out_the_bootloader(rig: EmulatedRig, make_driver: MakeDriver) -> None:
    """§A.4.1: the board resets on open; HELLO is repeated until the bootloader is done."""
    rig.reset(boot_delay_s=0.5)
    driver = make_driver()
    started_s = time.monotonic()
    driver.connect()
    assert time.monotonic() - started_s >= 0.5
    assert driver.hellos_sent >= 2  # every 0.2 s (3 by then, fewer where its thread runs late)
    assert driver.status().noise_lines >= 1  # the boot banner was ignored


def test_split_writes_are_reassembled(rig: EmulatedRig, make_driver: MakeDriver) -> None:
    """§A.4.2: partial reads never produce a bad frame."""
    rig.set_link_faults(split_writes=True)
    driver = make_driver()
    driver.connect()
    # Opening the port flushes what the device wrote before: on a busy machine the emulator may
    # still be writing its boot lines in chunks then, and the flush may cut one (a bad frame
    # of the open, not of split reads).
    bad_at_open = driver.status().frames_bad
    driver.arm()
    driver.command(INFLATE, 1.0)
    assert driver.wait_for_sample(driver.sample_count + 30, DEADLINE_S)
    assert driver.status().frames_bad == bad_at_open


def test_garbled_frames_are_counted_and_dropped(rig: EmulatedRig, driver: RigDriver) -> None:
    """§A.4.3: a few bad frames are dropped and counted; the link stays up."""
    rig.set_link_faults(garble_line_probability=0.02)
    assert poll_until(lambda: driver.status().frames_bad >= 2, 5.0)
    rig.set_link_faults(garble_line_probability=0.0)
    status = driver.status()
    assert status.state is LinkState.READY
    assert all(s.sample.pressure_dkpa[0] >= 0 for s in driver.samples_after(0))


def test_sustained_error_rate_triggers_a_re_handshake(rig: EmulatedRig, driver: RigDriver) -> None:
    """§A.4.3: more than 5 % bad frames over the window -> reconnect; the device is disarmed."""
    driver.arm()
    driver.command(INFLATE, 2.0)
    rig.set_link_faults(garble_line_probability=0.3)
    assert poll_until(lambda: HostEvent.ERROR_RATE in event_codes(driver), DEADLINE_S)
    rig.set_link_faults(garble_line_probability=0.0)
    status = driver.wait_until_ready(DEADLINE_S)
    assert status.link_epoch == 1 and status.reconnects == 1 and not status.armed
    assert vented(rig) and not rig.snapshot().armed  # HELLO vented and disarmed it


def test_sequence_gaps_count_lost_samples(rig: EmulatedRig, driver: RigDriver) -> None:
    """§A.4.4: every S the device sent but the host never got is counted, exactly."""
    assert driver.wait_for_sample(0, DEADLINE_S)
    rig.set_link_faults(drop_sample_probability=0.2)
    assert poll_until(lambda: rig.samples_dropped >= 10, DEADLINE_S)
    rig.set_link_faults(drop_sample_probability=0.0)
    dropped = rig.samples_dropped
    # the host counts a gap when the next sample arrives, however far behind its reader is
    assert poll_until(lambda: driver.status().samples_lost >= dropped, DEADLINE_S)
    assert driver.wait_for_sample(driver.sample_count + 2, DEADLINE_S)
    assert driver.status().samples_lost == dropped


def test_stalled_stream_is_reported_stale_then_fresh(
    rig: EmulatedRig, make_driver: MakeDriver
) -> None:
    """§A.4.4: no S for > stale_after_s -> stale; a stall shorter than the watchdog is survived.
    The stall lasts until the host reported it stale (then the test ends it)."""
    driver = make_driver(STALE_CONFIG)
    driver.connect()
    assert driver.wait_for_sample(0, DEADLINE_S)
    rig.stall(STALE_CONFIG.watchdog_s / 2)  # its limit, if the test never ends it
    try:
        assert poll_until(lambda: driver.status().sensors_stale, 5.0)
    finally:
        rig.stall(0.0)
    assert poll_until(lambda: not driver.status().sensors_stale, 5.0)
    status = driver.status()
    assert status.stream_gap_warnings >= 1 and status.link_epoch == 0
    assert EventCode.WDOG_VENT not in event_codes(driver)


def test_unplug_reconnects_under_a_new_name(rig: EmulatedRig, driver: RigDriver) -> None:
    """§A.4.5: serial error -> close, back off, find the device again, re-handshake."""
    driver.arm()
    driver.command(INFLATE, 2.0)
    old_port = rig.port
    rig.unplug()
    # RECONNECTING lasts until the rig is back (or `reconnect_timeout_s` has passed)
    assert poll_until(lambda: driver.status().state is LinkState.RECONNECTING, DEADLINE_S)
    assert HostEvent.LINK_LOST in event_codes(driver)
    assert vented(rig)  # the device lost its USB power: unpowered valves vent
    placeholder = pty.openpty()  # takes the freed pts number, so the rig returns under another
    try:
        new_port = rig.replug()
        status = driver.wait_until_ready(DEADLINE_S)
    finally:
        for fd in placeholder:
            os.close(fd)
    assert new_port != old_port and status.port == new_port
    assert status.link_epoch == 1 and not status.armed and status.device_resets == 1
    driver.arm()
    driver.command(INFLATE, 1.0)
    assert rig.snapshot().actions == INFLATE


def test_port_is_opened_exclusively(rig: EmulatedRig, driver: RigDriver) -> None:
    """§A.4.5: a second process cannot steal the driver's bytes."""
    with pytest.raises(serial.SerialException):
        serial.Serial(rig.port, exclusive=True)


def test_giving_up_reconnecting_latches_and_reports(
    rig: EmulatedRig, make_driver: MakeDriver
) -> None:
    driver = make_driver(dataclasses.replace(FAST_CONFIG, reconnect_timeout_s=0.5))
    driver.connect()
    rig.unplug()
    assert poll_until(lambda: driver.status().state is LinkState.FAILED, DEADLINE_S)
    with pytest.raises(RigDisconnectedError, match="failed"):
        driver.wait_until_ready(1.0)
    status = driver.status()
    assert status.state is LinkState.FAILED and status.estop_latched
    assert HostEvent.GAVE_UP in event_codes(driver)


def test_device_reset_mid_run_re_handshakes(rig: EmulatedRig, driver: RigDriver) -> None:
    """§A.4.6: EV BOOT / new boot id -> re-handshake, re-CFG, disarmed, counted."""
    driver.arm()
    driver.command(INFLATE, 2.0)
    first_boot = driver.status().boot_id
    rig.reset(boot_delay_s=0.2)
    assert vented(rig)
    assert poll_until(lambda: driver.status().device_resets == 1, DEADLINE_S)
    status = driver.wait_until_ready(DEADLINE_S)
    assert status.boot_id != first_boot and status.link_epoch == 1 and not status.armed
    assert EventCode.BOOT in event_codes(driver)
    assert rig.snapshot().configured and not rig.snapshot().armed
    assert driver.wait_for_sample(driver.sample_count, DEADLINE_S)


@pytest.mark.parametrize(
    "emulator_options",
    [{"firmware_name": "someone-else"}, {"protocol_version": 2}],
    ids=["firmware", "protocol"],
)
def test_wrong_firmware_fails_loudly_and_drives_nothing(emulator_options: dict) -> None:
    """§A.4.7: a HI from another firmware or protocol -> error that says what to flash."""
    with EmulatedRig(**emulator_options) as other:
        driver = RigDriver(other.port, FAST_CONFIG)
        with pytest.raises(FirmwareMismatchError, match="flash hardware/firmware/voxplore_rig"):
            driver.connect()
        received = other.snapshot().received
        driver.disconnect()
    assert set(received) == {"HELLO"}
    assert driver.status().state is LinkState.DISCONNECTED


def test_foreign_traffic_without_hi_fails_with_advice() -> None:
    """§A.4.7: a Firmata sketch talks, but never says HI."""
    config = dataclasses.replace(FAST_CONFIG, handshake_timeout_s=0.5)
    with EmulatedRig(firmata=True) as other:
        driver = RigDriver(other.port, config)
        with pytest.raises(HandshakeError, match="Firmata"):
            driver.connect()
        driver.disconnect()


def test_silent_port_fails_with_advice() -> None:
    config = dataclasses.replace(FAST_CONFIG, handshake_timeout_s=0.5)
    with EmulatedRig(boot_delay_s=60.0) as silent:
        driver = RigDriver(silent.port, config)
        with pytest.raises(HandshakeError, match="silent"):
            driver.connect()
        driver.disconnect()


def test_missing_port_fails_with_advice() -> None:
    with pytest.raises(RigDisconnectedError, match="cannot open /dev/nonexistent-rig"):
        RigDriver("/dev/nonexistent-rig", FAST_CONFIG).connect()


def test_lost_ack_is_resent_with_the_same_seq(rig: EmulatedRig, driver: RigDriver) -> None:
    """§A.4.8: no ACK within reply_timeout_s -> resend; the device applies it once."""
    driver.arm()
    applied, resends = rig.snapshot().commands_applied, driver.status().command_resends
    rig.drop_replies("ACK", 1)
    driver.command(INFLATE, 1.0)
    # once for the lost ACK, again if the next ACK also came later than reply_timeout_s
    resent = driver.status().command_resends - resends
    assert resent >= 1
    assert rig.snapshot().received["CMD"] == 1 + resent
    assert rig.snapshot().commands_applied == applied + 1


def test_unacknowledged_command_gives_up_with_stop(rig: EmulatedRig, driver: RigDriver) -> None:
    """§A.4.8: after all resends the driver sends STOP: nothing is left inflating."""
    driver.arm()
    rig.drop_replies("ACK", FAST_CONFIG.command_attempts)
    with pytest.raises(CommandNotAcknowledgedError, match="STOP"):
        driver.command(INFLATE, 5.0)
    assert rig.wait_for(lambda s: s.estop_latched, DEADLINE_S)
    assert vented(rig)
    assert driver.status().estop_latched


def test_over_pressure_event_is_reported(rig: EmulatedRig, make_driver: MakeDriver) -> None:
    """§A.4.9: OVERP from the device reaches the event log and the status."""
    driver = make_driver(dataclasses.replace(FAST_CONFIG, chamber_max_pressure_kpa=(5.0,) * 3))
    driver.connect()
    driver.arm()
    driver.command(INFLATE, 2.0)
    assert poll_until(lambda: EventCode.OVERP in event_codes(driver), DEADLINE_S)
    assert poll_until(lambda: "OVERP" in driver.status().device_flags, DEADLINE_S)
    assert max(rig.snapshot().pressure_kpa) < 5.5


def test_estop_from_another_thread(rig: EmulatedRig, driver: RigDriver, lag: LagProbe) -> None:
    """The e-stop never blocks, vents promptly, and stays latched until cleared on purpose."""
    driver.arm()
    driver.command(INFLATE, 5.0)
    caller = threading.Thread(target=driver.estop)
    started_s = time.monotonic()
    caller.start()
    caller.join(DEADLINE_S)
    # it returned at once: within a second, and of the threads' lateness (the caller's start)
    assert not caller.is_alive()
    assert time.monotonic() - started_s < 1.0 + lag.slack_s(hops=2)
    assert rig.wait_for(lambda s: s.estop_latched, DEADLINE_S)
    # vented on the device's clock within 0.2 s of the call (and of the threads' lateness:
    # the caller's, the emulator's)
    vented_since_s = rig.snapshot().vented_since_s
    assert vented_since_s is not None
    assert vented_since_s - started_s < 0.2 + lag.slack_s(hops=2)
    assert vented(rig)
    assert poll_until(lambda: "ESTOP" in driver.status().device_flags, DEADLINE_S)
    with pytest.raises(EStopActiveError):
        driver.command(INFLATE, 1.0)
    with pytest.raises(EStopActiveError, match="clear_estop=True"):
        driver.arm()
    driver.arm(clear_estop=True)
    driver.command(INFLATE, 1.0)
    assert rig.snapshot().actions == INFLATE


def test_a_new_driver_mirrors_an_estop_latched_before_it_connected(
    rig: EmulatedRig, make_driver: MakeDriver
) -> None:
    """The device stays latched across hosts: a later host must not clear it by a plain arm()."""
    first = make_driver()
    first.connect()
    first.arm()
    first.estop()
    assert rig.wait_for(lambda s: s.estop_latched, DEADLINE_S)
    first.disconnect()

    second = make_driver()
    second.connect()
    # At once, without polling: connect() returns only after a sample showed the device's flags.
    with pytest.raises(EStopActiveError, match="clear_estop=True"):
        second.arm()
    assert rig.snapshot().estop_latched, "a refused arm() leaves the device latched"
    status = second.status()
    assert status.estop_latched and "device" in (status.latched_reason or "")
    second.arm(clear_estop=True)
    assert not rig.snapshot().estop_latched
    assert not second.status().estop_latched
    second.command(INFLATE, 1.0)
    assert rig.snapshot().actions == INFLATE


def test_disconnect_vents(rig: EmulatedRig, driver: RigDriver) -> None:
    driver.arm()
    driver.command(INFLATE, 5.0)
    driver.disconnect()
    assert rig.wait_for(lambda s: all(a is Action.DEFLATE for a in s.actions), DEADLINE_S)
    assert_vented_by_a_message(rig)
    assert driver.status().state is LinkState.DISCONNECTED
    driver.disconnect()  # idempotent
    driver.connect()  # and connect again
    assert driver.status().state is LinkState.READY


def test_watchdog_vents_when_the_host_goes_silent(rig: EmulatedRig) -> None:
    """A host that dies mid-inflation: the device vents within watchdog_s, by itself."""
    host = serial.Serial(rig.port, 115200, timeout=0.05)
    try:
        # one write, read at once: the device hears nothing after it (a late emulator thread
        # must not see a gap between two writes as host silence)
        host.write(
            encode(Hello(1, 1))
            + encode(Configure(100, round(WATCHDOG_S * 1000), (350,) * 3))
            + encode(Arm())
            + encode(Command(1, INFLATE, 5000))
            + encode(Ping(1))
        )
        assert rig.wait_for(lambda s: s.actions == INFLATE, 5.0)
        assert rig.wait_for(lambda s: any(e.code is EventCode.WDOG_VENT for _, e in s.events), 5.0)
        snapshot = rig.snapshot()
        vent_s = next(t for t, e in snapshot.events if e.code is EventCode.WDOG_VENT)
        assert snapshot.last_valid_rx_s is not None
        silence_s = vent_s - snapshot.last_valid_rx_s
        assert WATCHDOG_S < silence_s <= WATCHDOG_S + WATCHDOG_TOLERANCE_S
        assert vented(rig)
        framer = LineFramer()
        deadline_s = time.monotonic() + 5.0
        seen = set()
        while time.monotonic() < deadline_s and "WDOG_VENT" not in seen:
            for line in framer.feed(host.read(4096)):
                with contextlib.suppress(FrameError):  # the boot banner
                    message = decode(line)
                    seen.add(getattr(message, "code", message.TYPE))
        assert "WDOG_VENT" in seen
    finally:
        host.close()


def test_link_stall_beyond_the_watchdog_vents_and_driver_sees_it(
    rig: EmulatedRig, driver: RigDriver
) -> None:
    driver.arm()
    driver.command(INFLATE, 5.0)
    rig.stall(WATCHDOG_S + 0.2)
    assert rig.wait_for(lambda s: any(e.code is EventCode.WDOG_VENT for _, e in s.events), 5.0)
    snapshot = rig.snapshot()
    vent_s = next(t for t, e in snapshot.events if e.code is EventCode.WDOG_VENT)
    assert vent_s - (snapshot.last_valid_rx_s or 0) <= WATCHDOG_S + WATCHDOG_TOLERANCE_S
    assert vented(rig)
    assert poll_until(lambda: EventCode.WDOG_VENT in event_codes(driver), DEADLINE_S)


def test_usb_locator_finds_the_port_by_id(monkeypatch: pytest.MonkeyPatch) -> None:
    ports = [
        SimpleNamespace(device="/dev/ttyUSB0", vid=0x0403, pid=0x6001, serial_number="A1"),
        SimpleNamespace(device="/dev/ttyACM1", vid=0x2341, pid=0x0043, serial_number="R1"),
    ]
    monkeypatch.setattr(driver_module.list_ports, "comports", lambda: ports)
    assert usb_locator(0x2341, 0x0043)() == "/dev/ttyACM1"
    assert usb_locator(0x2341, 0x0043, "R1")() == "/dev/ttyACM1"
    assert usb_locator(0x2341, 0x0043, "other")() is None


def test_config_rejects_unsafe_timing() -> None:
    with pytest.raises(ValueError, match="heartbeat"):
        RigConfig(watchdog_s=0.3, heartbeat_s=0.25)
    with pytest.raises(ValueError, match="watchdog_s"):
        RigConfig(watchdog_s=0.1, heartbeat_s=0.05)


def test_noisy_emulator_streams_plausible_values() -> None:
    with (
        EmulatedRig(physics=RigPhysics(), seed=5) as noisy,
        RigDriver(noisy.port, FAST_CONFIG) as driver,
    ):
        assert driver.wait_for_sample(20, DEADLINE_S)
        status = driver.status()
    assert status.accel_g is not None and abs(status.accel_g[2] - 1.0) < 0.05
