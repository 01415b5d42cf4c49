"""`/robots`: the built-in robots and uploaded VoxCAD files (the robot catalog)."""

from __future__ import annotations

import hashlib
import re
from typing import Annotated

from fastapi import APIRouter, File, Form, UploadFile, status

from server.catalog import CatalogRobot
from server.dependencies import CHANGES, WITH_BODY, Authorised, Manager, errors
from server.errors import InvalidInput
from server.schemas import ChannelPublic, RobotPublic, RobotsPublic

router = APIRouter(prefix="/robots", tags=["robots"])


def robot_public(robot: CatalogRobot) -> RobotPublic:
    """A robot with the channel tables its body has."""
    return RobotPublic(
        name=robot.name,
        source=robot.source,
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
    """Every robot a session can use: the built-in ones, then the uploaded ones."""
    catalog = manager.catalog
    robots = [robot_public(catalog.get(name)) for name in catalog.names()]
    return RobotsPublic(data=robots, count=len(robots))


@router.get("/{name}", responses=errors(404))
def get_robot(name: str, manager: Manager) -> RobotPublic:
    """One robot and its channel tables."""
    return robot_public(manager.catalog.get(name))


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
    the file's, with the first 8 hex digits of the file's SHA-256 appended)."""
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
