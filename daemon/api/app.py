"""The FastAPI application: every endpoint of the API over one :class:`RigService`.

The endpoints only call the service's non-blocking methods: ``info()``, ``snapshot()``,
``submit()`` (whose future is awaited without blocking, bounded by a timeout), ``events_since()``
and ``diagram()``. A command is first checked by :func:`~motiond.daemon.service.validate` against
the rig's description, so a malformed or unsafe request never reaches the loop.
"""

from __future__ import annotations

import asyncio
import inspect
from collections.abc import Awaitable, Callable
from typing import Annotated, Any, Literal

from fastapi import FastAPI, Query
from fastapi.responses import PlainTextResponse

from motiond.daemon.api.dashboard import add_dashboard_routes
from motiond.daemon.api.docs_ui import add_docs_routes, bundled_assets
from motiond.daemon.api.errors import ApiError, install_error_handlers
from motiond.daemon.api.models import COMMAND_ROUTES, CommandRoute, ErrorResponse, OutcomeResponse
from motiond.daemon.api.openapi import describe_rig
from motiond.daemon.api.streams import add_stream_routes
from motiond.daemon.behaviour_live import HISTORY_SIZE, BehaviourLive
from motiond.daemon.kinds import FAULT_LOG_KINDS
from motiond.daemon.loop_service import MOTIONS_RETAINED
from motiond.daemon.service import (
    Command,
    CommandOutcome,
    EventLogEntry,
    RequestRejected,
    RigService,
    validate,
)
from motiond.daemon.telemetry import (
    EsmReply,
    FaultsReply,
    JointEntry,
    JointsReply,
    LogEntryModel,
    LogResponse,
    MotionRecord,
    RigInfoResponse,
    Status,
)

__all__ = ["create_app", "read_log"]

_ERRORS: dict[int | str, dict[str, Any]] = {
    code: {"model": ErrorResponse, "description": text}
    for code, text in {
        409: "the control loop refused the command in its present state (reason given)",
        422: "invalid or unsafe request (field and reason given); nothing changed",
        503: "the control loop is not taking commands",
        504: "the loop did not decide in time; the command may still take effect",
    }.items()
}


def read_log(
    service: RigService, since: int | None, kinds: frozenset[str] | None = None
) -> tuple[int, int, list[EventLogEntry]]:
    """Log entries after ``since`` (None: every retained entry) of the given kinds.

    Returns:
        (newest seq, how many entries after ``since`` are no longer retained, entries).
    """
    newest, entries = service.events_since(-1 if since is None else since)
    missed = 0
    if since is not None and since < newest:
        first = entries[0].seq if entries else newest + 1
        missed = max(0, first - since - 1)
    selected = [e for e in entries if kinds is None or e.kind in kinds]
    return newest, missed, selected


def _endpoint(
    route: CommandRoute, decide: Callable[[Command], Awaitable[OutcomeResponse]]
) -> Callable[..., Awaitable[OutcomeResponse]]:
    """The endpoint of ``route``: its body (typed by ``route.request``, FastAPI reads the
    signature) as the loop command, decided by ``decide``."""

    async def endpoint(request: Any = None) -> OutcomeResponse:
        return await decide(route.to_command(request))

    body = route.request | None if route.body_optional else route.request
    default = None if route.body_optional else inspect.Parameter.empty
    parameter = inspect.Parameter(
        "request", inspect.Parameter.POSITIONAL_OR_KEYWORD, default=default, annotation=body
    )
    endpoint.__signature__ = inspect.Signature(  # type: ignore[attr-defined]
        [parameter], return_annotation=OutcomeResponse
    )
    return endpoint


