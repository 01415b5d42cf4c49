"""The headless renderer and the encoders: the robot is drawn where its pose puts it (checked
against the pinhole camera's geometry, not against the renderer's own output), videos decode
with the frame count fps × duration / speed + 1, stills with their size."""

from __future__ import annotations

import io
import math
from pathlib import Path

import av
import numpy as np
import pytest

from experiment import render
from experiment.render import (
    Clip,
    PoseRenderer,
    RenderError,
    RenderSettings,
    interpolate_poses,
    select_steps,
    video_times_s,
)
from experiment.video import encode_png, encode_video, video_format_of, write_video
from exploration.look import RobotLook, robot_look_of, voxel_colours
from exploration.recording import PoseFrames
from sim.model import build_model
from sim.robots import load_robot

SMALL = RenderSettings(width_px=160, height_px=120, fps=10.0, speed=2.0)


@pytest.fixture(scope="module")
def look() -> RobotLook:
    description = load_robot("inchworm")
    return robot_look_of(description, build_model(description))


def gliding(look: RobotLook, duration_s: float, steps: int, speed_m_s: float = 0.01) -> PoseFrames:
    """The rest pose sliding along +x at `speed_m_s`, 20 frames per second, rigid."""
    time_s = np.arange(0.0, duration_s + 1e-9, 0.05)
    step = np.ceil(time_s / (duration_s / steps)).astype(np.int64)
    position = (
        look.voxel_initial_position_m[None] + np.outer(time_s * speed_m_s, [1, 0, 0])[:, None, :]
    )
    orientation = np.tile([1.0, 0.0, 0.0, 0.0], (len(time_s), look.voxel_count, 1))
    return PoseFrames(time_s, step, position, orientation)


def robot_pixels(image: np.ndarray) -> np.ndarray:
    """(k, 2) x, y of the pixels of the robot: saturated colours (the floor, grid, sky,
    shadows and caption are greys or nearly so)."""
    channels = image.astype(np.int64)
    saturation = channels.max(axis=2) - channels.min(axis=2)
    ys, xs = np.nonzero(saturation > 60)
    return np.stack([xs, ys], axis=1)


def draw_shifted(look: RobotLook, shift_m: np.ndarray, settings: RenderSettings) -> np.ndarray:
    renderer = PoseRenderer(look, settings)
    position = look.voxel_initial_position_m + shift_m
    orientation = np.tile([1.0, 0.0, 0.0, 0.0], (look.voxel_count, 1))
    target = look.voxel_initial_position_m.mean(axis=0)  # a fixed camera
    return renderer.draw(position, orientation, voxel_colours(look, np.zeros(0)), target, "")


def test_the_robot_is_drawn_where_its_pose_is(look):
    settings = RenderSettings(width_px=320, height_px=240)
    shift = 0.01  # m
    at_rest = robot_pixels(draw_shifted(look, np.zeros(3), settings))
    along_x = robot_pixels(draw_shifted(look, np.array([shift, 0, 0]), settings))
    up = robot_pixels(draw_shifted(look, np.array([0, 0, shift]), settings))
    away = robot_pixels(draw_shifted(look, np.array([0, 0.05, 0]), settings))
    assert len(at_rest) > 2000  # the robot is in the picture
    # The pinhole camera's geometry: a point at distance D seen with focal length f (pixels)
    # moves by f·(d · right)/D on the image; right = (−sin az, cos az, 0) for a camera whose
    # azimuth from the robot is az. So +x moves the robot right by f·Δ·(−sin az)/D.
    focal = 0.5 * settings.height_px / math.tan(math.radians(render.VERTICAL_FIELD_OF_VIEW_DEG / 2))
    azimuth = math.radians(render.CAMERA_AZIMUTH_DEG)
    expected_dx = focal * shift * -math.sin(azimuth) / render.camera_distance_m(look)
    moved = along_x.mean(axis=0) - at_rest.mean(axis=0)
    assert expected_dx > 5
    assert moved[0] == pytest.approx(expected_dx, rel=0.25)
    assert abs(moved[1]) < 0.5 * moved[0]  # mostly sideways
    assert up.mean(axis=0)[1] < at_rest.mean(axis=0)[1] - 2  # lifted: higher on the image
    assert len(away) < 0.9 * len(at_rest)  # +y is away from this camera: smaller


def test_interpolation_between_frames():
    half_turn = np.array([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])  # 90° about z
    frames = PoseFrames(
        np.array([0.0, 1.0]),
        np.array([0, 1]),
        np.array([[[0.0, 0.0, 0.0]], [[2.0, 0.0, 0.0]]]),
        np.array([[[1.0, 0.0, 0.0, 0.0]], [half_turn]]),
    )
    middle = interpolate_poses(frames, np.array([0.25, 0.5]))
    np.testing.assert_allclose(middle.voxel_position_m[:, 0, 0], [0.5, 1.0])
    eighth = np.array([math.cos(math.pi / 8), 0.0, 0.0, math.sin(math.pi / 8)])  # 45° about z
    np.testing.assert_allclose(middle.voxel_orientation[1, 0], eighth, atol=1e-12)
    assert list(middle.step) == [1, 1]


