"""`/robots`: the built-in robots and uploaded VoxCAD files (the robot catalog).

A stored file that cannot be used (stored by an older version, or over a limit lowered since) is
listed with `status: broken` and its problem; reading it alone or creating a session with it is a
422 naming the problem, and `DELETE /robots/{name}` removes it.
"""

from __future__ import annotations

import hashlib
import re
from typing import Annotated

from fastapi import APIRouter, File, Form, Response, UploadFile, status

from server.catalog import BrokenRobot, CatalogRobot, broken_message
from server.dependencies import CHANGES, WITH_BODY, Authorised, Manager, errors
from server.errors import InvalidInput, NotFound
from server.schemas import ChannelPublic, RobotPublic, RobotsPublic

router = APIRouter(prefix="/robots", tags=["robots"])


def robot_public(robot: CatalogRobot | BrokenRobot) -> RobotPublic:
    """A robot with the channel tables its body has, or a broken one with its problem."""
    if isinstance(robot, BrokenRobot):
        return RobotPublic(
            name=robot.name,
            source=robot.source,
            status="broken",
            problem=robot.problem,
            voxel_count=None,
            cell_count=None,
            sensor_channels=[],
            motor_channels=[],
        )
    return RobotPublic(
        name=robot.name,
        source=robot.source,
        status="ok",
        problem=None,
        voxel_count=robot.model.voxel_count,
        cell_count=robot.description.cell_count,
        sensor_channels=channels_public(robot.sensor_channels),
        motor_channels=channels_public(robot.motor_channels),
    )


def channels_public(table: tuple[tuple[str, str, float, float], ...] | list) -> list[ChannelPublic]:
    """A channel table (rows of name, unit, low, high) as the API shows it."""
    return [ChannelPublic(name=n, unit=u, low=low, high=high) for n, u, low, high in table]


@router.get("")
def list_robots(manager: Manager) -> RobotsPublic:
    """Every robot: the built-in ones, then the uploaded ones (a stored one that cannot be used
    with `status: broken` and its `problem`). Each file is read once per process."""
    robots = [robot_public(robot) for robot in manager.catalog.entries()]
    return RobotsPublic(data=robots, count=len(robots))


@router.get("/{name}", responses=errors(404))
def get_robot(name: str, manager: Manager) -> RobotPublic:
    """One robot and its channel tables; 422 naming the problem of a broken one."""
    robot = manager.catalog.entry(name)
    if isinstance(robot, BrokenRobot):
        raise InvalidInput(broken_message(robot), ("path", "name"))
    return robot_public(robot)


@router.get(
    "/{name}/file",
    responses={200: {"content": {"application/octet-stream": {}}}, **errors(404)},
    response_class=Response,
)
def download_robot(name: str, manager: Manager) -> Response:
    """The stored file of an uploaded robot, as it was uploaded (built-in robots have none)."""
    data = manager.storage.robot_file(name)
    if data is None:
        raise NotFound(
            f"no uploaded robot {name!r} (built-in robots have no file); GET /robots lists them"
        )
    return Response(
        data,
        media_type="application/octet-stream",
        headers={"Content-Disposition": f'attachment; filename="{name}"'},
    )


@router.delete(
    "/{name}",
    status_code=status.HTTP_204_NO_CONTENT,
    dependencies=Authorised,
    responses={**CHANGES, **errors(404, 409)},
)
def delete_robot(name: str, manager: Manager) -> Response:
    """Delete an uploaded robot (a broken one too); 409 for a built-in robot, or for one that a
    session not yet ended (created, queued, running, paused, interrupted) uses: stop it first."""
    manager.catalog.delete(name)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    dependencies=Authorised,
    responses={**CHANGES, **WITH_BODY},
)
def upload_robot(
    manager: Manager,
    file: Annotated[UploadFile, File(description="a VoxCAD .vxa or .vxc file")],
    name: Annotated[str | None, Form(max_length=100)] = None,
) -> RobotPublic:
    """Upload a VoxCAD file; sessions then use it by the returned `name` (the given name, or
    the file's, with the first 8 hex digits of the file's SHA-256 appended).

    422, with nothing stored, for a file that cannot be used: not a VoxCAD file, a DTD or
    entity declarations, a grid over VOXPLORE_MAX_ROBOT_VOXELS positions or more cells than
    VOXPLORE_MAX_ROBOT_CELLS, a value out of its physical range (the message names the tag and
    the range), or a stable time step under 1e-7 s."""
    limit = manager.settings.max_upload_bytes
    data = file.file.read(limit + 1)
    if len(data) > limit:
        raise InvalidInput(
            f"the file is over {limit} bytes (VOXPLORE_MAX_UPLOAD_BYTES); upload a smaller one",
            ("body", "file"),
        )
    stem = re.sub(r"[^A-Za-z0-9_-]+", "-", name or (file.filename or "robot").rsplit(".", 1)[0])
    robot_name = f"{stem.strip('-') or 'robot'}-{hashlib.sha256(data).hexdigest()[:8]}"
    return robot_public(manager.catalog.add(robot_name, file.filename or "upload", data))
