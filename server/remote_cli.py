"""The `remote` sub-command of `voxplore`: drive a service on another machine.

    export VOXPLORE_API_TOKEN=...                       # the service's token
    voxplore remote https://lab-rig.example:8000 status
    voxplore remote URL start ID | stop ID | estop | watch ID
    voxplore remote URL --ca-file lab-rig.pem status     # a self-signed service certificate

`watch` prints a progress line per frame (step, TiPI, distance travelled) and ends when the
session ends: 0 if it finished or was stopped, 1 if it failed, diverged or was interrupted.
Every error (bad URL, unreachable service, unknown id, wrong token, wrong state) is one line on
stderr and exit status 1. It goes through `server.client`, like a script would.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Sequence
from typing import TextIO

from server.client import ClientError, VoxploreClient
from server.schemas import FramePublic, SessionPublic

BAR_WIDTH = 24
ENDED_WELL = frozenset({"finished", "stopped"})


def add_arguments(remote: argparse.ArgumentParser) -> None:
    """The arguments and actions of `remote`."""
    remote.add_argument("url", help="the service, e.g. https://lab-rig.example:8000")
    remote.add_argument("--ca-file", help="PEM certificate to trust (a self-signed service)")
    remote.add_argument("--timeout", type=float, default=10.0, help="seconds per request")
    actions = remote.add_subparsers(dest="remote_command", required=True)
    actions.add_parser("status", help="the service's live sessions and the rig")
    for name, text in (
        ("start", "start a created session"),
        ("stop", "stop a session for good"),
        ("watch", "live progress of a session until it ends"),
    ):
        actions.add_parser(name, help=text).add_argument("session_id")
    actions.add_parser("estop", help="e-stop the rig: vent all, fail its session, latch")
    remote.set_defaults(run=run_remote)


def run_remote(args: argparse.Namespace, out: TextIO | None = None) -> int:
    """Run one `remote` action; 1 with a one-line message on stderr if it failed."""
    out = out or sys.stdout
    try:
        with VoxploreClient(
            args.url,
            token=os.environ.get("VOXPLORE_API_TOKEN") or None,
            timeout_s=args.timeout,
            verify=args.ca_file or True,
        ) as client:
            return ACTIONS[args.remote_command](client, args, out)
    except ClientError as error:
        print(f"voxplore remote: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


def _status(client: VoxploreClient, args: argparse.Namespace, out: TextIO) -> int:
    sessions = client.sessions(0, 100).data
    live = [s for s in sessions if s.state.value in ("queued", "running", "paused")]
    print(f"service {client.url}: {len(sessions)} recent sessions, {len(live)} live", file=out)
    for session in live:
        print(f"  {_session_line(session)}", file=out)
    rig = client.rig()
    latch = "  E-STOP LATCHED" if rig.estop_latched else ""
    driver = f", driven by {rig.session_id}" if rig.session_id else ""
    print(f"rig: {rig.state}{driver}{latch}", file=out)
    return 0


def _start(client: VoxploreClient, args: argparse.Namespace, out: TextIO) -> int:
    print(_session_line(client.start(args.session_id)), file=out)
    return 0


def _stop(client: VoxploreClient, args: argparse.Namespace, out: TextIO) -> int:
    print(_session_line(client.stop(args.session_id)), file=out)
    return 0


def _estop(client: VoxploreClient, args: argparse.Namespace, out: TextIO) -> int:
    rig = client.estop()
    print(f"rig e-stopped: {rig.state}, latched: {rig.estop_latched}", file=out)
    return 0


def _watch(client: VoxploreClient, args: argparse.Namespace, out: TextIO) -> int:
    session = client.session(args.session_id)
    total = session.parameters.steps
    first = client.steps(args.session_id, 0, 1).data
    origin = first[0].com_position_m if first else None
    on_terminal = out.isatty()
    for frame in client.stream(args.session_id):
        origin = origin or frame.com_position_m
        line = progress_line(frame, total, origin)
        if on_terminal:
            print(f"\r{line}", end="", file=out, flush=True)
        else:
            print(line, file=out, flush=True)
    if on_terminal:
        print(file=out)
    ended = client.session(args.session_id)
    print(_session_line(ended), file=out)
    return 0 if ended.state.value in ENDED_WELL else 1


def progress_line(frame: FramePublic, total: int, origin: Sequence[float | None] | None) -> str:
    """`[####....] step 3/10  TiPI 0.123  distance 1.2 mm` (distance: horizontal, from the
    first step's centre of mass; unknown on the rig)."""
    done = min(BAR_WIDTH, round(BAR_WIDTH * frame.step / max(total, 1)))
    tipi = frame.stats.get("tipi")
    tipi_text = f"{tipi:.3f}" if tipi is not None else "—"
    return (
        f"[{'#' * done}{'.' * (BAR_WIDTH - done)}] step {frame.step}/{total}  "
        f"TiPI {tipi_text}  distance {_distance_text(frame.com_position_m, origin)}"
    )


def _distance_text(now: Sequence[float | None], origin: Sequence[float | None] | None) -> str:
    if origin is None or len(now) < 2 or len(origin) < 2:
        return "—"
    x, y, x0, y0 = now[0], now[1], origin[0], origin[1]
    if x is None or y is None or x0 is None or y0 is None:
        return "—"
    return f"{math.hypot(x - x0, y - y0) * 1000:.1f} mm"


def _session_line(session: SessionPublic) -> str:
    message = f" ({session.message})" if session.message else ""
    return (
        f"session {session.id} ({session.backend}, {session.robot}): {session.state.value}, "
        f"{session.steps_done}/{session.parameters.steps} steps{message}"
    )


ACTIONS = {
    "status": _status,
    "start": _start,
    "stop": _stop,
    "estop": _estop,
    "watch": _watch,
}
