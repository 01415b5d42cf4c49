"""The first run's wait: from `voxplore serve`'s start to a session's first control step.

Run: ``uv run python bench/bench_first_run.py [--cache DIR] [--no-warm-up]``. Starts
``voxplore serve`` in its own process on free ports and a temporary data folder, with numba's
cache in `--cache` (default: a new empty folder, a cold cache; give the same folder twice for a
warm one), creates and starts a default inchworm session as soon as /health answers, and prints
each new `message` of the session with its time, the slowest /health answer meanwhile, the
time to the first step, and the server's CPU time (load-independent, unlike the wall time).
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import socket
import subprocess
import tempfile
import time
from pathlib import Path

import httpx

REPO_ROOT = Path(__file__).resolve().parents[1]
DEADLINE_S = 900.0
POLL_S = 0.25


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def cpu_model() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or "unknown"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cache", type=Path, help="NUMBA_CACHE_DIR (default: a new empty one)")
    parser.add_argument("--no-warm-up", action="store_true", help="VOXPLORE_WARM_UP_KERNELS=false")
    args = parser.parse_args()
    cache = args.cache or Path(tempfile.mkdtemp(prefix="voxplore-numba-cache-"))
    port = free_port()
    env = os.environ | {
        "NUMBA_CACHE_DIR": str(cache),
        "VOXPLORE_PORT": str(port),
        "VOXPLORE_VIEWER_PORT": "0",
        "VOXPLORE_DATA_DIR": tempfile.mkdtemp(prefix="voxplore-bench-data-"),
        "VOXPLORE_LOG_LEVEL": "warning",
        "VOXPLORE_WARM_UP_KERNELS": "false" if args.no_warm_up else "true",
    }
    print(f"{cpu_model()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}; cache {cache}")
    started = time.monotonic()
    server = subprocess.Popen(["uv", "run", "voxplore", "serve"], cwd=REPO_ROOT, env=env)
    try:
        run(httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=60.0), started)
    finally:
        server.terminate()
        server.wait(60)
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    print(f"server CPU time: {usage.ru_utime:.1f} s user, {usage.ru_stime:.1f} s system")
    print(f"load at the end {os.getloadavg()[0]:.1f}")


def run(api: httpx.Client, started: float) -> None:
    while True:
        try:
            api.get("/health").raise_for_status()
            break
        except httpx.HTTPError:
            if time.monotonic() - started > DEADLINE_S:
                raise
            time.sleep(0.1)
    print(f"{time.monotonic() - started:6.1f} s  /health answers")
    session = api.post("/sessions", json={"robot": "inchworm", "seed": 1}).json()
    api.post(f"/sessions/{session['id']}/start").raise_for_status()
    shown, slowest_health_s = None, 0.0
    while time.monotonic() - started < DEADLINE_S:
        asked = time.monotonic()
        api.get("/health")
        slowest_health_s = max(slowest_health_s, time.monotonic() - asked)
        record = api.get(f"/sessions/{session['id']}").json()
        if record["message"] != shown:
            shown = record["message"]
            print(f"{time.monotonic() - started:6.1f} s  step {record['steps_done']}: {shown}")
        if record["steps_done"] >= 1:
            print(f"first control step {time.monotonic() - started:.1f} s after the start")
            print(f"slowest /health meanwhile {1e3 * slowest_health_s:.0f} ms")
            return
        time.sleep(POLL_S)
    raise RuntimeError("no first step before the deadline")


if __name__ == "__main__":
    main()
