"""A network part's traffic on the daemon's Zenoh session: heartbeats, links, peers' liveliness.

Keys (``<network>`` is the network file's ``name``):

- ``motiond/<rig>/net/<network>/heartbeat`` — this part's heartbeat every ``peer_lost / 5``
  (:class:`~motiond.daemon.peer_monitor.Heartbeat`: ``{"network", "hash", "run", "seq",
  "sent"}``), from a thread of its own, never from the control tick;
- ``motiond/<sender>/net/<network>/link/<channel>`` — one message per send of the sender's
  behaviour on a linked ``outputs:`` channel: ``{"network", "channel", "value", "run", "seq",
  "sent"}`` (``seq`` counts that link's messages in the sender's run);
- ``motiond/<peer>/alive`` — the peers' liveliness tokens (:mod:`motiond.daemon.zenoh_publisher`):
  a token deleted loses that peer at once.

Every sample's attachment is ``{"rig", "run", "mac"}``; ``mac`` is the HMAC-SHA256 with the
network key over the key expression, the payload, the run and the seq (each length-prefixed),
hex; absent without a key (allowed only on loopback: :mod:`motiond.daemon.network_part`). With a
key, a sample with a bad or missing MAC is dropped and reported once per peer.

A received link message is kept when its peer is Up on that very run, its ``seq`` is above the
last taken on that link for that run (a duplicate or an out-of-order message would break the
link's FIFO: dropped) and the link holds fewer than ``capacity`` unconsumed messages (one more is
dropped and reported ``dropped``). The loop takes them all at the start of its tick
(:meth:`NetworkLinks.take`) as client events with origin ``peer:<sender>``; a peer lost takes
its unconsumed messages with it (the model delivers only while the pair is Up).

Sends are handed over by the loop (:meth:`NetworkLinks.send`) through a bounded queue that never
blocks: a full queue drops the send and says so. Links and heartbeats go with congestion control
*block* and *express*, as events do.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import json
import logging
import os
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from motiond.controllers.esm import ClientEvent, Input, PeerJoined, PeerLost
from motiond.daemon.peer_monitor import Heartbeat, PeerMonitor, PeerReport, PeerView
from motiond.daemon.zenoh_config import rig_key

__all__ = [
    "SEND_QUEUE",
    "Inbound",
    "LinkMessage",
    "NetworkLinks",
    "Note",
    "Wiring",
    "heartbeat_key",
    "link_key",
    "mac_of",
]

_log = logging.getLogger(__name__)

SEND_QUEUE = 64
"""Sends the loop may hand over before the links' thread publishes them; one more is dropped."""

NOTES_KEPT = 1024
"""Log notes kept for the loop; beyond it the oldest go (counted in the next note)."""

Note = tuple[str, dict[str, Any]]
"""An event-log entry for the loop to write: ``(kind, data)``."""


def heartbeat_key(rig: str, network: str) -> str:
    """``motiond/<rig>/net/<network>/heartbeat``."""
    return rig_key(rig, "net", network, "heartbeat")


def link_key(sender: str, network: str, channel: str) -> str:
    """``motiond/<sender>/net/<network>/link/<channel>``."""
    return rig_key(sender, "net", network, "link", channel)


def mac_of(key: bytes, key_expr: str, payload: bytes, run: str, seq: int) -> str:
    """HMAC-SHA256 (hex) over the key expression, the payload, the run and the seq, each
    prefixed by its length (8 bytes, big-endian) so that no two tuples share a message."""
    h = hmac.new(key, digestmod=hashlib.sha256)
    for part in (key_expr.encode(), payload, run.encode(), str(seq).encode()):
        h.update(len(part).to_bytes(8, "big"))
        h.update(part)
    return h.hexdigest()


@dataclass(frozen=True)
class Inbound:
    """A link into this part: ``sender.channel -> <this rig>.event``, ``capacity`` messages.

    ``carries_value`` False: the event is a label (declared without a type), handed to the
    engine without the message's value (the sender sent the label itself).
    """

    sender: str
    channel: str
    event: str
    capacity: int
    carries_value: bool = True

    @property
    def name(self) -> str:
        """``sender.channel``."""
        return f"{self.sender}.{self.channel}"


