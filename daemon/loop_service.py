"""The loop's side of :class:`~motiond.daemon.service.RigService`: inbox, snapshot, event log.

Clients (API threads) call :meth:`LoopService.submit`, :meth:`snapshot` and
:meth:`events_since` from any thread; the control loop calls :meth:`take_commands`,
:meth:`publish` and :meth:`log` from its own.  The loop never waits on a client: each call holds
a lock only for a few pointer operations, the snapshot is replaced whole (clients keep the old
one as long as they like), and a full inbox rejects the newest command instead of blocking.

The service also keeps the latest record of each recent motion (:meth:`LoopService.motion`,
``GET /v1/motions/{id}``), built from the loop's ``motion`` log entries: what it is, who
started it, its status (``started``, ``reached``, ``finished``, ``cancelled``, ``failed``),
whether that is final, and the reason.
"""

from __future__ import annotations

import itertools
import threading
from collections import OrderedDict, deque
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Literal

from motiond.daemon.behaviour_live import BehaviourHistory, BehaviourLive
from motiond.daemon.planner import PlanDone
from motiond.daemon.service import (
    Command,
    CommandOutcome,
    EventLogEntry,
    RigInfo,
    SendEvent,
    validate,
)
from motiond.daemon.telemetry import MotionRecord, NetworkStatus, Status

if TYPE_CHECKING:
    from motiond.daemon.rig_views import RigViews

__all__ = ["MOTIONS_RETAINED", "LoopService", "PendingCommand"]

MOTIONS_RETAINED = 1024
"""How many of the most recent motions :meth:`LoopService.motion` can still describe."""

PendingCommand = tuple[Command, "Future[CommandOutcome]"]


