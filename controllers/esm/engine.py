"""The engine: one call per control tick (ESM.md "One tick").

``Engine(network).step(inputs)``:

1. **latch** the inputs that arrived since the last tick: client events into a bounded FIFO
   inbox, motion finished/failed events, driver faults and a network's peer lost/joined
   into a bounded list of facts,
   sensor samples into their variables;
2. **timers**: each timed transition counts the ticks its source state and guard have held
   (saturating at its bound; reset when it fires or is disabled);
3. **round**: repeatedly fire the first enabled step in the network's fixed order until none is
   enabled, each step at most once per tick;
4. **reject** the client events still unconsumed, with a reason, and **drop** the facts no
   step took (:attr:`TickResult.dropped`): a fact is an edge — something that happened at this
   tick — so it is taken in the tick it arrives or not at all.  A fault that arrives while no
   state waits for it (or after another fact of the same tick already led away) must not
   cancel work started later, and a ``failed(m)`` of a motion already given up must not end
   the next run of ``m``;
5. **publish** the outputs and a snapshot.

The engine has no clock: time advances by ticks.  It is deterministic — the same inputs at the
same ticks give the same trace — and :meth:`Engine.idle_ticks` / :meth:`Engine.skip` let an
event-driven caller jump over ticks in which nothing can happen, with the identical trace.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from .commands import Command
from .expr import did_you_mean
from .model import Network, Step
from .semantics import StepError, apply_step
from .step_index import StepIndex
from .types import FloatType, Value, describe_type, fits

if TYPE_CHECKING:  # .live is imported by the methods that use it: the CLI's check needs none
    from .live import Template, TransitionRecord, Waiting

__all__ = [
    "ClientEvent",
    "DriverFault",
    "Engine",
    "Input",
    "MotionFailed",
    "MotionFinished",
    "PeerJoined",
    "PeerLost",
    "Rejection",
    "SensorSample",
    "Snapshot",
    "TickResult",
]


@dataclass(frozen=True)
class ClientEvent:
    """A client's event: a label declared under ``inputs.client``, with a value if it has a type."""

    label: str
    value: Value | None = None


@dataclass(frozen=True)
class MotionFinished:
    """A local controller finished ``motion`` (raises ``finished(motion)``)."""

    motion: str


@dataclass(frozen=True)
class MotionFailed:
    """A local controller gave up on ``motion`` (raises ``failed(motion)``)."""

    motion: str
    reason: str = ""


@dataclass(frozen=True)
class DriverFault:
    """A driver fault on ``joint`` (raises ``fault``, ``fault(joint)``, ``fault(joint,kind)``)."""

    joint: str
    kind: str = ""


@dataclass(frozen=True)
class PeerLost:
    """The peer rig ``peer`` of a network went silent (raises ``lost(peer)``).

    The daemon raises it when no valid heartbeat came from the peer for the network's
    ``peer_lost`` on its own clock, or the peer's liveliness token went (docs/networks.md).
    """

    peer: str


@dataclass(frozen=True)
class PeerJoined:
    """The peer rig ``peer`` of a network is heard again, or for the first time (raises
    ``joined(peer)``)."""

    peer: str


@dataclass(frozen=True)
class SensorSample:
    """A new value of a sensor declared under ``inputs.sensors``."""

    name: str
    value: Value


Input = (
    ClientEvent | MotionFinished | MotionFailed | DriverFault | PeerLost | PeerJoined | SensorSample
)


@dataclass(frozen=True)
class Rejection:
    """An input the network did not take, and why (the client is told)."""

    input: Input
    reason: str


