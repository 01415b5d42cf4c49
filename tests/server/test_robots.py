"""`/robots` against hostile and stale robot files: an upload is refused (422, nothing stored)
unless it can be used, within stated limits checked before it costs anything; a stored file that
no longer reads is listed as broken, never a 500; uploaded robots can be deleted."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from server import catalog as catalog_module
from server.storage import Storage
from sim.robots import load_robot
from sim.voxcad import dump_vxa
from tests.server.conftest import FAST, create, wait_state
from tests.server.test_errors import message

INCHWORM = dump_vxa(load_robot("inchworm"))
"""A valid file: a 12·3·2 grid of 72 voxels, 3 cells, two silicone materials."""

BUILT_IN = ["inchworm", "legged", "non-bio-inspired"]


def edited(*changes: tuple[str, str], text: str = INCHWORM) -> bytes:
    """The inchworm's file with the first `<tag>…</tag>` of each (tag, value) set to value."""
    for tag, value in changes:
        text, count = re.subn(f"<{tag}>[^<]*</{tag}>", f"<{tag}>{value}</{tag}>", text, count=1)
        assert count == 1, tag
    return text.encode()


def upload(client, data: bytes, filename: str = "robot.vxa", **headers: str):
    return client.post("/robots", files={"file": (filename, data, "text/xml")}, headers=headers)


def listed(client) -> dict[str, dict]:
    response = client.get("/robots")
    assert response.status_code == 200, response.text
    return {robot["name"]: robot for robot in response.json()["data"]}


def refused_upload(client, data: bytes) -> str:
    """Upload `data`, which must be refused with a 422 on the file and leave nothing stored."""
    response = upload(client, data)
    assert response.status_code == 422, response.text
    assert response.json()["detail"][0]["loc"] == ["body", "file"]
    assert list(listed(client)) == BUILT_IN
    return message(response)


# --- a stored robot that no longer reads -------------------------------------------------------

# Accepted before Young's modulus had an upper bound; every session of it then failed.
OLD_FILE = edited(("Elastic_Mod", "1e300"))


def store_directly(tmp_path: Path, name: str, data: bytes) -> None:
    """Write a robot into the service's database as an earlier version would have."""
    storage = Storage(tmp_path / "data" / "voxplore.sqlite3")
    storage.add_robot(name, f"{name}.vxa", data)
    storage.close()


def test_a_stored_robot_that_no_longer_reads_is_listed_as_broken(make_client, tmp_path):
    store_directly(tmp_path, "old-robot", OLD_FILE)
    client = make_client()  # a restart onto the stored file

    robots = listed(client)

    assert list(robots) == [*BUILT_IN, "old-robot"]
    assert all(
        robots[name]["status"] == "ok" and robots[name]["problem"] is None for name in BUILT_IN
    )
    old = robots["old-robot"]
    assert old["status"] == "broken" and old["source"] == "upload"
    assert "<Elastic_Mod>: 1e+300 is outside [1, 1e+13] Pa" in old["problem"]
    assert old["voxel_count"] is None and old["sensor_channels"] == []


def test_reading_a_broken_robot_alone_is_a_422_naming_its_problem(make_client, tmp_path):
    store_directly(tmp_path, "old-robot", OLD_FILE)
    client = make_client()

    response = client.get("/robots/old-robot")

    assert response.status_code == 422
    assert response.json()["detail"][0]["loc"] == ["path", "name"]
    assert "robot 'old-robot' is stored but cannot be used" in message(response)
    assert "<Elastic_Mod>: 1e+300 is outside" in message(response)
    assert "DELETE /robots/old-robot" in message(response)


def test_a_session_of_a_broken_robot_is_refused_naming_its_problem(make_client, tmp_path):
    store_directly(tmp_path, "old-robot", OLD_FILE)
    client = make_client()

    response = client.post("/sessions", json={"robot": "old-robot", "parameters": FAST})

    assert response.status_code == 422
    assert response.json()["detail"][0]["loc"] == ["body", "robot"]
    assert "<Elastic_Mod>: 1e+300 is outside" in message(response)
    assert client.get("/sessions").json()["count"] == 0


def test_a_robot_over_a_limit_lowered_since_is_broken_after_the_restart(make_client):
    first = make_client()
    name = upload(first, INCHWORM).json()["name"]
    first.__exit__(None, None, None)

    robots = listed(make_client(max_robot_voxels=71))

    assert robots[name]["status"] == "broken"
    assert "12·3·2 = 72 voxel positions, over the limit of 71" in robots[name]["problem"]


