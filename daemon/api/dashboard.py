"""The browser dashboard (docs/dashboard.md): its page and assets at ``/dashboard/``, and the
read-only routes it needs besides the rest of the API — the rig's URDF (``GET /v1/urdf``), the
behaviour machines' structure (``GET /v1/esm/machines``), its safety thresholds
(``GET /v1/safety``) and a clip's sampled joint trajectory
(``GET /v1/clips/{name}/trajectory``).

The page is plain files from the package folder :mod:`motiond.daemon.dashboard` (ES modules, no
build step; three.js, urdf-loader and uPlot vendored in ``vendor/``). Only the files listed when
the app starts are served, by exact name — no path from a request ever reaches the file system —
each with its ETag (a browser revalidates and gets 304), ``Cache-Control: no-cache`` and a
Content-Security-Policy that lets the page load nothing from anywhere but this API. The import
map (the only inline script) is allowed by its SHA-256 hash.

Every route here goes through the same middleware as the others (token or session cookie on a
TCP listener, the browser-origin guard, the body limit): the dashboard has no back door.
"""

from __future__ import annotations

import base64
import functools
import hashlib
import importlib.resources
import mimetypes
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated, Any

from fastapi import FastAPI, Query
from fastapi.responses import Response
from pydantic import BaseModel, ConfigDict, Field
from starlette.datastructures import Headers
from starlette.types import Receive, Scope, Send

from motiond.daemon.api.errors import ApiError, send_error
from motiond.daemon.rig_views import (
    MAX_RATE_HZ,
    MIN_RATE_HZ,
    RigViews,
    TrajectoryTooLong,
)
from motiond.daemon.service import RigService

if TYPE_CHECKING:
    from importlib.abc import Traversable  # importlib.resources.abc from Python 3.11 on

__all__ = [
    "DASHBOARD_PACKAGE",
    "DASHBOARD_URL",
    "ClipTrajectoryReply",
    "DashboardFiles",
    "MachineModel",
    "MachinesReply",
    "SafetyReply",
    "TransitionModel",
    "add_dashboard_routes",
    "content_security_policy",
    "dashboard_files",
]

DASHBOARD_URL = "/dashboard"
"""Where the page is served (``/dashboard/`` is ``index.html``)."""

DASHBOARD_PACKAGE = "motiond.daemon.dashboard"
"""The package whose folder holds the page and ``vendor/``."""

SERVED_SUFFIXES: dict[str, str] = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
}
"""The kinds of file the dashboard serves, with their Content-Type (licences and READMEs stay
in the package, not on the wire)."""

_IMPORT_MAP = re.compile(r'<script type="importmap">(.*?)</script>', re.DOTALL)


def content_security_policy(index_html: str) -> str:
    """The dashboard's Content-Security-Policy for its ``index.html`` text.

    Scripts and styles only from this API (the import map allowed by its hash: it must be
    inline), requests and WebSockets only to this API, no frames, forms, plug-ins or base URL.
    """
    scripts = ["'self'"]
    for block in _IMPORT_MAP.findall(index_html):
        digest = base64.b64encode(hashlib.sha256(block.encode()).digest()).decode()
        scripts.append(f"'sha256-{digest}'")
    return "; ".join(
        (
            "default-src 'none'",
            f"script-src {' '.join(scripts)}",
            "style-src 'self'",
            "img-src 'self' data: blob:",
            "connect-src 'self'",  # fetch and ws(s):// to this host only
            "base-uri 'none'",
            "form-action 'none'",
            "frame-ancestors 'none'",  # no page elsewhere may frame the rig's controls
        )
    )


@dataclass(frozen=True)
class _File:
    body: bytes
    content_type: str
    etag: str


