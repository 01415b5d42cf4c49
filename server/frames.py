"""Live frames of running sessions and the latest-wins bus that carries them.

A worker publishes one immutable `Frame` per control step; readers (the websocket stream, the
web viewer) never see a backlog, only the newest frame of each session, and publishing never
waits for them:

    bus = FrameBus()
    bus.publish(frame)                      # worker thread; O(1), never blocks on readers
    bus.latest(session_id)                  # newest frame of a session, or None
    subscription = bus.subscribe()          # every session; bus.subscribe(session_id): one
    frames = subscription.wait(timeout=1)   # newest unseen frame of each session, [] on timeout
    stop = bus.listen(callback)             # callback(frame) after each publish (must not block)
    frame.json_text(voxels=False)           # the stream's message: encoded once, then cached
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np


def _frozen(values: Any) -> np.ndarray:
    array = np.array(values, dtype=np.float64)
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class Frame:
    """The state of a session after one control step (read-only arrays, physical units).

    Attributes:
        session_id: the session.
        step: 1-based control step.
        time_s: body time at the end of the step (s).
        sensors: sensor vector (channel table of the session).
        motors: motor vector sent during the step, in [-1, 1].
        stats: the controller's statistics (TiPI estimate, ...).
        com_position_m: centre of mass (m).
        voxel_position_m: (n_voxels, 3) voxel centres (m).
        voxel_orientation: (n_voxels, 4) voxel orientations (unit quaternions, w first).
        fell_over_step: the step at which the robot fell over (`analysis.posture`), or None
            while it has not.
        published_at: monotonic clock when it was published (s).
    """

    session_id: str
    step: int
    time_s: float
    sensors: np.ndarray
    motors: np.ndarray
    stats: dict[str, float]
    com_position_m: np.ndarray
    voxel_position_m: np.ndarray
    voxel_orientation: np.ndarray
    fell_over_step: int | None = None
    published_at: float = 0.0

    @classmethod
    def of(cls, session_id: str, step: int, time_s: float, **arrays: Any) -> Frame:
        """A frame holding read-only copies of `sensors`, `motors`, `com_position_m`,
        `voxel_position_m`, `voxel_orientation`, a copy of `stats` and `fell_over_step`."""
        return cls(
            session_id=session_id,
            step=step,
            time_s=float(time_s),
            sensors=_frozen(arrays["sensors"]),
            motors=_frozen(arrays["motors"]),
            stats=dict(arrays.get("stats", {})),
            com_position_m=_frozen(arrays["com_position_m"]),
            voxel_position_m=_frozen(arrays["voxel_position_m"]),
            voxel_orientation=_frozen(arrays["voxel_orientation"]),
            fell_over_step=arrays.get("fell_over_step"),
            published_at=time.monotonic(),
        )

    def to_json(self, voxels: bool = False) -> dict[str, Any]:
        """A JSON-ready dict (non-finite numbers become null); voxel arrays only if asked."""
        message: dict[str, Any] = {
            "session_id": self.session_id,
            "step": self.step,
            "time_s": self.time_s,
            "sensors": _finite_list(self.sensors),
            "motors": _finite_list(self.motors),
            "stats": {name: _finite(value) for name, value in self.stats.items()},
            "com_position_m": _finite_list(self.com_position_m),
            "fell_over_step": self.fell_over_step,
        }
        if voxels:
            message["voxel_position_m"] = _finite_list(self.voxel_position_m)
            message["voxel_orientation"] = _finite_list(self.voxel_orientation)
        return message

    def json_text(self, voxels: bool = False) -> str:
        """`to_json(voxels)` as JSON text, encoded on first use and then cached on the frame, so
        a frame sent to many stream clients is encoded once (twice with and without voxels)."""
        return self._text_with_voxels if voxels else self._text

    @cached_property
    def _text(self) -> str:
        return _encode(self.to_json(voxels=False))

    @cached_property
    def _text_with_voxels(self) -> str:
        return _encode(self.to_json(voxels=True))


def _encode(message: dict[str, Any]) -> str:
    return json.dumps(message, separators=(",", ":"), ensure_ascii=False, allow_nan=False)


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _finite_list(array: np.ndarray) -> list[Any]:
    if array.ndim == 0:
        return _finite(float(array))  # type: ignore[return-value]
    if np.isfinite(array).all():
        return array.tolist()
    return [_finite_list(row) if array.ndim > 1 else _finite(float(row)) for row in array]


class FrameBus:
    """Holds the newest frame of each session; wakes subscribers when one arrives."""

    def __init__(self) -> None:
        self._changed = threading.Condition()
        self._latest: dict[str, Frame] = {}
        self._version: dict[str, int] = {}
        self._listeners: tuple[Callable[[Frame], None], ...] = ()

    def publish(self, frame: Frame) -> None:
        """Make `frame` its session's newest frame (replacing any unread one), then call the
        listeners with it."""
        with self._changed:
            self._latest[frame.session_id] = frame
            self._version[frame.session_id] = self._version.get(frame.session_id, 0) + 1
            self._changed.notify_all()
            listeners = self._listeners
        for listener in listeners:
            listener(frame)

    def listen(self, listener: Callable[[Frame], None]) -> Callable[[], None]:
        """Call `listener(frame)` on the publishing thread after each publish, until the
        returned function is called. A listener must return at once and never raise (e.g.
        hand the frame to an event loop with `loop.call_soon_threadsafe`)."""
        with self._changed:
            self._listeners = (*self._listeners, listener)

        def stop() -> None:
            with self._changed:
                self._listeners = tuple(x for x in self._listeners if x is not listener)

        return stop

    def latest(self, session_id: str) -> Frame | None:
        """The newest frame of a session, or None if it has published none."""
        with self._changed:
            return self._latest.get(session_id)

    def forget(self, session_id: str) -> None:
        """Drop a (deleted) session's frame."""
        with self._changed:
            self._latest.pop(session_id, None)

    def subscribe(self, session_id: str | None = None) -> Subscription:
        """A reader of one session's frames, or of every session's when `session_id` is None.
        Frames already on the bus count as unseen."""
        return Subscription(self, session_id)

    def _unseen(self, session_id: str | None, seen: dict[str, int]) -> list[Frame]:
        ids = [session_id] if session_id is not None else list(self._version)
        fresh = [i for i in ids if self._version.get(i, 0) > seen.get(i, 0)]
        for i in fresh:
            seen[i] = self._version[i]
        return [self._latest[i] for i in fresh if i in self._latest]


class Subscription:
    """What `FrameBus.subscribe` returns: `wait` for the newest frames not yet seen."""

    def __init__(self, bus: FrameBus, session_id: str | None) -> None:
        self._bus = bus
        self._session_id = session_id
        self._seen: dict[str, int] = {}

    def wait(self, timeout: float) -> list[Frame]:
        """The newest unseen frame of each subscribed session (at most one per session, never a
        backlog), waiting up to `timeout` seconds for one; [] if none came."""
        bus = self._bus
        with bus._changed:
            frames = bus._unseen(self._session_id, self._seen)
            deadline = time.monotonic() + timeout
            while not frames:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or not bus._changed.wait(remaining):
                    return bus._unseen(self._session_id, self._seen)
                frames = bus._unseen(self._session_id, self._seen)
            return frames
