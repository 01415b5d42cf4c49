"""The floors of the architecture (docs/architecture.md): every import goes down.

    {sim, controller, hardware, analysis} < exploration < experiment < server < web

Packages on the lowest floor are independent of each other. `server/cli.py`, the composition
root of the `voxplore` command, is the one module allowed to import `web` and `experiment`.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FLOOR = {
    "sim": 0,
    "controller": 0,
    "hardware": 0,
    "analysis": 0,
    "exploration": 1,
    "experiment": 2,
    "server": 3,
    "web": 4,
}
COMPOSITION_ROOT = "server/cli.py"


def imported_packages(path: Path) -> set[str]:
    """The top-level project packages a module imports (at any depth of its code)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.split(".")[0])
    return found & set(FLOOR)


MODULES = sorted(
    path.relative_to(ROOT) for package in FLOOR for path in (ROOT / package).rglob("*.py")
)


def test_every_package_has_modules() -> None:
    assert {path.parts[0] for path in MODULES} == set(FLOOR)


@pytest.mark.parametrize("module", MODULES, ids=str)
def test_imports_go_down_the_floors(module: Path) -> None:
    own = module.parts[0]
    wrong = []
    for package in imported_packages(ROOT / module) - {own}:
        if module.as_posix() == COMPOSITION_ROOT and package in ("web", "experiment"):
            continue
        if FLOOR[package] >= FLOOR[own]:
            wrong.append(package)
    assert not wrong, f"{module} imports {sorted(wrong)}, which are not below {own}"
