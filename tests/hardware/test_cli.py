"""`rig check` against the emulated rig, in-process and as two command-line programs."""

from __future__ import annotations

import io
import signal
import subprocess
import sys
import time

from hardware.cli import rig_check
from hardware.emulator import EmulatedRig
from tests.conftest import REPO_ROOT
from tests.hardware.conftest import FAST_CONFIG


def test_rig_check_prints_identity_and_live_values(rig: EmulatedRig) -> None:
    out = io.StringIO()
    assert rig_check(rig.port, 0.3, out=out, config=FAST_CONFIG) == 0
    text = out.getvalue()
    assert "connected to voxplore-rig v100" in text
    assert "pressure [kPa]" in text and "accel [g]" in text
    snapshot = rig.snapshot()
    assert "ARM" not in snapshot.received and "CMD" not in snapshot.received  # drives nothing


def test_rig_check_reports_wrong_firmware() -> None:
    out = io.StringIO()
    with EmulatedRig(firmware_name="StandardFirmata") as other:
        assert rig_check(other.port, 0.2, out=out, config=FAST_CONFIG) == 1
    assert "rig check failed" in out.getvalue() and "flash" in out.getvalue()


def test_command_line_emulator_and_check() -> None:
    started_s = time.monotonic()
    emulator = subprocess.Popen(
        [sys.executable, "-m", "hardware.emulator", "--seed", "2"],
        cwd=REPO_ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert emulator.stdout is not None
        port = emulator.stdout.readline().strip()
        assert port.startswith("/dev/")
        # each process gets the time a start takes on this machine now (it is slow when busy)
        startup_s = time.monotonic() - started_s
        check = subprocess.run(
            [sys.executable, "-m", "hardware.cli", "check", port, "--seconds", "0.5"],
            cwd=REPO_ROOT,
            capture_output=True,
            text=True,
            timeout=max(30.0, 4 * startup_s),
        )
        assert check.returncode == 0, check.stdout + check.stderr
        assert "connected to voxplore-rig" in check.stdout
    finally:
        emulator.send_signal(signal.SIGTERM)
        emulator.wait(timeout=max(10.0, 2 * (time.monotonic() - started_s)))
    assert emulator.returncode == 0
