"""The dashboard's page and its read-only routes, served by a real API server over the daemon's
own service (a :class:`LoopService` with Luxo's :class:`RigViews`, as ``runner.run`` builds it).

Oracles: the vendored files' SHA-256 recorded in ``vendor/README.md`` when they were copied from
the npm tarballs; the page's module graph walked as a browser resolves it (relative URLs and
the import map), every file fetched; the import map's hash computed here; ``motiond urdf`` and
``motiond export`` run through the CLI (their output is what the routes must equal); yourdfpy
parsing the URDF; the Mermaid diagram's edges for the machines; the rig YAML for the safety
thresholds.
"""

from __future__ import annotations

import base64
import csv
import hashlib
import io
import json
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from posixpath import dirname, normpath
from typing import Any

import httpx
import numpy as np
import pytest
import yaml

from motiond.controllers.motion.clip import Interpolation, KeyframeClip
from motiond.daemon import cli
from motiond.daemon.api import ApiServer, ApiSettings
from motiond.daemon.api.dashboard import DASHBOARD_URL
from motiond.daemon.behaviour import RigBehaviour, load_behaviour
from motiond.daemon.loop_service import LoopService
from motiond.daemon.rig_loader import load_rig_file
from motiond.daemon.rig_views import MAX_TRAJECTORY_SAMPLES, RigViews, TrajectoryTooLong
from motiond.daemon.rigs import resolve_config
from motiond.daemon.runner import _diagram, rig_info
from tests.daemon.test_api_support import short_tmp

yourdfpy = pytest.importorskip("yourdfpy")

DASHBOARD = Path(__file__).resolve().parents[2] / "daemon" / "dashboard"
TOKEN = "dashboard-test-token-0123456789"


@contextmanager
def luxo_api(**settings: Any) -> Iterator[ApiServer]:
    """Luxo's API over a LoopService with its RigViews (no loop runs: these routes read the rig's
    files, never the loop)."""
    rig = load_rig_file(resolve_config("luxo"))
    behaviour = load_behaviour(rig)
    service = LoopService(rig_info(rig, behaviour), _diagram(behaviour))
    service.attach_rig_views(RigViews(rig, behaviour))
    with short_tmp() as tmp:
        server = ApiServer(service, ApiSettings(socket=tmp / "rig.sock", **settings))
        server.start()
        try:
            yield server
        finally:
            server.stop()


@pytest.fixture(scope="module")
def http() -> Iterator[httpx.Client]:
    with luxo_api() as server:
        assert server.socket_path is not None
        transport = httpx.HTTPTransport(uds=str(server.socket_path))
        with httpx.Client(transport=transport, base_url="http://motiond", timeout=30) as client:
            yield client


# --- the page and its files --------------------------------------------------------------------

_IMPORT = re.compile(r"""(?:^|[;\s])(?:import|export)\s[^'"`;]*?from\s*['"]([^'"]+)['"]""", re.M)
_BARE_IMPORT = re.compile(r"""^\s*import\s*['"]([^'"]+)['"]""", re.M)
_DYNAMIC_IMPORT = re.compile(r"""\bimport\(\s*['"]([^'"]+)['"]\s*\)""")
_REF = re.compile(r"""<(?:script|link)\b[^>]*?\b(?:src|href)="([^"]+)"[^>]*>""")
_MAP = re.compile(r'<script type="importmap">(.*?)</script>', re.S)


def resolve(specifier: str, importer: str, imports: dict[str, str]) -> str:
    """A module specifier as the browser resolves it, relative to /dashboard/ (bare ones by the
    import map's exact or prefix entries; prefix entries end with /)."""
    if specifier.startswith(("./", "../", "/")):
        return normpath(f"{dirname(importer)}/{specifier}").lstrip("/")
    if specifier in imports:
        return normpath(imports[specifier]).lstrip("/")
    for prefix, target in imports.items():
        if prefix.endswith("/") and specifier.startswith(prefix):
            return normpath(target + specifier[len(prefix) :]).lstrip("/")
    raise AssertionError(f"{importer}: {specifier!r} resolves to nothing (import map: {imports})")