class LoopService:
    """Thread-safe mailbox between the loop and its clients; satisfies ``RigService``.

    Args:
        info: the rig's static description.
        diagram: draws the behaviour network (``fmt`` → text).
        inbox_size: commands that may wait for the next tick; more are rejected at once.
        log_size: event log entries retained.
    """

    def __init__(
        self,
        info: RigInfo,
        diagram: Callable[[Literal["mermaid", "dot"]], str],
        *,
        inbox_size: int = 64,
        log_size: int = 2048,
    ) -> None:
        self._info = info
        self._diagram = diagram
        self._refused_events: Mapping[str, str] = {}
        self._network_view: Callable[[], NetworkStatus] | None = None
        self._lock = threading.Lock()
        self._inbox: deque[PendingCommand] = deque()
        self._plans: deque[PlanDone] = deque()
        self._inbox_size = inbox_size
        self._log: deque[EventLogEntry] = deque(maxlen=log_size)
        self._seq = itertools.count(1)
        self._last_seq = 0
        self._snapshot = Status.starting(info.name)
        self._closed = ""
        self._listeners: tuple[Callable[[], None], ...] = ()
        self._log_listeners: tuple[Callable[[], None], ...] = ()
        self._motions: OrderedDict[int, dict[str, Any]] = OrderedDict()

    # --- clients -------------------------------------------------------------------------------

    def info(self) -> RigInfo:
        """The rig's static description."""
        return self._info

    def replace_info(self, info: RigInfo) -> None:
        """Describe the rig as bring-up found it (soft limits narrowed to the servos' own
        adopted limits): requests are validated against ``info`` from now on (one reference
        swapped: a request sees the old description or the new one, never a mix)."""
        self._info = info

    def snapshot(self) -> Status:
        """The latest published state (immutable; replaced whole after each publish), with the
        network part's peers as they are now when the daemon runs one."""
        view = self._network_view
        if view is None:
            return self._snapshot
        return self._snapshot.model_copy(update={"network": view()})

    def refuse_events(self, reasons: Mapping[str, str]) -> None:
        """Refuse the client events ``reasons`` names from now on, each with its reason (a
        network's link delivers them: ``motiond --network FILE``)."""
        self._refused_events = dict(reasons)

    def attach_network_view(self, view: Callable[[], NetworkStatus] | None) -> None:
        """Show ``view()`` as the ``network`` of every snapshot (None: no network)."""
        self._network_view = view

    def submit(self, command: Command) -> Future[CommandOutcome]:
        """Queue ``command`` for the next tick.

        Raises:
            RequestRejected: the command is malformed or unsafe for this rig (nothing queued).
        """
        validate(command, self._info)
        future: Future[CommandOutcome] = Future()
        refused = (
            self._refused_events.get(command.label) if isinstance(command, SendEvent) else None
        )
        if refused is not None:  # a network's link delivers it: the model has no client there
            snap = self._snapshot
            self.log(snap.tick, snap.time, "rejected", {"command": "SendEvent", "reason": refused})
            future.set_result(CommandOutcome(False, refused, snap.tick))
            return future
        with self._lock:
            if self._closed:
                reason = self._closed
            elif len(self._inbox) >= self._inbox_size:
                reason = f"busy: {self._inbox_size} commands already wait for the loop; retry"
            else:
                self._inbox.append((command, future))
                return future
        future.set_result(CommandOutcome(False, reason))
        return future

    def events_since(self, seq: int) -> tuple[int, Sequence[EventLogEntry]]:
        """Retained entries with sequence number > ``seq``, and the newest sequence number."""
        with self._lock:
            newest = self._last_seq
            if seq >= newest:
                return newest, ()
            return newest, tuple(e for e in self._log if e.seq > seq)

    def motion(self, motion_id: int) -> MotionRecord | None:
        """The latest record of motion ``motion_id`` (None: no such motion, or no longer
        retained): what it is, its status, whether that is final, the reason, who started it,
        its joints and duration [s], when it was created and last updated."""
        with self._lock:
            record = self._motions.get(motion_id)
            record = None if record is None else dict(record)
        return None if record is None else MotionRecord.model_validate(record)

    def diagram(self, fmt: Literal["mermaid", "dot"]) -> str:
        """The behaviour network drawn as text."""
        return self._diagram(fmt)

    def attach_behaviour_history(self, history: BehaviourHistory | None) -> None:
        """Serve ``history`` (the loop's behaviour stage keeps it) as :meth:`behaviour_live`."""
        self._behaviour_history = history

    def attach_rig_views(self, views: RigViews | None) -> None:
        """Serve ``views`` (the rig's URDF, machines and clip samples) as :meth:`rig_views`."""
        self._rig_views = views

    def rig_views(self) -> RigViews | None:
        """What the dashboard draws from the rig's files (``GET /v1/urdf``,
        ``/v1/esm/machines``, ``/v1/clips/{name}/trajectory``), or None before it is attached."""
        return getattr(self, "_rig_views", None)

    def behaviour_live(self, last: int = 20) -> BehaviourLive | None:
        """The behaviour network now — states, what each machine waits for, the ``last``
        transitions and refused inputs — or None when the rig runs no network."""
        history = getattr(self, "_behaviour_history", None)
        return None if history is None else history.view(last)

    # --- the loop ------------------------------------------------------------------------------

    def take_commands(self) -> list[PendingCommand]:
        """All queued commands, oldest first (the loop answers each future)."""
        with self._lock:
            if not self._inbox:
                return []
            taken = list(self._inbox)
            self._inbox.clear()
        return taken

    def deliver_plan(self, done: PlanDone) -> None:
        """Hand a plan's outcome to the loop (the planner's thread; never refused: the loop
        asked for it, and a lost outcome would leave its motion ``planning`` for ever)."""
        with self._lock:
            self._plans.append(done)

    def take_plans(self) -> list[PlanDone]:
        """The plans that arrived since the last call, oldest first (the loop's thread)."""
        with self._lock:
            if not self._plans:
                return []
            taken = list(self._plans)
            self._plans.clear()
        return taken

    def publish(self, snapshot: Status) -> None:
        """Replace the snapshot and tell the publish listeners."""
        self._snapshot = snapshot
        for listener in self._listeners:
            listener()

    def add_publish_listener(self, listener: Callable[[], None]) -> Callable[[], None]:
        """Call ``listener()`` on the loop thread after every publish; returns its remover.

        The listener must only hand over and return (e.g. ``loop.call_soon_threadsafe(ev.set)``,
        a few µs): the API's telemetry streams use it to encode and send right after the tick
        published, while the loop sleeps until its next deadline, instead of at times of their
        own that fall in the middle of a tick (where the interpreter lock would make the loop
        wait for them).
        """
        with self._lock:
            self._listeners = (*self._listeners, listener)

        def remove() -> None:
            with self._lock:
                self._listeners = tuple(f for f in self._listeners if f is not listener)

        return remove

    def add_log_listener(self, listener: Callable[[], None]) -> Callable[[], None]:
        """Call ``listener()`` after every event-log entry (on the loop's thread, mid-tick);
        returns its remover.

        As for :meth:`add_publish_listener`, the listener only hands over (``threading.Event
        .set``): the Zenoh publisher uses it to send a transition the moment it is logged
        rather than at the next telemetry publish.
        """
        with self._lock:
            self._log_listeners = (*self._log_listeners, listener)

        def remove() -> None:
            with self._lock:
                self._log_listeners = tuple(f for f in self._log_listeners if f is not listener)

        return remove

    def log(self, tick: int, time: float, kind: str, data: Mapping[str, Any]) -> int:
        """Append an event log entry (and tell the log listeners); returns its sequence
        number."""
        with self._lock:
            seq = next(self._seq)
            self._log.append(EventLogEntry(seq, tick, time, kind, MappingProxyType(dict(data))))
            self._last_seq = seq
            if kind == "motion" and isinstance(data.get("id"), int):
                self._record_motion(seq, tick, time, data)
        for listener in self._log_listeners:
            listener()
        return seq

    def _record_motion(self, seq: int, tick: int, time: float, data: Mapping[str, Any]) -> None:
        """Update motion ``data["id"]``'s record from its log entry (under the lock)."""
        motion_id = int(data["id"])
        stamp = {"tick": tick, "time": time, "seq": seq}
        record = self._motions.get(motion_id)
        if record is None:
            record = {"id": motion_id, "motion": str(data.get("motion", "")), "created": stamp}
            self._motions[motion_id] = record
            while len(self._motions) > MOTIONS_RETAINED:
                self._motions.popitem(last=False)
        for key in ("origin", "joints", "duration", "plan", "planning_s", "path_error"):
            if key in data:
                record[key] = data[key]
        record["status"] = str(data.get("status", ""))
        record["final"] = bool(data.get("final", False))
        record["reason"] = str(data.get("reason", ""))
        record["updated"] = stamp

    def close(self, reason: str) -> None:
        """Refuse further commands with ``reason`` and reject those still queued."""
        with self._lock:
            self._closed = reason
            pending = list(self._inbox)
            self._inbox.clear()
        for _, future in pending:
            if not future.done():
                future.set_result(CommandOutcome(False, reason))
