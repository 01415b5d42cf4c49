"""`voxplore simulate --robot FILE`: a VoxCAD file run with its own thermal actuation, and a clear
error for a file that cannot be read."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from server.cli import main
from sim import advance, build_model, centre_of_mass, initial_state
from sim.control import hold
from sim.voxcad import load_robot_file, thermal_control


def test_a_walker_file_runs_with_its_own_actuation(
    reference_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = reference_dir / "vxa" / "evosoro_Example_withPhaseOffset.vxa"
    with pytest.warns(UserWarning):  # the reader's notes on evosoro's quirks
        assert main(["simulate", "--robot", str(path), "--seconds", "1"]) == 0
        robot = load_robot_file(path)
        model = build_model(robot)
    out = capsys.readouterr().out
    assert "evosoro_Example_withPhaseOffset (its own thermal actuation): 79 voxels" in out
    moved_cm = float(re.search(r"moved ([+-][0-9.]+) cm", out).group(1))
    voxel_m = robot.voxel_size_m
    start = centre_of_mass(model, initial_state(model))

    # What the CLI printed is the file's own actuation run for 1 s by the Python API (the engine
    # the physics oracles check), to the digits it prints.
    walking = initial_state(model)
    advance(model, walking, thermal_control(robot), 1.0)
    walked = centre_of_mass(model, walking) - start
    assert f"t =   1 s   centre of mass x = {(start[0] + walked[0]) * 100:+7.3f} cm" in out
    assert f"moved {walked[0] * 100:+.2f} cm along x in 1 simulated s" in out

    # The physics behind it. The file's temperature wave starts at its InitCmTime, 0.3 s: until
    # then the run is, bit for bit, the same robot with its actuation off.
    assert model.temperature_start_s == 0.3
    resting, early = initial_state(model), initial_state(model)
    advance(model, early, thermal_control(robot), 0.3)
    advance(model, resting, hold(model.cell_count), 0.3)
    for name, got, want in zip(resting._fields, early, resting, strict=True):
        assert got.tobytes() == want.tobytes(), f"{name} differs before the wave starts"
    # Actuation off, nothing drives it: it only settles under its weight, by less than a voxel
    # (a 5-voxel column's static sag, ρ g h² / 2E, is 2.5 mm for its ρ = 10⁶ kg/m³, E = 5 MPa).
    advance(model, resting, hold(model.cell_count), 0.7)
    settled = centre_of_mass(model, resting) - start
    assert np.all(np.abs(settled) < voxel_m)
    # With it on, the robot walks: further than its own length in the 0.7 s of the wave.
    length_m = voxel_m * np.count_nonzero(robot.material_grid.any(axis=(1, 2)))
    assert abs(moved_cm / 100 - settled[0]) > length_m


def test_an_unreadable_robot_file_is_a_message_and_exit_status_1(tmp_path, capsys):
    broken = tmp_path / "broken.vxa"
    broken.write_text("<VXA><Simulator>", encoding="latin-1")
    assert main(["simulate", "--robot", str(broken)]) == 1
    assert "broken.vxa" in capsys.readouterr().err
    assert main(["simulate", "--robot", str(tmp_path / "missing.vxa")]) == 1
    assert "missing.vxa" in capsys.readouterr().err
