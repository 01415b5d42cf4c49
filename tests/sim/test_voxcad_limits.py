"""Hostile and edge-value robot files (`sim.voxcad`): what a file can hold is either read or
refused with a `RobotFileError` naming the tag and the limit, and nothing a file declares costs
more than its limits allow (no DTD or entities, declared grid size checked before decoding)."""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from sim.description import BoundaryCondition, Environment, Material
from sim.errors import DescriptionError, RobotFileError
from sim.voxcad import VoxcadWarning, loads_vxa
from tests.sim.test_voxcad import material_xml, vxa

ENTITY_BOMB = (
    b'<?xml version="1.0"?>\n'
    b'<!DOCTYPE VXA [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">'
    b'<!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;">]>\n'
    b"<VXA><VXC><Structure><Data><Layer>&c;</Layer></Data></Structure></VXC></VXA>"
)


def load(text: str | bytes, **limits: int):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", VoxcadWarning)
        return loads_vxa(text, **limits)


# --- no DTD, no entities ---------------------------------------------------------------------


def test_an_entity_declaration_is_refused_before_it_expands():
    # Independent truth: the document is well-formed XML whose entity expands 100-fold.
    assert len(ET.fromstring(ENTITY_BOMB).findtext("VXC/Structure/Data/Layer")) == 1000
    with pytest.raises(RobotFileError, match="entity declarations are not allowed"):
        loads_vxa(ENTITY_BOMB)


def test_a_dtd_in_another_encoding_is_refused_too():
    document = '<!DOCTYPE VXA [<!ENTITY a "x">]><VXA><VXC/></VXA>'.encode("utf-16")
    assert ET.fromstring(document).tag == "VXA"  # a valid UTF-16 document
    with pytest.raises(RobotFileError, match="entity declarations are not allowed"):
        loads_vxa(document)


def test_a_doctype_without_entities_is_refused():
    body = vxa(["1"], (1, 1, 1)).split("?>", 1)[1]  # after the XML declaration
    document = "<!DOCTYPE VXA SYSTEM 'http://example.com/voxcad.dtd'>" + body
    with pytest.raises(RobotFileError, match=r"DTD \(<!DOCTYPE>\)"):
        loads_vxa(document)


def test_character_references_and_predefined_entities_still_read():
    robot = load(vxa(["1"], (1, 1, 1), materials=material_xml(name="a &amp; b &#228;")))
    assert robot.materials[0].name == "a & b ä"


# --- declared size, element count, regions ---------------------------------------------------


def test_an_oversized_grid_is_refused_before_any_layer_is_decoded(monkeypatch):
    def never(*args, **kwargs):
        raise AssertionError("a layer was decoded")

    monkeypatch.setattr("sim.voxcad.structure.decode_material_layer", never)
    document = vxa(["not even valid"], (128, 128, 128))
    with pytest.raises(RobotFileError) as refused:
        loads_vxa(document, max_positions=20_000)
    assert "128·128·128 = 2097152 voxel positions, over the limit of 20000" in str(refused.value)


def test_a_grid_at_the_limit_reads_and_one_more_position_does_not():
    assert load(vxa(["11"], (2, 1, 1)), max_positions=2).voxel_count == 2
    with pytest.raises(RobotFileError, match="= 3 voxel positions, over the limit of 2"):
        load(vxa(["111"], (3, 1, 1)), max_positions=2)


def test_the_reader_never_takes_more_than_its_own_grid_limit():
    with pytest.raises(RobotFileError, match=r"over the limit of 16777216"):
        loads_vxa(vxa([], (257, 256, 256)), max_positions=10**9)


def test_a_document_of_too_many_elements_is_refused_before_it_becomes_a_tree():
    # max_positions 1 allows 5·1 + 10 000 elements; unknown tags are ignored when read.
    padding = "<Pad/>" * 10_010
    assert load(vxa(["1"], (1, 1, 1), simulator=padding)).voxel_count == 1
    with pytest.raises(RobotFileError, match="more than 10005 XML elements"):
        load(vxa(["1"], (1, 1, 1), simulator=padding), max_positions=1)


def test_more_than_a_hundred_boundary_regions_are_refused():
    def regions(count: int) -> str:
        return f"<Boundary_Conditions>{'<FRegion/>' * count}</Boundary_Conditions>"

    assert len(load(vxa(["1"], (1, 1, 1), environment=regions(100))).boundary_conditions) == 100
    with pytest.raises(RobotFileError, match="101 <FRegion> boundary conditions, over the limit"):
        load(vxa(["1"], (1, 1, 1), environment=regions(101)))


# --- integers --------------------------------------------------------------------------------


def test_a_thirty_digit_cell_id_is_refused_naming_its_layer():
    layers = "<CellId><Layer>0, 123456789012345678901234567890</Layer></CellId>"
    with pytest.raises(RobotFileError, match=r"<CellId> <Layer> 1: value '1234.*' is beyond ±"):
        load(vxa(["11"], (2, 1, 1), structure_extra=layers))


