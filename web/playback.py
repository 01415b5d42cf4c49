"""Smooth playback of one session's frames on the wall clock.

The simulator publishes one frame per control step (2 s of robot time, a fraction of a second of
wall time), so showing frames as they come would jump. `Playback` keeps the last frames of a
session and a display clock in robot time; every render tick it advances the clock and returns
the voxels interpolated between the two frames around it:

    playback = Playback()
    playback.add(frame)                      # as frames arrive (latest wins on the bus)
    pose = playback.advance(1 / 30, "simulator pace")  # every render tick; None: no frame yet

Modes (the viewer's "live pace"): "simulator pace" follows the newest frame one control step
behind, at the simulator's own pace (measured from the frames' publish times), so the motion is
smooth and never lags further; "real time" plays robot time at wall-clock speed, skipping ahead
when the buffer runs out. The time slider's "live" button is another control: it leaves the
recording for the live frames, which then play at this pace.
"""

from __future__ import annotations

import bisect
from collections import deque
from dataclasses import dataclass
from typing import Literal

import numpy as np

from server.frames import Frame

PlaybackMode = Literal["simulator pace", "real time"]
PLAYBACK_MODES: tuple[PlaybackMode, ...] = ("simulator pace", "real time")

BUFFER_BYTES = 16_000_000
"""Voxel data kept per session for playback (bounds memory for big robots)."""
MAX_BUFFERED_FRAMES = 256
MIN_BUFFERED_FRAMES = 4
RATE_SMOOTHING = 0.3
"""Weight of the newest frame in the running estimate of the simulator's pace."""
LIVE_LAG_INTERVALS = 1.0
"""How far live playback aims to stay behind the newest frame, in frame intervals."""
LAG_GAIN = 0.25
"""How strongly live playback speeds up (slows down) when it is behind (ahead of) that aim."""
MAX_LAG_INTERVALS = 3.0
"""Live playback further behind than this many frame intervals jumps ahead."""


@dataclass(frozen=True, eq=False)
class Pose:
    """What to draw at one instant of robot time.

    Attributes:
        time_s: robot time shown (s).
        step: the control step in progress at `time_s` (the frame being approached).
        voxel_position_m: (n, 3) voxel centres (m).
        voxel_orientation: (n, 4) unit quaternions (w, x, y, z).
        motors: motor vector acting at `time_s`, in [-1, 1].
        com_position_m: (3,) centre of mass (m).
    """

    time_s: float
    step: int
    voxel_position_m: np.ndarray
    voxel_orientation: np.ndarray
    motors: np.ndarray
    com_position_m: np.ndarray


def pose_of(frame: Frame) -> Pose:
    """The pose a frame shows on its own."""
    return Pose(
        frame.time_s,
        frame.step,
        frame.voxel_position_m,
        frame.voxel_orientation,
        frame.motors,
        frame.com_position_m,
    )


def interpolate(before: Frame, after: Frame, fraction: float) -> Pose:
    """The pose a `fraction` in [0, 1] of the way from `before` to `after`.

    Positions are interpolated linearly, orientations by normalised linear interpolation of the
    quaternions (taking the shorter way round): exact at both ends, smooth in between.
    """
    f = float(np.clip(fraction, 0.0, 1.0))
    position = (1.0 - f) * before.voxel_position_m + f * after.voxel_position_m
    q0, q1 = before.voxel_orientation, after.voxel_orientation
    same_hemisphere = np.where(np.sum(q0 * q1, axis=1, keepdims=True) < 0.0, -1.0, 1.0)
    orientation = (1.0 - f) * q0 + f * same_hemisphere * q1
    norms = np.linalg.norm(orientation, axis=1, keepdims=True)
    orientation = orientation / np.where(norms > 0.0, norms, 1.0)
    com = (1.0 - f) * before.com_position_m + f * after.com_position_m
    time_s = (1.0 - f) * before.time_s + f * after.time_s
    return Pose(time_s, after.step, position, orientation, after.motors, com)


