"""The robot catalog: every robot a session can use, each parsed and built once.

    catalog = RobotCatalog(storage)
    robot = catalog.get("inchworm")        # or an uploaded robot's name; `NotFound` otherwise
    robot.description, robot.model, robot.sensor_channels
    catalog.add("my-robot", "walker.vxa", data)   # validated and built before it is stored

Built-in robots are cached by name, uploaded ones by the SHA-256 of their file, so a robot is read
and its model built once per process, whoever asks (sessions, workers, `GET /robots`, the viewer).
"""

from __future__ import annotations

import hashlib
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

from exploration.body import Channel
from exploration.builder import sim_body
from exploration.parameters import ExplorationParameters
from exploration.robots import read_robot_file
from server.errors import NotFound
from server.storage import Storage
from sim.description import RobotDescription
from sim.model import VoxelModel
from sim.robots import ROBOT_NAMES, load_robot

RobotSource = Literal["built-in", "upload"]


@dataclass(frozen=True, eq=False)
class CatalogRobot:
    """A robot as sessions use it.

    Attributes:
        name: its name in the API.
        source: built in, or uploaded.
        description: what the robot is (materials, voxels, cells).
        model: its physics model (voxel order of the frames, lattice pitch, cells).
        sensor_channels: the sensor table a simulated body of it has.
        motor_channels: its motor table (one per actuated cell).
    """

    name: str
    source: RobotSource
    description: RobotDescription
    model: VoxelModel
    sensor_channels: tuple[Channel, ...]
    motor_channels: tuple[Channel, ...]


class RobotCatalog:
    """The built-in robots and the uploaded ones of a storage; safe to use from any thread."""

    def __init__(self, storage: Storage) -> None:
        self._storage = storage
        self._lock = threading.Lock()
        self._built: dict[str, CatalogRobot] = {}

    def names(self) -> list[str]:
        """Every robot's name: the built-in ones, then the uploaded ones, oldest first."""
        return [*ROBOT_NAMES, *self._storage.robot_names()]

    def has(self, name: str) -> bool:
        """Whether a robot of this name exists."""
        return name in ROBOT_NAMES or self._storage.robot_file(name) is not None

    def get(self, name: str) -> CatalogRobot:
        """The robot of this name, or `NotFound`."""
        if name in ROBOT_NAMES:
            return self._cached(name, name, lambda: load_robot(name), "built-in")
        data = self._storage.robot_file(name)
        if data is None:
            raise NotFound(
                f"unknown robot {name!r}; the built-in robots are {', '.join(ROBOT_NAMES)}, "
                "and uploaded ones are listed by GET /robots"
            )
        return self._cached(_content_key(data), name, lambda: read_robot_file(data), "upload")

    def add(self, name: str, filename: str, data: bytes) -> CatalogRobot:
        """Read and build an uploaded robot, then store it under `name`."""
        robot = self._cached(_content_key(data), name, lambda: read_robot_file(data), "upload")
        self._storage.add_robot(name, filename, data)
        return robot

    def _cached(
        self, key: str, name: str, read: Callable[[], RobotDescription], source: RobotSource
    ) -> CatalogRobot:
        with self._lock:
            known = self._built.get(key)
        if known is None:
            known = _built(name, read(), source)
            with self._lock:
                known = self._built.setdefault(key, known)
        if known.name != name:  # the same file uploaded under another name
            known = CatalogRobot(name, source, *_parts(known))
        return known


def _content_key(data: bytes) -> str:
    return "sha256:" + hashlib.sha256(data).hexdigest()


def _built(name: str, description: RobotDescription, source: RobotSource) -> CatalogRobot:
    body, _ = sim_body(description, ExplorationParameters())
    body.close()
    return CatalogRobot(
        name, source, description, body.model, body.sensor_channels, body.motor_channels
    )


def _parts(
    robot: CatalogRobot,
) -> tuple[RobotDescription, VoxelModel, tuple[Channel, ...], tuple[Channel, ...]]:
    return robot.description, robot.model, robot.sensor_channels, robot.motor_channels
