"""The links' constitutive model against the formulas of elasticity: Poisson's ratio (volume
effects), stress–strain curves, yield and failure (specs/physics.md §1.3, §1.10, §1.11)."""

from __future__ import annotations

import math
from contextlib import nullcontext

import numpy as np
import pytest

from sim.advance import advance
from sim.control import Control
from sim.description import (
    FIX_X,
    FIX_Y,
    FIX_Z,
    BoundaryCondition,
    Environment,
    LoadProfile,
    Material,
    RobotDescription,
)
from sim.errors import DescriptionError, RobotFileError
from sim.kernels.links import LOAD_STRAIN, link_forces, link_tables
from sim.kernels.materials import material_stage, material_stage_parallel
from sim.model import build_model, recommended_time_step
from sim.state import broken_link_count, initial_state
from sim.threads import thread_policy, uses_parallel_kernel
from sim.voxcad import collected_warnings, dump_vxa, loads_vxa

A = 0.01  # m
E = 1e6  # Pa
RHO = 1000.0  # kg/m³
STRESS = 200.0  # Pa, as the Voxelyze measurement of specs/physics.md §3.2
NO_GRAVITY = Environment(gravity_g=0.0, floor_enabled=False, volume_effects_enabled=True)


def rest() -> Control:
    return Control(np.ones(0), np.ones(0), 0.0)


def face(shape: tuple[int, int, int], axis: int, index: int) -> np.ndarray:
    region = np.zeros(shape, dtype=bool)
    where: list[slice | int] = [slice(None)] * 3
    where[axis] = index
    region[tuple(where)] = True
    return region


def tensile_bar(
    material: Material,
    shape: tuple[int, int, int],
    stress_pa: float = STRESS,
    environment: Environment = NO_GRAVITY,
    held_sides: bool = False,
) -> RobotDescription:
    """A bar along x: its x = 0 face held in x only, `stress_pa` on the far face (no gravity)."""
    conditions = [
        BoundaryCondition(face(shape, 0, 0), FIX_X),
        BoundaryCondition(
            face(shape, 0, shape[0] - 1), 0, (stress_pa * shape[1] * shape[2] * A * A, 0, 0)
        ),
    ]
    if held_sides:  # the side faces held in their normal directions: no lateral strain
        for axis, bit in ((1, FIX_Y), (2, FIX_Z)):
            for index in (0, shape[axis] - 1):
                conditions.append(BoundaryCondition(face(shape, axis, index), bit))
    return RobotDescription(
        "bar",
        A,
        (material,),
        np.ones(shape, dtype=np.int64),
        boundary_conditions=tuple(conditions),
        environment=environment,
    )