def test_video_times_include_both_ends():
    assert len(video_times_s(0.0, 40.0, 25.0, 4.0)) == 251
    assert len(video_times_s(0.0, 39.9997, 25.0, 4.0)) == 251  # the physics' rounding of 40 s
    assert len(video_times_s(0.0, 40.0, 10.0, 1.0)) == 401
    assert len(video_times_s(3.0, 3.0, 10.0, 1.0)) == 1
    assert len(video_times_s(0.0, 39.9, 25.0, 4.0)) == 250  # 249.4 periods: the nearest, 249


@pytest.mark.parametrize("video_format", ["mp4", "gif"])
def test_a_video_decodes_with_the_frames_of_its_duration(look, video_format):
    duration_s, steps = 4.0, 4
    clip = Clip(gliding(look, duration_s, steps), look, SMALL)
    data = encode_video(clip, video_format)
    with av.open(io.BytesIO(data)) as container:
        decoded = [frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)]
    assert len(decoded) == round(duration_s * SMALL.fps / SMALL.speed) + 1
    assert decoded[0].shape == (SMALL.height_px, SMALL.width_px, 3)
    # What was encoded is what was rendered (lossy codecs: close, not equal).
    middle = len(decoded) // 2
    assert np.abs(decoded[middle].astype(int) - clip.frame(middle)).mean() < 6


def test_write_video_takes_the_format_from_the_suffix(look, tmp_path: Path):
    clip = Clip(gliding(look, 1.0, 1), look, SMALL)
    out = tmp_path / "glide.MP4"
    assert write_video(clip, out) == 6
    with av.open(str(out)) as container:
        assert container.format.name.startswith("mov,mp4")
        assert container.streams.video[0].codec_context.name in ("h264", "mpeg4")
    with pytest.raises(RenderError, match=r"\.avi.*\.mp4 or \.gif"):
        video_format_of(tmp_path / "glide.avi")


def test_a_png_snapshot_decodes_with_its_size(look):
    image = Clip(gliding(look, 1.0, 1), look, RenderSettings(width_px=200, height_px=150)).frame(0)
    with av.open(io.BytesIO(encode_png(image))) as container:
        decoded = next(container.decode(video=0)).to_ndarray(format="rgb24")
    np.testing.assert_array_equal(decoded, image)  # PNG is lossless


def test_the_camera_follows_the_robot(look):
    clip = Clip(gliding(look, 10.0, 5, speed_m_s=0.02), look, SMALL)
    first, last = robot_pixels(clip.frame(0)), robot_pixels(clip.frame(clip.frame_count - 1))
    # 20 cm travelled, more than the robot's length, yet it stays in the middle of the view.
    for pixels in (first, last):
        assert abs(pixels.mean(axis=0)[0] - SMALL.width_px / 2) < 0.2 * SMALL.width_px


def test_step_ranges(look):
    frames = gliding(look, 4.0, 4)
    chosen = select_steps(frames, 2, 3)
    assert set(chosen.step) == {2, 3}
    assert set(select_steps(frames, 3).step) == {3, 4}
    with pytest.raises(RenderError, match=r"holds steps 0\.\.4: from-step 9 is past its end"):
        select_steps(frames, 9)
    with pytest.raises(RenderError, match=r"bad step range 3\.\.1"):
        select_steps(frames, 3, 1)


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"width_px": 161}, "even number"),
        ({"height_px": 8}, "even number"),
        ({"fps": 0.0}, "fps must be a number from 0.1 to 120"),
        ({"speed": math.nan}, "speed must be a number from 0.01 to 10000"),
        ({"speed": 5e-324}, "speed must be a number"),
    ],
)
def test_bad_settings_are_refused(settings, message):
    with pytest.raises(RenderError, match=message):
        RenderSettings(**settings)


def test_a_recording_of_another_robot_is_refused(look):
    other = PoseFrames(np.zeros(1), np.zeros(1, int), np.zeros((1, 5, 3)), np.ones((1, 5, 4)))
    with pytest.raises(RenderError, match="5 voxels, its robot 72"):
        Clip(other, look, SMALL)


def test_the_drawn_surface_of_a_block_is_its_outer_faces(look):
    # The inchworm is a 12 × 3 × 2 block: 2·(12·3 + 12·2 + 3·2) = 132 outer faces on
    # 13 · 4 · 3 = 156 lattice vertices, wherever the lattice's origin lies.
    assert (render.lattice_cells(look).max(axis=0) + 1).tolist() == [12, 3, 2]
    assert int((render.lattice_neighbours(look) < 0).sum()) == 132
    assert render.lattice_corners(look)[1] == 156
    moved = RobotLook(
        look.voxel_size_m,
        look.floor_height_m,
        look.voxel_rgb,
        look.voxel_cell,
        look.voxel_initial_position_m + 0.5 * look.voxel_size_m,  # half a pitch off the origin
    )
    assert render.lattice_corners(moved)[1] == 156
