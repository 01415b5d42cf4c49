"""Morphology generators: parametric families of the paper's robots, for sweeps over bodies.

    from sim.morphology import GENERATORS, generate

    robot = generate("inchworm", length_voxels=16, cell_count=4)   # a RobotDescription
    robot = GENERATORS["legged"](leg_count=6)
    robot = generate("voxcad", path="my_robot.vxa")               # any VoxCAD file

Each generator is a function of keyword parameters returning a `RobotDescription`; its docstring
is its spec sheet (every parameter, its unit and range, what the default gives). At the defaults
each reproduces the packaged robot of the same name voxel for voxel (`sim.robots`), materials,
cells and cell names included. A parameter out of its range raises `SimInputError` naming it.

`GENERATORS` is the registry a sweep resolves `robot = {generator = "inchworm", length_voxels
= 16}` through (`generate(name, **parameters)`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from sim.description import PASSIVE, RobotDescription
from sim.errors import SimInputError
from sim.robots.designs import ACTIVE, ACTIVE_ID, MATERIALS, PASSIVE_ID, two_material_robot

IntRange = tuple[int, int]

INCHWORM_RANGES: dict[str, IntRange] = {
    "length_voxels": (2, 64),
    "width_voxels": (1, 16),
    "cell_count": (1, 16),
    "passive_layers": (1, 8),
    "active_layers": (1, 8),
}
"""Inclusive ranges of the inchworm's integer parameters (cells: also at most one per voxel of
length)."""

STIFFNESS_RATIO_RANGE = (0.01, 100.0)
"""Young's modulus of the active over the passive material: from a hundred times softer to a
hundred times stiffer (the paper's robots: 0.5)."""

LEGGED_RANGES: dict[str, IntRange] = {
    "leg_count": (4, 16),
    "leg_length_voxels": (2, 6),
    "stance_width_voxels": (3, 11),
}
"""Inclusive ranges of the legged robot's parameters (legs: an even count, in pairs)."""

LEG_PAIR_SPACING_VOXELS = 7
"""Distance along x between the rear voxels of consecutive leg pairs (the packaged robot's:
legs at x = 0–1 and 7–8)."""

LEG_DEPTH_VOXELS = 2
"""A leg's extent along x (voxels)."""


def _integer(name: str, value: object, allowed: IntRange) -> int:
    """`value` as an int within `allowed`, or `SimInputError` naming the parameter."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise SimInputError(f"{name} must be an integer in {list(allowed)}, got {value!r}")
    if not allowed[0] <= int(value) <= allowed[1]:
        raise SimInputError(f"{name} = {value} is outside [{allowed[0]}, {allowed[1]}]")
    return int(value)


def _number(name: str, value: object, allowed: tuple[float, float]) -> float:
    """`value` as a finite float within `allowed`, or `SimInputError` naming the parameter."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.number):
        raise SimInputError(f"{name} must be a number in [{allowed[0]:g}, {allowed[1]:g}]")
    number = float(value)
    if not (math.isfinite(number) and allowed[0] <= number <= allowed[1]):
        raise SimInputError(f"{name} = {value!r} is outside [{allowed[0]:g}, {allowed[1]:g}]")
    return number


def _name(family: str, given: Mapping[str, object], defaults: Mapping[str, object]) -> str:
    """The family's name, followed by each parameter that differs from its default."""
    changed = [f"{key}={value}" for key, value in given.items() if value != defaults[key]]
    return family if not changed else f"{family}-" + "-".join(changed)


def _description(
    name: str,
    grid: np.ndarray,
    cells: np.ndarray,
    cell_names: tuple[str, ...],
    stiffness_ratio: float = 0.5,
) -> RobotDescription:
    """A robot of the paper's two materials: voxels of a cell are active, the others passive."""
    passive, active = MATERIALS[PASSIVE_ID - 1], MATERIALS[ACTIVE_ID - 1]
    if stiffness_ratio * passive.youngs_modulus_pa != active.youngs_modulus_pa:
        active = replace(ACTIVE, youngs_modulus_pa=stiffness_ratio * passive.youngs_modulus_pa)
    materials = list(MATERIALS)
    materials[ACTIVE_ID - 1] = active
    return two_material_robot(name, grid, cells, cell_names, tuple(materials))


def cell_bounds(length_voxels: int, cell_count: int) -> list[int]:
    """The x boundaries of `cell_count` cells along `length_voxels`: cell c covers
    x = bounds[c] .. bounds[c + 1] − 1, bounds[c] = ⌊c·L / n⌋ (equal cells when n divides L)."""
    return [(cell * length_voxels) // cell_count for cell in range(cell_count + 1)]


def inchworm_body(
    length_voxels: int = 12,
    cell_count: int = 3,
    passive_layers: int = 1,
    active_layers: int = 1,
    width_voxels: int = 3,
    stiffness_ratio: float = 0.5,
) -> RobotDescription:
    """An inchworm: a bar with a passive lower part and a top part cut into active cells.

    Shape: `length_voxels` (x) × `width_voxels` (y) × (`passive_layers` + `active_layers`) (z)
    voxels of 1 cm. Layers z = 0 .. passive_layers − 1 are passive; the layers above are
    active, cut along x into `cell_count` cells (rear to front, cell c over
    x = ⌊c·L/n⌋ .. ⌊(c+1)·L/n⌋ − 1, see `cell_bounds`), each an independent motor. Swelling a
    cell bends its segment (bimorph), so a wave of cells makes it crawl.

    Parameters (range; default):
        length_voxels: bar length L along x (voxels of 1 cm; 2–64; 12).
        cell_count: actuated cells n (1–16 and at most L; 3).
        passive_layers: thickness of the passive lower part (voxels; 1–8; 1).
        active_layers: thickness of the active upper part (voxels; 1–8; 1).
        width_voxels: bar width along y (voxels; 1–16; 3).
        stiffness_ratio: Young's modulus of the active over the passive material
            (dimensionless; 0.01–100; 0.5: 100 kPa over 200 kPa). The passive material is
            always the paper's (200 kPa).

    Counts: L·W·(p + a) voxels, n cells, cell c has W·a·(⌊(c+1)L/n⌋ − ⌊cL/n⌋) voxels.
    Symmetry: mirror-symmetric about the bar's y mid-plane; when n divides L, mirroring x maps
    cell c onto cell n − 1 − c.
    Defaults: the packaged "inchworm" (12×3×2, cells "rear", "middle", "front"; with another
    cell count the cells are named "cell 0" (rear) .. "cell n−1").
    Sensors: accelerometer x, y, z (g) at the centre voxel; strain of each cell.
    Motors: one per cell, rear to front.
    """
    given: dict[str, object] = {
        "length_voxels": length_voxels,
        "cell_count": cell_count,
        "passive_layers": passive_layers,
        "active_layers": active_layers,
        "width_voxels": width_voxels,
    }
    sizes = {name: _integer(name, value, INCHWORM_RANGES[name]) for name, value in given.items()}
    ratio = _number("stiffness_ratio", stiffness_ratio, STIFFNESS_RATIO_RANGE)
    length, cells_n = sizes["length_voxels"], sizes["cell_count"]
    if cells_n > length:
        raise SimInputError(
            f"cell_count = {cells_n} is more than length_voxels = {length}: each cell needs at "
            "least one voxel of length"
        )
    passive, height = sizes["passive_layers"], sizes["passive_layers"] + sizes["active_layers"]
    grid = np.full((length, sizes["width_voxels"], height), PASSIVE_ID, dtype=np.int64)
    cells = np.full(grid.shape, PASSIVE, dtype=np.int64)
    bounds = cell_bounds(length, cells_n)
    for cell in range(cells_n):
        cells[bounds[cell] : bounds[cell + 1], :, passive:] = cell
    defaults = dict(zip(given, (12, 3, 1, 1, 3), strict=True)) | {"stiffness_ratio": 0.5}
    name = _name("inchworm", given | {"stiffness_ratio": stiffness_ratio}, defaults)
    return _description(name, grid, cells, _inchworm_cell_names(cells_n), ratio)


def _inchworm_cell_names(cell_count: int) -> tuple[str, ...]:
    if cell_count == 3:
        return ("rear", "middle", "front")
    return tuple(f"cell {cell}" for cell in range(cell_count))  # numbered from the rear


def legged_body(
    leg_count: int = 4, leg_length_voxels: int = 2, stance_width_voxels: int = 5
) -> RobotDescription:
    """A legged robot: a two-layer body on pairs of legs standing out beside it, with a head.

    Shape (voxels of 1 cm; h = leg length, S = stance width, P = leg_count / 2 pairs):
    body (7·(P − 1) + 2) (x) × (S − 2) (y, at y = 1 .. S − 2) × 2 (z = h − 1, h) passive
    voxels; leg pair k at x = 7k, 7k + 1: one 2×1×h leg (z = 0 .. h − 1) at y = 0 (right)
    and one at y = S − 1 (left), each an active cell joined to the body's side along its top
    voxel; a 1 × (S − 2) × 1 head in front of the body (x = 7·(P − 1) + 2, z = h).
    Swelling a leg lengthens and thickens it, pushing its corner up and sideways.

    Parameters (range; default):
        leg_count: legs, an even number (4–16; 4), in pairs 7 voxels apart along x.
        leg_length_voxels: leg height h (voxels; 2–6; 2): the belly is h − 1 voxels above the
            floor.
        stance_width_voxels: outer width S across a pair of legs (voxels; 3–11; 5): the body
            is S − 2 wide, the leg centres S − 1 voxels apart.

    Counts: 2·(S − 2)·(7(P − 1) + 2) + (S − 2) + 2·h·leg_count voxels; leg_count cells of 2·h
    voxels each.
    Symmetry: mirror-symmetric about the body's y mid-plane, which maps each right leg onto
    the left leg of its pair (cell 2k ↔ 2k + 1).
    Defaults: the packaged "legged" robot (73 voxels, legs "rear-right", "rear-left",
    "front-right", "front-left").
    Sensors: accelerometer x, y, z (g); strain of each leg.
    Motors: the legs, rear pair first, right before left.
    """
    count = _integer("leg_count", leg_count, LEGGED_RANGES["leg_count"])
    if count % 2:
        raise SimInputError(f"leg_count = {count} must be even: the legs stand in pairs")
    height = _integer("leg_length_voxels", leg_length_voxels, LEGGED_RANGES["leg_length_voxels"])
    width = _integer(
        "stance_width_voxels", stance_width_voxels, LEGGED_RANGES["stance_width_voxels"]
    )
    pairs = count // 2
    body_length = LEG_PAIR_SPACING_VOXELS * (pairs - 1) + LEG_DEPTH_VOXELS
    grid = np.zeros((body_length + 1, width, height + 1), dtype=np.int64)
    cells = np.full(grid.shape, PASSIVE, dtype=np.int64)
    grid[0:body_length, 1 : width - 1, height - 1 : height + 1] = PASSIVE_ID
    grid[body_length, 1 : width - 1, height] = PASSIVE_ID
    names: list[str] = []
    for pair in range(pairs):
        x0 = LEG_PAIR_SPACING_VOXELS * pair
        for side, y in (("right", 0), ("left", width - 1)):
            cell = len(names)
            grid[x0 : x0 + LEG_DEPTH_VOXELS, y, 0:height] = PASSIVE_ID
            cells[x0 : x0 + LEG_DEPTH_VOXELS, y, 0:height] = cell
            names.append(f"{_pair_name(pair, pairs)}-{side}")
    given: dict[str, object] = {
        "leg_count": leg_count,
        "leg_length_voxels": leg_length_voxels,
        "stance_width_voxels": stance_width_voxels,
    }
    defaults: dict[str, object] = {
        "leg_count": 4,
        "leg_length_voxels": 2,
        "stance_width_voxels": 5,
    }
    return _description(_name("legged", given, defaults), grid, cells, tuple(names))


def _pair_name(pair: int, pairs: int) -> str:
    if pair == 0:
        return "rear"
    return "front" if pair == pairs - 1 else f"middle {pair}"


def voxcad_body(path: str) -> RobotDescription:
    """Any VoxCAD `.vxa`/`.vxc` robot file (`sim.voxcad.load_robot_file`).

    Parameters:
        path: the file's path; the robot is named after its stem.

    Raises `SimInputError` when the file cannot be read, `RobotFileError` when it is malformed.
    """
    from sim.voxcad import load_robot_file

    if not isinstance(path, str | Path):
        raise SimInputError(f"path must be the path of a VoxCAD file, got {path!r}")
    try:
        return load_robot_file(Path(path))
    except OSError as error:
        raise SimInputError(f"cannot read the robot file {path}: {error.strerror}") from None


Generator = Callable[..., RobotDescription]

GENERATORS: dict[str, Generator] = {
    "inchworm": inchworm_body,
    "legged": legged_body,
    "voxcad": voxcad_body,
}
"""The morphology generators by name: what a sweep's `robot = {generator = NAME, ...}` names."""


def generate(generator: str, **parameters: Any) -> RobotDescription:
    """The robot `GENERATORS[generator]` makes from `parameters`.

    Raises:
        SimInputError: an unknown generator, an unknown parameter name, or a value out of range.
    """
    if generator not in GENERATORS:
        raise SimInputError(
            f"unknown morphology generator {generator!r}; use one of {', '.join(GENERATORS)}"
        )
    function = GENERATORS[generator]
    known = function.__code__.co_varnames[: function.__code__.co_argcount]
    unknown = sorted(set(parameters) - set(known))
    if unknown:
        raise SimInputError(
            f"generator {generator!r} has no parameter {', '.join(map(repr, unknown))}; "
            f"its parameters are {', '.join(known)}"
        )
    return function(**parameters)
