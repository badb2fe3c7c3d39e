"""The behaviour network live: a bounded history of its transitions and refused inputs, and a
view of where it is and what it waits for (``GET /v1/esm/live``, ``motionctl esm``).

The loop thread calls :meth:`BehaviourHistory.record` once per tick it steps the network (a
lock held for a few appends); clients read :meth:`BehaviourHistory.view` from any thread.  The
view's "waiting for" is computed on the client's thread from the last tick's *copies* of the
network's memory and timer counters (:func:`motiond.controllers.esm.live.waiting_for`), never
from the running engine.
"""

from __future__ import annotations

import itertools
import threading
from collections import deque
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from pydantic import Field

from motiond.daemon.telemetry import Reply, json_ready

if TYPE_CHECKING:  # the reply models are imported by clients, which need no ESM package
    from motiond.controllers.esm import ClientEvent, Network, Rejection, TickResult
    from motiond.controllers.esm.live import TransitionRecord

__all__ = [
    "HISTORY_SIZE",
    "BehaviourHistory",
    "BehaviourLive",
    "RefusedInput",
    "TransitionEntry",
    "WaitingEntry",
    "describe_input",
]

HISTORY_SIZE = 1000
"""Transitions and refused inputs kept (each; the oldest go first)."""


class TransitionEntry(Reply):
    """One machine's move (:class:`~motiond.controllers.esm.live.TransitionRecord`)."""

    seq: int = Field(description="1, 2, … in the order they fired")
    tick: int = Field(description="the network's tick (1 = its first step)")
    time: float = Field(description="the loop clock at that tick [s]")
    machine: str
    source: str = Field(description="the state it left")
    target: str = Field(description="the state it entered")
    label: str = Field(description="the transition as written")
    reason: str = Field(description="why it fired: event, fact, timer, rendezvous, guard")
    where: str = Field(description="file:line of the transition")


class RefusedInput(Reply):
    """An input the network did not take: a client event (``rejected``) or a fact no state
    waited for (``dropped``)."""

    seq: int
    tick: int
    time: float = Field(description="the loop clock at that tick [s]")
    kind: str = Field(description="rejected (a client event) or dropped (a fact)")
    input: str = Field(description="the event or fact, e.g. stop, finished(hop)")
    reason: str


class WaitingEntry(Reply):
    """A transition leaving a machine's present state, and what it needs."""

    machine: str
    state: str
    target: str
    label: str = Field(description="the transition as written")
    where: str = Field(description="file:line")
    needs: str = Field(description="trigger, guard (and whether it holds), timer progress")
    trigger: str | None = None
    guard: str = ""
    guard_holds: bool | None = None
    timer_ticks: list[int] | None = Field(
        default=None, description="[counted, needed] ticks of its after:"
    )


class BehaviourLive(Reply):
    """The behaviour network now: states, variables, what each machine waits for, and the last
    transitions and refused inputs."""

    tick: int = Field(description="the network's last tick (0: not stepped yet)")
    time: float = Field(description="the loop clock at that tick [s]")
    states: dict[str, str]
    variables: dict[str, Any]
    waiting: list[WaitingEntry]
    transitions: list[TransitionEntry] = Field(description="the last ones, oldest first")
    refused: list[RefusedInput] = Field(description="the last ones, oldest first")
    kept: int = Field(description="how many transitions the daemon keeps (the ring's size)")


def describe_input(i: object) -> str:
    """An input as the network names it: ``stop``, ``speed=2``, ``finished(hop)``,
    ``fault(knee,overload)``."""
    label = getattr(i, "label", None)
    if label is not None:
        value = getattr(i, "value", None)
        return str(label) if value is None else f"{label}={value}"
    if hasattr(i, "joint"):
        kind = getattr(i, "kind", "")
        return f"fault({i.joint},{kind})" if kind else f"fault({i.joint})"
    motion = getattr(i, "motion", None)
    if motion is not None:
        return f"{'failed' if hasattr(i, 'reason') else 'finished'}({motion})"
    return repr(i)


