"""Writing a `RobotDescription` as a VoxCAD `.vxa` (simulation) or `.vxc` (object) document.

What VoxCAD reads, it gets in its own tags: the palette (every material field), the voxel layers
(ZLIB, BASE64 or ASCII_READABLE), PhaseOffset, time step fraction, damping, gravity, floor,
thermal actuation and box boundary conditions. What only voxplore has rides in tags VoxCAD
ignores (names in `sim.voxcad.format`): the cells (`<CellId>` layer and `<Cells>` names), the exact
gravity in g next to GravAcc, a boundary condition's load profile (`<LoadProfile>` in its
`<FRegion>`; VoxCAD applies the loads constant), and per-material damping ratios where the
materials differ from the global `<Damping>` block (VoxCAD uses the global block, taken from the
first material). A `.vxc` holds no simulation settings, so every material carries its damping
ratios and the environment and boundary conditions are left out.

Reading back what is written gives the same description: grids, materials, environment, cells
and boundary conditions, every number exact (the shortest repr of each float). Boundary regions
are written as boxes; a region that is no box of grid positions (counting only occupied ones)
cannot be written.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from sim.description import BoundaryCondition, Environment, Material, RobotDescription
from sim.errors import RobotFileError
from sim.model import STANDARD_GRAVITY_M_S2
from sim.voxcad.format import (
    BOND_DAMPING_TAG,
    CELL_LAYER_TAG,
    CELLS_TAG,
    COLLISION_DAMPING_TAG,
    DEFAULT_GRAVITY_M_S2,
    GLOBAL_DAMPING_TAG,
    GRAVITY_G_TAG,
    LOAD_PROFILE_TAG,
    MAX_MATERIAL_INDEX,
    TEMPERATURE_AMPLITUDE_LAYER_TAG,
    TEMPERATURE_OFFSET_TAG,
    Encoding,
    box_region,
    encode_material_layer,
    encode_value_layer,
    layers_of,
)

XML_DECLARATION = '<?xml version="1.0" encoding="ISO-8859-1"?>\n'
FILE_ENCODING = "iso-8859-1"
REGION_COLOUR_RGBA = (0.4, 0.6, 0.4, 1.0)  # VoxCAD's display colour of a boundary region


def dump_vxa(description: RobotDescription, encoding: Encoding = "ZLIB") -> str:
    """The robot and its simulation settings as a `.vxa` document."""
    root = ET.Element("VXA", Version="1.1")
    root.append(_simulator(description))
    root.append(_environment(description))
    root.append(_vxc(description, encoding, _global_damping(description.materials)))
    return _document(root)


def dump_vxc(description: RobotDescription, encoding: Encoding = "ZLIB") -> str:
    """The robot alone (lattice, palette, voxels, cells) as a `.vxc` document."""
    return _document(_vxc(description, encoding, None))


def write_vxa(
    description: RobotDescription,
    path: str | os.PathLike[str] | None,
    encoding: Encoding = "ZLIB",
) -> str:
    """`dump_vxa`, also saved to `path` (ISO-8859-1, as VoxCAD writes) unless it is None."""
    return _save(dump_vxa(description, encoding), path)


def write_vxc(
    description: RobotDescription,
    path: str | os.PathLike[str] | None,
    encoding: Encoding = "ZLIB",
) -> str:
    """`dump_vxc`, also saved to `path` (ISO-8859-1, as VoxCAD writes) unless it is None."""
    return _save(dump_vxc(description, encoding), path)


def _save(text: str, path: str | os.PathLike[str] | None) -> str:
    if path is not None:
        # Characters beyond Latin-1 (in names) become XML character references.
        Path(path).write_bytes(text.encode(FILE_ENCODING, errors="xmlcharrefreplace"))
    return text


def _document(root: ET.Element) -> str:
    ET.indent(root)
    return XML_DECLARATION + ET.tostring(root, encoding="unicode") + "\n"


def _text(value: object) -> str:
    if isinstance(value, bool | np.bool_):
        return "1" if value else "0"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        return repr(float(value))
    return str(value)


def _add(parent: ET.Element, tag: str, value: object = None) -> ET.Element:
    element = ET.SubElement(parent, tag)
    if value is not None:
        element.text = _text(value)
    return element


def _add_all(parent: ET.Element, values: Mapping[str, object]) -> None:
    for tag, value in values.items():
        _add(parent, tag, value)


def _damping(material: Material) -> dict[str, float]:
    return {
        BOND_DAMPING_TAG: material.bond_damping_ratio,
        COLLISION_DAMPING_TAG: material.collision_damping_ratio,
        GLOBAL_DAMPING_TAG: material.global_damping_ratio,
    }


def _global_damping(materials: tuple[Material, ...]) -> dict[str, float]:
    """VoxCAD's one damping block for all materials: the first material's ratios."""
    return _damping(materials[0])


def _simulator(description: RobotDescription) -> ET.Element:
    simulator = ET.Element("Simulator")
    integration = _add(simulator, "Integration")
    _add_all(integration, {"Integrator": 0, "DtFrac": description.environment.dt_fraction})
    _add_all(_add(simulator, "Damping"), _global_damping(description.materials))
    collisions = _add(simulator, "Collisions")
    _add(collisions, "SelfColEnabled", description.environment.self_collision_enabled)
    volume_effects = description.environment.volume_effects_enabled
    _add(_add(simulator, "Features"), "VolumeEffectsEnabled", volume_effects)
    if description.environment.temperature_start_s != 0.0:  # evosoro's start of actuation
        _add(
            _add(simulator, "StopCondition"),
            "InitCmTime",
            description.environment.temperature_start_s,
        )
    return simulator


def _environment(description: RobotDescription) -> ET.Element:
    env = description.environment
    environment = ET.Element("Environment")
    conditions = _add(environment, "Boundary_Conditions")
    _add(conditions, "NumBCs", len(description.boundary_conditions))
    for index, condition in enumerate(description.boundary_conditions, start=1):
        conditions.append(_region(condition, description.material_grid, index))

    gravity = _add(environment, "Gravity")
    enabled = env.gravity_g > 0.0
    acceleration = -env.gravity_g * STANDARD_GRAVITY_M_S2 if enabled else DEFAULT_GRAVITY_M_S2
    _add_all(gravity, {"GravEnabled": enabled, "GravAcc": acceleration})
    if enabled:
        _add(gravity, GRAVITY_G_TAG, env.gravity_g)
    _add(gravity, "FloorEnabled", env.floor_enabled)

    environment.append(_thermal(env))
    return environment


def _thermal(env: Environment) -> ET.Element:
    """VoxCAD's `<Thermal>`: its wave, or its constant temperature, or voxplore's both."""
    # The wave is enabled whenever either of its numbers is set, so that both read back as
    # written. The amplitude goes twice: `TempAmplitude` (VoxCAD's current readers, voxcraft)
    # and the legacy absolute `TempAmp` = base + amplitude (VoxCAD's own files, evosoro's
    # engine), one wave either way. Without a wave, a constant temperature is VoxCAD's own
    # (TempEnabled alone, TempAmplitude above the base); next to a wave it goes in voxplore's
    # `TempOffset`, which VoxCAD ignores.
    wave = env.temperature_amplitude_c != 0.0 or env.temperature_period_s != 0.0
    constant = env.temperature_offset_c != 0.0
    amplitude = env.temperature_amplitude_c if wave else env.temperature_offset_c
    thermal = ET.Element("Thermal")
    _add_all(
        thermal,
        {
            "TempEnabled": wave or constant,
            "TempAmplitude": amplitude,
            "TempAmp": env.temperature_base_c + amplitude,
            "TempBase": env.temperature_base_c,
            "VaryTempEnabled": wave,
            "TempPeriod": env.temperature_period_s,
        },
    )
    if wave and constant:
        _add(thermal, TEMPERATURE_OFFSET_TAG, env.temperature_offset_c)
    return thermal


def _region(condition: BoundaryCondition, material_grid: np.ndarray, index: int) -> ET.Element:
    grid = np.asarray(material_grid)
    shape = np.array(grid.shape)
    low, high = _region_box(condition, grid > 0, index)
    corner, size = low / shape, (high - low) / shape
    region = ET.Element("FRegion")
    _add(region, "PrimType", 0)
    _add_all(region, dict(zip(("X", "Y", "Z"), corner, strict=True)))
    _add_all(region, dict(zip(("dX", "dY", "dZ"), size, strict=True)))
    _add(region, "Radius", 0.0)
    _add_all(region, dict(zip(("R", "G", "B", "alpha"), REGION_COLOUR_RGBA, strict=True)))
    _add(region, "DofFixed", condition.fixed_dof)
    for prefix, values in (
        ("Force", condition.force_n),
        ("Torque", condition.moment_nm),
        ("Displace", condition.displacement_m),
        ("AngDisplace", condition.rotation_rad),
    ):
        _add_all(
            region, {f"{prefix}{axis}": float(v) for axis, v in zip("XYZ", values, strict=True)}
        )
    profile = condition.load_profile
    if profile is not None:
        element = _add(region, LOAD_PROFILE_TAG)
        for time_s, factor in zip(profile.time_s, profile.factor, strict=True):
            _add_all(_add(element, "Point"), {"Time": float(time_s), "Factor": float(factor)})
        _add_all(
            element,
            {
                "SineAmplitude": float(profile.sine_amplitude),
                "SineFrequency": float(profile.sine_frequency_hz),
                "SinePhase": float(profile.sine_phase_rad),
            },
        )
    return region


def _region_box(
    condition: BoundaryCondition, occupied: np.ndarray, index: int
) -> tuple[np.ndarray, np.ndarray]:
    """The grid box [low, high) whose `<FRegion>` selects the same voxels as the condition."""
    region = np.asarray(condition.region, dtype=bool)
    if region.shape != occupied.shape:
        raise RobotFileError(
            f"boundary condition {index}: region has shape {region.shape}, "
            f"the grid {occupied.shape}"
        )
    if not region.any():
        return np.zeros(3, dtype=np.int64), np.zeros(3, dtype=np.int64)
    shape = tuple(occupied.shape)
    # The region's own bounding box first (exact when it is a box), then its occupied part's.
    for candidate in (region, region & occupied):
        if not candidate.any():
            continue
        where = np.argwhere(candidate)
        low, high = where.min(axis=0), where.max(axis=0) + 1
        box = box_region(low / np.array(shape), (high - low) / np.array(shape), shape)
        if np.array_equal(box & occupied, region & occupied):
            return low, high
    raise RobotFileError(
        f"boundary condition {index}: its voxels do not form a box, which a VoxCAD <FRegion> "
        "needs; split it into box-shaped boundary conditions"
    )


def _vxc(
    description: RobotDescription, encoding: Encoding, global_damping: dict[str, float] | None
) -> ET.Element:
    vxc = ET.Element("VXC", Version="0.94")
    lattice = _add(vxc, "Lattice")
    _add(lattice, "Lattice_Dim", description.voxel_size_m)
    _add_all(lattice, {f"{axis}_Dim_Adj": 1.0 for axis in "XYZ"})
    _add_all(lattice, {f"{a}_{k}_Offset": 0.0 for k in ("Line", "Layer") for a in "XY"})
    voxel = _add(vxc, "Voxel")
    _add(voxel, "Vox_Name", "BOX")
    _add_all(voxel, {f"{axis}_Squeeze": 1.0 for axis in "XYZ"})
    palette = _add(vxc, "Palette")
    for index, material in enumerate(description.materials, start=1):
        palette.append(_material(material, index, global_damping))
    vxc.append(_structure(description, encoding))
    return vxc


def _material(
    material: Material, index: int, global_damping: dict[str, float] | None
) -> ET.Element:
    element = ET.Element("Material", ID=str(index))
    _add(element, "MatType", 0)
    _add(element, "Name", material.name)
    display = _add(element, "Display")
    _add_all(
        display, dict(zip(("Red", "Green", "Blue", "Alpha"), material.colour_rgba, strict=True))
    )
    mechanical = _add(element, "Mechanical")
    _add_all(
        mechanical,
        {
            "MatModel": material.material_model,
            "Elastic_Mod": material.youngs_modulus_pa,
            "Density": material.density_kg_m3,
            "Poissons_Ratio": material.poisson_ratio,
            "CTE": material.cte_per_c,
            "uStatic": material.static_friction,
            "uDynamic": material.kinetic_friction,
        },
    )
    _stress_strain(mechanical, material)
    own = _damping(material)
    if own != global_damping:
        _add_all(mechanical, own)
    return element


def _stress_strain(mechanical: ET.Element, material: Material) -> None:
    """The tags of the material's `MatModel`: bilinear, data and failure."""
    if material.yield_stress_pa is not None:
        _add(mechanical, "Plastic_Mod", material.plastic_modulus_pa)
        _add(mechanical, "Yield_Stress", material.yield_stress_pa)
    if material.failure_stress_pa is not None:
        _add_all(mechanical, {"FailModel": 0, "Fail_Stress": material.failure_stress_pa})
    if material.failure_strain is not None:
        _add_all(mechanical, {"FailModel": 1, "Fail_Strain": material.failure_strain})
    if material.strain_data:
        data = _add(mechanical, "SSData")
        _add(data, "NumDataPts", len(material.strain_data))
        strains, stresses = _add(data, "StrainData"), _add(data, "StressData")
        for strain, stress in zip(material.strain_data, material.stress_data, strict=True):
            _add(strains, "Strain", strain)
            _add(stresses, "Stress", stress)


