"""VoxCAD file import and export (`sim.voxcad`), against the format's rules (specs/physics.md §2),
real VoxCAD / evosoro / voxcraft files decoded independently here, and write → read round trips."""

from __future__ import annotations

import base64
import warnings
import xml.etree.ElementTree as ET
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from sim.advance import advance
from sim.description import (
    FIX_ALL,
    FIX_Z,
    PASSIVE,
    BoundaryCondition,
    Environment,
    LoadProfile,
    Material,
    RobotDescription,
)
from sim.errors import RobotFileError
from sim.model import build_model
from sim.scenes import benchmark_block
from sim.state import initial_state
from sim.voxcad import (
    VoxcadWarning,
    collected_warnings,
    dump_vxa,
    dump_vxc,
    load_robot_file,
    loads_vxa,
    save_robot_file,
    thermal_control,
    write_vxa,
)
from tests.conftest import REFERENCE_VXA_FILES

G = 9.80665

REFERENCE_FILES = REFERENCE_VXA_FILES
# 1 mm voxels at E up to 50 MPa: 10⁵ time steps for 2 s.
SLOW_FILES = {"evosoro_Example_1.vxa", "evosoro_Example_stickyFloorBC.vxa"}


# --- independent truth: a few lines that decode a file without sim.voxcad -------------------------


def true_layers(path: Path) -> list[bytes]:
    """Each layer's raw material bytes, decoded here from the rules of the format."""
    structure = ET.parse(path).getroot().find("VXC/Structure")
    encoding = structure.get("Compression")
    texts = [layer.text.strip() for layer in structure.findall("Data/Layer")]
    if encoding == "ASCII_READABLE":
        return [bytes(ord(c) - 48 for c in text) for text in texts]
    assert encoding == "ZLIB"
    return [zlib.decompress(base64.b64decode(text)) for text in texts]


def true_palette(path: Path) -> list[tuple[str, float, float]]:
    """(name, Elastic_Mod, Density) of each palette material, in order."""
    palette = ET.parse(path).getroot().findall("VXC/Palette/Material")
    return [
        (
            m.findtext("Name"),
            float(m.findtext("Mechanical/Elastic_Mod")),
            float(m.findtext("Mechanical/Density")),
        )
        for m in palette
    ]


# --- small documents built in the tests -----------------------------------------------------------


def material_xml(name: str = "soft", extra: str = "", mechanical: str | None = None) -> str:
    if mechanical is None:
        mechanical = "<Elastic_Mod>1e6</Elastic_Mod><Density>1000</Density>"
    return (
        f"<Material ID='9'><MatType>0</MatType><Name>{name}</Name>"
        f"<Mechanical>{mechanical}{extra}</Mechanical></Material>"
    )


def vxa(
    layers: list[str],
    shape: tuple[int, int, int],
    *,
    materials: str | None = None,
    compression: str = "ASCII_READABLE",
    structure_extra: str = "",
    simulator: str = "",
    environment: str = "",
    lattice: str = "<Lattice_Dim>0.01</Lattice_Dim>",
) -> str:
    nx, ny, nz = shape
    layer_xml = "".join(f"<Layer><![CDATA[{layer}]]></Layer>" for layer in layers)
    return (
        f"<?xml version='1.0' encoding='ISO-8859-1'?><VXA Version='1.1'>"
        f"<Simulator>{simulator}</Simulator><Environment>{environment}</Environment>"
        f"<VXC Version='0.94'><Lattice>{lattice}</Lattice>"
        f"<Palette>{materials if materials is not None else material_xml()}</Palette>"
        f"<Structure Compression='{compression}'><X_Voxels>{nx}</X_Voxels>"
        f"<Y_Voxels>{ny}</Y_Voxels><Z_Voxels>{nz}</Z_Voxels><Data>{layer_xml}</Data>"
        f"{structure_extra}</Structure></VXC></VXA>"
    )


def quiet_load(text: str | bytes) -> RobotDescription:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", VoxcadWarning)
        return loads_vxa(text)


def assert_same_robot(a: RobotDescription, b: RobotDescription) -> None:
    assert a.voxel_size_m == b.voxel_size_m
    assert a.materials == b.materials
    assert a.environment == b.environment
    assert a.cell_names == b.cell_names
    np.testing.assert_array_equal(a.material_grid, b.material_grid)
    for field in ("cell_grid", "phase_offset_grid", "temperature_amplitude_grid"):
        mine, theirs = getattr(a, field), getattr(b, field)
        assert (mine is None) == (theirs is None), field
        if mine is not None:
            np.testing.assert_array_equal(mine, theirs)
    assert len(a.boundary_conditions) == len(b.boundary_conditions)
    for mine, theirs in zip(a.boundary_conditions, b.boundary_conditions, strict=True):
        np.testing.assert_array_equal(mine.region, theirs.region)
        assert mine.fixed_dof == theirs.fixed_dof
        assert tuple(map(float, mine.force_n)) == theirs.force_n
        assert tuple(map(float, mine.moment_nm)) == theirs.moment_nm
        assert tuple(map(float, mine.displacement_m)) == theirs.displacement_m
        assert tuple(map(float, mine.rotation_rad)) == theirs.rotation_rad
        assert mine.load_profile == theirs.load_profile


# --- the reference files --------------------------------------------------------------------------