def settled(description: RobotDescription, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Voxel centres (n, 3) and grid indices (n, 3) after `duration_s`."""
    model = build_model(description)
    state = initial_state(model)
    advance(model, state, rest(), duration_s)
    return state.voxel_position, model.voxel_grid_index


def strains(
    position: np.ndarray, grid: np.ndarray, shape: tuple[int, int, int]
) -> tuple[float, float, float]:
    """(axial, lateral y, lateral z) strain from the voxel centres: axial between the sections at
    a quarter and three quarters of the length, lateral across the middle section's outer rows."""
    n, ny, nz = shape
    lo, hi = n // 4, 3 * n // 4
    axial = (position[grid[:, 0] == hi, 0].mean() - position[grid[:, 0] == lo, 0].mean()) / (
        (hi - lo) * A
    ) - 1.0
    middle = grid[:, 0] == n // 2
    width_y = (
        position[middle & (grid[:, 1] == ny - 1), 1].mean()
        - position[middle & (grid[:, 1] == 0), 1].mean()
    )
    width_z = (
        position[middle & (grid[:, 2] == nz - 1), 2].mean()
        - position[middle & (grid[:, 2] == 0), 2].mean()
    )
    return axial, width_y / ((ny - 1) * A) - 1.0, width_z / ((nz - 1) * A) - 1.0


def damped(poisson_ratio: float = 0.0, **changes: float) -> Material:
    # Global damping critically damps the bar's slow axial mode, so it settles in a few periods.
    return Material(
        youngs_modulus_pa=E,
        density_kg_m3=RHO,
        poisson_ratio=poisson_ratio,
        bond_damping_ratio=1.0,
        global_damping_ratio=0.2,
        **changes,
    )


# --- Poisson's ratio ------------------------------------------------------------------------------


@pytest.mark.parametrize("nu", [0.2, 0.35])
def test_a_bar_in_tension_contracts_laterally_by_nu_times_its_strain(nu):
    shape = (20, 5, 5)
    position, grid = settled(tensile_bar(damped(nu), shape), 0.3)
    axial, lateral_y, lateral_z = strains(position, grid, shape)
    # Uniaxial stress: ε = σ/E. The voxel model's surface voxels make it a little stiffer (by
    # 3.5 % at ν = 0.35 in Voxelyze), and contract a little more than ν·ε.
    assert axial == pytest.approx(STRESS / E, rel=0.04)
    assert lateral_y == pytest.approx(lateral_z, rel=1e-9)  # the square section stays square
    assert -lateral_y / axial == pytest.approx(nu, rel=0.06)


def test_the_axial_strain_with_nu_matches_voxelyzes_measurement():
    # specs/physics.md §3.2: 20×5×5 bar, σ = 200 Pa, end face fixed in x only, ν = 0.35:
    # Voxelyze's axial strain 1.9324e-4.
    shape = (20, 5, 5)
    position, grid = settled(tensile_bar(damped(0.35), shape), 0.3)
    assert strains(position, grid, shape)[0] == pytest.approx(1.9324e-4, rel=0.005)


@pytest.mark.parametrize("nu", [0.0, 0.25, 0.35])
def test_a_laterally_held_block_is_stiffer_by_the_3d_hooke_law(nu):
    # With no lateral strain, σ = E(1−ν)/((1+ν)(1−2ν))·ε.
    shape = (6, 3, 3)
    position, grid = settled(tensile_bar(damped(nu), shape, held_sides=True), 0.15)
    axial, lateral_y, _ = strains(position, grid, shape)
    constrained = E * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu))
    assert axial == pytest.approx(STRESS / constrained, rel=1e-6)
    assert lateral_y == pytest.approx(0.0, abs=1e-12)


def test_without_volume_effects_a_poisson_ratio_changes_no_bit():
    shape = (6, 3, 2)
    off = Environment(gravity_g=1.0, floor_enabled=True)
    runs = []
    for nu in (0.0, 0.35):
        description = tensile_bar(damped(nu), shape, stress_pa=2e3, environment=off)
        with pytest.warns(UserWarning, match="simulated as 0") if nu else nullcontext():
            model = build_model(description)
        assert not model.material_stage_enabled
        state = initial_state(model)
        advance(model, state, rest(), 0.02)
        runs.append(state)
    for before, after in zip(*runs, strict=True):
        np.testing.assert_array_equal(before, after)


def test_volume_effects_stiffen_the_time_step_and_soften_torsion():
    nu = 0.35
    description = tensile_bar(damped(nu), (2, 1, 1))
    hat = E / ((1.0 + nu) * (1.0 - 2.0 * nu))
    # dt_rec = (a/2π)·√(ρ/Ê): 3.20e-5 s for 1 cm, 1 MPa, ν = 0.35 (specs/physics.md §1.6).
    assert recommended_time_step(description) == pytest.approx(
        A / (2 * math.pi) * math.sqrt(RHO / hat)
    )
    assert recommended_time_step(description) == pytest.approx(3.20e-5, rel=0.002)
    model = build_model(description)
    # k_t = GJ/L with G = E/(2(1+ν)), J = a⁴/6, L = a.
    assert model.link_torsion_stiffness[0] == pytest.approx(E / (2 * (1 + nu)) * A**3 / 6)


