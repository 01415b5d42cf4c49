"""The robot catalog: every robot a session can use, each parsed and built once.

    catalog = RobotCatalog(storage, max_voxels=20_000, max_cells=64)
    robot = catalog.get("inchworm")        # or an uploaded robot's name; `NotFound` otherwise
    robot.description, robot.model, robot.sensor_channels
    catalog.add("my-robot", "walker.vxa", data)   # validated and built before it is stored
    catalog.entries()                      # every robot, a stored one that fails as BrokenRobot
    catalog.delete("my-robot")             # not a built-in one, nor one a session may still use

Built-in robots are cached by name, uploaded ones by the SHA-256 of their file, so a robot is read
and its model built once per process, whoever asks (sessions, workers, `GET /robots`, the viewer).
A stored file that cannot be used (stored by an older version, or over a limit lowered since) is
cached as its problem: it is listed as broken, and using it is a 422 naming the problem.
"""

from __future__ import annotations

import hashlib
import re
import threading
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Literal

from exploration.body import Channel
from exploration.builder import sim_body
from exploration.errors import BadRobotFile
from exploration.parameters import ExplorationParameters
from exploration.robots import read_robot_file
from server.errors import InvalidInput, NotFound, WrongState
from server.settings import Settings
from server.states import TERMINAL, SessionState
from server.storage import Storage
from sim.description import RobotDescription
from sim.model import VoxelModel
from sim.robots import ROBOT_NAMES, load_robot, robot_file

VOXCAD_FILE_ENCODING = "iso-8859-1"  # VoxCAD's files, and the packaged ones, are Latin-1

RobotSource = Literal["built-in", "upload"]

MIN_TIME_STEP_S = 1e-7
"""The shortest stable time step (s) a robot may have: below it, one 2 s control step would
take over 2·10⁷ substeps (stiff, light materials on small voxels)."""

DEFAULT_MAX_VOXELS: int = Settings.model_fields["max_robot_voxels"].default
DEFAULT_MAX_CELLS: int = Settings.model_fields["max_robot_cells"].default

