"""`/robots`: the built-in robots and uploaded VoxCAD files (the robot catalog).

A stored file that cannot be used (stored by an older version, or over a limit lowered since) is
listed with `status: broken` and its problem; reading it alone or creating a session with it is a
422 naming the problem, and `DELETE /robots/{name}` removes it.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, File, Form, Response, UploadFile, status

from server.catalog import (
    VOXCAD_FILE_ENCODING,
    BrokenRobot,
    CatalogRobot,
    broken_message,
    check_upload_size,
)
from server.dependencies import CHANGES, WITH_BODY, Authorised, Manager, errors
from server.errors import InvalidInput
from server.schemas import ChannelPublic, RobotPublic, RobotsPublic, RobotUploaded
from sim.voxcad import dump_vxa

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
        warnings=list(robot.warnings),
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


VXA_SUFFIX = ".vxa"


@router.get(
    "/{name}.vxa",
    responses={200: {"content": {"application/octet-stream": {}}}, **errors(404)},
    response_class=Response,
)
def download_robot_vxa(name: str, manager: Manager) -> Response:
    """Any robot, built-in or uploaded, as a VoxCAD `.vxa` file, to open in VoxCAD or to give
    `voxplore explore --robot`: a built-in robot's packaged file, an uploaded `.vxa` as
    uploaded; an uploaded `.vxc` (no simulation settings) written as a `.vxa` of the robot as
    voxplore reads it. Declared before `/{name}`, which would take `inchworm.vxa` as a name."""
    data = manager.catalog.file(name)
    if not _is_vxa(data):
        robot = manager.catalog.get(name)  # 422 for a broken one: nothing to convert
        data = dump_vxa(robot.description).encode(VOXCAD_FILE_ENCODING, "xmlcharrefreplace")
    return _attachment(data, f"{name}{VXA_SUFFIX}")


def _is_vxa(data: bytes) -> bool:
    """Whether a stored file's root element is <VXA> (else <VXC>, or not VoxCAD at all)."""
    start = data.find(b"<V")
    return start >= 0 and data[start : start + 4] == b"<VXA"


def _attachment(data: bytes, filename: str) -> Response:
    return Response(
        data,
        media_type="application/octet-stream",
        headers={"Content-Disposition": f'attachment; filename="{filename}"'},
    )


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
    """The VoxCAD file of a robot: an uploaded one's as it was uploaded, a built-in one's
    packaged `.vxa` (`GET /robots/{name}.vxa` always gives a `.vxa`)."""
    return _attachment(manager.catalog.file(name), name)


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
) -> RobotUploaded:
    """Upload a VoxCAD file; sessions then use it by the returned `name`: the given name, or
    the file's, with the first 8 hex digits of the file's SHA-256 appended, so a name always
    means the same file (`naming` says so, `requested_name` is the name asked for). `warnings`
    lists what the file holds that voxplore changes, ignores or does not simulate.

    422, with nothing stored, for a file that cannot be used: not a VoxCAD file, a DTD or
    entity declarations, a grid over VOXPLORE_MAX_ROBOT_VOXELS positions or more cells than
    VOXPLORE_MAX_ROBOT_CELLS, a value out of its physical range (the message names the tag and
    the range), or a stable time step under 1e-7 s."""
    limit = manager.settings.max_upload_bytes
    data = file.file.read(limit + 1)
    check_upload_size(len(data), limit)
    stored = manager.catalog.upload(data, file.filename, name)
    return RobotUploaded(
        **robot_public(stored.robot).model_dump(),
        requested_name=stored.requested_name,
        naming=stored.naming,
    )
