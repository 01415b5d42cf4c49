"""What a voxel robot is: materials, a voxel grid, actuated cells and boundary conditions.

A `RobotDescription` is plain, editable data (it is what a VoxCAD file holds). It is built once
into an immutable `VoxelModel` (`sim.model.build_model`) that the kernels read.

Grid convention (VoxCAD's): voxel (i, j, k) of the grid sits with its centre at
(i·a, j·a, k·a) where a is `voxel_size_m`; the floor is the plane z = −a/2.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace
from itertools import pairwise
from typing import Any

import numpy as np

from sim.errors import DescriptionError

EMPTY = 0
"""Material id of an empty grid position (material ids are 1-based palette positions)."""

PASSIVE = -1
"""Cell id of a voxel that belongs to no actuated cell."""


@dataclass(frozen=True)
class Range:
    """The values a number of the description may take: finite, within [low, high] (or the
    open interval where `open_ends`), in `unit`. The limits keep every derived quantity of the
    model (masses, stiffnesses, the time step) finite and physically meaningful."""

    low: float
    high: float
    unit: str = ""
    open_ends: bool = False

    def __str__(self) -> str:
        left, right = ("(", ")") if self.open_ends else ("[", "]")
        unit = f" {self.unit}" if self.unit else ""
        return f"{left}{self.low:g}, {self.high:g}{right}{unit}"

    def allows(self, value: float) -> bool:
        """Whether `value` is finite and within the range."""
        if not np.isfinite(value):
            return False
        if self.open_ends:
            return bool(self.low < value < self.high)
        return bool(self.low <= value <= self.high)

    def problem(self, value: float) -> str | None:
        """None when the range allows `value`, else what is wrong with it."""
        if self.allows(value):
            return None
        if not np.isfinite(value):
            return f"{value!r} is not finite"
        return f"{value:g} is outside {self}"


MATERIAL_RANGES: dict[str, Range] = {
    # From VoxCAD's sample file (1 Pa) to diamond (1.2e12 Pa).
    "youngs_modulus_pa": Range(1.0, 1e13, "Pa"),
    # From the lightest aerogels (0.16 kg/m³) to evosoro's 1e6 kg/m³ time-step trick, with room.
    "density_kg_m3": Range(0.1, 1e7, "kg/m³"),
    "poisson_ratio": Range(-1.0, 0.5, open_ends=True),
    "cte_per_c": Range(-1.0, 1.0, "1/°C"),
    "static_friction": Range(0.0, 10.0),
    "kinetic_friction": Range(0.0, 10.0),
    "bond_damping_ratio": Range(0.0, 10.0),
    "global_damping_ratio": Range(0.0, 10.0),
    "collision_damping_ratio": Range(0.0, 10.0),
}
"""The range of each number of a `Material` (Poisson's ratio: the open interval of isotropic
solids; friction coefficients and damping ratios far beyond real ones, which stay below 2)."""

COLOUR_RANGE = Range(0.0, 1.0)
"""Each component of a material's colour."""

VOXEL_SIZE_RANGE = Range(1e-6, 10.0, "m")
"""The lattice pitch: from a micrometre to ten metres."""

ENVIRONMENT_RANGES: dict[str, Range] = {
    "gravity_g": Range(0.0, 100.0, "g"),
    "temperature_amplitude_c": Range(-1000.0, 1000.0, "°C"),
    "temperature_period_s": Range(0.0, 1e6, "s"),
    "temperature_base_c": Range(-1000.0, 1000.0, "°C"),
    "temperature_offset_c": Range(-1000.0, 1000.0, "°C"),
    "temperature_start_s": Range(0.0, 1e6, "s"),
}
"""The range of each number of an `Environment` (`dt_fraction`: (0, 10], checked on its own)."""

