"""A sweep's specification: a TOML file of fixed settings and axes, expanded into cells.

    spec = read_spec(Path("examples/smoke.toml"))
    cells = expand(spec, robots_dir=Path("sweep-smoke/robots"))

The file::

    name = "smoke"            # optional (default: the file's stem)
    controls = true           # each cell's learning-off control, as `reproduce` runs it

    [settings]                # every cell: `ExploreSettings` fields (robot, seed, steps and
    steps = 20                # any `ExplorationParameters` field)
    control_interval_s = 0.1

    [replay]                  # `ReplaySettings` of the analysis (default: `voxplore reproduce`'s)
    replays = 2

    [grid]                    # axes: every combination of their values (cartesian product)
    seed = [1, 2]
    eps_c = [2.0, 5.0]

    [[cells]]                 # and/or an explicit list of cells (each over [settings])
    seed = 7
    robot = "legged"

An axis is `robot`, `seed`, `steps` or any `ExplorationParameters` field. A robot is a built-in
name, the path of a VoxCAD .vxa/.vxc file (relative to the spec file), or a table naming a
morphology generator and its parameters, e.g.
``robot = {generator = "inchworm", length_voxels = 8}``: generators are looked up in
`ROBOT_GENERATORS` (`sim.morphology`'s, and any `register_generator` adds) and their robot
is written as a .vxa file into the sweep's `robots/` folder, named by its hash.

Each cell has a key: a hash of everything that decides its results (its settings, its robot's
hash instead of the robot's path, the replay settings, whether it has a control) and of the code
version (`code_version`), so a re-run of the same spec with the same code skips finished cells.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import itertools
import json
import math
import tempfile
import tomllib
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from experiment.explore import ExploreSettings
from experiment.replay import ReplaySettings
from exploration.robots import VOXCAD_SUFFIXES, load_robot
from sim.description import RobotDescription
from sim.morphology import GENERATORS
from sim.robots import ROBOT_NAMES
from sim.voxcad import save_robot_file

REPLAY_INTERVAL_S = 0.5
"""Default control interval of a sweep's replays: `voxplore reproduce`'s (`experiment.cli`)."""

KEY_CHARS = 16
"""Hex characters of a cell's key and of a robot's hash."""

SOURCE_PACKAGES = ("sim", "controller", "analysis", "exploration", "experiment")
"""The packages whose code decides a cell's results (the service and the viewer do not)."""

AXES: tuple[str, ...] = tuple(ExploreSettings.model_fields)
"""What a sweep can vary: robot, seed and every exploration parameter (steps included)."""

RobotGenerator = Callable[..., RobotDescription]
"""A morphology generator: its parameters (keywords) in, a robot description out."""

ROBOT_GENERATORS: dict[str, RobotGenerator] = dict(GENERATORS)
"""Morphology generators by name, for ``robot = {generator = NAME, ...}`` in a sweep: the
product's (`sim.morphology.GENERATORS`: inchworm, legged, voxcad) and any registered."""


class SweepSpecError(ValueError):
    """A sweep specification cannot be read or expanded; the message says what to fix."""


def register_generator(name: str, generator: RobotGenerator) -> None:
    """Make `generator` usable as ``robot = {generator = name, ...}`` in a sweep."""
    ROBOT_GENERATORS[name] = generator


@dataclass(frozen=True)
class SweepSpec:
    """A sweep as its file gives it.

    Attributes:
        name: the sweep's name.
        settings: settings every cell shares (`ExploreSettings` fields).
        grid: axes and their values; every combination is a cell.
        cells: an explicit list of cells, each a dict of settings over `settings`.
        replay: `ReplaySettings` fields of the analysis.
        controls: whether each cell also runs its learning-off control.
        base_dir: the folder relative robot paths are read from (the spec file's).
    """

    name: str
    settings: dict[str, Any] = field(default_factory=dict)
    grid: dict[str, list[Any]] = field(default_factory=dict)
    cells: list[dict[str, Any]] = field(default_factory=list)
    replay: dict[str, Any] = field(default_factory=dict)
    controls: bool = True
    base_dir: Path = Path(".")

    @property
    def axes(self) -> list[str]:
        """The names of the settings that vary between cells, in the order given."""
        names = list(self.grid)
        for cell in self.cells:
            names += [name for name in cell if name not in names]
        return names


@dataclass(frozen=True)
class Cell:
    """One exploration of a sweep, with its analysis (and control).

    Attributes:
        key: hash of what decides its results and of the code version.
        axes: its values of the sweep's axes (robots by their label).
        settings: its exploration (`robot` a name or a loadable file).
        replay: its analysis's replay settings.
        controls: whether it runs its learning-off control.
        robot_label: its robot as the spec names it (name, path, or generator(parameters)).
        robot_hash: hash of its robot's VoxCAD file.
        code_version: the code version in its key.
    """

    key: str
    axes: dict[str, Any]
    settings: ExploreSettings
    replay: ReplaySettings
    controls: bool
    robot_label: str
    robot_hash: str
    code_version: str


