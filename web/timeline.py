"""The viewer's time slider: re-watch the recorded voxel poses of the session on view.

    timeline = Timeline(gui, manager)       # its controls, in the dashboard's session tab
    timeline.show_session(record)           # the viewer's thread, when the view changes
    timeline.refresh(record)                # ... every sync: new steps of a running session
    pose = timeline.pose(wall_dt_s, live_frames)   # ... every render tick; None: draw live

The slider runs over the session's recorded time (s, since its run began: 0 is the rest pose,
each control step ends at its recorded `time_s`). It starts **live**: the slider's end follows
the newest step and the scene shows the live frames as before. Dragging the slider, a step
button or a pattern jump leaves live mode and shows the recording: the frame nearest the
slider's time while scrubbing, frames interpolated while playing at the chosen speed (0.25×–8×
of the robot's own time). "− step" / "+ step" move to the end of the previous / next control
step; "live" returns to the newest step. The frames come from `SessionManager.recording`, one
step at a time (a few steps kept), so a long run costs no more memory than a short one.

A rig session records no voxel poses: its timeline says so and shows nothing. The controls only
change what this viewer shows, never a session, so they need no token (as the view folder).
"""

from __future__ import annotations

import bisect
import math
import threading
from collections import OrderedDict
from dataclasses import dataclass
from typing import Literal

import numpy as np
import viser

from exploration.recording import PoseFrames
from server.errors import ServiceError
from server.records import SessionRecord
from server.schemas import PatternPublic
from server.sessions import SessionManager
from server.states import LIVE
from web.playback import Pose

SPEEDS: dict[str, float] = {"0.25×": 0.25, "0.5×": 0.5, "1×": 1.0, "2×": 2.0, "4×": 4.0, "8×": 8.0}
"""Playback speeds: robot seconds per wall second."""
SLIDER_STEP_S = 0.01
"""The slider's resolution (s): finer than the ≥ 10 Hz frames, so every frame can be reached."""
CACHED_STEPS = 8
"""Decoded steps kept (the one shown, its neighbours, a few behind while playing)."""
NO_JUMP = "(jump to a pattern)"
MAX_JUMPS = 40
"""The most pattern occurrences the jump list offers (first occurrences first)."""
Control = Literal["− step", "play", "pause", "+ step"]
CONTROLS: tuple[Control, ...] = ("− step", "play", "pause", "+ step")


@dataclass
class _Clock:
    """Where the timeline stands: live, or a time in the recording (and playing or not)."""

    live: bool = True
    playing: bool = False
    speed: float = 1.0
    time_s: float = 0.0


