"""The command line of the rig emulator, with its fault injection: ``python -m hardware.emulator``
and ``voxplore rig emulator``.

    python -m hardware.emulator --garble-rate 0.02 --stall 0.5@10 --unplug-at 30 --replug-after 2

Link faults (``--garble-rate``, ``--drop-rate``, ``--drop-byte-rate``, ``--split-writes``,
``--drop-replies``) hold from the start; the others happen at a time, in seconds after the device
path is printed (``@AT``). Every device path goes to stdout, one a line (the first at start, a new
one after each replug); what happens when goes to stderr. `add_emulator_arguments` defines the
options once for both commands; only argparse is imported until the emulator runs.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, TextIO

if TYPE_CHECKING:
    from hardware.emulator import EmulatedRig

MAX_ADC = 1023
REPLY_TYPES = ("ACK", "NAK", "HI", "PONG", "EV", "S")


@dataclass(frozen=True)
class ScheduledFault:
    """One fault of the schedule: `apply(rig, out)` at `at_s` seconds after the start."""

    at_s: float
    text: str
    apply: Callable[[EmulatedRig, TextIO], None]


def add_emulator_arguments(parser: argparse.ArgumentParser) -> None:
    """The emulator's options (device, link faults, timed faults) on `parser`."""
    device = parser.add_argument_group("device")
    device.add_argument("--chambers", type=int, choices=range(1, 5), default=3)
    device.add_argument("--seed", type=int, default=0)
    device.add_argument(
        "--boot-delay", type=_seconds, default=0.0, help="seconds of bootloader after each reset"
    )
    link = parser.add_argument_group("link faults (from the start, on what the device sends)")
    link.add_argument(
        "--garble-rate",
        type=_probability,
        default=0.0,
        metavar="P",
        help="probability that a line has one bit flipped (the host counts a bad frame)",
    )
    link.add_argument(
        "--drop-rate",
        type=_probability,
        default=0.0,
        metavar="P",
        help="probability that a sensor sample (S line) is lost (the host counts a lost sample)",
    )
    link.add_argument(
        "--drop-byte-rate",
        type=_probability,
        default=0.0,
        metavar="P",
        help="probability that a single byte is lost",
    )
    link.add_argument(
        "--split-writes",
        action="store_true",
        help="write in random small chunks, so the host reads partial lines",
    )
    link.add_argument(
        "--drop-replies",
        type=_reply_drop,
        action="append",
        default=[],
        metavar="TYPE[:N]",
        help=f"lose the next N (default 1) messages of TYPE ({', '.join(REPLY_TYPES)}); "
        "repeatable, e.g. ACK:3",
    )
    timed = parser.add_argument_group("timed faults (AT: seconds after the path is printed)")
    timed.add_argument(
        "--stall",
        type=_stall,
        action="append",
        default=[],
        metavar="SECONDS@AT",
        help="freeze the link both ways for SECONDS from AT (the device runs on; beyond the "
        "watchdog it vents); repeatable, e.g. 1.5@10",
    )
    timed.add_argument(
        "--reset-at",
        type=_seconds,
        action="append",
        default=[],
        metavar="AT",
        help="reset the device at AT (vented, silent for --boot-delay, new boot id); repeatable",
    )
    timed.add_argument(
        "--unplug-at",
        type=_seconds,
        metavar="AT",
        help="pull the USB cable at AT (the port fails, the unpowered valves vent)",
    )
    timed.add_argument(
        "--replug-after",
        type=_seconds,
        metavar="SECONDS",
        help="with --unplug-at: plug back in SECONDS later, under a new device path (printed)",
    )
    timed.add_argument(
        "--stick-sensor",
        type=_stuck_sensor,
        action="append",
        default=[],
        metavar="CHAMBER:ADC[@AT]",
        help=f"from AT (default 0) chamber CHAMBER's (1-based) pressure sensor reads ADC "
        f"(0-{MAX_ADC}; 2 or less, or 1021 or more, is implausible: the device vents and "
        "refuses to arm); repeatable, e.g. 2:0@5",
    )


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``python -m hardware.emulator``."""
    parser = argparse.ArgumentParser(
        prog="python -m hardware.emulator",
        description="Emulate the voxplore rig on a pseudo-terminal, with fault injection "
        "(try: rig check PATH).",
    )
    add_emulator_arguments(parser)
    return parser


def check_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Refuse (exit 2, with the message) what each option alone cannot: combinations."""
    if args.replug_after is not None and args.unplug_at is None:
        parser.error("--replug-after needs --unplug-at")
    for chamber, _, _ in args.stick_sensor:
        if chamber > args.chambers:
            parser.error(f"--stick-sensor: chamber {chamber} of {args.chambers}")


def emulator_from_arguments(args: argparse.Namespace) -> EmulatedRig:
    """The `EmulatedRig` the options ask for, its link faults set (not started)."""
    from hardware.emulator import EmulatedRig

    rig = EmulatedRig(n_chambers=args.chambers, seed=args.seed, boot_delay_s=args.boot_delay)
    rig.set_link_faults(
        garble_line_probability=args.garble_rate,
        drop_sample_probability=args.drop_rate,
        drop_byte_probability=args.drop_byte_rate,
        split_writes=args.split_writes,
    )
    for message_type, count in args.drop_replies:
        rig.drop_replies(message_type, count)
    return rig