def test_the_page_sets_a_csp_that_allows_only_this_api_and_its_import_map(
    http: httpx.Client,
) -> None:
    page = http.get(f"{DASHBOARD_URL}/")
    assert page.status_code == 200
    assert page.headers["content-type"].startswith("text/html")
    csp = {
        part.split()[0]: part.split()[1:]
        for part in page.headers["content-security-policy"].split("; ")
    }
    blocks = _MAP.findall(page.text)
    assert len(blocks) == 1
    digest = base64.b64encode(hashlib.sha256(blocks[0].encode()).digest()).decode()
    assert csp["default-src"] == ["'none'"]
    assert sorted(csp["script-src"]) == sorted(["'self'", f"'sha256-{digest}'"])
    assert csp["connect-src"] == ["'self'"]  # fetch and WebSockets to this API only
    assert csp["style-src"] == ["'self'"]
    assert csp["frame-ancestors"] == ["'none'"]
    assert "'unsafe-inline'" not in page.headers["content-security-policy"]
    assert "'unsafe-eval'" not in page.headers["content-security-policy"]
    assert page.headers["x-content-type-options"] == "nosniff"
    # No inline handler or style attribute would run under that CSP: none is written.
    assert not re.search(r"\son[a-z]+=|\sstyle=", page.text)


def test_every_file_the_page_loads_is_served_with_its_type(http: httpx.Client) -> None:
    index = http.get(f"{DASHBOARD_URL}/").text
    imports: dict[str, str] = json.loads(_MAP.findall(index)[0])["imports"]
    # The page's own references are URLs relative to /dashboard/ (none may name another host).
    refs = _REF.findall(index)
    assert all(":" not in ref or ref.startswith("data:") for ref in refs), refs
    pending = [normpath(ref) for ref in refs if not ref.startswith("data:")]
    seen: set[str] = set()
    types = {".js": "text/javascript", ".css": "text/css"}
    while pending:
        name = pending.pop()
        if name in seen:
            continue
        seen.add(name)
        response = http.get(f"{DASHBOARD_URL}/{name}")
        assert response.status_code == 200, name
        suffix = Path(name).suffix
        assert response.headers["content-type"].startswith(types[suffix]), name
        assert response.headers["content-security-policy"]
        if suffix == ".js":
            text = re.sub(r"/\*.*?\*/", "", response.text, flags=re.S)  # comments import nothing
            text = re.sub(r"^\s*//.*$", "", text, flags=re.M)
            for pattern in (_IMPORT, _BARE_IMPORT, _DYNAMIC_IMPORT):
                for spec in pattern.findall(text):
                    assert not re.match(r"^[a-z]+:", spec), f"{name} imports {spec} from elsewhere"
                    pending.append(resolve(spec, name, imports))
    # The page's own modules, three.js (module and core), urdf-loader and uPlot are all reached.
    assert {
        "dashboard.js",
        "dashboard.css",
        "view3d.js",
        "vendor/three/build/three.module.js",
        "vendor/three/build/three.core.js",
        "vendor/urdf-loader/src/URDFLoader.js",
        "vendor/urdf-loader/src/URDFClasses.js",
        "vendor/uplot/dist/uPlot.esm.js",
        "vendor/uplot/dist/uPlot.min.css",
    } <= seen


def test_vendored_files_are_the_npm_packages_files() -> None:
    """Every vendored file hashes to what vendor/README.md recorded from the npm tarballs, and
    each library keeps its licence."""
    readme = (DASHBOARD / "vendor" / "README.md").read_text(encoding="utf-8")
    recorded = dict(re.findall(r"^\| `([^`]+)` \| `([0-9a-f]{64})` \|$", readme, re.M))
    files = {
        p.relative_to(DASHBOARD / "vendor").as_posix()
        for p in (DASHBOARD / "vendor").rglob("*")
        if p.suffix in (".js", ".css")
    }
    assert set(recorded) == files
    for name, digest in recorded.items():
        assert hashlib.sha256((DASHBOARD / "vendor" / name).read_bytes()).hexdigest() == digest
    for library in ("three", "urdf-loader", "uplot"):
        licence = (DASHBOARD / "vendor" / library / "LICENSE").read_text(encoding="utf-8")
        assert ("MIT License" in licence) or ("Apache License" in licence), library


def test_a_reload_revalidates_by_etag(http: httpx.Client) -> None:
    url = f"{DASHBOARD_URL}/vendor/three/build/three.core.js"
    first = http.get(url)
    assert first.status_code == 200
    assert first.headers["cache-control"] == "no-cache"
    again = http.get(url, headers={"If-None-Match": first.headers["etag"]})
    assert again.status_code == 304
    assert again.content == b""
    other = http.get(url, headers={"If-None-Match": '"something-else"'})
    assert other.status_code == 200
    assert other.content == first.content


