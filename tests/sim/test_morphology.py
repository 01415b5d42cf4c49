"""The morphology generators: the defaults are the packaged robots, the counts follow the spec
sheets' closed forms, the stated symmetries hold, bad parameters are refused by name, and the
generated bodies stand."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.posture import tilt_deg
from sim.body import BodyParams, SimBody
from sim.errors import SimInputError
from sim.morphology import GENERATORS, generate, inchworm_body, legged_body
from sim.robots import load_robot, robot_file
from sim.state import kinetic_energy
from sim.voxcad import load_robot_file, save_robot_file


@pytest.mark.parametrize("name", ["inchworm", "legged"])
def test_the_defaults_are_the_packaged_robots_voxel_for_voxel(name: str) -> None:
    packaged = load_robot(name)  # read from the packaged VoxCAD file
    generated = GENERATORS[name]()
    assert generated.name == packaged.name
    np.testing.assert_array_equal(generated.material_grid, packaged.material_grid)
    np.testing.assert_array_equal(generated.cells, packaged.cells)
    np.testing.assert_array_equal(generated.phase_offset_grid, packaged.phase_offset_grid)
    assert generated.materials == packaged.materials
    assert generated.voxel_size_m == packaged.voxel_size_m
    assert generated.environment == packaged.environment
    assert generated.cell_names == packaged.cell_names
    assert generated.boundary_conditions == packaged.boundary_conditions == ()


INCHWORMS = [
    dict(length_voxels=12, cell_count=3),
    dict(length_voxels=16, cell_count=4, width_voxels=2),
    dict(length_voxels=10, cell_count=3, passive_layers=2, active_layers=1),
    dict(length_voxels=7, cell_count=7, width_voxels=1, active_layers=3),
    dict(length_voxels=2, cell_count=1, passive_layers=8, active_layers=8, width_voxels=16),
]


@pytest.mark.parametrize("parameters", INCHWORMS, ids=str)
def test_inchworm_counts_follow_the_spec_sheet(parameters: dict) -> None:
    full = dict(passive_layers=1, active_layers=1, width_voxels=3) | parameters
    length, cells_n, width = full["length_voxels"], full["cell_count"], full["width_voxels"]
    passive, active = full["passive_layers"], full["active_layers"]
    robot = inchworm_body(**parameters)
    assert robot.voxel_count == length * width * (passive + active)
    assert robot.cell_count == cells_n
    cells = robot.cells[robot.material_grid > 0]
    for cell in range(cells_n):
        cell_length = ((cell + 1) * length) // cells_n - (cell * length) // cells_n
        assert np.count_nonzero(cells == cell) == width * active * cell_length
    # The passive part is the lower layers, the cells the upper ones.
    assert np.all(robot.cells[:, :, :passive] < 0)
    assert np.all(robot.cells[:, :, passive:] >= 0)
    assert len(robot.cell_names) == cells_n


@pytest.mark.parametrize("parameters", INCHWORMS, ids=str)
def test_the_inchworm_is_mirror_symmetric_as_stated(parameters: dict) -> None:
    robot = inchworm_body(**parameters)
    np.testing.assert_array_equal(robot.material_grid, robot.material_grid[:, ::-1, :])
    np.testing.assert_array_equal(robot.cells, robot.cells[:, ::-1, :])
    if parameters["length_voxels"] % parameters["cell_count"] == 0:
        n = robot.cell_count
        mirrored = robot.cells[::-1, :, :]
        np.testing.assert_array_equal(np.where(mirrored >= 0, n - 1 - mirrored, -1), robot.cells)


def test_the_stiffness_ratio_sets_the_active_material_against_the_passive_one() -> None:
    robot = inchworm_body(stiffness_ratio=3.0)
    passive, active = robot.materials
    assert passive == load_robot("inchworm").materials[0]
    assert active.youngs_modulus_pa == pytest.approx(3.0 * passive.youngs_modulus_pa)


LEGGED = [
    dict(leg_count=4, leg_length_voxels=2, stance_width_voxels=5),
    dict(leg_count=6, leg_length_voxels=3, stance_width_voxels=7),
    dict(leg_count=8, leg_length_voxels=5, stance_width_voxels=3),
    dict(leg_count=16, leg_length_voxels=6, stance_width_voxels=11),
]


@pytest.mark.parametrize("parameters", LEGGED, ids=str)
def test_legged_counts_follow_the_spec_sheet(parameters: dict) -> None:
    legs, height = parameters["leg_count"], parameters["leg_length_voxels"]
    width = parameters["stance_width_voxels"]
    body_length = 7 * (legs // 2 - 1) + 2
    robot = legged_body(**parameters)
    expected = 2 * (width - 2) * body_length + (width - 2) + 2 * height * legs
    assert robot.voxel_count == expected
    assert robot.cell_count == legs
    cells = robot.cells[robot.material_grid > 0]
    for cell in range(legs):
        assert np.count_nonzero(cells == cell) == 2 * height
    # Only the legs reach the floor layer, and every leg does.
    floor_cells = robot.cells[:, :, 0][robot.material_grid[:, :, 0] > 0]
    assert np.all(floor_cells >= 0) and set(floor_cells) == set(range(legs))


@pytest.mark.parametrize("parameters", LEGGED, ids=str)
def test_the_legged_robot_mirrors_right_legs_onto_left_ones(parameters: dict) -> None:
    robot = legged_body(**parameters)
    np.testing.assert_array_equal(robot.material_grid, robot.material_grid[:, ::-1, :])
    mirrored = robot.cells[:, ::-1, :]
    partner = np.where(mirrored >= 0, mirrored ^ 1, -1)  # 2k <-> 2k + 1
    np.testing.assert_array_equal(partner, robot.cells)


@pytest.mark.parametrize(
    ("generator", "parameters", "message"),
    [
        ("inchworm", dict(length_voxels=1), "length_voxels = 1 is outside"),
        ("inchworm", dict(length_voxels=8.0), "length_voxels must be an integer"),
        ("inchworm", dict(length_voxels=True), "length_voxels must be an integer"),
        ("inchworm", dict(cell_count=0), "cell_count = 0 is outside"),
        ("inchworm", dict(length_voxels=4, cell_count=5), "each cell needs at least one voxel"),
        ("inchworm", dict(passive_layers=9), "passive_layers = 9 is outside"),
        ("inchworm", dict(active_layers=-1), "active_layers = -1 is outside"),
        ("inchworm", dict(stiffness_ratio=0.0), "stiffness_ratio = 0.0 is outside"),
        ("inchworm", dict(stiffness_ratio=float("nan")), "stiffness_ratio = nan is outside"),
        ("inchworm", dict(stiffness_ratio="2"), "stiffness_ratio must be a number"),
        ("legged", dict(leg_count=5), "must be even"),
        ("legged", dict(leg_count=2), "leg_count = 2 is outside"),
        ("legged", dict(leg_length_voxels=1), "leg_length_voxels = 1 is outside"),
        ("legged", dict(stance_width_voxels=12), "stance_width_voxels = 12 is outside"),
        ("legged", dict(legs=4), "has no parameter 'legs'"),
        ("hexapod", {}, "unknown morphology generator 'hexapod'"),
        ("voxcad", dict(path="/no/such/robot.vxa"), "cannot read the robot file"),
    ],
)
def test_bad_parameters_are_refused_by_name(generator: str, parameters: dict, message: str) -> None:
    with pytest.raises(SimInputError, match=message):
        generate(generator, **parameters)


def test_the_voxcad_generator_reads_any_robot_file(tmp_path) -> None:
    path = tmp_path / "copy.vxa"
    path.write_text(robot_file("non-bio-inspired"), encoding="iso-8859-1")
    robot = generate("voxcad", path=str(path))
    packaged = load_robot("non-bio-inspired")
    np.testing.assert_array_equal(robot.material_grid, packaged.material_grid)
    np.testing.assert_array_equal(robot.cells, packaged.cells)


@pytest.mark.parametrize(
    "robot",
    [inchworm_body(**INCHWORMS[2], stiffness_ratio=4.0), legged_body(**LEGGED[1])],
    ids=lambda robot: robot.name,
)
def test_a_generated_robot_survives_its_voxcad_file_exactly(robot, tmp_path) -> None:
    """A sweep hands generated robots to its workers as VoxCAD files."""
    path = tmp_path / "robot.vxa"
    save_robot_file(robot, path)
    loaded = load_robot_file(path)
    np.testing.assert_array_equal(loaded.material_grid, robot.material_grid)
    np.testing.assert_array_equal(loaded.cells, robot.cells)
    np.testing.assert_array_equal(loaded.phase_offset_grid, robot.phase_offset_grid)
    assert loaded.materials == robot.materials
    assert loaded.environment == robot.environment
    assert loaded.cell_names == robot.cell_names


STANDING = [
    ("inchworm", dict(length_voxels=24, cell_count=4, passive_layers=2, stiffness_ratio=2.0)),
    ("inchworm", dict(length_voxels=6, cell_count=6, width_voxels=1, stiffness_ratio=0.1)),
    ("legged", dict(leg_count=6, leg_length_voxels=3, stance_width_voxels=7)),
    ("legged", dict(leg_count=8, leg_length_voxels=5, stance_width_voxels=3)),
]
SAG_FRACTION = 0.1
"""What gravity may take off the design's centre-of-mass height (soft silicone under its own
weight sags by well under a tenth of the body's height); a fall drops it by far more."""


@pytest.mark.parametrize(("generator", "parameters"), STANDING, ids=str)
def test_a_generated_body_stands_after_settling(generator: str, parameters: dict) -> None:
    robot = generate(generator, **parameters)
    body = SimBody(robot, BodyParams(control_interval_s=1.0, settle_s=1.0))
    body.reset(seed=0)
    for _ in range(2):
        sensors, info = body.step(np.zeros(body.n_motors))
    # The design's COM height above the floor, from its voxel layers (centres at (k + ½)·a).
    layers = np.nonzero(robot.material_grid)[2]
    voxel_m = robot.voxel_size_m
    design_height_m = voxel_m * (layers.mean() + 0.5)
    height_m = info["com_position_m"][2] + voxel_m / 2
    assert tilt_deg(sensors[np.newaxis, :3])[0] < 2.0  # upright
    assert (1 - SAG_FRACTION) * design_height_m < height_m <= design_height_m + 1e-4
    assert np.all(info["voxel_position_m"][:, 2] > -voxel_m)  # nothing through the floor
    # At rest: the kinetic energy is a vanishing fraction of m·g·a.
    mass_kg = body.model.total_mass_kg
    assert kinetic_energy(body.model, body.state) < 1e-6 * mass_kg * 9.81 * voxel_m
