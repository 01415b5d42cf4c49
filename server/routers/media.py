"""`/sessions/{id}/video` and `/sessions/{id}/snapshot.png`: a session's recording rendered
headless on the server (`server.media`: bounded, one render at a time)."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query, Response

from experiment.render import (
    MAX_FPS,
    MAX_SPEED,
    MIN_FPS,
    MIN_SPEED,
    RenderError,
    RenderSettings,
)
from server import media
from server.dependencies import Manager, errors
from server.errors import InvalidInput

router = APIRouter(prefix="/sessions", tags=["sessions"])

DEFAULTS = RenderSettings()
MEDIA_TYPES = {"mp4": "video/mp4", "gif": "image/gif"}

FromStep = Annotated[int, Query(ge=0, le=2**31, description="first control step shown (0: rest)")]
ToStep = Annotated[
    int | None, Query(ge=0, le=2**31, description="last control step shown (default: the last)")
]
Step = Annotated[
    int | None, Query(ge=0, le=2**31, description="control step (default: the last recorded)")
]
TimeS = Annotated[
    float | None,
    Query(ge=0, le=1e9, description="robot time (s since the run began); overrides step"),
]
Width = Annotated[int, Query(ge=16, le=3840, description="image width (px, even)")]
Height = Annotated[int, Query(ge=16, le=3840, description="image height (px, even)")]
Fps = Annotated[float, Query(ge=MIN_FPS, le=MAX_FPS, description="video frames per second")]
Speed = Annotated[
    float, Query(ge=MIN_SPEED, le=MAX_SPEED, description="robot seconds per video second")
]


def _settings(width: int, height: int, fps: float, speed: float) -> RenderSettings:
    try:
        return RenderSettings(width_px=width, height_px=height, fps=fps, speed=speed)
    except RenderError as error:
        raise InvalidInput(str(error), ("query", "width")) from None


@router.get(
    "/{session_id}/video",
    response_class=Response,
    responses={
        200: {"content": {"video/mp4": {}, "image/gif": {}}},
        **errors(404),
        429: {"description": "another video is being rendered: ask again when it is done"},
    },
)
def session_video(
    session_id: str,
    manager: Manager,
    from_step: FromStep = 0,
    to_step: ToStep = None,
    format: Literal["mp4", "gif"] = "mp4",
    width: Width = DEFAULTS.width_px,
    height: Height = DEFAULTS.height_px,
    fps: Fps = DEFAULTS.fps,
    speed: Speed = DEFAULTS.speed,
) -> Response:
    """A video of steps `from_step`..`to_step` of a session's pose recording, rendered on the
    server: MP4 (H.264) or GIF. At most `server.media.MAX_VIDEO_FRAMES` frames (frames =
    robot time × fps / speed + 1; a 422 says so) of at most 1280×720 pixels."""
    request = media.VideoRequest(from_step, to_step, format, _settings(width, height, fps, speed))
    data = media.session_video(manager.storage, manager.catalog, session_id, request)
    steps = f"{from_step}-{'end' if to_step is None else to_step}"
    return Response(
        data,
        media_type=MEDIA_TYPES[format],
        headers={"Content-Disposition": f'attachment; filename="{session_id}-{steps}.{format}"'},
    )


@router.get(
    "/{session_id}/snapshot.png",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}}, **errors(404)},
)
def session_snapshot(
    session_id: str,
    manager: Manager,
    step: Step = None,
    time_s: TimeS = None,
    width: Width = DEFAULTS.width_px,
    height: Height = DEFAULTS.height_px,
) -> Response:
    """A PNG of the session's pose at the end of control step `step` (default: the last
    recorded; 0: at rest), or at robot time `time_s` when given."""
    settings = _settings(width, height, DEFAULTS.fps, DEFAULTS.speed)
    data = media.session_snapshot(
        manager.storage, manager.catalog, session_id, step, settings, time_s
    )
    return Response(data, media_type="image/png")