BOUNDARY_RANGES: dict[str, Range] = {
    "force_n": Range(-1e6, 1e6, "N"),
    "moment_nm": Range(-1e6, 1e6, "N·m"),
    "displacement_m": Range(-10.0, 10.0, "m"),
    "rotation_rad": Range(-2.0 * np.pi, 2.0 * np.pi, "rad"),
}
"""The range of each component of a `BoundaryCondition`'s loads and prescribed displacement
(a meganewton on a voxel robot, or ten metres, the largest lattice pitch, is far beyond use;
a rotation of more than a full turn means nothing more than its remainder)."""

MIN_TEMPERATURE_PERIOD_S = 1e-6
"""The shortest thermal period (s) other than 0 (off): shorter ones have no meaning at any time
step the simulator can take."""


# Fixed-degree-of-freedom bits, as in VoxCAD's `DofFixed`.
FIX_X, FIX_Y, FIX_Z = 0x01, 0x02, 0x04
FIX_RX, FIX_RY, FIX_RZ = 0x08, 0x10, 0x20
FIX_TRANSLATION = FIX_X | FIX_Y | FIX_Z
FIX_ROTATION = FIX_RX | FIX_RY | FIX_RZ
FIX_ALL = FIX_TRANSLATION | FIX_ROTATION


