"""The daemon's publications over Zenoh: telemetry, status, the event log and its liveliness.

Keys (``<rig>`` is the config's ``name``):

- ``motiond/<rig>/telemetry`` — every snapshot the loop publishes (``loop.telemetry_rate``),
  the WebSocket stream's message ``{"type": "telemetry", "data": <Status>}``;
- ``motiond/<rig>/status`` — the same :class:`~motiond.daemon.telemetry.Status` as
  ``GET /v1/status`` answers, at ``loop.status_rate``;
- ``motiond/<rig>/events/<kind>`` — each event-log entry once, in order, as the WebSocket event
  streams send it: ``{"type": "event", "seq", "tick", "time", "kind", "data"}`` (``kind``:
  ``transition``, ``rejected``, ``dropped``, ``motion``, ``fault``, …); ``seq`` is the log's
  sequence number and ``tick``/``time`` the sender's loop stamps; entries the publisher no longer
  found in the log are announced once on ``motiond/<rig>/events/gap`` as
  ``{"type": "gap", "since", "missed"}``;
- ``motiond/<rig>/alive`` — a liveliness token, there while the daemon's session is.

Every sample's attachment is ``{"rig": <name>, "run": <id of this daemon run>}``: a subscriber
tells a restarted daemon (its ``seq`` starts again) from a repeated message by ``run``, and
``(run, seq)`` names an event once. Event samples also carry the session's Zenoh timestamp
(hybrid logical clock of the sender).

The work happens on a thread of its own — never on the tick — woken by the loop's publish
hand-off (:meth:`LoopService.add_publish_listener`) for telemetry and status, and by each new
event-log entry (:meth:`LoopService.add_log_listener`) for events, which so go out the moment
they are logged rather than at the next telemetry publish; either way the loop only sets a
``threading.Event``.
Telemetry and status are sent with congestion control *drop* (a slow subscriber loses
snapshots, it never delays the publisher); events with *block*, so that none is lost while a
subscriber keeps up.
"""

from __future__ import annotations

import contextlib
import json
import logging
import re
import threading
from collections.abc import Callable
from typing import Any

from motiond.daemon.service import RigService
from motiond.daemon.telemetry import LogEntryModel, Status
from motiond.daemon.zenoh_config import rig_key

__all__ = ["EVENT_POLL", "ZenohPublisher"]

_log = logging.getLogger(__name__)

EVENT_POLL = 0.02
"""Longest wait between two looks at the event log when the service has no log listener [s]."""

SAFETY_POLL = 1.0
"""Longest wait between two looks at the event log when the log listener wakes the publisher
at each entry [s] (a safety net only: no entry waits for it)."""


def _chunk(kind: str) -> str:
    """``kind`` as one key chunk (the log's kinds are plain words; anything else is kept
    readable rather than refused)."""
    return re.sub(r"[/*$?#\s]", "_", kind) or "_"


