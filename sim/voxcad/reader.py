"""Reading VoxCAD `.vxa` (simulation) and `.vxc` (object) files into a `RobotDescription`.

The rules of specs/physics.md §2, and what the reader does with each part of a file:

* Palette: material m of the grid is the m-th `<Material>` of `<Palette>` (1-based position;
  the `ID` attribute is not read). A material must give `Elastic_Mod` and `Density`; every other
  number defaults to 0, the colour to grey 0.5, the name to "Default".
* Structure: one `<Layer>` per z, position `x + nx·y`, encoded as the `Compression` attribute
  says (ASCII_READABLE, BASE64, ZLIB, QT_ZLIB, RAW_DATA; absent = BASE64, as VoxCAD reads it);
  VXC 0.92's single `<Data>` text is read as raw characters, line breaks ignored.
* Per-voxel `PhaseOffset` layers (cycles) become `phase_offset_grid`; a material's
  `MaterialTempPhase` (radians) is added to it as θ/2π for that material's voxels.
* Damping: `BondDampingZ`, `ColDampingZ`, `SlowDampingZ` (global in VoxCAD) become every
  material's damping ratios, unless voxplore's per-material tags of the same names inside
  `<Mechanical>` override them.
* Environment: gravity_g = −GravAcc / 9.80665 when `GravEnabled` (else 0), `FloorEnabled`,
  dt_fraction = `DtFrac`; thermal actuation (amplitude = `TempAmplitude`, or legacy
  `TempAmp − TempBase`; `TempPeriod`) only when both `TempEnabled` and `VaryTempEnabled`.
* Boundary conditions: each box `<FRegion>` (in `Boundary_Conditions`, or the older
  `Fixed_Regions` / `Forced_Regions`) selects the grid positions whose voxel cube overlaps it;
  `DofFixed` (or legacy `Fixed` = all six), `ForceX/Y/Z`, `TorqueX/Y/Z`, `DisplaceX/Y/Z`.
* Cells (voxplore's motor channels; VoxCAD robots have none, they actuate by temperature): a
  voxplore `<CellId>` layer inside `<Structure>` gives them explicitly (-1 or empty = passive)
  with names from `<Cells><Cell><Name>`; a `<Cells>` list without a layer means "no cells".
  Otherwise `derive_cells` makes one cell per palette material with CTE ≠ 0 that the robot uses,
  in palette order, named after the material.

Defaults of absent tags are applied explicitly (`sim.voxcad.format`): Lattice_Dim 1 mm,
DtFrac 0.9, BondDampingZ 0.1, ColDampingZ 1, SlowDampingZ 1, GravAcc −9.81 m/s², TempBase 25 °C,
TempPeriod 0.1 s, gravity, floor and thermal actuation off. Unlike VoxCAD, which leaves the
integration and damping settings uninitialised when their whole block is absent, they apply
whether or not the enclosing block is present.

Quirks are reported as `VoxcadWarning`: Poisson's ratio without `VolumeEffectsEnabled` (set to
0, as VoxCAD simulates it), a kept Poisson's ratio (voxplore simulates ν = 0), evosoro's density
of 10⁶ kg/m³, the default global damping of 1, and features voxplore does not simulate
(self-collision, non-cubic lattices, compound materials, nonlinear material models, constant
temperature, angular displacements, other per-voxel layers such as evosoro's `Stiffness`).
A malformed file raises `RobotFileError` naming the element and what is wrong.
"""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET
from typing import NamedTuple

import numpy as np

from sim.description import (
    FIX_ALL,
    PASSIVE,
    BoundaryCondition,
    Environment,
    Material,
    RobotDescription,
)
from sim.errors import DescriptionError, RobotFileError
from sim.model import STANDARD_GRAVITY_M_S2
from sim.voxcad.format import (
    BOND_DAMPING_TAG,
    CELL_LAYER_TAG,
    CELLS_TAG,
    COLLISION_DAMPING_TAG,
    DEFAULT_BOND_DAMPING,
    DEFAULT_COLLISION_DAMPING,
    DEFAULT_COLOUR_RGBA,
    DEFAULT_DT_FRACTION,
    DEFAULT_GLOBAL_DAMPING,
    DEFAULT_GRAVITY_M_S2,
    DEFAULT_LATTICE_DIM_M,
    DEFAULT_MATERIAL_NAME,
    DEFAULT_TEMPERATURE_BASE_C,
    DEFAULT_TEMPERATURE_PERIOD_S,
    GLOBAL_DAMPING_TAG,
    GRAVITY_G_TAG,
    MAX_GRID_POSITIONS,
    READ_ENCODINGS,
    VoxcadWarning,
    box_region,
    decode_material_layer,
    decode_value_layer,
    grid_of,
)