def test_a_cell_id_of_more_digits_than_python_parses_is_refused():
    layers = f"<CellId><Layer>0, {'9' * 5000}</Layer></CellId>"
    with pytest.raises(RobotFileError, match=r"<CellId> <Layer> 1: value '9999.*' is not an int"):
        load(vxa(["11"], (2, 1, 1), structure_extra=layers))


HUGE = "1" + "0" * 29


@pytest.mark.parametrize(
    ("tag", "document"),
    [
        ("X_Voxels", vxa(["1"], (1, 1, 1)).replace("<X_Voxels>1<", f"<X_Voxels>{HUGE}<")),
        ("MatType", vxa(["1"], (1, 1, 1)).replace("<MatType>0<", f"<MatType>{HUGE}<")),
        (
            "DofFixed",
            vxa(
                ["1"],
                (1, 1, 1),
                environment="<Boundary_Conditions><FRegion>"
                f"<DofFixed>{HUGE}</DofFixed></FRegion></Boundary_Conditions>",
            ),
        ),
    ],
)
def test_a_huge_integer_tag_is_refused_naming_it(tag, document):
    with pytest.raises(RobotFileError, match=rf"<{tag}>: 1e\+29 is beyond ±2147483647"):
        load(document)


# --- material and environment values -----------------------------------------------------------


def with_mechanical(tag: str, value: str) -> str:
    """A one-voxel robot whose material has `<tag>value</tag>` in its <Mechanical>."""
    numbers = {"Elastic_Mod": "1e6", "Density": "1000", tag: value}
    mechanical = "".join(f"<{name}>{number}</{name}>" for name, number in numbers.items())
    return vxa(["1"], (1, 1, 1), materials=material_xml(mechanical=mechanical))


@pytest.mark.parametrize(
    ("tag", "value", "expected"),
    [
        ("Elastic_Mod", "1e300", "<Elastic_Mod>: 1e+300 is outside [1, 1e+13] Pa"),
        ("Elastic_Mod", "1e-300", "<Elastic_Mod>: 1e-300 is outside [1, 1e+13] Pa"),
        ("Density", "1e-300", "<Density>: 1e-300 is outside [0.1, 1e+07] kg/m³"),
        ("Density", "1e300", "<Density>: 1e+300 is outside [0.1, 1e+07] kg/m³"),
        ("CTE", "5", "<CTE>: 5 is outside [-1, 1] 1/°C"),
        ("uStatic", "1e300", "<uStatic>: 1e+300 is outside [0, 10]"),
        ("uDynamic", "-1", "<uDynamic>: -1 is outside [0, 10]"),
        ("BondDampingZ", "1e300", "<BondDampingZ>: 1e+300 is outside [0, 10]"),
        ("ColDampingZ", "-0.5", "<ColDampingZ>: -0.5 is outside [0, 10]"),
        ("SlowDampingZ", "11", "<SlowDampingZ>: 11 is outside [0, 10]"),
    ],
)
def test_an_insane_material_value_is_refused_naming_its_tag_and_range(tag, value, expected):
    with pytest.raises(RobotFileError) as refused:
        load(with_mechanical(tag, value))
    assert "<Material> 1 ('soft') <Mechanical> " + expected in str(refused.value)


@pytest.mark.parametrize(
    ("tag", "value"),
    [("Elastic_Mod", "1"), ("Elastic_Mod", "1e13"), ("Density", "0.1"), ("Density", "1e7")],
)
def test_material_values_at_their_limits_read(tag, value):
    material = load(with_mechanical(tag, value)).materials[0]
    field = {"Elastic_Mod": "youngs_modulus_pa", "Density": "density_kg_m3"}[tag]
    assert getattr(material, field) == float(value)


def test_a_global_damping_value_is_refused_naming_the_simulator_block():
    simulator = "<Damping><SlowDampingZ>1e300</SlowDampingZ></Damping>"
    with pytest.raises(
        RobotFileError, match=r"<Simulator> <Damping><SlowDampingZ> \(for <Material> 1"
    ):
        load(vxa(["1"], (1, 1, 1), simulator=simulator))


def test_a_colour_beyond_one_is_refused_naming_its_tag():
    materials = material_xml().replace(
        "<Mechanical>", "<Display><Red>2</Red></Display><Mechanical>"
    )
    with pytest.raises(RobotFileError, match=r"<Display> <Red>: 2 is outside \[0, 1\]"):
        load(vxa(["1"], (1, 1, 1), materials=materials))


def test_a_poisson_ratio_is_checked_only_where_it_is_kept():
    materials = material_xml(extra="<Poissons_Ratio>0.7</Poissons_Ratio>")
    assert load(vxa(["1"], (1, 1, 1), materials=materials)).materials[0].poisson_ratio == 0.0
    volume = "<Features><VolumeEffectsEnabled>1</VolumeEffectsEnabled></Features>"
    with pytest.raises(RobotFileError, match=r"<Poissons_Ratio>: 0.7 is outside \(-1, 0.5\)"):
        load(vxa(["1"], (1, 1, 1), materials=materials, simulator=volume))