def test_a_broken_file_is_read_once_however_often_it_is_listed(make_client, tmp_path, monkeypatch):
    store_directly(tmp_path, "old-robot", OLD_FILE)
    client = make_client()
    reads = count_reads(monkeypatch)

    for _ in range(3):
        assert listed(client)["old-robot"]["status"] == "broken"
    assert client.get("/robots/old-robot").status_code == 422

    assert len(reads) == 1


def count_reads(monkeypatch) -> list[bytes]:
    """Record every robot file the catalog reads from now on."""
    reads: list[bytes] = []
    real = catalog_module.read_robot_file

    def counted(data: bytes, *args, **kwargs):
        reads.append(data)
        return real(data, *args, **kwargs)

    monkeypatch.setattr(catalog_module, "read_robot_file", counted)
    return reads


def test_listing_never_parses_an_uploaded_robot_again(client, monkeypatch):
    reads = count_reads(monkeypatch)
    name = upload(client, INCHWORM).json()["name"]
    assert len(reads) == 1  # the upload's own read

    for _ in range(3):
        assert listed(client)[name]["status"] == "ok"
    assert client.get(f"/robots/{name}").json()["voxel_count"] == 72

    assert len(reads) == 1


# --- deleting robots ----------------------------------------------------------------------------


def test_deleting_a_robot_needs_the_token(make_client):
    client = make_client(api_token="s3cret")
    name = upload(client, INCHWORM, authorization="Bearer s3cret").json()["name"]

    assert client.delete(f"/robots/{name}").status_code == 401
    assert (
        client.delete(f"/robots/{name}", headers={"Authorization": "Bearer x"}).status_code == 403
    )
    assert name in listed(client)
    assert (
        client.delete(f"/robots/{name}", headers={"Authorization": "Bearer s3cret"}).status_code
        == 204
    )
    assert name not in listed(client)


@pytest.mark.parametrize("name", BUILT_IN)
def test_a_built_in_robot_cannot_be_deleted(client, name):
    response = client.delete(f"/robots/{name}")

    assert response.status_code == 409
    assert "built-in robot" in message(response)
    assert name in listed(client)


def test_deleting_an_unknown_robot_is_a_404(client):
    assert client.delete("/robots/caterpillar").status_code == 404


def test_a_broken_robot_can_be_deleted(make_client, tmp_path):
    store_directly(tmp_path, "old-robot", OLD_FILE)
    client = make_client()

    assert client.delete("/robots/old-robot").status_code == 204

    assert list(listed(client)) == BUILT_IN
    assert client.get("/robots/old-robot").status_code == 404


def test_a_robot_a_session_may_still_use_cannot_be_deleted_until_it_ends(client):
    name = upload(client, INCHWORM).json()["name"]
    waiting = create(client, robot=name)  # created: it may still start
    running = create(client, robot=name, controller="sine", parameters={"steps": 100_000})
    client.post(f"/sessions/{running['id']}/start")
    client.post(f"/sessions/{running['id']}/pause")
    wait_state(client, running["id"], "paused")

    refused = client.delete(f"/robots/{name}")

    assert refused.status_code == 409
    assert waiting["id"] in message(refused) and running["id"] in message(refused)
    assert "POST /sessions/{id}/stop" in message(refused)
    assert name in listed(client)
    for session in (waiting, running):
        assert client.post(f"/sessions/{session['id']}/stop").status_code == 200
    assert client.delete(f"/robots/{name}").status_code == 204
    assert name not in listed(client)
    # The ended sessions and their steps stay; only the robot is gone.
    assert client.get(f"/sessions/{running['id']}").json()["state"] == "stopped"


def test_a_deleted_robot_can_be_uploaded_again(client):
    name = upload(client, INCHWORM).json()["name"]
    assert client.delete(f"/robots/{name}").status_code == 204

    again = upload(client, INCHWORM)

    assert again.status_code == 201 and again.json()["name"] == name
    assert listed(client)[name]["voxel_count"] == 72


# --- upload limits -------------------------------------------------------------------------------


