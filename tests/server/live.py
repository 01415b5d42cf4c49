"""A live service for client tests: the app on uvicorn in a thread, on a loopback address, bound
with `server.serve.bind_socket` like `voxplore serve` binds it (TLS too when asked).

    with LiveService(tmp_path, host="127.0.0.2", api_token="s3cret") as service:
        VoxploreClient(service.url, token="s3cret")
"""

from __future__ import annotations

import queue
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import uvicorn

from server.app import create_app
from server.serve import bind_socket
from server.settings import Settings

STARTUP_TIMEOUT_S = 60.0


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port free on `host` now."""
    with socket.socket() as probe:
        probe.bind((host, 0))
        return int(probe.getsockname()[1])


class LiveService:
    """The service (no viewer unless asked) until the `with` block ends."""

    def __init__(self, data_dir: Path, host: str = "127.0.0.1", **settings: Any) -> None:
        settings.setdefault("viewer_enabled", False)
        self.settings = Settings(data_dir=data_dir, host=host, port=free_port(host), **settings)
        self.app = create_app(self.settings)
        self._socket = bind_socket(host, self.settings.port)
        config = uvicorn.Config(
            self.app,
            log_level="warning",
            lifespan="on",
            timeout_graceful_shutdown=5,
            ssl_certfile=self.settings.tls_certfile,
            ssl_keyfile=self.settings.tls_keyfile,
        )
        self.server = uvicorn.Server(config)
        self._thread = threading.Thread(
            target=self.server.run, kwargs={"sockets": [self._socket]}, daemon=True
        )
        scheme = "https" if self.settings.tls_certfile else "http"
        self.url = f"{scheme}://{host}:{self.settings.port}"

    def __enter__(self) -> LiveService:
        self._thread.start()
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while not self.server.started:
            if time.monotonic() > deadline or not self._thread.is_alive():
                raise RuntimeError("the service did not start")
            time.sleep(0.02)
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        self.server.should_exit = True
        self._thread.join(timeout=30.0)
        self._socket.close()


class Lines:
    """The lines a child process prints, read in a thread of their own, so that waiting for one
    has a deadline even when the child prints nothing (a bare `readline` would block)."""

    def __init__(self, stream: IO[str]) -> None:
        self.seen: list[str] = []
        self._queue: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._read, args=(stream,), daemon=True).start()

    def _read(self, stream: IO[str]) -> None:
        for line in stream:
            self._queue.put(line.rstrip("\n"))
        self._queue.put(None)  # end of output

    def wait_for(self, done: Callable[[list[str]], bool], deadline_s: float) -> list[str]:
        """Lines until `done(lines so far)`; AssertionError at the deadline or the output's end."""
        give_up = time.monotonic() + deadline_s
        while not done(self.seen):
            try:
                line = self._queue.get(timeout=max(0.0, give_up - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"not seen within {deadline_s} s: {self.seen}") from None
            if line is None:
                raise AssertionError(f"the output ended first: {self.seen}")
            self.seen.append(line)
        return self.seen

    def to_the_end(self, deadline_s: float) -> list[str]:
        """Every line, once the output has ended (AssertionError at the deadline)."""
        give_up = time.monotonic() + deadline_s
        while True:
            try:
                line = self._queue.get(timeout=max(0.0, give_up - time.monotonic()))
            except queue.Empty:
                raise AssertionError(
                    f"the output went on past {deadline_s} s: {self.seen}"
                ) from None
            if line is None:
                self._queue.put(None)  # ended for any later call too
                return self.seen
            self.seen.append(line)
