"""Playback: interpolation is exact at the frames, unit-quaternion in between, bounded in memory,
and live playback follows the newest frame without running ahead or falling far behind."""

from __future__ import annotations

import numpy as np
import pytest

from server.frames import Frame
from web.playback import Playback, buffer_capacity, interpolate


def rotation_about_z(angle: float) -> np.ndarray:
    return np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])


def frame(step: int, *, interval_s: float = 2.0, wall_s: float = 0.4, n: int = 4) -> Frame:
    """Voxels translating along x at 1 cm per step and turning about z by 0.1 rad per step."""
    positions = np.zeros((n, 3))
    positions[:, 0] = 0.01 * step
    positions[:, 1] = np.arange(n) * 0.01
    orientations = np.tile(rotation_about_z(0.1 * step), (n, 1))
    made = Frame.of(
        "s",
        step,
        step * interval_s,
        sensors=np.zeros(3),
        motors=np.full(2, np.sin(step)),
        com_position_m=positions.mean(axis=0),
        voxel_position_m=positions,
        voxel_orientation=orientations,
    )
    # A simulator running `interval_s / wall_s` times faster than the wall clock.
    object.__setattr__(made, "published_at", step * wall_s)
    return made


def test_interpolation_is_exact_at_both_frames() -> None:
    a, b = frame(3), frame(4)
    start, end = interpolate(a, b, 0.0), interpolate(a, b, 1.0)
    np.testing.assert_allclose(start.voxel_position_m, a.voxel_position_m)
    np.testing.assert_allclose(end.voxel_position_m, b.voxel_position_m)
    np.testing.assert_allclose(end.voxel_orientation, b.voxel_orientation)
    assert end.step == 4 and end.time_s == b.time_s


def test_halfway_is_the_midpoint_and_the_half_rotation() -> None:
    a, b = frame(3), frame(4)
    half = interpolate(a, b, 0.5)
    np.testing.assert_allclose(half.voxel_position_m[:, 0], 0.035)
    # nlerp between two rotations about one axis is the rotation by the mean angle.
    np.testing.assert_allclose(half.voxel_orientation[0], rotation_about_z(0.35), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(half.voxel_orientation, axis=1), 1.0)


def test_interpolation_takes_the_short_way_round_a_sign_flipped_quaternion() -> None:
    a, b = frame(3), frame(4)
    flipped = Frame.of(
        "s",
        4,
        b.time_s,
        sensors=b.sensors,
        motors=b.motors,
        com_position_m=b.com_position_m,
        voxel_position_m=b.voxel_position_m,
        voxel_orientation=-b.voxel_orientation,  # the same rotation
    )
    half = interpolate(a, flipped, 0.5)
    np.testing.assert_allclose(np.abs(half.voxel_orientation[0]), np.abs(rotation_about_z(0.35)))


def test_live_playback_moves_smoothly_and_stays_within_the_received_frames() -> None:
    playback = Playback()
    tick_s = 1 / 30
    shown: list[float] = []
    wall = 0.0
    for step in range(1, 40):
        playback.add(frame(step))
        next_frame_at = (step + 1) * 0.4
        while wall + tick_s <= next_frame_at:
            wall += tick_s
            pose = playback.advance(tick_s, "simulator pace")
            assert pose is not None
            shown.append(pose.time_s)
            assert pose.time_s <= step * 2.0 + 1e-9  # never beyond the newest frame
    times = np.array(shown)
    speeds = np.diff(times) / tick_s
    assert np.all(speeds >= 0)
    steady = speeds[len(speeds) // 2 :]
    # The simulator runs 5× faster than the wall clock: shown at that pace, without stops.
    assert steady.mean() == pytest.approx(5.0, rel=0.1)
    assert steady.min() > 2.5 and steady.max() < 7.5
    lag = 39 * 2.0 - times[-1]
    assert lag <= 3 * 2.0


def test_live_playback_stops_at_the_newest_frame_of_a_paused_session() -> None:
    playback = Playback()
    for step in (1, 2, 3):
        playback.add(frame(step))
    for _ in range(200):
        pose = playback.advance(1 / 30, "simulator pace")
    assert pose is not None and pose.time_s == 6.0
    np.testing.assert_allclose(pose.voxel_position_m, frame(3).voxel_position_m)


def test_real_time_playback_runs_at_the_wall_clock() -> None:
    playback = Playback()
    for step in range(1, 10):
        playback.add(frame(step))
    start = playback.clock_s
    playback.advance(1.0, "real time")
    assert playback.clock_s == pytest.approx(start + 1.0)


def test_the_buffer_is_bounded_and_a_restarted_run_starts_over() -> None:
    playback = Playback(capacity=8)
    for step in range(1, 101):
        playback.add(frame(step))
    assert playback.frame_count == 8
    playback.add(frame(1))
    assert playback.frame_count == 1 and playback.clock_s == 2.0


def test_big_robots_keep_fewer_frames() -> None:
    assert buffer_capacity(72) > buffer_capacity(5000) >= 4
    assert buffer_capacity(5000) * 5000 * 7 * 8 <= 16_000_000
