"""Robots by what a user types: a built-in name ("inchworm") or a VoxCAD file, as a path or as
the bytes of an upload.

    description = load_robot("inchworm")            # or "path/to/robot.vxa"
    description = read_robot_file(uploaded_bytes, max_voxels=20_000, max_cells=64)
"""

from __future__ import annotations

import warnings as _warnings
from pathlib import Path

from exploration.errors import BadRobotFile, UnknownRobot
from sim.description import RobotDescription
from sim.robots import ROBOT_NAMES
from sim.robots import load_robot as load_built_in
from sim.voxcad import VoxcadWarning, collected_warnings, load_robot_file
from sim.voxcad.format import MAX_GRID_POSITIONS

VOXCAD_SUFFIXES = (".vxa", ".vxc")


def read_robot_file(
    data: bytes,
    name: str | None = None,
    *,
    max_voxels: int = MAX_GRID_POSITIONS,
    max_cells: int | None = None,
    warnings: list[str] | None = None,
) -> RobotDescription:
    """A robot from the bytes of a VoxCAD .vxa/.vxc file, with cells for a controller to drive.

    Args:
        data: the file's bytes.
        name: the robot's name (default: the reader's).
        max_voxels: the most grid positions (X_Voxels·Y_Voxels·Z_Voxels) the file may declare,
            checked before its layers are decoded; it bounds the voxels, the links (at most
            three per voxel) and the cells too.
        max_cells: the most actuated cells (motor channels); None: as many as voxels.
        warnings: when given, the file's quirks (`sim.voxcad.VoxcadWarning` messages) are
            appended to it instead of being issued as warnings (an upload returns them).

    Raises:
        BadRobotFile: the file cannot be read, is over a limit, or has no cells; the message
            says which and why.
    """
    try:
        with collected_warnings() as found:
            description = load_robot_file(data, name=name, max_positions=max_voxels)
    # RobotFileError and DescriptionError are ValueErrors; a hostile file may raise others.
    except (ValueError, SyntaxError, ArithmeticError) as error:
        raise BadRobotFile(f"cannot read the robot file: {error}") from None
    _report(found, warnings)
    if description.cell_count == 0:
        raise BadRobotFile(
            "the robot has no actuated cells for a controller to drive; give it voxplore's "
            "<CellId> layer or a material with CTE ≠ 0"
        )
    if max_cells is not None and description.cell_count > max_cells:
        raise BadRobotFile(
            f"the robot has {description.cell_count} actuated cells, over the limit of "
            f"{max_cells} (each is a motor channel of the controller)"
        )
    return description


def _report(found: list[str], into: list[str] | None) -> None:
    """The quirks found: into the caller's list, or issued as `VoxcadWarning`s as before."""
    if into is not None:
        into.extend(found)
        return
    for message in found:
        _warnings.warn(message, VoxcadWarning, stacklevel=3)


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