def test_a_free_bar_with_volume_effects_conserves_momentum():
    shape = (8, 3, 3)
    pull = STRESS * 9 * A * A
    conditions = (
        BoundaryCondition(face(shape, 0, 0), 0, (-pull, 0.0, 0.0)),
        BoundaryCondition(face(shape, 0, shape[0] - 1), 0, (pull, 0.0, 0.0)),
    )
    description = RobotDescription(
        "free bar",
        A,
        (damped(0.35),),
        np.ones(shape, dtype=np.int64),
        boundary_conditions=conditions,
        environment=NO_GRAVITY,
    )
    model = build_model(description)
    state = initial_state(model)
    advance(model, state, rest(), 0.05)
    momentum = state.voxel_linear_momentum.sum(axis=0)
    impulse_scale = pull * 0.05  # one end's impulse over the run
    assert np.all(np.abs(momentum) < 1e-12 * impulse_scale)
    axial, lateral, _ = strains(state.voxel_position, model.voxel_grid_index, shape)
    assert axial > 0 and lateral < 0  # it is stretched, and contracts


# --- stress–strain curves, yield -----------------------------------------------------------------


class PulledLink:
    """One link: voxel 0 fixed, voxel 1 pulled along x by a stress that changes in small steps
    (a slowly ramped load), each step settled (overdamped, so the strain never overshoots)."""

    def __init__(self, material: Material, pulled: Material | None = None) -> None:
        region = np.array([True, False]).reshape(2, 1, 1)
        materials = (material,) if pulled is None else (material, pulled)
        description = RobotDescription(
            "link",
            A,
            materials,
            np.array([1, len(materials)], dtype=np.int64).reshape(2, 1, 1),
            boundary_conditions=(BoundaryCondition(region, 0x3F),),
            environment=Environment(gravity_g=0.0, floor_enabled=False),
        )
        self.model = build_model(description)
        self.state = initial_state(self.model)

    def strain_at(self, stress_pa: float, settle_s: float = 0.3) -> float:
        force = np.zeros((2, 3))
        force[1, 0] = stress_pa * A * A
        advance(self.model._replace(voxel_external_force=force), self.state, rest(), settle_s)
        x = self.state.voxel_position
        return float((x[1, 0] - x[0, 0]) / A - 1.0)

    def ramp(self, stresses: np.ndarray) -> np.ndarray:
        return np.array([self.strain_at(s) for s in stresses])


def overdamped(**changes: object) -> Material:
    changes.setdefault("youngs_modulus_pa", E)
    return Material(
        density_kg_m3=RHO,
        bond_damping_ratio=1.0,
        # With the bond damping, just over critical on the elastic line: overdamped everywhere.
        global_damping_ratio=0.3,
        **changes,  # type: ignore[arg-type]
    )


YIELD_PA, PLASTIC_PA = 1e3, 2e5


def bilinear_strain(stress_pa: np.ndarray) -> np.ndarray:
    """The loading branch: ε = σ/E below yield, σ_y/E + (σ − σ_y)/E_p above."""
    return np.where(
        stress_pa <= YIELD_PA, stress_pa / E, YIELD_PA / E + (stress_pa - YIELD_PA) / PLASTIC_PA
    )


def test_a_bilinear_link_follows_its_curve_under_a_slowly_ramped_load():
    link = PulledLink(overdamped(yield_stress_pa=YIELD_PA, plastic_modulus_pa=PLASTIC_PA))
    stresses = np.linspace(0.0, 3e3, 31)[1:]
    np.testing.assert_allclose(link.ramp(stresses), bilinear_strain(stresses), rtol=1e-4)


