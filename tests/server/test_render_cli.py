"""`voxplore render` of a run directory: a 20-step `voxplore explore` run becomes an MP4 and a
GIF whose decoded frame counts are fps × recorded duration / speed + 1; bad input is one line on
stderr and exit status 1."""

from __future__ import annotations

import shutil
from pathlib import Path

import av
import pytest

from experiment.runs import POSES_FILE
from server.cli import main

STEPS = 20
INTERVAL_S = 0.25


def frame_count(path: Path) -> tuple[int, tuple[int, ...]]:
    with av.open(str(path)) as container:
        frames = [frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)]
    return len(frames), frames[0].shape


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("render") / "run"
    args = ["explore", "--steps", str(STEPS), "--interval", str(INTERVAL_S), "--seed", "4"]
    assert main([*args, "--out", str(out)]) == 0
    return out


def test_render_writes_a_playable_mp4_and_gif_of_a_20_step_run(run_dir, tmp_path, capsys):
    mp4 = tmp_path / "run.mp4"
    options = ["--size", "128x96", "--fps", "10", "--speed", "0.5"]
    assert main(["render", str(run_dir), "--out", str(mp4), *options]) == 0
    duration_s = STEPS * INTERVAL_S  # the rest pose at 0 s to the end of step 20
    assert frame_count(mp4) == (round(duration_s * 10 / 0.5) + 1, (96, 128, 3))
    assert "wrote" in capsys.readouterr().out
    gif = tmp_path / "steps.gif"
    assert main(["render", str(run_dir), "--out", str(gif), "--to-step", "8", *options]) == 0
    assert frame_count(gif) == (round(8 * INTERVAL_S * 10 / 0.5) + 1, (96, 128, 3))


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["{run}", "--out", "{tmp}/a.avi"], "unknown video type '.avi'"),
        (["{run}", "--out", "{tmp}/a.mp4", "--from-step", "30"], "from-step 30 is past its end"),
        (["{run}", "--out", "{tmp}/a.mp4", "--from-step", "5", "--to-step", "2"], "bad step range"),
        (["{run}", "--out", "{tmp}/a.mp4", "--size", "101x80"], "even number"),
        (["{tmp}/nothing", "--out", "{tmp}/a.mp4", "--data-dir", "{tmp}"], "no voxplore data in"),
        (["{bare}", "--out", "{tmp}/a.mp4"], "has no recorded poses"),
    ],
)
def test_bad_input_is_one_line_and_status_1(run_dir, tmp_path, capsys, arguments, message):
    bare = tmp_path / "bare"  # a run recorded before poses were (or a rig run): no poses file
    shutil.copytree(run_dir, bare)
    (bare / POSES_FILE).unlink()
    filled = [a.format(run=run_dir, tmp=tmp_path, bare=bare) for a in arguments]
    assert main(["render", *filled]) == 1
    error = capsys.readouterr().err
    assert message in error and error.count("\n") == 1 and "Traceback" not in error
    assert not (tmp_path / "a.mp4").exists()


def test_size_must_read_w_x_h(run_dir, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["render", str(run_dir), "--out", "a.mp4", "--size", "big"])
    assert exit_.value.code == 2 and "give WIDTHxHEIGHT" in capsys.readouterr().err
