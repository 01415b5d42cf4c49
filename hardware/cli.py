"""``rig check PORT``: handshake with the rig and print live sensor values; drives no valve.

`rig_check` is the function behind ``voxplore rig check``; ``python -m hardware.cli check PORT``
runs it on its own. Try it without hardware: ``python -m hardware.emulator`` prints a port.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import TextIO

from hardware.driver import RigDriver
from hardware.driver_types import RigConfig, RigStatus
from hardware.errors import RigError

PRINT_PERIOD_S = 0.25


def rig_check(
    port: str, seconds: float = 5.0, out: TextIO = sys.stdout, config: RigConfig | None = None
) -> int:
    """Connect to `port`, print identity and `seconds` of live readings; return an exit code.

    0: the rig answered and streamed fresh samples; 1: it did not (the message says why).
    The device is never armed, so every chamber stays vented.
    """
    driver = RigDriver(port, config)
    try:
        status = driver.connect()
        print(
            f"connected to {status.firmware_name} v{status.firmware_version} on {port} "
            f"(boot id {status.boot_id}, {status.n_chambers} chambers)",
            file=out,
        )
        fresh = _print_readings(driver, seconds, out)
        status = driver.status()
    except RigError as error:
        print(f"rig check failed: {error}", file=out)
        return 1
    finally:
        driver.disconnect()
    print(
        f"{status.samples_received} samples, {status.samples_lost} lost, "
        f"{status.frames_bad} bad frames, round trip {_ms(status.round_trip_s)}",
        file=out,
    )
    if not fresh:
        print("rig check failed: no fresh sensor samples; check the link", file=out)
        return 1
    return 0


def _print_readings(driver: RigDriver, seconds: float, out: TextIO) -> bool:
    """Print one line of readings every `PRINT_PERIOD_S`; True if any was fresh."""
    fresh = False
    end_s = time.monotonic() + seconds
    while (remaining_s := end_s - time.monotonic()) > 0:
        driver.wait_for_events(driver.event_count, min(PRINT_PERIOD_S, remaining_s))
        status = driver.status()
        print(_reading_line(status), file=out)
        fresh = fresh or not status.sensors_stale
    return fresh


def _reading_line(status: RigStatus) -> str:
    if status.pressure_kpa is None or status.accel_g is None or status.bend_adc is None:
        return "no sensor sample yet"
    accel = " ".join(f"{a:+.3f}" for a in status.accel_g)
    pressure = " ".join(f"{p:5.1f}" for p in status.pressure_kpa)
    bend = " ".join(f"{b:4d}" for b in status.bend_adc)
    stale = " STALE" if status.sensors_stale else ""
    flags = ",".join(status.device_flags) or "-"
    return f"accel [g] {accel} | pressure [kPa] {pressure} | bend [adc] {bend} | {flags}{stale}"


def _ms(seconds: float | None) -> str:
    return "n/a" if seconds is None else f"{seconds * 1000:.1f} ms"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hardware.cli", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    check = commands.add_parser("check", help="handshake and print live sensor values")
    check.add_argument("port", help="serial device, e.g. /dev/ttyACM0 or an emulator pty")
    check.add_argument("--seconds", type=float, default=5.0)
    args = parser.parse_args(argv)
    return rig_check(args.port, args.seconds)


if __name__ == "__main__":
    raise SystemExit(main())
