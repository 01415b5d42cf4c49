"""Headless rendering of a recorded run: voxel poses → RGB images, no browser, display or GPU.

    clip = Clip(frames, look, RenderSettings(width_px=640, height_px=480, fps=25, speed=4))
    clip.frame_count                  # round(robot time × fps / speed) + 1, both ends included
    image = clip.frame(0)             # (480, 640, 3) uint8
    still = snapshot(frames, look, step=7)   # the pose at the end of step 7

Voxels are drawn in the colours of `exploration.look` (the viewer's) with a painter's algorithm
on matplotlib's 2-D Agg canvas. Each voxel is a box of its own orientation and size (the mean
distance to its lattice neighbours, so swollen and shrunk cells show); the corners neighbouring
voxels share are averaged into one closed surface, so a bent body shows no cracks; its outer
faces that turn towards the camera are projected in perspective, shaded by one light (Lambert
plus ambient) and drawn far to near, above a floor with the viewer's 1 cm / 10 cm grid and the
voxels' shadows. The camera looks from a fixed direction at the centre of the voxels, smoothed
over `camera_smoothing_s` of robot time, so it follows the robot without shaking with every
stride. A caption gives the robot, the robot time and the control step.

Video frames sample the recording at `fps / speed` frames per robot second, interpolating
between recorded frames (positions linearly, orientations by normalised linear interpolation).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from exploration.look import RobotLook, voxel_colours
from exploration.recording import PoseFrames

MIN_SIZE_PX = 16
MAX_SIZE_PX = 3840
"""Bounds of a rendered image's width and height (px)."""
MIN_FPS, MAX_FPS = 0.1, 120.0
"""Bounds of a video's frames per second."""
MIN_SPEED, MAX_SPEED = 0.01, 10_000.0
"""Bounds of a video's speed (robot seconds per video second)."""
VERTICAL_FIELD_OF_VIEW_DEG = 40.0
CAMERA_AZIMUTH_DEG = -62.0
"""Direction from the robot to the camera in the floor plane, from +x (the crawl's axis)."""
CAMERA_ELEVATION_DEG = 26.0
FRAMING = 1.25
"""Camera distance in units of the distance at which the robot's extent just fills the view."""
LIGHT_DIRECTION = np.array([-0.35, -0.55, 0.76])
"""Towards the light (world frame): from above, in front and left of the default camera."""
AMBIENT = 0.42
"""Brightness of a face turned away from the light; 1 is reached facing it."""
BACKGROUND_RGB = (0.86, 0.89, 0.93)
FLOOR_RGB = (0.92, 0.92, 0.92)
GRID_CELL_M = 0.01
GRID_SECTION_M = 0.1
"""The floor grid: thin lines every cell, darker every section (the viewer's grid)."""
SHADOW_RGBA = (0.0, 0.0, 0.0, 0.16)
EDGE_DARKENING = 0.6
"""Edge colour of a face as a fraction of its fill colour."""
CAMERA_SMOOTHING_S = 1.5
"""Standard deviation of the Gaussian the camera's target is smoothed with (robot s)."""
DPI = 100.0

# Corners of the unit cube and its faces, each counter-clockwise seen from outside, with normals.
_CORNERS = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
_FACES = np.array(
    [[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]]
)
_NORMALS = np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]], float)


class RenderError(ValueError):
    """A render that cannot be made: bad settings, an empty recording, a range it lacks."""


@dataclass(frozen=True)
class RenderSettings:
    """What a video looks like.

    Attributes:
        width_px, height_px: image size (px); even, for H.264's 4:2:0 chroma.
        fps: video frames per second of video.
        speed: robot seconds per video second (4: a 40 s run plays in 10 s).
        camera_smoothing_s: s.d. of the camera target's smoothing (robot s).
    """

    width_px: int = 640
    height_px: int = 480
    fps: float = 25.0
    speed: float = 4.0
    camera_smoothing_s: float = CAMERA_SMOOTHING_S

    def __post_init__(self) -> None:
        for name, size in (("width", self.width_px), ("height", self.height_px)):
            if not MIN_SIZE_PX <= size <= MAX_SIZE_PX or size % 2:
                raise RenderError(
                    f"image {name} {size} px: give an even number from {MIN_SIZE_PX} to "
                    f"{MAX_SIZE_PX} (H.264 video needs even sizes)"
                )
        for name, value, low, high in (
            ("fps", self.fps, MIN_FPS, MAX_FPS),
            ("speed", self.speed, MIN_SPEED, MAX_SPEED),
        ):
            if not (math.isfinite(value) and low <= value <= high):
                raise RenderError(f"{name} must be a number from {low:g} to {high:g}, got {value}")
        if not (math.isfinite(self.camera_smoothing_s) and self.camera_smoothing_s >= 0):
            raise RenderError(f"camera smoothing must be ≥ 0 s, got {self.camera_smoothing_s}")