@pytest.mark.parametrize("file_name", REFERENCE_FILES)
def test_reference_file_loads_with_its_true_voxels_and_materials(reference_dir, file_name):
    path = reference_dir / "vxa" / file_name
    layers = true_layers(path)
    robot = quiet_load(path.read_bytes())
    assert robot.voxel_count == sum(sum(1 for b in layer if b) for layer in layers)
    palette = true_palette(path)
    assert [(m.name, m.youngs_modulus_pa, m.density_kg_m3) for m in robot.materials] == palette
    nx = robot.material_grid.shape[0]
    for z, layer in enumerate(layers):
        for position, value in enumerate(layer):
            assert robot.material_grid[position % nx, position // nx, z] == value


def test_voxcad_sample_is_a_solid_ten_by_five_by_five_bar(reference_dir):
    """Its ZLIB layer `eJxjZCQVAAAFLQAz` inflates to 50 bytes of value 1 (specs §2)."""
    robot = load_robot_file(reference_dir / "vxa" / "voxcad_SampleSimulation.vxa")
    assert robot.material_grid.shape == (10, 5, 5)
    assert robot.voxel_count == 250
    assert robot.name == "voxcad_SampleSimulation"


@pytest.mark.parametrize(
    "file_name",
    [pytest.param(f, marks=pytest.mark.slow) if f in SLOW_FILES else f for f in REFERENCE_FILES],
)
def test_reference_file_simulates_two_seconds_of_its_own_actuation(reference_dir, file_name):
    robot = quiet_load((reference_dir / "vxa" / file_name).read_bytes())
    model = build_model(robot)
    state = initial_state(model)
    advance(model, state, thermal_control(robot), 2.0)  # raises SimulationDiverged
    a = robot.voxel_size_m
    assert np.all(np.isfinite(state.voxel_position))
    if robot.environment.floor_enabled:
        # A resting voxel sinks m·g/(2Ea), far less than a voxel into the floor at z = −a/2.
        assert state.voxel_position[:, 2].min() > -a
    assert np.abs(state.voxel_position).max() < 100 * a * max(robot.material_grid.shape)


def test_evosoro_file_replays_its_thermal_wave(reference_dir):
    robot = quiet_load((reference_dir / "vxa" / "evosoro_Example_1.vxa").read_bytes())
    # TempAmp 39 − TempBase 25 = 14 °C, TempPeriod 0.025 s, both switches on.
    assert robot.environment.temperature_amplitude_c == 14.0
    assert robot.environment.temperature_period_s == 0.025
    control = thermal_control(robot)
    assert control.temperature_from_model
    np.testing.assert_array_equal(control.cell_scale_start, np.ones(robot.cell_count))
    model = build_model(robot)
    np.testing.assert_array_equal(model.voxel_temperature_amplitude_c, 14.0)
    np.testing.assert_array_equal(model.voxel_temperature_period_s, 0.025)


# --- the format's rules ---------------------------------------------------------------------------


def test_palette_index_is_the_position_not_the_id_attribute():
    materials = material_xml("first").replace("ID='9'", "ID='7'") + material_xml("second").replace(
        "ID='9'", "ID='1'"
    )
    robot = quiet_load(vxa(["12"], (2, 1, 1), materials=materials))
    assert [m.name for m in robot.materials] == ["first", "second"]
    assert robot.material_grid[:, 0, 0].tolist() == [1, 2]


def test_layers_are_bottom_first_with_x_fastest():
    materials = "".join(material_xml(f"m{i}") for i in range(12))
    robot = quiet_load(vxa(["123456", "789:;<"], (3, 2, 2), materials=materials))
    for x, y, z in np.ndindex(3, 2, 2):
        assert robot.material_grid[x, y, z] == 1 + x + 3 * y + 6 * z


def qt_compress(data: bytes) -> bytes:
    return len(data).to_bytes(4, "big") + zlib.compress(data)


@pytest.mark.parametrize(
    ("compression", "encode"),
    [
        ("ASCII_READABLE", lambda data: "".join(chr(48 + b) for b in data)),
        ("BASE64", lambda data: base64.b64encode(data).decode()),
        ("ZLIB", lambda data: base64.b64encode(zlib.compress(data)).decode()),
        ("QT_ZLIB", lambda data: base64.b64encode(qt_compress(data)).decode()),
    ],
)
def test_every_layer_encoding_decodes_to_the_same_grid(compression, encode):
    layers = [bytes([0, 1, 2, 1, 0, 2]), bytes([2, 2, 0, 0, 1, 1])]
    materials = material_xml("a") + material_xml("b")
    robot = quiet_load(
        vxa(
            [encode(layer) for layer in layers],
            (3, 2, 2),
            materials=materials,
            compression=compression,
        )
    )
    for z, layer in enumerate(layers):
        for position, value in enumerate(layer):
            assert robot.material_grid[position % 3, position // 3, z] == value


def test_raw_data_and_legacy_vxc_0_92_hold_raw_character_codes():
    """Raw characters are material indices as they stand (no '0' offset): 'A' is material 65."""
    materials = "".join(material_xml(f"m{i}") for i in range(66))
    raw = quiet_load(vxa(["A@", "@A"], (2, 1, 2), materials=materials, compression="RAW_DATA"))
    assert raw.material_grid[:, 0, :].tolist() == [[65, 64], [64, 65]]
    legacy = (
        "<VXC Version='0.92'><Palette>" + materials + "</Palette><Structure>"
        "<X_Voxels>2</X_Voxels><Y_Voxels>1</Y_Voxels><Z_Voxels>2</Z_Voxels>"
        "<Data>A@\n@A\n</Data></Structure></VXC>"
    )
    assert quiet_load(legacy).material_grid[:, 0, :].tolist() == [[65, 64], [64, 65]]


def test_phase_offset_layer_is_read_at_every_position():
    layers = (
        "<PhaseOffset><Layer>0.1, 0.2, 0.3, 0.4,</Layer>"  # a trailing comma is allowed
        "<Layer>0.5,0.6,0.7,0.8</Layer></PhaseOffset>"
    )
    robot = quiet_load(vxa(["1111", "1111"], (2, 2, 2), structure_extra=layers))
    assert robot.phase_offset_grid[1, 0, 0] == 0.2  # position x + nx·y = 1
    assert robot.phase_offset_grid[0, 1, 1] == 0.7  # layer 2, position 2


def test_material_temperature_phase_adds_to_the_phase_offset_in_cycles():
    materials = material_xml("a", "<MaterialTempPhase>3.141592653589793</MaterialTempPhase>")
    materials += material_xml("b")
    robot = quiet_load(vxa(["12"], (2, 1, 1), materials=materials))
    assert robot.phase_offset_grid[:, 0, 0].tolist() == [0.5, 0.0]  # π rad = half a cycle


def test_material_numbers_and_global_damping_are_read():
    mechanical = (
        "<Elastic_Mod>5e+006</Elastic_Mod><Density>1200</Density><CTE>-0.01</CTE>"
        "<uStatic>1</uStatic><uDynamic>0.5</uDynamic>"
    )
    materials = material_xml("muscle", mechanical=mechanical).replace(
        "<Mechanical>",
        "<Display><Red>1</Red><Green>0.2</Green><Blue>0</Blue></Display><Mechanical>",
    )
    damping = (
        "<Damping><BondDampingZ>0.9</BondDampingZ><ColDampingZ>0.8</ColDampingZ>"
        "<SlowDampingZ>0.01</SlowDampingZ></Damping>"
    )
    (material,) = quiet_load(
        vxa(["1"], (1, 1, 1), materials=materials, simulator=damping)
    ).materials
    assert material == Material(
        name="muscle",
        youngs_modulus_pa=5e6,
        density_kg_m3=1200.0,
        cte_per_c=-0.01,
        static_friction=1.0,
        kinetic_friction=0.5,
        bond_damping_ratio=0.9,
        collision_damping_ratio=0.8,
        global_damping_ratio=0.01,
        colour_rgba=(1.0, 0.2, 0.0, 1.0),  # Alpha absent: 1
    )


def test_per_material_damping_tags_override_the_global_block():
    materials = material_xml("own", "<SlowDampingZ>0.5</SlowDampingZ>") + material_xml("global")
    damping = "<Damping><SlowDampingZ>0.01</SlowDampingZ></Damping>"
    robot = quiet_load(vxa(["12"], (2, 1, 1), materials=materials, simulator=damping))
    assert [m.global_damping_ratio for m in robot.materials] == [0.5, 0.01]


def test_gravity_floor_and_time_step_fraction_are_read():
    environment = (
        "<Gravity><GravEnabled>1</GravEnabled><GravAcc>-27.468</GravAcc>"
        "<FloorEnabled>1</FloorEnabled></Gravity>"
    )
    simulator = "<Integration><DtFrac>0.7</DtFrac></Integration>"
    env = quiet_load(
        vxa(["1"], (1, 1, 1), environment=environment, simulator=simulator)
    ).environment
    assert env.gravity_g == pytest.approx(27.468 / G, rel=1e-15)
    assert env.floor_enabled
    assert env.dt_fraction == 0.7
    off = environment.replace("<GravEnabled>1", "<GravEnabled>0")
    assert quiet_load(vxa(["1"], (1, 1, 1), environment=off)).environment.gravity_g == 0.0


@pytest.mark.parametrize(
    ("thermal", "amplitude_c", "period_s"),
    [
        ("<TempAmp>39</TempAmp><TempBase>25</TempBase>", 14.0, 0.2),  # legacy: TempAmp − TempBase
        ("<TempAmplitude>14</TempAmplitude><TempAmp>99</TempAmp>", 14.0, 0.2),
        ("<TempAmp>39</TempAmp>", 14.0, 0.2),  # TempBase absent: 25
    ],
)
def test_thermal_actuation_amplitude_and_period(thermal, amplitude_c, period_s):
    environment = (
        f"<Thermal><TempEnabled>1</TempEnabled><VaryTempEnabled>1</VaryTempEnabled>{thermal}"
        "<TempPeriod>0.2</TempPeriod></Thermal>"
    )
    env = quiet_load(vxa(["1"], (1, 1, 1), environment=environment)).environment
    assert (env.temperature_amplitude_c, env.temperature_period_s) == (amplitude_c, period_s)


def test_disabled_thermal_actuation_reads_as_off():
    environment = (
        "<Thermal><TempEnabled>0</TempEnabled><TempAmp>25</TempAmp>"
        "<VaryTempEnabled>1</VaryTempEnabled></Thermal>"
    )
    env = quiet_load(vxa(["1"], (1, 1, 1), environment=environment)).environment
    assert (env.temperature_amplitude_c, env.temperature_period_s) == (0.0, 0.0)


def test_constant_temperature_is_tempbase_plus_tempamplitude():
    """VoxCAD's TempEnabled without VaryTempEnabled: T = TempBase + TempAmplitude, held."""
    environment = (
        "<Thermal><TempEnabled>1</TempEnabled><TempAmplitude>5</TempAmplitude>"
        "<TempBase>20</TempBase><TempPeriod>0.5</TempPeriod></Thermal>"
    )
    env = quiet_load(vxa(["1"], (1, 1, 1), environment=environment)).environment
    assert (env.temperature_offset_c, env.temperature_base_c) == (5.0, 20.0)
    assert not env.temperature_wave
    legacy = environment.replace("<TempAmplitude>5</TempAmplitude>", "<TempAmp>27</TempAmp>")
    assert quiet_load(vxa(["1"], (1, 1, 1), environment=legacy)).environment == env.__class__(
        **{**env.__dict__, "temperature_offset_c": 7.0}
    )


def test_absent_tags_take_the_documented_defaults(reference_dir):
    """voxcraft's demo has no Integration, Damping, Environment or lattice adjustments."""
    with pytest.warns(VoxcadWarning, match="default global damping"):
        robot = loads_vxa((reference_dir / "vxa" / "voxcraft_base.vxa").read_bytes())
    (material,) = robot.materials
    assert (material.bond_damping_ratio, material.collision_damping_ratio) == (0.1, 1.0)
    assert material.global_damping_ratio == 1.0
    assert robot.environment == Environment(
        gravity_g=0.0, floor_enabled=False, dt_fraction=0.9, temperature_amplitude_c=0.0
    )
    assert robot.voxel_size_m == 0.01
    bare = quiet_load(vxa(["1"], (1, 1, 1), lattice=""))
    assert bare.voxel_size_m == 0.001


# --- quirks reported as warnings ------------------------------------------------------------------


def test_poisson_ratio_without_volume_effects_is_kept_but_not_simulated():
    materials = material_xml("rubber", "<Poissons_Ratio>0.35</Poissons_Ratio>")
    with pytest.warns(VoxcadWarning, match="simulated as 0.*VolumeEffectsEnabled"):
        robot = loads_vxa(vxa(["1"], (1, 1, 1), materials=materials))
    assert robot.materials[0].poisson_ratio == 0.35
    assert not robot.environment.volume_effects_enabled


def test_poisson_ratio_with_volume_effects_is_kept_and_simulated():
    materials = material_xml("rubber", "<Poissons_Ratio>0.35</Poissons_Ratio>")
    simulator = "<Features><VolumeEffectsEnabled>1</VolumeEffectsEnabled></Features>"
    with collected_warnings() as found:
        robot = loads_vxa(vxa(["1"], (1, 1, 1), materials=materials, simulator=simulator))
    assert not [w for w in found if "Poisson" in w]
    assert robot.materials[0].poisson_ratio == 0.35
    assert robot.environment.volume_effects_enabled


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"mechanical": "<Elastic_Mod>1e7</Elastic_Mod><Density>1e+006</Density>"}, "evosoro"),
        (
            {
                "simulator": "<EquilibriumMode><EquilibriumModeEnabled>1</EquilibriumModeEnabled>"
                "</EquilibriumMode>"
            },
            "equilibrium mode",
        ),
        (
            {"lattice": "<Lattice_Dim>0.01</Lattice_Dim><X_Line_Offset>0.5</X_Line_Offset>"},
            "non-cubic",
        ),
        ({"extra": "<Stiffness><Layer>5e6</Layer></Stiffness>"}, "<Stiffness>"),
        ({"mat_type": 3}, "MatType 3"),
    ],
)
def test_unsupported_features_and_quirks_are_reported(change, message):
    material = material_xml(mechanical=change.get("mechanical"))
    if "mat_type" in change:
        material = material.replace(
            "<MatType>0</MatType>", f"<MatType>{change['mat_type']}</MatType>"
        )
    document = vxa(
        ["1"],
        (1, 1, 1),
        materials=material,
        simulator=change.get("simulator", ""),
        environment=change.get("environment", ""),
        structure_extra=change.get("extra", ""),
        lattice=change.get("lattice", "<Lattice_Dim>0.01</Lattice_Dim>"),
    )
    with pytest.warns(VoxcadWarning, match=message):
        loads_vxa(document)