class DashboardFiles:
    """The ASGI app serving the dashboard's files (mounted at :data:`DASHBOARD_URL`).

    Args:
        files: relative path (``vendor/uplot/dist/uPlot.esm.js``) → file; ``index.html``
            must be one.
    """

    def __init__(self, files: dict[str, bytes]) -> None:
        if "index.html" not in files:
            raise ValueError(f"the dashboard has no index.html (files: {sorted(files)})")
        self._files: dict[str, _File] = {}
        for name, body in files.items():
            suffix = "." + name.rpartition(".")[2]
            kind = SERVED_SUFFIXES.get(suffix) or mimetypes.guess_type(name)[0]
            etag = '"' + hashlib.sha256(body).hexdigest()[:32] + '"'
            self._files[name] = _File(body, kind or "application/octet-stream", etag)
        self.csp = content_security_policy(files["index.html"].decode("utf-8"))

    @property
    def names(self) -> tuple[str, ...]:
        """Every file served, relative to :data:`DASHBOARD_URL`."""
        return tuple(self._files)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            return
        if scope["method"] not in ("GET", "HEAD"):
            await send_error(send, 405, "method_not_allowed", "the dashboard's files are GET only")
            return
        name = scope["path"][len(scope.get("root_path", "")) :].lstrip("/") or "index.html"
        entry = self._files.get(name)
        if entry is None:
            await send_error(
                send,
                404,
                "not_found",
                f"no dashboard file {name!r}: the page is {DASHBOARD_URL}/ and loads its own files",
            )
            return
        headers = [
            (b"content-type", entry.content_type.encode()),
            (b"etag", entry.etag.encode()),
            (b"cache-control", b"no-cache"),  # revalidate by ETag: a new daemon, new files
            (b"x-content-type-options", b"nosniff"),
            (b"content-security-policy", self.csp.encode()),
            (b"referrer-policy", b"no-referrer"),
        ]
        inm = Headers(scope=scope).get("if-none-match", "")
        if entry.etag in [t.strip() for t in inm.split(",")]:
            await send({"type": "http.response.start", "status": 304, "headers": headers})
            await send({"type": "http.response.body", "body": b""})
            return
        headers.append((b"content-length", str(len(entry.body)).encode()))
        await send({"type": "http.response.start", "status": 200, "headers": headers})
        body = b"" if scope["method"] == "HEAD" else entry.body
        await send({"type": "http.response.body", "body": body})


def _walk(folder: Traversable, prefix: str, out: dict[str, bytes]) -> None:
    for entry in folder.iterdir():
        if entry.is_dir():
            _walk(entry, f"{prefix}{entry.name}/", out)
        elif "." + entry.name.rpartition(".")[2] in SERVED_SUFFIXES:
            out[prefix + entry.name] = entry.read_bytes()


def dashboard_files() -> dict[str, bytes]:
    """The page's files from the installed package (a folder or inside a zip alike).

    Raises:
        FileNotFoundError: the package has no ``index.html`` (a broken install).
    """
    files: dict[str, bytes] = {}
    _walk(importlib.resources.files(DASHBOARD_PACKAGE), "", files)
    if "index.html" not in files:
        raise FileNotFoundError(
            f"{DASHBOARD_PACKAGE} has no index.html: reinstall motiond (the wheel ships it)"
        )
    return files


@functools.cache
def _served() -> DashboardFiles:
    """The installed files, read and hashed once per process (every app serves the same)."""
    return DashboardFiles(dashboard_files())


# --- the typed answers -------------------------------------------------------------------------


class TransitionModel(BaseModel):
    """One transition of a machine."""

    model_config = ConfigDict(extra="forbid")
    source: str = Field(description="the state it leaves")
    target: str = Field(description="the state it enters")
    label: str = Field(
        description="the transition as written; the transition log's label when it fires"
    )
    event: str | None = Field(description="what it synchronises on (a client event, …) or null")
    where: str = Field(description="file:line in the rig config")


class MachineModel(BaseModel):
    """One machine of the behaviour network."""

    model_config = ConfigDict(extra="forbid")
    name: str
    initial: str
    states: list[str] = Field(description="in declaration order (leaves of composite states)")
    final: list[str]
    transitions: list[TransitionModel]


