"""`voxplore simulate --robot FILE`: a VoxCAD file run with its own thermal actuation, and a clear
error for a file that cannot be read."""

from __future__ import annotations

import re

import pytest

from server.cli import main


def test_a_walker_file_runs_with_its_own_actuation(reference_dir, capsys):
    path = reference_dir / "vxa" / "evosoro_Example_withPhaseOffset.vxa"
    with pytest.warns(UserWarning):  # the reader's notes on evosoro's quirks
        assert main(["simulate", "--robot", str(path), "--seconds", "1"]) == 0
    out = capsys.readouterr().out
    assert "evosoro_Example_withPhaseOffset (its own thermal actuation): 79 voxels" in out
    moved = float(re.search(r"moved ([+-][0-9.]+) cm", out).group(1))
    assert moved != 0.0  # the file's temperature wave (from InitCmTime = 0.3 s on) moved it


def test_an_unreadable_robot_file_is_a_message_and_exit_status_1(tmp_path, capsys):
    broken = tmp_path / "broken.vxa"
    broken.write_text("<VXA><Simulator>", encoding="latin-1")
    assert main(["simulate", "--robot", str(broken)]) == 1
    assert "broken.vxa" in capsys.readouterr().err
    assert main(["simulate", "--robot", str(tmp_path / "missing.vxa")]) == 1
    assert "missing.vxa" in capsys.readouterr().err