def test_an_upload_declaring_a_huge_grid_is_refused_before_its_layers_are_decoded(
    client, monkeypatch
):
    def never(*args, **kwargs):
        raise AssertionError("a layer was decoded")

    monkeypatch.setattr("sim.voxcad.structure.decode_material_layer", never)
    huge = edited(("X_Voxels", "128"), ("Y_Voxels", "128"), ("Z_Voxels", "128"))

    response = upload(client, huge)

    assert response.status_code == 422, response.text
    assert "128·128·128 = 2097152 voxel positions, over the limit of 20000" in message(response)
    monkeypatch.undo()  # the built-in robots are read (and decoded) when first listed
    assert list(listed(client)) == BUILT_IN


def test_the_voxel_limit_is_a_setting(make_client):
    assert "over the limit of 71" in refused_upload(make_client(max_robot_voxels=71), INCHWORM)


def test_a_grid_at_the_voxel_limit_is_accepted(make_client):
    response = upload(make_client(max_robot_voxels=72), INCHWORM)
    assert response.status_code == 201 and response.json()["voxel_count"] == 72


def test_the_cell_limit_is_a_setting(make_client):
    problem = refused_upload(make_client(max_robot_cells=2), INCHWORM)
    assert "3 actuated cells, over the limit of 2" in problem


def test_an_upload_declaring_entities_is_refused(client):
    bomb = INCHWORM.replace(
        "<VXA ", '<!DOCTYPE VXA [<!ENTITY a "aaaa"><!ENTITY b "&a;&a;&a;&a;">]>\n<VXA ', 1
    ).replace("<Name>passive silicone</Name>", "<Name>&b;</Name>", 1)

    assert "entity declarations are not allowed" in refused_upload(client, bomb.encode())


# --- edge values of a file ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (("Elastic_Mod", "1e300"), "<Elastic_Mod>: 1e+300 is outside [1, 1e+13] Pa"),
        (("Elastic_Mod", "1e-300"), "<Elastic_Mod>: 1e-300 is outside [1, 1e+13] Pa"),
        (("Density", "1e-300"), "<Density>: 1e-300 is outside [0.1, 1e+07] kg/m³"),
        (("Lattice_Dim", "1e300"), "<Lattice_Dim> (m): 1e+300 is outside [1e-06, 10] m"),
        (("uStatic", "-1"), "<uStatic>: -1 is outside [0, 10]"),
        (("CTE", "1e300"), "<CTE>: 1e+300 is outside [-1, 1] 1/°C"),
        (("X_Voxels", "1" + "0" * 29), "<X_Voxels>: 1e+29 is beyond ±2147483647"),
    ],
)
def test_an_insane_value_is_refused_at_upload_naming_its_tag_and_limit(client, change, expected):
    assert expected in refused_upload(client, edited(change))


def test_a_thirty_digit_cell_id_is_refused_naming_its_layer(client):
    text = INCHWORM.replace("<CellId>\n        <Layer>-1,", f"<CellId>\n        <Layer>{'9' * 30},")
    assert text != INCHWORM

    problem = refused_upload(client, text.encode())

    assert "<CellId> <Layer> 1: value '999999999999999999999999999999' is beyond ±" in problem


def test_a_robot_of_an_absurdly_small_time_step_is_refused_with_the_cause(client):
    # Steel voxels of 1 mm: E = 200 GPa, ρ = 7800 kg/m³ (both materials).
    text = re.sub("<Elastic_Mod>[^<]*<", "<Elastic_Mod>2e11<", INCHWORM)
    text = re.sub("<Density>[^<]*<", "<Density>7800<", text)
    steel = edited(("Lattice_Dim", "0.001"), text=text)
    # Independent truth: DtFrac · a/(2π) · √(ρ/E) for links of one material.
    expected_s = 0.9 * 0.001 / (2 * math.pi) * math.sqrt(7800 / 2e11)

    problem = refused_upload(client, steel)

    assert f"stable time step is {expected_s:.3g} s" in problem
    assert "under the limit of 1e-07 s" in problem and "Lattice_Dim" in problem


# --- edge values of the parameters ----------------------------------------------------------------


@pytest.mark.parametrize("name", ["acceleration_scale_g", "strain_scale"])
def test_a_subnormal_sensor_scale_is_refused_at_create_and_update_naming_it(client, name):
    response = client.post("/sessions", json={"parameters": {**FAST, name: 1e-320}})

    assert response.status_code == 422
    assert response.json()["detail"][0]["loc"] == ["body", "parameters", name]
    session = create(client)
    update = client.patch(f"/sessions/{session['id']}/parameters", json={name: 1e-320})
    assert update.status_code == 422
    assert update.json()["detail"][0]["loc"] == ["body", name]