# --- boundary conditions --------------------------------------------------------------------------


def test_sample_simulation_clamps_both_ends_of_the_bar(reference_dir):
    robot = quiet_load((reference_dir / "vxa" / "voxcad_SampleSimulation.vxa").read_bytes())
    near, far = robot.boundary_conditions
    # X 0..0.01 and 0.99..1 of a 10-voxel workspace touch only the first and the last column.
    expected_near = np.zeros((10, 5, 5), dtype=bool)
    expected_near[0] = True
    np.testing.assert_array_equal(near.region, expected_near)
    np.testing.assert_array_equal(far.region, expected_near[::-1])
    assert near.fixed_dof == far.fixed_dof == FIX_ALL  # legacy <Fixed>1</Fixed>
    assert far.displacement_m == (2e-5, 0.0, 0.0)
    assert far.force_n == (1.0, 0.0, 0.0)


def test_sticky_floor_fixes_the_bottom_layer(reference_dir):
    robot = quiet_load((reference_dir / "vxa" / "evosoro_Example_stickyFloorBC.vxa").read_bytes())
    (floor,) = robot.boundary_conditions
    assert floor.fixed_dof == 63
    assert floor.region[:, :, 0].all() and not floor.region[:, :, 1:].any()


def test_region_force_and_torque_are_read():
    region = (
        "<Boundary_Conditions><NumBCs>1</NumBCs><FRegion><PrimType>0</PrimType>"
        "<X>0.5</X><Y>0</Y><Z>0</Z><dX>0.5</dX><dY>1</dY><dZ>1</dZ><DofFixed>4</DofFixed>"
        "<ForceZ>-2</ForceZ><TorqueX>0.5</TorqueX></FRegion></Boundary_Conditions>"
    )
    robot = quiet_load(vxa(["1111"], (4, 1, 1), environment=region))
    (condition,) = robot.boundary_conditions
    assert condition.region[:, 0, 0].tolist() == [False, False, True, True]
    assert condition.fixed_dof == FIX_Z
    assert condition.force_n == (0.0, 0.0, -2.0)
    assert condition.moment_nm == (0.5, 0.0, 0.0)


