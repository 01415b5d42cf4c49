"""The offline API docs: `/docs` and its files come from the service (no CDN), behind the same
guard as every route; `/redoc` is off; the page's schema is the service's in OpenAPI 3.0 form."""

from __future__ import annotations

import re
from pathlib import Path

from fastapi.testclient import TestClient
from swagger_ui_bundle import swagger_ui_path  # type: ignore[import-untyped]

from server.routers.api_docs import schema_for_swagger_ui


def test_the_docs_page_loads_only_files_of_the_service(client: TestClient) -> None:
    page = client.get("/docs")
    assert page.status_code == 200
    references = re.findall(r'(?:src|href|url)\s*[=:]\s*["\']([^"\']+)["\']', page.text)
    assert references, page.text
    assert all(ref.startswith("/docs/") for ref in references), references
    for reference in references:
        assert client.get(reference).status_code == 200, reference


def test_an_asset_is_the_packaged_file(client: TestClient) -> None:
    served = client.get("/docs/assets/swagger-ui-bundle.js")
    assert served.status_code == 200
    assert served.headers["content-type"].startswith("text/javascript")
    assert served.content == (Path(swagger_ui_path) / "swagger-ui-bundle.js").read_bytes()


def test_only_the_page_s_files_are_served_and_only_for_reading(client: TestClient) -> None:
    assert client.get("/docs/assets/index.html").status_code == 404  # the bundle's petstore page
    assert client.get("/docs/assets/..%2F..%2F__init__.py").status_code == 404
    assert client.post("/docs/assets/swagger-ui.css").status_code in (403, 405)
    assert client.delete("/docs/assets/swagger-ui.css").status_code in (403, 405)
    assert client.head("/docs/assets/swagger-ui.css").status_code == 200


def test_the_guard_applies_to_the_docs(client: TestClient) -> None:
    foreign = client.get("/docs/assets/swagger-ui.css", headers={"Host": "evil.example"})
    assert foreign.status_code == 421
    assert client.get("/docs", headers={"Host": "evil.example"}).status_code == 421


def test_redoc_is_off(client: TestClient) -> None:
    assert client.get("/redoc").status_code == 404


def test_the_page_s_schema_says_the_same_in_openapi_3_0(client: TestClient) -> None:
    schema = client.get("/openapi.json").json()
    docs = client.get("/docs/openapi-3.0.json").json()
    assert schema["openapi"].startswith("3.1") and docs["openapi"] == "3.0.3"
    assert docs["paths"].keys() == schema["paths"].keys()
    seed = docs["components"]["schemas"]["SessionCreate"]["properties"]["seed"]
    # 3.1: anyOf [integer, null]; 3.0 says the same as a nullable integer
    assert seed["type"] == "integer" and seed["nullable"] is True and "anyOf" not in seed
    assert seed["minimum"] == 0


def test_the_conversion_of_3_1_spellings() -> None:
    schema = {
        "openapi": "3.1.0",
        "components": {
            "schemas": {
                "A": {
                    "properties": {
                        "kind": {"const": "sim"},
                        "note": {"anyOf": [{"type": "string"}, {"type": "null"}]},
                        "both": {"anyOf": [{"type": "string"}, {"type": "integer"}]},
                        "n": {"type": "integer", "examples": [3, 4]},
                    }
                }
            }
        },
    }
    properties = schema_for_swagger_ui(schema)["components"]["schemas"]["A"]["properties"]
    assert properties["kind"] == {"enum": ["sim"]}
    assert properties["note"] == {"type": "string", "nullable": True}
    assert properties["both"] == {"anyOf": [{"type": "string"}, {"type": "integer"}]}
    assert properties["n"] == {"type": "integer", "example": 3}
    assert schema["openapi"] == "3.1.0"  # the original is not changed
