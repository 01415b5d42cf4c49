"""How a robot is drawn: the one definition the 3-D viewer (`web.scene`) and the headless
renderer of videos and snapshots (`experiment.render`) share.

    look = robot_look_of(description, model)     # colours in the voxel order of the frames
    rgb = voxel_colours(look, motors)             # (n, 3) uint8, tinted by each cell's motor

Each voxel has its material's colour (`Material.colour_rgba` of the robot's description), moved
towards a warm tint for a cell driven to swell and a dark blue one for a cell driven to shrink.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.description import RobotDescription
from sim.model import VoxelModel

VOXEL_GAP = 0.06
"""Fraction of the voxel size left between neighbouring boxes, so single voxels stay visible."""
SWELL_RGB = np.array([1.0, 0.86, 0.25])
"""Tint of a cell driven to swell (motor +1)."""
SHRINK_RGB = np.array([0.16, 0.12, 0.42])
"""Tint of a cell driven to shrink (motor −1)."""
ACTUATION_TINT = 0.65
"""How far a fully driven cell's colour moves from its material's colour towards the tint."""


@dataclass(frozen=True, eq=False)
class RobotLook:
    """How a robot's voxels are drawn.

    Attributes:
        voxel_size_m: lattice pitch a (m).
        floor_height_m: height of the floor plane, −a/2 (m).
        voxel_rgb: (n, 3) colour of each voxel's material, components in [0, 1].
        voxel_cell: (n,) actuated cell of each voxel, −1 for passive.
        voxel_initial_position_m: (n, 3) voxel centres as built (m).
    """

    voxel_size_m: float
    floor_height_m: float
    voxel_rgb: np.ndarray
    voxel_cell: np.ndarray
    voxel_initial_position_m: np.ndarray

    @property
    def voxel_count(self) -> int:
        """Number of voxels n."""
        return int(self.voxel_cell.shape[0])


def robot_look_of(description: RobotDescription, model: VoxelModel) -> RobotLook:
    """The look of a robot: its materials' colours, in the voxel order of `model`'s frames."""
    palette = np.array([m.colour_rgba[:3] for m in description.materials], dtype=np.float64)
    return RobotLook(
        voxel_size_m=model.voxel_size_m,
        floor_height_m=-0.5 * model.voxel_size_m,
        voxel_rgb=palette[model.voxel_material],
        voxel_cell=model.voxel_cell.copy(),
        voxel_initial_position_m=model.voxel_initial_position.copy(),
    )


def voxel_colours(look: RobotLook, motors: np.ndarray) -> np.ndarray:
    """(n, 3) uint8 colours: material colour, tinted by the motor driving each voxel's cell
    (no motors, an empty array: the materials' own colours)."""
    drive = np.zeros(look.voxel_count)
    active = look.voxel_cell >= 0
    motors = np.asarray(motors, dtype=np.float64)
    if motors.size:
        cells = np.clip(look.voxel_cell[active], 0, motors.size - 1)
        drive[active] = np.clip(motors[cells], -1.0, 1.0)
    tint = np.where(drive[:, None] >= 0.0, SWELL_RGB, SHRINK_RGB)
    weight = ACTUATION_TINT * np.abs(drive)[:, None]
    rgb = (1.0 - weight) * look.voxel_rgb + weight * tint
    return np.round(np.clip(rgb, 0.0, 1.0) * 255.0).astype(np.uint8)