def test_region_load_profile_is_voxplores_extension_that_voxcad_reads_as_a_constant_load():
    ramp = LoadProfile(
        time_s=(0.0, 0.5, 2.0),
        factor=(0.0, 1.0, -0.25),
        sine_amplitude=0.5,
        sine_frequency_hz=3.0,
        sine_phase_rad=-1.25,
    )
    robot = benchmark_block((3, 1, 1))
    region = np.zeros((3, 1, 1), dtype=bool)
    region[2] = True
    robot = robot.replace(
        boundary_conditions=(
            BoundaryCondition(region, force_n=(0.0, 0.0, -2.0), load_profile=ramp),
        )
    )
    text = dump_vxa(robot)
    (condition,) = quiet_load(text).boundary_conditions
    assert condition.load_profile == ramp
    assert condition.force_n == (0.0, 0.0, -2.0)
    # VoxCAD's reader takes the region's ForceZ (the constant load) and skips the unknown tag.
    element = ET.fromstring(text).find("Environment/Boundary_Conditions/FRegion")
    assert float(element.findtext("ForceZ")) == -2.0
    points = element.findall("LoadProfile/Point")
    assert [(float(p.findtext("Time")), float(p.findtext("Factor"))) for p in points] == [
        (0.0, 0.0),
        (0.5, 1.0),
        (2.0, -0.25),
    ]
    assert float(element.findtext("LoadProfile/SineFrequency")) == 3.0