class BehaviourHistory:
    """The last :data:`HISTORY_SIZE` transitions and refused inputs of a network (thread-safe).

    Args:
        network: the network the loop runs.
        size: entries kept of each kind.
    """

    def __init__(self, network: Network, size: int = HISTORY_SIZE) -> None:
        self.network = network
        self.size = size
        self._lock = threading.Lock()
        self._transitions: deque[tuple[int, TransitionRecord, float]] = deque(maxlen=size)
        self._refused: deque[tuple[int, str, Rejection, int, float]] = deque(maxlen=size)
        self._seq = itertools.count(1)
        self._refused_seq = itertools.count(1)
        self._last: tuple[TickResult, tuple[int, ...], float] | None = None

    def record(
        self,
        result: TickResult,
        records: Sequence[TransitionRecord],
        counters: tuple[int, ...],
        t: float,
    ) -> list[dict[str, Any]]:
        """Keep one tick (on the loop thread: a few appends, no models built): its transition
        records, its refused inputs (``result.rejected`` and ``result.dropped``; the loop adds
        with :meth:`refuse` the client events it refused after the step), and the memory and
        timer counters (copies) for the view.

        Returns:
            the records as dictionaries with their ``seq`` (the ``transitions`` of the log's
            ``transition`` entry).
        """
        out: list[dict[str, Any]] = []
        with self._lock:
            self._last = (result, counters, t)
            for r in records:
                seq = next(self._seq)
                self._transitions.append((seq, r, t))
                out.append(
                    {
                        "seq": seq,
                        "tick": r.tick,
                        "machine": r.machine,
                        "source": r.source,
                        "target": r.target,
                        "label": r.label,
                        "reason": r.reason,
                        "where": r.where,
                    }
                )
            for kind, items in (
                ("rejected", result.rejected),
                ("dropped", result.dropped),
            ):
                for x in items:
                    self._refused.append((next(self._refused_seq), kind, x, result.tick, t))
        return out

    def refuse(self, event: ClientEvent, reason: str, tick: int, t: float) -> None:
        """Keep a client event the network took but whose work could not start (the loop
        answers it *not accepted* with ``reason``)."""
        from motiond.controllers.esm import Rejection

        with self._lock:
            self._refused.append(
                (next(self._refused_seq), "rejected", Rejection(event, reason), tick, t)
            )

    def transitions(self, last: int | None = None) -> list[TransitionEntry]:
        """The last ``last`` transitions kept (all when None), oldest first."""
        with self._lock:
            kept = list(self._transitions)
        if last is not None:
            kept = kept[-last:] if last > 0 else []
        return [
            TransitionEntry(
                seq=seq,
                tick=r.tick,
                time=t,
                machine=r.machine,
                source=r.source,
                target=r.target,
                label=r.label,
                reason=r.reason,
                where=r.where,
            )
            for seq, r, t in kept
        ]

    def refused(self, last: int | None = None) -> list[RefusedInput]:
        """The last ``last`` refused inputs kept (all when None), oldest first."""
        with self._lock:
            kept = list(self._refused)
        if last is not None:
            kept = kept[-last:] if last > 0 else []
        return [
            RefusedInput(
                seq=seq,
                tick=tick,
                time=t,
                kind=kind,
                input=describe_input(x.input),
                reason=x.reason,
            )
            for seq, kind, x, tick, t in kept
        ]

    def view(self, last: int = 20) -> BehaviourLive:
        """States, variables, what each machine waits for, and the ``last`` transitions and
        refused inputs."""
        from motiond.controllers.esm.live import waiting_for

        net = self.network
        with self._lock:
            latest = self._last
        transitions = self.transitions(last)
        refused = self.refused(last)
        if latest is None:
            memory: Sequence[object] = net.initial_memory
            counters: tuple[int, ...] = (0,) * len(net.timed)
            tick, t = 0, 0.0
        else:
            result, counters, t = latest
            memory = result.snapshot.memory
            tick = result.tick
        waiting = [
            WaitingEntry(
                machine=w.machine,
                state=w.state,
                target=w.target,
                label=w.label,
                where=w.where,
                needs=w.describe(),
                trigger=w.trigger,
                guard=w.guard,
                guard_holds=w.guard_holds,
                timer_ticks=list(w.timer) if w.timer is not None else None,
            )
            for w in waiting_for(net, memory, counters)  # type: ignore[arg-type]
        ]
        return BehaviourLive(
            tick=tick,
            time=t,
            states={m.name: str(memory[m.index]) for m in net.machines},
            variables=json_ready({v.qualified: memory[v.slot] for v in net.variables}),
            waiting=waiting,
            transitions=transitions,
            refused=refused,
            kept=self.size,
        )