@dataclass(frozen=True)
class Material:
    """One material of the palette.

    Attributes:
        name: display name.
        youngs_modulus_pa: Young's modulus E (Pa).
        density_kg_m3: density ρ (kg/m³).
        poisson_ratio: ν (dimensionless); simulated only when the environment enables volume
            effects (`Environment.volume_effects_enabled`, as VoxCAD), else ν = 0.
        cte_per_c: coefficient of thermal expansion (1/°C); used by VoxCAD thermal actuation.
        static_friction: floor Coulomb coefficient μ_s.
        kinetic_friction: floor Coulomb coefficient μ_k.
        bond_damping_ratio: ζ of the links' relative motion.
        global_damping_ratio: ζ of the drag on absolute velocity.
        collision_damping_ratio: ζ of the normal velocity in floor and voxel–voxel contacts.
        colour_rgba: display colour, each component in [0, 1].
        yield_stress_pa, plastic_modulus_pa: a bilinear stress–strain curve (VoxCAD `MatModel`
            2): slope E up to the yield stress σ_y, then E_p (0 ≤ E_p < E); both or neither.
        strain_data, stress_data: a piecewise-linear stress–strain curve (VoxCAD `MatModel` 3),
            from (0, 0), strains strictly increasing, extrapolated past the last point along the
            last segment; E must be the first segment's slope. Empty for none.
        failure_stress_pa: axial stress (Pa) at which a link of this material breaks for good
            (VoxCAD `FailModel` 0); None for none.
        failure_strain: axial strain at which a link breaks (VoxCAD `FailModel` 1); None for none.
            At most one of the two.

    The curve sets the links' axial stress in tension and compression (compression and the first
    segment follow E); bending and torsion stay on E (specs/physics.md §1.3).
    """

    name: str = "material"
    youngs_modulus_pa: float = 1e6
    density_kg_m3: float = 1000.0
    poisson_ratio: float = 0.0
    cte_per_c: float = 0.0
    static_friction: float = 0.0
    kinetic_friction: float = 0.0
    bond_damping_ratio: float = 1.0
    global_damping_ratio: float = 0.0
    collision_damping_ratio: float = 0.0
    colour_rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 1.0)
    yield_stress_pa: float | None = None
    plastic_modulus_pa: float | None = None
    strain_data: tuple[float, ...] = ()
    stress_data: tuple[float, ...] = ()
    failure_stress_pa: float | None = None
    failure_strain: float | None = None

    def __post_init__(self) -> None:
        # Plain float tuples (a list would make the frozen material unhashable).
        for name in ("strain_data", "stress_data"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        for name, allowed in MATERIAL_RANGES.items():
            problem = allowed.problem(getattr(self, name))
            if problem is not None:
                raise DescriptionError(f"material {self.name!r}: {name} = {problem}")
        problem = stress_strain_problem(self)
        if problem is not None:
            raise DescriptionError(f"material {self.name!r}: {problem}")
        if len(self.colour_rgba) != 4:
            raise DescriptionError(f"material {self.name!r}: colour_rgba must have 4 components")
        for component in self.colour_rgba:
            problem = COLOUR_RANGE.problem(component)
            if problem is not None:
                raise DescriptionError(f"material {self.name!r}: colour_rgba component {problem}")

    @property
    def material_model(self) -> int:
        """VoxCAD's `MatModel`: 0 linear, 1 linear with failure, 2 bilinear, 3 data."""
        if self.strain_data:
            return 3
        if self.yield_stress_pa is not None:
            return 2
        return 1 if self.has_failure else 0

    @property
    def has_failure(self) -> bool:
        """Whether links of this material can break."""
        return self.failure_stress_pa is not None or self.failure_strain is not None

    def stress_strain_curve(self) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
        """The axial curve as (strains, stresses) from (0, 0), extrapolated past the last point
        along the last segment; None for a linear material."""
        if self.strain_data:
            return tuple(self.strain_data), tuple(self.stress_data)
        if self.yield_stress_pa is None or self.plastic_modulus_pa is None:
            return None
        yield_strain = self.yield_stress_pa / self.youngs_modulus_pa
        return (
            (0.0, yield_strain, yield_strain + 1.0),
            (0.0, self.yield_stress_pa, self.yield_stress_pa + self.plastic_modulus_pa),
        )


MAX_CURVE_POINTS = 256
"""The most points of a data stress–strain curve (VoxCAD's curves have a handful)."""

CURVE_STRESS_RANGE = Range(-1e13, 1e13, "Pa")
CURVE_STRAIN_RANGE = Range(0.0, 100.0)  # the link strain beyond which a state counts as exploded
FAILURE_STRESS_RANGE = Range(0.0, 1e13, "Pa", open_ends=True)
FAILURE_STRAIN_RANGE = Range(0.0, 100.0, open_ends=True)
# A data curve's E must be its first slope to this relative tolerance (a file rounds both).
MODULUS_TOLERANCE = 1e-9


def stress_strain_problem(material: Material) -> str | None:
    """What is wrong with the nonlinear and failure settings of `material`, or None."""
    for name, allowed in (
        ("failure_stress_pa", FAILURE_STRESS_RANGE),
        ("failure_strain", FAILURE_STRAIN_RANGE),
        ("yield_stress_pa", FAILURE_STRESS_RANGE),
    ):
        value = getattr(material, name)
        if value is not None and (problem := allowed.problem(value)) is not None:
            return f"{name} = {problem}"
    if material.failure_stress_pa is not None and material.failure_strain is not None:
        return "give failure_stress_pa or failure_strain, not both (VoxCAD's FailModel picks one)"
    bilinear = (material.yield_stress_pa, material.plastic_modulus_pa)
    if (bilinear[0] is None) != (bilinear[1] is None):
        return "a bilinear material needs both yield_stress_pa and plastic_modulus_pa"
    if bilinear[1] is not None:
        plastic = bilinear[1]
        if not (np.isfinite(plastic) and 0.0 <= plastic < material.youngs_modulus_pa):
            return (
                f"plastic_modulus_pa = {plastic!r} must be in [0, youngs_modulus_pa = "
                f"{material.youngs_modulus_pa:g}) Pa"
            )
    if material.strain_data or material.stress_data:
        if bilinear[0] is not None:
            return "give a bilinear curve (yield stress) or data points, not both"
        return _data_curve_problem(material)
    return None


def _data_curve_problem(material: Material) -> str | None:
    strains, stresses = material.strain_data, material.stress_data
    if len(strains) != len(stresses):
        return f"strain_data has {len(strains)} points, stress_data {len(stresses)}"
    if not 2 <= len(strains) <= MAX_CURVE_POINTS:
        return f"a stress–strain curve needs 2..{MAX_CURVE_POINTS} points, got {len(strains)}"
    for name, values, allowed in (
        ("strain_data", strains, CURVE_STRAIN_RANGE),
        ("stress_data", stresses, CURVE_STRESS_RANGE),
    ):
        for value in values:
            if (problem := allowed.problem(float(value))) is not None:
                return f"{name} value {problem}"
    if strains[0] != 0.0 or stresses[0] != 0.0:
        return f"the curve must start at (0, 0), not ({strains[0]:g}, {stresses[0]:g})"
    if any(b <= a for a, b in itertools.pairwise(strains)):
        return f"strain_data must increase strictly, got {list(strains)}"
    if stresses[1] <= 0.0:
        return f"the first segment must rise (stress {stresses[1]:g} Pa at strain {strains[1]:g})"
    slope = stresses[1] / strains[1]
    if abs(material.youngs_modulus_pa - slope) > MODULUS_TOLERANCE * slope:
        return (
            f"youngs_modulus_pa = {material.youngs_modulus_pa:g} must be the first segment's "
            f"slope {slope:g} Pa (the elastic modulus of a data curve)"
        )
    return None


LOAD_PROFILE_RANGES: dict[str, Range] = {
    "time_s": Range(0.0, 1e9, "s"),
    "factor": Range(-1e6, 1e6),
    "sine_amplitude": Range(-1e6, 1e6),
    "sine_frequency_hz": Range(0.0, 1e9, "Hz"),
    "sine_phase_rad": Range(-1e3, 1e3, "rad"),
}
"""The range of each number of a `LoadProfile`."""

MAX_LOAD_PROFILE_POINTS = 10_000
"""The most (time, factor) points of one load profile."""


@dataclass(frozen=True)
class LoadProfile:
    """How a boundary condition's force and moment change during a run (a voxplore extension;
    VoxCAD applies them constant). At simulated time t (s, from the run's start) the loads are
    scaled by

        factor(t) = table(t) + sine_amplitude · sin(2π · sine_frequency_hz · t + sine_phase_rad)

    where table(t) interpolates linearly between the points (time_s[k], factor[k]), holds the
    first factor before the first point and the last after the last, and is 0 without points.
    A ramp to the full load over T: points (0, 0), (T, 1); a pure sine: no points, amplitude 1.

    Attributes:
        time_s: strictly increasing times of the table's points (s).
        factor: the table's factor at each point.
        sine_amplitude: amplitude of the added sine (a factor).
        sine_frequency_hz: its frequency (Hz); 0 with amplitude a adds the constant a·sin(phase).
        sine_phase_rad: its phase at t = 0 (rad).
    """

    time_s: tuple[float, ...] = ()
    factor: tuple[float, ...] = ()
    sine_amplitude: float = 0.0
    sine_frequency_hz: float = 0.0
    sine_phase_rad: float = 0.0

    def __post_init__(self) -> None:
        if len(self.time_s) != len(self.factor):
            raise DescriptionError(
                f"load profile: {len(self.time_s)} times but {len(self.factor)} factors"
            )
        if len(self.time_s) > MAX_LOAD_PROFILE_POINTS:
            raise DescriptionError(
                f"load profile: {len(self.time_s)} points, over the limit of "
                f"{MAX_LOAD_PROFILE_POINTS}"
            )
        for name, allowed in LOAD_PROFILE_RANGES.items():
            values = getattr(self, name)
            for value in values if isinstance(values, tuple) else (values,):
                problem = allowed.problem(float(value))
                if problem is not None:
                    raise DescriptionError(f"load profile: {name} {problem}")
        if any(later <= earlier for earlier, later in pairwise(self.time_s)):
            raise DescriptionError(f"load profile: times must increase strictly, got {self.time_s}")


@dataclass(frozen=True)
class BoundaryCondition:
    """Fixed degrees of freedom and applied loads on a region of voxels.

    Attributes:
        region: boolean grid (nx, ny, nz) selecting the voxels.
        fixed_dof: bitmask of `FIX_*` flags; fixed DOFs hold their initial value plus the
            prescribed displacement / rotation.
        force_n: total force (N) spread evenly over the region's voxels.
        moment_nm: total moment (N·m) spread evenly over the region's voxels.
        displacement_m: prescribed displacement of the fixed translational DOFs (m).
        rotation_rad: prescribed rotation (a rotation vector, world axes, rad: VoxCAD's
            `AngDisplaceX/Y/Z`): the region's voxels start turned by it; with all three
            rotations fixed they are held there, a fixed rotation alone only stops the voxel
            turning about that world axis (docs/physics.md, "Boundary conditions").
        load_profile: how force and moment change with time; None = constant.
    """

    region: np.ndarray
    fixed_dof: int = 0
    force_n: tuple[float, float, float] = (0.0, 0.0, 0.0)
    moment_nm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    displacement_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    load_profile: LoadProfile | None = None

    def __post_init__(self) -> None:
        for name, allowed in BOUNDARY_RANGES.items():
            for component in getattr(self, name):
                problem = allowed.problem(float(component))
                if problem is not None:
                    raise DescriptionError(f"boundary condition: {name} component {problem}")


@dataclass(frozen=True)
class Environment:
    """The world around the robot and the integration settings.

    Attributes:
        gravity_g: gravity as a multiple of g = 9.80665 m/s², acting along −z (0 = off).
        floor_enabled: a floor plane at z = −a/2 with contact and friction.
        dt_fraction: time step as a fraction of the recommended (stability) step.
        temperature_amplitude_c: VoxCAD thermal actuation amplitude (°C, relative).
        temperature_period_s: VoxCAD thermal actuation period (s); 0 = no thermal actuation.
        volume_effects_enabled: simulate the materials' Poisson's ratios (VoxCAD's
            `VolumeEffectsEnabled`); off, every ν is simulated as 0.
        self_collision_enabled: surface voxels repel one another on contact (VoxCAD
            `SelfColEnabled`, specs/physics.md §1.8; `sim.kernels.collision`). Off by default.
        temperature_period_s: VoxCAD thermal actuation period (s); 0 = no temperature wave.
        temperature_base_c: VoxCAD's `TempBase` (°C), the temperature at which voxels have
            their rest size: the environment's temperature is T(t) = base + offset +
            amplitude·sin(2π(t/period + φ)) and a voxel's rest size a·(1 + CTE·(T − base)).
        temperature_offset_c: a constant part of T − base (°C): VoxCAD's constant temperature
            (`TempEnabled` without `VaryTempEnabled`, T = TempBase + TempAmplitude).
        temperature_start_s: time before which the thermal actuation is off (s; evosoro's
            `InitCmTime`).
    """

    gravity_g: float = 1.0
    floor_enabled: bool = True
    dt_fraction: float = 0.9
    temperature_amplitude_c: float = 0.0
    temperature_period_s: float = 0.0
    volume_effects_enabled: bool = False
    self_collision_enabled: bool = False
    temperature_base_c: float = 25.0  # VoxCAD's default TempBase
    temperature_offset_c: float = 0.0
    temperature_start_s: float = 0.0

    @property
    def temperature_wave(self) -> bool:
        """Whether the environment's temperature oscillates (a period and an amplitude)."""
        return self.temperature_period_s > 0.0 and self.temperature_amplitude_c != 0.0

    def __post_init__(self) -> None:
        if not (0.0 < self.dt_fraction <= 10.0 and np.isfinite(self.dt_fraction)):
            raise DescriptionError(f"dt_fraction = {self.dt_fraction!r} must be in (0, 10]")
        for name, allowed in ENVIRONMENT_RANGES.items():
            problem = allowed.problem(getattr(self, name))
            if problem is not None:
                raise DescriptionError(f"{name} = {problem}")
        if 0.0 < self.temperature_period_s < MIN_TEMPERATURE_PERIOD_S:
            raise DescriptionError(
                f"temperature_period_s = {self.temperature_period_s:g} is neither 0 (off) nor at "
                f"least {MIN_TEMPERATURE_PERIOD_S:g} s"
            )


@dataclass(frozen=True)
class RobotDescription:
    """A voxel robot.

    Attributes:
        name: robot name.
        voxel_size_m: lattice pitch a (m).
        materials: the palette; grid value m refers to `materials[m - 1]`.
        material_grid: int array (nx, ny, nz), 0 = empty, else a 1-based palette index.
        cell_grid: int array (nx, ny, nz), the actuated cell of each voxel, `PASSIVE` (-1) for none.
            Cells are numbered 0..n_cells-1; cell c is motor channel c.
        phase_offset_grid: float array (nx, ny, nz) of VoxCAD per-voxel phase offsets (cycles),
            or None.
        boundary_conditions: fixed DOFs and loads.
        environment: gravity, floor, time step settings.
        cell_names: optional display name per cell.
        temperature_amplitude_grid: float array (nx, ny, nz), each voxel's factor on the
            environment's temperature amplitude (evosoro's `TempAmpDamp` layer), or None (1).
    """

    name: str
    voxel_size_m: float
    materials: tuple[Material, ...]
    material_grid: np.ndarray
    cell_grid: np.ndarray | None = None
    phase_offset_grid: np.ndarray | None = None
    boundary_conditions: tuple[BoundaryCondition, ...] = ()
    environment: Environment = field(default_factory=Environment)
    cell_names: tuple[str, ...] = ()
    temperature_amplitude_grid: np.ndarray | None = None

    def __post_init__(self) -> None:
        grid = np.asarray(self.material_grid)
        if grid.ndim != 3 or grid.size == 0:
            raise DescriptionError(f"robot {self.name!r}: material_grid must be a 3-D array")
        if not np.issubdtype(grid.dtype, np.integer):
            raise DescriptionError(f"robot {self.name!r}: material_grid must hold integers")
        problem = VOXEL_SIZE_RANGE.problem(self.voxel_size_m)
        if problem is not None:
            raise DescriptionError(f"robot {self.name!r}: voxel_size_m = {problem}")
        if grid.min() < 0 or grid.max() > len(self.materials):
            raise DescriptionError(
                f"robot {self.name!r}: material ids must be in 0..{len(self.materials)}, "
                f"found {grid.min()}..{grid.max()} (is a palette material missing?)"
            )
        if not np.any(grid > 0):
            raise DescriptionError(f"robot {self.name!r} has no voxels")
        for name in ("cell_grid", "phase_offset_grid", "temperature_amplitude_grid"):
            other = getattr(self, name)
            if other is not None and np.shape(other) != grid.shape:
                raise DescriptionError(
                    f"robot {self.name!r}: {name} has shape {np.shape(other)}, "
                    f"material_grid has {grid.shape}"
                )
        cells = self.cells
        used = np.unique(cells[(grid > 0) & (cells >= 0)])
        if used.size and not np.array_equal(used, np.arange(used.size)):
            raise DescriptionError(
                f"robot {self.name!r}: cells must be numbered 0..n-1 without gaps, found {used}"
            )

    @property
    def cells(self) -> np.ndarray:
        """The cell grid, all `PASSIVE` when the robot has none."""
        if self.cell_grid is None:
            return np.full(np.shape(self.material_grid), PASSIVE, dtype=np.int64)
        return np.asarray(self.cell_grid)

    @property
    def voxel_count(self) -> int:
        """Number of occupied grid positions."""
        return int(np.count_nonzero(np.asarray(self.material_grid)))

    @property
    def cell_count(self) -> int:
        """Number of actuated cells (motor channels)."""
        cells = self.cells[np.asarray(self.material_grid) > 0]
        return int(cells.max() + 1) if cells.size and cells.max() >= 0 else 0

    def replace(self, **changes: Any) -> RobotDescription:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


def block(
    shape: tuple[int, int, int],
    material: Material | None = None,
    voxel_size_m: float = 0.01,
    name: str = "block",
    environment: Environment | None = None,
) -> RobotDescription:
    """A solid block of one material, without cells: the test and benchmark workhorse."""
    return RobotDescription(
        name=name,
        voxel_size_m=voxel_size_m,
        materials=(material or Material(),),
        material_grid=np.ones(shape, dtype=np.int64),
        environment=environment or Environment(),
    )