class ZenohPublisher:
    """Publishes ``service``'s telemetry, status and event log on ``session``.

    Args:
        session: an open ``zenoh.Session``.
        service: the control loop's seam.
        rig: the rig's name.
        run: this daemon run's id (the samples' attachment).
        status_rate: how often ``status`` is published [Hz].
        poll: longest wait between two looks at the event log [s] (default: ``SAFETY_POLL``
            when the service tells each publish and each new entry, else ``EVENT_POLL``).
    """

    def __init__(
        self,
        session: Any,
        service: RigService,
        rig: str,
        run: str,
        status_rate: float,
        *,
        poll: float | None = None,
    ) -> None:
        import zenoh

        self._zenoh = zenoh
        self.session = session
        self.service = service
        self.rig = rig
        self.attachment = json.dumps({"rig": rig, "run": run}, separators=(",", ":")).encode()
        self.status_period = 1.0 / status_rate
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._removers: list[Callable[[], None]] = []
        told = all(
            callable(getattr(service, name, None))
            for name in ("add_publish_listener", "add_log_listener")
        )
        self.poll = poll if poll is not None else SAFETY_POLL if told else EVENT_POLL
        self._token: Any = None
        self._publishers: dict[str, Any] = {}
        self.published = {"telemetry": 0, "status": 0, "events": 0}
        """Samples sent so far, by kind."""

    def start(self) -> None:
        """Declare the publishers and the liveliness token, start the thread."""
        z = self._zenoh
        drop = z.CongestionControl.DROP
        self._publishers = {
            "telemetry": self.session.declare_publisher(
                rig_key(self.rig, "telemetry"), encoding="application/json", congestion_control=drop
            ),
            "status": self.session.declare_publisher(
                rig_key(self.rig, "status"), encoding="application/json", congestion_control=drop
            ),
        }
        self._token = self.session.liveliness().declare_token(rig_key(self.rig, "alive"))
        for name in ("add_publish_listener", "add_log_listener"):
            listen = getattr(self.service, name, None)
            if callable(listen):
                self._removers.append(listen(self._wake.set))
        self._thread = threading.Thread(target=self._run, name="motiond-zenoh-pub", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop publishing; the liveliness token goes (peers see ``alive`` deleted)."""
        for remove in self._removers:
            remove()
        self._removers = []
        self._stopping.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        for thing in (*self._publishers.values(), self._token):
            if thing is not None:
                with contextlib.suppress(Exception):
                    thing.undeclare()
        self._publishers = {}
        self._token = None

    def _run(self) -> None:
        try:
            self._publish_loop()
        except Exception:  # a closed session at shutdown, or a bug: never silently
            if not self._stopping.is_set():
                _log.exception("zenoh: the publisher stopped")

    def _publish_loop(self) -> None:
        seq, _ = self.service.events_since(2**62)  # from now on
        last_tick: object = object()
        status_due = 0.0
        polled = not callable(getattr(self.service, "add_publish_listener", None))
        while not self._stopping.is_set():
            woke = self._wake.wait(self.poll)
            if self._stopping.is_set():
                return
            if woke or polled:
                self._wake.clear()
                snapshot = self.service.snapshot()
                if snapshot.tick != last_tick and snapshot.tick >= 0:
                    last_tick = snapshot.tick
                    self._telemetry(snapshot)
                    if snapshot.time >= status_due - 0.2 * self.status_period:
                        self._status(snapshot)
                        status_due = max(status_due + self.status_period, snapshot.time)
            seq = self._events(seq)

    def _telemetry(self, snapshot: Status) -> None:
        text = '{"type":"telemetry","data":' + snapshot.model_dump_json() + "}"
        self._publishers["telemetry"].put(text.encode(), attachment=self.attachment)
        self.published["telemetry"] += 1

    def _status(self, snapshot: Status) -> None:
        self._publishers["status"].put(
            snapshot.model_dump_json().encode(), attachment=self.attachment
        )
        self.published["status"] += 1

    def _events(self, seq: int) -> int:
        """Publish the log entries after ``seq``; the new last seq."""
        newest, entries = self.service.events_since(seq)
        if newest < seq:  # the log restarted: follow it from now
            return newest
        if not entries:
            return max(seq, newest)
        first = entries[0].seq
        block = self._zenoh.CongestionControl.BLOCK
        if first > seq + 1:
            gap = {"type": "gap", "since": seq, "missed": first - seq - 1}
            self._put(rig_key(self.rig, "events", "gap"), gap, block)
        for entry in entries:
            body = {"type": "event", **LogEntryModel.of(entry).model_dump()}
            self._put(rig_key(self.rig, "events", _chunk(entry.kind)), body, block)
            self.published["events"] += 1
        return max(entries[-1].seq, seq)

    def _put(self, key: str, body: dict[str, Any], congestion: Any) -> None:
        payload = json.dumps(body, allow_nan=False, separators=(",", ":")).encode()
        self.session.put(
            key,
            payload,
            encoding="application/json",
            congestion_control=congestion,
            express=True,
            attachment=self.attachment,
            timestamp=self.session.new_timestamp(),
        )