def select_steps(frames: PoseFrames, from_step: int = 0, to_step: int | None = None) -> PoseFrames:
    """The recorded frames of control steps `from_step`..`to_step` (both included; None: the
    last); `RenderError` says which steps the recording holds when the range is not in it."""
    if frames.frame_count == 0:
        raise RenderError("the recording holds no frames")
    first, last = int(frames.step.min()), int(frames.step.max())
    end = last if to_step is None else to_step
    if from_step > last:
        raise RenderError(
            f"the recording holds steps {first}..{last}: from-step {from_step} is past its end"
        )
    if from_step < 0 or end < from_step:
        raise RenderError(f"bad step range {from_step}..{end}: give 0 ≤ from-step ≤ to-step")
    chosen = (frames.step >= from_step) & (frames.step <= end)
    if not chosen.any():
        raise RenderError(
            f"the recording holds steps {first}..{last}, none in the range {from_step}..{end}"
        )
    return frames.select(chosen)


def video_times_s(start_s: float, end_s: float, fps: float, speed: float) -> np.ndarray:
    """Robot times of the video frames: every `speed / fps` s from `start_s`, as many as the
    nearest whole number of frame periods to `end_s`, both ends included: a recording of T s
    gives round(T · fps / speed) + 1 frames. (Nearest, not floor: recorded times carry the
    physics time step's rounding, e.g. 39.9997 s for a 40 s run; a last frame past the end
    shows the last pose.)"""
    period_s = speed / fps
    count = round((end_s - start_s) / period_s) + 1
    return start_s + period_s * np.arange(count)


def interpolate_poses(frames: PoseFrames, times_s: np.ndarray) -> PoseFrames:
    """The poses at `times_s` (within the recording's span): positions interpolated linearly,
    orientations by normalised linear interpolation of the shorter arc; each pose belongs to
    the step of the recorded frame it moves towards."""
    time = frames.time_s
    if frames.frame_count == 1:
        lower = upper = np.zeros(len(times_s), dtype=np.int64)
    else:
        upper = np.clip(np.searchsorted(time, times_s, side="left"), 1, frames.frame_count - 1)
        lower = upper - 1
    span = time[upper] - time[lower]
    weight = np.where(span > 0, (times_s - time[lower]) / np.where(span > 0, span, 1.0), 0.0)
    weight = np.clip(weight, 0.0, 1.0)[:, None, None]
    position = (1 - weight) * frames.voxel_position_m[lower] + weight * frames.voxel_position_m[
        upper
    ]
    q0 = frames.voxel_orientation[lower]
    q1 = frames.voxel_orientation[upper]
    q1 = np.where(np.sum(q0 * q1, axis=2, keepdims=True) < 0, -q1, q1)
    quaternion = (1 - weight) * q0 + weight * q1
    quaternion /= np.linalg.norm(quaternion, axis=2, keepdims=True)
    step = np.where(weight[:, 0, 0] > 0, frames.step[upper], frames.step[lower])
    return PoseFrames(np.asarray(times_s, dtype=np.float64), step, position, quaternion)


