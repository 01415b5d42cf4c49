"""A session of a running service as a recorded run: `voxplore analyse SESSION_ID --service URL`.

    record = fetch_session_run("http://127.0.0.1:8000", "3f9c0a1b2c4d")

Downloads `GET {URL}/sessions/{id}/steps.parquet` (the service's export, in the one recorded-run
format of `exploration.records`) with `Authorization: Bearer $VOXPLORE_API_TOKEN` when that
variable is set; `fetch_session_robot` gets the file of a session's uploaded robot
(`GET {URL}/robots/{name}/file`) for its replays, checked against the SHA-256 digits its name ends
in.
"""

from __future__ import annotations

import os
import re
from dataclasses import replace
from pathlib import Path
from urllib.parse import quote

import httpx

from experiment.robot_files import (
    ROBOT_FILE_STEM,
    SHA256_PARAM,
    SOURCE_PARAM,
    RobotFileChanged,
    file_digest,
    is_robot_file,
)
from exploration.records import RecordError, RunRecord, read_parquet

UPLOAD_NAME_DIGEST = re.compile(r"-([0-9a-f]{8})$")
"""How an uploaded robot's name ends: the first 8 hex digits of its file's SHA-256."""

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
    missing = (
        f"the service at {service_url} has no session {session_id!r} "
        f"(GET {service_url.rstrip('/')}/sessions lists them)"
    )
    return _download(service_url, export_url(service_url, session_id), missing, client)


def robot_file_url(service_url: str, robot: str) -> str:
    """Where the service at `service_url` gives robot `robot` as a `.vxa`."""
    return f"{service_url.rstrip('/')}/robots/{quote(robot, safe='')}.vxa"


def download_robot_file(service_url: str, robot: str, client: httpx.Client | None = None) -> bytes:
    """The `.vxa` of a robot of the service (`GET /robots/{name}.vxa`); `ServiceError` says why
    not (`client` as for `download_session`)."""
    missing = (
        f"the service at {service_url} has no robot {robot!r} any more (deleted since?); give "
        "its file with --robot PATH"
    )
    return _download(service_url, robot_file_url(service_url, robot), missing, client)


def _download(service_url: str, url: str, missing: str, client: httpx.Client | None) -> bytes:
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
        raise ServiceError(missing)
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


def fetch_session_robot(
    run: RunRecord, service_url: str, folder: Path, client: httpx.Client | None = None
) -> RunRecord:
    """The run with its robot file fetched from the service into `folder` (a built-in robot's
    run, or one that already records a file, comes back unchanged).

    An uploaded robot's name ends in the first 8 hex digits of its file's SHA-256; a file that
    does not is refused (`RobotFileChanged`), so the replays run on the robot the session used.
    """
    robot = str(run.params.get("robot", "inchworm"))
    if not is_robot_file(robot) or SHA256_PARAM in run.params:
        return run
    data = download_robot_file(service_url, robot, client)
    digest = file_digest(data)
    named = UPLOAD_NAME_DIGEST.search(robot)
    if named is None or not digest.startswith(named.group(1)):
        raise RobotFileChanged(
            f"the service's file of robot {robot!r} has SHA-256 {digest[:8]}…, not the digits "
            "its name ends in; give the session's own file with --robot PATH"
        )
    suffix = ".vxa" if b"<VXA" in data[:4096] else ".vxc"  # after at most an XML declaration
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{ROBOT_FILE_STEM}{suffix}"
    path.write_bytes(data)
    source = robot_file_url(service_url, robot)
    return replace(
        run, params=run.params | {"robot": str(path), SHA256_PARAM: digest, SOURCE_PARAM: source}
    )
