"""Simulation speed of one running session with and without slow websocket clients.

Run: ``uv run python bench/bench_stream.py [--clients 50] [--seconds 10] [--pairs 3]``. Starts
``voxplore serve`` in its own process on a temporary data folder, creates and starts one sine
inchworm session (`--interval` s per control step, default 0.2), then measures its control steps
per wall second over `--seconds` windows: without stream clients, then with `--clients` slow
clients on ``/sessions/{id}/stream?voxels=true``, alternately, `--pairs` times (the medians are
printed, and each pair, so a busy machine's drift shows). Half of the clients never read
anything after the handshake (their TCP buffers fill up), the other half read 4 KiB a second.
The clients are raw sockets in this process's threads: they cost the server what a slow browser
or script would, and this process almost nothing.
"""

from __future__ import annotations

import argparse
import base64
import os
import platform
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_api import free_port, start_server, wait_until_up

SLOW_READ_BYTES = 4096
SLOW_READ_PERIOD_S = 1.0


class SlowClient:
    """A websocket client that completes the handshake, then reads slowly or not at all."""

    def __init__(self, port: int, path: str, reads: bool) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=30)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 16_384)
        key = base64.b64encode(os.urandom(16)).decode()
        request = (
            f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        )
        self.sock.sendall(request.encode())
        answer = b""
        while b"\r\n\r\n" not in answer:
            chunk = self.sock.recv(1)
            if not chunk:
                raise SystemExit(f"the server closed the stream {path} during the handshake")
            answer += chunk
        if not answer.startswith(b"HTTP/1.1 101"):
            raise SystemExit(f"the stream was refused: {answer!r}")
        self.received = 0
        self._closed = threading.Event()
        self._reader = threading.Thread(target=self._read_slowly, daemon=True) if reads else None
        if self._reader is not None:
            self._reader.start()

    def _read_slowly(self) -> None:
        while not self._closed.wait(SLOW_READ_PERIOD_S):
            try:
                self.received += len(self.sock.recv(SLOW_READ_BYTES))
            except OSError:
                return

    def close(self) -> None:
        self._closed.set()
        self.sock.close()


def steps_done(client: httpx.Client, session_id: str) -> int:
    return client.get(f"/sessions/{session_id}").json()["steps_done"]


def loop_thread_cpu_s(pid: int) -> float:
    """CPU time (s) of the server's main thread, which runs the event loop (Linux: /proc)."""
    fields = Path(f"/proc/{pid}/task/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def measure(client: httpx.Client, session_id: str, pid: int, seconds: float) -> tuple[float, float]:
    """Control steps per wall second of a running session over `seconds`, and the CPU share
    of the server's event-loop thread (% of one core) over the same window."""
    first, cpu_0, started = steps_done(client, session_id), loop_thread_cpu_s(pid), time.monotonic()
    time.sleep(seconds)
    wall = time.monotonic() - started
    steps = steps_done(client, session_id) - first
    return steps / wall, 100 * (loop_thread_cpu_s(pid) - cpu_0) / wall


def main() -> None:
    """Start a server and a session; measure it with and without slow clients."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=50, help="slow stream clients")
    parser.add_argument("--seconds", type=float, default=10.0, help="each measurement window (s)")
    parser.add_argument("--pairs", type=int, default=3, help="without/with windows, alternated")
    parser.add_argument("--interval", type=float, default=0.2, help="control interval (s)")
    args = parser.parse_args()

    load_before = os.getloadavg()[0]
    without: list[tuple[float, float]] = []
    with_clients: list[tuple[float, float]] = []
    with tempfile.TemporaryDirectory(prefix="voxplore-bench-") as folder:
        port = free_port()
        process = start_server(Path(folder), port)
        client = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30.0)
        try:
            wait_until_up(client, process)
            body = {
                "robot": "inchworm",
                "controller": "sine",
                "parameters": {"control_interval_s": args.interval, "steps": 100_000},
            }
            session_id = client.post("/sessions", json=body).json()["id"]
            client.post(f"/sessions/{session_id}/start")
            while steps_done(client, session_id) < 5:  # kernels loaded, first frames out
                time.sleep(0.1)
            path = f"/sessions/{session_id}/stream?voxels=true"
            for _ in range(args.pairs):
                without.append(measure(client, session_id, process.pid, args.seconds))
                clients = [SlowClient(port, path, reads=i % 2 == 1) for i in range(args.clients)]
                time.sleep(1.0)  # the never-reading clients' buffers fill up
                with_clients.append(measure(client, session_id, process.pid, args.seconds))
                for slow in clients:
                    slow.close()
                time.sleep(1.0)
            state = client.get(f"/sessions/{session_id}").json()["state"]
            client.post(f"/sessions/{session_id}/stop")
        finally:
            client.close()
            process.terminate()
            process.wait(60)
            if process.returncode not in (0, -15):
                print((Path(folder) / "server.log").read_text()[-4000:], file=sys.stderr)

    cpu = platform.processor() or platform.machine()
    model = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
    for line in model.splitlines():
        if line.startswith("Model name:"):
            cpu = line.split(":", 1)[1].strip()
    print(
        f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, load average "
        f"before {load_before:.1f}; one sine inchworm session at {args.interval} s per step, "
        f"{args.clients} slow clients (?voxels=true; half never read), {args.seconds:.0f} s "
        f"windows, session still {state}"
    )
    print("         steps/s without, with clients    event-loop thread CPU without, with")
    for index, (off, on) in enumerate(zip(without, with_clients, strict=True), start=1):
        print(f"pair {index}: {off[0]:14.1f} {on[0]:13.1f} {off[1]:27.1f} % {on[1]:6.1f} %")
    off_steps, on_steps = (
        statistics.median(s for s, _ in runs) for runs in (without, with_clients)
    )
    off_cpu, on_cpu = (statistics.median(c for _, c in runs) for runs in (without, with_clients))
    print(
        f"median: {off_steps:.1f} steps/s without, {on_steps:.1f} with {args.clients} slow "
        f"clients (slowdown {100 * (1 - on_steps / off_steps):.1f} %); event-loop thread "
        f"{off_cpu:.1f} % → {on_cpu:.1f} % of a core"
    )


if __name__ == "__main__":
    main()