def read_spec(path: Path) -> SweepSpec:
    """A sweep specification from a TOML file; `SweepSpecError` says what is wrong."""
    try:
        data = tomllib.loads(path.read_text())
    except OSError as error:
        raise SweepSpecError(f"cannot read the sweep file {path}: {error.strerror}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise SweepSpecError(f"{path} is not valid TOML: {error}") from None
    return parse_spec(data, name=path.stem, base_dir=path.resolve().parent)


def parse_spec(data: dict[str, Any], name: str, base_dir: Path = Path(".")) -> SweepSpec:
    """A sweep specification from the parsed TOML (see the module docstring)."""
    known = {"name", "settings", "grid", "cells", "replay", "controls"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise SweepSpecError(
            f"unknown key(s) {', '.join(unknown)} in the sweep; it has {', '.join(sorted(known))}"
        )
    settings = _table(data, "settings")
    grid = _table(data, "grid")
    replay = _table(data, "replay")
    cells = data.get("cells", [])
    if not isinstance(cells, list) or not all(isinstance(cell, dict) for cell in cells):
        raise SweepSpecError("cells must be an array of tables ([[cells]])")
    for axis, values in grid.items():
        if not isinstance(values, list) or not values:
            raise SweepSpecError(f"grid.{axis} must be a non-empty list of values, got {values!r}")
    for where, names in [("settings", settings), ("grid", grid)] + [
        (f"cells[{index}]", cell) for index, cell in enumerate(cells)
    ]:
        _check_axes(where, names)
    controls = data.get("controls", True)
    if not isinstance(controls, bool):
        raise SweepSpecError(f"controls must be true or false, got {controls!r}")
    spec_name = data.get("name", name)
    if not isinstance(spec_name, str) or not spec_name:
        raise SweepSpecError(f"name must be a non-empty string, got {spec_name!r}")
    return SweepSpec(spec_name, settings, grid, cells, replay, controls, base_dir)


def expand(spec: SweepSpec, robots_dir: Path, code: str | None = None) -> list[Cell]:
    """The sweep's cells: the grid's combinations, then the explicit cells; each validated.
    Generated robots are written into `robots_dir`. Two cells with the same key are refused."""
    code = code or code_version()
    combos = [dict(zip(spec.grid, values, strict=True)) for values in _product(spec.grid)]
    varied = combos + list(spec.cells) if spec.grid or spec.cells else [{}]
    robots: dict[str, tuple[str, str, str]] = {}
    cells: list[Cell] = []
    seen: dict[str, int] = {}
    for index, axes in enumerate(varied):
        values = spec.settings | axes
        robot_value = values.get("robot", ExploreSettings.model_fields["robot"].default)
        robot_id = json.dumps(robot_value, sort_keys=True)
        if robot_id not in robots:
            robots[robot_id] = resolve_robot(robot_value, spec.base_dir, robots_dir)
        robot, label, robot_hash = robots[robot_id]
        try:
            settings = ExploreSettings(**(values | {"robot": robot}))
            replay = replay_settings(spec.replay, settings)
        except ValidationError as error:
            where = f"cell {index + 1} ({_describe(axes)})"
            raise SweepSpecError(f"{where}: {_problems(error)}") from None
        except (TypeError, ValueError) as error:
            raise SweepSpecError(f"cell {index + 1} ({_describe(axes)}): {error}") from None
        key = cell_key(settings, robot_hash, replay, spec.controls, code)
        if key in seen:
            raise SweepSpecError(
                f"cells {seen[key] + 1} and {index + 1} ({_describe(axes)}) are the same cell"
            )
        seen[key] = index
        shown = {axis: label if axis == "robot" else value for axis, value in axes.items()}
        cells.append(Cell(key, shown, settings, replay, spec.controls, label, robot_hash, code))
    return cells


def replay_settings(values: dict[str, Any], settings: ExploreSettings) -> ReplaySettings:
    """The replay settings of a cell: the spec's, over `voxplore reproduce`'s defaults (replays
    at 0.5 s steps with the cell's own actuation amplitude)."""
    unknown = sorted(set(values) - set(ReplaySettings.__dataclass_fields__))
    if unknown:
        raise SweepSpecError(
            f"unknown replay setting(s) {', '.join(unknown)}; known: "
            f"{', '.join(ReplaySettings.__dataclass_fields__)}"
        )
    defaults = {
        "control_interval_s": REPLAY_INTERVAL_S,
        "actuation_amplitude": settings.actuation_amplitude,
    }
    return ReplaySettings(**(defaults | values))


def cell_key(
    settings: ExploreSettings, robot_hash: str, replay: ReplaySettings, controls: bool, code: str
) -> str:
    """The hash of what decides a cell's results: settings (the robot by its hash, not its
    path), replay settings, controls, code version."""
    identity = {
        "settings": settings.as_dict() | {"robot": robot_hash},
        "replay": asdict(replay),
        "controls": controls,
        "code": code,
    }
    return _hash(json.dumps(identity, sort_keys=True).encode())


def resolve_robot(value: Any, base_dir: Path, robots_dir: Path) -> tuple[str, str, str]:
    """A spec's robot as (what `ExploreSettings.robot` takes, its label, its hash)."""
    if isinstance(value, dict):
        return _generated_robot(value, robots_dir)
    if not isinstance(value, str):
        raise SweepSpecError(
            f"a robot is a name, a VoxCAD file or a {{generator = ...}} table, got {value!r}"
        )
    if value in ROBOT_NAMES:
        return value, value, _description_hash(load_robot(value))
    path = Path(value) if Path(value).is_absolute() else base_dir / value
    if path.suffix.lower() not in VOXCAD_SUFFIXES:
        raise SweepSpecError(
            f"unknown robot {value!r}; the built-in robots are {', '.join(ROBOT_NAMES)}, or give "
            "the path of a VoxCAD .vxa/.vxc file, or a generator table"
        )
    try:
        data = path.read_bytes()
    except OSError as error:
        raise SweepSpecError(f"cannot read the robot file {path}: {error.strerror}") from None
    return str(path), value, _hash(data)


def _generated_robot(value: dict[str, Any], robots_dir: Path) -> tuple[str, str, str]:
    parameters = dict(value)
    name = parameters.pop("generator", None)
    if name not in ROBOT_GENERATORS:
        known = ", ".join(sorted(ROBOT_GENERATORS)) or "none registered"
        raise SweepSpecError(f"unknown robot generator {name!r} (known: {known})")
    label = f"{name}({', '.join(f'{k}={v}' for k, v in sorted(parameters.items()))})"
    try:
        description = ROBOT_GENERATORS[name](**parameters)
    except (TypeError, ValueError) as error:
        raise SweepSpecError(f"robot {label}: {error}") from None
    robots_dir.mkdir(parents=True, exist_ok=True)
    data = _vxa_bytes(description)
    path = robots_dir / f"{_hash(data)}.vxa"
    if not path.exists():
        path.write_bytes(data)
    return str(path.resolve()), label, _hash(data)


def _description_hash(description: RobotDescription) -> str:
    return _hash(_vxa_bytes(description))


def _vxa_bytes(description: RobotDescription) -> bytes:
    """The robot's VoxCAD file (deterministic: the same body gives the same bytes)."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "robot.vxa"
        save_robot_file(description, path)
        return path.read_bytes()


def code_version() -> str:
    """The package version and a hash of the source of the packages that decide a cell's
    results (`SOURCE_PACKAGES`): a code change gives new cell keys."""
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for package in SOURCE_PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            digest.update(path.relative_to(root).as_posix().encode() + b"\0")
            digest.update(path.read_bytes() + b"\0")
    return f"{importlib.metadata.version('voxplore')}+src.{digest.hexdigest()[:KEY_CHARS]}"


def _hash(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:KEY_CHARS]


def _product(grid: dict[str, list[Any]]) -> list[tuple[Any, ...]]:
    return list(itertools.product(*grid.values())) if grid else []


def _table(data: dict[str, Any], name: str) -> dict[str, Any]:
    value = data.get(name, {})
    if not isinstance(value, dict):
        raise SweepSpecError(f"{name} must be a table ([{name}]), got {value!r}")
    return value


def _check_axes(where: str, names: dict[str, Any]) -> None:
    unknown = sorted(set(names) - set(AXES))
    if unknown:
        raise SweepSpecError(
            f"{where}: unknown setting(s) {', '.join(unknown)}; a sweep varies {', '.join(AXES)}"
        )
    for name, value in names.items():
        values = value if where == "grid" else [value]
        for item in values:
            if isinstance(item, float) and not math.isfinite(item):
                raise SweepSpecError(f"{where}.{name}: {item} is not a finite number")


def _describe(axes: dict[str, Any]) -> str:
    return ", ".join(f"{name} = {value!r}" for name, value in axes.items()) or "the base settings"


def _problems(error: ValidationError) -> str:
    return "; ".join(
        f"{'.'.join(str(part) for part in problem['loc']) or 'settings'}: {problem['msg']}, "
        f"got {problem.get('input')!r}"
        for problem in error.errors()
    )