def _structure(description: RobotDescription, encoding: Encoding) -> ET.Element:
    grid = np.asarray(description.material_grid)
    if encoding not in MAX_MATERIAL_INDEX:
        raise ValueError(
            f"encoding must be one of {', '.join(MAX_MATERIAL_INDEX)}, not {encoding!r}"
        )
    if grid.max() > MAX_MATERIAL_INDEX[encoding]:
        raise RobotFileError(
            f"{encoding} layers hold material indices up to {MAX_MATERIAL_INDEX[encoding]}, "
            f"the robot uses {grid.max()}"
        )
    structure = ET.Element("Structure", Compression=encoding)
    _add_all(structure, dict(zip(("X_Voxels", "Y_Voxels", "Z_Voxels"), grid.shape, strict=True)))
    data = _add(structure, "Data")
    for layer in layers_of(grid):
        _add(data, "Layer").text = encode_material_layer(layer, encoding)
    if description.phase_offset_grid is not None:
        _value_layers(structure, "PhaseOffset", np.asarray(description.phase_offset_grid, float))
    if description.temperature_amplitude_grid is not None:
        factors = np.asarray(description.temperature_amplitude_grid, float)
        _value_layers(structure, TEMPERATURE_AMPLITUDE_LAYER_TAG, factors)
    if description.cell_grid is not None:
        _value_layers(structure, CELL_LAYER_TAG, np.asarray(description.cell_grid, np.int64))
    cells = _add(structure, CELLS_TAG)
    for name in description.cell_names:
        _add(_add(cells, "Cell"), "Name", name)
    return structure


def _value_layers(structure: ET.Element, tag: str, grid: np.ndarray) -> None:
    element = _add(structure, tag)
    for layer in layers_of(grid):
        _add(element, "Layer").text = encode_value_layer(layer)
