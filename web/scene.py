"""The 3-D scene of one session: a batched box mesh of the voxels and a centre-of-mass trail.

Handles are created once per view (`SessionScene`); every render tick only assigns new arrays
inside `server.atomic()`, so positions, orientations and colours of a frame arrive together and
unchanged arrays are not resent.
"""

from __future__ import annotations

from collections import deque

import numpy as np
import viser

from exploration.look import (
    ACTUATION_TINT,
    SHRINK_RGB,
    SWELL_RGB,
    VOXEL_GAP,
    RobotLook,
    robot_look_of,
    voxel_colours,
)
from server.catalog import CatalogRobot
from web.playback import Pose

__all__ = [
    "ACTUATION_TINT",
    "SHRINK_RGB",
    "SWELL_RGB",
    "RobotLook",
    "SessionScene",
    "add_floor",
    "robot_look",
    "voxel_colours",
]

TRAIL_POINTS = 500
"""Centre-of-mass positions kept in the trail (one per control step)."""
TRAIL_RGB = (230, 120, 20)
FLOOR_CLEARANCE_M = 0.0005
"""The trail is drawn this far above the floor so the grid does not hide it."""

_CUBE_VERTICES = np.array(
    [[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)], dtype=np.float32
)
_CUBE_FACES = np.array(
    [
        [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5],  # −x, +x
        [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],  # −y, +y
        [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],  # −z, +z
    ],
    dtype=np.uint32,
)  # fmt: skip


def robot_look(robot: CatalogRobot) -> RobotLook:
    """The look of a robot: its materials' colours, in the voxel order of its frames."""
    return robot_look_of(robot.description, robot.model)


class SessionScene:
    """The voxels and the trail of the session on view; `show` draws one pose."""

    def __init__(self, server: viser.ViserServer, look: RobotLook, name: str = "/session") -> None:
        self._server = server
        self.look = look
        size = look.voxel_size_m * (1.0 - VOXEL_GAP)
        n = look.voxel_count
        self.voxels = server.scene.add_batched_meshes_simple(
            f"{name}/voxels",
            _CUBE_VERTICES * size,
            _CUBE_FACES,
            batched_wxyzs=np.tile(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32), (n, 1)),
            batched_positions=np.zeros((n, 3), dtype=np.float32),
            batched_colors=voxel_colours(look, np.zeros(0)),
            lod="off",
            flat_shading=True,
            cast_shadow=False,
            visible=False,
        )
        self._trail_points: deque[np.ndarray] = deque(maxlen=TRAIL_POINTS)
        self._trail_step = -1
        self.trail = server.scene.add_line_segments(
            f"{name}/trail",
            points=np.zeros((1, 2, 3), dtype=np.float32),
            colors=TRAIL_RGB,
            thickness=0.1 * look.voxel_size_m,
            visible=False,
        )
        self.shown_step = -1

    def show(self, pose: Pose) -> None:
        """Draw `pose`: voxel transforms and colours in one atomic update."""
        if pose.voxel_position_m.shape[0] != self.look.voxel_count:
            return  # a frame of another robot (should not happen): keep the last good view
        colours = voxel_colours(self.look, pose.motors)
        trail = self._trail_segments(pose)
        with self._server.atomic():
            self.voxels.batched_positions = pose.voxel_position_m.astype(np.float32)
            self.voxels.batched_wxyzs = pose.voxel_orientation.astype(np.float32)
            self.voxels.batched_colors = colours
            self.voxels.visible = True
            if trail is not None:
                self.trail.points = trail
                self.trail.visible = True
        self.shown_step = pose.step

    def _trail_segments(self, pose: Pose) -> np.ndarray | None:
        """The trail's segments when it gained a point, else None (nothing to resend)."""
        if pose.step == self._trail_step or not np.all(np.isfinite(pose.com_position_m)):
            return None
        self._trail_step = pose.step
        point = np.array(pose.com_position_m, dtype=np.float32)
        point[2] = self.look.floor_height_m + FLOOR_CLEARANCE_M
        self._trail_points.append(point)
        if len(self._trail_points) < 2:
            return None
        points = np.stack(self._trail_points)
        return np.stack([points[:-1], points[1:]], axis=1)

    def remove(self) -> None:
        """Take the session's nodes out of the scene."""
        self.voxels.remove()
        self.trail.remove()


def add_floor(server: viser.ViserServer, height_m: float) -> viser.GridHandle:
    """The floor plane z = `height_m`: a grid of 1 cm cells and 10 cm sections."""
    return server.scene.add_grid(
        "/floor",
        width=2.0,
        height=2.0,
        cell_size=0.01,
        section_size=0.1,
        infinite_grid=True,
        fade_distance=2.0,
        plane_color=(235, 235, 235),
        plane_opacity=0.6,
        position=(0.0, 0.0, height_m),
    )