@dataclass(frozen=True)
class Wiring:
    """What one part of a network sends, hears and watches.

    Attributes:
        network: the network's name (a key chunk).
        hash: the network's hash (hex sha256).
        rig: this part's rig.
        peer_lost: a peer silent this long is lost [s].
        peers: the rigs this part watches.
        inbound: the links into this rig.
        outbound: this rig's ``outputs:`` channels that a link carries → the receiving rig.
    """

    network: str
    hash: str
    rig: str
    peer_lost: float
    peers: tuple[str, ...]
    inbound: tuple[Inbound, ...]
    outbound: Mapping[str, str]


@dataclass(frozen=True)
class LinkMessage:
    """A link message kept for the loop.

    Attributes:
        link: the link it came on.
        value: its value (None: none).
        run, seq: the sender's run and the message's number on the link in that run.
        arrival: the watcher's clock when it arrived [s].
    """

    link: Inbound
    value: Any
    run: str
    seq: int
    arrival: float


class NetworkLinks:
    """One part's heartbeats, link sends and receptions on an open Zenoh session.

    Example::

        links = NetworkLinks(session, wiring, run_id, key, loop_time=lambda: 0.0)
        links.start()            # subscribes, publishes the heartbeat from its thread
        links.send("reaching", "yes")     # the loop: never blocks
        inputs, notes = links.take()      # the loop, at the start of a tick
        links.stop()

    Args:
        session: an open ``zenoh.Session``.
        wiring: what this part sends and hears.
        run: this daemon run's id.
        key: the network key (None: no MAC; loopback only).
        loop_time: the sender's loop time for the heartbeat's ``sent`` [s].
        running: whether this part's loop runs its behaviour yet (each heartbeat says so; a
            peer is Up only on heartbeats of a running part).
        clock: the watcher's monotonic clock [s].
        send_queue: sends the loop may hand over at once.
        tick_period: the loop's period [s] (in the bound of a ``lost`` note).
    """

    def __init__(
        self,
        session: Any,
        wiring: Wiring,
        run: str,
        key: bytes | None,
        *,
        loop_time: Callable[[], float] = lambda: 0.0,
        running: Callable[[], bool] = lambda: True,
        clock: Callable[[], float] = time.monotonic,
        send_queue: int = SEND_QUEUE,
        tick_period: float = 0.0,
    ) -> None:
        import zenoh

        self._zenoh = zenoh
        self.session = session
        self.wiring = wiring
        self.run = run
        self.key = key
        self.loop_time = loop_time
        self.running = running
        self.clock = clock
        self.tick_period = tick_period
        self.monitor = PeerMonitor(
            wiring.network, wiring.hash, wiring.peers, wiring.peer_lost, clock
        )
        self._lock = threading.Lock()
        self._send_queue: deque[tuple[str, Any, int]] = deque()
        self._send_max = send_queue
        self._send_seq = dict.fromkeys(wiring.outbound, 0)
        self._buffers: dict[str, deque[LinkMessage]] = {
            link.name: deque() for link in wiring.inbound
        }
        self._links = {link.name: link for link in wiring.inbound}
        self._last_seq: dict[tuple[str, str], int] = {}
        self._facts: list[Input] = []
        self._notes: deque[Note] = deque()
        self._pending = False
        self._mac_reported: set[str] = set()
        self._junk_reported: set[str] = set()
        self.mismatch: PeerReport | None = None
        """The first ``mismatch`` heard (the join window refuses on it)."""
        self._mismatch_heard = threading.Event()
        self.counts = {
            "heartbeats_sent": 0,
            "sent": 0,
            "received": 0,
            "duplicates": 0,
            "dropped": 0,
            "bad_mac": 0,
        }
        """What went through so far."""
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._declared: list[Any] = []
        self._publishers: dict[str, Any] = {}
        self._beat_seq = 0
        self._priority = 0
        self._priority_set = 0

    # --- life ----------------------------------------------------------------------------------

    def start(self) -> None:
        """Subscribe to the peers' heartbeats, liveliness and links to this rig; declare the
        publishers; start the thread that sends heartbeats and link messages."""
        z, w, s = self._zenoh, self.wiring, self.session
        block = z.CongestionControl.BLOCK
        self._publishers["heartbeat"] = s.declare_publisher(
            heartbeat_key(w.rig, w.network),
            encoding="application/json",
            congestion_control=block,
            express=True,
        )
        for channel in w.outbound:
            self._publishers[channel] = s.declare_publisher(
                link_key(w.rig, w.network, channel),
                encoding="application/json",
                congestion_control=block,
                express=True,
            )
        for peer in w.peers:
            self._declared.append(
                s.declare_subscriber(
                    rig_key(peer, "net", "*", "heartbeat"), self._heartbeat_handler(peer)
                )
            )
            self._declared.append(
                s.liveliness().declare_subscriber(
                    rig_key(peer, "alive"), self._alive_handler(peer), history=True
                )
            )
        for link in w.inbound:
            self._declared.append(
                s.declare_subscriber(
                    link_key(link.sender, w.network, link.channel), self._link_handler(link)
                )
            )
        self._thread = threading.Thread(target=self._run, name="motiond-net", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop sending and hearing (the session stays open)."""
        self._stopping.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        for thing in (*self._declared, *self._publishers.values()):
            with contextlib.suppress(Exception):
                thing.undeclare()
        self._declared = []
        self._publishers = {}

    def realtime(self, priority: int) -> None:
        """Run the links' thread at SCHED_FIFO ``priority`` from its next wake-up (the daemon
        gives it one below the loop's): a heartbeat late, or a loss noticed late, because a
        loaded host starves a normal thread would break the bound. A refusal is logged once
        and the thread keeps its scheduling."""
        self._priority = priority
        self._wake.set()

    def wait_mismatch(self, timeout: float) -> PeerReport | None:
        """Wait up to ``timeout`` [s] for a peer heartbeat of another network (the join
        window); the first mismatch heard, or None."""
        self._mismatch_heard.wait(timeout)
        return self.mismatch

    # --- the loop's side -----------------------------------------------------------------------

    def send(self, channel: str, value: Any) -> Note | None:
        """Hand a send on ``channel`` over for publication (the loop's thread; never blocks).

        Returns:
            None when no link carries ``channel`` (the caller treats it as before), else the
            event-log note of the send: ``link`` (queued, with its seq) or ``dropped`` (the
            queue was full).
        """
        to = self.wiring.outbound.get(channel)
        if to is None:
            return None
        with self._lock:
            if len(self._send_queue) >= self._send_max:
                self.counts["dropped"] += 1
                return (
                    "dropped",
                    {
                        "inputs": [f"{channel}!{value}"],
                        "link": f"{self.wiring.rig}.{channel}",
                        "to": to,
                        "reason": f"{self._send_max} sends already wait to be published; "
                        "this one is not sent",
                    },
                )
            seq = self._send_seq[channel] = self._send_seq[channel] + 1
            self._send_queue.append((channel, value, seq))
        self._wake.set()
        return (
            "link",
            {
                "sent": f"{self.wiring.rig}.{channel}",
                "to": to,
                "value": value,
                "run": self.run,
                "seq": seq,
            },
        )

    def take(self) -> tuple[Sequence[tuple[Input, str]], Sequence[Note]]:
        """Everything for the loop since its last call (its thread, at the start of a tick):
        peer facts and received messages as inputs with their origin, and log notes."""
        if not self._pending:
            return (), ()  # the usual tick: nothing allocated
        now = self.clock()
        with self._lock:
            self._pending = False
            facts, self._facts = self._facts, []
            notes = list(self._notes)
            self._notes.clear()
            messages: list[LinkMessage] = []
            for buffer in self._buffers.values():
                messages.extend(buffer)
                buffer.clear()
        inputs: list[tuple[Input, str]] = []
        for fact in facts:
            peer = fact.peer if isinstance(fact, (PeerLost, PeerJoined)) else ""
            inputs.append((fact, f"peer:{peer}"))
        messages.sort(key=lambda m: m.arrival)
        for m in messages:
            value = m.value if m.link.carries_value else None
            inputs.append((ClientEvent(m.link.event, value), f"peer:{m.link.sender}"))
            notes.append(
                (
                    "link",
                    {
                        "received": m.link.name,
                        "event": m.link.event,
                        "value": m.value,
                        "origin": f"peer:{m.link.sender}",
                        "run": m.run,
                        "seq": m.seq,
                        "waited": round(now - m.arrival, 6),
                    },
                )
            )
        for i, (kind, data) in enumerate(notes):
            if kind == "peer" and data.get("event") == "lost" and "last_arrival" in data:
                arrival = data.pop("last_arrival")
                # the age the design bounds: handed to the engine now, on this machine's clock
                data["age"] = None if arrival is None else round(now - arrival, 6)
                data["bound"] = round(self.monitor.bound(self.tick_period), 6)
            notes[i] = (kind, data)
        return inputs, notes

    def view(self) -> dict[str, PeerView]:
        """Each peer now (any thread)."""
        with self._lock:
            return self.monitor.view()

    # --- Zenoh's threads -----------------------------------------------------------------------

    def _heartbeat_handler(self, peer: str) -> Callable[[Any], None]:
        def on_sample(sample: Any) -> None:
            try:
                self._on_heartbeat(peer, sample)
            except Exception:  # never into Zenoh's thread
                _log.exception("network %s: a heartbeat of %s", self.wiring.network, peer)

        return on_sample

    def _alive_handler(self, peer: str) -> Callable[[Any], None]:
        def on_sample(sample: Any) -> None:
            if sample.kind == self._zenoh.SampleKind.DELETE:
                with self._lock:
                    self._reports(self.monitor.token_gone(peer))

        return on_sample

    def _link_handler(self, link: Inbound) -> Callable[[Any], None]:
        def on_sample(sample: Any) -> None:
            try:
                self._on_link(link, sample)
            except Exception:
                _log.exception("network %s: a message on %s", self.wiring.network, link.name)

        return on_sample

    def _verified(self, peer: str, sample: Any) -> dict[str, Any] | None:
        """The sample's JSON body when it decodes and its MAC checks (None: dropped, said
        once per peer)."""
        payload: bytes = sample.payload.to_bytes()
        key_expr = str(sample.key_expr)
        try:
            body = json.loads(payload)
            attachment = json.loads(sample.attachment.to_bytes()) if sample.attachment else {}
            if not isinstance(body, dict) or not isinstance(attachment, dict):
                raise ValueError("not a JSON object")
            run, seq = body["run"], body["seq"]
            if not isinstance(run, str) or not isinstance(seq, int) or isinstance(seq, bool):
                raise ValueError("run must be a string and seq an integer")
        except (ValueError, KeyError, TypeError) as exc:
            self._say_once(
                self._junk_reported,
                peer,
                f"a sample on {key_expr} that is not a motiond network message ({exc}): dropped",
            )
            return None
        if self.key is not None:
            mac = attachment.get("mac")
            good = mac_of(self.key, key_expr, payload, run, seq)
            if not isinstance(mac, str) or not hmac.compare_digest(mac, good):
                with self._lock:
                    self.counts["bad_mac"] += 1
                what = "no MAC" if mac is None else "a bad MAC"
                self._say_once(
                    self._mac_reported,
                    peer,
                    f"{peer} sent {key_expr} with {what}: dropped (and every such sample "
                    "from it, said once); give every part the same network key "
                    "(its key_env variable)",
                )
                return None
        return body

    def _say_once(self, said: set[str], peer: str, text: str) -> None:
        with self._lock:
            if peer in said:
                return
            said.add(peer)
            self._note("peer", {"peer": peer, "event": "refused", "reason": text})
        _log.warning("network %s: %s", self.wiring.network, text)

    def _on_heartbeat(self, peer: str, sample: Any) -> None:
        body = self._verified(peer, sample)
        if body is None:
            return
        try:
            beat = Heartbeat.parse(body)
        except ValueError as exc:
            self._say_once(self._junk_reported, peer, f"a heartbeat that is not one ({exc})")
            return
        with self._lock:
            self._reports(self.monitor.heard(peer, beat))

    def _on_link(self, link: Inbound, sample: Any) -> None:
        body = self._verified(link.sender, sample)
        if body is None:
            return
        run, seq = body["run"], body["seq"]
        now = self.clock()
        with self._lock:
            if body.get("network") != self.wiring.network:
                return
            if not self.monitor.is_up(link.sender, run):
                self.counts["dropped"] += 1
                self._note(
                    "dropped",
                    {
                        "inputs": [f"{link.event}({body.get('value')!r})"],
                        "origin": f"peer:{link.sender}",
                        "link": link.name,
                        "reason": f"{link.sender} is not up on run {run} "
                        f"({self.monitor.state(link.sender).value}): its messages are dropped",
                    },
                )
                return
            last = self._last_seq.get((link.name, run), 0)
            if seq <= last:
                self.counts["duplicates"] += 1
                return
            self._last_seq[(link.name, run)] = seq
            buffer = self._buffers[link.name]
            if len(buffer) >= link.capacity:
                self.counts["dropped"] += 1
                self._note(
                    "dropped",
                    {
                        "inputs": [f"{link.event}({body.get('value')!r})"],
                        "origin": f"peer:{link.sender}",
                        "link": link.name,
                        "run": run,
                        "seq": seq,
                        "reason": f"the link {link.name} -> {self.wiring.rig}.{link.event} "
                        f"already holds {link.capacity} unconsumed messages (its capacity)",
                    },
                )
                return
            buffer.append(LinkMessage(link, body.get("value"), run, seq, now))
            self.counts["received"] += 1
            self._pending = True

    def _reports(self, reports: list[PeerReport]) -> None:
        """Queue each report as a fact and a note (under the lock)."""
        for r in reports:
            data: dict[str, Any] = {"peer": r.peer, "event": r.event, "run": r.run}
            if r.event == "lost":
                self._facts.append(PeerLost(r.peer))
                data["last_arrival"] = r.last_arrival
                data["detected_after"] = None if r.last_arrival is None else r.at - r.last_arrival
                for link in self.wiring.inbound:  # the model delivers only while Up
                    if link.sender == r.peer:
                        self._buffers[link.name].clear()
            elif r.event == "joined":
                self._facts.append(PeerJoined(r.peer))
            else:
                self.mismatch = self.mismatch or r
                self._mismatch_heard.set()
                data["their_hash"] = (r.their_hash or "")[:12]
                data["our_hash"] = self.wiring.hash[:12]
                _log.warning("network %s: %s", self.wiring.network, r.reason)
            data["reason"] = r.reason
            self._note("peer", data)

    def _note(self, kind: str, data: dict[str, Any]) -> None:
        """Queue a log note (under the lock)."""
        if len(self._notes) >= NOTES_KEPT:
            self._notes.popleft()
        self._notes.append((kind, data))
        self._pending = True

    # --- the links' thread ---------------------------------------------------------------------

    def _run(self) -> None:
        try:
            self._loop()
        except Exception:
            if not self._stopping.is_set():
                _log.exception("network %s: the links' thread stopped", self.wiring.network)

    def _loop(self) -> None:
        period = self.monitor.heartbeat_period
        due = self.clock()
        while not self._stopping.is_set():
            if self._priority != self._priority_set:
                self._raise_priority(self._priority)
            now = self.clock()
            if now >= due:
                self._beat()
                due = max(due + period, now)  # never a burst after a stall
            self._publish_sends()
            with self._lock:
                self._reports(self.monitor.poll())
                deadline = self.monitor.next_deadline()
            wake = due if deadline is None else min(due, deadline + 1e-4)
            self._wake.wait(max(0.0, wake - self.clock()))
            self._wake.clear()

    def _raise_priority(self, priority: int) -> None:
        """This thread to SCHED_FIFO ``priority`` (Linux: pid 0 is the calling thread)."""
        self._priority_set = priority
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (OSError, AttributeError) as exc:
            _log.warning(
                "network %s: the links' thread keeps normal scheduling (SCHED_FIFO %d "
                "refused: %s); on a loaded host heartbeats and losses may come late",
                self.wiring.network,
                priority,
                exc,
            )

    def _put(self, publisher: Any, key_expr: str, body: dict[str, Any]) -> None:
        payload = json.dumps(body, allow_nan=False, separators=(",", ":")).encode()
        attachment: dict[str, Any] = {"rig": self.wiring.rig, "run": self.run}
        if self.key is not None:
            attachment["mac"] = mac_of(self.key, key_expr, payload, body["run"], body["seq"])
        publisher.put(payload, attachment=json.dumps(attachment, separators=(",", ":")).encode())

    def _beat(self) -> None:
        self._beat_seq += 1
        w = self.wiring
        beat = Heartbeat(
            w.network, w.hash, self.run, self._beat_seq, float(self.loop_time()), self.running()
        )
        self._put(self._publishers["heartbeat"], heartbeat_key(w.rig, w.network), beat.body())
        self.counts["heartbeats_sent"] += 1

    def _publish_sends(self) -> None:
        while True:
            with self._lock:
                if not self._send_queue:
                    return
                channel, value, seq = self._send_queue.popleft()
            w = self.wiring
            body = {
                "network": w.network,
                "channel": channel,
                "value": value,
                "run": self.run,
                "seq": seq,
                "sent": float(self.loop_time()),
            }
            self._put(self._publishers[channel], link_key(w.rig, w.network, channel), body)
            self.counts["sent"] += 1
