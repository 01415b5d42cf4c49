"""The `render` sub-command of `voxplore`: a video (MP4 or GIF) of a recorded run or session.

    voxplore render runs/inchworm-seed1 --out crawl.mp4 [--from-step 5 --to-step 20]
    voxplore render 3f9c0a1b2c4d --out crawl.gif                 # a session of VOXPLORE_DATA_DIR
    voxplore render 3f9c0a1b2c4d --data-dir data --out crawl.mp4 # ... of that data folder
    voxplore render 3f9c0a1b2c4d --service http://lab:8000 --out crawl.mp4   # rendered there

SOURCE is a run directory written by `voxplore explore`, else the id of a session: in the data
folder of `--data-dir` (default: the service's, `VOXPLORE_DATA_DIR` or `data`), or with
`--service URL` on that running service, which renders it (`GET /sessions/{id}/video`, token
from `$VOXPLORE_API_TOKEN`; its limits apply). `--fps` video frames per second, `--speed` robot
seconds per video second, `--size WxH` (even). Bad input is one line on stderr and exit status 1.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING
from urllib.parse import quote

import httpx
from pydantic import ValidationError

from experiment.render import RenderError, RenderSettings
from experiment.runs import RunDirError
from exploration.errors import ExplorationError, validation_message
from server.errors import ServiceError
from server.settings import Settings

if TYPE_CHECKING:
    from experiment.run_video import VideoSource

DEFAULTS = RenderSettings()
TOKEN_VARIABLE = "VOXPLORE_API_TOKEN"
SERVICE_TIMEOUT_S = 600.0
"""How long the service may take to render and send a video (s)."""
PROGRESS_WIDTH = 30


def add_arguments(render: argparse.ArgumentParser) -> None:
    """The arguments of `render`."""
    render.add_argument(
        "source", help="a run directory of `voxplore explore`, or a session id (see --data-dir)"
    )
    render.add_argument("--out", type=Path, required=True, help="the video file: .mp4 or .gif")
    render.add_argument("--from-step", type=int, default=0, help="first step shown (0: at rest)")
    render.add_argument("--to-step", type=int, help="last step shown (default: the last)")
    render.add_argument(
        "--fps",
        type=float,
        default=DEFAULTS.fps,
        help=f"frames per second (default {DEFAULTS.fps:g})",
    )
    render.add_argument(
        "--speed",
        type=float,
        default=DEFAULTS.speed,
        help=f"robot seconds per video second (default {DEFAULTS.speed:g})",
    )
    render.add_argument(
        "--size",
        type=image_size,
        default=(DEFAULTS.width_px, DEFAULTS.height_px),
        metavar="WxH",
        help=f"image size in pixels, even (default {DEFAULTS.width_px}x{DEFAULTS.height_px})",
    )
    where = render.add_mutually_exclusive_group()
    where.add_argument("--data-dir", type=Path, help="the service's data folder holding SOURCE")
    where.add_argument("--service", metavar="URL", help="render session SOURCE on that service")
    render.set_defaults(run=render_command)


def image_size(text: str) -> tuple[int, int]:
    """`--size WxH` as (width, height) in pixels."""
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--size {text!r}: give WIDTHxHEIGHT, e.g. 640x480"
        ) from None
    return width, height


def render_command(args: argparse.Namespace) -> int:
    """Render the video; 1 with a one-line message on stderr when it cannot be made."""
    # Imported here, not at the top: `voxplore`'s other commands need no video library.
    from experiment.video import video_format_of, write_video

    try:
        if not all(math.isfinite(v) for v in (args.fps, args.speed)):
            raise RenderError("--fps and --speed must be finite numbers")
        settings = RenderSettings(args.size[0], args.size[1], args.fps, args.speed)
        video_format = video_format_of(args.out)
        if args.from_step < 0 or (args.to_step is not None and args.to_step < args.from_step):
            raise RenderError(
                f"bad step range --from-step {args.from_step} --to-step {args.to_step}: "
                "give 0 ≤ from-step ≤ to-step"
            )
        started = time.perf_counter()
        if args.service is not None:
            data = service_video(args.service, args, video_format, settings)
            args.out.write_bytes(data)
            print(f"wrote {args.out} ({len(data)} bytes, rendered by {args.service})")
            return 0
        source = _local_source(args)
        clip = source.clip(settings)
        partial = args.out.with_name(f"{args.out.name}.part")  # no half-written video left
        try:
            count = write_video(clip, partial, video_format, progress=ProgressBar())
            partial.replace(args.out)
        finally:
            partial.unlink(missing_ok=True)
        wall = time.perf_counter() - started
        steps = f"{int(source.frames.step[0])}..{int(source.frames.step[-1])}"
        print(
            f"wrote {args.out} ({count} frames, {settings.width_px}x{settings.height_px}, "
            f"{count / settings.fps:.1f} s at {settings.fps:g} fps, steps {steps}) in {wall:.1f} s"
        )
        return 0
    except ValidationError as error:  # the VOXPLORE_* settings of the default data folder
        print(f"voxplore render: invalid settings: {validation_message(error)}", file=sys.stderr)
        return 1
    except (RenderError, RunDirError, ServiceError, ExplorationError, OSError) as error:
        message = error.message if isinstance(error, ServiceError) else str(error)
        print(f"voxplore render: {message}", file=sys.stderr)
        return 1


def _local_source(args: argparse.Namespace) -> VideoSource:
    """A run directory, else a session of the data folder."""
    from experiment.run_video import run_video_source
    from server.catalog import RobotCatalog
    from server.media import session_source
    from server.storage import Storage

    path = Path(args.source)
    if args.data_dir is None and path.is_dir():
        return run_video_source(path, args.from_step, args.to_step)
    data_dir = args.data_dir if args.data_dir is not None else Settings().data_dir
    database = Settings(data_dir=data_dir).database_path
    if not database.is_file():
        raise RenderError(
            f"no run directory {args.source} and no voxplore data in {data_dir} (no "
            f"{database.name}): give a run directory of `voxplore explore`, or a session id with "
            "--data-dir DIR (the service's VOXPLORE_DATA_DIR) or --service URL"
        )
    storage = Storage(database)
    try:
        catalog = RobotCatalog(storage)
        return session_source(storage, catalog, args.source, args.from_step, args.to_step)
    finally:
        storage.close()


def service_video(
    service_url: str, args: argparse.Namespace, video_format: str, settings: RenderSettings
) -> bytes:
    """The video of session `args.source` rendered by the service at `service_url`."""
    url = f"{service_url.rstrip('/')}/sessions/{quote(args.source, safe='')}/video"
    query: dict[str, str | int | float] = {
        "from_step": args.from_step,
        "format": video_format,
        "fps": settings.fps,
        "speed": settings.speed,
        "width": settings.width_px,
        "height": settings.height_px,
    }
    if args.to_step is not None:
        query["to_step"] = args.to_step
    token = os.environ.get(TOKEN_VARIABLE)
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    try:
        response = httpx.get(url, params=query, headers=headers, timeout=SERVICE_TIMEOUT_S)
    except httpx.InvalidURL as error:
        raise RenderError(f"--service {service_url!r} is not a URL: {error}") from None
    except httpx.HTTPError as error:
        raise RenderError(
            f"cannot reach the service at {service_url} ({type(error).__name__}: {error}); "
            "is `voxplore serve` running there?"
        ) from None
    if response.status_code != httpx.codes.OK:
        raise RenderError(f"the service at {service_url} answered {response.status_code}: "
                          f"{_detail(response)}")  # fmt: skip
    return response.content


def _detail(response: httpx.Response) -> str:
    """The message of an error answer of the service."""
    try:
        detail = response.json().get("detail")
    except ValueError:
        return response.text[:200]
    if isinstance(detail, list):
        return "; ".join(str(item.get("msg", item)) for item in detail)
    return str(detail)


class ProgressBar:
    """A one-line progress bar of the frames rendered, on stderr."""

    def __init__(self) -> None:
        self.started = time.perf_counter()
        self._filled = -1

    def __call__(self, done: int, total: int) -> None:
        filled = round(PROGRESS_WIDTH * done / max(total, 1))
        if filled == self._filled and done != total:
            return  # a line per tick of the bar, not per frame
        self._filled = filled
        wall = time.perf_counter() - self.started
        line = (
            f"\r[{'#' * filled}{'.' * (PROGRESS_WIDTH - filled)}] frame {done}/{total}"
            f"  {done / max(wall, 1e-9):5.1f} frames/s"
        )
        print(line, end="\n" if done == total else "", file=sys.stderr, flush=True)
