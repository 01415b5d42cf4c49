"""The viewer upload's guard inside viser's transfer messages: a locked browser's upload and one
over the size limit (declared, or by the parts a lying client sends) are dropped before viser
keeps them, and say why; one within the rules reaches the upload button."""

from __future__ import annotations

import asyncio
from collections.abc import Iterator
from typing import Any

import pytest
import viser
from viser import _messages

from tests.web.service import free_port
from web.robot_upload import guard_uploads

LIMIT_BYTES = 1000
LOCKED_CLIENT, OPEN_CLIENT = 1, 2


@pytest.fixture
def viewer() -> Iterator[tuple[viser.ViserServer, Any, list[tuple[int, str]]]]:
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    button = server.gui.add_upload_button("upload")
    refusals: list[tuple[int, str]] = []
    guard_uploads(
        server,
        lambda client_id: client_id == OPEN_CLIENT,
        LIMIT_BYTES,
        lambda client_id, why: refusals.append((client_id, why)),
    )
    try:
        yield server, button, refusals
    finally:
        server.stop()


def send(server: viser.ViserServer, client_id: int, message: Any) -> None:
    interface: Any = server.gui._websock_interface  # type: ignore[attr-defined]
    asyncio.run(interface._handle_incoming_message(client_id, message))


def transfer(
    server: viser.ViserServer, button: Any, client_id: int, declared: int, parts: list[bytes]
) -> dict[str, Any]:
    """Send one upload as viser's client does; the transfer states viser still holds after."""
    uuid = button._impl.uuid
    start = _messages.FileTransferStartUpload(uuid, "t", "robot.vxa", "", len(parts), declared)
    send(server, client_id, start)
    for index, content in enumerate(parts):
        send(server, client_id, _messages.FileTransferPart(uuid, "t", index, content))
    return server.gui._current_file_upload_states  # type: ignore[attr-defined]


def test_an_upload_within_the_rules_reaches_the_button(viewer) -> None:
    server, button, refusals = viewer
    states = transfer(server, button, OPEN_CLIENT, 600, [b"a" * 400, b"b" * 200])
    assert states == {} and refusals == []
    assert button.value.content == b"a" * 400 + b"b" * 200


@pytest.mark.parametrize(
    ("client_id", "declared", "parts", "why"),
    [
        (LOCKED_CLIENT, 10, [b"x" * 10], "this viewer is locked"),
        (OPEN_CLIENT, LIMIT_BYTES + 1, [b"x" * 600, b"x" * 401], "over 1000 bytes"),
        (OPEN_CLIENT, 500, [b"x" * 400, b"x" * 700], "over 1000 bytes"),  # a lying client
    ],
)
def test_a_refused_upload_is_dropped_and_says_why(viewer, client_id, declared, parts, why):
    server, button, refusals = viewer
    states = transfer(server, button, client_id, declared, parts)
    assert states == {}  # nothing of it kept
    assert button.value.content == b""  # never reached the button
    assert len(refusals) == 1 and refusals[0][0] == client_id and why in refusals[0][1]
