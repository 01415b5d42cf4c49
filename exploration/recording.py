"""The pose recording of a simulated run: every voxel's position and orientation at a fixed
frame rate, quantised to 16 bits, so that any run can be watched again.

    frames = PoseFrames(time_s, step, voxel_position_m, voxel_orientation)
    blob = encode_frames(frames)            # what storage keeps, one blob per control step
    again = decode_frames(blob)             # positions within `position_error_bound_m` of before

Quantisation, per frame: positions are int16 offsets from the frame's mean voxel position in
units of (largest offset / 32767), so the error is at most half that unit whatever the robot's
size or how far it travelled; orientations are int16 quaternion components in units of 1/32767
with w ≥ 0 (q and −q are the same rotation). A frame of n voxels takes 14·n + 40 bytes before
the zlib compression of the container. Decoded frames carry their bound (`position_error_m`).

Orientation components come back within `ORIENTATION_ERROR` of the encoded unit quaternion's.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

QUANTUM_LEVELS = 32767
"""Largest magnitude of an int16 code."""

ORIENTATION_ERROR = 1.5 / QUANTUM_LEVELS
"""The most a decoded quaternion component differs from the encoded (normalised, w ≥ 0) one:
half a code from the rounding, and at most one more from the decoder's renormalisation (the
four roundings move the norm by at most one code)."""


@dataclass(frozen=True, eq=False)
class PoseFrames:
    """Voxel poses of f frames of one robot of n voxels.

    Attributes:
        time_s (f,): simulated time of each frame since the run's start (s).
        step (f,) int: the control step each frame belongs to (1 = the first step; 0 = at rest).
        voxel_position_m (f, n, 3): voxel centres in the world frame (m).
        voxel_orientation (f, n, 4): unit quaternions (w, x, y, z), voxel frame → world frame.
        position_error_m (f,) or None: for decoded frames, the most each position may differ
            from the one encoded (half the frame's quantum); None for frames not quantised.
    """

    time_s: np.ndarray
    step: np.ndarray
    voxel_position_m: np.ndarray
    voxel_orientation: np.ndarray
    position_error_m: np.ndarray | None = None

    def __post_init__(self) -> None:
        f = self.time_s.shape[0]
        if self.step.shape != (f,):
            raise ValueError(f"step: expected shape ({f},), got {self.step.shape}")
        if self.voxel_position_m.ndim != 3 or self.voxel_position_m.shape[::2] != (f, 3):
            shape = self.voxel_position_m.shape
            raise ValueError(f"voxel_position_m: expected (f, n, 3), got {shape}")
        n = self.voxel_position_m.shape[1]
        if self.voxel_orientation.shape != (f, n, 4):
            raise ValueError(
                f"voxel_orientation: expected ({f}, {n}, 4), got {self.voxel_orientation.shape}"
            )
        if self.position_error_m is not None and self.position_error_m.shape != (f,):
            raise ValueError(f"position_error_m: expected shape ({f},)")

    @property
    def frame_count(self) -> int:
        """Number of frames f."""
        return int(self.time_s.shape[0])

    @property
    def voxel_count(self) -> int:
        """Number of voxels n."""
        return int(self.voxel_position_m.shape[1])

    def select(self, index: np.ndarray | slice) -> PoseFrames:
        """The frames at `index` (a slice, an index array or a boolean mask)."""
        error = None if self.position_error_m is None else self.position_error_m[index]
        return PoseFrames(
            self.time_s[index],
            self.step[index],
            self.voxel_position_m[index],
            self.voxel_orientation[index],
            error,
        )

    @staticmethod
    def concatenate(parts: list[PoseFrames]) -> PoseFrames:
        """The frames of `parts` one after the other (at least one part)."""
        if not parts:
            raise ValueError("concatenate needs at least one part")
        errors = [p.position_error_m for p in parts]
        return PoseFrames(
            np.concatenate([p.time_s for p in parts]),
            np.concatenate([p.step for p in parts]),
            np.concatenate([p.voxel_position_m for p in parts]),
            np.concatenate([p.voxel_orientation for p in parts]),
            None if any(e is None for e in errors) else np.concatenate(errors),  # type: ignore[arg-type]
        )


FRAME_KEYS = ("frame_time_s", "frame_voxel_position_m", "frame_voxel_orientation")
"""The keys of a body's info dict that hold the pose frames of a step (`sim.body.SimBody`)."""


def pose_frames_of(info: Mapping[str, Any], step: int) -> PoseFrames | None:
    """The pose frames a body's info dict of control step `step` holds (0: the rest pose after
    reset), or None for a body that records none (the rig)."""
    if any(key not in info for key in FRAME_KEYS):
        return None
    time_s = np.asarray(info["frame_time_s"], dtype=np.float64)
    return PoseFrames(
        time_s,
        np.full(time_s.shape, step, dtype=np.int64),
        np.asarray(info["frame_voxel_position_m"], dtype=np.float64),
        np.asarray(info["frame_voxel_orientation"], dtype=np.float64),
    )


def position_error_bound_m(frames: PoseFrames) -> np.ndarray:
    """(f,) the largest position error `encode_frames` may make in each frame (m)."""
    offsets = frames.voxel_position_m - frames.voxel_position_m.mean(axis=1, keepdims=True)
    return 0.5 * _position_unit(offsets)


def encode_frames(frames: PoseFrames) -> bytes:
    """`frames` quantised and compressed into one self-describing blob."""
    origin = frames.voxel_position_m.mean(axis=1)
    offsets = frames.voxel_position_m - origin[:, None, :]
    unit = _position_unit(offsets)
    position_code = np.rint(offsets / unit[:, None, None]).astype(np.int16)
    quaternion = frames.voxel_orientation * np.where(frames.voxel_orientation[..., :1] < 0, -1, 1)
    norm = np.linalg.norm(quaternion, axis=2, keepdims=True)
    quaternion = quaternion / np.where(norm > 0, norm, 1.0)
    orientation_code = np.rint(quaternion * QUANTUM_LEVELS).astype(np.int16)
    buffer = io.BytesIO()
    np.savez_compressed(
        buffer,
        time_s=np.asarray(frames.time_s, dtype=np.float64),
        step=np.asarray(frames.step, dtype=np.int32),
        origin_m=origin.astype(np.float64),
        position_unit_m=unit.astype(np.float64),
        position_code=position_code,
        orientation_code=orientation_code,
    )
    return buffer.getvalue()


def decode_frames(blob: bytes) -> PoseFrames:
    """The frames an `encode_frames` blob holds (positions within the stated bound)."""
    with np.load(io.BytesIO(blob), allow_pickle=False) as data:
        unit = data["position_unit_m"]
        position = data["origin_m"][:, None, :] + data["position_code"] * unit[:, None, None]
        quaternion = data["orientation_code"].astype(np.float64) / QUANTUM_LEVELS
        norm = np.linalg.norm(quaternion, axis=2, keepdims=True)
        orientation = quaternion / np.where(norm > 0, norm, 1.0)
        return PoseFrames(
            data["time_s"], data["step"].astype(np.int64), position, orientation, 0.5 * unit
        )


ENCODED_ARRAYS = (
    "time_s",
    "step",
    "origin_m",
    "position_unit_m",
    "position_code",
    "orientation_code",
)
"""The arrays of an `encode_frames` blob, each with one row per frame."""


def join_encoded(blobs: list[bytes]) -> bytes:
    """One blob of the frames of `blobs` one after the other (at least one): their codes joined
    as they are, so nothing is quantised twice (the same as encoding the joined frames)."""
    if not blobs:
        raise ValueError("join_encoded needs at least one blob")
    parts: dict[str, list[np.ndarray]] = {name: [] for name in ENCODED_ARRAYS}
    for blob in blobs:
        with np.load(io.BytesIO(blob), allow_pickle=False) as data:
            for name in ENCODED_ARRAYS:
                parts[name].append(data[name])
    joined = {name: np.concatenate(parts[name]) for name in ENCODED_ARRAYS}
    buffer = io.BytesIO()
    np.savez_compressed(
        buffer,
        time_s=joined["time_s"],
        step=joined["step"],
        origin_m=joined["origin_m"],
        position_unit_m=joined["position_unit_m"],
        position_code=joined["position_code"],
        orientation_code=joined["orientation_code"],
    )
    return buffer.getvalue()


def _position_unit(offsets: np.ndarray) -> np.ndarray:
    """(f,) the position quantum of each frame: its largest offset over the int16 range."""
    largest = np.abs(offsets).reshape(offsets.shape[0], -1).max(axis=1, initial=0.0)
    return np.where(largest > 0, largest / QUANTUM_LEVELS, 1e-9)
