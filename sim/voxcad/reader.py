"""Reading VoxCAD `.vxa` (simulation) and `.vxc` (object) files into a `RobotDescription`.

The rules of specs/physics.md §2, and what the reader does with each part of a file:

* Palette: material m of the grid is the m-th `<Material>` of `<Palette>` (1-based position;
  the `ID` attribute is not read). A material must give `Elastic_Mod` and `Density`; every other
  number defaults to 0, the colour to grey 0.5, the name to "Default".
* Structure: one `<Layer>` per z, position `x + nx·y`, encoded as the `Compression` attribute
  says (ASCII_READABLE, BASE64, ZLIB, QT_ZLIB, RAW_DATA; absent = BASE64, as VoxCAD reads it);
  VXC 0.92's single `<Data>` text is read as raw characters, line breaks ignored.
* Per-voxel `PhaseOffset` layers (cycles) become `phase_offset_grid`; a material's
  `MaterialTempPhase` (radians) is added to it as θ/2π for that material's voxels. evosoro's
  `TempAmpDamp` layers (a factor on each voxel's temperature amplitude) become
  `temperature_amplitude_grid`.
* Damping: `BondDampingZ`, `ColDampingZ`, `SlowDampingZ` (global in VoxCAD) become every
  material's damping ratios, unless voxplore's per-material tags of the same names inside
  `<Mechanical>` override them.
* Environment: gravity_g = −GravAcc / 9.80665 when `GravEnabled` (else 0), `FloorEnabled`,
  dt_fraction = `DtFrac`; self-collision = `SelfColEnabled` (`ColSystem` and
  `CollisionHorizon`, VoxCAD's choice of collision algorithm, are not read); thermal actuation
  when `TempEnabled`: with `VaryTempEnabled` the wave (amplitude = `TempAmplitude`, or legacy
  `TempAmp − TempBase`; `TempPeriod`; voxplore's constant `TempOffset` beside it), without it
  VoxCAD's constant temperature TempBase + TempAmplitude; `TempBase`; evosoro's start of
  actuation `StopCondition/InitCmTime`.
* Boundary conditions: each box `<FRegion>` (in `Boundary_Conditions`, or the older
  `Fixed_Regions` / `Forced_Regions`) selects the grid positions whose voxel cube overlaps it;
  `DofFixed` (or legacy `Fixed` = all six), `ForceX/Y/Z`, `TorqueX/Y/Z`, `DisplaceX/Y/Z`,
  `AngDisplaceX/Y/Z` (a rotation vector, rad, as Voxelyze reads it).
* Cells (voxplore's motor channels; VoxCAD robots have none, they actuate by temperature): a
  voxplore `<CellId>` layer inside `<Structure>` gives them explicitly (-1 or empty = passive)
  with names from `<Cells><Cell><Name>`; a `<Cells>` list without a layer means "no cells".
  Otherwise `derive_cells` makes one cell per palette material with CTE ≠ 0 that the robot uses,
  in palette order, named after the material.

Defaults of absent tags are applied explicitly (`sim.voxcad.format`): Lattice_Dim 1 mm,
DtFrac 0.9, BondDampingZ 0.1, ColDampingZ 1, SlowDampingZ 1, GravAcc −9.81 m/s², TempBase 25 °C,
TempPeriod 0.1 s, gravity, floor, self-collision and thermal actuation off. Unlike VoxCAD,
which leaves the integration and damping settings uninitialised when their whole block is
absent, they apply whether or not the enclosing block is present.

Quirks are reported as `VoxcadWarning`: Poisson's ratio without `VolumeEffectsEnabled` (kept in
the description, simulated as 0 as VoxCAD does), evosoro's density
of 10⁶ kg/m³, the default global damping of 1, and features voxplore does not simulate
(non-cubic lattices, compound materials, other per-voxel layers such as evosoro's `Stiffness`).
A malformed file raises `RobotFileError` naming the element and what is wrong.

Limits, so that no file costs more than its size allows or holds a value the model cannot use:
no `<!DOCTYPE>` (hence no entity declarations); at most `element_limit(max_positions)` XML
elements, counted before a tree is built; a declared grid of at most `max_positions` positions
(never more than 256³), checked before any layer is decoded; at most 100 `<FRegion>`s; integer
tags within ±(2³¹ − 1); every number within the ranges of `sim.description` (`MATERIAL_RANGES`,
`VOXEL_SIZE_RANGE`, `ENVIRONMENT_RANGES`, `BOUNDARY_RANGES`), the message naming the tag and
the range.

This module reads the document and assembles the description; its parts are read by
`sim.voxcad.palette` (materials), `sim.voxcad.structure` (voxel grids and cells) and
`sim.voxcad.environment` (environment and boundary conditions), with the typed tag values of
`sim.voxcad.values`.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from xml.parsers import expat

from sim.description import VOXEL_SIZE_RANGE, RobotDescription
from sim.errors import DescriptionError, RobotFileError
from sim.voxcad.environment import read_boundary_conditions, read_environment
from sim.voxcad.format import DEFAULT_LATTICE_DIM_M, MAX_GRID_POSITIONS
from sim.voxcad.palette import read_palette
from sim.voxcad.structure import (
    STRUCTURE_TAGS,
    derive_cells,
    read_cells,
    read_material_grid,
    read_phase,
    read_shape,
    read_temperature_amplitude,
)
from sim.voxcad.values import checked, find_element, flag, number, tag_path, warn

__all__ = ["DEFAULT_ROBOT_NAME", "derive_cells", "element_limit", "loads_vxa"]

DEFAULT_ROBOT_NAME = "voxcad robot"

ELEMENTS_PER_POSITION = 5
ELEMENTS_BESIDES_POSITIONS = 10_000


def element_limit(max_positions: int) -> int:
    """The most XML elements a document of a grid of at most `max_positions` may have.

    Per z a grid needs at most four `<Layer>`s (materials, phase offsets, amplitude factors,
    cells), and a `<Cells>` list two elements per cell; the palette, the settings and the
    boundary conditions need a few thousand. A document of more is refused before it is parsed
    into a tree (tiny elements cost about 90 bytes of memory each, 20 times their size in the
    file).
    """
    return ELEMENTS_PER_POSITION * max_positions + ELEMENTS_BESIDES_POSITIONS


# Switches of VoxCAD features voxplore does not simulate: (path from <VXA>, what it is).
UNSUPPORTED_SWITCHES = (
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


def loads_vxa(
    text: str | bytes,
    *,
    name: str = DEFAULT_ROBOT_NAME,
    max_positions: int = MAX_GRID_POSITIONS,
) -> RobotDescription:
    """The robot of a `.vxa` or `.vxc` document (its root element decides which).

    Args:
        text: the document.
        name: the robot's name.
        max_positions: the most grid positions (X_Voxels·Y_Voxels·Z_Voxels) to accept; the
            declared size is checked before any layer is decoded, and the document's element
            count (`element_limit`) before it is parsed into a tree.

    Raises:
        RobotFileError: the document is malformed, declares a DTD or entities, or is too large;
            the message names the element.
    """
    root = _parse(text, element_limit(min(max_positions, MAX_GRID_POSITIONS)))
    if root.tag == "VXA":
        vxc = root.find("VXC")
        if vxc is None:
            raise RobotFileError("<VXA> has no <VXC> element (the robot's object)")
        return _read(root, vxc, name, max_positions)
    if root.tag == "VXC":
        return _read(None, root, name, max_positions)
    raise RobotFileError(f"root element <{root.tag}> is neither <VXA> nor <VXC>")


class _TooManyElements(Exception):
    pass


def _scan(text: str | bytes, max_elements: int) -> None:
    """Refuse a DTD (and with it every entity declaration: entities expand a small file into a
    huge tree) and a document of more than `max_elements` elements, without building a tree.

    Expat reads the document as `ET.fromstring` does (same encodings, same rules), and a
    `<!DOCTYPE>` can only come before the root element, so a refused one stops it at once.
    """
    parser = expat.ParserCreate()
    count = 0

    def declaration(*_: object) -> None:
        raise RobotFileError(
            "the document declares a DTD (<!DOCTYPE>): entity declarations are not allowed "
            "in a robot file (VoxCAD files have none)"
        )

    def element(*_: object) -> None:
        nonlocal count
        count += 1
        if count > max_elements:
            raise _TooManyElements

    parser.StartDoctypeDeclHandler = declaration
    parser.EntityDeclHandler = declaration
    parser.StartElementHandler = element
    try:
        parser.Parse(text, True)
    except expat.ExpatError as error:
        raise RobotFileError(
            f"not well-formed XML ({error}); is this a VoxCAD .vxa or .vxc file?"
        ) from None
    except _TooManyElements:
        raise RobotFileError(
            f"the document has more than {max_elements} XML elements, more than a robot within "
            "this reader's grid limit needs"
        ) from None


def _parse(text: str | bytes, max_elements: int) -> ET.Element:
    _scan(text, max_elements)
    try:
        return ET.fromstring(text)
    except ET.ParseError as error:
        raise RobotFileError(
            f"not well-formed XML ({error}); is this a VoxCAD .vxa or .vxc file?"
        ) from None


def _read(
    vxa: ET.Element | None, vxc: ET.Element, name: str, max_positions: int
) -> RobotDescription:
    structure = vxc.find("Structure")
    if structure is None:
        raise RobotFileError("<VXC> has no <Structure> element (the voxels)")
    shape = read_shape(structure, max_positions)
    _warn_unsupported(vxa, vxc, structure)
    simulator = find_element(vxa, "Simulator")
    environment = find_element(vxa, "Environment")

    palette = read_palette(vxc, simulator)
    materials = tuple(entry.material for entry in palette)
    grid = read_material_grid(structure, vxc.get("Version", ""), shape, len(materials))
    phases = [entry.temperature_phase_rad for entry in palette]
    cell_grid, cell_names = read_cells(structure, shape, grid, materials)
    try:
        return RobotDescription(
            name=name,
            voxel_size_m=checked(
                number(vxc, "Lattice/Lattice_Dim", DEFAULT_LATTICE_DIM_M, "<VXC>"),
                VOXEL_SIZE_RANGE,
                "<VXC> <Lattice><Lattice_Dim> (m)",
            ),
            materials=materials,
            material_grid=grid,
            cell_grid=cell_grid,
            phase_offset_grid=read_phase(structure, shape, grid, phases),
            temperature_amplitude_grid=read_temperature_amplitude(structure, shape),
            boundary_conditions=read_boundary_conditions(environment, shape),
            environment=read_environment(simulator, environment),
            cell_names=cell_names,
        )
    except DescriptionError as error:
        raise RobotFileError(f"the file describes an invalid robot: {error}") from error


def _warn_unsupported(vxa: ET.Element | None, vxc: ET.Element, structure: ET.Element) -> None:
    for path, feature in UNSUPPORTED_SWITCHES:
        if flag(vxa, path, "<VXA>"):
            warn(f"{feature} ({tag_path(path)} = 1) is not simulated by voxplore; ignored")
    odd = [
        f"{path.split('/')[-1]} = {value:g}"
        for path, cubic in CUBIC_LATTICE
        if (value := number(vxc, path, cubic, "<VXC>")) != cubic
    ]
    if odd:
        warn(
            f"non-cubic lattice settings ({', '.join(odd)}) are not supported; voxels are "
            "placed on a cubic lattice of pitch Lattice_Dim"
        )
    for child in structure:
        if child.tag not in STRUCTURE_TAGS and child.find("Layer") is not None:
            warn(f"per-voxel layer <{child.tag}> is not supported by voxplore; ignored")
