"""VoxCAD's thermal actuation as its files state it: each voxel's rest size a·(1 + α(T(t) − base))
with T(t) = base + offset + amplitude·sin(2π(t/period + φ)) from the start time on (specs/physics.md
§1.9), the phase φ in cycles from the `PhaseOffset` layer plus `MaterialTempPhase`/2π; and the
reference walker files read into the waveform their tags state."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from sim.advance import advance, kernel_control
from sim.description import Environment, Material, RobotDescription
from sim.kernels.actuation import update_rest_scale
from sim.model import build_model
from sim.state import initial_state
from sim.voxcad import collected_warnings, loads_vxa, thermal_control
from tests.conftest import EVOSORO_VXA_FILES

WALKER_FILES = EVOSORO_VXA_FILES


def free_voxel(environment: Environment, cte: float = 0.01) -> RobotDescription:
    return RobotDescription(
        "voxel",
        0.01,
        (Material(youngs_modulus_pa=1e6, cte_per_c=cte),),
        np.ones((1, 1, 1), dtype=np.int64),
        environment=environment,
    )


def test_a_free_voxels_rest_size_follows_the_files_temperature():
    """base 20 °C, offset 3 °C, amplitude 10 °C, period 0.2 s, start 0.05 s: at each sampled
    time the rest size is 1 + α·(T − base), and exactly 1 before the start. The rest size the
    state holds after an interval is that of its last substep's start, t − dt."""
    alpha, base, offset, amplitude, period, start = 0.01, 20.0, 3.0, 10.0, 0.2, 0.05
    environment = Environment(
        gravity_g=0.0,
        floor_enabled=False,
        temperature_amplitude_c=amplitude,
        temperature_period_s=period,
        temperature_base_c=base,
        temperature_offset_c=offset,
        temperature_start_s=start,
    )
    robot = free_voxel(environment, alpha)
    model = build_model(robot)
    state = initial_state(model)
    control = thermal_control(robot)
    checked = 0
    for _ in range(12):
        advance(model, state, control, 0.0213)
        t = state.time - model.dt_s
        temperature = base + offset + amplitude * math.sin(2 * math.pi * t / period)
        expected = 1 + alpha * (temperature - base) if t >= start else 1.0
        assert state.voxel_rest_scale[0] == pytest.approx(expected, rel=1e-12)
        checked += t >= start
    assert checked >= 9


def test_two_voxels_peak_at_the_times_their_phases_give():
    """Two unlinked voxels (a gap between them) with φ₁ = 0.1 cycles (the `PhaseOffset` layer)
    and φ₂ = 0.1 + 0.25 (the same layer value plus `MaterialTempPhase` π/2 rad): sin(2π(t/P + φ))
    peaks at t = P·(1/4 − φ) mod P, i.e. 0.15·P and 0.9·P. The sampled peaks (every substep) lie
    within one time step of those."""
    period = 0.4
    document = f"""<?xml version="1.0" encoding="ISO-8859-1"?>
<VXA Version="1.1">
  <Simulator><Integration><DtFrac>0.9</DtFrac></Integration>
    <Damping><BondDampingZ>1</BondDampingZ><ColDampingZ>0.8</ColDampingZ>
      <SlowDampingZ>0</SlowDampingZ></Damping></Simulator>
  <Environment>
    <Gravity><GravEnabled>0</GravEnabled><FloorEnabled>0</FloorEnabled></Gravity>
    <Thermal><TempEnabled>1</TempEnabled><TempAmp>39</TempAmp><TempBase>25</TempBase>
      <VaryTempEnabled>1</VaryTempEnabled><TempPeriod>{period}</TempPeriod></Thermal>
  </Environment>
  <VXC Version="0.94">
    <Lattice><Lattice_Dim>0.01</Lattice_Dim></Lattice>
    <Palette>
      <Material ID="1"><Name>plain</Name><Mechanical><Elastic_Mod>1e6</Elastic_Mod>
        <Density>1000</Density><CTE>0.01</CTE></Mechanical></Material>
      <Material ID="2"><Name>late</Name><Mechanical><Elastic_Mod>1e6</Elastic_Mod>
        <Density>1000</Density><CTE>0.01</CTE>
        <MaterialTempPhase>{math.pi / 2!r}</MaterialTempPhase></Mechanical></Material>
    </Palette>
    <Structure Compression="ASCII_READABLE">
      <X_Voxels>3</X_Voxels><Y_Voxels>1</Y_Voxels><Z_Voxels>1</Z_Voxels>
      <Data><Layer><![CDATA[102]]></Layer></Data>
      <PhaseOffset><Layer><![CDATA[0.1, 0, 0.1,]]></Layer></PhaseOffset>
    </Structure>
  </VXC>
</VXA>
"""
    robot = loads_vxa(document)
    model = build_model(robot)
    assert model.link_count == 0
    control = kernel_control(thermal_control(robot), robot.cell_count)
    times = np.arange(0.0, period, model.dt_s)
    scales = np.empty((times.size, 2))
    cell_scale, rest_scale = np.ones(robot.cell_count), np.ones(2)
    for row, t in enumerate(times):
        update_rest_scale(model, control, t, t, cell_scale, rest_scale)
        scales[row] = rest_scale
    for voxel, phase in enumerate((0.1, 0.35)):
        peak = period * ((0.25 - phase) % 1.0)
        assert abs(times[np.argmax(scales[:, voxel])] - peak) <= model.dt_s
        assert scales[:, voxel].max() == pytest.approx(1 + 0.01 * 14.0, rel=1e-6)