@pytest.mark.parametrize(
    "path",
    [
        "/dashboard/../../pyproject.toml",
        "/dashboard/%2e%2e/api/dashboard.py",
        "/dashboard/..%2f..%2fpyproject.toml",
        "/dashboard/%2fetc%2fpasswd",
        "/dashboard//etc/passwd",
        "/dashboard/__init__.py",  # in the package, not a page file
        "/dashboard/vendor/urdf-loader/LICENSE",
        "/dashboard/vendor/README.md",
        "/dashboard/nope.js",
        "/dashboard/vendor/",
    ],
)
def test_nothing_outside_the_page_files_is_served(http: httpx.Client, path: str) -> None:
    # The raw path goes on the wire as written (httpx would normalise "..").
    request = http.build_request("GET", "http://motiond/")
    request.url = request.url.copy_with(raw_path=path.encode())
    response = http.send(request)
    assert response.status_code == 404, (path, response.status_code, response.text[:200])
    assert response.json()["error"] == "not_found"


def test_the_dashboard_and_its_routes_need_the_token_like_every_route() -> None:
    with luxo_api(host="127.0.0.1", port=0, token=TOKEN) as server:
        assert server.tcp_address is not None
        host, port = server.tcp_address[:2]
        base = f"http://{host}:{port}"
        with httpx.Client(base_url=base, timeout=30) as client:
            for path in ("/dashboard/", "/dashboard/dashboard.js", "/v1/urdf", "/v1/safety"):
                assert client.get(path).status_code == 401, path
                authorised = client.get(path, headers={"Authorization": f"Bearer {TOKEN}"})
                assert authorised.status_code == 200, path
            # A page of another origin can read nothing that acts, and cannot open a stream's
            # handshake: the guard sits in front of the dashboard's routes too.
            foreign = client.post(
                "/v1/estop",
                json={},
                headers={"Authorization": f"Bearer {TOKEN}", "Origin": "http://evil.example"},
            )
            assert foreign.status_code == 403
            assert foreign.json()["error"] == "forbidden_origin"


# --- GET /v1/urdf ------------------------------------------------------------------------------


