"""The review's rig attack through the viewer, against the emulated rig: with a token set, a
locked viewer's start never reaches the rig."""

from __future__ import annotations

from typing import Any

import viser

from hardware.device_model import RigPhysics
from hardware.emulator import EmulatedRig
from hardware.protocol import Action
from tests.web import browser
from web.wiring import start_viewer

TOKEN = "lab-token-42"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
WORK_TIMEOUT_S = 30.0


class FakeBrowser:
    """A viser client as the dashboard sees one in its events: an id and notifications."""

    def __init__(self) -> None:
        self.notifications: list[str] = []

    def add_notification(self, title: str, body: str, **options: object) -> None:
        self.notifications.append(f"{title}: {body}")


def click(button: Any, client_id: int, browser_client: FakeBrowser) -> None:
    """What viser does when a browser clicks `button`: every on_click callback, with its event."""
    for callback in button._impl.update_cb:
        callback(viser.GuiEvent(browser_client, client_id, button))  # type: ignore[arg-type]


def test_a_locked_viewer_cannot_inflate_the_rig(make_client: Any) -> None:
    """The review's attack: with a token set, a viewer client started a rig session and the
    chambers reached 22.9 kPa. Against the emulated rig, a locked browser's start is refused and
    every chamber stays vented; once that browser unlocks, the same click inflates."""
    with EmulatedRig(physics=RigPhysics().noiseless(), seed=3) as rig:
        client = make_client(api_token=TOKEN, rig_settle_s=0.1, rig_command_margin_s=0.2)
        assert client.post("/rig/connect", json={"port": rig.port}, headers=AUTH).status_code == 200
        created = client.post(
            "/sessions",
            json={
                "backend": "rig",
                "controller": "sine",  # swells every chamber in turn once it runs
                "parameters": {"steps": 200, "control_interval_s": 0.2},
            },
            headers=AUTH,
        ).json()
        manager = client.app.state.manager
        viewer = start_viewer(manager, manager.settings, announce=False)
        try:
            gui = viewer._dashboard
            browser.wait_for(lambda: viewer.session_id == created["id"], WORK_TIMEOUT_S, "view")
            locked = FakeBrowser()
            click(gui.start_button, 7, locked)
            assert locked.notifications and "locked" in locked.notifications[0]
            assert state_of(client, created["id"]) == "created"
            snapshot = rig.snapshot()
            assert not snapshot.armed and all(p < 0.5 for p in snapshot.pressure_kpa)
            assert all(a != Action.INFLATE for a in snapshot.actions)

            assert gui._access.unlock(7, TOKEN)
            click(gui.start_button, 7, locked)
            assert state_of(client, created["id"]) in ("running", "queued")
            assert rig.wait_for(lambda s: max(s.pressure_kpa) > 1.0, WORK_TIMEOUT_S)
        finally:
            viewer.stop()
            client.post(f"/sessions/{created['id']}/stop", headers=AUTH)
        assert rig.wait_for(lambda s: max(s.pressure_kpa) < 0.5, WORK_TIMEOUT_S)


def state_of(client: Any, session_id: str) -> str:
    return client.get(f"/sessions/{session_id}").json()["state"]
