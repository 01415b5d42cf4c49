"""`explore` / `reproduce --robot PATH.vxa`: the run keeps the file it explored (a copy in its
directory and the SHA-256 of its bytes), and `analyse` replays on that very robot, or refuses
with one line when no file with those bytes is to be found."""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from experiment.runs import read_run, write_run
from server.cli import main
from sim.robots import robot_file
from tests.experiment.conftest import WAVE, motor_run

TINY_REPLAY_ARGS = [
    "--replays", "1", "--measured-cycles", "2", "--warmup-cycles", "0", "--mi-steps", "8",
    "--mi-surrogates", "5", "--workers", "1",
]  # fmt: skip


def _robot_file(folder: Path, name: str = "inchworm") -> Path:
    path = folder / f"my-{name}.vxa"
    path.write_text(robot_file(name), encoding="iso-8859-1")
    return path


def test_explore_on_a_file_keeps_the_file_and_its_fingerprint(tmp_path):
    source = _robot_file(tmp_path)
    out = tmp_path / "run"
    args = ["explore", "--robot", str(source), "--steps", "3", "--interval", "0.1"]
    assert main([*args, "--out", str(out)]) == 0
    kept = out / "robot.vxa"
    assert kept.read_bytes() == source.read_bytes()
    run = read_run(out)
    assert run.n_steps == 3 and run.motors.shape == (3, 3)
    assert run.params["robot_sha256"] == hashlib.sha256(source.read_bytes()).hexdigest()
    assert run.params["robot_source"] == str(source)
    assert run.params["robot"] == str(kept)
    assert json.loads((out / "params.json").read_text())["robot"] == str(kept)


def _wave_run_on_file(tmp_path: Path) -> tuple[Path, Path]:
    """A run directory of a recorded travelling wave on a robot file, kept as `explore` does."""
    source = _robot_file(tmp_path)
    run_dir = tmp_path / "run"
    motors = np.vstack([np.zeros((2, 3)), np.tile(WAVE, (3, 1))])
    record = motor_run(motors)
    digest = hashlib.sha256(source.read_bytes()).hexdigest()
    params = record.params | {"robot": str(run_dir / "robot.vxa"), "robot_sha256": digest}
    write_run(run_dir, replace(record, params=params))
    (run_dir / "robot.vxa").write_bytes(source.read_bytes())
    return source, run_dir


def test_analyse_replays_on_the_runs_own_copy(tmp_path, monkeypatch):
    source, run_dir = _wave_run_on_file(tmp_path)
    source.write_text(robot_file("legged"), encoding="iso-8859-1")  # the original edited since
    monkeypatch.chdir(tmp_path / "..")  # the recorded path is not where the run is looked up
    assert main(["analyse", str(run_dir), *TINY_REPLAY_ARGS]) == 0
    report = json.loads((run_dir / "analysis" / "report.json").read_text())
    assert report["robot"] == str(run_dir / "robot.vxa")
    assert report["runs"][0]["cycle_lengths"] == [3]


def test_analyse_refuses_a_robot_file_with_other_bytes(tmp_path, capsys):
    _, run_dir = _wave_run_on_file(tmp_path)
    other = _robot_file(tmp_path, "legged")
    assert main(["analyse", str(run_dir), "--robot", str(other), *TINY_REPLAY_ARGS]) == 1
    error = capsys.readouterr().err
    assert "no robot file with the bytes this run used" in error and error.count("\n") == 1
    (run_dir / "robot.vxa").write_bytes(other.read_bytes())  # the run's copy replaced
    assert main(["analyse", str(run_dir), *TINY_REPLAY_ARGS]) == 1
    error = capsys.readouterr().err
    assert "the file differs" in error and "--robot PATH" in error and error.count("\n") == 1
    assert not (run_dir / "analysis").exists()


def test_analyse_of_a_session_on_an_uploaded_robot_fetches_its_file(tmp_path, monkeypatch):
    """`analyse ID --service URL`: the session's uploaded robot is fetched from the service,
    checked against the SHA-256 digits its name ends in, and replayed on."""
    from tests.experiment.test_analyse_sources import DEADLINE_S, SINE_SESSION
    from tests.web.service import LiveService

    for name in [name for name in os.environ if name.startswith("VOXPLORE_")]:
        monkeypatch.delenv(name)
    data = robot_file("inchworm").encode("iso-8859-1")
    with LiveService(tmp_path / "service", viewer_enabled=False) as service:
        files = {"file": ("walker.vxa", data, "text/xml")}
        robot = service.api.post("/robots", files=files).json()["name"]
        assert robot == f"walker-{hashlib.sha256(data).hexdigest()[:8]}"
        created = service.api.post("/sessions", json=SINE_SESSION | {"robot": robot}).json()
        assert service.api.post(f"/sessions/{created['id']}/start").status_code == 200
        give_up = time.monotonic() + DEADLINE_S
        while service.api.get(f"/sessions/{created['id']}").json()["state"] != "finished":
            assert time.monotonic() < give_up, "the session never finished"
            time.sleep(0.05)
        out = tmp_path / "analysis"
        args = ["analyse", created["id"], "--service", str(service.api.base_url)]
        assert main([*args, "--out", str(out), *TINY_REPLAY_ARGS]) == 0
    assert (out / "robot.vxa").read_bytes() == data
    report = json.loads((out / "report.json").read_text())
    assert report["robot"] == str(out / "robot.vxa")
    assert report["runs"][0]["cycle_lengths"] == [5]


def test_reproduce_on_a_file_explores_and_keeps_one_copy(tmp_path):
    source = _robot_file(tmp_path)
    out = tmp_path / "repro"
    args = ["reproduce", "--robot", str(source), "--seeds", "1", "--out", str(out)]
    tiny = ["--steps", "6", "--interval", "0.1", "--no-controls", "--replay-interval", "0.5"]
    assert main([*args, *tiny, *TINY_REPLAY_ARGS]) == 0
    digest = hashlib.sha256(source.read_bytes()).hexdigest()
    for folder in (out, out / "run-seed1"):
        assert (folder / "robot.vxa").read_bytes() == source.read_bytes()
    run = read_run(out / "run-seed1")
    assert run.params["robot_sha256"] == digest and run.params["robot"] == str(out / "robot.vxa")
    assert json.loads((out / "report.json").read_text())["robot"] == str(out / "robot.vxa")