def buffer_capacity(voxel_count: int) -> int:
    """How many frames of a robot with `voxel_count` voxels the playback keeps."""
    frame_bytes = max(1, voxel_count) * 7 * 8
    return int(np.clip(BUFFER_BYTES // frame_bytes, MIN_BUFFERED_FRAMES, MAX_BUFFERED_FRAMES))


class Playback:
    """The recent frames of one session and a display clock running over them."""

    def __init__(self, capacity: int | None = None) -> None:
        self._capacity = capacity
        self._frames: deque[Frame] = deque()
        self._times: deque[float] = deque()
        self._clock_s: float | None = None
        self._pace: float | None = None
        """Robot seconds the simulator runs per wall second (running estimate)."""
        self._interval_s: float | None = None
        """Robot seconds between consecutive frames (running estimate)."""

    @property
    def latest(self) -> Frame | None:
        """The newest frame received, or None."""
        return self._frames[-1] if self._frames else None

    @property
    def frame_count(self) -> int:
        """Frames held now (bounded by the capacity)."""
        return len(self._frames)

    @property
    def clock_s(self) -> float | None:
        """Robot time shown by the last `advance`, or None before the first frame."""
        return self._clock_s

    def add(self, frame: Frame) -> None:
        """Take a newer frame; an older or equal step (a restarted run) starts over."""
        latest = self.latest
        if latest is not None and (
            frame.step <= latest.step
            or frame.voxel_position_m.shape != latest.voxel_position_m.shape
        ):
            self.clear()
            latest = None
        if latest is not None:
            self._learn_pace(latest, frame)
        capacity = self._capacity or buffer_capacity(frame.voxel_position_m.shape[0])
        self._frames.append(frame)
        self._times.append(frame.time_s)
        while len(self._frames) > capacity:
            self._frames.popleft()
            self._times.popleft()
        if self._clock_s is None:
            self._clock_s = frame.time_s

    def clear(self) -> None:
        """Forget every frame and the clock."""
        self._frames.clear()
        self._times.clear()
        self._clock_s = None
        self._pace = None
        self._interval_s = None

    def advance(self, wall_dt_s: float, mode: PlaybackMode = "simulator pace") -> Pose | None:
        """Move the display clock on by `wall_dt_s` of wall time; the pose it shows now."""
        if not self._frames or self._clock_s is None:
            return None
        oldest, newest = self._times[0], self._times[-1]
        clock = self._clock_s + max(0.0, wall_dt_s) * self._speed(mode, newest)
        if mode == "simulator pace" and self._interval_s is not None:
            clock = max(clock, newest - MAX_LAG_INTERVALS * self._interval_s)
        self._clock_s = float(np.clip(clock, oldest, newest))
        return self._pose_at(self._clock_s)

    def _speed(self, mode: PlaybackMode, newest_s: float) -> float:
        if mode == "real time":
            return 1.0
        if self._pace is None or self._interval_s is None or self._clock_s is None:
            return 0.0
        # Run at the simulator's pace, nudged towards a constant lag behind the newest frame, so
        # the motion neither stops at each frame nor jumps when the next one comes.
        lag = (newest_s - self._clock_s) / self._interval_s
        correction = 1.0 + LAG_GAIN * (lag - LIVE_LAG_INTERVALS)
        return self._pace * float(np.clip(correction, 0.0, 2.0))

    def _learn_pace(self, previous: Frame, frame: Frame) -> None:
        robot_dt = frame.time_s - previous.time_s
        wall_dt = frame.published_at - previous.published_at
        if robot_dt <= 0.0:
            return
        self._interval_s = _smoothed(self._interval_s, robot_dt)
        if wall_dt > 0.0:
            self._pace = _smoothed(self._pace, robot_dt / wall_dt)

    def _pose_at(self, time_s: float) -> Pose:
        after = bisect.bisect_left(self._times, time_s)
        if after == 0:
            return pose_of(self._frames[0])
        if after >= len(self._frames):
            return pose_of(self._frames[-1])
        before_frame, after_frame = self._frames[after - 1], self._frames[after]
        span = after_frame.time_s - before_frame.time_s
        return interpolate(before_frame, after_frame, (time_s - before_frame.time_s) / span)


def _smoothed(estimate: float | None, sample: float) -> float:
    return (
        sample if estimate is None else (1.0 - RATE_SMOOTHING) * estimate + RATE_SMOOTHING * sample
    )