DEFAULT_ROBOT_NAME = "voxcad robot"

# Denser than any solid (osmium is 22.6e3 kg/m³): evosoro's 1e6 lengthens the time step √1000×.
HEAVY_DENSITY_KG_M3 = 1e5

# Switches of VoxCAD features voxplore does not simulate: (path from <VXA>, what it is).
UNSUPPORTED_SWITCHES = (
    ("Simulator/Collisions/SelfColEnabled", "self-collision"),
    ("Simulator/EquilibriumMode/EquilibriumModeEnabled", "equilibrium mode"),
    ("Simulator/Features/BlendingEnabled", "material blending"),
    ("Simulator/Features/FluidDampEnabled", "fluid damping"),
    ("Environment/FluidEnvironment", "evosoro's fluid environment"),
)

# Lattice settings of anything but a cubic lattice: (path from <VXC>, value of a cubic lattice).
CUBIC_LATTICE = (
    *((f"Lattice/{axis}_Dim_Adj", 1.0) for axis in "XYZ"),
    *((f"Lattice/{axis}_{kind}_Offset", 0.0) for kind in ("Line", "Layer") for axis in "XY"),
    *((f"Voxel/{axis}_Squeeze", 1.0) for axis in "XYZ"),
)

STRUCTURE_TAGS = {"X_Voxels", "Y_Voxels", "Z_Voxels", "Data", "PhaseOffset", CELL_LAYER_TAG}
PRIMITIVE_NAMES = {1: "cylinder", 2: "sphere", 3: "mesh"}
DAMPING_DEFAULTS = {
    BOND_DAMPING_TAG: DEFAULT_BOND_DAMPING,
    COLLISION_DAMPING_TAG: DEFAULT_COLLISION_DAMPING,
    GLOBAL_DAMPING_TAG: DEFAULT_GLOBAL_DAMPING,
}


class _PaletteEntry(NamedTuple):
    material: Material
    temperature_phase_rad: float
    file_poisson_ratio: float
    global_damping_defaulted: bool


def loads_vxa(text: str | bytes, *, name: str = DEFAULT_ROBOT_NAME) -> RobotDescription:
    """The robot of a `.vxa` or `.vxc` document (its root element decides which).

    Raises:
        RobotFileError: the document is malformed; the message names the element.
    """
    root = _parse(text)
    if root.tag == "VXA":
        vxc = root.find("VXC")
        if vxc is None:
            raise RobotFileError("<VXA> has no <VXC> element (the robot's object)")
        return _read(root, vxc, name)
    if root.tag == "VXC":
        return _read(None, root, name)
    raise RobotFileError(f"root element <{root.tag}> is neither <VXA> nor <VXC>")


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


def _parse(text: str | bytes) -> ET.Element:
    try:
        return ET.fromstring(text)
    except ET.ParseError as error:
        raise RobotFileError(
            f"not well-formed XML ({error}); is this a VoxCAD .vxa or .vxc file?"
        ) from None


def _read(vxa: ET.Element | None, vxc: ET.Element, name: str) -> RobotDescription:
    structure = vxc.find("Structure")
    if structure is None:
        raise RobotFileError("<VXC> has no <Structure> element (the voxels)")
    _warn_unsupported(vxa, vxc, structure)
    simulator = _element(vxa, "Simulator")
    environment = _element(vxa, "Environment")

    palette = _read_palette(vxc, simulator)
    materials = tuple(entry.material for entry in palette)
    shape = _read_shape(structure)
    grid = _read_material_grid(structure, vxc.get("Version", ""), shape, len(materials))
    phases = [entry.temperature_phase_rad for entry in palette]
    cell_grid, cell_names = _read_cells(structure, shape, grid, materials)
    try:
        return RobotDescription(
            name=name,
            voxel_size_m=_number(vxc, "Lattice/Lattice_Dim", DEFAULT_LATTICE_DIM_M, "<VXC>"),
            materials=materials,
            material_grid=grid,
            cell_grid=cell_grid,
            phase_offset_grid=_read_phase(structure, shape, grid, phases),
            boundary_conditions=_read_boundary_conditions(environment, shape),
            environment=_read_environment(simulator, environment),
            cell_names=cell_names,
        )
    except DescriptionError as error:
        raise RobotFileError(f"the file describes an invalid robot: {error}") from error


