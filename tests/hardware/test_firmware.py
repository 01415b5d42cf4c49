"""The Arduino sketch, compiled for the host against stub Arduino headers and driven by a script.

Its output is decoded with `hardware.protocol`, so the firmware's framing and CRC are checked
against the host's; its valve pins are checked against the safety rules. Skipped without g++.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from hardware.errors import FrameError
from hardware.protocol import (
    Ack,
    Action,
    Arm,
    Command,
    Configure,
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
    decode,
    encode,
)
from tests.conftest import REPO_ROOT

SKETCH = REPO_ROOT / "hardware" / "firmware" / "voxplore_rig" / "voxplore_rig.ino"
HOST_DIR = Path(__file__).parent / "firmware_host"
PRESSURE_PIN = (14, 15, 16)  # A0-A2
VENTED = "000 000 0"  # inlets shut, exhausts de-energised (open), pump off


def pressure_adc(kpa: float) -> int:
    return round(41 + kpa / 50 * 921)


@pytest.fixture(scope="module")
def firmware(tmp_path_factory: pytest.TempPathFactory) -> Path:
    compiler = shutil.which("g++")
    if compiler is None:
        pytest.skip("g++ is not installed: cannot build the sketch for the host")
    binary = tmp_path_factory.mktemp("firmware") / "voxplore_rig"
    command = [compiler, "-std=c++17", "-Wall", "-Wextra", "-Werror", "-I", str(HOST_DIR)]
    command += ["-x", "c++", str(SKETCH), "-x", "c++", str(HOST_DIR / "harness.cpp")]
    subprocess.run([*command, "-o", str(binary)], check=True, capture_output=True, timeout=120)
    return binary


def run(firmware: Path, *script: object) -> tuple[list[DeviceMessage], list[str]]:
    """Run a script of messages and directives; return the decoded output and the pin reports."""
    lines = [
        encode(item).decode().strip() if not isinstance(item, str) else item for item in script
    ]
    result = subprocess.run(
        [str(firmware)], input="\n".join(lines) + "\n", capture_output=True, text=True, timeout=30
    )
    messages, pins = [], []
    for line in result.stdout.splitlines():
        if line.startswith("#pins "):
            pins.append(line.removeprefix("#pins ").rsplit(" t=", 1)[0])
            continue
        try:
            messages.append(decode(line.encode()))
        except FrameError as error:
            assert line == "voxplore-rig booting", f"bad line from the firmware: {line!r} {error}"
    return messages, pins


SESSION = (Hello(1, 77), Configure(50, 300, (350, 350, 350)), Arm(), "@run 1")


def non_samples(messages: list[DeviceMessage]) -> list[DeviceMessage]:
    return [m for m in messages if not isinstance(m, Sample)]


def test_boot_vents_and_handshake(firmware: Path) -> None:
    messages, pins = run(firmware, "@pins", *SESSION, "@pins")
    assert messages[0] == Event(EventCode.BOOT, 0)
    hi = messages[1]
    assert isinstance(hi, Hi)
    assert (hi.protocol_version, hi.firmware_name, hi.n_chambers, hi.nonce) == (
        1,
        "voxplore-rig",
        3,
        77,
    )
    assert messages[2:4] == [Ack(Ref.CFG), Ack(Ref.ARM)]
    assert pins == [VENTED, VENTED]


def test_command_drives_valves_and_pump(firmware: Path) -> None:
    command = Command(5, (Action.INFLATE, Action.HOLD, Action.DEFLATE), 2000)
    messages, pins = run(firmware, *SESSION, command, "@run 1", "@pins", Ping(3), "@run 1")
    assert Ack(Ref.CMD, 5) in messages
    assert pins == ["100 110 1"]  # inlet 1 open; exhausts 1, 2 closed (energised); pump on
    assert any(isinstance(m, Pong) and m.seq == 3 for m in messages)


def test_stream_rate_and_readings(firmware: Path) -> None:
    messages, _ = run(firmware, *SESSION, Ping(1), "@run 250", Ping(2), "@run 250", Ping(3))
    samples = [m for m in messages if isinstance(m, Sample)]
    assert len(samples) == pytest.approx(25, abs=1)  # 50 Hz for 0.5 s
    assert [s.seq for s in samples] == list(range(len(samples)))
    assert samples[-1].accel_mg == (0, 0, 1000)
    assert samples[-1].bend_adc == (350, 350, 350) and samples[-1].pressure_dkpa == (0, 0, 0)


def test_watchdog_vents_after_host_silence(firmware: Path) -> None:
    command = Command(1, (Action.INFLATE,) * 3, 5000)
    messages, pins = run(firmware, *SESSION, command, "@run 299", "@pins", "@run 3", "@pins")
    assert pins == ["111 111 1", VENTED]
    assert Event(EventCode.WDOG_VENT, 0) in messages
    assert non_samples(messages)[-1] == Event(EventCode.WDOG_VENT, 0)


def test_bad_frames_are_ignored_and_do_not_feed_the_watchdog(firmware: Path) -> None:
    command = Command(1, (Action.INFLATE,) * 3, 5000)
    corrupt = encode(Ping(9)).decode().strip().replace("PING,9", "PING,8")
    messages, pins = run(firmware, *SESSION, command, "@run 200", corrupt, "@run 102", "@pins")
    assert not any(isinstance(m, Pong) for m in messages)
    assert pins == [VENTED]


def test_command_deadline_vents(firmware: Path) -> None:
    command = Command(1, (Action.INFLATE, Action.HOLD, Action.HOLD), 120)
    script = [*SESSION, command, "@run 100", Ping(1), "@run 19", "@pins", "@run 2", "@pins"]
    messages, pins = run(firmware, *script)
    assert pins == ["100 111 1", VENTED]
    assert Event(EventCode.DUR_EXPIRED, 0) in messages


def test_repeated_seq_is_acknowledged_but_not_reapplied(firmware: Path) -> None:
    command = Command(4, (Action.INFLATE,) * 3, 100)
    script = [*SESSION, command, "@run 80", command, "@run 30", "@pins"]
    messages, pins = run(firmware, *script)
    assert non_samples(messages).count(Ack(Ref.CMD, 4)) == 2
    assert pins == [VENTED]  # the resend did not extend the 100 ms deadline


def test_over_pressure_vents_that_chamber(firmware: Path) -> None:
    script = [
        *SESSION,
        Command(1, (Action.INFLATE,) * 3, 5000),
        f"@adc {PRESSURE_PIN[0]} {pressure_adc(36.0)}",
        "@run 2",
        "@pins",
    ]
    messages, pins = run(firmware, *script)
    assert Event(EventCode.OVERP, 1) in messages
    assert pins == ["011 011 1"]  # chamber 1 vents, the others keep inflating


def test_absolute_pressure_limit_cannot_be_raised(firmware: Path) -> None:
    messages, _ = run(firmware, Hello(1, 1), Configure(50, 300, (451, 350, 350)), "@run 1")
    assert Nak(Ref.CFG, 0, NakCode.RANGE) in messages


def test_implausible_sensor_vents_and_blocks(firmware: Path) -> None:
    script = [
        *SESSION,
        Command(1, (Action.INFLATE,) * 3, 5000),
        "@run 1",
        f"@adc {PRESSURE_PIN[1]} 1023",
        "@run 2",
        "@pins",
        Command(2, (Action.INFLATE,) * 3, 5000),
        Arm(),
        "@run 1",
    ]
    messages, pins = run(firmware, *script)
    assert Event(EventCode.SENSOR_FAULT, 2) in messages
    assert Nak(Ref.CMD, 2, NakCode.FAULT) in messages
    assert Nak(Ref.ARM, 0, NakCode.FAULT) in messages
    assert pins == [VENTED]


def test_estop_latches_until_armed(firmware: Path) -> None:
    script = [
        *SESSION,
        Command(1, (Action.INFLATE,) * 3, 5000),
        "@run 1",
        Stop(),
        "@run 1",
        "@pins",
        Command(2, (Action.INFLATE,) * 3, 5000),
        "@run 1",
        Arm(),
        Command(3, (Action.INFLATE,) * 3, 5000),
        "@run 1",
        "@pins",
    ]
    messages, pins = run(firmware, *script)
    replies = non_samples(messages)
    assert replies[-5:] == [
        Ack(Ref.STOP),
        Event(EventCode.ESTOP, 0),
        Nak(Ref.CMD, 2, NakCode.ESTOP),
        Ack(Ref.ARM),
        Ack(Ref.CMD, 3),
    ]
    assert pins == [VENTED, "111 111 1"]


def test_commands_refused_before_configuration_and_arming(firmware: Path) -> None:
    command = Command(1, (Action.INFLATE,) * 3, 5000)
    script = [command, Hello(1, 2), Configure(50, 300, (350,) * 3), command, "@run 1", "@pins"]
    messages, pins = run(firmware, *script)
    assert Nak(Ref.CMD, 1, NakCode.NOCFG) in messages
    assert Nak(Ref.CMD, 1, NakCode.NOTARMED) in messages
    assert pins == [VENTED]
