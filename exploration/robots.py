"""Robots by what a user types: a built-in name ("inchworm") or a VoxCAD file, as a path or as
the bytes of an upload.

    description = load_robot("inchworm")            # or "path/to/robot.vxa"
    description = read_robot_file(uploaded_bytes)
"""

from __future__ import annotations

from pathlib import Path

from exploration.errors import BadRobotFile, UnknownRobot
from sim.description import RobotDescription
from sim.robots import ROBOT_NAMES
from sim.robots import load_robot as load_built_in
from sim.voxcad import load_robot_file

VOXCAD_SUFFIXES = (".vxa", ".vxc")


def read_robot_file(data: bytes, name: str | None = None) -> RobotDescription:
    """A robot from the bytes of a VoxCAD .vxa/.vxc file, with cells for a controller to drive."""
    try:
        description = load_robot_file(data, name=name)
    # RobotFileError and DescriptionError are ValueErrors; a hostile file may raise others.
    except (ValueError, SyntaxError, ArithmeticError) as error:
        raise BadRobotFile(f"cannot read the robot file: {error}") from None
    if description.cell_count == 0:
        raise BadRobotFile(
            "the robot has no actuated cells for a controller to drive; give it voxplore's "
            "<CellId> layer or a material with CTE ≠ 0"
        )
    return description


def load_robot(robot: str) -> RobotDescription:
    """A built-in robot by name, or a VoxCAD file by path."""
    if robot in ROBOT_NAMES:
        return load_built_in(robot)
    path = Path(robot)
    if path.suffix.lower() in VOXCAD_SUFFIXES:
        try:
            data = path.read_bytes()
        except OSError as error:
            raise UnknownRobot(f"cannot read the robot file {robot}: {error.strerror}") from None
        return read_robot_file(data, name=path.stem)
    raise UnknownRobot(
        f"unknown robot {robot!r}; the built-in robots are {', '.join(ROBOT_NAMES)}, or give "
        "the path of a VoxCAD .vxa/.vxc file"
    )
