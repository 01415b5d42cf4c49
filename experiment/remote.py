"""A session of a running service as a recorded run: `voxplore analyse SESSION_ID --service URL`.

    record = fetch_session_run("http://127.0.0.1:8000", "3f9c0a1b2c4d")

Downloads `GET {URL}/sessions/{id}/steps.parquet` (the service's export, in the one recorded-run
format of `exploration.records`) with `Authorization: Bearer $VOXPLORE_API_TOKEN` when that
variable is set.
"""

from __future__ import annotations

import os
from urllib.parse import quote

import httpx

from exploration.records import RecordError, RunRecord, read_parquet

TOKEN_VARIABLE = "VOXPLORE_API_TOKEN"
DOWNLOAD_TIMEOUT_S = 60.0
"""How long a download may take before it is given up (s)."""


class ServiceError(ValueError):
    """The service cannot be reached, has no such session, or refuses the download."""


def export_url(service_url: str, session_id: str) -> str:
    """The Parquet export of a session on the service at `service_url`."""
    return f"{service_url.rstrip('/')}/sessions/{quote(session_id, safe='')}/steps.parquet"


def download_session(
    service_url: str, session_id: str, client: httpx.Client | None = None
) -> bytes:
    """The bytes of a session's Parquet export; `ServiceError` says why not.

    `client` is the HTTP client to use (default: a fresh one, closed after the download, with a
    `DOWNLOAD_TIMEOUT_S` timeout).
    """
    url = export_url(service_url, session_id)
    token = os.environ.get(TOKEN_VARIABLE)
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    http = client or httpx.Client(timeout=DOWNLOAD_TIMEOUT_S)
    try:
        response = http.get(url, headers=headers)
    except httpx.InvalidURL as error:
        raise ServiceError(f"--service {service_url!r} is not a URL: {error}") from None
    except httpx.HTTPError as error:
        raise ServiceError(
            f"cannot reach the service at {service_url} ({type(error).__name__}: {error}); "
            "is `voxplore serve` running there?"
        ) from None
    finally:
        if client is None:
            http.close()
    if response.status_code == httpx.codes.NOT_FOUND:
        raise ServiceError(
            f"the service at {service_url} has no session {session_id!r} "
            f"(GET {service_url.rstrip('/')}/sessions lists them)"
        )
    if response.status_code in (httpx.codes.UNAUTHORIZED, httpx.codes.FORBIDDEN):
        raise ServiceError(
            f"the service at {service_url} refused the download ({response.status_code}); "
            f"set {TOKEN_VARIABLE} to its API token"
        )
    if response.status_code != httpx.codes.OK:
        raise ServiceError(
            f"the service at {service_url} answered {response.status_code} for {url}: "
            f"{response.text[:200]}"
        )
    return response.content


def fetch_session_run(
    service_url: str, session_id: str, client: httpx.Client | None = None
) -> RunRecord:
    """A session of the service at `service_url` as a `RunRecord` (`client` as for
    `download_session`)."""
    data = download_session(service_url, session_id, client)
    try:
        return read_parquet(data)
    except RecordError as error:
        raise ServiceError(
            f"session {session_id!r} of {service_url} is not a recorded run: {error}"
        ) from None
