"""The viewer's robot upload: a file picker that stores a VoxCAD file in the robot catalog, the
same call `POST /robots` makes, shows the file's warnings (or why it was refused) and hands the
stored robot on (the dashboard then creates a session on it).

    panel = RobotUploadPanel(server, catalog, access, max_upload_bytes, on_stored)

An upload changes the service's state, so it obeys the same rules as `POST /robots`:

* with an API token configured, only a browser unlocked with it may upload: a locked browser's
  transfer is dropped when it starts, before any part of the file is kept;
* a file over `VOXPLORE_MAX_UPLOAD_BYTES` is dropped as soon as its declared size or the parts
  received exceed the limit (viser buffers an upload whole before it calls back, so the check
  runs inside its transfer messages, `guard_uploads`).
"""

from __future__ import annotations

import html
import logging
import re
import threading
from collections.abc import Callable
from typing import Any

import viser
from viser import _messages

from exploration.errors import BadRobotFile
from server.catalog import RobotCatalog, StoredUpload, check_upload_size
from server.errors import ServiceError
from web.access import ViewerAccess

logger = logging.getLogger(__name__)

ACCEPTED_FILES = ".vxa,.vxc"
"""What the browser's file dialog offers (the `accept` attribute of viser's file input)."""


def upload_text(stored: StoredUpload) -> str:
    """What the panel says of a stored upload: its name, how the name was made, its warnings."""
    robot = stored.robot
    text = (
        f"**{robot.name}**: {robot.model.voxel_count} voxels, "
        f"{robot.description.cell_count} cells; {markdown_safe(stored.naming)}."
    )
    if robot.warnings:
        text += f"\n\n⚠ {len(robot.warnings)} warning(s) about the file:\n\n"
        text += "\n".join(f"- {markdown_safe(warning)}" for warning in robot.warnings)
    return text


def markdown_safe(text: str) -> str:
    """`text` shown as written in the panel's Markdown, whose HTML would swallow VoxCAD's tag
    names (`<SelfColEnabled>`) and whose emphasis characters would restyle it."""
    escaped = html.escape(text, quote=False)
    return re.sub(r"([\\`*_\[\]#|])", r"\\\1", escaped)


def guard_uploads(
    server: viser.ViserServer,
    may_upload: Callable[[int], bool],
    limit_bytes: int,
    refused: Callable[[int, str], None],
) -> None:
    """Drop a viewer upload from a browser `may_upload` refuses, or over `limit_bytes`, before
    viser keeps any (more) of it; `refused(client_id, why)` is told.

    viser 1.1.1 (pinned) keeps its uploads in `GuiApi._current_file_upload_states`, filled by
    its handlers of the transfer messages: ours of the start runs after viser's (so the state to
    drop exists), ours of each part before viser's (so an oversized part is never kept).
    """
    gui: Any = server.gui
    interface = gui._websock_interface
    states: dict[str, dict[str, Any]] = gui._current_file_upload_states

    def drop(client_id: int, component: str | None, transfer: str, size: int, why: str) -> None:
        states.pop(transfer, None)
        # Acknowledged as complete, so the browser's button does not wait for ever; `refused`
        # tells the truth in the panel and a notification.
        interface.queue_message(
            _messages.FileTransferPartAck(
                source_component_uuid=component,
                transfer_uuid=transfer,
                transferred_bytes=size,
                total_bytes=size,
            )
        )
        refused(client_id, why)

    def started(client_id: int, message: _messages.FileTransferStartUpload) -> None:
        where = (message.source_component_uuid, message.transfer_uuid, message.size_bytes)
        if not may_upload(client_id):
            drop(client_id, *where, "this viewer is locked: unlock it with the API token first")
        elif message.size_bytes > limit_bytes:
            drop(client_id, *where, _over_limit(message.size_bytes, limit_bytes))

    def part(client_id: int, message: _messages.FileTransferPart) -> None:
        state = states.get(message.transfer_uuid)
        if state is None:
            return
        if state["transferred_bytes"] + len(message.content) > limit_bytes:
            size = state["total_bytes"]
            where = (message.source_component_uuid, message.transfer_uuid, size)
            drop(client_id, *where, _over_limit(size, limit_bytes))

    interface.register_handler(_messages.FileTransferStartUpload, started)
    handlers = interface._incoming_handlers.setdefault(_messages.FileTransferPart, [])
    handlers.insert(0, part)


def _over_limit(size_bytes: int, limit_bytes: int) -> str:
    return (
        f"the file ({size_bytes} bytes) is over {limit_bytes} bytes "
        "(VOXPLORE_MAX_UPLOAD_BYTES); upload a smaller one"
    )


class RobotUploadPanel:
    """The file picker and its message, in the GUI container open when it is built.

    Args:
        server: the viewer's viser server.
        catalog: where the robot is stored (`RobotCatalog.upload`).
        access: who may upload (the token rule of every control).
        limit_bytes: the service's `max_upload_bytes`.
        on_stored: called with each stored upload (on viser's thread pool).
    """

    def __init__(
        self,
        server: viser.ViserServer,
        catalog: RobotCatalog,
        access: ViewerAccess,
        limit_bytes: int,
        on_stored: Callable[[StoredUpload], None],
    ) -> None:
        self._server = server
        self._catalog = catalog
        self._access = access
        self._limit_bytes = limit_bytes
        self._on_stored = on_stored
        self._lock = threading.Lock()  # one upload stored at a time, its message kept with it
        gui = server.gui
        self.button = gui.add_upload_button(
            "upload robot file",
            icon=viser.Icon.UPLOAD,
            mime_type=ACCEPTED_FILES,
            hint="a VoxCAD .vxa or .vxc file: stored like POST /robots, then a session on it "
            "is created with the controller and run chosen above",
        )
        self.message = gui.add_markdown("")
        self.button.on_upload(self._uploaded)
        guard_uploads(server, access.may_act, limit_bytes, self._refused)

    def _uploaded(self, event: viser.GuiEvent) -> None:
        if not self._access.may_act(event.client_id):
            return  # dropped by the guard already; never stored
        file = self.button.value
        with self._lock:
            try:
                check_upload_size(len(file.content), self._limit_bytes)
                stored = self._catalog.upload(file.content, file.name)
            except (ServiceError, BadRobotFile) as error:
                text = error.message if isinstance(error, ServiceError) else str(error)
                name = markdown_safe(file.name)
                self.message.content = f"⚠ **{name}** was not stored: {markdown_safe(text)}"
                return
            self.message.content = upload_text(stored)
        logger.info("viewer upload %r stored as %r", file.name, stored.robot.name)
        self._on_stored(stored)

    def _refused(self, client_id: int, why: str) -> None:
        self.message.content = f"⚠ upload refused: {markdown_safe(why)}"
        client = self._server.get_clients().get(client_id)
        if client is not None:
            client.add_notification("upload refused", why, color="red", auto_close_seconds=5.0)
