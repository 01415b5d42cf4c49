"""`/sweeps`: a sweep runs in its own process while the service answers; the token and origin
rules hold; a bad spec is a 422 that says what to fix."""

from __future__ import annotations

import time

from tests.experiment.sweep_checks import QUICK_REPLAY, QUICK_SETTINGS
from tests.server.conftest import DEADLINE_S

TOKEN = "s3cret-token"
EVIL = "https://evil.example"


def quick_toml(seeds: list[int]) -> str:
    """A sweep spec of short runs over `seeds`, without controls."""
    lines = ["controls = false", "[settings]"]
    lines += [f"{name} = {value!r}" for name, value in QUICK_SETTINGS.items()]
    lines += ["[replay]"] + [f"{name} = {value!r}" for name, value in QUICK_REPLAY.items()]
    lines += ["[grid]", f"seed = {seeds}"]
    return "\n".join(lines) + "\n"


def test_a_sweep_runs_beside_a_responsive_service(make_client) -> None:
    client = make_client(api_token=TOKEN, sweep_backend="pool", sweep_cpus=1)
    auth = {"Authorization": f"Bearer {TOKEN}"}
    created = client.post("/sweeps", json={"spec": quick_toml([1, 2])}, headers=auth)
    assert created.status_code == 201, created.text
    sweep_id = created.json()["id"]
    assert [s["id"] for s in client.get("/sweeps").json()["data"]] == [sweep_id]
    give_up = time.monotonic() + 4 * DEADLINE_S
    slowest_health_s = 0.0
    while True:
        started = time.monotonic()
        assert client.get("/health").status_code == 200
        slowest_health_s = max(slowest_health_s, time.monotonic() - started)
        sweep = client.get(f"/sweeps/{sweep_id}").json()
        if sweep["state"] not in ("starting", "running"):
            break
        assert time.monotonic() < give_up, f"the sweep did not end: {sweep}"
        time.sleep(0.2)  # polling interval, not a wait for an outcome
    assert sweep["state"] == "finished", sweep
    assert sweep["progress"]["done"] == 2 and sweep["progress"]["total"] == 2
    assert sorted(cell["seed"] for cell in sweep["cells"]) == [1, 2]
    assert {cell["status"] for cell in sweep["cells"]} == {"done"}
    assert slowest_health_s < 5.0


def test_starting_or_stopping_a_sweep_needs_the_token_and_our_origin(make_client) -> None:
    client = make_client(api_token=TOKEN)
    body = {"spec": quick_toml([1])}
    assert client.post("/sweeps", json=body).status_code == 401
    wrong = client.post("/sweeps", json=body, headers={"Authorization": "Bearer nope"})
    assert wrong.status_code == 403
    foreign = client.post(
        "/sweeps", json=body, headers={"Authorization": f"Bearer {TOKEN}", "Origin": EVIL}
    )
    assert foreign.status_code == 403 and "another origin" in foreign.json()["detail"]
    assert client.post("/sweeps/abc/stop").status_code == 401
    assert client.get("/sweeps").json() == {"data": [], "count": 0}


def test_a_bad_spec_is_a_422_that_says_what_to_fix(client) -> None:
    cases = {
        "[grid\nseed = 1": "not valid TOML",
        "[grid]\nepz = [1.0]": "unknown setting(s) epz",
        "[settings]\nrobot = '/etc/robot.vxa'": "sweep a VoxCAD file with `voxplore sweep`",
        "[grid]\nnoise = [-1.0]": "noise",
        "[settings]\nsteps = 100001": "allows at most 100000 (VOXPLORE_MAX_STEPS)",
    }
    for spec, message in cases.items():
        answer = client.post("/sweeps", json={"spec": spec})
        assert answer.status_code == 422, answer.text
        assert message in answer.json()["detail"][0]["msg"]
    assert client.get("/sweeps").json()["count"] == 0


def test_an_unknown_sweep_is_a_404(client) -> None:
    assert client.get("/sweeps/nosuch").status_code == 404
    assert client.get("/sweeps/..%2F..").status_code == 404
    assert client.post("/sweeps/nosuch/stop").status_code == 404
