"""VoxCAD robot files: import and export of `.vxa` (simulation) and `.vxc` (object) files.

    from sim.voxcad import load_robot_file, save_robot_file, thermal_control

    robot = load_robot_file("hopper.vxa")          # a RobotDescription
    model = build_model(robot)
    advance(model, initial_state(model), thermal_control(robot), 2.0)   # as VoxCAD runs it
    save_robot_file(robot, "copy.vxa")

How each part of a file maps onto the description, the defaults of absent tags and the quirks
reported as `VoxcadWarning` are in `sim.voxcad.reader`; what is written in `sim.voxcad.writer`.
VoxCAD robots actuate by temperature and have no cells: a loaded robot gets one cell per used
material with CTE ≠ 0 (`derive_cells`), unless the file carries voxplore's `<CellId>` layer.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from sim.control import Control
from sim.description import RobotDescription
from sim.errors import RobotFileError
from sim.voxcad.format import MAX_GRID_POSITIONS, Encoding, VoxcadWarning
from sim.voxcad.reader import DEFAULT_ROBOT_NAME, loads_vxa
from sim.voxcad.structure import derive_cells
from sim.voxcad.values import collected_warnings
from sim.voxcad.writer import dump_vxa, dump_vxc, write_vxa, write_vxc

__all__ = [
    "Encoding",
    "VoxcadWarning",
    "collected_warnings",
    "derive_cells",
    "dump_vxa",
    "dump_vxc",
    "load_robot_file",
    "loads_vxa",
    "save_robot_file",
    "thermal_control",
    "write_vxa",
    "write_vxc",
]


def load_robot_file(
    source: str | os.PathLike[str] | bytes,
    *,
    name: str | None = None,
    max_positions: int = MAX_GRID_POSITIONS,
) -> RobotDescription:
    """The robot of a `.vxa` / `.vxc` file, from a path or from the file's content.

    Args:
        source: a path, or the content itself (bytes, or a str starting with '<'), e.g. an
            upload. Whether it is a `.vxa` or a `.vxc` is read from its root element.
        name: the robot's name; default the file's stem, or "voxcad robot" for content.
        max_positions: the largest grid (X_Voxels·Y_Voxels·Z_Voxels) to accept, checked before
            any layer is decoded (`loads_vxa`).

    Raises:
        RobotFileError: the file is malformed; the message names the element and the problem.
        OSError: the path cannot be read.
    """
    if isinstance(source, bytes) or (isinstance(source, str) and source.lstrip().startswith("<")):
        return loads_vxa(source, name=name or DEFAULT_ROBOT_NAME, max_positions=max_positions)
    path = Path(source)
    return loads_vxa(path.read_bytes(), name=name or path.stem, max_positions=max_positions)


def save_robot_file(
    description: RobotDescription, path: str | os.PathLike[str], encoding: Encoding = "ZLIB"
) -> None:
    """Save a robot as `.vxa` or `.vxc`, by the path's suffix (a `.vxc` holds no environment)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".vxa":
        write_vxa(description, path, encoding)
    elif suffix == ".vxc":
        write_vxc(description, path, encoding)
    else:
        raise RobotFileError(f"{Path(path).name}: a VoxCAD file name ends in .vxa or .vxc")


def thermal_control(description: RobotDescription) -> Control:
    """The file's own actuation, as VoxCAD runs it: cells at rest size 1, and every voxel with
    CTE ≠ 0 at its temperature T(t) − base = offset + amplitude·sin(2π(t/period + phase
    offset)) from the start time on, as the model holds it (`sim.model.VoxelModel`)."""
    ones = np.ones(description.cell_count)
    return Control(ones, ones, 0.0, None, None, 0.0, 0.0, 0.0, temperature_from_model=True)
