"""The pose recording's quantisation: errors within the bound it states, rotations preserved."""

import numpy as np
import pytest

from exploration.recording import (
    PoseFrames,
    decode_frames,
    encode_frames,
    position_error_bound_m,
)


def _random_frames(rng: np.random.Generator, frames: int = 7, voxels: int = 72) -> PoseFrames:
    position = rng.normal(0.0, 0.02, (frames, voxels, 3)) + rng.normal(0.0, 5.0, (frames, 1, 3))
    quaternion = rng.normal(size=(frames, voxels, 4))
    quaternion /= np.linalg.norm(quaternion, axis=2, keepdims=True)
    return PoseFrames(np.arange(frames) * 0.1, np.arange(frames) // 3, position, quaternion)


def _rotation_angle_between(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Angle (rad) of the rotation taking q0 to q1: 2·acos|⟨q0, q1⟩| for unit quaternions."""
    return 2.0 * np.arccos(np.clip(np.abs(np.sum(q0 * q1, axis=-1)), 0.0, 1.0))


def test_positions_come_back_within_the_stated_bound_far_from_the_origin() -> None:
    frames = _random_frames(np.random.default_rng(1))
    again = decode_frames(encode_frames(frames))
    error = np.abs(again.voxel_position_m - frames.voxel_position_m).max(axis=(1, 2))
    bound = position_error_bound_m(frames)
    assert np.all(error <= bound * (1 + 1e-9) + 1e-15)
    # int16 over a ±4 s.d. spread of 2 cm: a few micrometres, whatever the 5 m travel.
    assert bound.max() < 5e-6


def test_orientations_come_back_as_the_same_rotation() -> None:
    frames = _random_frames(np.random.default_rng(2))
    again = decode_frames(encode_frames(frames))
    # Each component is within 1/(2·32767); the angle between two unit quaternions that close is
    # below 2·|Δq| ≈ 1.2e-4 rad for four components.
    assert _rotation_angle_between(frames.voxel_orientation, again.voxel_orientation).max() < 2e-4
    assert np.all(again.voxel_orientation[..., 0] >= 0.0)  # q and −q: one sign kept
    np.testing.assert_allclose(np.linalg.norm(again.voxel_orientation, axis=2), 1.0, atol=1e-12)


def test_times_and_steps_are_exact() -> None:
    frames = _random_frames(np.random.default_rng(3))
    again = decode_frames(encode_frames(frames))
    np.testing.assert_array_equal(again.time_s, frames.time_s)
    np.testing.assert_array_equal(again.step, frames.step)


def test_a_rigid_body_at_rest_is_exact() -> None:
    """A zero spread (one voxel) must not divide by zero."""
    position = np.full((2, 1, 3), 0.25)
    orientation = np.tile([1.0, 0.0, 0.0, 0.0], (2, 1, 1))
    frames = PoseFrames(np.array([0.0, 0.1]), np.array([0, 0]), position, orientation)
    again = decode_frames(encode_frames(frames))
    np.testing.assert_array_equal(again.voxel_position_m, position)
    np.testing.assert_array_equal(again.voxel_orientation, orientation)


def test_select_and_concatenate_keep_frames_in_order() -> None:
    frames = _random_frames(np.random.default_rng(4))
    joined = PoseFrames.concatenate([frames.select(slice(0, 3)), frames.select(slice(3, None))])
    np.testing.assert_array_equal(joined.voxel_position_m, frames.voxel_position_m)
    np.testing.assert_array_equal(joined.step, frames.step)


def test_mismatched_shapes_are_refused() -> None:
    with pytest.raises(ValueError, match="voxel_orientation"):
        PoseFrames(np.zeros(2), np.zeros(2), np.zeros((2, 5, 3)), np.zeros((2, 4, 4)))


def test_an_explorations_steps_carry_frames_whose_last_is_the_end_state_within_the_bound() -> None:
    """Through the loop: each step's `poses`, stored (encoded) and read back, end where the
    body's own info says the step ended, within the bound the decoded frames carry; the rest
    pose is step 0 at time 0."""
    from exploration.builder import simulated_exploration
    from exploration.parameters import ExplorationParameters
    from sim.robots import load_robot

    parameters = ExplorationParameters(control_interval_s=0.25, sensor_scaling="fixed")
    exploration = simulated_exploration(load_robot("inchworm"), "sine", parameters, seed=1)
    exploration.reset(seed=1)
    rest = exploration.rest_poses
    assert rest is not None and rest.step.tolist() == [0] and rest.time_s.tolist() == [0.0]
    for expected_step in (1, 2, 3):
        record = exploration.step()
        assert record.poses is not None
        assert set(record.poses.step.tolist()) == {expected_step}
        again = decode_frames(encode_frames(record.poses))
        assert again.position_error_m is not None
        error = np.abs(again.voxel_position_m[-1] - record.info["voxel_position_m"]).max()
        assert error <= again.position_error_m[-1] * (1 + 1e-9)
        assert again.time_s[-1] == record.time_s
    exploration.body.close()
