"""Whether each peer of a network part is there: Unknown → Up → Lost → Up (docs/networks.md).

A pure state machine per peer rig, fed with the peer's heartbeats as they arrive, the deletion of
its liveliness token and the watcher's own monotonic clock (injected: tests step it by hand).
Clocks are never compared across machines: a heartbeat's ``sent`` stamp is the sender's and is
only carried along; every age here is the watcher's clock now minus the watcher's clock when a
heartbeat *arrived*.

- **Unknown** (start) → **Up** on the first valid heartbeat: :class:`PeerReport` ``joined``.
- **Up** → **Lost** when no valid heartbeat arrived for more than ``peer_lost`` seconds
  (:meth:`PeerMonitor.poll`), or the peer's liveliness token went
  (:meth:`PeerMonitor.token_gone`): ``lost``.
- **Lost** → **Up** on a newer valid heartbeat: ``joined``.
- A heartbeat of a **new run** (the peer restarted: its run id is new each start) while Up is
  ``lost`` (the run we knew is gone) then ``joined``; heartbeats of a run already replaced are
  stale and ignored.
- Within one run a heartbeat whose ``seq`` is not above the last one is a duplicate or came out
  of order: ignored (it never refreshes the peer's age).
- A heartbeat saying its sender is still **starting** (``running: false``: the daemon is bringing
  its servos up) makes nothing Up and refreshes nothing: a peer is Up once its loop runs, so the
  gaps of a busy start-up are never taken for a loss. (A new run's first heartbeat still ends
  the old run: lost.)
- A heartbeat naming another network or hash is not valid: the peer is never Up on it (nor does
  it change an Up peer's state), and ``mismatch`` is reported once per peer and hash, with what
  to do.

The bound (design: ``lost(peer)`` reaches the engine at most ``peer_lost + heartbeat period +
one tick`` after the last heartbeat arrived) is :meth:`PeerMonitor.bound`.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from motiond.daemon.kinds import PeerChange, PeerEvent

__all__ = [
    "HEARTBEATS_PER_LOST",
    "Heartbeat",
    "PeerMonitor",
    "PeerReport",
    "PeerState",
    "PeerView",
]

HEARTBEATS_PER_LOST = 5
"""Heartbeats a part sends per ``peer_lost``: its heartbeat period is ``peer_lost / 5``."""

RETIRED_RUNS = 16
"""Replaced runs remembered per peer (their late heartbeats are ignored)."""


class PeerState(enum.Enum):
    """Where a peer stands for the watcher."""

    UNKNOWN = "unknown"
    UP = "up"
    LOST = "lost"


@dataclass(frozen=True)
class Heartbeat:
    """One heartbeat as a part publishes it on ``motiond/<rig>/net/<network>/heartbeat``.

    Attributes:
        network: the network's name.
        hash: the network's hash (hex sha256) the sender runs.
        run: the sender's run id (new each time its daemon starts).
        seq: the heartbeat's number in that run (1, 2, …).
        sent: the sender's loop time when it sent it [s] — the sender's clock, carried only.
        running: whether the sender's loop runs its behaviour (False while the daemon is still
            starting: its servos coming up, heartbeats already out so that a part of another
            network is refused at once — such a peer is not Up yet, and gaps while it starts
            are not losses).
    """

    network: str
    hash: str
    run: str
    seq: int
    sent: float
    running: bool = True

    def body(self) -> dict[str, Any]:
        """The JSON payload."""
        return {
            "network": self.network,
            "hash": self.hash,
            "run": self.run,
            "seq": self.seq,
            "sent": self.sent,
            "running": self.running,
        }

    @classmethod
    def parse(cls, body: object) -> Heartbeat:
        """A heartbeat from its decoded JSON payload.

        Raises:
            ValueError: not a heartbeat (a field missing or of the wrong type).
        """
        if not isinstance(body, Mapping):
            raise ValueError(f"a heartbeat is a JSON object (got {type(body).__name__})")
        network, digest, run = body.get("network"), body.get("hash"), body.get("run")
        seq, sent = body.get("seq"), body.get("sent")
        if not (isinstance(network, str) and isinstance(digest, str) and isinstance(run, str)):
            raise ValueError("a heartbeat needs network, hash and run as strings")
        if not isinstance(seq, int) or isinstance(seq, bool) or seq < 0:
            raise ValueError(f"a heartbeat's seq is a non-negative integer (got {seq!r})")
        if not isinstance(sent, (int, float)) or isinstance(sent, bool) or not math.isfinite(sent):
            raise ValueError(f"a heartbeat's sent is a finite number of seconds (got {sent!r})")
        running = body.get("running", True)
        if not isinstance(running, bool):
            raise ValueError(f"a heartbeat's running is true or false (got {running!r})")
        return cls(network, digest, run, seq, float(sent), running)


@dataclass(frozen=True)
class PeerReport:
    """Something that happened to a peer, for the behaviour (``joined``/``lost`` facts) and the
    event log (``peer`` entries).

    Attributes:
        peer: the peer rig.
        event: ``joined``, ``lost`` or ``mismatch``.
        at: the watcher's clock when it happened [s].
        run: the peer's run concerned (None: none known).
        last_arrival: the watcher's clock when the last valid heartbeat of the peer arrived [s]
            (None: none yet).
        reason: why, in words.
        their_hash: a mismatch's hash (the peer's).
    """

    peer: str
    event: PeerEvent
    at: float
    run: str | None
    last_arrival: float | None
    reason: str
    their_hash: str | None = None

    def age(self, now: float) -> float | None:
        """``now`` minus the last valid heartbeat's arrival [s] (watcher clock; None: none)."""
        return None if self.last_arrival is None else now - self.last_arrival