@pytest.mark.parametrize(
    ("profile", "message"),
    [
        ("<Point><Time>0</Time></Point>", "no <Factor>"),
        (
            "<Point><Time>1</Time><Factor>0</Factor></Point>"
            "<Point><Time>0</Time><Factor>1</Factor></Point>",
            "increase strictly",
        ),
        ("<SineFrequency>-1</SineFrequency>", "sine_frequency_hz"),
    ],
)
def test_a_bad_load_profile_names_its_element(profile, message):
    region = (
        "<Boundary_Conditions><NumBCs>1</NumBCs><FRegion><PrimType>0</PrimType>"
        "<X>0</X><Y>0</Y><Z>0</Z><dX>1</dX><dY>1</dY><dZ>1</dZ><ForceX>1</ForceX>"
        f"<LoadProfile>{profile}</LoadProfile></FRegion></Boundary_Conditions>"
    )
    with pytest.raises(RobotFileError, match=f"<LoadProfile>.*{message}"):
        quiet_load(vxa(["1"], (1, 1, 1), environment=region))


def test_region_prescribed_rotation_is_read_as_a_rotation_vector():
    region = (
        "<Boundary_Conditions><NumBCs>1</NumBCs><FRegion><PrimType>0</PrimType>"
        "<X>0</X><Y>0</Y><Z>0</Z><dX>0.25</dX><dY>1</dY><dZ>1</dZ><DofFixed>63</DofFixed>"
        "<AngDisplaceX>0.25</AngDisplaceX><AngDisplaceY>-0.5</AngDisplaceY>"
        "<AngDisplaceZ>1e-3</AngDisplaceZ></FRegion></Boundary_Conditions>"
    )
    with collected_warnings() as found:
        robot = loads_vxa(vxa(["1111"], (4, 1, 1), environment=region))
    assert not [message for message in found if "AngDisplace" in message]  # no longer ignored
    (condition,) = robot.boundary_conditions
    assert condition.rotation_rad == (0.25, -0.5, 1e-3)
    far = region.replace("<AngDisplaceX>0.25", "<AngDisplaceX>7")  # beyond a full turn
    with pytest.raises(RobotFileError, match="AngDisplaceX"):
        quiet_load(vxa(["1111"], (4, 1, 1), environment=far))


# --- cells ----------------------------------------------------------------------------------------


def test_each_used_thermally_active_material_becomes_a_cell(reference_dir):
    robot = quiet_load((reference_dir / "vxa" / "evosoro_Example_1.vxa").read_bytes())
    grid = robot.material_grid
    assert robot.cell_names == ("Active_+", "Active_-")  # materials 3 and 4, CTE ±0.01
    np.testing.assert_array_equal(robot.cells == 0, grid == 3)
    np.testing.assert_array_equal(robot.cells == 1, grid == 4)
    # Material 4 of the land robots (Active_-) is in the palette but not in the grid: no cell.
    hopper = quiet_load((reference_dir / "vxa" / "evosoro_hopper.vxa").read_bytes())
    assert hopper.cell_names == ("Active_+",)


def test_a_robot_without_active_material_has_no_cells():
    assert quiet_load(vxa(["1"], (1, 1, 1))).cell_grid is None


