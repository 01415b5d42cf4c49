"""VoxCAD-native actuation of voxplore's robot files: the packaged robots carry VoxCAD's own
thermal actuation (CTE materials, TempEnabled, a temperature wave) next to voxplore's cells; a
round trip keeps cells, materials and voxels; voxplore's motors drive the cells and never the
wave (no double actuation); a file with VoxCAD's mechanism alone gets cells that actuate."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from sim.advance import advance
from sim.body import BodyParams, SimBody
from sim.control import Control
from sim.description import Environment
from sim.model import build_model
from sim.robots import ROBOT_NAMES, load_robot, robot_file
from sim.robots.designs import DESIGNS
from sim.state import initial_state
from sim.voxcad import collected_warnings, dump_vxa, loads_vxa, thermal_control


def _layers(element: ET.Element, tag: str) -> list[str]:
    return [layer.text or "" for layer in element.findall(f"VXC/Structure/{tag}/Layer")]


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_packaged_file_actuates_through_voxcads_own_tags(name):
    """Read with ElementTree alone, as VoxCAD would: a temperature wave is switched on, and
    exactly the voxels of voxplore's cells are of a material whose CTE is not 0."""
    root = ET.fromstring(robot_file(name))
    thermal = root.find("Environment/Thermal")
    assert thermal.findtext("TempEnabled") == "1" and thermal.findtext("VaryTempEnabled") == "1"
    amplitude = float(thermal.findtext("TempAmplitude"))
    base = float(thermal.findtext("TempBase"))
    assert amplitude > 0 and float(thermal.findtext("TempPeriod")) > 0
    assert float(thermal.findtext("TempAmp")) == base + amplitude  # the legacy absolute form
    ctes = [0.0] + [
        float(m.findtext("Mechanical/CTE")) for m in root.findall("VXC/Palette/Material")
    ]
    assert root.find("VXC/Structure").get("Compression") == "ASCII_READABLE"
    materials = [ord(c) - 48 for layer in _layers(root, "Data") for c in layer]
    cells = [int(v) for layer in _layers(root, "CellId") for v in layer.split(",")]
    for material, cell in zip(materials, cells, strict=True):
        if material:
            assert (ctes[material] != 0.0) == (cell >= 0)
    # CTE × amplitude: the motors' size change at |m| = 1.
    assert max(ctes) * amplitude == pytest.approx(BodyParams().actuation_amplitude)


@pytest.mark.parametrize("encoding", ["ZLIB", "ASCII_READABLE", "BASE64"])
@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_packaged_robot_round_trips_with_cells_materials_and_voxels(name, encoding):
    """Written out and read back, each packaged robot is its built-in design."""
    designed = DESIGNS[name]()
    with collected_warnings() as found:
        loaded = loads_vxa(dump_vxa(load_robot(name), encoding), name=name)
    assert found == []
    np.testing.assert_array_equal(loaded.material_grid, designed.material_grid)
    np.testing.assert_array_equal(loaded.cells, designed.cells)
    np.testing.assert_array_equal(loaded.phase_offset_grid, designed.phase_offset_grid)
    assert loaded.materials == designed.materials
    assert loaded.cell_names == designed.cell_names
    assert loaded.environment == designed.environment
    assert loaded.voxel_size_m == designed.voxel_size_m


def _without_voxcad_actuation(name: str):
    robot = load_robot(name)
    inert = tuple(m.__class__(**{**m.__dict__, "cte_per_c": 0.0}) for m in robot.materials)
    env = robot.environment
    quiet = Environment(env.gravity_g, env.floor_enabled, env.dt_fraction, 0.0, 0.0)
    return robot.replace(materials=inert, environment=quiet, phase_offset_grid=None)


def test_motors_drive_the_cells_and_never_the_thermal_wave():
    """Cells win: a body of the packaged inchworm (CTE and a wave in its file) moves exactly,
    bit for bit, as one of the same robot with its VoxCAD actuation removed."""
    params = BodyParams(control_interval_s=0.25, settle_s=0.1)
    bodies = [SimBody("inchworm", params), SimBody(_without_voxcad_actuation("inchworm"), params)]
    trajectories = []
    for body in bodies:
        body.reset(seed=1)
        positions = [
            body.step(np.array(m))[1]["voxel_position_m"] for m in ([1, -1, 0], [0, 1, -1])
        ]
        trajectories.append(np.array(positions))
    np.testing.assert_array_equal(trajectories[0], trajectories[1])
    assert np.ptp(trajectories[0][:, :, 2]) > 1e-4  # and the motors did move it


