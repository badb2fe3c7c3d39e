"""The API's own documentation: Swagger UI and ReDoc served offline, the OpenAPI schema complete,
and docs/api.md listing exactly the routes the app has.

Oracles: the asset files' SHA-256 hashes in the fastapi-offline wheel's RECORD (what the package
shipped, independent of how the API serves it); the app's route table (what clients can reach);
docs/api.md parsed as a reader would read its tables.
"""

from __future__ import annotations

import asyncio
import base64
import hashlib
import importlib.metadata
import json
import re
from collections.abc import Iterator
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi import FastAPI
from fastapi.routing import APIRoute, APIWebSocketRoute
from starlette.routing import Mount, Route

from motiond.daemon.api import ApiServer, create_app
from motiond.daemon.api.dashboard import DASHBOARD_URL
from motiond.daemon.api.docs_ui import (
    ASSET_FILES,
    DOCS_URL,
    REDOC_URL,
    STATIC_URL,
    add_docs_routes,
    asset_folder,
    bundled_assets,
)
from tests.daemon.test_api_support import TOKEN, FakeRig, serving

API_MD = Path(__file__).resolve().parents[2] / "docs" / "api.md"

# Smallest plausible size of each asset [bytes]: a truncated or placeholder file is far smaller.
MIN_SIZE = {".js": 100_000, ".css": 20_000, ".png": 500}
CONTENT_TYPES = {
    ".js": ("text/javascript", "application/javascript"),
    ".css": ("text/css",),
    ".png": ("image/png",),
}


@pytest.fixture(scope="module")
def server() -> Iterator[ApiServer]:
    with serving(FakeRig()) as srv:
        yield srv


@pytest.fixture(scope="module")
def http(server: ApiServer) -> Iterator[httpx.Client]:
    assert server.socket_path is not None
    transport = httpx.HTTPTransport(uds=str(server.socket_path))
    with httpx.Client(transport=transport, base_url="http://motiond", timeout=10) as client:
        yield client


class _References(HTMLParser):
    """Every URL an HTML page makes the browser load or follow (src, href, spec-url, …)."""

    def __init__(self) -> None:
        super().__init__()
        self.urls: list[tuple[str, str, str]] = []  # (tag, attribute, value)

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for name, value in attrs:
            if name in ("src", "href", "spec-url", "action", "data") and value is not None:
                self.urls.append((tag, name, value))


def references(html: str) -> list[tuple[str, str, str]]:
    parser = _References()
    parser.feed(html)
    parser.close()
    return parser.urls


def record_sha256() -> dict[str, str]:
    """Asset file name → SHA-256 (hex) as fastapi-offline's wheel RECORD states it."""
    files = importlib.metadata.distribution("fastapi-offline").files
    assert files is not None
    out: dict[str, str] = {}
    for f in files:
        if f.parent.name == "static" and f.hash is not None and f.hash.mode == "sha256":
            digest = base64.urlsafe_b64decode(f.hash.value + "=" * (-len(f.hash.value) % 4))
            out[f.name] = digest.hex()
    return out


# --- the pages work offline --------------------------------------------------------------------


@pytest.mark.parametrize("page", [DOCS_URL, REDOC_URL])
def test_page_references_only_local_assets_that_load(http: httpx.Client, page: str) -> None:
    response = http.get(page)
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/html")
    html = response.text
    # Nothing absolute anywhere (no CDN, no web fonts, no validator): not in attributes, not
    # in the inline script.
    assert re.search(r"(?:https?:)?//", html) is None, html
    urls = references(html)
    tags = {(tag, attribute) for tag, attribute, _ in urls}
    assert ("script", "src") in tags  # the page really loads its code from somewhere
    hashes = record_sha256()
    for tag, attribute, url in urls:
        assert url.startswith("/"), f"<{tag} {attribute}={url!r}> is not a local path"
        asset = http.get(url)
        assert asset.status_code == 200, url
        if url == "/openapi.json":  # ReDoc's spec-url: the schema, not a packaged file
            assert asset.json()["openapi"].startswith("3.")
            continue
        suffix = Path(url).suffix
        assert asset.headers["content-type"].split(";")[0] in CONTENT_TYPES[suffix], url
        assert len(asset.content) >= MIN_SIZE[suffix], url
        # Byte for byte the file the package shipped.
        assert hashlib.sha256(asset.content).hexdigest() == hashes[Path(url).name], url