def data_strain(stress_pa: np.ndarray, strains: tuple, stresses: tuple) -> np.ndarray:
    """The inverse of the piecewise-linear curve (rising), extrapolated along its last segment."""
    last = (stresses[-1] - stresses[-2]) / (strains[-1] - strains[-2])
    inside = np.interp(stress_pa, stresses, strains)
    return np.where(
        stress_pa <= stresses[-1], inside, strains[-1] + (stress_pa - stresses[-1]) / last
    )


def test_a_data_link_follows_the_piecewise_linear_curve_and_its_extrapolation():
    strains, stresses = (0.0, 0.002, 0.006, 0.01), (0.0, 2e3, 3e3, 3.2e3)
    link = PulledLink(overdamped(strain_data=strains, stress_data=stresses))
    ramp = np.linspace(0.0, 3.5e3, 36)[1:]  # past the last point (3.2 kPa)
    np.testing.assert_allclose(link.ramp(ramp), data_strain(ramp, strains, stresses), rtol=1e-4)


# --- the description and its VoxCAD tags --------------------------------------------------------

NONLINEAR = (
    Material(name="bilinear", yield_stress_pa=1e3, plastic_modulus_pa=2e5, failure_stress_pa=4e3),
    Material(
        name="data",
        youngs_modulus_pa=1e6,
        strain_data=(0.0, 0.002, 0.006),
        stress_data=(0.0, 2e3, 2.5e3),
        failure_strain=0.05,
    ),
    Material(name="brittle", failure_stress_pa=5e2),
    Material(name="linear"),
)


def test_the_material_models_are_voxcads():
    assert [m.material_model for m in NONLINEAR] == [2, 3, 1, 0]


def test_nonlinear_materials_survive_a_vxa_round_trip():
    robot = RobotDescription(
        "mixed", A, NONLINEAR, np.arange(1, 5, dtype=np.int64).reshape(4, 1, 1)
    )
    with collected_warnings():
        assert loads_vxa(dump_vxa(robot)).materials == NONLINEAR


def mechanical(tags: str) -> str:
    return (
        "<VXC Version='0.94'><Lattice><Lattice_Dim>0.01</Lattice_Dim></Lattice><Palette>"
        f"<Material><Name>m</Name><Mechanical><Density>1000</Density>{tags}</Mechanical>"
        "</Material></Palette><Structure Compression='ASCII_READABLE'><X_Voxels>1</X_Voxels>"
        "<Y_Voxels>1</Y_Voxels><Z_Voxels>1</Z_Voxels><Data><Layer>1</Layer></Data></Structure></VXC>"
    )


def read_material(tags: str) -> Material:
    with collected_warnings():
        return loads_vxa(mechanical(tags)).materials[0]


def test_voxcad_material_model_tags_are_read():
    bilinear = read_material(
        "<MatModel>2</MatModel><Elastic_Mod>1e6</Elastic_Mod><Plastic_Mod>5e5</Plastic_Mod>"
        "<Yield_Stress>1e3</Yield_Stress><Fail_Stress>1.5e4</Fail_Stress>"
    )
    assert (bilinear.yield_stress_pa, bilinear.plastic_modulus_pa) == (1e3, 5e5)
    assert bilinear.failure_stress_pa == 1.5e4 and bilinear.failure_strain is None
    data = read_material(
        "<MatModel>3</MatModel><FailModel>1</FailModel><Fail_Strain>0.2</Fail_Strain>"
        "<SSData><NumDataPts>3</NumDataPts><StrainData><Strain>0</Strain><Strain>0.01</Strain>"
        "<Strain>0.1</Strain></StrainData><StressData><Stress>0</Stress><Stress>1e4</Stress>"
        "<Stress>2e4</Stress></StressData></SSData>"
    )
    # VoxCAD's E of a data curve is its first slope.
    assert data.youngs_modulus_pa == pytest.approx(1e6)
    assert data.strain_data == (0.0, 0.01, 0.1) and data.stress_data == (0.0, 1e4, 2e4)
    assert data.failure_strain == 0.2 and data.failure_stress_pa is None
    # The linear model never fails, whatever the failure tags say.
    linear = read_material(
        "<MatModel>0</MatModel><Elastic_Mod>1e6</Elastic_Mod><Fail_Stress>1</Fail_Stress>"
    )
    assert not linear.has_failure