@pytest.mark.parametrize(
    ("lattice", "expected"),
    [("1e300", "1e+300 is outside [1e-06, 10] m"), ("1e-300", "1e-300 is outside [1e-06, 10] m")],
)
def test_an_insane_lattice_dimension_is_refused(lattice, expected):
    with pytest.raises(RobotFileError) as refused:
        load(vxa(["1"], (1, 1, 1), lattice=f"<Lattice_Dim>{lattice}</Lattice_Dim>"))
    assert f"<VXC> <Lattice><Lattice_Dim> (m): {expected}" in str(refused.value)


def test_an_insane_gravity_is_refused_in_the_files_unit_and_in_g():
    gravity = "<Gravity><GravEnabled>1</GravEnabled><GravAcc>-1e300</GravAcc></Gravity>"
    with pytest.raises(RobotFileError, match=r"<GravAcc>: -1e\+300 m/s² is 1.0\d*e\+299 g, outs"):
        load(vxa(["1"], (1, 1, 1), environment=gravity))


@pytest.mark.parametrize(
    ("thermal", "expected"),
    [
        (
            "<TempAmplitude>1e6</TempAmplitude><TempPeriod>1</TempPeriod>",
            "<TempAmplitude> (°C): 1e",
        ),
        ("<TempAmp>5000</TempAmp><TempPeriod>1</TempPeriod>", "<TempAmp> − <TempBase> (°C): 4975"),
        ("<TempAmplitude>5</TempAmplitude><TempPeriod>1e-300</TempPeriod>", "neither 0 (off)"),
        ("<TempAmplitude>5</TempAmplitude><TempPeriod>-1</TempPeriod>", "<TempPeriod>: -1 is"),
    ],
)
def test_an_insane_thermal_wave_is_refused_naming_its_tag(thermal, expected):
    environment = (
        f"<Thermal><TempEnabled>1</TempEnabled><VaryTempEnabled>1</VaryTempEnabled>{thermal}"
        "</Thermal>"
    )
    with pytest.raises(RobotFileError) as refused:
        load(vxa(["1"], (1, 1, 1), environment=environment))
    assert expected in str(refused.value)


@pytest.mark.parametrize(
    ("tag", "value", "expected"),
    [
        ("ForceX", "1e300", "<ForceX>: 1e+300 is outside [-1e+06, 1e+06] N"),
        ("TorqueZ", "-2e6", "<TorqueZ>: -2e+06 is outside [-1e+06, 1e+06] N·m"),
        ("DisplaceY", "11", "<DisplaceY>: 11 is outside [-10, 10] m"),
    ],
)
def test_an_insane_load_or_displacement_is_refused_naming_its_tag(tag, value, expected):
    region = f"<Boundary_Conditions><FRegion><{tag}>{value}</{tag}></FRegion></Boundary_Conditions>"
    with pytest.raises(RobotFileError) as refused:
        load(vxa(["1"], (1, 1, 1), environment=region))
    assert "<Boundary_Conditions> <FRegion> 1 " + expected in str(refused.value)


# --- the description's own checks, for robots built in code ---------------------------------


@pytest.mark.parametrize(
    ("field", "value", "expected"),
    [
        ("youngs_modulus_pa", 1e300, "youngs_modulus_pa = 1e+300 is outside [1, 1e+13] Pa"),
        ("density_kg_m3", float("nan"), "density_kg_m3 = nan is not finite"),
        ("cte_per_c", -2.0, "cte_per_c = -2 is outside [-1, 1] 1/°C"),
        ("colour_rgba", (0.5, 0.5, 0.5, 7.0), "colour_rgba component 7 is outside [0, 1]"),
    ],
)
def test_a_material_built_in_code_is_held_to_the_same_ranges(field, value, expected):
    with pytest.raises(DescriptionError) as refused:
        Material(**{field: value})
    assert expected in str(refused.value)


def test_a_boundary_condition_built_in_code_is_held_to_the_same_ranges():
    region = np.ones((1, 1, 1), dtype=bool)
    with pytest.raises(DescriptionError, match=r"force_n component 1e\+300 is outside"):
        BoundaryCondition(region, force_n=(0.0, 1e300, 0.0))


def test_an_environment_built_in_code_is_held_to_the_same_ranges():
    with pytest.raises(DescriptionError, match=r"gravity_g = 1000 is outside \[0, 100\] g"):
        Environment(gravity_g=1000.0)
    with pytest.raises(DescriptionError, match=r"neither 0 \(off\) nor at least 1e-06 s"):
        Environment(temperature_period_s=1e-300)
    assert Environment(temperature_period_s=0.0).temperature_period_s == 0.0  # 0 is off
