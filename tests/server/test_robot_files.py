"""Robot files over REST: any robot downloads as a VoxCAD `.vxa` that reads back as the same
robot; an upload's response carries the file's warnings and says how its name was made."""

from __future__ import annotations

import hashlib
import re

import numpy as np
import pytest

from sim.robots import ROBOT_NAMES, robot_file
from sim.robots.designs import DESIGNS
from sim.voxcad import collected_warnings, dump_vxc, loads_vxa
from tests.server.test_errors import message
from tests.server.test_robots import INCHWORM, edited, upload


def _read(data: bytes, name: str = "robot"):
    with collected_warnings():
        return loads_vxa(data, name=name)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_a_built_in_robot_downloads_as_its_packaged_vxa(client, name):
    for path in (f"/robots/{name}.vxa", f"/robots/{name}/file"):
        response = client.get(path)
        assert response.status_code == 200, response.text
        assert response.content == robot_file(name).encode("iso-8859-1")
        assert "attachment" in response.headers["content-disposition"]
    downloaded, designed = _read(response.content, name), DESIGNS[name]()
    np.testing.assert_array_equal(downloaded.material_grid, designed.material_grid)
    np.testing.assert_array_equal(downloaded.cells, designed.cells)
    assert downloaded.materials == designed.materials
    assert downloaded.cell_names == designed.cell_names


def test_an_upload_round_trips_through_its_download(client):
    stored = upload(client, INCHWORM.encode(), "worm.vxa").json()
    downloaded = client.get(f"/robots/{stored['name']}.vxa")
    assert downloaded.status_code == 200
    assert downloaded.content == INCHWORM.encode()
    assert f'filename="{stored["name"]}.vxa"' in downloaded.headers["content-disposition"]
    again = upload(client, downloaded.content, "worm.vxa").json()
    assert again["name"] == stored["name"]  # the same bytes: the same robot


def test_an_uploaded_vxc_downloads_as_a_vxa_of_the_same_robot(client):
    vxc = dump_vxc(_read(INCHWORM.encode()), "ASCII_READABLE").encode()
    name = upload(client, vxc, "worm.vxc").json()["name"]
    response = client.get(f"/robots/{name}.vxa")
    assert response.status_code == 200
    assert response.content.lstrip().startswith(b"<?xml") and b"<VXA" in response.content
    as_vxa, as_vxc = _read(response.content), _read(vxc)
    np.testing.assert_array_equal(as_vxa.material_grid, as_vxc.material_grid)
    np.testing.assert_array_equal(as_vxa.cells, as_vxc.cells)
    assert as_vxa.materials == as_vxc.materials


def test_downloading_an_unknown_robot_is_a_404(client):
    for path in ("/robots/octopus.vxa", "/robots/octopus/file"):
        response = client.get(path)
        assert response.status_code == 404
        assert "unknown robot 'octopus'" in message(response)


# VoxCAD's equilibrium mode, which voxplore does not simulate (and warns about).
EQUILIBRIUM_MODE = (
    b"<EquilibriumMode><EquilibriumModeEnabled>1</EquilibriumModeEnabled></EquilibriumMode>"
    b"<Collisions>"
)


def test_an_uploads_warnings_are_in_its_response_and_its_listing(client):
    quirky = edited(("SlowDampingZ", "0.01")).replace(b"<Collisions>", EQUILIBRIUM_MODE)
    quirky = re.sub(rb"<SlowDampingZ>[^<]*</SlowDampingZ>", b"", quirky)  # VoxCAD's drag of 1
    response = upload(client, quirky, "quirky.vxa")
    assert response.status_code == 201, response.text
    warnings = response.json()["warnings"]
    assert len(warnings) == 2
    assert "equilibrium mode" in warnings[0] and "not simulated" in warnings[0]
    assert "no <SlowDampingZ>" in warnings[1]
    assert client.get(f"/robots/{response.json()['name']}").json()["warnings"] == warnings
    assert upload(client, INCHWORM.encode()).json()["warnings"] == []
    assert all(robot["warnings"] == [] for robot in client.get("/robots").json()["data"][:3])


@pytest.mark.parametrize(
    ("filename", "form_name", "requested", "stem"),
    [
        ("inchworm.vxa", None, "inchworm", "inchworm"),  # a built-in robot's name
        ("x.vxa", "my worm!", "my worm!", "my-worm"),
    ],
)
def test_an_upload_says_its_final_name_and_why(client, filename, form_name, requested, stem):
    digest = hashlib.sha256(INCHWORM.encode()).hexdigest()[:8]
    files = {"file": (filename, INCHWORM.encode(), "text/xml")}
    response = client.post("/robots", files=files, data={"name": form_name} if form_name else None)
    assert response.status_code == 201, response.text
    body = response.json()
    assert body["name"] == f"{stem}-{digest}"
    assert body["requested_name"] == requested
    assert f"stored as '{stem}-{digest}'" in body["naming"] and "SHA-256" in body["naming"]
    assert client.get("/robots/inchworm").json()["source"] == "built-in"  # untouched