@pytest.mark.parametrize(
    ("tags", "message"),
    [
        ("<MatModel>5</MatModel><Elastic_Mod>1e6</Elastic_Mod>", r"<MatModel>: 5 is not 0"),
        (
            "<MatModel>2</MatModel><Elastic_Mod>1e6</Elastic_Mod><Yield_Stress>1</Yield_Stress>",
            "needs <Plastic_Mod>",
        ),
        ("<MatModel>1</MatModel><Elastic_Mod>1e6</Elastic_Mod>", "needs a <Fail_Stress> > 0"),
        ("<MatModel>3</MatModel>", "needs <SSData>"),
        (
            "<MatModel>3</MatModel><SSData><NumDataPts>3</NumDataPts><StrainData><Strain>0</Strain>"
            "<Strain>0.1</Strain></StrainData><StressData><Stress>0</Stress><Stress>1</Stress>"
            "</StressData></SSData>",
            "<NumDataPts> 3, but 2 <Strain>",
        ),
        (
            "<MatModel>3</MatModel><SSData><StrainData><Strain>0</Strain><Strain>0.1</Strain>"
            "<Strain>0.05</Strain></StrainData><StressData><Stress>0</Stress><Stress>1</Stress>"
            "<Stress>2</Stress></StressData></SSData>",
            "must increase strictly",
        ),
    ],
)
def test_a_bad_material_model_in_a_file_is_refused_naming_the_tag(tags, message):
    with pytest.raises(RobotFileError, match=message):
        read_material(tags)


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"yield_stress_pa": 1e3}, "needs both yield_stress_pa and plastic_modulus_pa"),
        ({"yield_stress_pa": 1e3, "plastic_modulus_pa": 1e6}, r"must be in \[0, youngs"),
        ({"strain_data": (0.0, 0.1), "stress_data": (0.0,)}, "strain_data has 2 points"),
        ({"strain_data": (0.01, 0.1), "stress_data": (0.0, 1e5)}, r"start at \(0, 0\)"),
        ({"strain_data": (0.0, 0.1, 0.1), "stress_data": (0.0, 1e5, 2e5)}, "increase strictly"),
        ({"strain_data": (0.0, 0.1), "stress_data": (0.0, 1e4)}, "first segment's slope 100000"),
        ({"strain_data": (0.0, 0.1), "stress_data": (0.0, -1e5)}, "first segment must rise"),
        ({"failure_stress_pa": 1.0, "failure_strain": 0.1}, "not both"),
        ({"failure_stress_pa": -1.0}, r"failure_stress_pa = -1 is outside \(0"),
        ({"failure_strain": math.inf}, "failure_strain = inf is not finite"),
    ],
)
def test_a_bad_stress_strain_description_is_refused_clearly(fields, message):
    with pytest.raises(DescriptionError, match=message):
        Material(name="m", **fields)


def test_a_link_of_two_materials_is_their_two_half_links_in_series():
    soft = 4e5
    link = PulledLink(
        overdamped(yield_stress_pa=YIELD_PA, plastic_modulus_pa=PLASTIC_PA),
        overdamped(youngs_modulus_pa=soft),
    )
    stresses = np.linspace(0.0, 3e3, 16)[1:]
    # At each stress the link strain is the mean of the two half-links' strains.
    expected = 0.5 * (bilinear_strain(stresses) + stresses / soft)
    np.testing.assert_allclose(link.ramp(stresses), expected, rtol=1e-4)


