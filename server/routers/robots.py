"""`/robots`: the built-in robots and uploaded VoxCAD files."""

from __future__ import annotations

import hashlib
import re
from typing import Annotated

from fastapi import APIRouter, File, Form, UploadFile, status

from server.assembly import make_body, read_robot_file, robot_description
from server.dependencies import CHANGES, WITH_BODY, Authorised, Manager, errors
from server.errors import InvalidInput
from server.schemas import Channel, RobotPublic, RobotsPublic, SessionParameters
from sim.description import RobotDescription
from sim.robots import ROBOT_NAMES

router = APIRouter(prefix="/robots", tags=["robots"])


def robot_public(name: str, description: RobotDescription, source: str) -> RobotPublic:
    """A robot with the channel tables its body will have."""
    body = make_body(description, SessionParameters())
    body.close()
    return RobotPublic(
        name=name,
        source=source,
        voxel_count=body.model.voxel_count,
        cell_count=description.cell_count,
        sensor_channels=_channels(body.sensor_channels),
        motor_channels=_channels(body.motor_channels),
    )


def _channels(table: tuple[tuple[str, str, float, float], ...]) -> list[Channel]:
    return [Channel(name=n, unit=u, low=low, high=high) for n, u, low, high in table]


def _public(manager: Manager, name: str) -> RobotPublic:
    uploaded = None if name in ROBOT_NAMES else manager.storage.robot_file(name)
    source = "built-in" if uploaded is None else "upload"
    return robot_public(name, robot_description(name, uploaded), source)


@router.get("")
def list_robots(manager: Manager) -> RobotsPublic:
    """Every robot a session can use: the built-in ones, then the uploaded ones."""
    robots = [_public(manager, name) for name in (*ROBOT_NAMES, *manager.storage.robot_names())]
    return RobotsPublic(data=robots, count=len(robots))


@router.get("/{name}", responses=errors(404))
def get_robot(name: str, manager: Manager) -> RobotPublic:
    """One robot and its channel tables."""
    return _public(manager, name)


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    dependencies=Authorised,
    responses={**CHANGES, **WITH_BODY, **errors(501)},
)
def upload_robot(
    manager: Manager,
    file: Annotated[UploadFile, File(description="a VoxCAD .vxa or .vxc file")],
    name: Annotated[str | None, Form(max_length=100)] = None,
) -> RobotPublic:
    """Upload a VoxCAD file; sessions then use it by the returned `name`."""
    limit = manager.settings.max_upload_bytes
    data = file.file.read(limit + 1)
    if len(data) > limit:
        raise InvalidInput(
            f"the file is over {limit} bytes (VOXPLORE_MAX_UPLOAD_BYTES); upload a smaller one",
            ("body", "file"),
        )
    description = read_robot_file(data)
    stem = re.sub(r"[^A-Za-z0-9_-]+", "-", name or (file.filename or "robot").rsplit(".", 1)[0])
    robot_name = f"{stem.strip('-') or 'robot'}-{hashlib.sha256(data).hexdigest()[:8]}"
    manager.storage.add_robot(robot_name, file.filename or "upload", data)
    return robot_public(robot_name, description, "upload")
