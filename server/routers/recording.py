"""`GET /sessions/{id}/recording`: a simulated session's recorded voxel poses, as JSON or as
the stored compact npz (`exploration.recording`)."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query, Response

from exploration.recording import ORIENTATION_ERROR, PoseFrames
from server.dependencies import Manager, errors
from server.errors import InvalidInput
from server.schemas import RecordingPublic

router = APIRouter(prefix="/sessions", tags=["sessions"])

MAX_JSON_VOXEL_POSES = 250_000
"""The most voxel poses (frames × voxels) one JSON answer holds, about 20 MB of JSON (some 85
inchworm steps); larger ranges come as `format=npz` or a page at a time."""

NPZ_MEDIA_TYPE = "application/x-npz"

FromStep = Annotated[int, Query(description="first step (0: the rest pose)")]
ToStep = Annotated[int | None, Query(description="last step, inclusive (default: the newest)")]
Format = Annotated[
    Literal["json", "npz"],
    Query(description="json, or npz: the stored int16 codes, compact (see docs/api.md)"),
]


@router.get(
    "/{session_id}/recording",
    responses={
        200: {"content": {NPZ_MEDIA_TYPE: {}}, "description": "the poses (JSON or npz)"},
        **errors(404),
        422: {"description": "a bad step range, or too many poses for JSON"},
    },
    response_model=RecordingPublic,
)
def get_recording(
    session_id: str,
    manager: Manager,
    from_step: FromStep = 0,
    to_step: ToStep = None,
    format: Format = "json",
) -> Response | RecordingPublic:
    """The voxel poses a simulated session recorded in steps `from_step`..`to_step`, ≥ 10
    frames per simulated second (none yet for a range not yet run: an empty list). A rig
    session has none (404); its sensors and motors per step are at `/steps`, as a simulated
    session's are."""
    if format == "npz":
        blob = manager.recording_blob(session_id, from_step, to_step)
        return Response(
            blob or b"",
            media_type=NPZ_MEDIA_TYPE,
            headers={"Content-Disposition": f'attachment; filename="{session_id}-poses.npz"'},
        )
    frames = manager.recording(session_id, from_step, to_step)
    return recording_public(session_id, from_step, to_step, frames)


MAX_STEPS_PAGE = 10_000
"""The largest page `GET /sessions/{id}/steps` returns."""


def steps_link(session_id: str, from_step: int, to_step: int | None) -> str | None:
    """The `/steps` page of the same steps (steps are 1-based: step k is at offset k − 1);
    None for the rest pose alone, which has no step record."""
    first = max(from_step, 1)
    if to_step is not None and to_step < first:
        return None
    count = MAX_STEPS_PAGE if to_step is None else min(to_step - first + 1, MAX_STEPS_PAGE)
    return f"/sessions/{session_id}/steps?offset={first - 1}&limit={count}"


def recording_public(
    session_id: str, from_step: int, to_step: int | None, frames: PoseFrames | None
) -> RecordingPublic:
    """The JSON answer of `get_recording`."""
    count = 0 if frames is None else frames.frame_count
    voxels = 0 if frames is None else frames.voxel_count
    if count * voxels > MAX_JSON_VOXEL_POSES:
        raise InvalidInput(
            f"steps {from_step}..{to_step if to_step is not None else 'newest'} hold "
            f"{count * voxels} voxel poses, more than {MAX_JSON_VOXEL_POSES} for JSON: ask for "
            "fewer steps (to_step) or for format=npz",
            ("query", "to_step"),
        )
    steps_url = steps_link(session_id, from_step, to_step)
    if frames is None:
        return RecordingPublic(
            session_id=session_id,
            from_step=from_step,
            to_step=to_step,
            frame_count=0,
            voxel_count=0,
            time_s=[],
            step=[],
            voxel_position_m=[],
            voxel_orientation=[],
            position_error_m=[],
            orientation_error=ORIENTATION_ERROR,
            steps_url=steps_url,
        )
    error = frames.position_error_m
    return RecordingPublic(
        session_id=session_id,
        from_step=from_step,
        to_step=to_step,
        frame_count=count,
        voxel_count=voxels,
        time_s=frames.time_s.tolist(),
        step=frames.step.tolist(),
        voxel_position_m=frames.voxel_position_m.tolist(),
        voxel_orientation=frames.voxel_orientation.tolist(),
        position_error_m=[] if error is None else error.tolist(),
        orientation_error=ORIENTATION_ERROR,
        steps_url=steps_url,
    )