def test_urdf_is_what_motiond_urdf_writes_and_yourdfpy_loads(
    http: httpx.Client, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    response = http.get("/v1/urdf")
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("application/xml")
    assert cli.main(["urdf", "luxo"]) == 0
    assert response.text == capsys.readouterr().out
    path = tmp_path / "luxo.urdf"
    path.write_text(response.text, encoding="utf-8")
    robot = yourdfpy.URDF.load(str(path), load_meshes=False, build_collision_scene_graph=False)
    movable = set(robot.actuated_joint_names)
    info = http.get("/v1/info").json()
    assert {j["name"] for j in info["joints"]} <= movable
    assert {"base_x", "base_y", "base_z"} <= movable  # the virtual joints the view animates


def test_a_rig_without_kinematics_has_no_urdf(tmp_path: Path) -> None:
    source = resolve_config("luxo").read_text(encoding="utf-8")
    bare = tmp_path / "bare.yaml"
    bare.write_text(source.split("\nkinematics:", 1)[0] + "\n", encoding="utf-8")
    rig = load_rig_file(bare)
    assert RigViews(rig, RigBehaviour()).urdf() is None


# --- GET /v1/clips/{name}/trajectory -----------------------------------------------------------


def exported(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[list[str], np.ndarray]:
    """``motiond export luxo ...``'s joint CSV: (columns without t, rows with t first)."""
    assert cli.main(["export", "luxo", *argv]) == 0
    rows = list(csv.reader(io.StringIO(capsys.readouterr().out)))
    return rows[0][1:], np.array(rows[1:], dtype=float)


@pytest.mark.parametrize(("clip", "rate"), [("jump", 50.0), ("jump", None), ("hop", None)])
def test_trajectory_is_motiond_exports_samples(
    http: httpx.Client, capsys: pytest.CaptureFixture[str], clip: str, rate: float | None
) -> None:
    query = "" if rate is None else f"?rate={rate:g}"
    reply = http.get(f"/v1/clips/{clip}/trajectory{query}")
    assert reply.status_code == 200, reply.text
    body = reply.json()
    step = [] if rate is None else ["--step", repr(1.0 / rate)]
    columns, table = exported(capsys, clip, *step)
    assert body["joints"] == columns
    np.testing.assert_allclose(body["times"], table[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(body["positions"], table[:, 1:], rtol=0, atol=1e-12)
    assert body["duration"] == pytest.approx(table[-1, 0], abs=1e-12)
    assert body["rate_hz"] == rate
    info = http.get("/v1/info").json()
    servo = {j["name"] for j in info["joints"]}
    assert body["virtual"] == [j for j in columns if j not in servo]


def test_jump_moves_the_virtual_base_the_view_animates(http: httpx.Client) -> None:
    body = http.get("/v1/clips/jump/trajectory?rate=100").json()
    assert "base_z" in body["virtual"]
    z = np.array(body["positions"])[:, body["joints"].index("base_z")]
    assert z.max() - z.min() > 0.005  # the lamp leaves the table by more than 5 mm


def test_unknown_clip_is_a_404_naming_the_clips(http: httpx.Client) -> None:
    reply = http.get("/v1/clips/moonwalk/trajectory")
    assert reply.status_code == 404
    assert reply.json()["error"] == "not_found"
    assert "hop" in reply.json()["reason"]


@pytest.mark.parametrize("rate", ["0.5", "1001", "nan", "fast"])
def test_a_rate_out_of_range_is_refused(http: httpx.Client, rate: str) -> None:
    reply = http.get(f"/v1/clips/hop/trajectory?rate={rate}")
    assert reply.status_code == 422
    assert reply.json()["field"] == "rate"


def test_a_trajectory_is_bounded_in_size() -> None:
    rig = load_rig_file(resolve_config("luxo"))
    long_clip = KeyframeClip(
        ("shoulder",),
        np.array([0.0, 30.0]),
        np.array([[0.0], [0.1]]),
        [Interpolation.CUBIC],
        name="long",
    )
    views = RigViews(rig, RigBehaviour(clips={"long": long_clip}))
    with pytest.raises(TrajectoryTooLong, match=f"{MAX_TRAJECTORY_SAMPLES}") as refused:
        views.clip_trajectory("long", 1000.0)  # 30 001 samples
    fits = refused.value.max_rate_hz
    trajectory, _ = views.clip_trajectory("long", fits)
    assert trajectory.times.size <= MAX_TRAJECTORY_SAMPLES
    assert f"{MAX_TRAJECTORY_SAMPLES}" in str(refused.value)


# --- GET /v1/esm/machines, GET /v1/safety --------------------------------------------------------


def test_machines_have_the_diagrams_states_and_edges(http: httpx.Client) -> None:
    machines = http.get("/v1/esm/machines").json()["machines"]
    mermaid = http.get("/v1/esm/diagram?format=mermaid").text
    assert [m["name"] for m in machines] == ["lamp"]
    lamp = machines[0]
    states = set(re.findall(r'state "([^"]+)" as lamp_', mermaid))
    assert set(lamp["states"]) == states
    assert re.search(rf"\[\*\] --> lamp_{lamp['initial']}\b", mermaid)
    edges = set(re.findall(r"^\s*lamp_(\w+) --> lamp_(\w+)", mermaid, re.M))
    assert {(t["source"], t["target"]) for t in lamp["transitions"]} == edges
    # Each label is the transition as written, which the transition log reports when it fires.
    nod = [t for t in lamp["transitions"] if t["event"] == "nod"]
    assert len(nod) == 1
    assert nod[0]["label"].startswith("Idle -> Nodding on nod")
    assert re.search(r"luxo\.yaml:\d+$", nod[0]["where"])


def test_safety_is_the_rigs_thresholds(http: httpx.Client) -> None:
    safety = yaml.safe_load(resolve_config("luxo").read_text(encoding="utf-8"))["safety"]

    def number(text: str) -> float:
        return float(str(text).split()[0])

    reply = http.get("/v1/safety").json()
    assert reply["temperature_derate"] == number(safety["temperature"]["derate"])
    assert reply["temperature_shutdown"] == number(safety["temperature"]["shutdown"])
    assert reply["voltage_low_derate"] == number(safety["voltage"]["derate_below"])
    assert reply["voltage_low_shutdown"] == number(safety["voltage"]["shutdown_below"])
    assert reply["voltage_high_shutdown"] == number(safety["voltage"]["shutdown_above"])
    assert reply["derate_floor"] == safety["derate_floor"]


def test_a_service_without_rig_views_answers_503_not_a_guess() -> None:
    from tests.daemon.test_api_support import FakeRig, serving

    with serving(FakeRig()) as server:
        assert server.socket_path is not None
        transport = httpx.HTTPTransport(uds=str(server.socket_path))
        with httpx.Client(transport=transport, base_url="http://motiond", timeout=30) as client:
            for path in ("/v1/urdf", "/v1/esm/machines", "/v1/clips/nod/trajectory", "/v1/safety"):
                reply = client.get(path)
                assert reply.status_code == 503, path
                assert reply.json()["error"] == "unavailable"
            assert client.get("/dashboard/").status_code == 200
