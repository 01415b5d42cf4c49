"""Videos and snapshots of a session, rendered headless from its stored pose recording.

    data = session_video(storage, catalog, "3f9c0a1b2c4d", VideoRequest(from_step=1, to_step=20))
    png = session_snapshot(storage, catalog, "3f9c0a1b2c4d", step=7)

`GET /sessions/{id}/video`, `GET /sessions/{id}/snapshot.png`, the viewer's export buttons and
`voxplore render SESSION --data-dir DIR` all come here. The work is bounded: a video may have at
most `MAX_VIDEO_FRAMES` frames of at most `MAX_VIDEO_PIXELS` pixels (a 422 says the limit and
how to stay under it), and `MAX_CONCURRENT_RENDERS` renders run at once (another gets a 429), so
a request cannot hold the service's cores for long. Callers run it off the event loop (FastAPI
runs these plain `def` endpoints on its thread pool; the viewer on its own threads).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from experiment.render import RenderError, RenderSettings, select_steps, video_times_s
from experiment.run_video import VideoSource, step_motors
from experiment.video import VideoFormat, encode_png, encode_video
from exploration.look import robot_look_of
from server.catalog import RobotCatalog
from server.errors import InvalidInput, NotFound, ServiceError
from server.sessions import SessionManager
from server.storage import Storage

MAX_VIDEO_FRAMES = 1500
"""The most frames one video may have (a minute at 25 fps; ≈ 40 s of one core at 640×480)."""
MAX_VIDEO_PIXELS = 1280 * 720
"""The largest image (width × height) a video or snapshot may have."""
MAX_CONCURRENT_RENDERS = 1
DEFAULT_SPEED = RenderSettings().speed
"""Robot seconds per video second of a video asked without a speed."""

_renders = threading.BoundedSemaphore(MAX_CONCURRENT_RENDERS)


class RenderBusy(ServiceError):
    """Another render is running (429): ask again once it is done."""

    status_code = 429


@dataclass(frozen=True)
class VideoRequest:
    """Which part of a session to render, and how.

    Attributes:
        from_step, to_step: the control steps shown, both included (0: the rest pose;
            None: up to the last recorded).
        video_format: "mp4" (H.264) or "gif".
        settings: size, frames per second, robot seconds per video second.
    """

    from_step: int = 0
    to_step: int | None = None
    video_format: VideoFormat = "mp4"
    settings: RenderSettings = field(default_factory=RenderSettings)


def session_source(
    storage: Storage, catalog: RobotCatalog, session_id: str, from_step: int, to_step: int | None
) -> VideoSource:
    """The recording of steps `from_step`..`to_step` of a session; `NotFound` for no such
    session, `InvalidInput` for a session with no poses or a range it lacks."""
    record = storage.session(session_id)
    if record is None:
        raise NotFound(f"no session {session_id!r}; GET /sessions lists them")
    frames = storage.pose_frames(session_id, from_step, to_step)
    if frames is None:
        recorded = storage.pose_steps(session_id)
        if not recorded:
            raise InvalidInput(
                f"session {session_id!r} has no recorded poses ({_why_none(record.backend)})",
                ("path", "session_id"),
            )
        last = "the last" if to_step is None else str(to_step)
        raise InvalidInput(
            f"session {session_id!r} has recorded poses of steps {recorded[0]}..{recorded[-1]}, "
            f"none in {from_step}..{last}",
            ("query", "from_step"),
        )
    try:
        frames = select_steps(frames, from_step, to_step)
    except RenderError as error:
        raise InvalidInput(f"session {session_id!r}: {error}", ("query", "from_step")) from None
    robot = catalog.get(record.robot)
    steps = storage.step_arrays(session_id)
    return VideoSource(
        frames=frames,
        look=robot_look_of(robot.description, robot.model),
        step_motors=step_motors(steps.step, steps.motors),
        title=record.robot,
    )


def session_video(
    storage: Storage, catalog: RobotCatalog, session_id: str, request: VideoRequest
) -> bytes:
    """The encoded video of part of a session (see the module's limits)."""
    check_size(request.settings)
    settings = request.settings
    # First from the steps' recorded times, before any pose is read: a range of thousands of
    # steps is refused without loading its frames.
    first, last, duration_s = _range_span(storage, session_id, request.from_step, request.to_step)
    _check_frames(
        first, last, len(video_times_s(0.0, duration_s, settings.fps, settings.speed)), settings
    )
    source = session_source(storage, catalog, session_id, request.from_step, request.to_step)
    frames = source.frames
    times = video_times_s(
        float(frames.time_s[0]), float(frames.time_s[-1]), settings.fps, settings.speed
    )
    _check_frames(int(frames.step[0]), int(frames.step[-1]), times.size, settings)
    with _render_slot():
        return encode_video(source.clip(settings), request.video_format)


def _range_span(
    storage: Storage, session_id: str, from_step: int, to_step: int | None
) -> tuple[int, int, float]:
    """(first, last step, robot time they span) of a range, from the recorded steps' end
    times (the span starts at the end of the step before the first; 0 for the rest pose)."""
    steps = storage.step_arrays(session_id)
    chosen = (steps.step >= from_step) & (True if to_step is None else steps.step <= to_step)
    if not np.any(chosen):
        return from_step, from_step, 0.0
    before = steps.time_s[steps.step < from_step]
    start_s = float(before[-1]) if before.size else 0.0
    picked = steps.step[chosen]
    return int(picked[0]), int(picked[-1]), float(steps.time_s[chosen][-1]) - start_s


def _check_frames(first: int, last: int, count: int, settings: RenderSettings) -> None:
    if count > MAX_VIDEO_FRAMES:
        raise InvalidInput(
            f"steps {first}..{last} make {count} frames at {settings.fps:g} fps and speed "
            f"{settings.speed:g}, over the limit of {MAX_VIDEO_FRAMES}: give a shorter range "
            "(from_step, to_step), a higher speed or a lower fps",
            ("query", "to_step"),
        )


def session_snapshot(
    storage: Storage,
    catalog: RobotCatalog,
    session_id: str,
    step: int | None = None,
    settings: RenderSettings | None = None,
    time_s: float | None = None,
) -> bytes:
    """The PNG of a session's pose at the end of `step` (None: the last recorded), or, given
    `time_s`, at that robot time (s since the run began; the viewer's time slider)."""
    settings = settings or RenderSettings()
    check_size(settings)
    if time_s is not None:
        step = step_at_time(storage, session_id, time_s)
    elif step is None:
        recorded = storage.pose_steps(session_id)
        step = recorded[-1] if recorded else 0  # none: `session_source` says why
    source = session_source(storage, catalog, session_id, step, step)
    with _render_slot():
        if time_s is not None:
            return encode_png(source.snapshot_at(time_s, settings))
        return encode_png(source.snapshot(step, settings))


def step_at_time(storage: Storage, session_id: str, time_s: float) -> int:
    """The control step robot time `time_s` falls in: the first whose recorded end is at or
    after it (0 at or before the start; the last step past the end)."""
    steps = storage.step_arrays(session_id)
    if time_s <= 0 or steps.time_s.size == 0:
        return 0
    index = np.searchsorted(steps.time_s, time_s - 1e-9, side="left")
    return int(steps.step[min(int(index), steps.step.size - 1)])


def check_size(settings: RenderSettings) -> None:
    """`InvalidInput` for an image over `MAX_VIDEO_PIXELS`."""
    pixels = settings.width_px * settings.height_px
    if pixels > MAX_VIDEO_PIXELS:
        raise InvalidInput(
            f"{settings.width_px}×{settings.height_px} is {pixels} pixels, over the limit of "
            f"{MAX_VIDEO_PIXELS} (1280×720)",
            ("query", "width"),
        )


@contextmanager
def _render_slot() -> Iterator[None]:
    if not _renders.acquire(blocking=False):
        raise RenderBusy("another video or snapshot is being rendered; ask again when it is done")
    try:
        yield
    finally:
        _renders.release()


def _why_none(backend: str) -> str:
    if backend == "rig":
        return "a rig session records sensors and motors, not voxel poses"
    return "it has not run a step yet, or it was recorded before voxplore recorded poses"


def manager_video(
    manager: SessionManager,
    session_id: str,
    from_step: int,
    to_step: int | None,
    video_format: VideoFormat,
    speed: float,
) -> bytes:
    """`session_video` of a session of `manager`, at the default size and frame rate (the
    viewer's export button); `InvalidInput` for a speed the renderer refuses."""
    try:
        settings = RenderSettings(speed=speed)
    except RenderError as error:
        raise InvalidInput(str(error), ("query", "speed")) from None
    request = VideoRequest(from_step, to_step, video_format, settings)
    return session_video(manager.storage, manager.catalog, session_id, request)


def manager_snapshot(
    manager: SessionManager, session_id: str, step: int | None, time_s: float | None = None
) -> bytes:
    """`session_snapshot` of a session of `manager`, at the default size (the viewer's
    snapshot button)."""
    return session_snapshot(manager.storage, manager.catalog, session_id, step, None, time_s)
