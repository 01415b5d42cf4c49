"""The `rig` sub-commands of `voxplore`: check the lab rig's link, or run an emulated rig.

    voxplore rig check /dev/ttyACM0 [--seconds 5]   # handshake, print live readings; no valve
    voxplore rig emulator [--chambers 3 --seed 0]   # a rig on a pty: prints its path, Ctrl-C ends

`server.cli` registers them with `add_commands`. Both run the hardware package's own tools
(`hardware.cli.rig_check`, `hardware.emulator.main`), imported only when the command runs.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any


def add_commands(commands: Any) -> None:
    """Register `rig check` and `rig emulator` on an argparse sub-parsers object."""
    rig_cmd = commands.add_parser("rig", help="the lab rig: check its link, or emulate one")
    rig_commands = rig_cmd.add_subparsers(dest="rig_command", required=True)
    check = rig_commands.add_parser(
        "check", help="handshake with the rig and print live sensor values (drives no valve)"
    )
    check.add_argument("port", help="serial device, e.g. /dev/ttyACM0 or an emulator's pty")
    check.add_argument(
        "--seconds", type=_positive_seconds, default=5.0, help="how long to print readings"
    )
    check.set_defaults(run=check_rig)
    emulator = rig_commands.add_parser(
        "emulator", help="serve an emulated rig on a pseudo-terminal; print its path, Ctrl-C ends"
    )
    emulator.add_argument("--chambers", type=int, choices=range(1, 5), default=3)
    emulator.add_argument("--seed", type=int, default=0)
    emulator.add_argument(
        "--boot-delay", type=float, default=0.0, help="seconds of bootloader after each reset"
    )
    emulator.set_defaults(run=run_emulator)


def check_rig(args: argparse.Namespace) -> int:
    """`rig check`: 0 if the rig answered and streamed fresh samples, else 1."""
    from hardware.cli import rig_check

    # sys.stdout now, not rig_check's default (bound when hardware.cli was imported)
    return rig_check(args.port, args.seconds, out=sys.stdout)


def run_emulator(args: argparse.Namespace) -> int:
    """`rig emulator`: serve until Ctrl-C (or SIGTERM); the pty path is the first line out."""
    from hardware.emulator import main

    options = {"--chambers": args.chambers, "--seed": args.seed, "--boot-delay": args.boot_delay}
    return main([part for option, value in options.items() for part in (option, str(value))])


def _positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"{text} must be a positive number of seconds")
    return value