def test_thermal_wave_is_the_cells_travelling_wave():
    """VoxCAD's mechanism as the file gives it, rest size × (1 + CTE·A·sin(2π(t/T + φ))), is
    the same motion as voxplore's cell wave 1 + CTE·A·sin(2πt/T + 2πφ_c) (floating in space,
    so that rounding cannot tip a friction state)."""
    robot = load_robot("inchworm")
    env = robot.environment
    robot = robot.replace(
        environment=Environment(
            0.0, False, env.dt_fraction, env.temperature_amplitude_c, env.temperature_period_s
        )
    )
    model = build_model(robot)
    cte = max(m.cte_per_c for m in robot.materials)
    cells = robot.cell_count
    ones = np.ones(cells)
    cell_wave = Control(
        ones,
        ones,
        0.0,
        np.full(cells, cte * env.temperature_amplitude_c),
        -2.0 * math.pi * np.arange(cells) / cells,
        1.0 / env.temperature_period_s,
    )
    finals = []
    for control in (thermal_control(robot), cell_wave):
        state = initial_state(model)
        advance(model, state, control, 0.75 * env.temperature_period_s)
        finals.append(state.voxel_position)
    np.testing.assert_allclose(finals[0], finals[1], rtol=0, atol=1e-9)
    moved = np.abs(finals[0] - model.voxel_initial_position).max()
    assert moved > 1e-3  # the active layer swelled and shrank by millimetres


CTE_ONLY_BAR = """<?xml version="1.0" encoding="ISO-8859-1"?>
<VXA Version="1.1">
  <Simulator><Integration><DtFrac>0.9</DtFrac></Integration>
    <Damping><BondDampingZ>1</BondDampingZ><ColDampingZ>0.8</ColDampingZ>
      <SlowDampingZ>0.05</SlowDampingZ></Damping></Simulator>
  <Environment>
    <Gravity><GravEnabled>0</GravEnabled><FloorEnabled>0</FloorEnabled></Gravity>
    <Thermal><TempEnabled>1</TempEnabled><TempAmp>39</TempAmp><TempBase>25</TempBase>
      <VaryTempEnabled>1</VaryTempEnabled><TempPeriod>0.25</TempPeriod></Thermal>
  </Environment>
  <VXC Version="0.94">
    <Lattice><Lattice_Dim>0.01</Lattice_Dim></Lattice>
    <Palette>
      <Material ID="1"><Name>muscle</Name><Mechanical><Elastic_Mod>100000</Elastic_Mod>
        <Density>1000</Density><CTE>0.01</CTE></Mechanical></Material>
    </Palette>
    <Structure Compression="ASCII_READABLE">
      <X_Voxels>4</X_Voxels><Y_Voxels>1</Y_Voxels><Z_Voxels>1</Z_Voxels>
      <Data><Layer><![CDATA[1111]]></Layer></Data>
    </Structure>
  </VXC>
</VXA>
"""


def test_a_file_with_voxcads_mechanism_alone_gets_cells_that_actuate():
    """No voxplore tag: the CTE material becomes a cell, and a motor at +1 grows the free bar to
    (1 + amplitude) times its length between end centres (α·ΔT-free expansion, analytic)."""
    robot = loads_vxa(CTE_ONLY_BAR, name="bar")
    assert robot.cell_count == 1 and robot.cell_names == ("muscle",)
    params = BodyParams(control_interval_s=1.0, settle_s=0.1, reduction="last")
    body = SimBody(robot, params)
    _, info = body.reset(seed=1)
    assert np.ptp(info["voxel_position_m"][:, 0]) == pytest.approx(0.03, rel=1e-6)
    _, info = body.step(np.array([1.0]))
    length = np.ptp(info["voxel_position_m"][:, 0])
    assert length == pytest.approx(0.03 * (1 + params.actuation_amplitude), rel=1e-3)