def test_a_yielded_link_unloads_parallel_to_the_elastic_line():
    link = PulledLink(overdamped(yield_stress_pa=YIELD_PA, plastic_modulus_pa=PLASTIC_PA))
    peak_pa = 3e3
    link.ramp(np.linspace(0.0, peak_pa, 31)[1:])
    peak_strain = float(bilinear_strain(np.array(peak_pa)))
    residual = peak_strain - peak_pa / E  # the plastic set: ε_max − σ_max/E
    unloading = np.linspace(peak_pa, 0.0, 7)[1:]
    np.testing.assert_allclose(link.ramp(unloading), residual + unloading / E, rtol=1e-4, atol=1e-9)
    assert link.strain_at(0.0) == pytest.approx(residual, rel=1e-4)
    assert link.state.link_max_strain[0] == pytest.approx(peak_strain, rel=1e-4)
    assert link.state.link_strain_offset[0] == pytest.approx(residual, rel=1e-4)
    # Reloading runs back up the elastic line to the old peak, then on along the curve.
    reloading = np.array([1.5e3, 3e3, 3.5e3])
    expected = np.array(
        [residual + 1.5e3 / E, peak_strain, float(bilinear_strain(np.array(3.5e3)))]
    )
    np.testing.assert_allclose(link.ramp(reloading), expected, rtol=1e-4)


def test_the_plastic_state_is_part_of_the_state():
    link = PulledLink(overdamped(yield_stress_pa=YIELD_PA, plastic_modulus_pa=PLASTIC_PA))
    link.ramp(np.array([1.5e3, 3e3]))
    copy = link.state.copy()
    assert copy.link_max_strain[0] > YIELD_PA / E and copy.link_strain_offset[0] > 0.0
    assert copy.link_max_strain is not link.state.link_max_strain
    fresh = initial_state(link.model)
    assert fresh.link_max_strain[0] == 0.0 and fresh.link_strain_offset[0] == 0.0


def test_chunks_and_threads_change_no_bit_of_a_yielding_run():
    material = Material(
        yield_stress_pa=YIELD_PA, plastic_modulus_pa=PLASTIC_PA, failure_stress_pa=4e3
    )
    shape = (6, 2, 2)
    description = tensile_bar(
        material,
        shape,
        stress_pa=3.5e3,
        environment=Environment(gravity_g=0.0, floor_enabled=False),
    )
    model = build_model(description)
    runs = []
    for chunk, parallel in ((None, False), (7, False), (None, True)):
        state = initial_state(model)
        # The parallel kernel itself, though the bar is below the policy's serial size.
        with thread_policy(serial_below_voxels=0, adaptive=False):
            assert uses_parallel_kernel(model.voxel_count, True)
            advance(model, state, rest(), 0.01, chunk=chunk, parallel=parallel)
        runs.append(state)
    assert runs[0].link_max_strain.max() > YIELD_PA / E  # it did yield
    for other in runs[1:]:
        for field, expected in zip(other, runs[0], strict=True):
            np.testing.assert_array_equal(field, expected)


# --- failure --------------------------------------------------------------------------------------

FAIL_PA = 2e3


def breaking_bar(
    weak: Material,
    weak_last: bool = False,
    pull: float = 2.0 * FAIL_PA * A * A,
    load_profile: LoadProfile | None = None,
) -> tuple[RobotDescription, float]:
    """A free line of 5 voxels pulled apart at its ends by ±`pull` N (default 2σ_f·a²; no
    gravity, no floor), as `load_profile` says (None: at once); voxel 0 (voxel 4 if
    `weak_last`) is of the `weak` material, so only the link 0–1 (3–4) can fail. Returns it and
    the pull (N)."""
    strong = Material(name="strong", youngs_modulus_pa=E, density_kg_m3=RHO)
    values = [2, 2, 2, 2, 1] if weak_last else [1, 2, 2, 2, 2]
    grid = np.array(values, dtype=np.int64).reshape(5, 1, 1)
    ends = [np.zeros((5, 1, 1), dtype=bool) for _ in range(2)]
    ends[0][0] = ends[1][4] = True
    conditions = (
        BoundaryCondition(ends[0], 0, (-pull, 0.0, 0.0), load_profile=load_profile),
        BoundaryCondition(ends[1], 0, (pull, 0.0, 0.0), load_profile=load_profile),
    )
    cells = np.array([0, 1, 1, 1, 1]).reshape(5, 1, 1)
    environment = Environment(gravity_g=0.0, floor_enabled=False)
    description = RobotDescription(
        "breaking", A, (weak, strong), grid, cells, None, conditions, environment
    )
    return description, pull


