"""The viewer's export panel: a video (MP4 or GIF) of a range of steps, or a PNG snapshot of the
pose on view (at the time slider's time; the last recorded step while it is live), of the
session on view, rendered on the server (`server.media`, as `GET /sessions/{id}/video` and
`/snapshot.png` do, with the same limits) and sent to the browser that asked as a download.

Rendering takes seconds (≈ 20–70 frames a second at 640×480 on the 2-core VM), so it runs on
viser's thread pool, with the buttons disabled and a note saying what it is doing; it reads the
session's recording and changes nothing, so a view-only browser may export too (the REST calls
are open alike).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Literal

import viser

from server.errors import ServiceError
from server.media import DEFAULT_SPEED, manager_snapshot, manager_video
from server.sessions import SessionManager

ExportFormat = Literal["mp4", "gif"]
EXPORT_FORMATS: tuple[ExportFormat, ...] = ("mp4", "gif")
LAST_STEP = 0
"""The "to step" that means the last recorded step."""


class ExportPanel:
    """The controls of the export folder; `session_id()` says which session is on view."""

    def __init__(
        self,
        gui: viser.GuiApi,
        manager: SessionManager,
        session_id: Callable[[], str | None],
        time_on_view_s: Callable[[], float | None] = lambda: None,
    ) -> None:
        self._manager = manager
        self._session_id = session_id
        self._time_on_view_s = time_on_view_s
        self.from_step = gui.add_number("from step", 0, min=0, step=1, hint="0: the rest pose")
        self.to_step = gui.add_number(
            "to step", LAST_STEP, min=0, step=1, hint="last step shown (0: the last recorded)"
        )
        self.format = gui.add_dropdown("format", EXPORT_FORMATS, initial_value="mp4")
        self.speed = gui.add_number(
            "speed", DEFAULT_SPEED, min=0.25, max=100.0, step=0.25,
            hint="robot seconds per video second",
        )  # fmt: skip
        self.video_button = gui.add_button(
            "export video", icon=viser.Icon.MOVIE, hint="render the steps on the server"
        )
        self.snapshot_button = gui.add_button(
            "PNG snapshot",
            icon=viser.Icon.PHOTO,
            hint="the pose on view: at the time slider's time, or the last step when live",
        )
        self.note = gui.add_markdown("")
        self.video_button.on_click(lambda event: self._export(event, self._video))
        self.snapshot_button.on_click(lambda event: self._export(event, self._snapshot))

    def _export(self, event: viser.GuiEvent, make: Callable[[str], tuple[str, bytes]]) -> None:
        """Render with `make` for the browser behind `event` and send it the file."""
        session_id = self._session_id()
        client = event.client
        if session_id is None or client is None:
            self.note.content = "No session on view."
            return
        buttons = (self.video_button, self.snapshot_button)
        for button in buttons:
            button.disabled = True
        self.note.content = "rendering on the server…"
        started = time.perf_counter()
        try:
            filename, data = make(session_id)
        except ServiceError as error:
            self.note.content = f"⚠ {error.message}"
        else:
            client.send_file_download(filename, data, save_immediately=True)
            wall = time.perf_counter() - started
            self.note.content = f"sent {filename} ({len(data) / 1e6:.2f} MB, {wall:.1f} s)"
        finally:
            for button in buttons:
                button.disabled = False

    def _range(self) -> tuple[int, int | None]:
        first = max(0, int(self.from_step.value))
        last = int(self.to_step.value)
        return first, (None if last == LAST_STEP else last)

    def _video(self, session_id: str) -> tuple[str, bytes]:
        first, last = self._range()
        video_format: ExportFormat = "gif" if self.format.value == "gif" else "mp4"
        speed = float(self.speed.value)
        data = manager_video(self._manager, session_id, first, last, video_format, speed)
        return f"{session_id}-{first}-{'end' if last is None else last}.{video_format}", data

    def _snapshot(self, session_id: str) -> tuple[str, bytes]:
        time_s = self._time_on_view_s()
        data = manager_snapshot(self._manager, session_id, None, time_s)
        return f"{session_id}-{'last' if time_s is None else f'{time_s:.2f}s'}.png", data
