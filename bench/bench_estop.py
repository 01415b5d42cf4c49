"""E-stop latency over REST under load: two sessions running and 50 stream clients.

Run: ``uv run python bench/bench_estop.py [--estops 200] [--rate 5] [--clients 50]``. Starts an
emulated rig (a pty, in this process) and ``voxplore serve`` in its own process with a token and
that rig, connects it, creates and starts two TiPI inchworm sessions (`--interval` s per control
step, default 2), opens `--clients` slow websocket clients on their streams (half never read,
half read 4 KiB a second: `bench_stream.SlowClient`), then sends `POST /rig/estop` `--estops`
times at `--rate` per second and prints the latency percentiles (p50, p99, max), the machine's
load average and the sessions' simulated seconds per wall second over the same window. The goal
(issue 18): p99 under 50 ms. The first e-stop latches the rig; the others re-latch it, through
the same call (the driver's STOP, re-sent until the device reports its flag, never waited for).
"""

from __future__ import annotations

import argparse
import os
import platform
import secrets
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_api import free_port, latest_time_s, wait_until_up
from bench_stream import SlowClient

from hardware.device_model import RigPhysics
from hardware.emulator import EmulatedRig

REPO_ROOT = Path(__file__).resolve().parents[1]
GOAL_P99_S = 0.050


def start_server(data_dir: Path, port: int, token: str, rig_port: str) -> subprocess.Popen:
    """`voxplore serve` with a token and the emulated rig (log: data_dir/server.log)."""
    env = {
        **os.environ,
        "VOXPLORE_DATA_DIR": str(data_dir),
        "VOXPLORE_PORT": str(port),
        "VOXPLORE_VIEWER_PORT": "0",
        "VOXPLORE_API_TOKEN": token,
        "VOXPLORE_RIG_PORT": rig_port,
        "VOXPLORE_LOG_LEVEL": "warning",
    }
    log = (data_dir / "server.log").open("wb")
    return subprocess.Popen(
        [sys.executable, "-m", "server.cli", "serve"],
        cwd=REPO_ROOT,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )


def percentile(values: list[float], fraction: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(fraction * (len(ordered) - 1)))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--estops", type=int, default=200, help="e-stops to send")
    parser.add_argument("--rate", type=float, default=5.0, help="e-stops per second")
    parser.add_argument("--clients", type=int, default=50, help="slow stream clients")
    parser.add_argument("--interval", type=float, default=2.0, help="control interval (s)")
    args = parser.parse_args()
    token = secrets.token_urlsafe(16)
    port = free_port()
    with (
        tempfile.TemporaryDirectory(prefix="bench-estop-") as folder,
        EmulatedRig(physics=RigPhysics().noiseless(), seed=1) as rig,
    ):
        server = start_server(Path(folder), port, token, rig.port)
        headers = {"Authorization": f"Bearer {token}"}
        api = httpx.Client(base_url=f"http://127.0.0.1:{port}", headers=headers, timeout=30.0)
        clients: list[SlowClient] = []
        try:
            wait_until_up(api, server)
            api.post("/rig/connect").raise_for_status()
            session_ids = []
            for seed in (1, 2):
                created = api.post(
                    "/sessions",
                    json={
                        "robot": "inchworm",
                        "controller": "tipi",
                        "seed": seed,
                        "parameters": {"steps": 100_000, "control_interval_s": args.interval},
                    },
                )
                created.raise_for_status()
                session_ids.append(created.json()["id"])
                api.post(f"/sessions/{session_ids[-1]}/start").raise_for_status()
            give_up = time.monotonic() + 300
            while any(latest_time_s(api, sid) == 0.0 for sid in session_ids):
                if time.monotonic() > give_up:
                    raise SystemExit("the sessions made no step in 300 s")
                time.sleep(0.2)
            for index in range(args.clients):
                path = f"/sessions/{session_ids[index % 2]}/stream?voxels=true"
                clients.append(SlowClient(port, path, reads=index % 2 == 1))
            started_s = [latest_time_s(api, sid) for sid in session_ids]
            wall_start = time.perf_counter()
            latencies_s: list[float] = []
            period_s = 1.0 / args.rate
            next_s = time.perf_counter()
            for _ in range(args.estops):
                before = time.perf_counter()
                answer = api.post("/rig/estop")
                latencies_s.append(time.perf_counter() - before)
                if answer.status_code != 200 or not answer.json()["estop_latched"]:
                    raise SystemExit(f"e-stop answered {answer.status_code}: {answer.text}")
                next_s += period_s
                time.sleep(max(0.0, next_s - time.perf_counter()))
            wall_s = time.perf_counter() - wall_start
            speeds = [
                (latest_time_s(api, sid) - start) / wall_s
                for sid, start in zip(session_ids, started_s, strict=True)
            ]
            vented = rig.snapshot().estop_latched
        finally:
            for client in clients:
                client.close()
            api.close()
            server.terminate()
            server.wait(60)
    load = os.getloadavg()
    p99 = percentile(latencies_s, 0.99)
    print(
        f"{platform.machine()} {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}"
    )
    print(
        f"POST /rig/estop x{len(latencies_s)} at {args.rate:g}/s, 2 sessions running, "
        f"{args.clients} stream clients: p50 {statistics.median(latencies_s) * 1000:.1f} ms, "
        f"p99 {p99 * 1000:.1f} ms, max {max(latencies_s) * 1000:.1f} ms "
        f"(goal p99 < {GOAL_P99_S * 1000:.0f} ms: {'met' if p99 < GOAL_P99_S else 'NOT met'})"
    )
    print(
        "sessions' simulated s per wall s: " + ", ".join(f"{speed:.2f}" for speed in speeds),
        f"| emulator latched: {vented}",
    )


if __name__ == "__main__":
    main()