@pytest.mark.parametrize(
    "weak",
    [
        Material(name="weak", youngs_modulus_pa=E, density_kg_m3=RHO, failure_stress_pa=FAIL_PA),
        Material(name="weak", youngs_modulus_pa=E, density_kg_m3=RHO, failure_strain=FAIL_PA / E),
    ],
)
def test_a_bar_pulled_past_its_failure_limit_breaks_and_conserves_momentum(weak):
    description, pull = breaking_bar(weak)
    model = build_model(description)
    state = initial_state(model)
    control = Control(np.ones(2), np.ones(2), 0.0)
    interval = 0.002
    for _ in range(10):
        samples = advance(model, state, control, interval, sample_interval_s=interval / 4)
        momentum = state.voxel_linear_momentum.sum(axis=0)
        # The loads are ±pull: total momentum stays 0, to round-off, while the link breaks.
        assert np.all(np.abs(momentum) < 1e-12 * pull * state.time)
        assert np.all(np.isfinite(samples.cell_strain))  # cell 0 has no link left: reads 0
    assert broken_link_count(state) == 1
    assert state.link_broken[model.voxel_link[0, 1]]  # the weak voxel's +x link
    # Freed, voxel 0 feels the pull alone: its momentum changes by −pull·Δt exactly (no link).
    before = state.voxel_linear_momentum[0, 0]
    gap_before = state.voxel_position[1, 0] - state.voxel_position[0, 0]
    advance(model, state, control, interval)
    steps = round(interval / model.dt_s)
    assert state.voxel_linear_momentum[0, 0] - before == pytest.approx(
        -pull * steps * model.dt_s, rel=1e-9
    )
    assert state.voxel_position[1, 0] - state.voxel_position[0, 0] > gap_before + A  # it moves off
    assert samples.cell_strain[-1, 0] == 0.0
    # A broken link is no exploded one, however far apart its voxels fly (strain > 100).
    advance(model, state, control, 0.1)
    assert (state.voxel_position[1, 0] - state.voxel_position[0, 0]) / A > 101.0


def test_the_last_link_broken_is_no_divergence_however_far_its_ends_fly():
    """The link tables pad their columns with copies of the last link (sim.kernels.links): when
    that link breaks and its ends fly apart past the strain limit, the run goes on."""
    weak = Material(name="weak", youngs_modulus_pa=E, density_kg_m3=RHO, failure_stress_pa=FAIL_PA)
    description, _ = breaking_bar(weak, weak_last=True)
    model = build_model(description)
    state = initial_state(model)
    advance(model, state, Control(np.ones(2), np.ones(2), 0.0), 0.12)
    assert broken_link_count(state) == 1
    assert state.link_broken[model.link_count - 1]
    assert (state.voxel_position[4, 0] - state.voxel_position[3, 0]) / A > 101.0


RAMP_S = 0.02
"""The pull's ramp to full load: about 5 periods of the bar's axial mode (≈ 4 ms), slow enough
for a quasi-static stretch (the link's dynamic overshoot stays under 1 %)."""