def fault_schedule(args: argparse.Namespace) -> list[ScheduledFault]:
    """The timed faults the options ask for, in time order."""
    faults = [
        ScheduledFault(at_s, f"link stalled for {seconds:g} s", _stall_for(seconds))
        for seconds, at_s in args.stall
    ]
    faults += [ScheduledFault(at_s, "device reset", _reset) for at_s in args.reset_at]
    if args.unplug_at is not None:
        faults.append(ScheduledFault(args.unplug_at, "unplugged", _unplug))
        if args.replug_after is not None:
            at_s = args.unplug_at + args.replug_after
            faults.append(ScheduledFault(at_s, "plugged back in", _replug))
    for chamber, adc, at_s in args.stick_sensor:
        text = f"chamber {chamber} pressure sensor stuck at ADC {adc}"
        faults.append(ScheduledFault(at_s, text, _stick(chamber - 1, adc)))
    return sorted(faults, key=lambda fault: fault.at_s)


def serve(
    rig: EmulatedRig,
    faults: list[ScheduledFault],
    done: threading.Event,
    out: TextIO,
    log: TextIO,
) -> None:
    """Start `rig`, print its path to `out`, apply `faults` on time, stop once `done` is set."""
    with rig:
        print(rig.port, file=out, flush=True)
        started_s = time.monotonic()
        for fault in faults:
            if done.wait(max(0.0, started_s + fault.at_s - time.monotonic())):
                break
            fault.apply(rig, out)
            elapsed_s = time.monotonic() - started_s
            print(f"emulated rig at {elapsed_s:.1f} s: {fault.text}", file=log, flush=True)
        done.wait()
    print("emulated rig stopped", file=log, flush=True)


def run(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """Serve the emulator the parsed options ask for until SIGINT (Ctrl-C) or SIGTERM."""
    check_arguments(parser, args)
    done = threading.Event()
    # Before the path is printed: whoever reads it may interrupt at once.
    for signal_number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signal_number, lambda *_: done.set())
    serve(emulator_from_arguments(args), fault_schedule(args), done, sys.stdout, sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m hardware.emulator [options]``: serve until interrupted; print the path first."""
    parser = build_parser()
    return run(parser.parse_args(argv), parser)


# -- fault actions -------------------------------------------------------------------------------


def _stall_for(seconds: float) -> Callable[[EmulatedRig, TextIO], None]:
    return lambda rig, _: rig.stall(seconds)


def _reset(rig: EmulatedRig, _: TextIO) -> None:
    rig.reset()


def _unplug(rig: EmulatedRig, _: TextIO) -> None:
    rig.unplug()


def _replug(rig: EmulatedRig, out: TextIO) -> None:
    print(rig.replug(), file=out, flush=True)


def _stick(chamber: int, adc: int) -> Callable[[EmulatedRig, TextIO], None]:
    return lambda rig, _: rig.stick_pressure_sensor(chamber, adc)


# -- option types ----------------------------------------------------------------------------------


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def _seconds(text: str) -> float:
    value = _number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text} s: a time must be >= 0")
    return value


def _probability(text: str) -> float:
    value = _number(text)
    if not 0 <= value <= 1:
        raise argparse.ArgumentTypeError(f"{text}: a probability must be in [0, 1]")
    return value


def _at(text: str) -> tuple[str, float]:
    """Split "VALUE@AT" into VALUE and AT (0 when there is no @)."""
    value, _, at = text.partition("@")
    return value, _seconds(at) if at else 0.0


def _stall(text: str) -> tuple[float, float]:
    seconds_text, at_s = _at(text)
    seconds = _seconds(seconds_text)
    if seconds == 0:
        raise argparse.ArgumentTypeError(f"{text}: the stall needs a duration > 0 s")
    return seconds, at_s


def _reply_drop(text: str) -> tuple[str, int]:
    message_type, _, count_text = text.upper().partition(":")
    if message_type not in REPLY_TYPES:
        raise argparse.ArgumentTypeError(
            f"{text}: the type is one of {', '.join(REPLY_TYPES)}, e.g. ACK:2"
        )
    try:
        count = int(count_text) if count_text else 1
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text}: N must be a whole number, e.g. ACK:2") from None
    if count < 1:
        raise argparse.ArgumentTypeError(f"{text}: N must be at least 1")
    return message_type, count


def _stuck_sensor(text: str) -> tuple[int, int, float]:
    sensor, at_s = _at(text)
    chamber_text, _, adc_text = sensor.partition(":")
    try:
        chamber, adc = int(chamber_text), int(adc_text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text}: give CHAMBER:ADC[@AT], e.g. 2:0 or 2:0@5"
        ) from None
    if not 1 <= chamber <= 4:
        raise argparse.ArgumentTypeError(f"{text}: chambers are numbered 1 to 4")
    if not 0 <= adc <= MAX_ADC:
        raise argparse.ArgumentTypeError(f"{text}: the ADC reads 0 to {MAX_ADC}")
    return chamber, adc, at_s
