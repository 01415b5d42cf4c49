"""Request latency of the service while two sessions run, and the sessions' simulation speed.

Run: ``uv run python bench/bench_api.py [--seconds 30] [--interval 2.0]``. Starts
``voxplore serve`` in its own process on a temporary data folder, creates and starts two TiPI
inchworm sessions, then for `--seconds` drives the API as a client would (poll a session, PATCH
a parameter, read a page of steps, list sessions, create and delete a session) and prints the
latency percentiles per kind of request and overall, and each session's simulated seconds per
wall second over the same window. Requests are paced at `--rate` per second (default 50), as
a dashboard polling two sessions would send them; `--rate 1000` hammers the server instead.
"""

from __future__ import annotations

import argparse
import os
import platform
import socket
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import httpx
import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[1]
STARTUP_DEADLINE_S = 120.0


def free_port() -> int:
    """A TCP port nothing listens on."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def start_server(data_dir: Path, port: int) -> subprocess.Popen:
    """`voxplore serve` in a child process (its log goes to data_dir/server.log)."""
    env = {**os.environ, "VOXPLORE_DATA_DIR": str(data_dir), "VOXPLORE_PORT": str(port)}
    env["VOXPLORE_LOG_LEVEL"] = "warning"  # no access log: the figures are the service's
    log = (data_dir / "server.log").open("wb")
    return subprocess.Popen(
        [sys.executable, "-m", "server.cli", "serve"],
        cwd=REPO_ROOT,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )


def wait_until_up(client: httpx.Client, process: subprocess.Popen) -> None:
    """Poll /health until the server answers."""
    give_up = time.monotonic() + STARTUP_DEADLINE_S
    while time.monotonic() < give_up:
        if process.poll() is not None:
            raise SystemExit("the server exited during start-up")
        try:
            if client.get("/health").status_code == 200:
                return
        except httpx.TransportError:
            pass
        time.sleep(0.1)
    raise SystemExit("the server did not start in time")


def latest_time_s(client: httpx.Client, session_id: str) -> float:
    """Body time of a session's last recorded step (s)."""
    count = client.get(f"/sessions/{session_id}/steps", params={"limit": 1}).json()["count"]
    if count == 0:
        return 0.0
    page = client.get(f"/sessions/{session_id}/steps", params={"offset": count - 1, "limit": 1})
    return page.json()["data"][0]["time_s"]


def drive(
    client: httpx.Client, sessions: list[str], seconds: float, rate_hz: float
) -> dict[str, list[float]]:
    """Issue a mix of requests at about `rate_hz` for `seconds`; latency (s) per kind."""
    latencies: dict[str, list[float]] = defaultdict(list)

    def timed(kind: str, method: str, url: str, **kwargs) -> httpx.Response:
        started = time.perf_counter()
        response = client.request(method, url, **kwargs)
        latencies[kind].append(time.perf_counter() - started)
        if response.status_code >= 400:
            raise SystemExit(f"{method} {url} answered {response.status_code}: {response.text}")
        return response

    started = time.monotonic()
    give_up = started + seconds
    round_number = 0
    sent = 0
    while time.monotonic() < give_up:
        # Pace like a dashboard would (open loop): never ahead of the requested rate.
        ahead_s = started + sent / rate_hz - time.monotonic()
        if ahead_s > 0:
            time.sleep(ahead_s)
        session_id = sessions[round_number % len(sessions)]
        timed("GET session", "GET", f"/sessions/{session_id}")
        noise = 0.01 if round_number % 2 else 0.02
        timed(
            "PATCH parameters", "PATCH", f"/sessions/{session_id}/parameters", json={"noise": noise}
        )
        timed(
            "GET steps (page of 50)",
            "GET",
            f"/sessions/{session_id}/steps",
            params={"offset": 0, "limit": 50},
        )
        timed("GET sessions", "GET", "/sessions")
        if round_number % 10 == 0:
            created = timed("POST session", "POST", "/sessions", json={"robot": "inchworm"})
            timed("DELETE session", "DELETE", f"/sessions/{created.json()['id']}")
        round_number += 1
        sent = sum(len(values) for values in latencies.values())
    return latencies


def percentiles_ms(values: list[float]) -> tuple[float, float, float]:
    """p50, p99 and max in milliseconds."""
    array = np.array(values) * 1e3
    return float(np.percentile(array, 50)), float(np.percentile(array, 99)), float(array.max())


def main() -> None:
    """Start a server, run two sessions, drive the API, print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0, help="measurement window (s)")
    parser.add_argument("--interval", type=float, default=2.0, help="control interval (s)")
    parser.add_argument("--rate", type=float, default=50.0, help="requests per second")
    args = parser.parse_args()

    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="voxplore-bench-") as folder:
        port = free_port()
        process = start_server(Path(folder), port)
        client = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30.0)
        try:
            wait_until_up(client, process)
            body = {
                "robot": "inchworm",
                "parameters": {"control_interval_s": args.interval, "steps": 100_000},
            }
            sessions = [client.post("/sessions", json=body).json()["id"] for _ in range(2)]
            for session_id in sessions:
                client.post(f"/sessions/{session_id}/start")
            # Wait for each session's first step (set-up and kernel loading are not measured).
            while any(client.get(f"/sessions/{s}").json()["steps_done"] < 1 for s in sessions):
                time.sleep(0.1)
            time_0 = {s: latest_time_s(client, s) for s in sessions}
            wall_0 = time.monotonic()
            latencies = drive(client, sessions, args.seconds, args.rate)
            wall = time.monotonic() - wall_0
            simulated = {s: latest_time_s(client, s) - time_0[s] for s in sessions}
            for session_id in sessions:
                client.post(f"/sessions/{session_id}/stop")
        finally:
            client.close()
            process.terminate()
            process.wait(60)

    print(
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, load average before "
        f"{load_before:.1f}; 2 TiPI inchworm sessions at "
        f"{args.interval} s per step, {wall:.0f} s window"
    )
    print(f"{'request':<24} {'n':>6} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8}")
    every = []
    for kind, values in latencies.items():
        every += values
        p50, p99, worst = percentiles_ms(values)
        print(f"{kind:<24} {len(values):>6} {p50:>8.2f} {p99:>8.2f} {worst:>8.2f}")
    p50, p99, worst = percentiles_ms(every)
    print(f"{'all':<24} {len(every):>6} {p50:>8.2f} {p99:>8.2f} {worst:>8.2f}")
    for index, session_id in enumerate(sessions, start=1):
        print(f"session {index}: {simulated[session_id] / wall:.2f} simulated s per wall s")


if __name__ == "__main__":
    main()
