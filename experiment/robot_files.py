"""The robot of a run when it is a VoxCAD file: read once, fingerprinted, kept with the run, so
that `analyse` and its replays use the same robot the exploration used.

    settings = keep_robot_file(settings, run_dir)       # copies PATH.vxa to run_dir/robot.vxa
    description, digest = read_run_robot(settings.robot) # the bytes loaded are the bytes hashed
    robot = replay_robot(run, run_dir, given=None)       # the path the replays load, checked

A run on a file records, in its params, `robot` (the path it loaded: the copy in its run
directory), `robot_sha256` (the SHA-256 of the file's bytes) and `robot_source` (the path the user
gave). `replay_robot` finds a file whose bytes have that hash, or says why none will do.
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path
from typing import Any

from exploration.records import RunRecord
from exploration.robots import VOXCAD_SUFFIXES, load_robot, read_robot_file
from sim.description import RobotDescription
from sim.robots import ROBOT_NAMES

ROBOT_FILE_STEM = "robot"
"""A run directory's copy of its robot file: `robot.vxa` (or `robot.vxc`)."""

SHA256_PARAM = "robot_sha256"
SOURCE_PARAM = "robot_source"


class RobotFileChanged(ValueError):
    """No file with the bytes a run recorded can be found; the message says where it looked."""


def is_robot_file(robot: str) -> bool:
    """Whether `robot` names a VoxCAD file rather than a built-in robot."""
    return robot not in ROBOT_NAMES


def file_digest(data: bytes) -> str:
    """The SHA-256 of a robot file's bytes, as hex."""
    return hashlib.sha256(data).hexdigest()


def read_run_robot(robot: str) -> tuple[RobotDescription, str | None]:
    """The robot of a built-in name (digest None) or of a file path, with the SHA-256 of the very
    bytes that were read (`UnknownRobot` / `BadRobotFile` when it cannot be)."""
    if not is_robot_file(robot):
        return load_robot(robot), None
    path = Path(robot)
    try:
        data = path.read_bytes()
    except OSError:
        return load_robot(robot), None  # raises UnknownRobot with the reason
    return read_robot_file(data, name=path.stem), file_digest(data)


def run_robot_params(robot: str, digest: str | None) -> dict[str, Any]:
    """What a run's params say of its robot file (nothing for a built-in robot)."""
    return {} if digest is None else {SHA256_PARAM: digest}


def kept_file_path(folder: Path, robot: str) -> Path:
    """Where a run folder keeps its copy of the robot file `robot`."""
    return folder / f"{ROBOT_FILE_STEM}{Path(robot).suffix.lower()}"


def keep_robot_file(settings: Any, folder: Path) -> Any:
    """For a robot given as a file, copy it into `folder` (created) and return the settings with
    the copy as their robot; settings of a built-in robot come back unchanged.

    The copy is what the run then reads, so a later edit of the original changes nothing. The
    file is checked first (a bad file is refused before anything is written).
    """
    robot = str(settings.robot)
    if not is_robot_file(robot):
        return settings
    source = Path(robot)
    target = kept_file_path(folder, robot)
    if source.resolve() == target.resolve():
        return settings
    read_run_robot(robot)  # refused here, with its reason
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(source, target)
    return settings.replace(robot=str(target))


def copy_kept_file(robot: str, folder: Path) -> None:
    """Copy a run's robot file (when it is one) into another run folder, e.g. each seed's."""
    if is_robot_file(robot):
        target = kept_file_path(folder, robot)
        if Path(robot).resolve() != target.resolve():
            folder.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(robot, target)


def replay_robot(run: RunRecord, run_path: Path | None, given: Path | None = None) -> str:
    """The robot the replays of `run` load: a built-in name, or the path of a file whose bytes
    have the run's recorded SHA-256.

    Looked for in order: `given` (`--robot PATH`), the run directory's own copy, the path the run
    recorded. A run recorded before fingerprints (no `robot_sha256`) takes `given`, else its
    recorded path, unchecked. `RobotFileChanged` when no candidate has the recorded bytes;
    `UnknownRobot` / `BadRobotFile` when the only candidate cannot be read.
    """
    recorded = str(run.params.get("robot", "inchworm"))
    digest = run.params.get(SHA256_PARAM)
    if given is None and not is_robot_file(recorded):
        return recorded
    candidates: list[Path] = []
    if given is not None:
        candidates.append(given)
    elif run_path is not None and run_path.is_dir():
        candidates += [run_path / f"{ROBOT_FILE_STEM}{suffix}" for suffix in VOXCAD_SUFFIXES]
        candidates.append(Path(recorded))
    else:
        candidates.append(Path(recorded))
    existing = [path for path in candidates if path.is_file()]
    if digest is None:
        chosen = str(existing[0] if existing else candidates[0])
        load_robot(chosen)  # refused here, with its reason, rather than in a replay
        return chosen
    for path in existing:
        if file_digest(path.read_bytes()) == digest:
            load_robot(str(path))
            return str(path)
    looked = ", ".join(str(path) for path in candidates)
    raise RobotFileChanged(
        f"no robot file with the bytes this run used (SHA-256 {digest[:12]}…): looked at "
        f"{looked}; {'the file differs' if existing else 'none exists'}. Give the run's own file "
        "with --robot PATH (replays on another robot would not measure this run's patterns)"
    )