def test_explicit_cell_layer_and_names_are_read():
    cells = (
        "<CellId><Layer>0, -1, , 1</Layer></CellId>"
        "<Cells><Cell><Name>left</Name></Cell><Cell><Name>right</Name></Cell></Cells>"
    )
    materials = material_xml("muscle", "<CTE>0.01</CTE>")
    robot = quiet_load(vxa(["1111"], (4, 1, 1), materials=materials, structure_extra=cells))
    assert robot.cells[:, 0, 0].tolist() == [0, PASSIVE, PASSIVE, 1]
    assert robot.cell_names == ("left", "right")


def test_a_cells_list_without_a_layer_means_no_cells():
    materials = material_xml("muscle", "<CTE>0.01</CTE>")
    robot = quiet_load(vxa(["1"], (1, 1, 1), materials=materials, structure_extra="<Cells/>"))
    assert robot.cell_grid is None


# --- writing and round trips ----------------------------------------------------------------------


@pytest.mark.parametrize("encoding", ["ZLIB", "ASCII_READABLE", "BASE64"])
@pytest.mark.parametrize("file_name", REFERENCE_FILES)
def test_reference_file_round_trips_exactly(reference_dir, file_name, encoding):
    robot = quiet_load((reference_dir / "vxa" / file_name).read_bytes())
    assert_same_robot(robot, quiet_load(dump_vxa(robot, encoding)))


def test_written_zlib_layers_follow_voxcad_layout():
    robot = benchmark_block((4, 3, 2))
    root = ET.fromstring(dump_vxa(robot))
    structure = root.find("VXC/Structure")
    assert structure.get("Compression") == "ZLIB"
    for z, layer in enumerate(structure.findall("Data/Layer")):
        data = zlib.decompress(base64.b64decode(layer.text))
        for x, y in np.ndindex(4, 3):
            assert data[x + 4 * y] == robot.material_grid[x, y, z]
    assert float(root.findtext("VXC/Lattice/Lattice_Dim")) == 0.01
    assert float(root.findtext("Environment/Gravity/GravAcc")) == pytest.approx(-G)


def test_voxplore_robot_round_trips_with_its_cells(tmp_path):
    bottom = np.zeros((6, 2, 2), dtype=bool)
    bottom[:, :, 0] = True
    robot = benchmark_block((6, 2, 2)).replace(
        boundary_conditions=(BoundaryCondition(bottom, fixed_dof=FIX_Z),),
        environment=Environment(
            gravity_g=0.3,
            temperature_amplitude_c=5.0,
            temperature_period_s=0.25,
            self_collision_enabled=True,
        ),
    )
    for suffix in (".vxa", ".vxc"):
        path = tmp_path / f"robot{suffix}"
        save_robot_file(robot, path)
        loaded = quiet_load(path.read_bytes())
        assert loaded.cell_names == ("group 0", "group 1", "group 2")
        np.testing.assert_array_equal(loaded.cells, robot.cells)
        assert loaded.materials == robot.materials
    assert_same_robot(robot, load_robot_file(tmp_path / "robot.vxa"))


def test_self_collision_is_read_from_and_written_to_its_switch():
    on = Environment(self_collision_enabled=True)
    root = ET.fromstring(dump_vxa(benchmark_block((2, 1, 1)).replace(environment=on)))
    assert root.findtext("Simulator/Collisions/SelfColEnabled") == "1"
    off = ET.fromstring(dump_vxa(benchmark_block((2, 1, 1))))
    assert off.findtext("Simulator/Collisions/SelfColEnabled") == "0"
    simulator = "<Collisions><SelfColEnabled>1</SelfColEnabled></Collisions>"
    assert loads_vxa(vxa(["1"], (1, 1, 1), simulator=simulator)).environment == Environment(
        gravity_g=0.0, floor_enabled=False, self_collision_enabled=True
    )
    assert not loads_vxa(vxa(["1"], (1, 1, 1))).environment.self_collision_enabled


def test_vxc_holds_the_object_without_the_environment():
    robot = benchmark_block((3, 2, 2)).replace(environment=Environment(gravity_g=0.5))
    loaded = quiet_load(dump_vxc(robot, "ASCII_READABLE"))
    assert ET.fromstring(dump_vxc(robot)).tag == "VXC"
    assert loaded.materials == robot.materials  # damping rides in each material
    assert loaded.environment.gravity_g == 0.0  # a .vxc has no gravity: the default, off


def test_names_beyond_latin_1_survive_a_saved_file(tmp_path):
    robot = benchmark_block((2, 1, 1)).replace(cell_names=("muscle −", "μ"))
    write_vxa(robot, tmp_path / "r.vxa")
    assert load_robot_file(tmp_path / "r.vxa").cell_names == ("muscle −", "μ")


def test_a_region_that_is_not_a_box_cannot_be_written():
    region = np.zeros((3, 3, 1), dtype=bool)
    region[0, 0] = region[2, 2] = True
    robot = benchmark_block((3, 3, 1)).replace(boundary_conditions=(BoundaryCondition(region),))
    with pytest.raises(RobotFileError, match="not form a box"):
        dump_vxa(robot)


latin_names = st.text(st.characters(codec="latin-1", exclude_categories=("Cc", "Cs")), max_size=6)
ratios = st.floats(0.0, 2.0)


