"""Breadth-first exploration of a network's composed state space (for :mod:`.checker`).

Two explorers share one search: :class:`AnyExplorer` fires one enabled step at a time with
:func:`~.semantics.apply_step` (untimed, inputs whenever acceptable) and :class:`EngineExplorer`
runs the engine's own tick with at most one environment input per tick, each tick's round run
once per (memory after the latch, what arrived, which timers have run out) and reused.  The
search records, for every state, its parent and the edge that reached it first, so paths are
shortest.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field
from typing import cast

from .commands import Command
from .engine import (
    ClientEvent,
    DriverFault,
    Engine,
    Input,
    MotionFailed,
    MotionFinished,
    PeerJoined,
    PeerLost,
    Rejection,
    SensorSample,
)
from .model import Network, Step, Transition
from .semantics import StepError, apply_step
from .step_index import StepIndex
from .symmetry import Symmetry
from .tick_codegen import CompiledTick, compiled_tick, is_compiled
from .types import IntType, Type, Value, describe_type, domain, is_finite

__all__ = [
    "MAX_ENUMERATED_VALUES",
    "MAX_ORDER_CHOICES",
    "AnyExplorer",
    "Edge",
    "EngineExplorer",
    "Explorer",
    "Graph",
    "SearchBudget",
    "Trouble",
    "explore",
]

MAX_ENUMERATED_VALUES = 4096
"""The most values of one sensor or client value the checker enumerates when it cannot
abstract them (a slot read otherwise than by comparisons with constants)."""

MAX_CANDIDATE_CACHE = 1 << 16
"""The most combinations of machine states whose candidate steps are kept (beyond it they are
found again from the index, which costs a few dictionary look-ups per machine)."""

MAX_ORDER_CHOICES = 100
"""The most "choice resolved only by firing order" pairs recorded (each is one warning; a
machine with 1000 alternatives from one state has half a million pairs)."""

STATE_BYTES = 400
"""Estimated bytes per explored state besides its key (index entry, parent, edge lists)."""

EDGE_BYTES = 150
"""Estimated bytes per explored edge (the successor entry and its edge tuple)."""

ROUND_BYTES = 600
"""Estimated bytes per round an engine-mode search keeps (its tuples and dictionary entry;
the memory after it is shared with the state it leads to)."""


class SearchBudget:
    """States, time and memory a check may spend, shared by its passes and modes.

    Args:
        states: the most states per mode.
        seconds: the time budget [s] for the whole check (needs ``clock``), or None.
        memory: the memory budget [bytes] for the search's graphs (estimated from the sizes
            of the states and edges held), or None.
        clock: a monotonic clock [s] (controllers have none; the daemon and CLI pass theirs).
    """

    def __init__(
        self,
        states: int,
        seconds: float | None = None,
        memory: float | None = None,
        clock: Callable[[], float] | None = None,
    ) -> None:
        self.states = states
        self.seconds = seconds
        self.memory = memory
        self.clock = clock
        self.deadline: float | None = None
        if clock is not None and seconds is not None:
            self.deadline = clock() + seconds
        self.held_bytes = 0.0  # graphs of earlier modes still held
        self.stopped = ""  # what stopped the search, for the report

    def stop(self, why: str) -> None:
        """Record the first reason the search stopped short."""
        if not self.stopped:
            self.stopped = why

    def out_of_time(self) -> bool:
        """Whether the time budget is spent (recorded as the reason)."""
        if self.deadline is not None and self.clock is not None and self.clock() > self.deadline:
            self.stop(f"its time budget of {self.seconds:g} s")
            return True
        return False

    def out_of_memory(self, estimate: float) -> bool:
        """Whether ``estimate`` [bytes] plus earlier graphs exceeds the memory budget."""
        if self.memory is not None and self.held_bytes + estimate > self.memory:
            self.stop(f"its memory budget of {self.memory / 1e6:g} MB (estimated)")
            return True
        return False


class OutOfBudget(Exception):
    """An expansion stopped because its budget is spent (``SearchBudget.stopped`` says which)."""


def _size(obj: object) -> int:
    """Bytes of a state key: its tuples and frozensets, two levels down (shared atoms once)."""
    size = sys.getsizeof
    total = size(obj)
    if isinstance(obj, (tuple, frozenset)):
        for item in obj:
            total += size(item)
            if item and isinstance(item, (tuple, frozenset)):
                total += sum(map(size, item)) // 4
    return total


Edge = tuple[int, str, tuple[int, ...]]  # ticks elapsed (0 in any mode), event, fired steps
AnyState = tuple[tuple[Value, ...], frozenset[str]]  # memory, running motions
EngineState = tuple[
    tuple[Value, ...],  # memory
    tuple[int, ...],  # timer counters
    tuple[Input, ...],  # queued facts
    frozenset[str],  # running motions
    tuple[tuple[str, int], ...],  # ticks since each ends_within-bounded motion started
]


@dataclass
class Trouble:
    kind: str
    name: str
    state: int
    edge: Edge | None
    mem: tuple[Value, ...] | None
    message: str = ""
    where: str = ""


@dataclass
class Graph:
    keys: list[Hashable] = field(default_factory=list)
    mems: list[tuple[Value, ...]] = field(default_factory=list)
    parent: list[int] = field(default_factory=list)
    via: list[Edge | None] = field(default_factory=list)
    succ: list[list[tuple[int, Edge]]] = field(default_factory=list)
    exhaustive: bool = True
    edges: int = 0
    bytes: float = 0.0  # the estimated memory it holds


class Explorer:
    def __init__(self, network: Network) -> None:
        self.net = network
        self.n = len(network.machines)
        self.troubles: dict[tuple[str, str], Trouble] = {}
        self.choices: dict[tuple[int, int], tuple[int, Step, Step]] = {}
        self.deadlocks: list[int] = []
        self.seen: set[tuple[int, Value]] = set()
        self.mid_goal: list[set[int]] = [set() for _ in network.reach]
        self.witnesses: dict[str, Trouble] = {}  # possibly: the first state satisfying it
        self.stays: set[int] = set()  # engine mode: states where time may pass forever
        self.by_text: dict[str, Input] = {}
        self.incomplete = ""  # why some inputs' values could not all be explored
        self._values: dict[int, Sequence[Value]] = {}
        self.budget: SearchBudget | None = None
        self._watched = bool(network.invariants or network.possibly)
        self.held = 0.0  # the graph's estimated bytes before this expansion
        self.state_bytes = 0

    def kept_bytes(self) -> float:
        """What the explorer keeps besides the graph [bytes] (estimated)."""
        return 0.0

    def produced(self, n: int) -> None:
        """Called as an expansion produces its ``n``-th successor: one state can have
        thousands, so time and memory are looked at within it too (every 64)."""
        budget = self.budget
        if n & 63 or budget is None:
            return
        if budget.out_of_time() or budget.out_of_memory(self.held + n * self.state_bytes):
            raise OutOfBudget

    def values(self, slot: int | None, t: Type, what: str) -> Sequence[Value]:
        """The values the search tries for an input of type ``t`` written to ``slot``: the
        network's abstraction when it has one, else the whole finite range (at most
        :data:`MAX_ENUMERATED_VALUES`; beyond that the search is incomplete)."""
        if slot is not None and slot in self.net.abstract_values:
            return self.net.abstract_values[slot]
        key = -1 if slot is None else slot
        cached = self._values.get(key) if slot is not None else None
        if cached is not None:
            return cached
        full = domain(t)
        count = (
            t.hi - t.lo + 1
            if isinstance(t, IntType) and t.lo is not None and t.hi is not None
            else len(full)
        )
        if count > MAX_ENUMERATED_VALUES:
            self.incomplete = self.incomplete or (
                f"{what} ({describe_type(t)}) has {count} values and is read otherwise "
                "than by comparisons with constants, so each would be explored; only the "
                f"first {MAX_ENUMERATED_VALUES} were: narrow its range"
            )
            full = full[:MAX_ENUMERATED_VALUES]
        if slot is not None:
            self._values[key] = full
        return full

    def index_steps(self) -> None:
        """The index of :meth:`candidates` (built by the explorers that use it)."""
        self._index = StepIndex(self.net, MAX_CANDIDATE_CACHE)

    def candidates(self, mem: Sequence[Value]) -> tuple[Step, ...]:
        """The steps whose every member's source state is current, in firing order (from the
        index by source state, :meth:`index_steps`; cached for up to
        :data:`MAX_CANDIDATE_CACHE` combinations)."""
        return self._index.candidates(tuple(mem[: self.n]))

    def invariants(self, mem: Sequence[Value], state: int, edge: Edge | None) -> None:
        if not self._watched:
            return
        for p in self.net.possibly:
            if p.text not in self.witnesses and p.fn(mem):
                self.witnesses[p.text] = Trouble(
                    "possibly", p.text, state, edge, tuple(mem), "", str(p.span)
                )
                self._watched = not self._all_reported()
        for p in self.net.invariants:
            if p.fn(mem) and ("invariant", p.text) not in self.troubles:
                self.troubles[("invariant", p.text)] = Trouble(
                    "invariant",
                    p.text,
                    state,
                    edge,
                    tuple(mem),
                    f"invariant violated: never {p.text!r}",
                    str(p.span),
                )
                self._watched = not self._all_reported()

    def _all_reported(self) -> bool:
        """Whether every ``never:`` condition is violated and every ``possibly:`` witnessed
        already: then nothing more can be reported (each report keeps its first occurrence)
        and the search stops looking."""
        net = self.net
        return all(p.text in self.witnesses for p in net.possibly) and all(
            ("invariant", p.text) in self.troubles for p in net.invariants
        )

    def step_error(self, exc: StepError, state: int, edge: Edge) -> None:
        key = ("step_error", exc.step.label)
        if key not in self.troubles:
            t = _failing_member(exc)
            self.troubles[key] = Trouble(
                "step_error",
                exc.step.label,
                state,
                edge,
                None,
                f"a step cannot fire: {exc.message}",
                str(t.span),
            )

    def final(self, mem: Sequence[Value]) -> bool:
        return any(mem[m.index] in m.final for m in self.net.machines)

    def initial(self) -> Hashable:
        raise NotImplementedError

    def memory(self, key: Hashable) -> tuple[Value, ...]:
        raise NotImplementedError

    def successors(self, key: Hashable, state: int) -> list[tuple[Edge, Hashable]]:
        raise NotImplementedError


def _failing_member(exc: StepError) -> Transition:
    """The transition of a step whose assignment failed — its own, or the receive of a
    rendezvous into its variable — else the step's first (a step of a rendezvous or of a
    shared event has one per machine)."""
    w = exc.write
    for t in exc.step.members:
        if w is not None and (
            any(x is w for x in t.writes) or any(slot == w.slot for _, slot, _ in t.receives)
        ):
            return t
    return exc.step.members[0]


_IK = "ik:"  # marks a running entry as IK tracking of that frame (not an identifier)
_STARTS = ("motion.play", "pose.goto", "plan.goto", "plan.path", "ik.track")
"""Commands that start something whose ``finished``/``failed`` comes later."""


def _running_after(running: frozenset[str], outs: Sequence[Command]) -> frozenset[str]:
    """What runs after a step's outputs: motions and poses by name, planned paths and IK
    tracking by frame (each raises ``finished(m)`` / ``failed(m)`` later; stopping one raises
    nothing)."""
    for c in outs:
        if c.name in ("motion.play", "pose.goto", "plan.goto", "plan.path"):
            running = running | {str(c.args[0])}
        elif c.name == "ik.track":
            running = running | {str(c.args[0]), _IK + str(c.args[0])}
        elif c.name == "motion.stop":
            running = _without(running, str(c.args[0])) if c.args else frozenset()
        elif c.name == "ik.stop":
            frames = (
                [str(c.args[0])]
                if c.args
                else [r[len(_IK) :] for r in running if r.startswith(_IK)]
            )
            for f in frames:
                if _IK + f in running:
                    running = _without(running, f)
    return running


def _without(running: frozenset[str], motion: str) -> frozenset[str]:
    return running - {motion, _IK + motion}


def _motion_of(key: str) -> str | None:
    if key.startswith(("finished(", "failed(")):
        return key[key.index("(") + 1 : -1]
    return None


class AnyExplorer(Explorer):
    """Untimed interleavings: one enabled step at a time, inputs whenever acceptable.

    With ``symmetry`` (:mod:`.symmetry`) every state is stored in its canonical form, one per
    orbit of interchangeable machines; :meth:`real_successor` turns a path back into a real
    one.
    """

    def __init__(self, network: Network, symmetry: Symmetry | None = None) -> None:
        super().__init__(network)
        self.index_steps()
        self.symmetry = symmetry
        self._canon = symmetry.canon if symmetry is not None else None
        self._waits: list[str | None] = [  # per step: the motion whose fact it consumes
            _motion_of(s.input.key) if s.input is not None and s.input.kind == "fact" else None
            for s in network.steps
        ]
        self._plain: list[bool] = [  # per step: no input, no command, so one plain successor
            s.input is None and not s.commands for s in network.steps
        ]
        self._consumes: dict[int, tuple[str, str | None]] = {}  # step -> event, motion ended
        for s in network.steps:
            if s.input is not None and s.input.kind == "client":
                self._consumes[s.id] = (f"client event {s.input.key}", None)
            elif s.input is not None and s.input.kind == "fact":
                self._consumes[s.id] = (s.input.key, _motion_of(s.input.key))

    def initial(self) -> Hashable:
        mem = self.net.initial_memory
        return (mem if self._canon is None else self._canon(mem), frozenset())

    def memory(self, key: Hashable) -> tuple[Value, ...]:
        return key[0]  # type: ignore[index,no-any-return]

    def _enabled(self, mem: Sequence[Value], running: frozenset[str]) -> list[Step]:
        out = []
        waits = self._waits
        for s in self.candidates(mem):
            for g in s.guards:
                if not g(mem):
                    break
            else:
                motion = waits[s.id]  # a motion's finished/failed only while it runs
                if motion is not None and motion not in running:
                    continue
                out.append(s)
        return out

    def _inputs_of(
        self, s: Step, running: frozenset[str]
    ) -> tuple[Sequence[Value | None], str, frozenset[str]]:
        """The values a step may consume, its event text, and what runs once it consumed."""
        known = self._consumes.get(s.id)
        if known is not None:  # the step's input is a client event or a fact: fixed text
            event, motion = known
            return (None,), event, running if motion is None else _without(running, motion)
        inp = s.input
        values: Sequence[Value | None] = (None,)
        event = ""
        r0 = running
        if inp is not None:
            if inp.kind == "client_value":
                assert inp.type is not None
                values = (
                    (inp.const,)
                    if inp.const is not None
                    else self.values(inp.slot, inp.type, f"client value {inp.key}")
                )
            elif inp.kind == "client":
                event = f"client event {inp.key}"
            else:
                event = inp.key
                motion = _motion_of(inp.key)
                if motion is not None:
                    r0 = _without(running, motion)
        return values, event, r0

    def successors(self, key: Hashable, state: int) -> list[tuple[Edge, Hashable]]:
        mem, running = cast(AnyState, key)
        out: list[tuple[Edge, Hashable]] = []
        canon = self._canon
        enabled = self._enabled(mem, running)
        self._record_choices(enabled, state)
        plain = self._plain
        budget = self.budget
        for s in enabled:
            if plain[s.id]:  # the common case, without the input and command bookkeeping
                bare: Edge = (0, "", (s.id,))
                m2 = list(mem)
                try:
                    apply_step(s, m2)
                except StepError as exc:
                    self.step_error(exc, state, bare)
                    continue
                self.invariants(m2, state, bare)
                t2 = tuple(m2)
                out.append((bare, (t2 if canon is None else canon(t2), running)))
                if not len(out) & 63 and budget is not None:
                    self.produced(len(out))
                continue
            values, event, r0 = self._inputs_of(s, running)
            inp = s.input
            for v in values:
                ev = f"client event {inp.key} = {v}" if v is not None and inp else event
                edge: Edge = (0, ev, (s.id,))
                m2 = list(mem)
                try:
                    outs = apply_step(s, m2, v)
                except StepError as exc:
                    self.step_error(exc, state, edge)
                    continue
                self.invariants(m2, state, edge)
                t2 = tuple(m2)
                out.append((edge, (t2 if canon is None else canon(t2), _running_after(r0, outs))))
                self.produced(len(out))
        stepped = bool(out)
        for sensor in self.net.sensors:
            if not is_finite(sensor.type):
                continue
            for v in self.values(sensor.slot, sensor.type, f"sensor {sensor.name}"):
                if v == mem[sensor.slot]:
                    continue
                m2 = list(mem)
                m2[sensor.slot] = v
                if not stepped and self._enabled(m2, running):
                    stepped = True
                self.invariants(m2, state, (0, f"sensor {sensor.name} = {v}", ()))
                t2 = tuple(m2)
                t2 = t2 if canon is None else canon(t2)
                out.append(((0, f"sensor {sensor.name} = {v}", ()), (t2, running)))
                self.produced(len(out))
        if not stepped and not self.final(mem):
            self.deadlocks.append(state)
        return out

    def real_successor(
        self, key: AnyState, edge: Edge, target: tuple[Value, ...], running: frozenset[str] | None
    ) -> tuple[Edge, AnyState]:
        """From the real state ``key``, a step whose result is ``target`` once canonical
        (and runs ``running``, when given) with the event of ``edge``: the real step behind
        an edge of the reduced graph.  No side effects."""
        mem, run = key
        canon = self._canon or (lambda m: m)
        event = edge[1]
        for s in self._enabled(mem, run):
            values, ev0, r0 = self._inputs_of(s, run)
            inp = s.input
            for v in values:
                ev = f"client event {inp.key} = {v}" if v is not None and inp else ev0
                if ev != event:
                    continue
                m2 = list(mem)
                try:
                    outs = apply_step(s, m2, v)
                except StepError:
                    continue
                r2 = _running_after(r0, outs)
                t2 = tuple(m2)
                if canon(t2) == target and (running is None or r2 == running):
                    return (0, ev, (s.id,)), (t2, r2)
        for sensor in self.net.sensors:
            if not is_finite(sensor.type):
                continue
            for v in self.values(sensor.slot, sensor.type, f"sensor {sensor.name}"):
                if f"sensor {sensor.name} = {v}" != event or v == mem[sensor.slot]:
                    continue
                m2 = list(mem)
                m2[sensor.slot] = v
                t2 = tuple(m2)
                if canon(t2) == target:
                    return (0, event, ()), (t2, run)
        raise AssertionError(f"no real step behind {edge}")  # the reduction is unsound

    def _record_choices(self, enabled: list[Step], state: int) -> None:
        """Pairs of enabled input-free steps with different transitions of one machine
        (grouped by machine: independent machines cost nothing)."""
        if len(self.choices) >= MAX_ORDER_CHOICES:
            return
        by_machine: dict[int, list[tuple[Step, int]]] = {}
        for s in enabled:
            if s.input is None:
                for t in s.members:
                    by_machine.setdefault(t.machine, []).append((s, t.id))
        for members in by_machine.values():
            for i, (a, ta) in enumerate(members):
                for b, tb in members[i + 1 :]:
                    if tb != ta:
                        pair = (min(ta, tb), max(ta, tb))
                        if pair not in self.choices:
                            self.choices[pair] = (state, a, b)
                            if len(self.choices) >= MAX_ORDER_CHOICES:
                                return


Choice = tuple[Input | None, str, int, frozenset[str], str | None]
"""An input the environment may deliver in a tick, as :class:`EngineExplorer` tries it: the
input (None: nothing arrives), its event text, what the round sees of it (0: nothing, -1: a
sensor sample, latched into the memory before the round; otherwise a number per client
event and value, and per fact), the keys of the steps that could take it (a client event's
label, a fact's keys), and the motion it ends (``finished(m)``/``failed(m)``), or None."""

Round = tuple[
    tuple[Value, ...],  # the memory after it
    tuple[int, ...],  # the steps fired
    tuple[Command, ...],  # their commands
    tuple[int, ...],  # the timers reset
    int,  # the always_can_reach goals met within it (bit k: goal k)
    frozenset[str] | None,  # nothing arrived: the inputs its states could take (None: not asked)
    dict[frozenset[str], frozenset[str]],  # what ran before it -> what runs after its commands
]
"""What a tick's round did (:meth:`EngineExplorer._round`)."""

COMPILE_AFTER_ROUNDS = 256
"""The rounds an engine-mode search runs on the engine before it compiles the network's tick
(:mod:`.tick_codegen`) and runs the rest on it, when the tick is not compiled yet.  Compiling
costs 3–6 ms on the 2-core dev machine (Python's ``compile`` of the generated source, quiet;
5–10 ms at load 4) and saves about 20 µs per round: a search of fewer rounds — every thesis
model: 4–65 — is over before the compile would have paid for itself."""

COMPILE_AFTER_STATES = 1024
"""The states an engine-mode search expands on the engine before it compiles the tick even
if it has run few rounds: the compiled tick also counts the timers and skips idle ticks,
about 5 µs less per state (the pick cycle: 1499 states, 35 rounds, 7.6 ms less)."""

MAX_ROUND_MEMO = 1 << 16
"""The most memories (with their timers run out) whose rounds :class:`EngineExplorer` keeps
(beyond it a round from a new memory is run again each time it is needed)."""

_SENSOR = "sensor"  # an event text's prefix for a sensor sample


class EngineExplorer(Explorer):
    """Exact ticks: the engine's own step, one environment input (or none) per tick.

    A tick is the engine's latch, count and round (:meth:`Engine._advance`).  The round —
    fire the first enabled step until none is — reads the memory after the latch, what
    arrived (a client event, a fact) and, of the timers, only whether each has run out
    (``counter >= bound``), and writes them only by resetting fired steps' timers to 0.  So
    its result (the memory after it, the steps fired, the commands, the timers reset) is kept
    under that key (:data:`MAX_ROUND_MEMO` rounds): states that differ in timers still
    counting, in what runs and for how long, or in a sensor latched to the same memory, share
    one round.  Only the first run of a round reports to the search (invariants, goals met
    mid-round, step errors): each report keeps its first occurrence, which that run is.

    A round, the idle ticks and the timers' count run either on the engine itself or as the
    network's tick compiled once to Python (:mod:`.tick_codegen`), with the engine's rules:
    ``compiled=True`` compiles it first; ``compiled=False`` never (the reference the compiled
    tick is tested against); ``compiled=None`` (the default) uses it when the network's tick
    is compiled already, else runs on the engine and compiles it once ``compile_after``
    rounds have run (:data:`COMPILE_AFTER_ROUNDS`) or ``compile_after_states`` states have
    been expanded (:data:`COMPILE_AFTER_STATES`), between two states.  A network too large
    to compile is searched on the engine whatever the choice.
    """

    def __init__(
        self,
        network: Network,
        compiled: bool | None = None,
        compile_after: int = COMPILE_AFTER_ROUNDS,
        compile_after_states: int = COMPILE_AFTER_STATES,
    ) -> None:
        super().__init__(network)
        self.engine = e = Engine(network)
        self.tick: CompiledTick | None = None
        self.compile_at = -1  # the rounds run after which the tick is compiled (-1: never)
        self.compile_states = compile_after_states  # ... or the states expanded
        self.switched_at: int | None = None  # the rounds run when it was compiled mid-search
        if compiled or (compiled is None and is_compiled(network)):
            self.tick = compiled_tick(network)
        elif compiled is None:
            self.compile_at = compile_after
        self.client_choices: list[Input] = []
        for label, ctype in network.client_events.items():
            if ctype is None:
                self.client_choices.append(ClientEvent(label))
            else:
                self.client_choices += [
                    ClientEvent(label, v) for v in self._client_values(label, ctype)
                ]
        self.bounded = {  # ends_within: motions whose end someone waits for
            m: n
            for m, n in network.ends_within.items()
            if f"finished({m})" in network.fact_keys or f"failed({m})" in network.fact_keys
        }
        self.fault_choices: list[Input] = []  # facts that may come at any time: faults, peers
        for key in sorted(network.fact_keys):
            if key == "fault":
                self.fault_choices.append(DriverFault("<any joint>", ""))
            elif key.startswith("fault("):
                args = key[6:-1].split(",")
                self.fault_choices.append(DriverFault(args[0], args[1] if len(args) > 1 else ""))
            elif key.startswith("lost("):
                self.fault_choices.append(PeerLost(key[5:-1]))
            elif key.startswith("joined("):
                self.fault_choices.append(PeerJoined(key[7:-1]))
        self._always: list[Choice] = [(None, "", 0, frozenset(), None)]  # then each client event
        for c in self.client_choices:
            assert isinstance(c, ClientEvent)
            self._always.append(
                (c, _describe_input(c), len(self._always), frozenset({c.label}), None)
            )
        self._faults: list[Choice] = [
            (f, _describe_input(f), len(self._always) + k, e._fact_keys(f), None)
            for k, f in enumerate(self.fault_choices)
        ]
        self._always_faults = self._always + self._faults
        for given, text, *_ in self._always_faults[1:]:  # event text -> input (replays)
            assert given is not None
            self.by_text[text] = given
        self._choice_sets: dict[tuple[frozenset[str], tuple[Input, ...]], list[Choice]] = {}
        self._ends: dict[str, list[Choice]] = {}  # motion -> its finished/failed choices
        self._samples: dict[tuple[int, Value], Choice] = {}  # (sensor index, value) -> choice
        self._finite = [s for s in network.sensors if is_finite(s.type)]
        self._checks = sorted({pair for s in network.steps for pair in s.timers})
        self._watch = (*network.invariants, *network.possibly)
        self._seen_steps = bytearray(len(network.steps))  # steps whose targets are in seen
        self._takes_at: dict[tuple[Value, ...], frozenset[str]] = {}
        self._arrivals = len(self._always_faults)  # the numbers given to arrivals so far
        self._memo: dict[Hashable, dict[int, Round]] = {}  # (memory, ready, facts) -> arrival ->
        self.rounds_run = 0  # rounds run on the engine (the others were known)
        self._latched: dict[int, tuple[str | None, Value | None, frozenset[str]]] = {}
        self._at: tuple[int, int, str] = (0, 0, "")  # the compiled round's state, ticks, event
        self._ended: dict[tuple[frozenset[str], str], frozenset[str]] = {}  # running, ended ->
        for choice, _, arrival, keys, _ in self._always_faults[1:]:  # what the round sees
            if not isinstance(choice, ClientEvent):  # a fault: its keys
                self._latched[arrival] = (None, None, keys)
            elif choice.value is None:  # as the engine's latch takes it into the inbox
                self._latched[arrival] = (choice.label, None, frozenset())

    def _client_values(self, label: str, ctype: Type) -> Sequence[Value]:
        """A client value's values: the union of what each variable it is received into
        distinguishes (any receiver without an abstraction: the whole range)."""
        slots = {
            s.input.slot
            for s in self.net.steps
            if s.input is not None and s.input.kind == "client_value" and s.input.key == label
        }
        what = f"client value {label}"
        if not slots or any(x is None or x not in self.net.abstract_values for x in slots):
            return self.values(None, ctype, what)
        merged: set[Value] = set()
        for x in slots:
            merged.update(self.values(x, ctype, what))
        return sorted(merged, key=lambda v: (str(type(v)), v))

    def initial(self) -> Hashable:
        e = self.engine
        return (self.net.initial_memory, tuple(e._counters), (), frozenset(), ())

    def _due(self, ages: tuple[tuple[str, int], ...]) -> str | None:
        """A running motion whose ``ends_within`` bound is reached at the next tick: its
        end is then the only input the environment may deliver (the first by name)."""
        for m, age in ages:
            if age + 1 >= self.bounded[m]:
                return m
        return None

    def memory(self, key: Hashable) -> tuple[Value, ...]:
        return key[0]  # type: ignore[index,no-any-return]

    def _ends_of(self, motion: str) -> list[Choice]:
        """``finished(motion)`` then ``failed(motion)``, those some transition waits for."""
        found = self._ends.get(motion)
        if found is None:
            found = []
            waited = self.net.fact_keys
            ends: tuple[tuple[str, Callable[[str], Input]], ...] = (
                (f"finished({motion})", MotionFinished),
                (f"failed({motion})", MotionFailed),
            )
            for key, end in ends:
                if key in waited:  # its fact's one key (Engine._fact_keys), its text
                    i = end(motion)
                    self._arrivals += 1
                    keys = frozenset((key,))
                    found.append((i, key, self._arrivals, keys, motion))
                    self.by_text[key] = i
                    self._latched[self._arrivals] = (None, None, keys)  # what the round sees
            self._ends[motion] = found
        return found

    def _choices(
        self, mem: Sequence[Value], facts: tuple[Input, ...], running: frozenset[str]
    ) -> list[Choice]:
        """What the environment may deliver in the next tick, in the order tried: nothing,
        each client event, the end of each running motion, each fault not already queued,
        each other value of each finite sensor."""
        if not self._finite:
            if not running and not facts:
                return self._always_faults
            known = self._choice_sets.get((running, facts))
            if known is not None:
                return known
        out = list(self._always)
        for m in sorted(running):
            out += self._ends_of(m)
        out += [c for c in self._faults if c[0] not in facts]
        if not self._finite:
            self._choice_sets[(running, facts)] = out
        for k, sensor in enumerate(self._finite):
            for v in self.values(sensor.slot, sensor.type, f"sensor {sensor.name}"):
                if v != mem[sensor.slot]:
                    c = self._samples.get((k, v))
                    if c is None:
                        i = SensorSample(sensor.name, v)
                        c = (i, _describe_input(i), -1, frozenset(), None)
                        self._samples[(k, v)] = c
                        self.by_text[c[1]] = i
                    out.append(c)
        return out

    def successors(self, key: Hashable, state: int) -> list[tuple[Edge, Hashable]]:
        here: EngineState = key  # type: ignore[assignment]
        mem, counters, facts, running, ages = here
        at = self.compile_at
        if at >= 0 and (self.rounds_run >= at or state >= self.compile_states):
            self.compile_at = -1  # the search is long enough to pay for the compile
            self.tick = compiled_tick(self.net)
            if self.tick is not None:
                self.switched_at = self.rounds_run
        e, tick = self.engine, self.tick
        out: list[tuple[Edge, Hashable]] = []
        alive = False
        due = self._due(ages) if ages else None
        # the local controller's assumed bound: the motion ends at this tick, nothing else
        if due is not None:
            choices = self._ends_of(due)
        elif not facts and not self._finite:
            if not running:
                choices = self._always_faults
            else:
                known_choices = self._choice_sets.get((running, facts))
                choices = known_choices or self._choices(mem, facts, running)
        else:
            choices = self._choices(mem, facts, running)
        single = len(choices) == 1 and due is None  # nothing else can happen: skip idle ticks
        bounded = self.bounded
        base: dict[int, Round] | None = None  # the rounds from this state's memory and timers
        counted0: tuple[int, ...] = counters  # the counters after this tick's count
        none: Round | None = None  # the round when nothing arrives
        quiet: frozenset[str] | None = None  # what any state of that round could take
        met = 0  # the always_can_reach goals met within this state's rounds (bits)
        for choice, event, arrival, keys, ended in choices:
            skipped = 0
            m1 = mem
            if single:
                if tick is not None and not facts:
                    skipped, counted = tick.advance(mem, counters)
                else:
                    e._restore(mem, counters, facts)
                    idle = e.idle_ticks()
                    if idle:
                        e.skip(idle)
                        skipped = idle
                    counted = e.counted(mem, e._counters)
                rounds = self._rounds(mem, counted, facts)
            elif arrival < 0:  # a sensor sample: latched first
                assert choice is not None
                e._restore(mem, counters, facts)
                e._latch((choice,), [])
                m1 = tuple(e._mem)
                counted = tick.count(m1, counters) if tick is not None else e.counted(m1, counters)
                rounds = self._rounds(m1, counted, facts)
            else:
                if base is None:
                    if counters:
                        counted0 = (
                            tick.count(mem, counters)
                            if tick is not None
                            else e.counted(mem, counters)
                        )
                    base = self._rounds(mem, counted0, facts)
                counted, rounds = counted0, base
            known = rounds.get(arrival)
            if known is None:
                if (
                    none is not None
                    and arrival > 0
                    and quiet is not None
                    and quiet.isdisjoint(keys)
                ):
                    known = none  # no state the quiet round passed through takes it
                elif tick is not None:  # the round on the compiled tick (no facts in a state)
                    self.rounds_run += 1
                    ev, val, fk = self._latched.get(arrival) or self._latch_of(arrival, choice)
                    watch = self._watched
                    if watch:
                        self._at = (state, skipped + 1, event)
                    known, hit, errors = tick.tick_round(
                        m1, counted, ev, val, fk, choice is None and not single, watch,
                        self._report, self._seen_steps, self.seen,
                    )  # fmt: skip
                    if errors or hit:
                        self._round_reports(known, errors, state, (skipped + 1, event, known[1]))
                    rounds[arrival] = known
                else:
                    known = self._round(
                        rounds, arrival, m1, counted, choice, facts, state, event, skipped, single
                    )
            if arrival == 0:
                none, quiet = known, known[5]
            m2, fired, outs, resets, goals, _, after = known
            met |= goals
            if resets:
                c2 = list(counted)
                for i in resets:
                    c2[i] = 0
                counted = tuple(c2)
            r2 = running
            if ended is not None:
                r1 = self._ended.get((running, ended))
                if r1 is None:
                    r1 = self._ended[(running, ended)] = _without(running, ended)
                r2 = r1
            if outs:  # what runs after the round's commands, kept with the round
                r3 = after.get(r2)
                if r3 is None:
                    r3 = after[r2] = _running_after(r2, outs)
                r2 = r3
            ages2: tuple[tuple[str, int], ...] = ()
            if bounded:  # a motion (re)started in this tick counts from 0
                before = dict(ages)
                if ended is not None:
                    before.pop(ended, None)
                started = {str(c.args[0]) for c in outs if c.name in _STARTS and c.args}
                ages2 = tuple(
                    (m, before[m] + skipped + 1 if m in before and m not in started else 0)
                    for m in sorted(r2)
                    if m in bounded
                )
            new = (m2, counted, (), r2, ages2)
            if not fired and new == key:
                if choice is None:  # nothing arrives, nothing changes: time may pass forever
                    self.stays.add(state)
                continue
            alive = True
            out.append(((skipped + 1, event, fired), new))
            if not len(out) & 63:
                self.produced(len(out))
        if met:
            mid_goal = self.mid_goal
            for k in range(met.bit_length()):
                if met >> k & 1:
                    mid_goal[k].add(state)
        if not alive and not self.final(mem):
            self.deadlocks.append(state)
        return out

    def _rounds(
        self, mem: tuple[Value, ...], counted: tuple[int, ...], facts: tuple[Input, ...]
    ) -> dict[int, Round]:
        """The rounds known from ``mem`` (latched) with ``counted`` (counted), by arrival."""
        key: Hashable = mem  # without timers or facts (one shape per search): the memory
        if facts:
            key = (mem, self._ready(counted), facts)
        elif self._checks:
            key = (mem, self._ready(counted))
        rounds = self._memo.get(key)
        if rounds is None:
            rounds = {}
            if len(self._memo) < MAX_ROUND_MEMO:
                self._memo[key] = rounds
        return rounds

    def kept_bytes(self) -> float:
        """The rounds kept [bytes] (estimated: :data:`ROUND_BYTES` each)."""
        return self.rounds_run * ROUND_BYTES

    def _ready(self, counted: tuple[int, ...]) -> int:
        """Which of the timers the steps test have run out (bit k: ``self._checks[k]``)."""
        tick = self.tick
        if tick is not None:
            return tick.ready(counted)
        bits = 0
        for k, (i, n) in enumerate(self._checks):
            if counted[i] >= n:
                bits |= 1 << k
        return bits

    def _round(
        self,
        rounds: dict[int, Round],
        arrival: int,
        mem: tuple[Value, ...],
        counted: tuple[int, ...],
        choice: Input | None,
        facts: tuple[Input, ...],
        state: int,
        event: str,
        skipped: int,
        alone: bool = False,
    ) -> Round:
        """Run a tick's round on the engine from ``mem`` (latched) and ``counted`` (counted),
        reporting to the search as it goes, and keep its result in ``rounds``.  The inputs
        the quiet round's states could take are collected unless ``alone`` (no other input
        may arrive in this state; a state that meets the round later runs its inputs')."""
        self.rounds_run += 1
        e = self.engine
        e._restore(mem, counted, facts)
        rejected: list[Rejection] = []
        if choice is not None and not isinstance(choice, SensorSample):
            e._latch((choice,), rejected)
        fired_so_far: list[int] = []
        goals: set[int] = set()
        reach = self.net.reach
        watch, seen_steps, n = self._watch if self._watched else (), self._seen_steps, self.n
        combos: list[tuple[Value, ...]] | None = [mem[:n]] if choice is None and not alone else None

        def on_fire(s: Step, m: list[Value]) -> None:
            sid = s.id
            fired_so_far.append(sid)
            if not seen_steps[sid]:
                seen_steps[sid] = 1
                self.seen.update(s.targets)
            for p in watch:
                if p.fn(m):
                    self.invariants(m, state, (skipped + 1, event, tuple(fired_so_far)))
                    break
            for k, p in enumerate(reach):
                if k not in goals and p.fn(m):
                    goals.add(k)
            if combos is not None:
                combos.append(tuple(m[:n]))

        outs: list[Command] = []
        errors: list[str] = []
        fired = tuple(e._round(outs, rejected, errors, on_fire))
        edge: Edge = (skipped + 1, event, fired)
        if errors:
            self.troubles.setdefault(
                ("step_error", errors[0]),
                Trouble("step_error", errors[0], state, edge, None, errors[0], self.net.file),
            )
        m2 = tuple(e._mem)
        self.invariants(m2, state, edge)
        resets: tuple[int, ...] = ()
        if self.net.timed:
            steps = self.net.steps
            resets = tuple(sorted({i for sid in fired for i in steps[sid].reset_timers}))
        takes: frozenset[str] | None = None
        if combos is not None:
            takes = self._takes(combos[0])
            for c in combos[1:]:
                more = self._takes(c)
                if more is not takes and not more <= takes:
                    takes = takes | more
        met = sum(1 << k for k in goals)
        known: Round = (m2, fired, tuple(outs), resets, met, takes, {})
        rounds[arrival] = known
        return known

    def _round_reports(self, known: Round, errors: list[str], state: int, edge: Edge) -> None:
        """A compiled round's reports at its end: its first step error, the conditions that
        hold after it."""
        if errors:
            self.troubles.setdefault(
                ("step_error", errors[0]),
                Trouble("step_error", errors[0], state, edge, None, errors[0], self.net.file),
            )
        self.invariants(known[0], state, edge)

    def _report(self, m: list[Value], fired: list[int]) -> None:
        """A ``never:`` or ``possibly:`` condition holds within a compiled round."""
        state, ticks, event = self._at
        self.invariants(m, state, (ticks, event, tuple(fired)))

    def _latch_of(
        self, arrival: int, choice: Input | None
    ) -> tuple[str | None, Value | None, frozenset[str]]:
        """What the round sees of an arrival: a client event's label and value as the
        engine's latch takes it into the inbox, or a fact's keys (or nothing); kept by arrival
        here and by input with the compiled tick."""
        found: tuple[str | None, Value | None, frozenset[str]] = (None, None, frozenset())
        if choice is not None and not isinstance(choice, SensorSample):
            assert self.tick is not None
            which = (choice, type(getattr(choice, "value", None)))  # 1 == 1.0 == True
            known = self.tick.latched.get(which)
            if known is None:
                e = self.engine
                e._restore(self.net.initial_memory, e._counters)
                e._latch((choice,), [])
                if e._inbox:
                    head = e._inbox[0]
                    known = (head.label, head.value, frozenset())
                elif e._facts:
                    known = (None, None, e._facts[0][0])
                else:
                    known = found
                e._restore(self.net.initial_memory, e._counters)
                self.tick.latched[which] = known
            found = known
        if arrival >= 0:  # sensor samples (-1) latch into the memory: nothing to keep
            self._latched[arrival] = found
        return found

    def _takes(self, combo: tuple[Value, ...]) -> frozenset[str]:
        """The inputs (client labels, fact keys) some step could take in the combination of
        machine states ``combo`` (the engine's candidates there)."""
        found = self._takes_at.get(combo)
        if found is None:
            cands = self.engine._index.cache.get(combo)
            if cands is not None:
                found = frozenset(s.input.key for s in cands if s.input is not None)
            elif self.tick is not None:  # the compiled tick leaves the engine's cache empty
                found = self.tick.takes(combo)
            else:
                found = frozenset(s.input.key for s in self.net.steps if s.input is not None)
            self._takes_at[combo] = found
        return found


def _describe_input(i: Input) -> str:
    if isinstance(i, ClientEvent):
        return f"client event {i.label}" + ("" if i.value is None else f" = {i.value}")
    if isinstance(i, MotionFinished):
        return f"finished({i.motion})"
    if isinstance(i, MotionFailed):
        return f"failed({i.motion})"
    if isinstance(i, DriverFault):
        return f"fault({i.joint}{',' + i.kind if i.kind else ''})"
    if isinstance(i, PeerLost):
        return f"lost({i.peer})"
    if isinstance(i, PeerJoined):
        return f"joined({i.peer})"
    return f"sensor {i.name} = {i.value}"


def explore(
    ex: Explorer,
    budget: int | SearchBudget,
    clock: Callable[[], float] | None = None,
    max_seconds: float | None = None,
) -> Graph:
    """Breadth-first search from the initial state within ``budget``.

    States, time and memory are looked at before every expansion; a search stopped short is
    ``exhaustive=False`` and ``budget.stopped`` says why.
    """
    if not isinstance(budget, SearchBudget):
        budget = SearchBudget(budget, max_seconds, None, clock)
    g = Graph()
    root = ex.initial()
    index: dict[Hashable, int] = {root: 0}
    g.keys.append(root)
    g.mems.append(ex.memory(root))
    g.parent.append(-1)
    g.via.append(None)
    ex.invariants(g.mems[0], 0, None)
    state_bytes = _size(root) + STATE_BYTES
    ex.budget, ex.state_bytes = budget, state_bytes
    keys, mems, parent, via, succ = g.keys, g.mems, g.parent, g.via, g.succ
    memory, successors_of, most = ex.memory, ex.successors, budget.states
    clocked, bounded = budget.deadline is not None, budget.memory is not None
    i = 0
    while i < len(keys):
        if clocked and budget.out_of_time():
            g.exhaustive = False
            break
        if bounded:  # (held is looked at only against a memory budget)
            ex.held = len(keys) * state_bytes + g.edges * EDGE_BYTES + ex.kept_bytes()
            if budget.out_of_memory(ex.held):
                g.exhaustive = False
                break
        try:
            successors = successors_of(keys[i], i)
        except OutOfBudget:
            g.exhaustive = False
            break
        lst: list[tuple[int, Edge]] = []
        for edge, key in successors:
            n = len(keys)
            j = index.setdefault(key, n)  # one hash of the key, new or known
            if j == n:
                if n >= most:
                    del index[key]
                    g.exhaustive = False
                    budget.stop(f"its budget of {most} states")
                    continue
                keys.append(key)
                mems.append(memory(key))
                parent.append(i)
                via.append(edge)
            lst.append((j, edge))
        g.edges += len(lst)
        succ.append(lst)
        i += 1
        if ex.incomplete:  # some input's values cannot all be tried: no proof is possible
            g.exhaustive = False
            budget.stop(ex.incomplete)
            break
    while len(g.succ) < len(g.keys):
        g.succ.append([])
    g.bytes = len(g.keys) * state_bytes + g.edges * EDGE_BYTES + ex.kept_bytes()
    return g
