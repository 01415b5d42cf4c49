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


WEB_MAY_USE = {
    "server.sessions",  # the session manager: every control goes through it
    "server.catalog",  # the robots and their looks
    "server.frames",  # the live frame stream
    "server.schemas",  # the shapes the manager hands out
    "server.records",
    "server.controller_matrices",  # TiPI's stored matrices, as the manager hands them out
    "server.states",
    "server.errors",
    "server.settings",
    "server.origins",  # the one origin rule of both ports
    "server.sweeps",  # the sweep table reads the sweeps' folders as GET /sweeps/{id} does
    "exploration.errors",  # to word a refused slider value as the API does
    "exploration.look",  # the one robot palette, shared with the headless video renderer
    "server.media",  # the export buttons render as GET /sessions/{id}/video does, same limits
    "exploration.recording",  # the pose frames `SessionManager.recording` hands the time slider
}


def imported_modules(path: Path) -> set[str]:
    """Every project module a module imports, by its dotted name."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module)
    return {name for name in found if name.split(".")[0] in FLOOR}


@pytest.mark.parametrize("module", [m for m in MODULES if m.parts[0] == "web"], ids=str)
def test_the_viewer_talks_only_to_the_manager_the_catalog_and_the_frames(module: Path) -> None:
    outside = {name for name in imported_modules(ROOT / module) if not name.startswith("web")}
    assert outside <= WEB_MAY_USE, f"{module} uses {sorted(outside - WEB_MAY_USE)}"
