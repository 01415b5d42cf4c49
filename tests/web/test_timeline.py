"""The time slider without a browser: over a finished 6-step session it shows the recorded
pose of a scrubbed time, steps by whole control steps, jumps to a pattern's start, plays at a
speed and stops at the end, and goes back to live."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from server.frames import FrameBus
from server.schemas import OccurrencePublic, PatternPublic, SessionCreate
from server.sessions import SessionManager
from server.settings import Settings
from server.states import SessionState
from server.storage import Storage
from tests.web.browser import wait_for
from web.viewer import Viewer

TIMEOUT_S = 60.0
STEPS = 6
INTERVAL_S = 0.25


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[SessionManager, str]]:
    settings = Settings(data_dir=Path(tmp_path_factory.mktemp("timeline")))
    storage = Storage(settings.database_path)
    manager = SessionManager(storage, FrameBus(), settings)
    manager.start()
    parameters = {"steps": STEPS, "control_interval_s": INTERVAL_S, "sensor_scaling": "fixed"}
    record = manager.create(SessionCreate(robot="inchworm", seed=2, parameters=parameters))
    manager.start_session(record.id)
    wait_for(
        lambda: manager.get(record.id).state == SessionState.FINISHED, TIMEOUT_S, "the run's end"
    )
    yield manager, record.id
    manager.close()
    storage.close()


@pytest.fixture
def viewer(finished: tuple[SessionManager, str]) -> Iterator[Viewer]:
    manager, session_id = finished
    viewer = Viewer(manager, manager.bus, port=0, render_without_browser=True).start()
    viewer.select(session_id)
    wait_for(lambda: viewer.session_id == session_id, TIMEOUT_S, "the session view")
    yield viewer
    viewer.stop()


def stored_last_frame(manager: SessionManager, session_id: str, step: int) -> np.ndarray:
    """The recorded pose at the end of `step`, read from storage (the independent record)."""
    frames = manager.storage.pose_frames(session_id, step, step)
    assert frames is not None
    return frames.voxel_position_m[-1]


def drawn(viewer: Viewer) -> np.ndarray:
    assert viewer._view is not None
    return np.asarray(viewer._view.scene.voxels.batched_positions, dtype=np.float64)


def wait_drawn(viewer: Viewer, expected: np.ndarray, what: str) -> None:
    # float32 in the scene: within 1e-7 m of the recorded (metre-scale) positions.
    wait_for(lambda: np.allclose(drawn(viewer), expected, rtol=0, atol=2e-7), TIMEOUT_S, what)


def step_end_s(manager: SessionManager, session_id: str, step: int) -> float:
    return manager.storage.steps(session_id, step - 1, 1)[0].time_s


def test_scrubbing_shows_the_recorded_pose_of_that_time(viewer, finished) -> None:
    manager, session_id = finished
    timeline = viewer._dashboard.timeline
    wait_for(lambda: timeline.slider.max >= STEPS * INTERVAL_S - 0.01, TIMEOUT_S, "the range")
    for step in (2, 5, 0):
        timeline.scrub(step_end_s(manager, session_id, step) if step else 0.0)
        assert not timeline.live
        wait_drawn(viewer, stored_last_frame(manager, session_id, step), f"step {step}'s pose")
    # The rest pose and the end of step 5 differ: the voxels moved as the slider did.
    assert np.abs(stored_last_frame(manager, session_id, 5) - drawn(viewer)).max() > 1e-5


def test_step_buttons_move_by_one_control_step(viewer, finished) -> None:
    manager, session_id = finished
    timeline = viewer._dashboard.timeline
    timeline.scrub(step_end_s(manager, session_id, 3))
    timeline.step_by(1)
    assert timeline.time_s == step_end_s(manager, session_id, 4)
    wait_drawn(viewer, stored_last_frame(manager, session_id, 4), "step 4's pose")
    timeline.step_by(-1)
    timeline.step_by(-1)
    assert timeline.time_s == step_end_s(manager, session_id, 2)
    timeline.scrub(step_end_s(manager, session_id, 2) + 0.1)  # inside step 3
    timeline.step_by(-1)  # back to the step's start: the end of step 2
    assert timeline.time_s == step_end_s(manager, session_id, 2)
    timeline.step_by(-10)
    assert timeline.time_s == 0.0
    timeline.step_by(99)
    assert timeline.time_s == step_end_s(manager, session_id, STEPS)


def test_a_pattern_jump_plays_from_its_start_and_stops_at_the_end(viewer, finished) -> None:
    manager, session_id = finished
    timeline = viewer._dashboard.timeline
    pattern = PatternPublic(
        key="1-2-3",
        period=3,
        total_cycles=1,
        occurrences=[OccurrencePublic(start_step=4, end_step=7, cycles=1)],
        motor_prototype=[[0.0, 0.0, 0.0]] * 3,
        travel_per_cycle_m=None,
        displacement_per_cycle_m=[None, None, None],
        sensor_motor_mi_bits=None,
        mi_estimator="gaussian",
    )
    timeline.show_patterns([pattern])
    assert timeline.jump.options == ("(jump to a pattern)", "1-2-3 · steps 4–6")
    timeline._set_speed("8×")
    timeline.jump_to_step(4)
    assert timeline.time_s == step_end_s(manager, session_id, 3)
    # Playing at 8× runs the remaining 0.75 s in about 0.1 s of wall time, then stops.
    wait_for(lambda: not timeline._clock.playing, TIMEOUT_S, "the play to reach the end")
    assert timeline.time_s == step_end_s(manager, session_id, STEPS)
    wait_drawn(viewer, stored_last_frame(manager, session_id, STEPS), "the last pose")


def test_live_returns_to_the_newest_step(viewer, finished) -> None:
    manager, session_id = finished
    timeline = viewer._dashboard.timeline
    timeline.scrub(0.0)
    wait_drawn(viewer, stored_last_frame(manager, session_id, 0), "the rest pose")
    timeline.go_live()
    assert timeline.live
    # Live draws the newest frame on the bus: the simulated end state of the last step.
    latest = manager.bus.latest(session_id)
    assert latest is not None and latest.step == STEPS
    wait_drawn(viewer, latest.voxel_position_m, "the newest pose")
    wait_for(
        lambda: abs(timeline.slider.value - step_end_s(manager, session_id, STEPS)) < 0.006,
        TIMEOUT_S,
        "the slider at the live end",
    )
