"""The emulator's command line: every fault option reaches the emulator, as the driver sees it.

Each test serves the emulator the options ask for (`hardware.emulator_cli.serve`, what
``python -m hardware.emulator`` and ``voxplore rig emulator`` run, less the signal handlers) in a
thread, and a driver on the printed path observes the fault; timed faults come `AT_S` after the
path is printed, once the driver is connected. `test_voxplore_rig_emulator_passes_every_option_on`
goes through ``voxplore rig emulator`` itself.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from hardware import emulator_cli
from hardware.driver import RigDriver
from hardware.driver_types import HostEvent, LinkState
from hardware.emulator import EmulatedRig
from hardware.errors import RigFaultError
from hardware.protocol import EventCode
from server.cli import main as voxplore
from tests.hardware.conftest import FAST_CONFIG, poll_until

DEADLINE_S = 10.0
AT_S = "1"  # when the timed faults happen: after the driver has connected


class Lines:
    """A text stream whose lines a test can wait for (what `serve` prints)."""

    def __init__(self) -> None:
        self._lines: queue.Queue[str] = queue.Queue()
        self._partial = ""
        self.all: list[str] = []

    def write(self, text: str) -> int:
        self._partial += text
        *lines, self._partial = self._partial.split("\n")
        for line in lines:
            self.all.append(line)
            self._lines.put(line)
        return len(text)

    def flush(self) -> None:
        pass

    def next_line(self) -> str:
        return self._lines.get(timeout=DEADLINE_S)


class Served:
    """The emulator of some command-line options, served in a thread; its path and output."""

    def __init__(self, *options: str) -> None:
        parser = emulator_cli.build_parser()
        args = parser.parse_args(list(options))
        emulator_cli.check_arguments(parser, args)
        self.rig = emulator_cli.emulator_from_arguments(args)
        self.out, self.log, self.done = Lines(), Lines(), threading.Event()
        faults = emulator_cli.fault_schedule(args)
        self._thread = threading.Thread(
            target=emulator_cli.serve, args=(self.rig, faults, self.done, self.out, self.log)
        )
        self._thread.start()
        self.ports = [self.out.next_line()]

    def locate(self) -> str:
        return self.ports[-1]

    def stop(self) -> None:
        self.done.set()
        self._thread.join(DEADLINE_S)


@pytest.fixture
def serve() -> Iterator[Callable[..., tuple[Served, RigDriver]]]:
    """Serve options and connect a driver to them (both stopped afterwards)."""
    started: list[tuple[Served, RigDriver]] = []

    def start(*options: str, connect: bool = True) -> tuple[Served, RigDriver]:
        served = Served(*options)
        driver = RigDriver(served.ports[0], FAST_CONFIG, locate=served.locate)
        started.append((served, driver))
        if connect:
            driver.connect()
        return served, driver

    yield start
    for served, driver in started:
        driver.disconnect()
        served.stop()


def test_garble_rate_gives_bad_frames(serve) -> None:
    served, driver = serve("--garble-rate", "0.2")
    assert served.rig.faults.garble_line_probability == 0.2
    assert poll_until(lambda: driver.status().frames_bad >= 3, DEADLINE_S)


def test_drop_rate_loses_samples(serve) -> None:
    served, driver = serve("--drop-rate", "0.2")
    assert poll_until(lambda: driver.status().samples_lost >= 3, DEADLINE_S)
    assert served.rig.samples_dropped >= driver.status().samples_lost


def test_drop_byte_rate_breaks_frames(serve) -> None:
    served, driver = serve("--drop-byte-rate", "0.01")
    assert served.rig.faults.drop_byte_probability == 0.01
    assert poll_until(lambda: driver.status().frames_bad >= 2, DEADLINE_S)


def test_split_writes_are_read_whole(serve) -> None:
    served, driver = serve("--split-writes")
    assert served.rig.faults.split_writes
    assert driver.wait_for_sample(driver.sample_count + 20, DEADLINE_S)
    assert driver.status().frames_bad == 0


def test_dropped_replies_are_resent(serve) -> None:
    # The first ACK the device sends answers the handshake's CFG: the driver sends it again.
    _, driver = serve("--drop-replies", "ACK:1")
    assert driver.status().command_resends >= 1


def test_stall_makes_the_stream_stale(serve) -> None:
    served, driver = serve("--stall", f"0.3@{AT_S}")
    assert poll_until(lambda: driver.status().stream_gap_warnings >= 1, DEADLINE_S)
    assert "link stalled for 0.3 s" in served.log.next_line()


def test_reset_at_resets_the_device(serve) -> None:
    served, driver = serve("--reset-at", AT_S, "--boot-delay", "0.05")
    assert poll_until(lambda: driver.status().device_resets == 1, DEADLINE_S)
    assert "device reset" in served.log.next_line()
    assert driver.wait_until_ready(DEADLINE_S).link_epoch == 1


def test_unplug_and_replug_print_the_new_path(serve) -> None:
    served, driver = serve("--unplug-at", AT_S, "--replug-after", "0.2")
    assert "unplugged" in served.log.next_line()
    assert poll_until(lambda: HostEvent.LINK_LOST in _event_codes(driver), DEADLINE_S)
    served.ports.append(served.out.next_line())  # printed when it is plugged back in
    assert served.ports[-1].startswith("/dev/")
    status = driver.wait_until_ready(DEADLINE_S)
    assert status.port == served.ports[-1] and status.link_epoch == 1


def test_stuck_sensor_from_the_start_refuses_to_arm(serve) -> None:
    served, driver = serve("--stick-sensor", "2:0")
    assert served.rig.device.stuck_pressure_adc == {1: 0}
    with pytest.raises(RigFaultError, match="sensor"):
        driver.arm()


def test_stuck_sensor_later_is_a_sensor_fault(serve) -> None:
    served, driver = serve("--stick-sensor", f"3:1023@{AT_S}")
    driver.arm()  # before the fault
    assert poll_until(lambda: EventCode.SENSOR_FAULT in _event_codes(driver), DEADLINE_S)
    assert "chamber 3 pressure sensor stuck at ADC 1023" in served.log.next_line()


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (["--replug-after", "1"], "--replug-after needs --unplug-at"),
        (["--chambers", "2", "--stick-sensor", "3:0"], "chamber 3 of 2"),
        (["--stick-sensor", "2"], "CHAMBER:ADC"),
        (["--garble-rate", "1.5"], "probability"),
        (["--drop-replies", "FOO"], "the type is one of"),
        (["--stall", "0@3"], "duration > 0"),
        (["--reset-at", "-1"], ">= 0"),
    ],
)
def test_bad_options_are_refused(options: list[str], message: str, capsys) -> None:
    with pytest.raises(SystemExit) as refused:
        voxplore(["rig", "emulator", *options])
    assert refused.value.code == 2
    assert message in capsys.readouterr().err


def test_voxplore_rig_emulator_passes_every_option_on(monkeypatch: pytest.MonkeyPatch) -> None:
    served: dict[str, Any] = {}

    def capture(rig: EmulatedRig, faults, done, out, log) -> None:
        served.update(rig=rig, faults=faults)

    monkeypatch.setattr(emulator_cli, "serve", capture)
    monkeypatch.setattr(emulator_cli.signal, "signal", lambda *_: None)
    options = "--chambers 2 --seed 7 --boot-delay 0.5 --garble-rate 0.1 --drop-rate 0.2"
    options += " --drop-byte-rate 0.01 --split-writes --drop-replies ack:2 --drop-replies PONG"
    options += " --stall 1.5@10 --reset-at 20 --unplug-at 30 --replug-after 2"
    options += " --stick-sensor 2:0@40"
    assert voxplore(["rig", "emulator", *options.split()]) == 0
    rig = served["rig"]
    assert rig.device.n_chambers == 2 and rig.boot_delay_s == 0.5
    faults = rig.faults
    assert (faults.garble_line_probability, faults.drop_sample_probability) == (0.1, 0.2)
    assert faults.drop_byte_probability == 0.01 and faults.split_writes
    assert dict(faults.drop_replies) == {"ACK": 2, "PONG": 1}
    assert [(f.at_s, f.text) for f in served["faults"]] == [
        (10.0, "link stalled for 1.5 s"),
        (20.0, "device reset"),
        (30.0, "unplugged"),
        (32.0, "plugged back in"),
        (40.0, "chamber 2 pressure sensor stuck at ADC 0"),
    ]


def _event_codes(driver: RigDriver) -> list[str]:
    return [event.code for event in driver.events_after(0)]


def test_a_served_emulator_stops_when_done(serve) -> None:
    served, driver = serve(connect=False)
    assert driver.connect().state is LinkState.READY
    served.stop()
    assert served.log.all[-1] == "emulated rig stopped"
