"""Pose frames taken during a step: at the stated rate, exact states of the interval, and
changing no result bit for bit."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from sim.advance import advance, advance_with_poses
from sim.body import FRAME_RATE_FLOOR_HZ, FRAME_VOXEL_BUDGET_PER_S, BodyParams, SimBody, frame_rate
from sim.control import step_to
from sim.errors import SimInputError
from sim.model import build_model
from sim.robots import load_robot
from sim.state import VoxelState, initial_state

INTERVAL_S = 0.5  # a short control interval: 4,937 substeps of the inchworm


def stepped(params: BodyParams, steps: int = 3) -> list[tuple[np.ndarray, dict]]:
    body = SimBody("inchworm", params)
    results = [body.reset(seed=2)]
    rng = np.random.default_rng(5)
    results += [body.step(rng.uniform(-1, 1, body.n_motors)) for _ in range(steps)]
    return results


def test_frames_come_at_the_frame_rate_and_the_last_is_the_end_state() -> None:
    params = BodyParams(control_interval_s=INTERVAL_S, settle_s=0.1, frame_rate_hz=20.0)
    model = build_model(load_robot("inchworm"))
    results = stepped(params)
    for (_, before), (_, info) in itertools.pairwise(results):
        times = info["frame_time_s"]
        start = before["time_s"]  # the step begins where the one before ended
        # 0.05 s apart (to one time step of rounding), inside the interval, the last at its end.
        assert len(times) == 10
        np.testing.assert_allclose(np.diff(times), 0.05, atol=model.dt_s)
        assert start < times[0] <= start + 0.05 + model.dt_s
        assert times[-1] == pytest.approx(info["time_s"], abs=1e-12)
        np.testing.assert_array_equal(info["frame_voxel_position_m"][-1], info["voxel_position_m"])
        np.testing.assert_array_equal(
            info["frame_voxel_orientation"][-1], info["voxel_orientation"]
        )


def test_the_rest_pose_is_the_state_after_reset() -> None:
    params = BodyParams(control_interval_s=INTERVAL_S, settle_s=0.1)
    _, info = stepped(params, steps=0)[0]
    assert info["frame_time_s"].tolist() == [0.0]
    np.testing.assert_array_equal(info["frame_voxel_position_m"][0], info["voxel_position_m"])


def test_each_frame_is_the_state_of_an_interval_cut_at_its_time() -> None:
    """Independent truth: advancing a copy of the start state for exactly a frame's time (the
    same ramp control, whose timing depends on the time since the interval's start only)."""
    model = build_model(load_robot("inchworm"))
    start = initial_state(model)
    start.voxel_position[:] += np.random.default_rng(4).normal(0.0, 1e-4, (model.voxel_count, 3))
    control = step_to(np.ones(3), np.array([1.2, 0.8, 1.1]), 0.1)
    state = start.copy()
    _, poses = advance_with_poses(model, state, control, 0.3, 0.1)
    assert np.all(np.diff(poses.time_s) <= 0.1) and poses.time_s[-1] == state.time
    for frame, time_s in enumerate(poses.time_s):
        cut = start.copy()
        advance(model, cut, control, time_s)
        np.testing.assert_array_equal(poses.voxel_position_m[frame], cut.voxel_position)
        np.testing.assert_array_equal(poses.voxel_orientation[frame], cut.voxel_orientation)


def test_recording_changes_no_result_bit_for_bit() -> None:
    recorded = stepped(BodyParams(control_interval_s=INTERVAL_S, settle_s=0.1))
    plain = stepped(BodyParams(control_interval_s=INTERVAL_S, settle_s=0.1, frame_rate_hz=None))
    for (sensors_a, info_a), (sensors_b, info_b) in zip(recorded, plain, strict=True):
        assert np.array_equal(sensors_a, sensors_b)
        for key in ("voxel_position_m", "voxel_orientation", "sensor_samples", "com_samples_m"):
            assert np.array_equal(info_a[key], info_b[key]), key
        assert "frame_time_s" not in info_b or len(info_b["frame_time_s"]) == 1  # rest only


def test_advance_with_poses_leaves_the_state_as_advance_does() -> None:
    model = build_model(load_robot("legged"))
    control = step_to(np.ones(model.cell_count), np.full(model.cell_count, 1.15), 0.05)
    plain, framed = initial_state(model), initial_state(model)
    samples = advance(model, plain, control, 0.2, 0.01, chunk=333)
    framed_samples, poses = advance_with_poses(model, framed, control, 0.2, 0.03, 0.01, chunk=333)
    for name, a, b in zip(VoxelState._fields, plain, framed, strict=True):
        assert np.array_equal(a, b), name
    for a, b in zip(samples, framed_samples, strict=True):
        assert np.array_equal(a, b)
    # 0.2 s at most 0.03 s apart: 7 frames, evenly spread to a time step.
    assert len(poses.time_s) == 7
    np.testing.assert_allclose(np.diff(poses.time_s), 0.2 / 7, atol=model.dt_s)
    assert poses.time_s[-1] == framed.time


def test_large_robots_are_recorded_at_a_lower_rate_never_below_the_floor() -> None:
    params = BodyParams()
    assert frame_rate(params, 72) == 20.0
    assert frame_rate(params, 2 * FRAME_VOXEL_BUDGET_PER_S // 20) == pytest.approx(10.0)
    assert frame_rate(params, 10**7) == FRAME_RATE_FLOOR_HZ
    assert frame_rate(params.replace(frame_rate_hz=None), 72) is None
    with pytest.raises(SimInputError, match="frame_rate_hz"):
        BodyParams(frame_rate_hz=5.0)
