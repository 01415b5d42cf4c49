"""The interactive API docs (`GET /docs`), served by the service itself, so they work offline.

FastAPI's own `/docs` page loads Swagger UI's script and style from a CDN, and is blank on a lab
machine without internet. This page loads them from the `swagger-ui-bundle` package, through
read-only routes under `/docs/assets/` (only the files the page needs; GET and HEAD; the guard
of `server.guard` applies to them as to every route).

The packaged Swagger UI (4.15) reads OpenAPI 3.0 documents only, and FastAPI writes 3.1. So the
page reads `/docs/openapi-3.0.json`: the service's schema (`/openapi.json`, unchanged for every
client) with its 3.1 spellings written the 3.0 way (`schema_for_swagger_ui`). ReDoc ships in no
installed package, so `/redoc` is off (FastAPI's would load it from a CDN).

    app = FastAPI(docs_url=None, redoc_url=None)
    app.include_router(api_docs.router)
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

from fastapi import APIRouter, HTTPException, Request
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse
from swagger_ui_bundle import swagger_ui_path  # type: ignore[import-untyped]

router = APIRouter(include_in_schema=False)

ASSETS_DIR = Path(swagger_ui_path)
"""Swagger UI's files as the `swagger-ui-bundle` package ships them."""

ASSETS: dict[str, str] = {
    "swagger-ui-bundle.js": "text/javascript",
    "swagger-ui.css": "text/css",
    "favicon-32x32.png": "image/png",
}
"""The only files served from it, with their media types."""

SWAGGER_UI_PARAMETERS: dict[str, Any] = {
    "dom_id": "#swagger-ui",
    "layout": "BaseLayout",
    "deepLinking": True,
    "showExtensions": True,
    "showCommonExtensions": True,
    "validatorUrl": None,  # no badge from validator.swagger.io: the page asks nothing outside
}
"""FastAPI's defaults, with the online validator off."""

ASSET_CACHE_SECONDS = 86_400
"""How long a browser may keep an asset (they change only with the package)."""


@router.get("/docs")
def swagger_ui(request: Request) -> HTMLResponse:
    """Swagger UI over the service's schema, every file from the service."""
    root = request.scope.get("root_path", "")
    return get_swagger_ui_html(
        openapi_url=f"{root}/docs/openapi-3.0.json",
        title=f"{request.app.title}: API docs",
        swagger_js_url=f"{root}/docs/assets/swagger-ui-bundle.js",
        swagger_css_url=f"{root}/docs/assets/swagger-ui.css",
        swagger_favicon_url=f"{root}/docs/assets/favicon-32x32.png",
        swagger_ui_parameters=SWAGGER_UI_PARAMETERS,
    )


@router.get("/docs/openapi-3.0.json")
def schema_for_docs(request: Request) -> JSONResponse:
    """The service's OpenAPI schema as Swagger UI 4 reads it (see the module docstring)."""
    return JSONResponse(schema_for_swagger_ui(request.app.openapi()))


@router.api_route("/docs/assets/{name}", methods=["GET", "HEAD"])
def asset(name: str) -> FileResponse:
    """One of Swagger UI's files (404 for any other name: nothing else of the folder is served)."""
    media_type = ASSETS.get(name)
    if media_type is None:
        raise HTTPException(404, f"no docs asset {name!r}; the docs page is GET /docs")
    headers = {"Cache-Control": f"public, max-age={ASSET_CACHE_SECONDS}"}
    return FileResponse(ASSETS_DIR / name, media_type=media_type, headers=headers)


def schema_for_swagger_ui(schema: dict[str, Any]) -> dict[str, Any]:
    """A copy of an OpenAPI 3.1 schema in the 3.0 spelling: `openapi` "3.0.3"; a schema that is
    `anyOf` one type and `null` becomes that type with `nullable: true`; `const` becomes a
    one-value `enum`; a list of `examples` in a schema becomes its first `example`. What 3.0
    cannot say (e.g. `null` among several types) is left as it is: Swagger UI still shows it."""
    converted: dict[str, Any] = _convert(copy.deepcopy(schema))
    converted["openapi"] = "3.0.3"
    return converted


def _convert(value: Any) -> Any:
    if isinstance(value, list):
        return [_convert(item) for item in value]
    if not isinstance(value, dict):
        return value
    value = {key: _convert(item) for key, item in value.items()}
    options = value.get("anyOf")
    if isinstance(options, list) and {"type": "null"} in options:
        others = [option for option in options if option != {"type": "null"}]
        if len(others) == 1:
            del value["anyOf"]
            value = {**others[0], **value, "nullable": True}
    if "const" in value and not isinstance(value["const"], dict) and "enum" not in value:
        value["enum"] = [value.pop("const")]
    examples = value.get("examples")
    if isinstance(examples, list) and "example" not in value:
        del value["examples"]
        if examples:
            value["example"] = examples[0]
    return value