@dataclass(frozen=True)
class Snapshot:
    """The network after a tick.

    Attributes:
        tick: the tick number (the first :meth:`Engine.step` is tick 1; tick 0 is the start).
        memory: every slot's value (``network.slot_names`` names them).
        fired: the ids of the steps fired this tick, in order (``network.steps[i]``).
    """

    tick: int
    memory: tuple[Value, ...]
    fired: tuple[int, ...]
    network: Network = field(repr=False, compare=False)

    @property
    def states(self) -> dict[str, str]:
        """Machine name → current state."""
        return {m.name: str(self.memory[m.index]) for m in self.network.machines}

    @property
    def variables(self) -> dict[str, Value]:
        """``machine.var`` (and sensor names) → value."""
        return {v.qualified: self.memory[v.slot] for v in self.network.variables}

    @property
    def fired_steps(self) -> tuple[str, ...]:
        """The fired steps as text (``machine: line (file:line)`` per member)."""
        return tuple(self.network.steps[i].describe() for i in self.fired)


@dataclass(frozen=True)
class TickResult:
    """What one tick did.

    Attributes:
        tick: the tick number.
        outputs: commands for the environment, in firing order.
        rejected: inputs not taken, with reasons.
        dropped: facts (motion finished/failed, driver faults) that no step took in this tick,
            with the states that did not take them; they are gone (a fact is an edge).
        errors: steps that could not fire (an int leaving its range, a division by zero).
        snapshot: the state after the tick.
    """

    tick: int
    outputs: tuple[Command, ...]
    rejected: tuple[Rejection, ...]
    errors: tuple[str, ...]
    snapshot: Snapshot
    dropped: tuple[Rejection, ...] = ()

    @property
    def fired(self) -> tuple[int, ...]:
        """The ids of the fired steps."""
        return self.snapshot.fired

    @property
    def quiet(self) -> bool:
        """Nothing fired, nothing came out, nothing was rejected or dropped."""
        return not (
            self.snapshot.fired or self.outputs or self.rejected or self.errors or self.dropped
        )


OnFire = Callable[[Step, list[Value]], None]


