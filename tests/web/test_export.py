"""The viewer's export panel: its buttons render the session on view on the server and send the
file to the browser that clicked (a video of the chosen range and format, a PNG snapshot),
through the same code as `GET /sessions/{id}/video`."""

from __future__ import annotations

import io
from types import SimpleNamespace

import av
import numpy as np

from server.media import manager_snapshot
from server.schemas import SessionCreate
from server.states import SessionState
from tests.web.browser import wait_for
from web.viewer import Viewer

TIMEOUT_S = 60.0
STEPS = 4
INTERVAL_S = 0.1


class Browser:
    """Stands in for viser's client handle: keeps the files sent to it."""

    def __init__(self) -> None:
        self.files: list[tuple[str, bytes]] = []

    def send_file_download(self, filename: str, content: bytes, save_immediately: bool) -> None:
        self.files.append((filename, content))


def decoded(data: bytes) -> list[np.ndarray]:
    with av.open(io.BytesIO(data)) as container:
        return [frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)]


def test_export_sends_the_video_and_the_snapshot_of_the_session_on_view(manager):
    parameters = {"steps": STEPS, "control_interval_s": INTERVAL_S}
    session = manager.create(SessionCreate(robot="inchworm", seed=1, parameters=parameters))
    manager.start_session(session.id)
    wait_for(lambda: manager.get(session.id).state == SessionState.FINISHED, TIMEOUT_S, "the end")
    viewer = Viewer(manager, manager.bus, port=0).start()
    try:
        wait_for(lambda: viewer.session_id == session.id, TIMEOUT_S, "the session view")
        panel = viewer._dashboard.export
        browser = Browser()
        click = SimpleNamespace(client=browser, client_id=1)
        panel.format.value = "gif"
        panel.speed.value = 0.5
        panel.to_step.value = 2
        panel._export(click, panel._video)
        name, data = browser.files[-1]
        assert name == f"{session.id}-0-2.gif"
        frames = decoded(data)  # steps 0..2: 2 · 0.1 s of robot time at 25 fps, speed 0.5
        assert len(frames) == round(2 * INTERVAL_S * 25 / 0.5) + 1
        assert frames[0].shape == (480, 640, 3)
        panel._export(click, panel._snapshot)  # live: the last recorded step
        name, live = browser.files[-1]
        assert name == f"{session.id}-last.png" and decoded(live)[0].shape == (480, 640, 3)
        timeline = viewer._dashboard.timeline
        wait_for(lambda: (timeline.scrub(0.15), timeline.time_s)[1] > 0.1, TIMEOUT_S, "steps")
        panel._export(click, panel._snapshot)  # the time slider's time
        name, scrubbed = browser.files[-1]
        assert name == f"{session.id}-{timeline.time_s:.2f}s.png"
        # What `GET /sessions/{id}/snapshot.png?time_s=` renders (deterministic: same bytes).
        assert scrubbed == manager_snapshot(manager, session.id, None, timeline.time_s)
        assert scrubbed != manager_snapshot(manager, session.id, None, None)
        panel.from_step.value = 9
        panel.to_step.value = 0
        panel._export(click, panel._video)
        assert len(browser.files) == 3 and "none in 9..the last" in panel.note.content
        assert not panel.video_button.disabled
    finally:
        viewer.stop()