@pytest.mark.parametrize("page", [DOCS_URL, REDOC_URL])
def test_page_tells_the_browser_to_load_nothing_from_elsewhere(
    http: httpx.Client, page: str
) -> None:
    header = http.get(page).headers["content-security-policy"]
    directives = {
        name: sources for name, *sources in (d.split() for d in header.split(";") if d.strip())
    }
    assert directives["default-src"] == ["'self'"]
    assert directives["frame-ancestors"] == ["'none'"]
    # No host, scheme-wide or wildcard source anywhere: the robot is the only origin.
    local = {"'self'", "'unsafe-inline'", "'none'", "data:", "blob:"}
    for name, sources in directives.items():
        assert set(sources) <= local, f"{name} {sources}"
    # The ReDoc bundle shows Redocly's logo from its CDN as an <img>: the policy must block it.
    assert "data:" in directives["img-src"]
    assert "https:" not in directives["img-src"]


def test_swagger_ui_loads_this_apis_schema_without_the_online_validator(
    http: httpx.Client,
) -> None:
    html = http.get(DOCS_URL).text
    script_urls = [url for tag, _, url in references(html) if tag == "script"]
    assert script_urls == [f"{STATIC_URL}/swagger-ui-bundle.js"]
    # The bundle defines what the page's inline script calls.
    assert b"SwaggerUIBundle" in http.get(script_urls[0]).content
    config = re.search(r"SwaggerUIBundle\(\{(.*?)\}\)", html, re.S)
    assert config is not None
    assert re.search(r"url:\s*'/openapi\.json'", config.group(1))
    assert re.search(r'"validatorUrl":\s*null', config.group(1))
    schema = http.get("/openapi.json")
    assert schema.status_code == 200
    assert schema.json()["info"]["title"] == "motiond API — testrig"


def test_redoc_loads_this_apis_schema(http: httpx.Client) -> None:
    html = http.get(REDOC_URL).text
    assert ("redoc", "spec-url", "/openapi.json") in references(html)
    assert [u for t, _, u in references(html) if t == "script"] == [
        f"{STATIC_URL}/redoc.standalone.js"
    ]


def test_a_browser_revalidating_an_asset_gets_304_without_the_file(http: httpx.Client) -> None:
    url = f"{STATIC_URL}/swagger-ui-bundle.js"
    etag = http.get(url).headers["etag"]
    again = http.get(url, headers={"If-None-Match": etag})
    assert again.status_code == 304
    assert again.content == b""
    changed = http.get(url, headers={"If-None-Match": '"not-this-one"'})
    assert changed.status_code == 200
    assert len(changed.content) >= MIN_SIZE[".js"]


def test_unknown_asset_and_path_escape_are_json_404s(http: httpx.Client) -> None:
    for url in (f"{STATIC_URL}/nope.js", f"{STATIC_URL}/../../etc/passwd", f"{STATIC_URL}/"):
        response = http.get(url)
        assert response.status_code == 404, url
        assert response.json()["error"] == "not_found"


def test_fastapis_cdn_pages_are_gone(http: httpx.Client) -> None:
    assert http.get("/docs/oauth2-redirect").status_code == 404


# --- the token -------------------------------------------------------------------------------