def _stated_waveform(text: str):
    """What the file's own tags say, read here with ElementTree alone: amplitude above the base
    (TempAmplitude, or TempAmp − TempBase), period, start (InitCmTime), the phase layer (cycles,
    flat in x + nx·y + nx·ny·z order) and each material's CTE and MaterialTempPhase."""
    root = ET.fromstring(text)
    thermal = root.find("Environment/Thermal")
    base = float(thermal.findtext("TempBase"))
    if thermal.find("TempAmplitude") is not None:
        amplitude = float(thermal.findtext("TempAmplitude"))
    else:
        amplitude = float(thermal.findtext("TempAmp")) - base
    assert thermal.findtext("TempEnabled") == "1" and thermal.findtext("VaryTempEnabled") == "1"
    period = float(thermal.findtext("TempPeriod"))
    start = float(root.findtext("Simulator/StopCondition/InitCmTime", "0"))
    phase_layers = root.findall("VXC/Structure/PhaseOffset/Layer")
    phase = None
    if phase_layers:
        values = [v for layer in phase_layers for v in layer.text.split(",") if v.strip()]
        phase = np.array([float(v) for v in values])
    materials = root.findall("VXC/Palette/Material")
    cte = np.array([0.0] + [float(m.findtext("Mechanical/CTE", "0")) for m in materials])
    material_phase = np.array(
        [0.0] + [float(m.findtext("Mechanical/MaterialTempPhase", "0")) for m in materials]
    )
    return amplitude, period, start, phase, cte, material_phase


@pytest.mark.parametrize("file_name", WALKER_FILES)
def test_each_walker_file_reads_into_the_waveform_its_tags_state(reference_dir, file_name):
    """Every voxel's rest size at sampled times (before and after the start) is
    1 + CTE·A·sin(2π(t/P + φ + θ_material/2π)) with the numbers of the file's own tags."""
    text = (reference_dir / "vxa" / file_name).read_bytes()
    amplitude, period, start, phase, cte, material_phase = _stated_waveform(text)
    with collected_warnings():
        robot = loads_vxa(text)
    model = build_model(robot)
    grid = np.asarray(robot.material_grid)
    # The model's voxels in VoxCAD's scan order (x fastest): the flat index x + nx·y + nx·ny·z.
    nx, ny, _ = grid.shape
    i, j, k = model.voxel_grid_index.T
    flat = i + nx * j + nx * ny * k
    material = grid[i, j, k]
    voxel_phase = (0.0 if phase is None else phase[flat]) + material_phase[material] / (2 * math.pi)
    np.testing.assert_array_equal(model.voxel_temperature_amplitude_c, amplitude)
    np.testing.assert_array_equal(model.voxel_temperature_period_s, period)
    assert model.temperature_start_s == start
    np.testing.assert_allclose(model.voxel_phase_offset, voxel_phase, rtol=0, atol=1e-15)

    control = kernel_control(thermal_control(robot), robot.cell_count)
    cell_scale, rest_scale = np.ones(robot.cell_count), np.ones(model.voxel_count)
    for t in (0.5 * start, start + 0.3 * period, start + 1.7 * period):
        update_rest_scale(model, control, t, t, cell_scale, rest_scale)
        wave = np.sin(2 * math.pi * (t / period + voxel_phase)) if t >= start else 0.0
        expected = 1 + cte[material] * amplitude * wave
        np.testing.assert_allclose(rest_scale, expected, rtol=1e-12)
    assert np.ptp(rest_scale) > 0.01  # the active voxels do swell and shrink


def test_evosoros_amplitude_layer_scales_each_voxels_amplitude():
    """`TempAmpDamp` 1, 0.5, 0 on a line of three voxels: the amplitude
    (TempAmp 39 − TempBase 25 = 14 °C) times each voxel's factor."""
    document = """<?xml version="1.0" encoding="ISO-8859-1"?>
<VXA Version="1.1">
  <Environment>
    <Thermal><TempEnabled>1</TempEnabled><TempAmp>39</TempAmp><TempBase>25</TempBase>
      <VaryTempEnabled>1</VaryTempEnabled><TempPeriod>0.5</TempPeriod></Thermal>
  </Environment>
  <VXC Version="0.94">
    <Lattice><Lattice_Dim>0.01</Lattice_Dim></Lattice>
    <Palette><Material ID="1"><Name>muscle</Name><Mechanical><Elastic_Mod>1e6</Elastic_Mod>
      <Density>1000</Density><CTE>0.01</CTE></Mechanical></Material></Palette>
    <Structure Compression="ASCII_READABLE">
      <X_Voxels>3</X_Voxels><Y_Voxels>1</Y_Voxels><Z_Voxels>1</Z_Voxels>
      <Data><Layer><![CDATA[111]]></Layer></Data>
      <TempAmpDamp><Layer><![CDATA[1, 0.5, 0,]]></Layer></TempAmpDamp>
    </Structure>
  </VXC>
</VXA>
"""
    with collected_warnings() as found:
        robot = loads_vxa(document)
    assert not [message for message in found if "TempAmpDamp" in message]
    model = build_model(robot)
    np.testing.assert_array_equal(model.voxel_temperature_amplitude_c, [14.0, 7.0, 0.0])
    control = kernel_control(thermal_control(robot), robot.cell_count)
    rest_scale = np.ones(3)
    update_rest_scale(model, control, 0.125, 0.125, np.ones(robot.cell_count), rest_scale)
    np.testing.assert_allclose(rest_scale, [1.14, 1.07, 1.0], rtol=1e-12)  # sin(π/2) = 1
