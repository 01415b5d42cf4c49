"""The service's landing page (`GET /`): links to the 3-D viewer and to the API docs, and the
rig's e-stop button (a `fetch` of `POST /rig/estop` with the token typed on the page, when the
service has one: the page's own origin passes the origin rule, the token guards the call).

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
    settings = getattr(request.app.state, "settings", None)
    if settings is not None and settings.tls_certfile is not None:
        # viser has no TLS: with TLS on it listens on loopback, for a reverse proxy to serve
        return f"http://127.0.0.1:{viewer.port}/"
    return f"{request.url.scheme}://{request.url.hostname}:{viewer.port}/"


ESTOP_SCRIPT = """
document.getElementById('estop-form').addEventListener('submit', async (event) => {
  event.preventDefault();
  const token = document.getElementById('estop-token');
  const headers = token && token.value ? {'Authorization': 'Bearer ' + token.value.trim()} : {};
  const out = document.getElementById('estop-result');
  try {
    const answer = await fetch('/rig/estop', {method: 'POST', headers: headers});
    const body = await answer.json();
    out.textContent = answer.ok
      ? 'E-stopped: vented, latched = ' + body.estop_latched + ' (clear: POST /rig/estop/clear)'
      : 'Refused (' + answer.status + '): ' + body.detail;
  } catch (error) {
    out.textContent = 'The service did not answer: ' + error;
  }
});
"""


def estop_html(token_required: bool) -> str:
    """The e-stop form: a big red button, and a token field when the service has a token."""
    token = (
        '<input type="password" id="estop-token" placeholder="API token" '
        'autocomplete="current-password" aria-label="API token"> '
        if token_required
        else ""
    )
    return f"""<section><h2>Rig e-stop</h2>
<p>Vents every chamber, fails the session driving the rig and latches until cleared.</p>
<form id="estop-form">{token}<button type="submit" id="estop"
style="background:#c00;color:#fff;font-size:1.4em;font-weight:bold;padding:.4em 1.4em;border:0">
E-STOP</button></form>
<p id="estop-result" role="status"></p></section>
<script>{ESTOP_SCRIPT}</script>"""


def landing_html(
    viewer_url: str | None, docs_url: str = "/docs", token_required: bool = False
) -> str:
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
<li><a href="/sessions">sessions</a> · <a href="/robots">robots</a> ·
<a href="/rig">rig</a></li></ul>
{estop_html(token_required)}
</body></html>
"""


@router.get("/", response_class=HTMLResponse, include_in_schema=False)
def landing(request: Request) -> HTMLResponse:
    """Links to the viewer and to the API docs."""
    settings = getattr(request.app.state, "settings", None)
    token_required = settings is not None and settings.api_token is not None
    return HTMLResponse(landing_html(viewer_address(request), token_required=token_required))