class Timeline:
    """The time slider and its controls, and the recorded poses they show (module docstring).

    Args:
        gui: where to add the controls (call inside the folder they belong in).
        manager: the session manager, the recording's one source.
    """

    def __init__(self, gui: viser.GuiApi, manager: SessionManager) -> None:
        self._manager = manager
        self._lock = threading.Lock()
        self._clock = _Clock()
        self._session: SessionRecord | None = None
        self._step_end_s: list[float] = [0.0]  # step k ends at _step_end_s[k]; step 0: rest
        self._motors: list[np.ndarray] = [np.zeros(0)]
        self._cache: OrderedDict[int, PoseFrames] = OrderedDict()
        self._jumps: dict[str, int] = {}
        self._shown_text = ""
        self._shown_step = 0
        self.slider = gui.add_slider(
            "time (s)", 0.0, 1.0, SLIDER_STEP_S, 0.0, hint="drag to re-watch the recording"
        )
        self.controls = gui.add_button_group("replay", CONTROLS)
        self.live_button = gui.add_button("live", icon=viser.Icon.PLAYER_TRACK_NEXT)
        self.speed = gui.add_dropdown("speed", tuple(SPEEDS), initial_value="1×")
        self.jump = gui.add_dropdown("pattern", (NO_JUMP,), initial_value=NO_JUMP)
        self.status = gui.add_markdown("● live")
        self.slider.on_update(self._slid)
        self.controls.on_click(self._clicked)
        self.live_button.on_click(lambda _: self.go_live())
        self.speed.on_update(lambda _: self._set_speed(self.speed.value))
        self.jump.on_update(self._jumped)

    # --- the controls (viser's thread pool; also the API of tests) -------------------------

    def scrub(self, time_s: float) -> None:
        """Leave live mode and show the recording at `time_s` (clamped to what is recorded)."""
        with self._lock:
            self._clock.live = False
            self._clock.time_s = self._clamped(time_s)

    def step_by(self, steps: int) -> None:
        """Leave live mode and move `steps` control-step ends forward (back, when negative),
        paused: from inside a step, one back is the end of the step before."""
        with self._lock:
            ends = self._step_end_s
            time_s = self._clock.time_s
            boundary = bisect.bisect_right(ends, time_s + SLIDER_STEP_S / 2) - 1  # last end ≤ t
            on_boundary = abs(time_s - ends[boundary]) <= SLIDER_STEP_S / 2
            target = boundary + steps + (1 if steps < 0 and not on_boundary else 0)
            target = min(max(target, 0), len(ends) - 1)
            self._clock.live = False
            self._clock.playing = False
            self._clock.time_s = ends[target]

    def play(self, playing: bool = True) -> None:
        """Play (or pause) the recording from where the timeline stands."""
        with self._lock:
            if self._clock.live and playing:
                return  # live already moves
            self._clock.playing = playing

    def go_live(self) -> None:
        """Back to live: the newest step, the live frames."""
        with self._lock:
            self._clock.live = True
            self._clock.playing = False

    def jump_to_step(self, step: int) -> None:
        """Leave live mode and play from the start of control step `step` (the end of the one
        before)."""
        with self._lock:
            before = min(max(step - 1, 0), len(self._step_end_s) - 1)
            self._clock.live = False
            self._clock.time_s = self._step_end_s[before]
            self._clock.playing = True

    @property
    def live(self) -> bool:
        """Whether the timeline follows the newest step."""
        return self._clock.live

    @property
    def time_s(self) -> float:
        """The recorded time the timeline stands at (s)."""
        return self._clock.time_s

    def _slid(self, event: viser.GuiEvent) -> None:
        if event.client is None:
            return  # the viewer moved it
        self.scrub(float(self.slider.value))

    def _clicked(self, event: viser.GuiEvent) -> None:
        match self.controls.value:
            case "− step":
                self.step_by(-1)
            case "+ step":
                self.step_by(1)
            case "play":
                self.play(True)
            case "pause":
                self.play(False)

    def _set_speed(self, label: str) -> None:
        with self._lock:
            self._clock.speed = SPEEDS.get(label, 1.0)

    def _jumped(self, event: viser.GuiEvent) -> None:
        if event.client is None:
            return
        step = self._jumps.get(self.jump.value)
        if step is not None:
            self.jump_to_step(step)

    # --- the viewer's thread ----------------------------------------------------------------

    def show_session(self, record: SessionRecord | None) -> None:
        """A new session on view: live, its recorded steps read afresh."""
        with self._lock:
            self._session = record
            self._clock = _Clock(speed=self._clock.speed)
            self._step_end_s = [0.0]
            self._motors = [np.zeros(0)]
            self._cache.clear()
            self._jumps = {}
        self.jump.options = (NO_JUMP,)
        if record is not None:
            self.refresh(record)

    def refresh(self, record: SessionRecord) -> None:
        """Take in the steps recorded since the last call; keep the slider's range and, when
        live, its value at the newest step."""
        if self._session is None or record.id != self._session.id:
            return
        known = len(self._step_end_s) - 1
        new = record.steps_done - known
        steps = self._manager.recent_steps(record.id, new) if new > 0 else []
        with self._lock:
            self._session = record
            for stored in steps:
                if stored.step == len(self._step_end_s):
                    self._step_end_s.append(stored.time_s)
                    self._motors.append(stored.motors)
        end = self._step_end_s[-1]
        top = max(SLIDER_STEP_S, math.ceil(end / SLIDER_STEP_S) * SLIDER_STEP_S)
        if not math.isclose(self.slider.max, top):
            self.slider.max = top
        if self._clock.live:
            self._set_slider(end)
        self._show_status()

    def show_patterns(self, patterns: list[PatternPublic]) -> None:
        """Offer the occurrences of `patterns` (the patterns table's rows) as jump targets."""
        jumps: dict[str, int] = {}
        for pattern in patterns:
            for occurrence in pattern.occurrences:
                if len(jumps) < MAX_JUMPS:
                    label = (
                        f"{pattern.key} · steps {occurrence.start_step}–{occurrence.end_step - 1}"
                    )
                    jumps[label] = occurrence.start_step
        self._jumps = jumps
        options = (NO_JUMP, *jumps)
        if tuple(self.jump.options) != options:
            self.jump.options = options

    def pose(self, wall_dt_s: float, live_frames: bool) -> Pose | None:
        """What to draw now: None to draw the live frames (live mode with frames on the bus),
        else the recorded pose at the timeline's time, advanced by `wall_dt_s` when playing."""
        with self._lock:
            clock = self._clock
            if clock.live and live_frames:
                return None
            end = self._step_end_s[-1]
            if clock.live:
                clock.time_s = end  # a finished session: its last recorded pose
            elif clock.playing:
                clock.time_s = min(clock.time_s + wall_dt_s * clock.speed, end)
                running = self._session is not None and self._session.state in LIVE
                if clock.time_s >= end and not running:
                    clock.playing = False
            time_s, interpolate = clock.time_s, clock.playing
        pose = self._pose_at(time_s, interpolate)
        if pose is not None:
            self._shown_step = pose.step
        if not self._clock.live:
            self._set_slider(time_s)
        self._show_status()
        return pose

    # --- inside -----------------------------------------------------------------------------

    def _pose_at(self, time_s: float, interpolate: bool) -> Pose | None:
        """The recorded pose at `time_s`: the nearest frame, or (playing) the frames around it
        blended."""
        step = self._step_at(time_s)
        frames = self._frames(step)
        if frames is None:
            return None
        times = frames.time_s
        previous = self._frames(step - 1) if step > 0 and time_s < times[0] else None
        if previous is not None:  # between the step's start and its first frame
            frames = PoseFrames.concatenate([previous.select(slice(-1, None)), frames])
            times = frames.time_s
        after = int(np.searchsorted(times, time_s))
        if after <= 0 or after >= len(times):
            index = 0 if after <= 0 else len(times) - 1
            return self._frame_pose(frames, index)
        before = after - 1
        if not interpolate:
            nearest = before if time_s - times[before] <= times[after] - time_s else after
            return self._frame_pose(frames, nearest)
        fraction = (time_s - times[before]) / (times[after] - times[before])
        position = (1 - fraction) * frames.voxel_position_m[before]
        position += fraction * frames.voxel_position_m[after]
        q0, q1 = frames.voxel_orientation[before], frames.voxel_orientation[after]
        q1 = np.where(np.sum(q0 * q1, axis=1, keepdims=True) < 0, -q1, q1)
        quaternion = (1 - fraction) * q0 + fraction * q1
        quaternion /= np.linalg.norm(quaternion, axis=1, keepdims=True)
        return self._make_pose(time_s, int(frames.step[after]), position, quaternion)

    def _frame_pose(self, frames: PoseFrames, index: int) -> Pose:
        return self._make_pose(
            float(frames.time_s[index]),
            int(frames.step[index]),
            frames.voxel_position_m[index],
            frames.voxel_orientation[index],
        )

    def _make_pose(
        self, time_s: float, step: int, position: np.ndarray, orientation: np.ndarray
    ) -> Pose:
        # The trail and the camera follow the live run only (NaN centre of mass): scrubbing
        # back must not draw a trail back and forth.
        motors = self._motors[step] if step < len(self._motors) else np.zeros(0)
        return Pose(time_s, step, position, orientation, motors, np.full(3, np.nan))

    def _frames(self, step: int) -> PoseFrames | None:
        """The decoded frames of one step (cached), None where none are recorded."""
        with self._lock:
            if step in self._cache:
                self._cache.move_to_end(step)
                return self._cache[step]
            session = self._session
        if session is None or session.backend == "rig":
            return None
        try:
            frames = self._manager.recording(session.id, step, step)
        except ServiceError:
            frames = None
        if frames is None:
            return None  # not cached: the step's poses may yet be stored (the rest pose)
        with self._lock:
            self._cache[step] = frames
            while len(self._cache) > CACHED_STEPS:
                self._cache.popitem(last=False)
        return frames

    def _step_at(self, time_s: float) -> int:
        """The control step a time belongs to: the first whose end is at or after it, to
        within half a slider step (a slider value that rounds a step's end is that end)."""
        ends = self._step_end_s
        return min(bisect.bisect_left(ends, time_s - SLIDER_STEP_S / 2), len(ends) - 1)

    def _clamped(self, time_s: float) -> float:
        return min(max(float(time_s), 0.0), self._step_end_s[-1])

    def _set_slider(self, time_s: float) -> None:
        value = round(time_s / SLIDER_STEP_S) * SLIDER_STEP_S
        value = min(value, self.slider.max)
        if not math.isclose(float(self.slider.value), value, abs_tol=SLIDER_STEP_S / 2):
            self.slider.value = value  # type: ignore[misc]  # viser types it read-only; its setter syncs

    def _show_status(self) -> None:
        session = self._session
        if session is not None and session.backend == "rig":
            text = "The lab rig records no voxel poses: its steps are in the plots."
        else:
            clock = self._clock
            step = self._shown_step
            newest = len(self._step_end_s) - 1
            if clock.live:
                text = f"● **live** · step {newest}"
            else:
                state = "▶ playing" if clock.playing else "❚❚ paused"
                text = (
                    f"{state} · step {step} of {newest} · t = {clock.time_s:.2f} s · "
                    f"{self.speed.value}"
                )
        if text != self._shown_text:
            self._shown_text = text
            self.status.content = text
