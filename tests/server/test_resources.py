"""Sessions leave nothing behind: open files and threads stay flat across a thousand sessions.

Each worker thread closes its storage connection as it ends, and a queued session has no thread
until it gets a running slot. The sessions are tiny (a two-voxel robot with a large time step,
one 0.01 s step of the sine controller), so that the test measures the service, not the physics.
"""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

from sim.description import Material, RobotDescription
from sim.voxcad import dump_vxa
from tests.server.conftest import create, wait_state

SESSIONS = 1000
DEADLINE_S = 600.0
TINY = {"controller": "sine", "parameters": {"steps": 1, "control_interval_s": 0.01}}
FD_SLACK = 10  # SQLite may keep a few closed files open until its other connections unlock
THREAD_SLACK = 10  # two running workers, ending ones (niced: slow to exit when busy), the pool


def open_files() -> int:
    return len(os.listdir("/proc/self/fd"))


def two_voxel_robot() -> bytes:
    """One soft, 10 cm cell of two voxels: a 4.5 ms time step, ~220 substeps to settle."""
    robot = RobotDescription(
        name="pair",
        voxel_size_m=0.1,
        materials=(Material(youngs_modulus_pa=1e4, density_kg_m3=1000.0),),
        material_grid=np.ones((2, 1, 1), dtype=np.int64),
        cell_grid=np.zeros((2, 1, 1), dtype=np.int64),
    )
    return dump_vxa(robot).encode()


@pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="counts files in /proc/self/fd")
@pytest.mark.slow
def test_open_files_and_threads_stay_flat_across_a_thousand_sessions(make_client):
    client = make_client(max_running_sessions=2)
    upload = client.post("/robots", files={"file": ("pair.vxa", two_voxel_robot(), "text/xml")})
    assert upload.status_code == 201, upload.text
    robot = upload.json()["name"]

    def run_one() -> str:
        session = create(client, robot=robot, **TINY)
        client.post(f"/sessions/{session['id']}/start")
        return session["id"]

    for session_id in [run_one() for _ in range(10)]:  # warm up: the pools reach their size
        assert wait_state(client, session_id, "finished", "failed")["state"] == "finished"
    files, threads = open_files(), threading.active_count()

    # Two long sessions hold both running slots: the thousand started ones queue behind them.
    blockers = [create(client, controller="sine", parameters={"steps": 100_000}) for _ in "ab"]
    for blocker in blockers:
        client.post(f"/sessions/{blocker['id']}/start")
    ids = [run_one() for _ in range(SESSIONS)]
    states = {s["state"] for s in sessions(client) if s["id"] in set(ids)}
    queued_files, queued_threads = open_files(), threading.active_count()
    for blocker in blockers:
        client.post(f"/sessions/{blocker['id']}/stop")

    # Then they run, two at a time, first come first served: the last one ends last or so.
    give_up = time.monotonic() + DEADLINE_S
    most_files, most_threads = queued_files, queued_threads
    while True:
        last = client.get(f"/sessions/{ids[-1]}").json()
        most_files = max(most_files, open_files())
        most_threads = max(most_threads, threading.active_count())
        if last["state"] not in ("queued", "running"):
            page = sessions(client)
            if not [s for s in page if s["state"] in ("queued", "running")]:
                break
        assert time.monotonic() < give_up, f"sessions still live: {last}"
        time.sleep(0.02)
    ran = {s["id"]: s for s in page if s["id"] in set(ids)}

    print(
        f"{SESSIONS} sessions: open files {files} before, {queued_files} with them queued, at "
        f"most {most_files} while they ran, {open_files()} after; threads {threads} before, "
        f"{queued_threads} with them queued, at most {most_threads} while they ran, "
        f"{threading.active_count()} after"
    )
    assert states == {"queued"}
    assert {s["state"] for s in ran.values()} == {"finished"}
    assert queued_threads <= threads + THREAD_SLACK
    assert most_threads <= threads + THREAD_SLACK
    assert max(queued_files, most_files, open_files()) <= files + FD_SLACK
    assert client.post("/sessions", json=TINY | {"robot": robot}).status_code == 201


def sessions(client) -> list[dict]:
    """Every session (newest first)."""
    return client.get("/sessions", params={"limit": 10_000}).json()["data"]
