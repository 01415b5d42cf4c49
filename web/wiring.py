"""The browser viewer as the service starts it: `voxplore serve` (the composition root,
`server/cli.py`) hands `start_viewer` to `create_app`, whose lifespan calls it after the session
manager has started and stops the viewer first on shutdown.

    app = create_app(settings, viewer=start_viewer)
"""

from __future__ import annotations

from server.sessions import SessionManager
from server.settings import Settings
from web.viewer import Viewer


def start_viewer(manager: SessionManager, settings: Settings, announce: bool = True) -> Viewer:
    """Start the viewer on the service's interface and port; print where it is."""
    viewer = Viewer(
        manager, manager.bus, host=settings.viewer_host, port=settings.viewer_port
    ).start()
    if announce:
        print(f"voxplore viewer on {viewer.url}", flush=True)
    return viewer


def stop_viewer(viewer: Viewer | None) -> None:
    """Stop the viewer (first on shutdown: it reads the bus the workers publish to)."""
    if viewer is not None:
        viewer.stop()
