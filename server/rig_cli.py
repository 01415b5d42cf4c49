"""The `rig` sub-commands of `voxplore`: check the lab rig's link, or run an emulated rig.

    voxplore rig check /dev/ttyACM0 [--seconds 5]   # handshake, print live readings; no valve
    voxplore rig emulator [--chambers 3 --seed 0]   # a rig on a pty: prints its path, Ctrl-C ends
    voxplore rig emulator --garble-rate 0.02 --stall 0.5@10   # ... with faults (docs/rig.md)

`server.cli` adds them with `add_arguments`. Both run the hardware package's own tools
(`hardware.cli.rig_check`, `hardware.emulator_cli`, whose options `rig emulator` shares), which
import the driver and the emulator only when the command runs.
"""

from __future__ import annotations

import argparse
import sys

from hardware.emulator_cli import add_emulator_arguments


def add_arguments(rig_cmd: argparse.ArgumentParser) -> None:
    """The sub-commands of `rig`: `rig check` and `rig emulator`."""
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
        "emulator",
        help="serve an emulated rig on a pseudo-terminal, with fault injection; print its path, "
        "Ctrl-C ends",
        description="Serve an emulated rig on a pseudo-terminal and print its device path (a new "
        "line after each replug); Ctrl-C ends. Fault options: docs/rig.md.",
    )
    add_emulator_arguments(emulator)
    emulator.set_defaults(run=run_emulator, emulator_parser=emulator)


def check_rig(args: argparse.Namespace) -> int:
    """`rig check`: 0 if the rig answered and streamed fresh samples, else 1."""
    from hardware.cli import rig_check

    # sys.stdout now, not rig_check's default (bound when hardware.cli was imported)
    return rig_check(args.port, args.seconds, out=sys.stdout)


def run_emulator(args: argparse.Namespace) -> int:
    """`rig emulator`: serve until Ctrl-C (or SIGTERM); the pty path is the first line out."""
    from hardware.emulator_cli import run

    return run(args, args.emulator_parser)


def _positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"{text} must be a positive number of seconds")
    return value