# --- small helpers: find, parse and check values -------------------------------------------------


def _element(parent: ET.Element | None, path: str) -> ET.Element | None:
    return None if parent is None else parent.find(path)


def _elements(parent: ET.Element | None, path: str) -> list[ET.Element]:
    return [] if parent is None else parent.findall(path)


def _tags(path: str) -> str:
    return "".join(f"<{tag}>" for tag in path.split("/"))


def _optional_number(parent: ET.Element | None, path: str, where: str) -> float | None:
    element = _element(parent, path)
    if element is None:
        return None
    text = (element.text or "").strip()
    try:
        value = float(text)
    except ValueError:
        raise RobotFileError(f"{where} {_tags(path)}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise RobotFileError(f"{where} {_tags(path)}: {text!r} is not finite")
    return value


def _number(parent: ET.Element | None, path: str, default: float, where: str) -> float:
    value = _optional_number(parent, path, where)
    return default if value is None else value


def _integer(parent: ET.Element | None, path: str, default: int, where: str) -> int:
    value = _number(parent, path, default, where)
    if value != int(value):
        raise RobotFileError(f"{where} {_tags(path)}: {value!r} is not an integer")
    return int(value)


def _flag(parent: ET.Element | None, path: str, where: str) -> bool:
    """A switch: 0 / 1 (or true / false, which evosoro writes too); absent = off."""
    element = _element(parent, path)
    word = "" if element is None else (element.text or "").strip().lower()
    if word in ("true", "false"):
        return word == "true"
    return _number(parent, path, 0.0, where) != 0.0


def _warn(message: str) -> None:
    warnings.warn(message, VoxcadWarning, stacklevel=4)


def _warn_unsupported(vxa: ET.Element | None, vxc: ET.Element, structure: ET.Element) -> None:
    for path, feature in UNSUPPORTED_SWITCHES:
        if _flag(vxa, path, "<VXA>"):
            _warn(f"{feature} ({_tags(path)} = 1) is not simulated by voxplore; ignored")
    odd = [
        f"{path.split('/')[-1]} = {value:g}"
        for path, cubic in CUBIC_LATTICE
        if (value := _number(vxc, path, cubic, "<VXC>")) != cubic
    ]
    if odd:
        _warn(
            f"non-cubic lattice settings ({', '.join(odd)}) are not supported; voxels are "
            "placed on a cubic lattice of pitch Lattice_Dim"
        )
    for child in structure:
        if child.tag not in STRUCTURE_TAGS and child.find("Layer") is not None:
            _warn(f"per-voxel layer <{child.tag}> is not supported by voxplore; ignored")


# --- palette -------------------------------------------------------------------------------------


def _read_palette(vxc: ET.Element, simulator: ET.Element | None) -> list[_PaletteEntry]:
    volume_effects = _flag(simulator, "Features/VolumeEffectsEnabled", "<Simulator>")
    global_damping = {
        tag: _optional_number(simulator, f"Damping/{tag}", "<Simulator>")
        for tag in DAMPING_DEFAULTS
    }
    entries = [
        _read_material(element, index, global_damping, volume_effects)
        for index, element in enumerate(_elements(vxc, "Palette/Material"), start=1)
    ]
    with_poisson = [e.material.name for e in entries if e.file_poisson_ratio != 0.0]
    if with_poisson and not volume_effects:
        _warn(
            f"Poisson's ratio of {', '.join(with_poisson)} set to 0: VoxCAD ignores it unless "
            "<VolumeEffectsEnabled> is 1"
        )
    elif with_poisson:
        _warn(
            f"<VolumeEffectsEnabled> is 1: Poisson's ratio of {', '.join(with_poisson)} is kept "
            "in the description, but voxplore simulates ν = 0"
        )
    heavy = [e.material.name for e in entries if e.material.density_kg_m3 >= HEAVY_DENSITY_KG_M3]
    if heavy:
        _warn(
            f"density of {', '.join(heavy)} is ≥ {HEAVY_DENSITY_KG_M3:g} kg/m³, evosoro's trick "
            "for a √(density) longer time step: the robot is that much heavier than a real one"
        )
    if any(e.global_damping_defaulted for e in entries):
        _warn(
            "no <SlowDampingZ>: VoxCAD's default global damping ratio "
            f"{DEFAULT_GLOBAL_DAMPING:g} applied, a strong drag on absolute velocity"
        )
    return entries


def _read_material(
    element: ET.Element,
    index: int,
    global_damping: dict[str, float | None],
    volume_effects: bool,
) -> _PaletteEntry:
    name_element = element.find("Name")
    name = DEFAULT_MATERIAL_NAME if name_element is None else name_element.text or ""
    where = f"<Material> {index} ({name!r})"
    mat_type = _integer(element, "MatType", 0, where)
    if mat_type != 0:
        _warn(f"{where}: MatType {mat_type} (a compound material) is read as a single material")
    mechanical = element.find("Mechanical")
    if mechanical is None:
        raise RobotFileError(f"{where}: no <Mechanical> element (Elastic_Mod, Density, …)")
    where_mechanical = f"{where} <Mechanical>"
    model = _integer(mechanical, "MatModel", 0, where_mechanical)
    if model != 0:
        _warn(f"{where}: MatModel {model} (nonlinear or failing) is simulated as linear elastic")

    def required(tag: str) -> float:
        value = _optional_number(mechanical, tag, where_mechanical)
        if value is None:
            raise RobotFileError(f"{where_mechanical}: <{tag}> is missing (VoxCAD would read 0)")
        return value

    def optional(tag: str) -> float:
        return _number(mechanical, tag, 0.0, where_mechanical)

    damping: dict[str, float] = {}
    global_defaulted = False
    for tag, default in DAMPING_DEFAULTS.items():
        value = _optional_number(mechanical, tag, where_mechanical)
        if value is None:
            value = global_damping[tag]
        if value is None:
            value = default
            global_defaulted |= tag == GLOBAL_DAMPING_TAG
        damping[tag] = value
    display = element.find("Display")
    red, green, blue, alpha = (
        _number(display, tag, default, f"{where} <Display>")
        for tag, default in zip(("Red", "Green", "Blue", "Alpha"), DEFAULT_COLOUR_RGBA, strict=True)
    )
    colour = (red, green, blue, alpha)
    poisson = optional("Poissons_Ratio")
    try:
        material = Material(
            name=name,
            youngs_modulus_pa=required("Elastic_Mod"),
            density_kg_m3=required("Density"),
            poisson_ratio=poisson if volume_effects else 0.0,
            cte_per_c=optional("CTE"),
            static_friction=optional("uStatic"),
            kinetic_friction=optional("uDynamic"),
            bond_damping_ratio=damping[BOND_DAMPING_TAG],
            global_damping_ratio=damping[GLOBAL_DAMPING_TAG],
            collision_damping_ratio=damping[COLLISION_DAMPING_TAG],
            colour_rgba=colour,
        )
    except DescriptionError as error:
        raise RobotFileError(f"{where}: {error}") from error
    return _PaletteEntry(material, optional("MaterialTempPhase"), poisson, global_defaulted)


# --- structure -----------------------------------------------------------------------------------


def _read_shape(structure: ET.Element) -> tuple[int, int, int]:
    nx, ny, nz = (
        _integer(structure, tag, 1, "<Structure>") for tag in ("X_Voxels", "Y_Voxels", "Z_Voxels")
    )
    shape = (nx, ny, nz)
    if min(shape) < 1:
        raise RobotFileError(f"<Structure>: voxel counts {shape} must all be at least 1")
    if math.prod(shape) > MAX_GRID_POSITIONS:
        raise RobotFileError(
            f"<Structure>: a {shape} grid exceeds {MAX_GRID_POSITIONS} positions; not supported"
        )
    return shape


def _read_material_grid(
    structure: ET.Element, version: str, shape: tuple[int, int, int], palette_size: int
) -> np.ndarray:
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


def _read_phase(
    structure: ET.Element,
    shape: tuple[int, int, int],
    grid: np.ndarray,
    temperature_phase_rad: list[float],
) -> np.ndarray | None:
    phase = _read_value_grid(structure, "PhaseOffset", shape)
    material_phase = np.array([0.0, *temperature_phase_rad]) / (2.0 * math.pi)
    if np.any(material_phase != 0.0):
        phase = (np.zeros(shape) if phase is None else phase) + material_phase[grid]
    return phase


def _read_cells(
    structure: ET.Element,
    shape: tuple[int, int, int],
    grid: np.ndarray,
    materials: tuple[Material, ...],
) -> tuple[np.ndarray | None, tuple[str, ...]]:
    listed = structure.find(CELLS_TAG)
    names = tuple(cell.findtext("Name", "") for cell in _elements(listed, "Cell"))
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


# --- environment and boundary conditions ---------------------------------------------------------


def _read_environment(simulator: ET.Element | None, environment: ET.Element | None) -> Environment:
    dt_fraction = _number(simulator, "Integration/DtFrac", DEFAULT_DT_FRACTION, "<Simulator>")
    amplitude_c, period_s = _read_thermal(_element(environment, "Thermal"))
    try:
        return Environment(
            gravity_g=_read_gravity(_element(environment, "Gravity")),
            floor_enabled=_flag(environment, "Gravity/FloorEnabled", "<Environment>"),
            dt_fraction=dt_fraction,
            temperature_amplitude_c=amplitude_c,
            temperature_period_s=period_s,
        )
    except DescriptionError as error:
        raise RobotFileError(f"<Simulator> <Integration> <DtFrac>: {error}") from error


def _read_gravity(gravity: ET.Element | None) -> float:
    where = "<Environment> <Gravity>"
    if not _flag(gravity, "GravEnabled", where):
        return 0.0
    acceleration = _number(gravity, "GravAcc", DEFAULT_GRAVITY_M_S2, where)
    if acceleration > 0.0:
        raise RobotFileError(
            f"{where} <GravAcc>: {acceleration:g} m/s² points up; VoxCAD gives gravity as a "
            "negative acceleration along z"
        )
    exact = _optional_number(gravity, GRAVITY_G_TAG, where)
    # voxplore's own exact value, unless GravAcc was edited since voxplore wrote both.
    if exact is not None and -exact * STANDARD_GRAVITY_M_S2 == acceleration:
        return exact
    return -acceleration / STANDARD_GRAVITY_M_S2


def _read_thermal(thermal: ET.Element | None) -> tuple[float, float]:
    where = "<Environment> <Thermal>"
    base_c = _number(thermal, "TempBase", DEFAULT_TEMPERATURE_BASE_C, where)
    amplitude_c = _optional_number(thermal, "TempAmplitude", where)
    if amplitude_c is None:
        legacy_c = _optional_number(thermal, "TempAmp", where)
        amplitude_c = 0.0 if legacy_c is None else legacy_c - base_c
    period_s = _number(thermal, "TempPeriod", DEFAULT_TEMPERATURE_PERIOD_S, where)
    enabled = _flag(thermal, "TempEnabled", where)
    if enabled and _flag(thermal, "VaryTempEnabled", where):
        return amplitude_c, period_s
    if enabled and amplitude_c != 0.0:
        _warn(
            f"{where}: a constant temperature offset of {amplitude_c:g} °C (TempEnabled without "
            "VaryTempEnabled) is not supported; ignored"
        )
    return 0.0, 0.0


def _read_boundary_conditions(
    environment: ET.Element | None, shape: tuple[int, int, int]
) -> tuple[BoundaryCondition, ...]:
    return tuple(
        _read_region(region, shape, f"<{block}> <FRegion> {index}")
        for block in ("Boundary_Conditions", "Fixed_Regions", "Forced_Regions")
        for index, region in enumerate(_elements(environment, f"{block}/FRegion"), start=1)
    )


def _read_region(element: ET.Element, shape: tuple[int, int, int], where: str) -> BoundaryCondition:
    primitive = _integer(element, "PrimType", 0, where)
    if primitive != 0:
        kind = PRIMITIVE_NAMES.get(primitive, "unknown")
        raise RobotFileError(
            f"{where}: PrimType {primitive} ({kind}) is not supported, only 0 (box)"
        )

    def vector(tags: tuple[str, str, str]) -> tuple[float, float, float]:
        x, y, z = (_number(element, tag, 0.0, where) for tag in tags)
        return (x, y, z)

    corner = np.array(vector(("X", "Y", "Z")))
    size = np.array(vector(("dX", "dY", "dZ")))
    if element.find("DofFixed") is not None:
        fixed = _integer(element, "DofFixed", 0, where)
    else:
        fixed = FIX_ALL if _flag(element, "Fixed", where) else 0
    if not 0 <= fixed <= FIX_ALL:
        raise RobotFileError(f"{where} <DofFixed>: {fixed} is not a 6-bit mask (0..{FIX_ALL})")
    if any(vector(("AngDisplaceX", "AngDisplaceY", "AngDisplaceZ"))):
        _warn(f"{where}: prescribed rotations (AngDisplaceX/Y/Z) are not supported; ignored")
    return BoundaryCondition(
        region=box_region(corner, size, shape),
        fixed_dof=fixed,
        force_n=vector(("ForceX", "ForceY", "ForceZ")),
        moment_nm=vector(("TorqueX", "TorqueY", "TorqueZ")),
        displacement_m=vector(("DisplaceX", "DisplaceY", "DisplaceZ")),
    )
