"""The e-stop outside REST: the viewer's red button (on every tab, while a rig is connected,
behind the viewer's token lock) and the landing page's, against the emulated rig."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from fastapi.testclient import TestClient

from hardware.device_model import RigPhysics
from hardware.emulator import EmulatedRig
from hardware.protocol import Action
from tests.server.test_locked_viewer_rig import FakeBrowser, click
from tests.web import browser
from web.wiring import start_viewer

TOKEN = "lab-token-42"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
WORK_TIMEOUT_S = 30.0


def test_the_viewers_estop_shows_with_a_rig_and_vents_it_once_unlocked(
    make_client: Callable[..., TestClient],
) -> None:
    with EmulatedRig(physics=RigPhysics().noiseless(), seed=3) as rig:
        client = make_client(api_token=TOKEN, rig_settle_s=0.1, rig_command_margin_s=0.2)
        manager = client.app.state.manager
        viewer = start_viewer(manager, manager.settings, announce=False)
        try:
            gui = viewer._dashboard
            assert gui is not None and not gui.estop_button.visible  # no rig yet
            assert client.post("/rig/connect", json={"port": rig.port}, headers=AUTH).is_success
            browser.wait_for(lambda: gui.estop_button.visible, WORK_TIMEOUT_S, "e-stop shown")
            # In the panel's root above the tab group, not in a tab (as start is), so every
            # tab shows it.
            root = gui.estop_button._impl.parent_container_id
            assert root == "root" and gui.start_button._impl.parent_container_id != root
            session = client.post(
                "/sessions",
                json={
                    "backend": "rig",
                    "controller": "sine",
                    "parameters": {"steps": 200, "control_interval_s": 0.2},
                },
                headers=AUTH,
            ).json()
            assert client.post(f"/sessions/{session['id']}/start", headers=AUTH).is_success
            assert rig.wait_for(lambda s: Action.INFLATE in s.actions, WORK_TIMEOUT_S)

            locked = FakeBrowser()
            click(gui.estop_button, 9, locked)
            assert locked.notifications and "locked" in locked.notifications[0]
            assert not rig.snapshot().estop_latched  # a locked browser moves nothing

            assert gui._access.unlock(9, TOKEN)
            click(gui.estop_button, 9, locked)
            assert rig.wait_for(
                lambda s: s.estop_latched and all(a is Action.DEFLATE for a in s.actions),
                WORK_TIMEOUT_S,
            )
            assert "e-stopped" in gui.notice.content
            browser.wait_for(
                lambda: state_of(client, session["id"]) == "failed", WORK_TIMEOUT_S, "failed"
            )
        finally:
            viewer.stop()
            client.post("/rig/estop/clear", headers=AUTH)


def test_the_landing_page_has_an_estop_that_posts_with_the_token(
    make_client: Callable[..., TestClient],
) -> None:
    locked = make_client(api_token=TOKEN).get("/").text
    assert 'id="estop"' in locked and 'id="estop-token"' in locked
    assert "fetch('/rig/estop', {method: 'POST'" in locked and "'Bearer '" in locked
    assert 'id="estop-token"' not in make_client().get("/").text  # no token: no field
    service = make_client(api_token=TOKEN)
    page_origin = {"Origin": "http://127.0.0.1:8000"}
    assert service.post("/rig/estop", headers=page_origin).status_code == 401
    answer = service.post("/rig/estop", headers={**page_origin, **AUTH})
    assert answer.status_code == 200  # what the page's fetch gets: its origin passes


def state_of(client: Any, session_id: str) -> str:
    return client.get(f"/sessions/{session_id}").json()["state"]
