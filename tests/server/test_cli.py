"""The `voxplore` command line imports only the command it runs."""

from __future__ import annotations

import ast
import subprocess
import sys

import pytest

from server.cli import COMMANDS, build_parser

HEAVY = ("sim", "experiment", "controller", "web", "numba", "scipy", "matplotlib")
"""Packages whose imports take seconds (the simulator, the pipeline, the viewer). Not
`exploration`: the service's schemas use its parameter model (pydantic alone)."""


def imported_heavy_packages(arguments: list[str]) -> tuple[str, list[str]]:
    """What `voxplore ARGUMENTS` prints, and which of `HEAVY` it imported, in a fresh process."""
    code = (
        "import sys\n"
        "from server.cli import main\n"
        "try:\n"
        f"    main({arguments!r})\n"
        "except SystemExit:\n"
        "    pass\n"
        f"print(sorted(set({HEAVY!r}) & {{name.split('.')[0] for name in sys.modules}}))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    *printed, imported = result.stdout.strip().splitlines()
    return "\n".join(printed), ast.literal_eval(imported)


@pytest.mark.parametrize(
    "arguments", [["--help"], ["serve", "--help"], ["remote", "--help"], ["rig", "--help"]]
)
def test_a_command_that_needs_no_simulator_imports_none(arguments: list[str]) -> None:
    """The top-level help, the service's start (its app imports the simulator when it runs,
    not to parse), the remote client and the rig tools import none of the heavy packages."""
    printed, imported = imported_heavy_packages(arguments)
    assert printed.startswith("usage: voxplore")
    assert imported == []


def test_the_pipeline_commands_import_the_pipeline_not_the_viewer() -> None:
    """`explore --help` needs the pipeline's settings (its defaults), but not the viewer."""
    printed, imported = imported_heavy_packages(["explore", "--help"])
    assert "--eps-c" in printed
    assert "experiment" in imported and "web" not in imported


def test_every_command_is_listed_and_parses_alone_as_in_the_whole_parser() -> None:
    whole = build_parser()
    names = [name for name, _, _ in COMMANDS]
    assert sorted(names) == sorted(whole._subparsers._group_actions[0].choices)  # type: ignore[union-attr]
    samples = {
        "simulate": ["simulate", "--seconds", "3"],
        "explore": ["explore", "--seed", "7", "--eps-c", "2"],
        "analyse": ["analyse", "runs/x", "--replays", "2"],
        "reproduce": ["reproduce", "--seeds", "101-103"],
        "sweep": ["sweep", "spec.toml", "--backend", "pool"],
        "rig": ["rig", "check", "/dev/ttyACM0"],
        "remote": ["remote", "http://lab:8000", "stop", "abc"],
        "render": ["render", "runs/x", "--out", "a.mp4"],
        "serve": ["serve", "--port", "8001"],
    }
    assert sorted(samples) == sorted(names)
    for name, arguments in samples.items():
        alone = vars(build_parser(name).parse_args(arguments))
        together = vars(whole.parse_args(arguments))
        assert alone.keys() == together.keys() and alone["command"] == name
        assert {k: v for k, v in alone.items() if k != "emulator_parser"} == {
            k: v for k, v in together.items() if k != "emulator_parser"
        }