async def _decide(service: RigService, command: Command, timeout: float) -> OutcomeResponse:
    """Validate ``command``, hand it to the loop and wait (without blocking) for its outcome."""
    info = service.info()
    try:
        validate(command, info)
    except RequestRejected as exc:
        raise ApiError(422, "invalid_request", exc.reason, exc.field) from exc
    try:
        future = service.submit(command)
    except RequestRejected as exc:
        raise ApiError(422, "invalid_request", exc.reason, exc.field) from exc
    except Exception as exc:
        raise ApiError(
            503, "unavailable", f"the control loop is not taking commands: {exc}"
        ) from exc
    try:
        # shield: a timeout or a vanished client must not cancel the loop's future under it.
        outcome: CommandOutcome = await asyncio.wait_for(
            asyncio.shield(asyncio.wrap_future(future)), timeout
        )
    except asyncio.TimeoutError as exc:
        raise ApiError(
            504,
            "timeout",
            f"the control loop did not decide within {timeout:g} s (it runs at "
            f"{info.rate_hz:g} Hz): it may be overloaded or stuck; the command is still queued "
            "and may yet take effect, so check GET /v1/status before retrying",
        ) from exc
    except Exception as exc:
        raise ApiError(
            503, "unavailable", f"the control loop failed on this command: {exc}"
        ) from exc
    if not outcome.accepted:
        raise ApiError(
            409,
            "rejected",
            outcome.reason or "the control loop refused the command",
            tick=outcome.tick,
        )
    return OutcomeResponse.of(outcome)