def rotation_matrices(quaternion: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices of (n, 4) unit quaternions (w, x, y, z)."""
    w, x, y, z = (quaternion[:, i] for i in range(4))
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1),
        ],
        axis=1,
    )


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: where it is, where it looks, and its focal length in pixels."""

    eye_m: np.ndarray
    forward: np.ndarray
    right: np.ndarray
    up: np.ndarray
    focal_px: float
    centre_px: tuple[float, float]

    @staticmethod
    def looking_at(target_m: np.ndarray, distance_m: float, settings: RenderSettings) -> Camera:
        """The camera `distance_m` from `target_m` in the fixed viewing direction."""
        azimuth, elevation = np.radians(CAMERA_AZIMUTH_DEG), np.radians(CAMERA_ELEVATION_DEG)
        towards_eye = np.array(
            [
                np.cos(elevation) * np.cos(azimuth),
                np.cos(elevation) * np.sin(azimuth),
                np.sin(elevation),
            ]
        )
        forward = -towards_eye
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        focal = 0.5 * settings.height_px / math.tan(math.radians(0.5 * VERTICAL_FIELD_OF_VIEW_DEG))
        return Camera(
            eye_m=np.asarray(target_m, dtype=np.float64) + distance_m * towards_eye,
            forward=forward,
            right=right,
            up=np.cross(right, forward),
            focal_px=focal,
            centre_px=(0.5 * settings.width_px, 0.5 * settings.height_px),
        )

    def project(self, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (..., 2) (x right, y down) and depths (...,) m of `points_m`."""
        relative = points_m - self.eye_m
        depth = relative @ self.forward
        scale = self.focal_px / np.maximum(depth, 1e-9)
        x = self.centre_px[0] + scale * (relative @ self.right)
        y = self.centre_px[1] - scale * (relative @ self.up)
        return np.stack([x, y], axis=-1), depth


def camera_distance_m(look: RobotLook) -> float:
    """How far the camera stands: the robot's extent, with margin, fills the view."""
    offsets = look.voxel_initial_position_m - look.voxel_initial_position_m.mean(axis=0)
    radius = float(np.linalg.norm(offsets, axis=1).max(initial=0.0)) + look.voxel_size_m
    return FRAMING * radius / math.tan(math.radians(0.5 * VERTICAL_FIELD_OF_VIEW_DEG))


def smoothed_targets_m(centres_m: np.ndarray, frame_period_s: float, sigma_s: float) -> np.ndarray:
    """(f, 3) camera targets: the voxels' centres smoothed by a Gaussian of `sigma_s` (robot s);
    the ends are held (the series is padded with its first and last centre)."""
    if sigma_s <= 0 or centres_m.shape[0] < 2:
        return centres_m.copy()
    sigma_frames = sigma_s / frame_period_s
    half = math.ceil(3 * sigma_frames)
    offsets = np.arange(-half, half + 1)
    kernel = np.exp(-0.5 * (offsets / sigma_frames) ** 2)
    kernel /= kernel.sum()
    padded = np.concatenate(
        [np.repeat(centres_m[:1], half, 0), centres_m, np.repeat(centres_m[-1:], half, 0)]
    )
    return np.stack(
        [np.convolve(padded[:, axis], kernel, mode="valid") for axis in range(3)], axis=1
    )


def _grid_lines(positions: np.ndarray, start: float, end: float) -> np.ndarray:
    """(k, 2, 2) the floor lines x = each of `positions`, from y = `start` to y = `end`."""
    ones = np.ones_like(positions)
    return np.stack(
        [np.stack([positions, start * ones], 1), np.stack([positions, end * ones], 1)], 1
    )


def lattice_cells(look: RobotLook) -> np.ndarray:
    """(n, 3) int: each voxel's lattice cell, counted from the robot's lowest corner (the
    voxels are built a pitch apart, wherever the lattice's origin lies)."""
    offsets = look.voxel_initial_position_m - look.voxel_initial_position_m.min(axis=0)
    return np.rint(offsets / look.voxel_size_m).astype(np.int64)


def lattice_neighbours(look: RobotLook) -> np.ndarray:
    """(n, 6) int: the voxel beyond each face of each voxel in the lattice (−x, +x, −y, +y, −z,
    +z), −1 where there is none."""
    grid = lattice_cells(look)
    index = {tuple(cell): i for i, cell in enumerate(grid)}
    directions = _NORMALS.astype(np.int64)
    return np.array(
        [[index.get(tuple(cell + direction), -1) for direction in directions] for cell in grid],
        dtype=np.int64,
    ).reshape(len(grid), 6)


def lattice_corners(look: RobotLook) -> tuple[np.ndarray, int]:
    """(n, 8) the lattice vertex at each corner of each voxel (shared by the voxels that meet
    there), and the number of lattice vertices."""
    grid = lattice_cells(look)
    keys = 2 * grid[:, None, :] + np.rint(2 * _CORNERS).astype(np.int64)[None]  # (n, 8, 3)
    _, corner_vertex = np.unique(keys.reshape(-1, 3), axis=0, return_inverse=True)
    vertex_count = int(corner_vertex.max(initial=-1)) + 1
    return corner_vertex.reshape(grid.shape[0], 8), vertex_count


def voxel_extents_m(position_m: np.ndarray, neighbours: np.ndarray, pitch_m: float) -> np.ndarray:
    """(n, 3) each voxel's size along its three axes: the mean distance to its neighbours along
    that axis, so swollen and shrunk cells are drawn at their size and bent bodies stay closed
    (an axis without neighbours takes the mean of the others; a lone voxel, the pitch)."""
    present = neighbours >= 0
    distance = np.linalg.norm(
        position_m[np.where(present, neighbours, 0)] - position_m[:, None], axis=2
    )
    distance = np.where(present, distance, 0.0).reshape(-1, 3, 2)
    count = present.reshape(-1, 3, 2).sum(axis=2)
    per_axis = distance.sum(axis=2) / np.maximum(count, 1)
    known = count > 0
    fallback = np.where(
        known.any(axis=1),
        (per_axis * known).sum(axis=1) / np.maximum(known.sum(axis=1), 1),
        pitch_m,
    )
    return np.where(known, per_axis, fallback[:, None])


class PoseRenderer:
    """One matplotlib Agg canvas that draws poses of one robot; `draw` returns the RGB image."""

    def __init__(self, look: RobotLook, settings: RenderSettings) -> None:
        # Imported here: the `voxplore` command loads this module for its defaults only.
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import LineCollection, PolyCollection
        from matplotlib.figure import Figure

        self.look = look
        self.settings = settings
        width, height = settings.width_px, settings.height_px
        self._figure = Figure(
            figsize=(width / DPI, height / DPI), dpi=DPI, facecolor=BACKGROUND_RGB
        )
        self._canvas = FigureCanvasAgg(self._figure)
        axes = self._figure.add_axes((0.0, 0.0, 1.0, 1.0))
        axes.set_xlim(0, width)
        axes.set_ylim(height, 0)
        axes.set_axis_off()
        self._floor = PolyCollection([], facecolors=[FLOOR_RGB], edgecolors="none")
        self._cells = LineCollection([], colors=[(0.78, 0.78, 0.78)], linewidths=0.5)
        self._sections = LineCollection([], colors=[(0.55, 0.55, 0.55)], linewidths=1.0)
        self._shadows = PolyCollection([], facecolors=[SHADOW_RGBA], edgecolors="none")
        self._faces = PolyCollection([], linewidths=0.8, antialiased=True)
        # Drawn in this order, far to near (matplotlib would put line collections above
        # polygons by default, grid lines over the robot).
        layers = (self._floor, self._cells, self._sections, self._shadows, self._faces)
        for depth, artist in enumerate(layers):
            artist.set_zorder(depth)
            axes.add_collection(artist)
        self._caption = axes.text(
            0.015 * width, 0.03 * height, "", fontsize=max(7.0, height / 40), va="top",
            family="monospace", color=(0.1, 0.1, 0.1), zorder=10,
        )  # fmt: skip
        self._distance_m = camera_distance_m(look)
        self._neighbours = lattice_neighbours(look)
        self._corner_vertex, self._vertex_count = lattice_corners(look)
        self._face_vertex = self._corner_vertex[:, _FACES]  # (n, 6, 4)
        self._outer_face = self._neighbours < 0

    def draw(
        self,
        voxel_position_m: np.ndarray,
        voxel_orientation: np.ndarray,
        colours: np.ndarray,
        target_m: np.ndarray,
        caption: str,
    ) -> np.ndarray:
        """(H, W, 3) uint8 image of one pose, the camera looking at `target_m`."""
        camera = Camera.looking_at(target_m, self._distance_m, self.settings)
        self._draw_floor(camera, np.asarray(target_m))
        self._draw_shadows(camera, voxel_position_m)
        self._draw_voxels(camera, voxel_position_m, voxel_orientation, colours)
        self._caption.set_text(caption)
        self._canvas.draw()
        return np.asarray(self._canvas.buffer_rgba())[:, :, :3].copy()

    def _draw_floor(self, camera: Camera, target_m: np.ndarray) -> None:
        """The floor square around the target, its grid lines, all in front of the camera."""
        height = self.look.floor_height_m
        reach = 0.8 * self._distance_m * math.cos(math.radians(CAMERA_ELEVATION_DEG))
        x0, x1 = target_m[0] - reach, target_m[0] + reach
        y0, y1 = target_m[1] - reach, target_m[1] + reach
        corners = np.array([[x0, y0, height], [x1, y0, height], [x1, y1, height], [x0, y1, height]])
        self._floor.set_verts([camera.project(corners)[0]])
        for artist, spacing in ((self._cells, GRID_CELL_M), (self._sections, GRID_SECTION_M)):
            xs = np.arange(math.ceil(x0 / spacing), math.floor(x1 / spacing) + 1) * spacing
            ys = np.arange(math.ceil(y0 / spacing), math.floor(y1 / spacing) + 1) * spacing
            segments = np.concatenate([_grid_lines(xs, y0, y1), _grid_lines(ys, x0, x1)[..., ::-1]])
            points = np.concatenate([segments, np.full((*segments.shape[:2], 1), height)], axis=2)
            artist.set_segments(list(camera.project(points)[0]))

    def _draw_shadows(self, camera: Camera, voxel_position_m: np.ndarray) -> None:
        """A soft dark square under every voxel (a light straight above), on the floor."""
        half = 0.5 * self.look.voxel_size_m
        square = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
        footprints = voxel_position_m[:, None, :2] + square[None]
        height = np.full((*footprints.shape[:2], 1), self.look.floor_height_m + 1e-5)
        shadows = np.concatenate([footprints, height], axis=2)
        self._shadows.set_verts(list(camera.project(shadows)[0]))

    def _draw_voxels(
        self, camera: Camera, position: np.ndarray, orientation: np.ndarray, colours: np.ndarray
    ) -> None:
        """Every outer face turned towards the camera, shaded, drawn far to near."""
        vertices = self._surface_vertices_m(position, orientation)
        voxel, face = np.nonzero(self._outer_face)
        quads = vertices[self._face_vertex[voxel, face]]  # (k, 4, 3)
        normals = np.cross(quads[:, 2] - quads[:, 0], quads[:, 3] - quads[:, 1])
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
        centres = quads.mean(axis=1)
        facing = np.einsum("kj,kj->k", normals, centres - camera.eye_m) < 0
        quads, normals, centres, voxel = (
            quads[facing],
            normals[facing],
            centres[facing],
            voxel[facing],
        )
        order = np.argsort(-np.linalg.norm(centres - camera.eye_m, axis=1), kind="stable")
        quads, normals, voxel = quads[order], normals[order], voxel[order]
        brightness = AMBIENT + (1 - AMBIENT) * np.clip(normals @ _LIGHT, 0.0, 1.0)
        fill = np.clip(colours[voxel] / 255.0 * brightness[:, None], 0.0, 1.0)
        self._faces.set_verts(list(camera.project(quads)[0]))
        self._faces.set_facecolor(fill)
        self._faces.set_edgecolor(fill * EDGE_DARKENING)

    def _surface_vertices_m(self, position: np.ndarray, orientation: np.ndarray) -> np.ndarray:
        """(v, 3) the body's lattice vertices: each the mean of the corners of the voxels that
        meet there, every voxel a box of its own orientation and extents, so the surface is
        closed however the body bends."""
        rotation = rotation_matrices(orientation)
        extents = voxel_extents_m(position, self._neighbours, self.look.voxel_size_m)
        local = _CORNERS[None] * extents[:, None, :]  # (n, 8, 3)
        corners = position[:, None, :] + np.einsum("nij,nkj->nki", rotation, local)
        ids = self._corner_vertex.ravel()
        count = np.bincount(ids, minlength=self._vertex_count)[:, None]
        summed = np.stack(
            [np.bincount(ids, corners[..., axis].ravel(), self._vertex_count) for axis in range(3)],
            axis=1,
        )
        return summed / np.maximum(count, 1)


_LIGHT = LIGHT_DIRECTION / np.linalg.norm(LIGHT_DIRECTION)


class Clip:
    """The video of a recording: `frame_count` images sampled every `speed / fps` robot s.

    Args:
        frames: the recorded poses to show (e.g. `select_steps` of a recording).
        look: the robot's look (voxel size, colours, cells).
        settings: size, frame rate, speed.
        step_motors: (s, m) motor values by control step (row k: the motors of step k), to tint
            each cell as the viewer does; None: the materials' own colours.
        title: text before the time and step in the caption (e.g. the robot's name).
    """

    def __init__(
        self,
        frames: PoseFrames,
        look: RobotLook,
        settings: RenderSettings,
        step_motors: np.ndarray | None = None,
        title: str = "",
    ) -> None:
        if frames.frame_count == 0:
            raise RenderError("the recording holds no frames to render")
        if frames.voxel_count != look.voxel_count:
            raise RenderError(
                f"the recording has {frames.voxel_count} voxels, its robot {look.voxel_count}"
            )
        self.settings = settings
        times = video_times_s(
            float(frames.time_s[0]), float(frames.time_s[-1]), settings.fps, settings.speed
        )
        self.poses = interpolate_poses(frames, times)
        centres = self.poses.voxel_position_m.mean(axis=1)
        self.targets_m = smoothed_targets_m(
            centres, settings.speed / settings.fps, settings.camera_smoothing_s
        )
        self._step_motors = step_motors
        self._title = title
        self._renderer = PoseRenderer(look, settings)

    @property
    def frame_count(self) -> int:
        """Number of video frames."""
        return self.poses.frame_count

    def frame(self, index: int) -> np.ndarray:
        """(H, W, 3) uint8 image of video frame `index`."""
        step = int(self.poses.step[index])
        caption = f"{self._title}  t = {self.poses.time_s[index]:.2f} s  step {step}".strip()
        return self._renderer.draw(
            self.poses.voxel_position_m[index],
            self.poses.voxel_orientation[index],
            voxel_colours(self._renderer.look, self._motors(step)),
            self.targets_m[index],
            caption,
        )

    def frames(self) -> Iterator[np.ndarray]:
        """Every video frame in order."""
        for index in range(self.frame_count):
            yield self.frame(index)

    def _motors(self, step: int) -> np.ndarray:
        if self._step_motors is None or not 0 <= step < self._step_motors.shape[0]:
            return np.zeros(0)
        return self._step_motors[step]


def snapshot(
    frames: PoseFrames,
    look: RobotLook,
    step: int | None = None,
    settings: RenderSettings | None = None,
    step_motors: np.ndarray | None = None,
    title: str = "",
) -> np.ndarray:
    """(H, W, 3) uint8 image of the pose at the end of control step `step` (None: the last
    recorded), the camera looking at the voxels' centre."""
    settings = settings or RenderSettings()
    last = int(frames.step.max()) if frames.frame_count else 0
    chosen = select_steps(frames, last if step is None else step, last if step is None else step)
    pose = chosen.select(slice(chosen.frame_count - 1, chosen.frame_count))
    clip = Clip(pose, look, replace_smoothing(settings), step_motors, title)
    return clip.frame(0)


def snapshot_at(
    frames: PoseFrames,
    look: RobotLook,
    time_s: float,
    settings: RenderSettings | None = None,
    step_motors: np.ndarray | None = None,
    title: str = "",
) -> np.ndarray:
    """(H, W, 3) uint8 image of the pose at robot time `time_s` (interpolated between recorded
    frames; held at the recording's ends), the camera looking at the voxels' centre."""
    if frames.frame_count == 0:
        raise RenderError("the recording holds no frames to render")
    at = float(np.clip(time_s, frames.time_s[0], frames.time_s[-1]))
    pose = interpolate_poses(frames, np.array([at]))
    return Clip(
        pose, look, replace_smoothing(settings or RenderSettings()), step_motors, title
    ).frame(0)


def replace_smoothing(settings: RenderSettings) -> RenderSettings:
    """`settings` with no camera smoothing (one still has nothing to smooth over)."""
    return RenderSettings(settings.width_px, settings.height_px, settings.fps, settings.speed, 0.0)
