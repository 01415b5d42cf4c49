"""While the physics kernels compile, a session says so: the compile watch sees numba's real
compilations, and a session started while the kernel warm-up compiles waits for it, says
"compiling physics kernels (first run only)…" and then runs. The service answers meanwhile.

The warm-up of these tests is a real numba compilation that the test holds open
(`tests.server.compiling`), instead of a minute on a cold cache.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from numba import njit
from numba.extending import overload

from server.app import create_app
from server.kernels import LOADING_NOTE, KernelWarmup
from server.settings import Settings
from sim.compilation import COMPILING_NOTE, compile_watch
from tests.server.compiling import HOLD_LIMIT_S, held_compilation
from tests.server.conftest import TEST_HOST, create, wait_until

FIRST_STEP_DEADLINE_S = 300.0
"""The warm-up here compiles no physics: on a cold cache a session's first step compiles the
kernels itself (about a minute, more on a loaded machine)."""


@pytest.fixture
def release() -> Iterator[threading.Event]:
    event = threading.Event()
    yield event
    event.set()  # never leave a compilation (and numba's compiler lock) held


def test_the_watch_sees_a_real_compilation_and_counts_nested_ones_once() -> None:
    watch = compile_watch()
    seen_inside: list[bool] = []

    def probe() -> None:
        pass

    @overload(probe)
    def _typing_probe() -> Callable[[], None]:
        seen_inside.append(watch.compiling)
        return lambda: None

    @njit(cache=False)
    def inner(x: float) -> float:
        probe()
        return 2.0 * x

    @njit(cache=False)
    def outer(x: float) -> float:
        return inner(x) + 1.0

    before = watch.compilations
    assert outer(1.0) == 3.0
    assert seen_inside == [True]
    assert not watch.compiling
    assert watch.compilations == before + 1  # `inner` compiled inside `outer`'s compilation
    outer(2.0)
    assert watch.compilations == before + 1  # compiled once: no new compilation


def test_a_session_waits_for_compiling_kernels_and_says_so(
    tmp_path: Path, release: threading.Event
) -> None:
    inside = threading.Event()
    kernels = KernelWarmup(held_compilation(release, inside))
    settings = Settings(data_dir=tmp_path, viewer_enabled=False, allowed_hosts=[TEST_HOST])
    with TestClient(create_app(settings, kernels=kernels)) as client:
        assert inside.wait(30.0), "the warm-up began as the service started"
        assert client.get("/health").status_code == 200  # the service answers meanwhile
        session = create(client)
        started = client.post(f"/sessions/{session['id']}/start").json()
        assert started["state"] == "running"
        assert COMPILING_NOTE in started["message"]
        listed = client.get("/sessions").json()["data"][0]
        assert COMPILING_NOTE in listed["message"]
        waiting = client.get(f"/sessions/{session['id']}").json()
        assert waiting["steps_done"] == 0 and COMPILING_NOTE in waiting["message"]
        assert "calibrating" not in waiting["message"]  # it has not begun its calibration
        release.set()
        ran = wait_until(
            client, session["id"], lambda s: s["steps_done"] >= 1, FIRST_STEP_DEADLINE_S
        )
        assert COMPILING_NOTE not in ran["message"]
        assert kernels.ready and kernels.compiled


def test_a_waiting_session_can_be_paused_and_stopped(
    tmp_path: Path, release: threading.Event
) -> None:
    inside = threading.Event()
    kernels = KernelWarmup(held_compilation(release, inside))
    settings = Settings(data_dir=tmp_path, viewer_enabled=False, allowed_hosts=[TEST_HOST])
    with TestClient(create_app(settings, kernels=kernels)) as client:
        assert inside.wait(30.0)
        session = create(client)
        client.post(f"/sessions/{session['id']}/start")
        paused = client.post(f"/sessions/{session['id']}/pause").json()
        assert paused["state"] == "paused" and COMPILING_NOTE not in paused["message"]
        client.post(f"/sessions/{session['id']}/resume")
        stopped = client.post(f"/sessions/{session['id']}/stop").json()
        assert stopped["state"] == "stopped"
        release.set()
        assert kernels.wait(30.0)
        assert client.get(f"/sessions/{session['id']}").json()["steps_done"] == 0


def test_without_the_start_up_warm_up_the_first_session_starts_it(tmp_path: Path) -> None:
    loading = threading.Event()
    release = threading.Event()
    calls: list[int] = []

    def warm_from_cache() -> None:  # a warm cache: numba loads, compiles nothing
        calls.append(1)
        loading.set()
        release.wait(HOLD_LIMIT_S)

    kernels = KernelWarmup(warm_from_cache)
    settings = Settings(
        data_dir=tmp_path, viewer_enabled=False, allowed_hosts=[TEST_HOST], warm_up_kernels=False
    )
    try:
        with TestClient(create_app(settings, kernels=kernels)) as client:
            session = create(client)
            assert not loading.is_set()  # not at start-up
            client.post(f"/sessions/{session['id']}/start")
            assert loading.wait(30.0)
            waiting = client.get(f"/sessions/{session['id']}").json()
            assert LOADING_NOTE in waiting["message"] and COMPILING_NOTE not in waiting["message"]
            release.set()
            wait_until(
                client, session["id"], lambda s: s["state"] == "finished", FIRST_STEP_DEADLINE_S
            )
            assert calls == [1] and not kernels.compiled
    finally:
        release.set()