def create_app(
    service: RigService,
    *,
    command_timeout: float = 2.0,
    max_streams: int = 32,
) -> FastAPI:
    """The API application for ``service``.

    Args:
        service: the control loop (or any implementation of the seam).
        command_timeout: how long a command waits for the loop's decision [s] before 504.
        max_streams: most WebSocket streams open at once (each costs the loop's CPU share).

    Returns:
        The FastAPI app; OpenAPI schema at ``/openapi.json``, interactive docs at ``/docs``
        (Swagger UI) and ``/redoc``, with their assets served by the app itself (no CDN:
        :mod:`motiond.daemon.api.docs_ui`).
    """
    if not command_timeout > 0:
        raise ValueError(f"command_timeout must be > 0 s (got {command_timeout!r})")
    info = service.info()
    app = FastAPI(
        title=f"motiond API — {info.name}",
        version="1",
        description=(
            "Control a servo rig driven by motiond. Positions are SI (rad, m), durations in s. "
            "Every error is `{error, field, reason}`; nothing changes on an error except "
            "possibly after a 504 timeout. Streams are WebSockets under `/v1/stream/`."
        ),
        # FastAPI's own pages load Swagger UI and ReDoc from a CDN: blank on an offline robot.
        docs_url=None,
        redoc_url=None,
        swagger_ui_oauth2_redirect_url=None,
    )
    add_docs_routes(app, bundled_assets())

    async def decide(command: Command) -> OutcomeResponse:
        return await _decide(service, command, command_timeout)

    @app.get("/v1/info", response_model=RigInfoResponse, tags=["rig"])
    async def get_info() -> RigInfoResponse:
        """The rig: joints with limits, frames, clips and client events it accepts."""
        return RigInfoResponse.of(service.info())

    @app.get("/v1/status", response_model=Status, tags=["rig"])
    async def get_status() -> Status:
        """The loop's latest snapshot: tick, joints, ESM states, motions, faults, timing,
        torque/e-stop."""
        return service.snapshot()

    @app.get("/v1/joints", response_model=JointsReply, tags=["rig"])
    async def get_joints() -> JointsReply:
        """Every joint's limits with its latest state."""
        snapshot = service.snapshot()
        published = snapshot.tick >= 0
        return JointsReply(
            tick=snapshot.tick if published else None,
            time=snapshot.time if published else None,
            joints={
                j.name: JointEntry.of(j, snapshot.joints.get(j.name)) for j in service.info().joints
            },
        )

    motion_record = getattr(service, "motion", None)

    @app.get(
        "/v1/motions/{motion_id}",
        response_model=MotionRecord,
        responses={404: {"model": ErrorResponse, "description": "no such motion retained"}},
        tags=["commands"],
    )
    async def get_motion(motion_id: int) -> MotionRecord:
        """One motion by the id a command's answer gave: its status (started, reached,
        finished, cancelled, failed), whether that is final, and the reason."""
        record = motion_record(motion_id) if callable(motion_record) else None
        if record is None:
            raise ApiError(
                404,
                "not_found",
                f"no motion {motion_id}: ids come from a command's answer (motion_id, motions); "
                f"the daemon keeps the most recent {MOTIONS_RETAINED} and forgets them when it "
                "restarts",
                "motion_id",
            )
        return MotionRecord.model_validate(record)

    for route in COMMAND_ROUTES:
        app.add_api_route(
            route.path,
            _endpoint(route, decide),
            methods=["POST"],
            response_model=OutcomeResponse,
            responses=_ERRORS,
            tags=["commands"],
            deprecated=route.deprecated or None,
            name=f"post_{route.name}",
            description=route.doc,
        )

    @app.get("/v1/faults", response_model=FaultsReply, tags=["faults"])
    async def get_faults(limit: Annotated[int, Query(ge=1, le=10_000)] = 100) -> FaultsReply:
        """Active faults (from the snapshot) and the most recent fault log entries."""
        newest, _, entries = read_log(service, None, FAULT_LOG_KINDS)
        return FaultsReply(
            active=service.snapshot().faults,
            recent=[LogEntryModel.of(e) for e in entries[-limit:]],
            seq=newest,
        )

    @app.get("/v1/log", response_model=LogResponse, tags=["faults"])
    async def get_log(
        since: Annotated[int | None, Query(ge=0, description="last seq seen; omitted: all")] = None,
        kind: Annotated[
            list[str] | None, Query(description="only these kinds (repeatable)")
        ] = None,
    ) -> LogResponse:
        """The loop's event log (ESM transitions, faults, motion events, rejections)."""
        newest, missed, entries = read_log(service, since, frozenset(kind) if kind else None)
        return LogResponse(
            seq=newest, missed=missed, entries=[LogEntryModel.of(e) for e in entries]
        )

    @app.get("/v1/esm", response_model=EsmReply, tags=["esm"])
    async def get_esm() -> EsmReply:
        """The behaviour network's present states and variables, and the events it accepts."""
        snapshot = service.snapshot()
        return EsmReply(tick=snapshot.tick, esm=snapshot.esm, events=list(service.info().events))

    @app.get(
        "/v1/esm/live",
        response_model=BehaviourLive,
        responses={404: {"model": ErrorResponse, "description": "the rig runs no network"}},
        tags=["esm"],
    )
    async def get_esm_live(
        last: Annotated[
            int, Query(ge=0, le=HISTORY_SIZE, description="how many transitions and refusals")
        ] = 20,
    ) -> BehaviourLive:
        """The behaviour network now: each machine's state, what it is waiting for (the
        transitions leaving it: trigger, guard and whether it holds, timer progress), and the
        last transitions (machine, from, to, the transition, why it fired, tick, time) and
        refused inputs with their reasons, from the daemon's bounded history."""
        live = getattr(service, "behaviour_live", None)
        view: BehaviourLive | None = live(last) if callable(live) else None
        if view is None:
            raise ApiError(404, "not_found", "the rig runs no behaviour network (no behaviour:)")
        return view

    @app.get("/v1/esm/diagram", response_class=PlainTextResponse, tags=["esm"])
    async def get_diagram(
        format: Literal["mermaid", "dot"] = "mermaid",
    ) -> PlainTextResponse:
        """The behaviour network drawn as Mermaid or Graphviz dot text."""
        return PlainTextResponse(service.diagram(format))

    body_fields = {
        r.path: list(r.request.model_fields) for r in COMMAND_ROUTES if r.request.model_fields
    }
    install_error_handlers(app, body_fields)
    add_stream_routes(app, service, max_streams=max_streams)
    add_dashboard_routes(app, service)  # /dashboard/, /v1/urdf, /v1/esm/machines, clip samples
    describe_rig(app, info)
    return app