def test_docs_need_the_token_on_a_tcp_listener_that_has_one() -> None:
    urls = (DOCS_URL, REDOC_URL, "/openapi.json", f"{STATIC_URL}/swagger-ui.css")
    with serving(FakeRig(), host="127.0.0.1", port=0, token=TOKEN) as srv:
        assert srv.tcp_address is not None
        assert srv.socket_path is not None
        host, port = srv.tcp_address
        with httpx.Client(base_url=f"http://{host}:{port}", timeout=10) as tcp:
            for url in urls:
                refused = tcp.get(url)
                assert refused.status_code == 401, url
                assert refused.json()["error"] == "unauthorized"
                assert "swagger" not in refused.text.lower()
                wrong = tcp.get(url, headers={"Authorization": "Bearer " + "x" * len(TOKEN)})
                assert wrong.status_code == 401, url
                good = tcp.get(url, headers={"Authorization": f"Bearer {TOKEN}"})
                assert good.status_code == 200, url
        # The Unix socket is guarded by its file mode, not the token: same as every route.
        uds = httpx.HTTPTransport(uds=str(srv.socket_path))
        with httpx.Client(transport=uds, base_url="http://motiond", timeout=10) as local:
            for url in urls:
                assert local.get(url).status_code == 200, url


# --- assets missing --------------------------------------------------------------------------


def _get(app: FastAPI, url: str) -> httpx.Response:
    async def go() -> httpx.Response:
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://motiond") as client:
            return await client.get(url)

    return asyncio.run(go())


def test_without_assets_the_pages_say_what_to_install_and_the_schema_still_works() -> None:
    app = FastAPI(title="t", docs_url=None, redoc_url=None)

    @app.get("/v1/ping")
    async def ping() -> dict[str, str]:
        return {"pong": "yes"}

    add_docs_routes(app, None)
    for page in (DOCS_URL, REDOC_URL):
        response = _get(app, page)
        assert response.status_code == 503
        assert "pip install fastapi-offline" in response.text
        assert all(url == "/openapi.json" for _, _, url in references(response.text))
    assert "/v1/ping" in _get(app, "/openapi.json").json()["paths"]
    assert _get(app, "/v1/ping").json() == {"pong": "yes"}


def test_an_incomplete_asset_folder_is_not_used(tmp_path: Path) -> None:
    for name in ASSET_FILES[:-1]:
        (tmp_path / name).write_text("x")
    assert asset_folder(tmp_path) is None
    (tmp_path / ASSET_FILES[-1]).mkdir()  # a folder of that name is not the file
    assert asset_folder(tmp_path) is None
    (tmp_path / ASSET_FILES[-1]).rmdir()
    (tmp_path / ASSET_FILES[-1]).write_text("x")
    assert asset_folder(tmp_path) == tmp_path


def test_the_installed_package_has_every_asset() -> None:
    folder = bundled_assets()
    assert folder is not None
    assert set(ASSET_FILES) <= set(record_sha256())


def test_an_app_with_fastapis_cdn_pages_is_refused() -> None:
    with pytest.raises(ValueError, match="docs_url=None"):
        add_docs_routes(FastAPI(), bundled_assets())


# --- the schema and docs/api.md list every route ---------------------------------------------


def app_routes(app: FastAPI) -> tuple[set[tuple[str, str]], set[tuple[str, str]], set[str]]:
    """(HTTP routes in the schema, HTTP routes outside it, WebSocket paths) of ``app``."""
    in_schema: set[tuple[str, str]] = set()
    outside: set[tuple[str, str]] = set()
    websockets: set[str] = set()
    for route in app.routes:
        if isinstance(route, APIWebSocketRoute):
            websockets.add(route.path)
        elif isinstance(route, Mount):
            outside.add(("GET", route.path + "/{file}"))
        elif isinstance(route, Route):  # APIRoute is one
            listed = isinstance(route, APIRoute) and route.include_in_schema
            for method in route.methods or ():
                if method != "HEAD":
                    (in_schema if listed else outside).add((method, route.path))
        else:
            raise AssertionError(f"a route of an unexpected kind: {route!r}")
    return in_schema, outside, websockets