@st.composite
def any_material(draw) -> Material:
    youngs = draw(st.floats(1.0, 1e12))
    curve = {}
    if draw(st.booleans()):  # bilinear
        curve = {
            "yield_stress_pa": draw(st.floats(1e-3, 1e12)),
            "plastic_modulus_pa": youngs * draw(st.floats(0.0, 0.99)),
        }
    failure = draw(
        st.just({})
        | st.builds(lambda v: {"failure_stress_pa": v}, st.floats(1e-3, 1e12))
        | st.builds(lambda v: {"failure_strain": v}, st.floats(1e-6, 10.0))
    )
    return Material(
        **curve,
        **failure,
        name=draw(latin_names),
        youngs_modulus_pa=youngs,
        density_kg_m3=draw(st.floats(0.1, 1e7)),
        poisson_ratio=draw(st.floats(-0.9, 0.49)),
        cte_per_c=draw(st.floats(-0.1, 0.1)),
        static_friction=draw(ratios),
        kinetic_friction=draw(ratios),
        bond_damping_ratio=draw(ratios),
        global_damping_ratio=draw(ratios),
        collision_damping_ratio=draw(ratios),
        colour_rgba=tuple(draw(st.floats(0.0, 1.0)) for _ in range(4)),
    )


@st.composite
def any_robot(draw) -> RobotDescription:
    shape = draw(st.tuples(st.integers(1, 4), st.integers(1, 4), st.integers(1, 3)))
    palette = tuple(draw(st.lists(any_material(), min_size=1, max_size=3)))
    grid = draw(arrays(np.int64, shape, elements=st.integers(0, len(palette))))
    grid.flat[0] = 1
    cells = None
    if draw(st.booleans()):
        raw = draw(arrays(np.int64, shape, elements=st.integers(-1, 2)))
        # Renumber the occupied voxels' cells 0..n-1; empty positions keep any value.
        used = np.unique(raw[(grid > 0) & (raw >= 0)])
        cells = raw.copy()
        for number, cell in enumerate(used):
            cells[(grid > 0) & (raw == cell)] = number
    phase = draw(st.none() | arrays(np.float64, shape, elements=st.floats(-2.0, 2.0)))
    amplitude = draw(st.none() | arrays(np.float64, shape, elements=st.floats(0.0, 1.0)))
    conditions = []
    for _ in range(draw(st.integers(0, 2))):
        low = [draw(st.integers(0, n - 1)) for n in shape]
        high = [draw(st.integers(lo + 1, n)) for lo, n in zip(low, shape, strict=True)]
        region = np.zeros(shape, dtype=bool)
        region[low[0] : high[0], low[1] : high[1], low[2] : high[2]] = True
        # force (N), moment (N·m), displacement (m, within ±10), rotation (rad, within ±2π)
        vectors = [
            tuple(draw(st.floats(-bound, bound)) for _ in range(3))
            for bound in (1e3, 1e3, 10.0, 6.28)
        ]
        profile = None
        if draw(st.booleans()):
            times = sorted(set(draw(st.lists(st.floats(0.0, 100.0), max_size=4))))
            factors = tuple(draw(st.floats(-10.0, 10.0)) for _ in times)
            sine = (draw(st.floats(-5.0, 5.0)), draw(st.floats(0.0, 50.0)), draw(st.floats(-7, 7)))
            profile = LoadProfile(tuple(times), factors, *sine)
        conditions.append(
            BoundaryCondition(region, draw(st.integers(0, 63)), *vectors, load_profile=profile)
        )
    environment = Environment(
        gravity_g=draw(st.floats(0.0, 10.0)),
        floor_enabled=draw(st.booleans()),
        dt_fraction=draw(st.floats(0.01, 10.0)),
        temperature_amplitude_c=draw(st.floats(-50.0, 50.0)),
        temperature_period_s=draw(st.just(0.0) | st.floats(1e-3, 2.0)),
        volume_effects_enabled=draw(st.booleans()),
        self_collision_enabled=draw(st.booleans()),
        temperature_base_c=draw(st.floats(-50.0, 100.0)),
        temperature_offset_c=draw(st.just(0.0) | st.floats(-50.0, 50.0)),
        temperature_start_s=draw(st.just(0.0) | st.floats(0.0, 5.0)),
    )
    return RobotDescription(
        name="random",
        voxel_size_m=draw(st.floats(1e-4, 1.0)),
        materials=palette,
        material_grid=grid,
        cell_grid=cells,
        phase_offset_grid=phase,
        temperature_amplitude_grid=amplitude,
        boundary_conditions=tuple(conditions),
        environment=environment,
        cell_names=tuple(draw(st.lists(latin_names, max_size=3))),
    )