@dataclass(frozen=True)
class PeerView:
    """A peer as the watcher sees it now.

    Attributes:
        state: unknown, up or lost.
        run: the peer's run (None: never heard).
        heartbeat_age: since its last valid heartbeat arrived [s] (None: none yet).
        heartbeats: valid heartbeats taken so far (all runs).
        since: the watcher's clock when the state was entered [s].
        reason: why it is in that state.
    """

    state: PeerState
    run: str | None
    heartbeat_age: float | None
    heartbeats: int
    since: float
    reason: str


@dataclass
class _Peer:
    state: PeerState = PeerState.UNKNOWN
    run: str | None = None
    seq: int = -1
    arrival: float | None = None
    heartbeats: int = 0
    since: float = 0.0
    reason: str = "no heartbeat heard yet"
    retired: deque[str] = field(default_factory=lambda: deque(maxlen=RETIRED_RUNS))
    mismatched_runs: set[str] = field(default_factory=set)
    reported_hashes: set[str] = field(default_factory=set)


class PeerMonitor:
    """Each peer's state for one part of a network (not thread-safe: one caller at a time).

    Example::

        monitor = PeerMonitor("lamp-follows-arm", digest, ["arm"], 0.5, time.monotonic)
        reports = monitor.heard("arm", Heartbeat.parse(body))   # on each heartbeat
        reports += monitor.poll()                                # at monitor.next_deadline()

    Args:
        network: the network's name.
        hash: the network's hash this part runs.
        peers: the rigs this part hears (others' heartbeats are ignored).
        peer_lost: a peer silent longer than this is lost [s].
        clock: the watcher's monotonic clock [s].
    """

    def __init__(
        self,
        network: str,
        hash: str,
        peers: Iterable[str],
        peer_lost: float,
        clock: Callable[[], float],
    ) -> None:
        if not (math.isfinite(peer_lost) and peer_lost > 0):
            raise ValueError(f"peer_lost must be a positive number of seconds (got {peer_lost})")
        self.network = network
        self.hash = hash
        self.peer_lost = peer_lost
        self.clock = clock
        now = clock()
        self._peers = {p: _Peer(since=now) for p in peers}

    @property
    def heartbeat_period(self) -> float:
        """How often a part sends its heartbeat [s] (``peer_lost / 5``)."""
        return self.peer_lost / HEARTBEATS_PER_LOST

    def bound(self, tick_period: float) -> float:
        """The longest time from a peer's last heartbeat's arrival to its ``lost(peer)`` in the
        engine's inputs [s]: ``peer_lost`` (the silence), one heartbeat period (the heartbeat
        that would have come) and one tick (the loop takes the fact at its next tick)."""
        return self.peer_lost + self.heartbeat_period + tick_period

    @property
    def peers(self) -> tuple[str, ...]:
        """The peers watched."""
        return tuple(self._peers)

    def state(self, peer: str) -> PeerState:
        """``peer``'s state (KeyError: not a peer)."""
        return self._peers[peer].state

    def run(self, peer: str) -> str | None:
        """The run of ``peer`` taken as current (None: none heard)."""
        return self._peers[peer].run

    def is_up(self, peer: str, run: str | None = None) -> bool:
        """Whether ``peer`` is Up (and, given ``run``, Up on that run)."""
        p = self._peers.get(peer)
        return p is not None and p.state is PeerState.UP and (run is None or p.run == run)

    def heard(self, peer: str, beat: Heartbeat) -> list[PeerReport]:
        """A heartbeat of ``peer`` arrived now: what changed."""
        p = self._peers.get(peer)
        if p is None:
            return []
        now = self.clock()
        if beat.network != self.network or beat.hash != self.hash:
            return self._mismatch(peer, p, beat, now)
        if beat.run in p.retired or beat.run in p.mismatched_runs:
            return []  # a run already replaced (late), or one that ran another network
        reports: list[PeerReport] = []
        new_run = p.run is not None and p.run != beat.run
        if p.run != beat.run:  # the first heartbeat, or a restarted peer
            if p.run is not None:
                p.retired.append(p.run)
                if p.state is PeerState.UP:
                    reports.append(
                        self._enter(peer, p, PeerState.LOST, now, f"restarted (new run {beat.run})")
                    )
            p.run, p.seq = beat.run, -1
        elif beat.seq <= p.seq:
            return []  # a duplicate, or out of order: never refreshes the age
        p.seq = beat.seq
        if not beat.running:  # starting: known (its run), not Up, its silences not losses
            if p.state is not PeerState.UP:
                p.reason = "starting (its servos are coming up; not running its behaviour yet)"
            return reports
        p.arrival = now
        p.heartbeats += 1
        if p.state is not PeerState.UP:
            why = (
                "first heartbeat"
                if p.state is PeerState.UNKNOWN
                else f"restarted (new run {beat.run})"
                if new_run
                else "heard again"
            )
            reports.append(self._enter(peer, p, PeerState.UP, now, why))
        return reports

    def token_gone(self, peer: str) -> list[PeerReport]:
        """``peer``'s liveliness token was deleted (its session closed): lost if it was Up."""
        p = self._peers.get(peer)
        if p is None or p.state is not PeerState.UP:
            return []
        reason = "its liveliness token went (the daemon stopped or its session closed)"
        return [self._enter(peer, p, PeerState.LOST, self.clock(), reason)]

    def poll(self) -> list[PeerReport]:
        """The peers Up whose last heartbeat arrived more than ``peer_lost`` ago: lost now."""
        now = self.clock()
        reports = []
        for peer, p in self._peers.items():
            if p.state is PeerState.UP and p.arrival is not None:
                silent = now - p.arrival
                if silent > self.peer_lost:
                    reason = f"no heartbeat for {silent:.3f} s (peer_lost {self.peer_lost:g} s)"
                    reports.append(self._enter(peer, p, PeerState.LOST, now, reason))
        return reports

    def next_deadline(self) -> float | None:
        """The watcher's clock at which the first Up peer's silence reaches ``peer_lost`` [s]
        (poll just after it; None: no peer is Up)."""
        times = [
            p.arrival + self.peer_lost
            for p in self._peers.values()
            if p.state is PeerState.UP and p.arrival is not None
        ]
        return min(times) if times else None

    def view(self) -> dict[str, PeerView]:
        """Every peer now."""
        now = self.clock()
        return {
            peer: PeerView(
                p.state,
                p.run,
                None if p.arrival is None else now - p.arrival,
                p.heartbeats,
                p.since,
                p.reason,
            )
            for peer, p in self._peers.items()
        }

    def _enter(self, peer: str, p: _Peer, state: PeerState, now: float, reason: str) -> PeerReport:
        p.state, p.since, p.reason = state, now, reason
        event: PeerChange = "joined" if state is PeerState.UP else "lost"
        return PeerReport(peer, event, now, p.run, p.arrival, reason)

    def _mismatch(self, peer: str, p: _Peer, beat: Heartbeat, now: float) -> list[PeerReport]:
        # Not valid: it never makes the peer Up, and it does not unmake an Up one either (a
        # peer restarted on another network stops its valid heartbeats and its old session's
        # liveliness token goes: it is lost by those).
        reports: list[PeerReport] = []
        p.mismatched_runs.add(beat.run)
        if beat.hash in p.reported_hashes:
            return reports
        p.reported_hashes.add(beat.hash)
        theirs = f"network {beat.network!r} hash {beat.hash[:12]}"
        ours = f"network {self.network!r} hash {self.hash[:12]}"
        reason = (
            f"network_mismatch: {peer} (run {beat.run}) runs {theirs}, this part runs {ours}; "
            "start every part from the same network file"
        )
        if p.state is not PeerState.UP:
            p.reason = reason
        reports.append(
            PeerReport(peer, "mismatch", now, beat.run, p.arrival, reason, their_hash=beat.hash)
        )
        return reports