@pytest.mark.parametrize(
    "limit",
    [{"failure_stress_pa": FAIL_PA}, {"failure_strain": FAIL_PA / E}],
    ids=["stress", "strain"],
)
@pytest.mark.parametrize(("fraction", "breaks"), [(0.95, False), (1.05, True)])
def test_a_link_holds_5_percent_below_its_failure_limit_and_breaks_5_percent_above(
    limit: dict[str, float], fraction: float, breaks: bool
) -> None:
    """A free bar pulled at its ends by ±F, ramped up over `RAMP_S`, stretches quasi-statically:
    every link carries F, at stress F/a² and strain F/(E·a²). The weak link's limit, σ_f or
    ε_f = σ_f/E, is reached at F = σ_f·a²: at 0.95 of that load it holds (and is stretched to
    0.95·ε_f), at 1.05 it breaks, and only once the load has passed the limit (the ramp reaches
    0.97·σ_f·a² at t = 0.97·RAMP_S/1.05, and nothing has broken then)."""
    weak = Material(name="weak", youngs_modulus_pa=E, density_kg_m3=RHO, **limit)
    ramp = LoadProfile(time_s=(0.0, RAMP_S), factor=(0.0, 1.0))
    pull = fraction * FAIL_PA * A * A
    description, _ = breaking_bar(weak, pull=pull, load_profile=ramp)
    model = build_model(description)
    state = initial_state(model)
    control = Control(np.ones(2), np.ones(2), 0.0)
    advance(model, state, control, 0.97 * RAMP_S / fraction)
    assert broken_link_count(state) == 0
    advance(model, state, control, 2 * RAMP_S - state.time)
    if breaks:
        assert broken_link_count(state) == 1
        assert state.link_broken[model.voxel_link[0, 1]]  # the weak voxel's +x link
    else:
        assert broken_link_count(state) == 0
        strain = np.diff(state.voxel_position[:, 0]) / A - 1.0  # every link's, at rest
        np.testing.assert_allclose(strain, pull / (E * A * A), rtol=1e-6)


def test_the_parallel_material_stage_gives_the_serial_stages_bits():
    """Poisson's ratio, a bilinear curve with yield and failure, some links already broken,
    mid-run strains: the material stage on all threads (a block of voxels, then of links, at a
    time) writes the same loads, voxel strains, plastic state and broken links, and counts the
    same, as the serial stage."""
    shape = (20, 6, 5)  # 600 voxels: several blocks of voxels and of links
    pull = STRESS * shape[1] * shape[2] * A * A
    material = damped(0.35, yield_stress_pa=0.5 * STRESS, plastic_modulus_pa=2e5)
    description = RobotDescription(
        "bar",
        A,
        (material,),
        np.ones(shape, dtype=np.int64),
        boundary_conditions=(
            BoundaryCondition(face(shape, 0, 0), 0, (-pull, 0.0, 0.0)),
            BoundaryCondition(face(shape, 0, shape[0] - 1), 0, (pull, 0.0, 0.0)),
        ),
        environment=NO_GRAVITY,
    )
    model = build_model(description)
    state = initial_state(model)
    advance(model, state, rest(), 0.02)
    state.link_broken[::97] = True
    # Links that break in this substep: limits just below their current strain.
    tables = link_tables(model)
    link_forces(model, state, tables)
    strain = tables.loads[LOAD_STRAIN, : model.link_count]
    limit = np.full(model.link_count, np.inf)
    limit[1::89] = 0.5 * strain[1::89] - 1e-9
    model = model._replace(link_failure_strain=limit)
    runs = []
    for stage in (material_stage, material_stage_parallel):
        copy, loads = state.copy(), tables.loads.copy()
        voxel_strain = np.zeros((model.voxel_count, 3))
        counts = stage(model, copy, tables._replace(loads=loads), voxel_strain)
        runs.append((counts, loads, voxel_strain, copy))
    (counts, loads, voxel_strain, after), (p_counts, p_loads, p_strain, p_after) = runs
    assert counts == p_counts and counts[1] >= 1  # some links broke in the stage
    np.testing.assert_array_equal(p_loads, loads)
    np.testing.assert_array_equal(p_strain, voxel_strain)
    for field, expected in zip(p_after, after, strict=True):
        np.testing.assert_array_equal(field, expected)
    assert after.link_max_strain.max() > 0.5 * STRESS / E  # it yields
