"""The environment of a VoxCAD document and its boundary conditions.

`Environment` from `<Simulator>` (DtFrac, SelfColEnabled) and `<Environment>` (gravity, floor,
thermal actuation); a `BoundaryCondition` per box `<FRegion>`. The rules are listed in
`sim.voxcad.reader`.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from sim.description import (
    BOUNDARY_RANGES,
    ENVIRONMENT_RANGES,
    FIX_ALL,
    MIN_TEMPERATURE_PERIOD_S,
    BoundaryCondition,
    Environment,
    LoadProfile,
)
from sim.errors import DescriptionError, RobotFileError
from sim.model import STANDARD_GRAVITY_M_S2
from sim.voxcad.format import (
    DEFAULT_DT_FRACTION,
    DEFAULT_GRAVITY_M_S2,
    DEFAULT_TEMPERATURE_BASE_C,
    DEFAULT_TEMPERATURE_PERIOD_S,
    GRAVITY_G_TAG,
    LOAD_PROFILE_TAG,
    TEMPERATURE_OFFSET_TAG,
    TEMPERATURE_START_PATH,
    box_region,
)
from sim.voxcad.values import (
    checked,
    find_element,
    find_elements,
    flag,
    integer,
    number,
    optional_number,
)

PRIMITIVE_NAMES = {1: "cylinder", 2: "sphere", 3: "mesh"}

MAX_REGIONS = 100
"""The most `<FRegion>` boxes a file may hold: each becomes a full-grid mask (VoxCAD files have a
handful)."""


def read_environment(simulator: ET.Element | None, environment: ET.Element | None) -> Environment:
    """Time step fraction, self-collision, gravity, floor, thermal actuation and volume effects."""
    dt_fraction = number(simulator, "Integration/DtFrac", DEFAULT_DT_FRACTION, "<Simulator>")
    self_collision = flag(simulator, "Collisions/SelfColEnabled", "<Simulator>")
    thermal = _read_thermal(find_element(environment, "Thermal"))
    start_s = checked(
        number(simulator, TEMPERATURE_START_PATH, 0.0, "<Simulator>"),
        ENVIRONMENT_RANGES["temperature_start_s"],
        "<Simulator> <StopCondition> <InitCmTime> (s)",
    )
    try:
        return Environment(
            gravity_g=_read_gravity(find_element(environment, "Gravity")),
            floor_enabled=flag(environment, "Gravity/FloorEnabled", "<Environment>"),
            dt_fraction=dt_fraction,
            volume_effects_enabled=flag(simulator, "Features/VolumeEffectsEnabled", "<Simulator>"),
            self_collision_enabled=self_collision,
            temperature_start_s=start_s,
            **thermal,
        )
    except DescriptionError as error:  # the other numbers are checked as they are read
        raise RobotFileError(f"<Simulator> <Integration> <DtFrac>: {error}") from error


def _read_gravity(gravity: ET.Element | None) -> float:
    where = "<Environment> <Gravity>"
    if not flag(gravity, "GravEnabled", where):
        return 0.0
    acceleration = number(gravity, "GravAcc", DEFAULT_GRAVITY_M_S2, where)
    if acceleration > 0.0:
        raise RobotFileError(
            f"{where} <GravAcc>: {acceleration:g} m/s² points up; VoxCAD gives gravity as a "
            "negative acceleration along z"
        )
    exact = optional_number(gravity, GRAVITY_G_TAG, where)
    # voxplore's own exact value, unless GravAcc was edited since voxplore wrote both.
    if exact is not None and -exact * STANDARD_GRAVITY_M_S2 == acceleration:
        gravity_g = exact
    else:
        gravity_g = -acceleration / STANDARD_GRAVITY_M_S2
    allowed = ENVIRONMENT_RANGES["gravity_g"]
    if not allowed.allows(gravity_g):
        raise RobotFileError(
            f"{where} <GravAcc>: {acceleration:g} m/s² is {gravity_g:g} g, outside {allowed}"
        )
    return gravity_g


def _read_thermal(thermal: ET.Element | None) -> dict[str, float]:
    """The `Environment` temperature fields of `<Thermal>`: VoxCAD's wave when `TempEnabled`
    and `VaryTempEnabled` (plus voxplore's constant `TempOffset`), its constant temperature
    TempBase + TempAmplitude when `TempEnabled` alone, else nothing."""
    where = "<Environment> <Thermal>"
    base_c = checked(
        number(thermal, "TempBase", DEFAULT_TEMPERATURE_BASE_C, where),
        ENVIRONMENT_RANGES["temperature_base_c"],
        f"{where} <TempBase> (°C)",
    )
    amplitude_c = optional_number(thermal, "TempAmplitude", where)
    amplitude_where = f"{where} <TempAmplitude> (°C)"
    if amplitude_c is None:
        legacy_c = optional_number(thermal, "TempAmp", where)
        amplitude_c = 0.0 if legacy_c is None else legacy_c - base_c
        amplitude_where = f"{where} <TempAmp> − <TempBase> (°C)"
    period_s = number(thermal, "TempPeriod", DEFAULT_TEMPERATURE_PERIOD_S, where)
    enabled = flag(thermal, "TempEnabled", where)
    if not enabled:
        return {"temperature_base_c": base_c}
    if not flag(thermal, "VaryTempEnabled", where):
        offset_c = checked(amplitude_c, ENVIRONMENT_RANGES["temperature_offset_c"], amplitude_where)
        return {"temperature_base_c": base_c, "temperature_offset_c": offset_c}
    checked(amplitude_c, ENVIRONMENT_RANGES["temperature_amplitude_c"], amplitude_where)
    checked(period_s, ENVIRONMENT_RANGES["temperature_period_s"], f"{where} <TempPeriod>")
    if 0.0 < period_s < MIN_TEMPERATURE_PERIOD_S:
        raise RobotFileError(
            f"{where} <TempPeriod>: {period_s:g} s is neither 0 (off) nor at least "
            f"{MIN_TEMPERATURE_PERIOD_S:g} s"
        )
    offset_c = checked(
        number(thermal, TEMPERATURE_OFFSET_TAG, 0.0, where),
        ENVIRONMENT_RANGES["temperature_offset_c"],
        f"{where} <{TEMPERATURE_OFFSET_TAG}> (°C)",
    )
    return {
        "temperature_amplitude_c": amplitude_c,
        "temperature_period_s": period_s,
        "temperature_base_c": base_c,
        "temperature_offset_c": offset_c,
    }


def read_boundary_conditions(
    environment: ET.Element | None, shape: tuple[int, int, int]
) -> tuple[BoundaryCondition, ...]:
    """One condition per `<FRegion>`, of `Boundary_Conditions`, then the older blocks; at most
    `MAX_REGIONS` of them."""
    blocks = ("Boundary_Conditions", "Fixed_Regions", "Forced_Regions")
    regions = {block: find_elements(environment, f"{block}/FRegion") for block in blocks}
    count = sum(len(found) for found in regions.values())
    if count > MAX_REGIONS:
        raise RobotFileError(
            f"<Environment>: {count} <FRegion> boundary conditions, over the limit of {MAX_REGIONS}"
        )
    return tuple(
        _read_region(region, shape, f"<{block}> <FRegion> {index}")
        for block in blocks
        for index, region in enumerate(regions[block], start=1)
    )


def _read_region(element: ET.Element, shape: tuple[int, int, int], where: str) -> BoundaryCondition:
    primitive = integer(element, "PrimType", 0, where)
    if primitive != 0:
        kind = PRIMITIVE_NAMES.get(primitive, "unknown")
        raise RobotFileError(
            f"{where}: PrimType {primitive} ({kind}) is not supported, only 0 (box)"
        )

    def vector(tags: tuple[str, str, str], field: str = "") -> tuple[float, float, float]:
        x, y, z = (number(element, tag, 0.0, where) for tag in tags)
        if field:
            for tag, value in zip(tags, (x, y, z), strict=True):
                checked(value, BOUNDARY_RANGES[field], f"{where} <{tag}>")
        return (x, y, z)

    corner = np.array(vector(("X", "Y", "Z")))
    size = np.array(vector(("dX", "dY", "dZ")))
    if element.find("DofFixed") is not None:
        fixed = integer(element, "DofFixed", 0, where)
    else:
        fixed = FIX_ALL if flag(element, "Fixed", where) else 0
    if not 0 <= fixed <= FIX_ALL:
        raise RobotFileError(f"{where} <DofFixed>: {fixed} is not a 6-bit mask (0..{FIX_ALL})")
    return BoundaryCondition(
        region=box_region(corner, size, shape),
        fixed_dof=fixed,
        force_n=vector(("ForceX", "ForceY", "ForceZ"), "force_n"),
        moment_nm=vector(("TorqueX", "TorqueY", "TorqueZ"), "moment_nm"),
        displacement_m=vector(("DisplaceX", "DisplaceY", "DisplaceZ"), "displacement_m"),
        rotation_rad=vector(("AngDisplaceX", "AngDisplaceY", "AngDisplaceZ"), "rotation_rad"),
        load_profile=_read_load_profile(element.find(LOAD_PROFILE_TAG), where),
    )


def _read_load_profile(element: ET.Element | None, where: str) -> LoadProfile | None:
    """voxplore's `<LoadProfile>` of a region (`sim.voxcad.format`), None when absent."""
    if element is None:
        return None
    where = f"{where} <{LOAD_PROFILE_TAG}>"
    points = element.findall("Point")
    for index, point in enumerate(points, start=1):
        for tag in ("Time", "Factor"):
            if point.find(tag) is None:
                raise RobotFileError(f"{where} <Point> {index}: no <{tag}>")
    try:
        return LoadProfile(
            time_s=tuple(number(p, "Time", 0.0, where) for p in points),
            factor=tuple(number(p, "Factor", 0.0, where) for p in points),
            sine_amplitude=number(element, "SineAmplitude", 0.0, where),
            sine_frequency_hz=number(element, "SineFrequency", 0.0, where),
            sine_phase_rad=number(element, "SinePhase", 0.0, where),
        )
    except DescriptionError as error:
        raise RobotFileError(f"{where}: {error}") from error
