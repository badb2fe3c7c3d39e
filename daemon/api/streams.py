"""WebSocket streams: telemetry at a client-chosen rate, and the event log (ESM transitions,
faults, motions, or any kinds) as it grows.

Every message is a JSON object with a ``type``:

- ``{"type": "telemetry", "data": <snapshot>}`` — at most ``rate`` per second, and only when the
  loop has published a new tick; ``data`` is a :class:`~motiond.daemon.telemetry.Status`, as
  ``GET /v1/status`` answers;
- ``{"type": "event", "seq", "tick", "time", "kind", "data"}`` — one log entry; on
  ``/v1/stream/motions`` only ``motion`` entries (``data``: ``id``, ``motion``, ``status`` —
  started, reached, finished, cancelled, failed —, ``final``, ``reason``), ``?id=`` repeatable
  to follow given motion ids;
- ``{"type": "gap", "since", "missed"}`` — entries after ``since`` that the loop no longer
  retains (the client fell behind or resumed too late);
- ``{"type": "error", "error", "field", "reason"}`` — a bad query parameter or too many streams;
  the server closes the socket right after (code 1008, or 1013 when full).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
from collections.abc import Awaitable, Callable
from typing import Any

from fastapi import FastAPI, WebSocket
from starlette.websockets import WebSocketDisconnect

from motiond.daemon.kinds import FAULT_LOG_KINDS
from motiond.daemon.service import RigService
from motiond.daemon.telemetry import LogEntryModel, Status

__all__ = ["MAX_RATE_HZ", "MIN_RATE_HZ", "POLL_PERIOD", "add_stream_routes"]

MIN_RATE_HZ = 1.0
"""Slowest telemetry rate a client may ask for [Hz]."""
MAX_RATE_HZ = 200.0
"""Fastest telemetry rate a client may ask for [Hz]."""
POLL_PERIOD = 0.02
"""How often an event stream looks for new log entries [s]."""

_EVENT_STREAMS: dict[str, frozenset[str] | None] = {
    "transitions": frozenset({"transition"}),
    "behaviour": frozenset({"transition", "rejected", "dropped"}),
    "faults": FAULT_LOG_KINDS,
    "motions": frozenset({"motion"}),
}


class _BadQuery(ValueError):
    def __init__(self, field: str, reason: str) -> None:
        super().__init__(reason)
        self.field = field
        self.reason = reason


def _dumps(message: dict[str, Any]) -> str:
    return json.dumps(message, allow_nan=False, separators=(",", ":"))


def _rate(ws: WebSocket) -> float:
    raw = ws.query_params.get("rate", "10")
    try:
        rate = float(raw)
    except ValueError:
        raise _BadQuery("rate", f"must be a number of Hz (got {raw!r})") from None
    if not (math.isfinite(rate) and MIN_RATE_HZ <= rate <= MAX_RATE_HZ):
        raise _BadQuery("rate", f"must be within [{MIN_RATE_HZ:g}, {MAX_RATE_HZ:g}] Hz (got {raw})")
    return rate


def _since(ws: WebSocket) -> int | None:
    raw = ws.query_params.get("since")
    if raw is None:
        return None
    if not raw.isdigit():
        raise _BadQuery("since", f"must be a sequence number ≥ 0 (got {raw!r})")
    return int(raw)


def _ids(ws: WebSocket) -> frozenset[int] | None:
    raw = ws.query_params.getlist("id")
    if not raw:
        return None
    bad = [r for r in raw if not r.isdigit()]
    if bad:
        raise _BadQuery("id", f"must be motion ids ≥ 0 (got {bad[0]!r})")
    return frozenset(int(r) for r in raw)


async def _until_closed(ws: WebSocket) -> None:
    """Return when the client closes (messages from the client are ignored)."""
    while True:
        message = await ws.receive()
        if message["type"] == "websocket.disconnect":
            return


async def _run(ws: WebSocket, sender: Callable[[], Awaitable[None]]) -> None:
    """Run ``sender`` until it ends or the client goes away, whichever is first."""
    send_task = asyncio.ensure_future(sender())
    close_task = asyncio.ensure_future(_until_closed(ws))
    try:
        done, _ = await asyncio.wait({send_task, close_task}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in (send_task, close_task):
            task.cancel()
        for task in (send_task, close_task):
            with contextlib.suppress(asyncio.CancelledError, WebSocketDisconnect, OSError):
                await task
    if send_task in done and not send_task.cancelled():
        exc = send_task.exception()
        if exc is not None and not isinstance(exc, (WebSocketDisconnect, OSError)):
            raise exc


async def _send_on_publish(
    ws: WebSocket,
    listen: Callable[[Callable[[], None]], Callable[[], None]],
    period: float,
    snapshot: Callable[[], Status],
    encode: Callable[[Status], str],
) -> None:
    """Send the snapshot right after the loop publishes one, at most once per ``period`` [s]
    (a publish up to a fifth of a period early still counts, so a client asking for the
    loop's own telemetry rate gets every snapshot).  The work happens while the loop sleeps."""
    loop = asyncio.get_running_loop()
    fresh = asyncio.Event()

    def wake() -> None:  # on the loop thread: hand over, return at once
        with contextlib.suppress(RuntimeError):  # the event loop has closed
            loop.call_soon_threadsafe(fresh.set)

    remove = listen(wake)
    try:
        due = loop.time()
        last_tick: object = object()
        while True:
            await fresh.wait()
            fresh.clear()
            now = loop.time()
            if now < due - 0.2 * period:
                continue
            snap = snapshot()
            tick = snap.tick
            if tick != last_tick:
                last_tick = tick
                await ws.send_text(encode(snap))
                due = max(due + period, now)
    finally:
        remove()


def add_stream_routes(app: FastAPI, service: RigService, *, max_streams: int) -> None:
    """Add ``/v1/stream/telemetry``, ``/v1/stream/events``, ``/v1/stream/transitions``,
    ``/v1/stream/behaviour``, ``/v1/stream/motions`` and ``/v1/stream/faults`` to ``app``."""
    open_streams = 0
    last: list[Any] = [None, ""]  # the last snapshot encoded, its text

    def encode(snapshot: Status) -> str:
        """The telemetry message of ``snapshot``, encoded once however many streams send it
        (the loop publishes a new, immutable snapshot object each tick it publishes)."""
        if last[0] is not snapshot:
            last[:] = [snapshot, '{"type":"telemetry","data":' + snapshot.model_dump_json() + "}"]
        return str(last[1])

    async def refuse(ws: WebSocket, field: str, reason: str, code: int) -> None:
        error = "too_many_streams" if code == 1013 else "invalid_request"
        await ws.send_text(
            _dumps({"type": "error", "error": error, "field": field, "reason": reason})
        )
        await ws.close(code=code, reason=reason[:120])

    async def serve(ws: WebSocket, make: Callable[[], Callable[[], Awaitable[None]]]) -> None:
        nonlocal open_streams
        await ws.accept()
        if open_streams >= max_streams:
            await refuse(ws, "", f"{max_streams} streams are open already; close one", 1013)
            return
        try:
            sender = make()
        except _BadQuery as exc:
            await refuse(ws, exc.field, exc.reason, 1008)
            return
        open_streams += 1
        try:
            await _run(ws, sender)
        finally:
            open_streams -= 1
        with contextlib.suppress(RuntimeError, WebSocketDisconnect, OSError):
            await ws.close()

    @app.websocket("/v1/stream/telemetry")
    async def telemetry(ws: WebSocket) -> None:
        """Snapshots at ``?rate=`` Hz (1–200, default 10), only when the loop has a new tick."""

        def make() -> Callable[[], Awaitable[None]]:
            period = 1.0 / _rate(ws)

            listen = getattr(service, "add_publish_listener", None)
            if callable(listen):
                return lambda: _send_on_publish(ws, listen, period, service.snapshot, encode)

            async def send() -> None:  # a service without publish notifications: poll
                loop = asyncio.get_running_loop()
                deadline = loop.time()
                last_tick: object = object()
                while True:
                    snapshot = service.snapshot()
                    tick = snapshot.tick
                    if tick != last_tick:
                        last_tick = tick
                        await ws.send_text(encode(snapshot))
                    deadline += period
                    now = loop.time()
                    if deadline < now:  # fell behind (slow client): skip, never burst
                        deadline = now
                    await asyncio.sleep(deadline - now)

            return send

        await serve(ws, make)

    async def events(ws: WebSocket, kinds: frozenset[str] | None, by_id: bool = False) -> None:
        def make() -> Callable[[], Awaitable[None]]:
            since = _since(ws)
            ids = _ids(ws) if by_id else None
            if kinds is None and "kind" in ws.query_params:
                wanted: frozenset[str] | None = frozenset(ws.query_params.getlist("kind"))
            else:
                wanted = kinds

            async def send() -> None:
                seq = since
                if seq is None:
                    seq, _ = service.events_since(2**62)
                while True:
                    newest, entries = service.events_since(seq)
                    if newest < seq:  # the daemon's log restarted: follow it from now
                        seq = newest
                    first = entries[0].seq if entries else newest + 1
                    if first > seq + 1 and newest > seq:
                        gap = {"type": "gap", "since": seq, "missed": first - seq - 1}
                        await ws.send_text(_dumps(gap))
                    for entry in entries:
                        if ids is not None and entry.data.get("id") not in ids:
                            continue
                        if wanted is None or entry.kind in wanted:
                            body = LogEntryModel.of(entry).model_dump()
                            await ws.send_text(_dumps({"type": "event", **body}))
                    seq = max(seq, newest)
                    await asyncio.sleep(POLL_PERIOD)

            return send

        await serve(ws, make)

    @app.websocket("/v1/stream/events")
    async def all_events(ws: WebSocket) -> None:
        """Every log entry (``?kind=`` repeatable to filter, ``?since=`` to resume)."""
        await events(ws, None)

    @app.websocket("/v1/stream/transitions")
    async def transitions(ws: WebSocket) -> None:
        """ESM transitions as they happen (``?since=`` to resume)."""
        await events(ws, _EVENT_STREAMS["transitions"])

    @app.websocket("/v1/stream/behaviour")
    async def behaviour(ws: WebSocket) -> None:
        """The behaviour network's transitions (``data.transitions``: machine, from, to, the
        transition, why, file:line) and the inputs it refused (``rejected`` client events,
        ``dropped`` facts, with their reasons) as they happen (``?since=`` to resume)."""
        await events(ws, _EVENT_STREAMS["behaviour"])

    @app.websocket("/v1/stream/motions")
    async def motions(ws: WebSocket) -> None:
        """Motions started, reached, finished, cancelled or failed, with the reason
        (``?id=`` repeatable: only those motion ids; ``?since=`` to resume)."""
        await events(ws, _EVENT_STREAMS["motions"], by_id=True)

    @app.websocket("/v1/stream/faults")
    async def faults(ws: WebSocket) -> None:
        """Faults raised and cleared as they happen (``?since=`` to resume)."""
        await events(ws, _EVENT_STREAMS["faults"])