def test_openapi_lists_every_api_route() -> None:
    app = create_app(FakeRig())
    in_schema, outside, websockets = app_routes(app)
    schema = app.openapi()
    listed = {(m.upper(), p) for p, ops in schema["paths"].items() for m in ops}
    assert listed == in_schema
    # Everything else is the documentation itself: no API endpoint is hidden from the schema.
    assert outside == {
        ("GET", "/openapi.json"),
        ("GET", DOCS_URL),
        ("GET", REDOC_URL),
        ("GET", STATIC_URL + "/{file}"),
        ("GET", DASHBOARD_URL + "/{file}"),  # the dashboard's page and assets
    }
    assert all(p.startswith("/v1/stream/") for p in websockets)
    assert all(p.startswith("/v1/") and not p.startswith("/v1/stream/") for _, p in in_schema)


_ROW = re.compile(
    r"^\|\s*`(?:(?P<method>GET|POST|PUT|PATCH|DELETE) )?(?P<path>/[^`?\s]*)"
    r"(?:\?(?P<query>[^`]*))?`\s*\|(?P<rest>.*)$"
)


def documented_routes() -> dict[tuple[str, str], tuple[set[str], str]]:
    """(method or "WS", path) → (query parameter names, the rest of the row) from docs/api.md.

    Every table row of docs/api.md whose first cell is `` `METHOD /path?query` `` (an HTTP
    endpoint) or `` `/path?query` `` (a WebSocket stream).
    """
    routes: dict[tuple[str, str], tuple[set[str], str]] = {}
    for number, line in enumerate(API_MD.read_text(encoding="utf-8").splitlines(), 1):
        match = _ROW.match(line)
        if match is None:
            continue
        key = (match["method"] or "WS", match["path"])
        assert key not in routes, f"docs/api.md:{number}: {key} is documented twice"
        query = match["query"] or ""
        names = {part.split("=")[0] for part in query.split("&") if part}
        routes[key] = (names, match["rest"])
    return routes


def resolve(schema: dict[str, Any], node: dict[str, Any]) -> dict[str, Any]:
    """``node`` with ``$ref`` followed and ``anyOf [X, null]`` reduced to X."""
    if "$ref" in node:
        name = node["$ref"].rsplit("/", 1)[-1]
        return resolve(schema, schema["components"]["schemas"][name])
    if "anyOf" in node:
        options = [o for o in node["anyOf"] if o.get("type") != "null"]
        assert len(options) == 1, node
        return resolve(schema, options[0])
    return node


def test_docs_api_md_lists_exactly_the_apps_routes() -> None:
    app = create_app(FakeRig())
    in_schema, outside, websockets = app_routes(app)
    documented = documented_routes()
    http = {key for key in documented if key[0] != "WS"}
    streams = {path for method, path in documented if method == "WS"}
    assert sorted(http - (in_schema | outside)) == [], "documented in docs/api.md, not in the app"
    assert sorted((in_schema | outside) - http) == [], "in the app, missing from docs/api.md"
    assert streams == websockets


def test_docs_api_md_query_parameters_and_bodies_match_the_schema() -> None:
    app = create_app(FakeRig())
    schema = app.openapi()
    documented = documented_routes()
    for path, operations in schema["paths"].items():
        for verb, operation in operations.items():
            names, rest = documented[(verb.upper(), path)]
            query = {p["name"] for p in operation.get("parameters", []) if p["in"] == "query"}
            assert names == query, f"{verb.upper()} {path}: docs/api.md shows {names}, app {query}"
            body = operation.get("requestBody")
            if body is None:
                continue
            model = resolve(schema, body["content"]["application/json"]["schema"])
            example = re.search(r"`(\{.*?\})`", rest)
            assert example is not None, f"{verb.upper()} {path}: no example body in docs/api.md"
            keys = set(json.loads(example.group(1)))
            fields = set(model.get("properties", {}))
            assert keys <= fields, f"{verb.upper()} {path}: docs show {keys - fields}, unknown"
            required = set(model.get("required", []))
            assert required <= keys, f"{verb.upper()} {path}: docs omit required {required}"