@settings(
    max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(robot=any_robot(), encoding=st.sampled_from(["ZLIB", "ASCII_READABLE", "BASE64"]))
def test_any_robot_round_trips_exactly(robot, encoding):
    assert_same_robot(robot, quiet_load(dump_vxa(robot, encoding)))


# --- load_robot_file sources ----------------------------------------------------------------------


def test_load_takes_a_path_bytes_or_text(tmp_path):
    text = vxa(["1"], (1, 1, 1))
    path = tmp_path / "cube.vxa"
    path.write_text(text, encoding="latin-1")
    assert load_robot_file(path).name == "cube"
    assert load_robot_file(str(path), name="mine").name == "mine"
    assert load_robot_file(text.encode("latin-1")).voxel_count == 1
    assert load_robot_file(text).voxel_count == 1


# --- malformed files: one test per error, each naming the element ---------------------------------


def test_bad_xml_is_a_robot_file_error():
    with pytest.raises(RobotFileError, match="not well-formed XML"):
        loads_vxa("<VXA><VXC></VXA>")


def test_a_root_that_is_no_voxcad_element_is_an_error():
    with pytest.raises(RobotFileError, match="<VXD> is neither"):
        loads_vxa("<VXD/>")


def test_a_layer_of_the_wrong_length_is_an_error():
    with pytest.raises(
        RobotFileError, match=r"<Data> <Layer> 2: decodes to 3 voxels, expected .* 4"
    ):
        loads_vxa(vxa(["1111", "111"], (2, 2, 2)))


def test_a_missing_layer_is_an_error():
    with pytest.raises(RobotFileError, match="<Data> has 1 <Layer> elements, Z_Voxels is 2"):
        loads_vxa(vxa(["1"], (1, 1, 2)))


def test_an_unknown_encoding_is_an_error():
    with pytest.raises(RobotFileError, match="Compression='LZMA'"):
        loads_vxa(vxa(["1"], (1, 1, 1), compression="LZMA"))


def test_corrupt_zlib_data_is_an_error():
    with pytest.raises(RobotFileError, match="<Data> <Layer> 1: not valid ZLIB data"):
        loads_vxa(vxa(["eJxjZCQVAAAF"], (10, 5, 1), compression="ZLIB"))  # truncated


def test_a_material_index_beyond_the_palette_is_an_error():
    with pytest.raises(RobotFileError, match=r"<Layer> 1: material 2 is beyond the palette, .* 1 "):
        loads_vxa(vxa(["12"], (2, 1, 1)))


def test_a_non_numeric_value_is_an_error():
    materials = material_xml(mechanical="<Elastic_Mod>stiff</Elastic_Mod><Density>1000</Density>")
    with pytest.raises(
        RobotFileError, match=r"<Material> 1 \('soft'\) <Mechanical> <Elastic_Mod>: 'stiff'"
    ):
        loads_vxa(vxa(["1"], (1, 1, 1), materials=materials))


def test_a_material_without_density_is_an_error():
    materials = material_xml(mechanical="<Elastic_Mod>1e6</Elastic_Mod>")
    with pytest.raises(RobotFileError, match="<Density> is missing"):
        loads_vxa(vxa(["1"], (1, 1, 1), materials=materials))


def test_an_out_of_range_material_value_is_an_error():
    materials = material_xml(mechanical="<Elastic_Mod>-5</Elastic_Mod><Density>1000</Density>")
    with pytest.raises(RobotFileError, match=r"<Material> 1 .*<Elastic_Mod>: -5 is outside \[1, "):
        loads_vxa(vxa(["1"], (1, 1, 1), materials=materials))


def test_a_non_numeric_phase_offset_is_an_error():
    layers = "<PhaseOffset><Layer>0.1, late</Layer></PhaseOffset>"
    with pytest.raises(
        RobotFileError, match="<PhaseOffset> <Layer> 1: value 'late' is not a number"
    ):
        loads_vxa(vxa(["11"], (2, 1, 1), structure_extra=layers))


def test_a_phase_offset_layer_of_the_wrong_length_is_an_error():
    layers = "<PhaseOffset><Layer>0.1, 0.2, 0.3</Layer></PhaseOffset>"
    with pytest.raises(RobotFileError, match="<PhaseOffset> <Layer> 1: has 3 values, expected"):
        loads_vxa(vxa(["11"], (2, 1, 1), structure_extra=layers))


def test_a_non_integer_cell_is_an_error():
    layers = "<CellId><Layer>0, x</Layer></CellId>"
    with pytest.raises(RobotFileError, match="<CellId> <Layer> 1: value 'x' is not an integer"):
        loads_vxa(vxa(["11"], (2, 1, 1), structure_extra=layers))


def test_cells_with_a_gap_are_an_error():
    layers = "<CellId><Layer>0, 2</Layer></CellId>"
    with pytest.raises(RobotFileError, match=r"invalid robot: .*without gaps"):
        loads_vxa(vxa(["11"], (2, 1, 1), structure_extra=layers))


def test_a_non_box_region_is_an_error():
    region = "<Boundary_Conditions><FRegion><PrimType>2</PrimType></FRegion></Boundary_Conditions>"
    with pytest.raises(
        RobotFileError, match=r"<Boundary_Conditions> <FRegion> 1: PrimType 2 \(sphere\)"
    ):
        loads_vxa(vxa(["1"], (1, 1, 1), environment=region))


def test_upward_gravity_is_an_error():
    gravity = "<Gravity><GravEnabled>1</GravEnabled><GravAcc>9.81</GravAcc></Gravity>"
    with pytest.raises(RobotFileError, match=r"<GravAcc>: 9\.81 m/s² points up"):
        loads_vxa(vxa(["1"], (1, 1, 1), environment=gravity))


def test_an_out_of_range_time_step_fraction_is_an_error():
    simulator = "<Integration><DtFrac>0</DtFrac></Integration>"
    with pytest.raises(RobotFileError, match="<DtFrac>"):
        loads_vxa(vxa(["1"], (1, 1, 1), simulator=simulator))


def test_an_empty_robot_is_an_error():
    with pytest.raises(RobotFileError, match="has no voxels"):
        loads_vxa(vxa(["00"], (2, 1, 1)))


def test_a_missing_structure_is_an_error():
    with pytest.raises(RobotFileError, match="no <Structure>"):
        loads_vxa("<VXC><Palette/></VXC>")


def test_thermal_control_drives_nothing_for_a_file_without_thermal_actuation():
    robot = quiet_load(vxa(["1"], (1, 1, 1)))
    control = thermal_control(robot)
    assert control.temperature_period_s == 0.0
    assert control.temperature_amplitude_c == 0.0