class Engine:
    """Runs a :class:`~.model.Network` one tick at a time.

    Args:
        network: the loaded network.
        inbox_size: bound of the client inbox and of the fact list (inputs beyond it are
            rejected as "inbox full").
    """

    def __init__(self, network: Network, inbox_size: int = 32) -> None:
        self.network = network
        self.inbox_size = inbox_size
        self._n = len(network.machines)
        self._mem: list[Value] = list(network.initial_memory)
        self._counters: list[int] = [0] * len(network.timed)
        self._inbox: deque[ClientEvent] = deque()
        self._facts: list[tuple[frozenset[str], Input]] = []
        self._fired = bytearray(len(network.steps))
        self._tick = 0
        self._index = StepIndex(network)
        self._kinds = [  # per step: 0 no input and no timer, 1 a client input, 2 a fact, 3 else
            0
            if s.input is None and not s.timers
            else 3
            if s.input is None
            else 2
            if s.input.kind == "fact"
            else 1
            for s in network.steps
        ]
        self._sensors = {s.name: s for s in network.sensors}
        self._accepts = _acceptance(network)
        self._records: tuple[tuple[Template, ...], ...] | None = None

    @property
    def tick(self) -> int:
        """The last tick run (0 before the first)."""
        return self._tick

    def snapshot(self, fired: tuple[int, ...] = ()) -> Snapshot:
        """The current state."""
        return Snapshot(self._tick, tuple(self._mem), fired, self.network)

    @property
    def timer_counts(self) -> tuple[int, ...]:
        """Each timer's ticks counted so far (by timer index; a copy)."""
        return tuple(self._counters)

    def transitions(self, result: TickResult) -> tuple[TransitionRecord, ...]:
        """The transition records of a tick this engine ran (:mod:`.live`): per machine that
        moved, from, to, the transition as written and why it fired; ``time`` is the tick's
        time at the network's rate [s] (None without one)."""
        from .live import step_records, tick_records

        if self._records is None:
            self._records = step_records(self.network)
        rate = self.network.rate_hz
        time = result.tick / rate if rate else None
        return tick_records(self._records, result.tick, result.fired, time)

    def waiting(self) -> tuple[Waiting, ...]:
        """What each machine is waiting for now: the transitions leaving its present state,
        with their triggers, guards (and whether they hold) and timers' progress."""
        from .live import waiting_for

        return waiting_for(self.network, tuple(self._mem), tuple(self._counters))

    # ------------------------------------------------------------------ public tick
    def step(self, inputs: Iterable[Input] = ()) -> TickResult:
        """Run one control tick with the inputs that arrived since the last one."""
        rejected: list[Rejection] = []
        outputs: list[Command] = []
        errors: list[str] = []
        dropped: list[Rejection] = []
        fired = self._advance(inputs, outputs, rejected, errors, None, dropped)
        return TickResult(
            self._tick,
            tuple(outputs),
            tuple(rejected),
            tuple(errors),
            Snapshot(self._tick, tuple(self._mem), tuple(fired), self.network),
            tuple(dropped),
        )

    def idle_ticks(self) -> int | None:
        """How many coming ticks will do nothing if no input arrives (None: all of them).

        An event-driven caller may :meth:`skip` that many ticks and get exactly the trace of
        calling :meth:`step` with no inputs for each of them.
        """
        if self._inbox:
            return 0
        for s in self._candidates():
            if self._enabled(s):
                return 0
        best: int | None = None
        mem, counters = self._mem, self._counters
        for idx, (_, slot, sources, guard, n) in enumerate(self.network.timed):
            if mem[slot] in sources and (guard is None or guard(mem)) and counters[idx] < n:
                wait = n - counters[idx] - 1
                best = wait if best is None else min(best, wait)
        return best

    def skip(self, ticks: int) -> None:
        """Advance ``ticks`` idle ticks at once (at most :meth:`idle_ticks`)."""
        idle = self.idle_ticks()
        if ticks < 0 or (idle is not None and ticks > idle):
            raise ValueError(f"cannot skip {ticks} ticks: only {idle} are idle")
        mem, counters = self._mem, self._counters
        for idx, (_, slot, sources, guard, n) in enumerate(self.network.timed):
            if mem[slot] in sources and (guard is None or guard(mem)):
                counters[idx] = min(n, counters[idx] + ticks)
            elif ticks:
                counters[idx] = 0
        self._tick += ticks

    # ------------------------------------------------------------------ internals
    def _save(self) -> tuple[tuple[Value, ...], tuple[int, ...], tuple[Input, ...]]:
        return tuple(self._mem), tuple(self._counters), tuple(i for _, i in self._facts)

    def _restore(
        self, mem: Iterable[Value], counters: Iterable[int], facts: Iterable[Input] = ()
    ) -> None:
        self._mem[:] = mem
        self._counters[:] = counters
        self._facts = [(k, i) for i in facts if (k := self._fact_keys(i))] if facts else []
        if self._inbox:
            self._inbox.clear()

    def _candidates(self) -> tuple[Step, ...]:
        return self._index.candidates(tuple(self._mem[: self._n]))

    def _fact_keys(self, event: Input) -> frozenset[str]:
        if isinstance(event, MotionFinished):
            keys = {f"finished({event.motion})"}
        elif isinstance(event, MotionFailed):
            keys = {f"failed({event.motion})"}
        elif isinstance(event, DriverFault):
            keys = {"fault", f"fault({event.joint})", f"fault({event.joint},{event.kind})"}
        elif isinstance(event, PeerLost):
            keys = {f"lost({event.peer})"}
        elif isinstance(event, PeerJoined):
            keys = {f"joined({event.peer})"}
        else:
            return frozenset()
        return frozenset(keys & self.network.fact_keys)

    def _latch(self, inputs: Iterable[Input], rejected: list[Rejection]) -> None:
        net = self.network
        for event in inputs:
            if isinstance(event, ClientEvent):
                if event.label not in net.client_events:
                    hint = did_you_mean(event.label, list(net.client_events))
                    rejected.append(Rejection(event, f"unknown client event {event.label!r}{hint}"))
                    continue
                ctype = net.client_events[event.label]
                if ctype is None and event.value is not None:
                    rejected.append(Rejection(event, f"{event.label!r} carries no value"))
                    continue
                if ctype is not None and (event.value is None or not fits(ctype, event.value)):
                    rejected.append(
                        Rejection(
                            event,
                            f"{event.label!r} needs a value of type "
                            f"{describe_type(ctype)} (got {event.value!r})",
                        )
                    )
                    continue
                if len(self._inbox) >= self.inbox_size:
                    rejected.append(Rejection(event, "client inbox full"))
                    continue
                self._inbox.append(event)
            elif isinstance(event, SensorSample):
                sensor = self._sensors.get(event.name)
                if sensor is None:
                    hint = did_you_mean(event.name, list(self._sensors))
                    rejected.append(Rejection(event, f"unknown sensor {event.name!r}{hint}"))
                elif not fits(sensor.type, event.value):
                    rejected.append(
                        Rejection(
                            event,
                            f"sensor {event.name!r} is "
                            f"{describe_type(sensor.type)} (got "
                            f"{event.value!r})",
                        )
                    )
                else:
                    v = event.value
                    self._mem[sensor.slot] = float(v) if isinstance(sensor.type, FloatType) else v
            else:
                keys = self._fact_keys(event)
                if not keys:
                    rejected.append(Rejection(event, "no transition waits for this event"))
                elif len(self._facts) >= self.inbox_size:
                    rejected.append(Rejection(event, "fact queue full"))
                else:
                    self._facts.append((keys, event))

    def _enabled(self, s: Step) -> bool:
        if s.timers:
            counters = self._counters
            for idx, n in s.timers:
                if counters[idx] < n:
                    return False
        mem = self._mem
        for g in s.guards:
            if not g(mem):
                return False
        inp = s.input
        if inp is None:
            return True
        kind = inp.kind
        if kind == "fact":
            key = inp.key
            return any(key in keys for keys, _ in self._facts)
        if not self._inbox:
            return False
        head = self._inbox[0]
        if head.label != inp.key:
            return False
        if kind == "client_value" and inp.const is not None:
            return head.value == inp.const and type(head.value) is type(inp.const)
        return True

    def _fire(self, s: Step, outputs: list[Command]) -> None:
        inp = s.input
        value: Value | None = None
        if inp is not None and inp.kind != "fact":
            value = self._inbox[0].value
        if s.commands:
            outputs += apply_step(s, self._mem, value)
        else:
            apply_step(s, self._mem, value)
        if inp is not None:
            if inp.kind == "fact":
                key = inp.key
                for i, (keys, _) in enumerate(self._facts):
                    if key in keys:
                        del self._facts[i]
                        break
            else:
                self._inbox.popleft()
        counters = self._counters
        for idx in s.reset_timers:
            counters[idx] = 0

    def _advance(
        self,
        inputs: Iterable[Input],
        outputs: list[Command],
        rejected: list[Rejection],
        errors: list[str],
        on_fire: OnFire | None,
        dropped: list[Rejection] | None = None,
    ) -> list[int]:
        self._tick += 1
        self._latch(inputs, rejected)
        self._count()
        return self._round(outputs, rejected, errors, on_fire, dropped)

    def _count(self) -> None:
        """Step 2 of a tick, in place: each timer counts the tick if its source state and
        guard hold (saturating at its bound), else starts again from 0 (:meth:`counted` is
        the same rule without side effects; the checker's tests hold them to one graph)."""
        mem, counters = self._mem, self._counters
        for idx, (_, slot, sources, guard, n) in enumerate(self.network.timed):
            if mem[slot] in sources and (guard is None or guard(mem)):
                if counters[idx] < n:
                    counters[idx] += 1
            else:
                counters[idx] = 0

    def counted(self, mem: Sequence[Value], counters: Sequence[int]) -> tuple[int, ...]:
        """The timer counters after a tick's count, from the memory after its latch: each
        timer counts the tick [ticks] if its source state and guard hold (saturating at its
        bound), else starts again from 0.  No side effects."""
        out: list[int] = []
        for (_, slot, sources, guard, n), c in zip(self.network.timed, counters, strict=True):
            if mem[slot] in sources and (guard is None or guard(mem)):
                out.append(c + 1 if c < n else c)
            else:
                out.append(0)
        return tuple(out)

    def _round(
        self,
        outputs: list[Command],
        rejected: list[Rejection],
        errors: list[str],
        on_fire: OnFire | None,
        dropped: list[Rejection] | None = None,
    ) -> list[int]:
        """Steps 3 and 4 of a tick, after the latch and the timers: fire the first enabled
        step until none is, then reject the client events and drop the facts left.  It reads
        the timers only through :meth:`_enabled` (``counter < bound``) and writes them only
        by resetting fired steps' timers to 0, so two counters that agree on every
        ``counter >= bound`` give the same round (the checker's memo relies on it)."""
        mem = self._mem
        flags = self._fired
        fired: list[int] = []
        tried: list[int] = []
        cache, n, kinds, counters = self._index.cache, self._n, self._kinds, self._counters
        inbox, facts = self._inbox, self._facts
        while True:
            cands = cache.get(tuple(mem[:n]))
            if cands is None:
                cands = self._candidates()
            for s in cands:
                sid = s.id
                if flags[sid]:
                    continue
                kind = kinds[sid]
                if kind == 0:  # no input, no timer: its guards decide (as in _enabled)
                    ok = True
                    for g in s.guards:
                        if not g(mem):
                            ok = False
                            break
                    if not ok:
                        continue
                elif (kind == 1 and not inbox) or (kind == 2 and not facts):
                    continue  # it takes a client event or a fact, and none is there
                elif not self._enabled(s):
                    continue
                flags[sid] = 1
                tried.append(sid)
                try:
                    if kind == 0:  # no input to consume: _fire without it
                        if s.commands:
                            outputs += apply_step(s, mem)
                        else:
                            apply_step(s, mem)
                        for idx in s.reset_timers:
                            counters[idx] = 0
                    else:
                        self._fire(s, outputs)
                except StepError as exc:
                    errors.append(str(exc))
                    break
                fired.append(sid)
                if on_fire is not None:
                    on_fire(s, mem)
                break
            else:
                break
        for i in tried:
            flags[i] = 0
        if self._inbox:
            head = self._inbox.popleft()
            rejected.append(Rejection(head, self._reason(head)))
            while self._inbox:  # the inbox is FIFO: nothing behind a refused head is taken
                event = self._inbox.popleft()
                rejected.append(
                    Rejection(
                        event,
                        f"queued behind {head.label!r}, which was not "
                        f"accepted ({self._reason(event)})",
                    )
                )
        if self._facts:  # a fact is an edge: taken in the tick it arrived, or gone
            if dropped is not None:
                now = ", ".join(f"{m.name} is {self._mem[m.index]}" for m in self.network.machines)
                for keys, fact in self._facts:
                    key = ", ".join(sorted(keys))
                    dropped.append(Rejection(fact, f"{key} not taken now ({now}); not kept"))
            self._facts.clear()
        return fired

    def _reason(self, event: ClientEvent) -> str:
        where = self._accepts.get(event.label, {})
        now = ", ".join(
            f"{m.name} is {self._mem[m.index]}" for m in self.network.machines if m.name in where
        )
        if not where:
            return f"no transition takes {event.label!r}"
        accepted = "; ".join(f"{m} in {', '.join(sorted(s))}" for m, s in where.items())
        return f"not accepted now ({now}); {event.label!r} is taken by {accepted}"


def _acceptance(network: Network) -> Mapping[str, dict[str, set[str]]]:
    out: dict[str, dict[str, set[str]]] = {}
    for s in network.steps:
        if s.input is not None and s.input.kind in ("client", "client_value"):
            for t in s.members:
                if t.event == s.input.key or any(r[0] == s.input.key for r in t.receives):
                    out.setdefault(s.input.key, {}).setdefault(t.machine_name, set()).add(t.source)
    return out
