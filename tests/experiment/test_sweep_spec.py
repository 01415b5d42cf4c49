"""Sweep specs: grids and lists of cells, their keys, robots, and the errors of a bad spec."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from experiment.sweep_spec import (
    ROBOT_GENERATORS,
    SweepSpecError,
    expand,
    parse_spec,
    read_spec,
    register_generator,
)
from exploration.robots import load_robot
from server.cli import main
from tests.experiment.sweep_checks import quick_spec

ROOT = Path(__file__).resolve().parents[2]


def test_a_grid_is_the_cartesian_product_of_its_axes(tmp_path: Path) -> None:
    spec = quick_spec({"seed": [1, 2, 3], "eps_c": [1.0, 2.0], "noise": [0.1, 0.2]})
    cells = expand(spec, tmp_path)
    assert len(cells) == 3 * 2 * 2
    combos = {(c.settings.seed, c.settings.eps_c, c.settings.noise) for c in cells}
    assert len(combos) == 12
    assert all(c.settings.steps == 20 for c in cells)  # the shared settings
    assert len({c.key for c in cells}) == 12


def test_explicit_cells_come_after_the_grid(tmp_path: Path) -> None:
    spec = parse_spec(
        {"grid": {"seed": [1]}, "cells": [{"seed": 9, "robot": "legged"}]}, name="mixed"
    )
    cells = expand(spec, tmp_path)
    assert [(c.settings.seed, c.robot_label) for c in cells] == [(1, "inchworm"), (9, "legged")]
    assert spec.axes == ["seed", "robot"]


def test_the_smoke_example_has_four_cells(tmp_path: Path) -> None:
    spec = read_spec(ROOT / "examples" / "smoke.toml")
    assert len(expand(spec, tmp_path)) == 4


def test_a_key_follows_settings_and_code_but_not_where_the_robot_file_lies(
    tmp_path: Path,
) -> None:
    source = ROOT / "sim" / "robots"
    files = sorted(source.rglob("*.vxa"))
    assert files, "the built-in robots ship as .vxa files"
    first, second = tmp_path / "a" / "robot.vxa", tmp_path / "b" / "robot.vxa"
    for copy in (first, second):
        copy.parent.mkdir()
        shutil.copy(files[0], copy)
    key_a = expand(parse_spec({"settings": {"robot": str(first)}}, "a"), tmp_path)[0].key
    key_b = expand(parse_spec({"settings": {"robot": str(second)}}, "b"), tmp_path)[0].key
    assert key_a == key_b
    base = expand(quick_spec({"seed": [1]}), tmp_path)[0]
    assert expand(quick_spec({"seed": [1]}), tmp_path, code="other")[0].key != base.key
    assert expand(quick_spec({"seed": [1], "sense": [2.0]}), tmp_path)[0].key != base.key


def test_a_generated_robot_is_written_and_hashed_like_the_same_built_in_body(
    tmp_path: Path,
) -> None:
    calls = []

    def same_as_inchworm(scale: int) -> object:
        calls.append(scale)
        return load_robot("inchworm")

    register_generator("test-inchworm", same_as_inchworm)  # type: ignore[arg-type]
    generated_robot = {"generator": "test-inchworm", "scale": 1}
    try:
        (generated,) = expand(parse_spec({"grid": {"robot": [generated_robot]}}, "g"), tmp_path)
        with pytest.raises(SweepSpecError, match="are the same cell"):  # one body, one cell
            expand(parse_spec({"grid": {"robot": [generated_robot, "inchworm"]}}, "g"), tmp_path)
    finally:
        del ROBOT_GENERATORS["test-inchworm"]
    (built_in,) = expand(parse_spec({"grid": {"robot": ["inchworm"]}}, "b"), tmp_path)
    assert calls == [1, 1]
    assert generated.robot_label == "test-inchworm(scale=1)"
    assert Path(generated.settings.robot).is_file()
    assert Path(generated.settings.robot).parent == tmp_path.resolve()
    assert generated.robot_hash == built_in.robot_hash  # one body, one hash
    assert generated.key == built_in.key


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"grid": {"eps": [1.0]}}, "unknown setting(s) eps"),
        ({"grid": {"seed": []}}, "grid.seed must be a non-empty list"),
        ({"grid": {"seed": 3}}, "grid.seed must be a non-empty list"),
        ({"grid": {"eps_c": [-1.0]}}, "eps_c"),
        ({"grid": {"robot": ["no-such-robot"]}}, "unknown robot 'no-such-robot'"),
        ({"grid": {"robot": [{"generator": "nope"}]}}, "unknown robot generator 'nope'"),
        ({"cells": [{"seed": 1}, {"seed": 1}]}, "are the same cell"),
        ({"replay": {"replayz": 2}}, "unknown replay setting(s) replayz"),
        ({"colour": "red"}, "unknown key(s) colour"),
    ],
)
def test_a_bad_spec_is_refused_with_what_to_fix(tmp_path: Path, data: dict, message: str) -> None:
    with pytest.raises(SweepSpecError, match=message.replace("(", r"\(").replace(")", r"\)")):
        expand(parse_spec(data, "bad"), tmp_path)


def test_the_cli_refuses_a_bad_spec_file_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = tmp_path / "bad.toml"
    spec.write_text("[grid]\nseed = [1, 2\n")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 1
    error = capsys.readouterr().err
    assert error.startswith("error: ") and "not valid TOML" in error
    assert main(["sweep", str(tmp_path / "missing.toml")]) == 1
    assert "cannot read the sweep file" in capsys.readouterr().err
    spec.write_text("[grid]\nseed = [1]\nnoise = [-1.0]\n")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 1
    assert "noise" in capsys.readouterr().err
