"""The viewer without a browser: it follows the newest session, takes frames into bounded
buffers, sends the frame's voxels to the scene, and its sliders use the REST PATCH code path
(`SessionManager.update_parameters`) in both directions."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from exploration.parameters import ExplorationParameters
from server.frames import Frame
from server.schemas import SessionCreate
from server.sessions import SessionManager
from server.storage import SessionRecord, StoredStep
from sim.robots import load_robot
from sim.voxcad import dump_vxa
from tests.web.browser import wait_for
from web.scene import voxel_colours
from web.viewer import Viewer

TIMEOUT_S = 15.0


@pytest.fixture
def session(manager: SessionManager) -> SessionRecord:
    return manager.create(SessionCreate(robot="inchworm", seed=1))


def start_viewer(manager: SessionManager, **options: object) -> Viewer:
    return Viewer(manager, manager.bus, port=0, **options).start()


def inchworm_frame(session_id: str, step: int, look_positions: np.ndarray) -> Frame:
    shift = np.array([0.001 * step, 0.0, 0.0])
    return Frame.of(
        session_id,
        step,
        2.0 * step,
        sensors=np.zeros(6),
        motors=np.array([np.sin(step), 0.5, -0.5]),
        stats={"tipi": 0.1 * step},
        com_position_m=look_positions.mean(axis=0) + shift,
        voxel_position_m=look_positions + shift,
        voxel_orientation=np.tile([1.0, 0.0, 0.0, 0.0], (len(look_positions), 1)),
    )


def test_the_viewer_binds_loopback_and_reports_its_port(manager: SessionManager) -> None:
    viewer = start_viewer(manager)
    try:
        assert viewer.port > 0
        assert viewer.url == f"http://127.0.0.1:{viewer.port}/"
    finally:
        viewer.stop()
    viewer.stop()  # idempotent


def test_with_no_browser_frames_are_taken_into_bounded_buffers_and_nothing_is_sent(
    manager: SessionManager, session: SessionRecord
) -> None:
    viewer = start_viewer(manager)
    try:
        wait_for(lambda: viewer.session_id == session.id, TIMEOUT_S, "the session view")
        view = viewer._view
        positions = view.look.voxel_initial_position_m
        for step in range(1, 1001):
            manager.bus.publish(inchworm_frame(session.id, step, positions))
        wait_for(
            lambda: view.playback.latest is not None and view.playback.latest.step == 1000,
            TIMEOUT_S,
            "the last frame",
        )  # (no frame taken yet on a busy machine: latest is None, and we wait on)
        assert view.playback.frame_count <= 256
        assert len(viewer._dashboard._plots._steps) <= 300
        assert viewer.frames_rendered == 0
    finally:
        viewer.stop()


def test_the_scene_shows_the_frame_voxels_and_their_actuation(
    manager: SessionManager, session: SessionRecord
) -> None:
    viewer = start_viewer(manager, render_without_browser=True)
    try:
        wait_for(lambda: viewer.session_id == session.id, TIMEOUT_S, "the session view")
        view = viewer._view
        frame = inchworm_frame(session.id, 1, view.look.voxel_initial_position_m)
        manager.bus.publish(frame)
        voxels = view.scene.voxels
        wait_for(
            lambda: np.allclose(voxels.batched_positions, frame.voxel_position_m, atol=1e-7),
            TIMEOUT_S,
            "the frame's voxel positions in the scene",
        )
        np.testing.assert_array_equal(voxels.batched_colors, voxel_colours(view.look, frame.motors))
        assert viewer.frames_rendered >= 1
    finally:
        viewer.stop()


def test_a_slider_and_a_patch_go_through_the_same_update(
    manager: SessionManager, session: SessionRecord
) -> None:
    viewer = start_viewer(manager)
    try:
        wait_for(lambda: viewer.session_id == session.id, TIMEOUT_S, "the session view")
        gui = viewer._dashboard
        noise = gui.sliders["noise"]
        stored = manager.get(session.id).parameters["noise"]
        wait_for(lambda: noise.value == pytest.approx(stored), TIMEOUT_S, "the stored noise")
        # A browser moving the slider: viser sets the value, then calls back with a client.
        noise.value = 0.3
        gui._slid(SimpleNamespace(client=object(), client_id=1), "noise")
        assert manager.get(session.id).parameters["noise"] == pytest.approx(0.3)
        # A PATCH (manager.update_parameters) shows on the slider.
        gui._touched_at.clear()
        manager.update_parameters(session.id, {"eps_c": 0.42})
        eps_c = gui.sliders["eps_c"]
        wait_for(lambda: eps_c.value == pytest.approx(0.42), TIMEOUT_S, "eps_c on its slider")
    finally:
        viewer.stop()


def test_an_invalid_slider_value_is_refused_with_the_managers_message(
    manager: SessionManager, session: SessionRecord
) -> None:
    viewer = start_viewer(manager)
    try:
        wait_for(lambda: viewer.session_id == session.id, TIMEOUT_S, "the session view")
        manager.stop(session.id)
        stored = manager.get(session.id).parameters["noise"]
        gui = viewer._dashboard
        gui.sliders["noise"].value = 0.5
        gui._slid(SimpleNamespace(client=object(), client_id=1), "noise")
        assert "cannot change" in gui.notice.content
        assert manager.get(session.id).parameters["noise"] == pytest.approx(stored)
    finally:
        viewer.stop()


def test_an_out_of_range_slider_value_is_refused_with_the_reason(
    manager: SessionManager, session: SessionRecord
) -> None:
    viewer = start_viewer(manager)
    try:
        wait_for(lambda: viewer.session_id == session.id, TIMEOUT_S, "the session view")
        stored = manager.get(session.id).parameters["noise"]
        gui = viewer._dashboard
        for value in (float("nan"), 50.0):  # noise allows 0..10
            gui.sliders["noise"].value = value
            gui._slid(SimpleNamespace(client=object(), client_id=1), "noise")
            assert "noise" in gui.notice.content and "⚠" in gui.notice.content
            assert manager.get(session.id).parameters["noise"] == pytest.approx(stored)
    finally:
        viewer.stop()


def test_the_viewer_shows_the_session_picked_and_the_newest_otherwise(
    manager: SessionManager, session: SessionRecord
) -> None:
    viewer = start_viewer(manager)
    try:
        wait_for(lambda: viewer.session_id == session.id, TIMEOUT_S, "the first session")
        newer = manager.create(SessionCreate(robot="legged", seed=2))
        wait_for(lambda: viewer.session_id == newer.id, TIMEOUT_S, "the newest session")
        assert viewer._view.look.voxel_count == 73
        viewer.select(session.id)
        wait_for(lambda: viewer.session_id == session.id, TIMEOUT_S, "the picked session")
    finally:
        viewer.stop()


def test_the_patterns_table_lists_a_recorded_cycle_and_its_replay_button_starts_it(
    manager: SessionManager, session: SessionRecord
) -> None:
    cycle = [[1.0, -1.0, 1.0], [-1.0, 1.0, 1.0], [1.0, 1.0, -1.0]]
    for step in range(1, 13):
        recorded = StoredStep(
            step=step,
            time_s=2.0 * step,
            motors=np.array(cycle[(step - 1) % 3]),
            sensors=np.random.default_rng(step).normal(size=6),
            controller_input=np.zeros(6),
            stats={"tipi": 0.0},
            com_position_m=np.array([0.01 * step, 0.0, 0.005]),
        )
        manager.storage.append_step(session.id, recorded, {})
    manager.storage.update_session(session.id, start_com_m=[0.0, 0.0, 0.005])
    viewer = start_viewer(manager)
    try:
        wait_for(lambda: viewer.session_id == session.id, TIMEOUT_S, "the session view")
        gui = viewer._dashboard
        wait_for(lambda: len(gui._pattern_buttons) == 1, TIMEOUT_S, "one replay button")
        # From the start (x = 0) to the end of step 12 (x = 12 cm): 3 cm per cycle.
        assert "| 3 | 4 | 30.00 mm |" in gui._patterns_text.content
        key = gui._pattern_keys[0]
        gui._replay(key, cycle)
        replay = wait_for(lambda: viewer._requested, TIMEOUT_S, "the replay to be picked")
        record = manager.get(replay)
        assert record.replay_of == {"session_id": session.id, "pattern_key": key}
        assert record.controller == "pattern" and record.state in ("running", "queued")
        wait_for(lambda: viewer.session_id == replay, TIMEOUT_S, "the replay on view")
    finally:
        viewer.stop()


def test_a_session_whose_robot_was_deleted_is_shown_without_a_scene(
    manager: SessionManager,
) -> None:
    upload = dump_vxa(load_robot("inchworm")).encode()
    robot = manager.catalog.add("worm", "worm.vxa", upload)
    orphan = manager.create(SessionCreate(robot=robot.name, seed=1))
    manager.stop(orphan.id)
    manager.catalog.delete(robot.name)  # its session has ended, so the robot may go
    viewer = start_viewer(manager)
    try:
        gui = viewer._dashboard
        wait_for(lambda: gui._session_id == orphan.id, TIMEOUT_S, "the session, without a scene")
        assert viewer.session_id is None  # nothing to draw it with
        newer = manager.create(SessionCreate(robot="inchworm", seed=2))
        wait_for(lambda: viewer.session_id == newer.id, TIMEOUT_S, "the newer session")
    finally:
        viewer.stop()


RUNS_OFFERED = (
    ("TiPI learning", {}, "start: neutral (C₀ = I), sensors calibrated"),
    (
        "learning-off control",
        {"eps_c": 0.0, "eps_a": 0.0},
        "start: neutral (C₀ = I), sensors calibrated, learning off (control)",
    ),
    (
        "seeded-wave control",
        {"start": "seeded_wave", "sensor_scaling": "fixed"},
        "start: seeded wave (control), fixed sensor scales",
    ),
)


def create_from_the_folder(
    viewer: Viewer, manager: SessionManager, choice: str, shown: str
) -> SessionRecord:
    """Pick `choice` in the "run" dropdown and create, as the button does for an allowed browser;
    the new session once it is on view with `shown` in its status."""
    gui = viewer._dashboard
    gui.run.value = choice
    gui._create()
    created = wait_for(lambda: viewer._requested, TIMEOUT_S, f"the {choice} session")
    wait_for(lambda: gui._session_id == created, TIMEOUT_S, f"the {choice} on view")
    wait_for(lambda: shown in gui.status.content, TIMEOUT_S, f"{shown!r} in the status")
    return manager.get(created)


def test_the_new_session_folder_creates_each_run_and_the_status_names_its_start(
    manager: SessionManager,
) -> None:
    viewer = start_viewer(manager)
    try:
        gui = viewer._dashboard
        assert tuple(gui.run.options) == tuple(choice for choice, _, _ in RUNS_OFFERED)
        for choice, changes, shown in RUNS_OFFERED:
            record = create_from_the_folder(viewer, manager, choice, shown)
            # The defaults (the neutral start) with the run's changes, as a POST would store.
            assert record.parameters == ExplorationParameters(**changes).model_dump()
            assert record.controller == "tipi" and record.state == "created"
            if choice != "learning-off control":
                assert "learning off" not in gui.status.content
    finally:
        viewer.stop()


def test_the_status_says_when_the_robot_on_view_fell_over(
    manager: SessionManager, session: SessionRecord
) -> None:
    viewer = start_viewer(manager)
    try:
        gui = viewer._dashboard
        wait_for(lambda: session.id in gui.status.content, TIMEOUT_S, "the session's status")
        assert "fell over" not in gui.status.content
        manager.storage.update_session(session.id, fell_over_step=37)  # what the worker marks
        wait_for(lambda: "fell over" in gui.status.content, TIMEOUT_S, "the fall in the status")
        assert "⚠ fell over at step 37" in gui.status.content
        assert f"`{session.id}`" in gui.status.content  # still the same session's status
    finally:
        viewer.stop()


class _FakePlot:
    def __init__(self) -> None:
        self.data: tuple = ()

    def remove(self) -> None:
        pass


class _FakeGui:
    def add_uplot(self, **_: object) -> _FakePlot:
        return _FakePlot()


def test_the_tipi_plot_draws_the_estimated_steps_and_no_nan(session: SessionRecord) -> None:
    from web.plots import PlotSet

    plots = PlotSet(_FakeGui(), session)  # type: ignore[arg-type]
    # The controller reports no estimate (NaN, or null from the API) for its first steps.
    for step in range(1, 6):
        tipi = math.nan if step <= 2 else (None if step == 3 else 0.5 * step)
        plots.add(step, {"tipi": tipi}, np.zeros(6), np.zeros(3))
    plots.draw()

    steps, values = plots.tipi.data
    np.testing.assert_array_equal(steps, [4.0, 5.0])
    np.testing.assert_array_equal(values, [2.0, 2.5])
    assert len(plots.motors.data[0]) == 5  # the other plots keep every step