class MachinesReply(BaseModel):
    """The behaviour network's machines, to draw as diagrams."""

    model_config = ConfigDict(extra="forbid")
    machines: list[MachineModel]


class ClipTrajectoryReply(BaseModel):
    """A clip's joint trajectory, sampled (``motiond export``'s samples)."""

    model_config = ConfigDict(extra="forbid")
    clip: str
    duration: float = Field(description="[s]")
    rate_hz: float | None = Field(
        description="the sampling rate asked [Hz]; null: the clip's own samples (a planned "
        "clip) or every 10 ms (a keyframe clip)"
    )
    joints: list[str] = Field(description="the columns, virtual joints included")
    virtual: list[str] = Field(description="the joints of `joints` no servo drives")
    times: list[float] = Field(description="sample times [s], the first 0, the last the duration")
    positions: list[list[float]] = Field(description="per sample, per joint [rad | m]")


class SafetyReply(BaseModel):
    """The rig's derating and shutdown thresholds (``safety:``), for the servo health panel."""

    model_config = ConfigDict(extra="forbid")
    temperature_derate: float = Field(description="above this torque limits shrink [°C]")
    temperature_shutdown: float = Field(description="at or above this the joint is disabled [°C]")
    voltage_low_derate: float = Field(description="below this torque limits shrink [V]")
    voltage_low_shutdown: float = Field(description="at or below this the rig stops [V]")
    voltage_high_shutdown: float = Field(description="at or above this the rig stops [V]")
    derate_floor: float = Field(description="the smallest derating factor before shutdown")
    stale_after: float = Field(description="data older than this holds the joint [s]")


def _views(service: RigService) -> RigViews:
    getter = getattr(service, "rig_views", None)
    views: RigViews | None = getter() if callable(getter) else None
    if views is None:
        raise ApiError(
            503,
            "unavailable",
            "this service keeps no view of the rig's files (URDF, machines, clips): it is not "
            "a daemon started by motiond",
        )
    return views


