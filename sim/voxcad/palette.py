"""The palette of a VoxCAD document: its `<Material>` elements as `Material`s.

Material m of the grid is the m-th `<Material>` (1-based). Damping ratios come from voxplore's
per-material tags inside `<Mechanical>`, else VoxCAD's global `<Damping>` block, else the
defaults; Poisson's ratio is kept (simulated only with `VolumeEffectsEnabled`, which
`sim.voxcad.environment` reads into the environment). The rules and the warnings
are listed in `sim.voxcad.reader`.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from typing import Any, NamedTuple

from sim.description import COLOUR_RANGE, MATERIAL_RANGES, MODULUS_TOLERANCE, Material
from sim.errors import DescriptionError, RobotFileError
from sim.voxcad.format import (
    BOND_DAMPING_TAG,
    COLLISION_DAMPING_TAG,
    DEFAULT_BOND_DAMPING,
    DEFAULT_COLLISION_DAMPING,
    DEFAULT_COLOUR_RGBA,
    DEFAULT_GLOBAL_DAMPING,
    DEFAULT_MATERIAL_NAME,
    GLOBAL_DAMPING_TAG,
)
from sim.voxcad.values import (
    checked,
    find_elements,
    flag,
    integer,
    number,
    optional_number,
    warn,
)

# Denser than any solid (osmium is 22.6e3 kg/m³): evosoro's 1e6 lengthens the time step √1000×.
HEAVY_DENSITY_KG_M3 = 1e5

DAMPING_DEFAULTS = {
    BOND_DAMPING_TAG: DEFAULT_BOND_DAMPING,
    COLLISION_DAMPING_TAG: DEFAULT_COLLISION_DAMPING,
    GLOBAL_DAMPING_TAG: DEFAULT_GLOBAL_DAMPING,
}

# The `Material` field of each number of <Mechanical> (damping: the tags above).
MECHANICAL_FIELDS = {
    "Elastic_Mod": "youngs_modulus_pa",
    "Density": "density_kg_m3",
    "Poissons_Ratio": "poisson_ratio",
    "CTE": "cte_per_c",
    "uStatic": "static_friction",
    "uDynamic": "kinetic_friction",
    BOND_DAMPING_TAG: "bond_damping_ratio",
    COLLISION_DAMPING_TAG: "collision_damping_ratio",
    GLOBAL_DAMPING_TAG: "global_damping_ratio",
}


class PaletteEntry(NamedTuple):
    """One `<Material>`: the material, and what the rest of the reader needs from the file."""

    material: Material
    temperature_phase_rad: float
    file_poisson_ratio: float
    global_damping_defaulted: bool


def read_palette(vxc: ET.Element, simulator: ET.Element | None) -> list[PaletteEntry]:
    """The `<Palette>` of `vxc` in order, with the global `<Damping>` of `simulator`."""
    volume_effects = flag(simulator, "Features/VolumeEffectsEnabled", "<Simulator>")
    global_damping = {
        tag: optional_number(simulator, f"Damping/{tag}", "<Simulator>") for tag in DAMPING_DEFAULTS
    }
    entries = [
        _read_material(element, index, global_damping, volume_effects)
        for index, element in enumerate(find_elements(vxc, "Palette/Material"), start=1)
    ]
    with_poisson = [e.material.name for e in entries if e.material.poisson_ratio != 0.0]
    if with_poisson and not volume_effects:
        warn(
            f"Poisson's ratio of {', '.join(with_poisson)} is simulated as 0: VoxCAD ignores it "
            "unless <VolumeEffectsEnabled> is 1"
        )
    heavy = [e.material.name for e in entries if e.material.density_kg_m3 >= HEAVY_DENSITY_KG_M3]
    if heavy:
        warn(
            f"density of {', '.join(heavy)} is ≥ {HEAVY_DENSITY_KG_M3:g} kg/m³, evosoro's trick "
            "for a √(density) longer time step: the robot is that much heavier than a real one"
        )
    if any(e.global_damping_defaulted for e in entries):
        warn(
            "no <SlowDampingZ>: VoxCAD's default global damping ratio "
            f"{DEFAULT_GLOBAL_DAMPING:g} applied, a strong drag on absolute velocity"
        )
    return entries


def _read_material(
    element: ET.Element,
    index: int,
    global_damping: dict[str, float | None],
    volume_effects: bool,
) -> PaletteEntry:
    name_element = element.find("Name")
    name = DEFAULT_MATERIAL_NAME if name_element is None else name_element.text or ""
    where = f"<Material> {index} ({name!r})"
    mat_type = integer(element, "MatType", 0, where)
    if mat_type != 0:
        warn(f"{where}: MatType {mat_type} (a compound material) is read as a single material")
    mechanical = element.find("Mechanical")
    if mechanical is None:
        raise RobotFileError(f"{where}: no <Mechanical> element (Elastic_Mod, Density, …)")
    where_mechanical = f"{where} <Mechanical>"
    nonlinear = read_stress_strain(mechanical, where_mechanical)

    def in_range(tag: str, value: float, where_tag: str) -> float:
        return checked(value, MATERIAL_RANGES[MECHANICAL_FIELDS[tag]], where_tag)

    def required(tag: str) -> float:
        value = optional_number(mechanical, tag, where_mechanical)
        if tag == "Elastic_Mod" and nonlinear.get("strain_data"):
            value = _data_modulus(value, nonlinear, where_mechanical)
        if value is None:
            raise RobotFileError(f"{where_mechanical}: <{tag}> is missing (VoxCAD would read 0)")
        return in_range(tag, value, f"{where_mechanical} <{tag}>")

    def optional(tag: str) -> float:
        return in_range(
            tag, number(mechanical, tag, 0.0, where_mechanical), f"{where_mechanical} <{tag}>"
        )

    damping: dict[str, float] = {}
    global_defaulted = False
    for tag, default in DAMPING_DEFAULTS.items():
        value = optional_number(mechanical, tag, where_mechanical)
        source = f"{where_mechanical} <{tag}>"
        if value is None:
            value = global_damping[tag]
            source = f"<Simulator> <Damping><{tag}> (for {where})"
        if value is None:
            value = default
            global_defaulted |= tag == GLOBAL_DAMPING_TAG
        damping[tag] = in_range(tag, value, source)
    display = element.find("Display")
    red, green, blue, alpha = (
        checked(
            number(display, tag, default, f"{where} <Display>"),
            COLOUR_RANGE,
            f"{where} <Display> <{tag}>",
        )
        for tag, default in zip(("Red", "Green", "Blue", "Alpha"), DEFAULT_COLOUR_RGBA, strict=True)
    )
    colour = (red, green, blue, alpha)
    # Kept in the description; simulated only with volume effects (as VoxCAD). Without them a
    # value no solid has is not an error (VoxCAD never uses it) but is dropped.
    poisson = number(mechanical, "Poissons_Ratio", 0.0, where_mechanical)
    if volume_effects:
        in_range("Poissons_Ratio", poisson, f"{where_mechanical} <Poissons_Ratio>")
    elif not MATERIAL_RANGES["poisson_ratio"].allows(poisson):
        warn(f"{where_mechanical} <Poissons_Ratio>: {poisson:g} is no solid's; read as 0")
        poisson = 0.0
    try:
        material = Material(
            name=name,
            youngs_modulus_pa=required("Elastic_Mod"),
            density_kg_m3=required("Density"),
            poisson_ratio=poisson,
            cte_per_c=optional("CTE"),
            static_friction=optional("uStatic"),
            kinetic_friction=optional("uDynamic"),
            bond_damping_ratio=damping[BOND_DAMPING_TAG],
            global_damping_ratio=damping[GLOBAL_DAMPING_TAG],
            collision_damping_ratio=damping[COLLISION_DAMPING_TAG],
            colour_rgba=colour,
            **nonlinear,
        )
    except DescriptionError as error:
        raise RobotFileError(f"{where}: {error}") from error
    phase_rad = number(mechanical, "MaterialTempPhase", 0.0, where_mechanical)
    return PaletteEntry(material, phase_rad, poisson, global_defaulted)


MATERIAL_MODELS = "0 (linear), 1 (linear with failure), 2 (bilinear) or 3 (stress–strain data)"


def read_stress_strain(mechanical: ET.Element, where: str) -> dict[str, Any]:
    """The `Material` fields of `<MatModel>` and its tags: `Plastic_Mod` and `Yield_Stress`
    (bilinear), `<SSData>` (data), `FailModel` with `Fail_Stress` or `Fail_Strain`."""
    model = integer(mechanical, "MatModel", 0, where)
    if not 0 <= model <= 3:
        raise RobotFileError(f"{where} <MatModel>: {model} is not {MATERIAL_MODELS}")
    fields: dict[str, Any] = {}
    if model == 2:
        for tag, name in (
            ("Yield_Stress", "yield_stress_pa"),
            ("Plastic_Mod", "plastic_modulus_pa"),
        ):
            value = optional_number(mechanical, tag, where)
            if value is None:
                raise RobotFileError(f"{where}: MatModel 2 (bilinear) needs <{tag}>")
            fields[name] = value
    if model == 3:
        fields["strain_data"], fields["stress_data"] = _read_data(mechanical, where)
    if model == 0:  # VoxCAD's linear model never fails, whatever the failure tags say
        return fields
    fail_model = integer(mechanical, "FailModel", 0, where)
    if fail_model not in (0, 1):
        raise RobotFileError(f"{where} <FailModel>: {fail_model} is not 0 (stress) or 1 (strain)")
    tag, name = (("Fail_Stress", "failure_stress_pa"), ("Fail_Strain", "failure_strain"))[
        fail_model
    ]
    limit = optional_number(mechanical, tag, where)
    if limit is not None and limit > 0.0:
        fields[name] = limit
    elif model == 1:
        raise RobotFileError(
            f"{where}: MatModel 1 (linear with failure) with FailModel {fail_model} needs a "
            f"<{tag}> > 0"
        )
    return fields


def _read_data(mechanical: ET.Element, where: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    data = mechanical.find("SSData")
    if data is None:
        raise RobotFileError(f"{where}: MatModel 3 (stress–strain data) needs <SSData>")
    where_data = f"{where} <SSData>"
    strains = tuple(
        _value(e, f"{where_data} <StrainData><Strain>") for e in data.findall("StrainData/Strain")
    )
    stresses = tuple(
        _value(e, f"{where_data} <StressData><Stress>") for e in data.findall("StressData/Stress")
    )
    count = integer(data, "NumDataPts", len(strains), where_data)
    if not len(strains) == len(stresses) == count:
        raise RobotFileError(
            f"{where_data}: <NumDataPts> {count}, but {len(strains)} <Strain> and "
            f"{len(stresses)} <Stress> values"
        )
    return strains, stresses


def _value(element: ET.Element, where: str) -> float:
    text = (element.text or "").strip()
    try:
        value = float(text)
    except ValueError:
        raise RobotFileError(f"{where}: {text!r} is not a number") from None
    if not math.isfinite(value):
        raise RobotFileError(f"{where}: {text!r} is not finite")
    return value


def _data_modulus(elastic: float | None, fields: dict[str, Any], where: str) -> float:
    """A data curve's E: `Elastic_Mod` where it is the first segment's slope (to the
    description's tolerance), else that slope, as VoxCAD sets it."""
    strains, stresses = fields["strain_data"], fields["stress_data"]
    if len(strains) < 2 or strains[1] <= 0.0:
        return 1.0 if elastic is None else elastic  # the description names what is wrong
    slope = stresses[1] / strains[1]
    if elastic is not None and abs(elastic - slope) <= MODULUS_TOLERANCE * abs(slope):
        return elastic
    if elastic is not None:
        warn(
            f"{where}: <Elastic_Mod> {elastic:g} Pa replaced by the first slope of <SSData>, "
            f"{slope:g} Pa"
        )
    return slope
