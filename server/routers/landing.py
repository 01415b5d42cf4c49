"""The service's landing page (`GET /`): links to the 3-D viewer and to the API docs.

app.include_router(landing.router)      # reads `app.state.viewer` (a running viewer) if set
"""

from __future__ import annotations

from html import escape

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse

router = APIRouter(tags=["service"])


def viewer_address(request: Request) -> str | None:
    """The viewer's URL as this client reaches the service (same host, viser's port)."""
    viewer = getattr(request.app.state, "viewer", None)
    if viewer is None:
        return None
    return f"{request.url.scheme}://{request.url.hostname}:{viewer.port}/"


def landing_html(viewer_url: str | None, docs_url: str = "/docs") -> str:
    """The landing page's HTML."""
    if viewer_url is None:
        viewer = "<li>3-D viewer: not running in this service</li>"
    else:
        url = escape(viewer_url, quote=True)
        viewer = f'<li><a href="{url}">3-D viewer and dashboard</a> <code>{url}</code></li>'
    docs = escape(docs_url, quote=True)
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>voxplore</title>
<style>body{{font-family:system-ui,sans-serif;max-width:40em;margin:3em auto;line-height:1.5}}
</style></head>
<body><h1>voxplore</h1>
<p>Self-organised locomotion of soft voxel robots, explored by TiPI.</p>
<ul>{viewer}
<li><a href="{docs}">API docs</a> (OpenAPI: <a href="/openapi.json">/openapi.json</a>)</li>
<li><a href="/sessions">sessions</a> · <a href="/robots">robots</a></li></ul>
</body></html>
"""


@router.get("/", response_class=HTMLResponse, include_in_schema=False)
def landing(request: Request) -> HTMLResponse:
    """Links to the viewer and to the API docs."""
    return HTMLResponse(landing_html(viewer_address(request)))