def add_dashboard_routes(app: FastAPI, service: RigService) -> DashboardFiles:
    """Add the dashboard's page (``/dashboard/``) and its read-only routes to ``app``.

    Args:
        app: the API application (its middleware guards these routes like every other).
        service: the control loop; its ``rig_views()`` (a :class:`RigViews`) answers the URDF,
            machines and trajectory routes (503 when it has none).

    Returns:
        The mounted file server (its ``csp`` and ``names``).
    """
    files = _served()
    app.mount(DASHBOARD_URL, files, name="dashboard")

    @app.get(
        "/v1/urdf",
        response_class=Response,
        responses={
            200: {"content": {"application/xml": {}}, "description": "the rig's URDF"},
            404: {"description": "the rig has no kinematics: section"},
        },
        tags=["rig"],
    )
    def get_urdf() -> Response:  # not async: the first call builds the URDF off the event loop
        """The rig's URDF, exactly as ``motiond urdf CONFIG`` writes it: links named by their
        joints with inertias and simple shapes, joints with limits, virtual joints as joints."""
        try:
            text = _views(service).urdf()
        except ValueError as exc:
            reason = f"the rig's kinematics no longer load: {exc}"
            raise ApiError(503, "unavailable", reason) from exc
        if text is None:
            raise ApiError(
                404, "not_found", "the rig has no kinematics: section (docs/local-control.md)"
            )
        return Response(text, media_type="application/xml")

    @app.get(
        "/v1/urdf/meshes/{index}/{name}",
        response_class=Response,
        responses={
            200: {"description": "a mesh file the rig's URDF draws a link with (STL, COLLADA)"},
            404: {"description": "no mesh served under that name"},
        },
        tags=["rig"],
    )
    def get_mesh(index: int, name: str) -> Response:  # not async: reads a file
        """A mesh of the rig's own URDF file, by the name ``GET /v1/urdf`` gives it (only the
        files that URDF names are served: an index, never a path from the request)."""
        try:
            mesh = _views(service).mesh(f"{index}/{name}")
        except ValueError as exc:
            reason = f"the rig's kinematics no longer load: {exc}"
            raise ApiError(503, "unavailable", reason) from exc
        if mesh is None:
            raise ApiError(404, "not_found", f"no mesh {index}/{name} (GET /v1/urdf names them)")
        try:
            body = mesh.path.read_bytes()
        except OSError as exc:
            raise ApiError(404, "not_found", f"mesh {index}/{name}: {exc.strerror}") from exc
        return Response(body, media_type=mesh.media_type, headers={"cache-control": "no-cache"})

    @app.get("/v1/safety", response_model=SafetyReply, tags=["rig"])
    async def get_safety() -> SafetyReply:
        """The rig's derating and shutdown thresholds: temperature and voltage against which
        the servos' readings are judged, the derating floor and when data is stale."""
        s = _views(service).safety()
        return SafetyReply(
            temperature_derate=s.temperature_derate,
            temperature_shutdown=s.temperature_shutdown,
            voltage_low_derate=s.voltage_low_derate,
            voltage_low_shutdown=s.voltage_low_shutdown,
            voltage_high_shutdown=s.voltage_high_shutdown,
            derate_floor=s.derate_floor,
            stale_after=s.stale_after,
        )

    @app.get(
        "/v1/esm/machines",
        response_model=MachinesReply,
        responses={404: {"description": "the rig runs no network"}},
        tags=["esm"],
    )
    async def get_machines() -> MachinesReply:
        """Every machine of the behaviour network: states, initial and final states, and every
        transition (source, target, label as written, event, file:line) — to draw it."""
        machines = _views(service).machines()
        if not machines:
            raise ApiError(404, "not_found", "the rig runs no behaviour network (no behaviour:)")
        return MachinesReply(
            machines=[
                MachineModel(
                    name=m.name,
                    initial=m.initial,
                    states=list(m.states),
                    final=list(m.final),
                    transitions=[
                        TransitionModel(
                            source=t.source,
                            target=t.target,
                            label=t.label,
                            event=t.event,
                            where=t.where,
                        )
                        for t in m.transitions
                    ],
                )
                for m in machines
            ]
        )

    @app.get(
        "/v1/clips/{name}/trajectory",
        response_model=ClipTrajectoryReply,
        responses={
            404: {"description": "no such clip"},
            422: {"description": "rate out of range, or too many samples"},
        },
        tags=["rig"],
    )
    def get_clip_trajectory(  # not async: FastAPI runs it off the event loop (streams go on)
        name: str,
        rate: Annotated[
            float | None,
            Query(
                ge=MIN_RATE_HZ,
                le=MAX_RATE_HZ,
                description="samples per second [Hz]; omitted: as motiond export samples it",
            ),
        ] = None,
    ) -> ClipTrajectoryReply:
        """A clip of the rig sampled in time — every joint it moves, virtual ones included
        (Luxo's base translations) — for previews; at most 20 000 samples."""
        views = _views(service)
        try:
            trajectory, duration = views.clip_trajectory(name, rate)
        except KeyError:
            clips = ", ".join(views.clips) or "none"
            raise ApiError(404, "not_found", f"no clip {name!r} (clips: {clips})", "name") from None
        except TrajectoryTooLong as exc:
            raise ApiError(422, "invalid_request", str(exc), "rate") from exc
        servo = set(views.servo_joints())
        body: dict[str, Any] = {
            "clip": name,
            "duration": duration,
            "rate_hz": rate,
            "joints": list(trajectory.names),
            "virtual": [j for j in trajectory.names if j not in servo],
            "times": trajectory.times.tolist(),
            "positions": trajectory.positions.tolist(),
        }
        return ClipTrajectoryReply.model_validate(body)

    return files