UNENDED = frozenset(SessionState) - TERMINAL
"""States of a session that may still run (and so still needs its robot)."""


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
        warnings: what its file holds that voxplore changes, ignores or does not simulate
            (`sim.voxcad.VoxcadWarning` messages, in the order found); none for built-in ones.
    """

    name: str
    source: RobotSource
    description: RobotDescription
    model: VoxelModel
    sensor_channels: tuple[Channel, ...]
    motor_channels: tuple[Channel, ...]
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class BrokenRobot:
    """A stored robot that cannot be used, and why.

    Attributes:
        name: its name in the API.
        problem: what is wrong with its file (the message an upload of it would get now).
    """

    name: str
    problem: str
    source: RobotSource = "upload"


@dataclass(frozen=True)
class StoredUpload:
    """An uploaded robot as stored, and how its name came from the one asked for.

    Attributes:
        robot: the robot, under its final name.
        requested_name: the name given, or else the file's name stem.
        naming: one sentence saying what the final name is and why.
    """

    robot: CatalogRobot
    requested_name: str
    naming: str


def upload_name(requested: str | None, filename: str | None, data: bytes) -> tuple[str, str, str]:
    """The name an upload is stored under, the name asked for, and a sentence on how one came
    from the other.

    Always the requested name (else the file's stem), cut to letters, digits, `_` and `-`, plus
    `-` and the first 8 hex digits of the file's SHA-256: a name then always means the same
    bytes, so a recorded session's robot never comes to mean another robot, and the same name
    given to two different files (or a built-in robot's name) cannot collide.
    """
    asked = requested or (filename or "robot").rsplit(".", 1)[0]
    stem = re.sub(r"[^A-Za-z0-9_-]+", "-", asked).strip("-") or "robot"
    digest = hashlib.sha256(data).hexdigest()[:8]
    name = f"{stem}-{digest}"
    naming = (
        f"stored as {name!r}: the name {asked!r}"
        + ("" if stem == asked else f" (as {stem!r})")
        + f" plus the first 8 hex digits of the file's SHA-256 ({digest}), so that a robot "
        "name always means the same file"
    )
    return name, asked, naming


def check_upload_size(size_bytes: int, limit_bytes: int) -> None:
    """`InvalidInput` (422) for a robot file over the service's upload limit."""
    if size_bytes > limit_bytes:
        raise InvalidInput(
            f"the file is over {limit_bytes} bytes (VOXPLORE_MAX_UPLOAD_BYTES); upload a "
            "smaller one",
            ("body", "file"),
        )


class RobotCatalog:
    """The built-in robots and the uploaded ones of a storage; safe to use from any thread.

    Args:
        storage: where uploaded robots are kept.
        max_voxels: the largest grid (positions) an uploaded file may declare.
        max_cells: the most actuated cells an uploaded robot may have (None: no limit).
        Both default to the service's settings' defaults.
    """

    def __init__(
        self,
        storage: Storage,
        max_voxels: int = DEFAULT_MAX_VOXELS,
        max_cells: int | None = DEFAULT_MAX_CELLS,
    ) -> None:
        self._storage = storage
        self._max_voxels = max_voxels
        self._max_cells = max_cells
        self._lock = threading.Lock()
        self._built: dict[str, CatalogRobot | str] = {}  # content key → robot, or its problem

    def names(self) -> list[str]:
        """Every robot's name: the built-in ones, then the uploaded ones, oldest first."""
        return [*ROBOT_NAMES, *self._storage.robot_names()]

    def has(self, name: str) -> bool:
        """Whether a robot of this name exists (usable or not)."""
        return name in ROBOT_NAMES or self._storage.robot_file(name) is not None

    def entries(self) -> list[CatalogRobot | BrokenRobot]:
        """Every robot, in the order of `names`; one deleted meanwhile is left out."""
        found = []
        for name in self.names():
            try:
                found.append(self.entry(name))
            except NotFound:
                continue
        return found

    def entry(self, name: str) -> CatalogRobot | BrokenRobot:
        """The robot of this name, `BrokenRobot` when its stored file cannot be used, or
        `NotFound`."""
        if name in ROBOT_NAMES:
            built_in = self._cached(name, name, lambda: (load_robot(name), ()), "built-in")
            if isinstance(built_in, str):  # never: the tests build every built-in robot
                raise RuntimeError(f"built-in robot {name!r} cannot be used: {built_in}")
            return built_in
        data = self._storage.robot_file(name)
        if data is None:
            raise NotFound(
                f"unknown robot {name!r}; the built-in robots are {', '.join(ROBOT_NAMES)}, "
                "and uploaded ones are listed by GET /robots"
            )
        known = self._cached(_content_key(data), name, lambda: self._read(data), "upload")
        return BrokenRobot(name, known) if isinstance(known, str) else known

    def get(self, name: str) -> CatalogRobot:
        """The usable robot of this name; `NotFound`, or `InvalidInput` (422) naming the problem
        of a stored robot that cannot be used."""
        found = self.entry(name)
        if isinstance(found, BrokenRobot):
            raise InvalidInput(broken_message(found), ("body", "robot"))
        return found

    def add(self, name: str, filename: str, data: bytes) -> CatalogRobot:
        """Read and build an uploaded robot, then store it under `name`; `BadRobotFile` (and
        nothing stored) when it cannot be used."""
        key = _content_key(data)
        with self._lock:
            known = self._built.get(key)
        if not isinstance(known, CatalogRobot):  # new, or stored broken: read it anew
            try:
                robot = _built(name, *self._read(data), "upload")
            except BadRobotFile:
                raise
            except (ValueError, ArithmeticError) as error:  # the model of a hostile file
                raise BadRobotFile(f"cannot build the robot: {error}") from None
            with self._lock:
                self._built[key] = robot
            known = robot
        self._storage.add_robot(name, filename, data)
        return _renamed(known, name, "upload")

    def upload(self, data: bytes, filename: str | None, name: str | None = None) -> StoredUpload:
        """Store an uploaded file under `upload_name`'s name (`add`): what `POST /robots` and
        the viewer's upload button both do; `BadRobotFile` (and nothing stored) when it cannot
        be used."""
        final, requested, naming = upload_name(name, filename, data)
        robot = self.add(final, filename or "upload", data)
        return StoredUpload(robot, requested, naming)

    def file(self, name: str) -> bytes:
        """The VoxCAD file of a robot: a built-in one's packaged `.vxa`, an uploaded one's bytes
        as uploaded (a broken one's too); `NotFound` for an unknown name."""
        if name in ROBOT_NAMES:
            return robot_file(name).encode(VOXCAD_FILE_ENCODING)
        data = self._storage.robot_file(name)
        if data is None:
            raise NotFound(f"unknown robot {name!r}; GET /robots lists the robots")
        return data

    def delete(self, name: str) -> None:
        """Remove an uploaded robot: `WrongState` (409) for a built-in one or one that a
        session not yet ended uses, `NotFound` for an unknown one."""
        if name in ROBOT_NAMES:
            raise WrongState(
                f"{name!r} is a built-in robot and cannot be deleted; only uploaded robots can"
            )
        data = self._storage.robot_file(name)
        if data is None:
            raise NotFound(f"no uploaded robot {name!r}; GET /robots lists the robots")
        users = [
            session_id
            for session_id in self._storage.session_ids_in(UNENDED)
            if (record := self._storage.session(session_id)) is not None and record.robot == name
        ]
        if users:
            shown = ", ".join(users[:5]) + (f" and {len(users) - 5} more" if len(users) > 5 else "")
            raise WrongState(
                f"robot {name!r} is used by session {shown}, which may still run; stop it "
                "(POST /sessions/{id}/stop), then delete the robot"
            )
        self._storage.delete_robot(name)
        with self._lock:
            self._built.pop(_content_key(data), None)

    def _read(self, data: bytes) -> tuple[RobotDescription, tuple[str, ...]]:
        found: list[str] = []
        description = read_robot_file(
            data, max_voxels=self._max_voxels, max_cells=self._max_cells, warnings=found
        )
        return description, tuple(found)

    def _cached(
        self,
        key: str,
        name: str,
        read: Callable[[], tuple[RobotDescription, tuple[str, ...]]],
        source: RobotSource,
    ) -> CatalogRobot | str:
        """The robot of `key`, read and built on first use; a stored file's problem instead
        when it cannot be used (cached too, so a broken file is read once per process)."""
        with self._lock:
            known = self._built.get(key)
        if known is None:
            try:
                known = _built(name, *read(), source)
            except BadRobotFile as error:
                known = str(error)
            except (ValueError, ArithmeticError) as error:
                known = f"cannot build the robot: {error}"
            with self._lock:
                known = self._built.setdefault(key, known)
        return known if isinstance(known, str) else _renamed(known, name, source)


def broken_message(robot: BrokenRobot) -> str:
    """What using a broken robot answers: its problem, and what to do."""
    return (
        f"robot {robot.name!r} is stored but cannot be used: {robot.problem}; DELETE "
        f"/robots/{robot.name} removes it, then upload a fixed file"
    )


def _content_key(data: bytes) -> str:
    return "sha256:" + hashlib.sha256(data).hexdigest()


def _built(
    name: str, description: RobotDescription, warnings: tuple[str, ...], source: RobotSource
) -> CatalogRobot:
    body, _ = sim_body(description, ExplorationParameters())
    body.close()
    time_step_s = body.model.dt_s
    if not time_step_s >= MIN_TIME_STEP_S:  # also NaN
        raise BadRobotFile(
            f"the robot's stable time step is {time_step_s:.3g} s (DtFrac × the stability "
            f"step), under the limit of {MIN_TIME_STEP_S:g} s: one 2 s control step would take "
            f"over {2.0 / MIN_TIME_STEP_S:.0e} substeps. The step grows with the voxel size "
            "(Lattice_Dim), with √(Density/Elastic_Mod) and with DtFrac: use larger voxels, "
            "softer or denser materials, or a larger DtFrac (up to 1)"
        )
    return CatalogRobot(
        name,
        source,
        description,
        body.model,
        body.sensor_channels,
        body.motor_channels,
        warnings,
    )


def _renamed(robot: CatalogRobot, name: str, source: RobotSource) -> CatalogRobot:
    """The same robot under another name (the same file uploaded twice)."""
    if robot.name == name:
        return robot
    return replace(robot, name=name, source=source)
