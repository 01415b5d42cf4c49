"""The voxels of a VoxCAD document's `<Structure>`: grid shape, materials, phase offsets, cells.

One `<Layer>` per z, position `x + nx·y` (layer codecs in `sim.voxcad.format`); VXC 0.92's
single `<Data>` text is read as raw characters. Cells come from voxplore's `<CellId>` layer and
`<Cells>` names, or else `derive_cells` makes them from the thermally active materials.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from sim.description import PASSIVE, Material
from sim.errors import RobotFileError
from sim.voxcad.format import (
    CELL_LAYER_TAG,
    CELLS_TAG,
    MAX_GRID_POSITIONS,
    READ_ENCODINGS,
    TEMPERATURE_AMPLITUDE_LAYER_TAG,
    decode_material_layer,
    decode_value_layer,
    grid_of,
)
from sim.voxcad.values import find_elements, integer

STRUCTURE_TAGS = {
    "X_Voxels",
    "Y_Voxels",
    "Z_Voxels",
    "Data",
    "PhaseOffset",
    TEMPERATURE_AMPLITUDE_LAYER_TAG,
    CELL_LAYER_TAG,
}
"""The children of `<Structure>` that the reader reads."""


def derive_cells(
    materials: tuple[Material, ...], material_grid: np.ndarray
) -> tuple[np.ndarray | None, tuple[str, ...]]:
    """Cells of a VoxCAD robot: one per used palette material with CTE ≠ 0, in palette order.

    Returns the cell grid (None when no material is thermally active) and the cell names (the
    materials' names). Driving a cell's rest size then does what heating that material would.
    """
    grid = np.asarray(material_grid)
    cells = np.full(grid.shape, PASSIVE, dtype=np.int64)
    names: list[str] = []
    for index, material in enumerate(materials, start=1):
        voxels = grid == index
        if material.cte_per_c != 0.0 and voxels.any():
            cells[voxels] = len(names)
            names.append(material.name)
    return (cells, tuple(names)) if names else (None, ())


def read_shape(
    structure: ET.Element, max_positions: int = MAX_GRID_POSITIONS
) -> tuple[int, int, int]:
    """The grid shape (X_Voxels, Y_Voxels, Z_Voxels), each at least 1, of at most
    `max_positions` positions (and never more than `MAX_GRID_POSITIONS`).

    Read before any layer is decoded, so an oversized grid costs nothing.
    """
    nx, ny, nz = (
        integer(structure, tag, 1, "<Structure>") for tag in ("X_Voxels", "Y_Voxels", "Z_Voxels")
    )
    shape = (nx, ny, nz)
    if min(shape) < 1:
        raise RobotFileError(f"<Structure>: voxel counts {shape} must all be at least 1")
    limit = min(max_positions, MAX_GRID_POSITIONS)
    positions = math.prod(shape)
    if positions > limit:
        raise RobotFileError(
            f"<Structure>: X_Voxels·Y_Voxels·Z_Voxels = {nx}·{ny}·{nz} = {positions} voxel "
            f"positions, over the limit of {limit}"
        )
    return shape


def read_material_grid(
    structure: ET.Element, version: str, shape: tuple[int, int, int], palette_size: int
) -> np.ndarray:
    """The material index of every grid position (0 = empty), from `<Data>`."""
    nx, ny, nz = shape
    data = structure.find("Data")
    if data is None:
        raise RobotFileError("<Structure> has no <Data> element (the voxels)")
    layers = data.findall("Layer")
    if not layers and (version == "0.92" or (data.text or "").strip()):
        flat = _read_legacy_data(data.text, nx * ny * nz)
    else:
        encoding = structure.get("Compression", "BASE64")
        if encoding not in READ_ENCODINGS:
            raise RobotFileError(
                f"<Structure Compression={encoding!r}>: unknown layer encoding; expected one of "
                f"{', '.join(READ_ENCODINGS)}"
            )
        if len(layers) != nz:
            raise RobotFileError(f"<Data> has {len(layers)} <Layer> elements, Z_Voxels is {nz}")
        flat = np.concatenate(
            [
                decode_material_layer(layer.text, encoding, nx * ny, f"<Data> <Layer> {z + 1}")
                for z, layer in enumerate(layers)
            ]
        )
    beyond = np.flatnonzero(flat > palette_size)
    if beyond.size:
        first = beyond[0]
        raise RobotFileError(
            f"<Data> <Layer> {first // (nx * ny) + 1}: material {flat[first]} is beyond the "
            f"palette, which has {palette_size} <Material> elements"
        )
    return grid_of(flat, shape)


def _read_legacy_data(text: str | None, size: int) -> np.ndarray:
    """VXC 0.92: all layers as one text of raw characters, line breaks ignored."""
    raw = (text or "").replace("\r", "").replace("\n", "")
    try:
        values = np.frombuffer(raw.encode("latin-1"), dtype=np.uint8).astype(np.int64)
    except UnicodeEncodeError:
        raise RobotFileError("<Data> (VXC 0.92): holds a character beyond Latin-1") from None
    if values.size != size:
        raise RobotFileError(f"<Data> (VXC 0.92): holds {values.size} voxels, expected {size}")
    return values


def _read_value_grid(
    structure: ET.Element, tag: str, shape: tuple[int, int, int], *, integer: bool = False
) -> np.ndarray | None:
    element = structure.find(tag)
    if element is None:
        return None
    nx, ny, nz = shape
    layers = element.findall("Layer")
    if len(layers) != nz:
        raise RobotFileError(f"<{tag}> has {len(layers)} <Layer> elements, Z_Voxels is {nz}")
    flat = np.concatenate(
        [
            decode_value_layer(layer.text, nx * ny, f"<{tag}> <Layer> {z + 1}", integer=integer)
            for z, layer in enumerate(layers)
        ]
    )
    return grid_of(flat, shape)


def read_phase(
    structure: ET.Element,
    shape: tuple[int, int, int],
    grid: np.ndarray,
    temperature_phase_rad: list[float],
) -> np.ndarray | None:
    """Phase offsets (cycles): the `PhaseOffset` layers plus each material's
    `MaterialTempPhase` as θ/2π; None when there are neither."""
    phase = _read_value_grid(structure, "PhaseOffset", shape)
    material_phase = np.array([0.0, *temperature_phase_rad]) / (2.0 * math.pi)
    if np.any(material_phase != 0.0):
        phase = (np.zeros(shape) if phase is None else phase) + material_phase[grid]
    return phase


MAX_TEMPERATURE_AMPLITUDE_FACTOR = 1e3
"""The largest magnitude of a `TempAmpDamp` factor (evosoro's lie in 0..1)."""


def read_temperature_amplitude(
    structure: ET.Element, shape: tuple[int, int, int]
) -> np.ndarray | None:
    """evosoro's `TempAmpDamp` layers: each voxel's factor on the temperature amplitude."""
    factors = _read_value_grid(structure, TEMPERATURE_AMPLITUDE_LAYER_TAG, shape)
    if factors is not None and np.abs(factors).max() > MAX_TEMPERATURE_AMPLITUDE_FACTOR:
        raise RobotFileError(
            f"<{TEMPERATURE_AMPLITUDE_LAYER_TAG}>: a factor of {np.abs(factors).max():g} is beyond "
            f"±{MAX_TEMPERATURE_AMPLITUDE_FACTOR:g}"
        )
    return factors


def read_cells(
    structure: ET.Element,
    shape: tuple[int, int, int],
    grid: np.ndarray,
    materials: tuple[Material, ...],
) -> tuple[np.ndarray | None, tuple[str, ...]]:
    """The cell grid and names: voxplore's `<CellId>` layer and `<Cells>`, else `derive_cells`."""
    listed = structure.find(CELLS_TAG)
    names = tuple(cell.findtext("Name", "") for cell in find_elements(listed, "Cell"))
    cells = _read_value_grid(structure, CELL_LAYER_TAG, shape, integer=True)
    if cells is not None:
        if cells.min() < PASSIVE:
            raise RobotFileError(
                f"<{CELL_LAYER_TAG}>: cell {cells.min()} is below {PASSIVE} (passive)"
            )
        return cells, names
    if listed is not None:
        return None, names
    return derive_cells(materials, grid)
