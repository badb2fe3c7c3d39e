"""Load-time verification of a network (ESM.md "Checks when a config loads").

The checker explores the composed state space breadth-first from the initial state, with the
same step function the engine runs (:func:`~.semantics.apply_step`, and in ``engine`` mode the
engine's own tick), so every counterexample is a shortest one.  It reports:

- declared invariants (``never:``) violated after some step;
- deadlocks (no step possible, no timer counting, no input that could be accepted, no machine
  in a final state) and machines that can never move again (``stuck``);
- states no machine ever reaches, and transitions that never fire;
- choices resolved only by firing order (two conflicting steps enabled together);
- ``always_can_reach:`` goals that some reachable state can no longer reach.

Modes: ``any`` — untimed, every interleaving, any input at any time (sound for every scheduler);
``engine`` — the exact tick semantics with timers, priorities and rounds, where the environment
delivers at most one input per tick (motion events only for motions that are running, and a
fault only when the same fault is not already queued); ``both`` runs the two and reports a
property that fails in ``any`` but holds in ``engine`` as "holds only because of
priorities/timing".  A states budget (and optionally a time budget with an injected clock)
bounds the search; when it is hit the report says "not exhaustively verified".
"""

from __future__ import annotations

from collections import deque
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
    Rejection,
    SensorSample,
)
from .model import Network, Step
from .report import CheckReport, Finding, TraceLine
from .semantics import StepError, apply_step
from .types import Value, domain, is_finite

__all__ = ["DEFAULT_BUDGET", "check"]

DEFAULT_BUDGET = 200_000
"""States explored before a check gives up with "not exhaustively verified"."""

Edge = tuple[int, str, tuple[int, ...]]  # ticks elapsed (0 in any mode), event, fired steps
AnyState = tuple[tuple[Value, ...], frozenset[str]]  # memory, running motions
EngineState = tuple[tuple[Value, ...], tuple[int, ...], tuple[Input, ...], frozenset[str]]


@dataclass
class _Trouble:
    kind: str
    name: str
    state: int
    edge: Edge | None
    mem: tuple[Value, ...] | None
    message: str = ""
    where: str = ""


@dataclass
class _Graph:
    keys: list[Hashable] = field(default_factory=list)
    mems: list[tuple[Value, ...]] = field(default_factory=list)
    parent: list[int] = field(default_factory=list)
    via: list[Edge | None] = field(default_factory=list)
    succ: list[list[tuple[int, Edge]]] = field(default_factory=list)
    exhaustive: bool = True
    edges: int = 0


class _Explorer:
    def __init__(self, network: Network) -> None:
        self.net = network
        self.n = len(network.machines)
        self.troubles: dict[tuple[str, str], _Trouble] = {}
        self.choices: dict[tuple[int, int], tuple[int, Step, Step]] = {}
        self.deadlocks: list[int] = []
        self.seen: set[tuple[int, Value]] = set()
        self.mid_goal: list[set[int]] = [set() for _ in network.reach]
        self.by_text: dict[str, Input] = {}
        self.cache: dict[tuple[Value, ...], tuple[Step, ...]] = {}

    def candidates(self, mem: Sequence[Value]) -> tuple[Step, ...]:
        key = tuple(mem[: self.n])
        c = self.cache.get(key)
        if c is None:
            c = self.cache[key] = self.net.steps_from(key)
        return c

    def invariants(self, mem: Sequence[Value], state: int, edge: Edge | None) -> None:
        for p in self.net.invariants:
            if p.fn(mem) and ("invariant", p.text) not in self.troubles:
                self.troubles[("invariant", p.text)] = _Trouble(
                    "invariant",
                    p.text,
                    state,
                    edge,
                    tuple(mem),
                    f"invariant violated: never {p.text!r}",
                    str(p.span),
                )

    def step_error(self, exc: StepError, state: int, edge: Edge) -> None:
        key = ("step_error", exc.step.label)
        if key not in self.troubles:
            t = exc.step.members[0]
            self.troubles[key] = _Trouble(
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


def _running_after(running: frozenset[str], outs: Sequence[Command]) -> frozenset[str]:
    for c in outs:
        if c.name == "motion.play":
            running = running | {str(c.args[0])}
        elif c.name == "motion.stop":
            running = running - {str(c.args[0])} if c.args else frozenset()
    return running


def _motion_of(key: str) -> str | None:
    if key.startswith(("finished(", "failed(")):
        return key[key.index("(") + 1 : -1]
    return None


class _AnyExplorer(_Explorer):
    """Untimed interleavings: one enabled step at a time, inputs whenever acceptable."""

    def initial(self) -> Hashable:
        return (self.net.initial_memory, frozenset())

    def memory(self, key: Hashable) -> tuple[Value, ...]:
        return cast(AnyState, key)[0]

    def _enabled(self, mem: Sequence[Value], running: frozenset[str]) -> list[Step]:
        out = []
        for s in self.candidates(mem):
            if all(g(mem) for g in s.guards):
                inp = s.input
                if inp is not None and inp.kind == "fact":
                    motion = _motion_of(inp.key)
                    if motion is not None and motion not in running:
                        continue
                out.append(s)
        return out

    def successors(self, key: Hashable, state: int) -> list[tuple[Edge, Hashable]]:
        mem, running = cast(AnyState, key)
        out: list[tuple[Edge, Hashable]] = []
        enabled = self._enabled(mem, running)
        self._record_choices(enabled, state)
        for s in enabled:
            inp = s.input
            values: Sequence[Value | None] = (None,)
            event = ""
            r0 = running
            if inp is not None:
                if inp.kind == "client_value":
                    assert inp.type is not None
                    values = (inp.const,) if inp.const is not None else domain(inp.type)
                elif inp.kind == "client":
                    event = f"client event {inp.key}"
                else:
                    event = inp.key
                    motion = _motion_of(inp.key)
                    if motion is not None:
                        r0 = running - {motion}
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
                out.append((edge, (tuple(m2), _running_after(r0, outs))))
        stepped = bool(out)
        for sensor in self.net.sensors:
            if not is_finite(sensor.type):
                continue
            for v in domain(sensor.type):
                if v == mem[sensor.slot]:
                    continue
                m2 = list(mem)
                m2[sensor.slot] = v
                if not stepped and self._enabled(m2, running):
                    stepped = True
                self.invariants(m2, state, (0, f"sensor {sensor.name} = {v}", ()))
                out.append(((0, f"sensor {sensor.name} = {v}", ()), (tuple(m2), running)))
        if not stepped and not self.final(mem):
            self.deadlocks.append(state)
        return out

    def _record_choices(self, enabled: list[Step], state: int) -> None:
        plain = [s for s in enabled if s.input is None]
        for i, a in enumerate(plain):
            for b in plain[i + 1 :]:
                for ta in a.members:
                    tb = next((t for t in b.members if t.machine == ta.machine), None)
                    if tb is not None and tb.id != ta.id:
                        pair = (min(ta.id, tb.id), max(ta.id, tb.id))
                        if pair not in self.choices:
                            self.choices[pair] = (state, a, b)


class _EngineExplorer(_Explorer):
    """Exact ticks: the engine's own step, one environment input (or none) per tick."""

    def __init__(self, network: Network) -> None:
        super().__init__(network)
        self.engine = Engine(network)
        self.client_choices: list[Input] = []
        for label, ctype in network.client_events.items():
            if ctype is None:
                self.client_choices.append(ClientEvent(label))
            else:
                self.client_choices += [ClientEvent(label, v) for v in domain(ctype)]
        self.fault_choices: list[DriverFault] = []
        for key in sorted(network.fact_keys):
            if key == "fault":
                self.fault_choices.append(DriverFault("<any joint>", ""))
            elif key.startswith("fault("):
                args = key[6:-1].split(",")
                self.fault_choices.append(DriverFault(args[0], args[1] if len(args) > 1 else ""))

    def initial(self) -> Hashable:
        e = self.engine
        return (self.net.initial_memory, tuple(e._counters), (), frozenset())

    def memory(self, key: Hashable) -> tuple[Value, ...]:
        return cast(AnyState, key)[0]

    def _inputs(
        self, mem: Sequence[Value], facts: tuple[Input, ...], running: frozenset[str]
    ) -> list[Input | None]:
        out: list[Input | None] = [None, *self.client_choices]
        for m in sorted(running):
            if f"finished({m})" in self.net.fact_keys:
                out.append(MotionFinished(m))
            if f"failed({m})" in self.net.fact_keys:
                out.append(MotionFailed(m))
        out += [f for f in self.fault_choices if f not in facts]
        for sensor in self.net.sensors:
            if is_finite(sensor.type):
                out += [
                    SensorSample(sensor.name, v)
                    for v in domain(sensor.type)
                    if v != mem[sensor.slot]
                ]
        return out

    def successors(self, key: Hashable, state: int) -> list[tuple[Edge, Hashable]]:
        mem, counters, facts, running = cast(EngineState, key)
        e = self.engine
        out: list[tuple[Edge, Hashable]] = []
        alive = False
        choices = self._inputs(mem, facts, running)
        for choice in choices:
            e._restore(mem, counters, facts)
            skipped = 0
            if len(choices) == 1:
                idle = e.idle_ticks()
                if idle:
                    e.skip(idle)
                    skipped = idle
            event = "" if choice is None else _describe_input(choice)
            if choice is not None:
                self.by_text[event] = choice
            fired_so_far: list[int] = []

            def on_fire(
                s: Step,
                m: list[Value],
                _f: list[int] = fired_so_far,
                _ev: str = event,
                _sk: int = skipped,
            ) -> None:
                _f.append(s.id)
                self.seen.update(s.targets)
                self.invariants(m, state, (_sk + 1, _ev, tuple(_f)))
                for k, p in enumerate(self.net.reach):
                    if p.fn(m):
                        self.mid_goal[k].add(state)

            outs: list[Command] = []
            rejected: list[Rejection] = []
            errors: list[str] = []
            fired = e._advance(() if choice is None else (choice,), outs, rejected, errors, on_fire)
            edge: Edge = (skipped + 1, event, tuple(fired))
            if errors:
                self.troubles.setdefault(
                    ("step_error", errors[0]),
                    _Trouble("step_error", errors[0], state, edge, None, errors[0], self.net.file),
                )
            r2 = running
            if isinstance(choice, (MotionFinished, MotionFailed)):
                r2 = r2 - {choice.motion}
            r2 = _running_after(r2, outs)
            new = (tuple(e._mem), tuple(e._counters), tuple(i for _, i in e._facts), r2)
            self.invariants(new[0], state, edge)
            if new == key and not fired:
                continue
            alive = True
            out.append((edge, new))
        if not alive and not self.final(mem):
            self.deadlocks.append(state)
        return out


def _describe_input(i: Input) -> str:
    if isinstance(i, ClientEvent):
        return f"client event {i.label}" + ("" if i.value is None else f" = {i.value}")
    if isinstance(i, MotionFinished):
        return f"finished({i.motion})"
    if isinstance(i, MotionFailed):
        return f"failed({i.motion})"
    if isinstance(i, DriverFault):
        return f"fault({i.joint}{',' + i.kind if i.kind else ''})"
    return f"sensor {i.name} = {i.value}"


def _explore(
    ex: _Explorer, budget: int, clock: Callable[[], float] | None, max_seconds: float | None
) -> _Graph:
    g = _Graph()
    root = ex.initial()
    index: dict[Hashable, int] = {root: 0}
    g.keys.append(root)
    g.mems.append(ex.memory(root))
    g.parent.append(-1)
    g.via.append(None)
    ex.invariants(g.mems[0], 0, None)
    deadline = None if clock is None or max_seconds is None else clock() + max_seconds
    i = 0
    while i < len(g.keys):
        if deadline is not None and clock is not None and i % 256 == 0 and clock() > deadline:
            g.exhaustive = False
            break
        lst: list[tuple[int, Edge]] = []
        for edge, key in ex.successors(g.keys[i], i):
            j = index.get(key)
            if j is None:
                if len(g.keys) >= budget:
                    g.exhaustive = False
                    continue
                j = len(g.keys)
                index[key] = j
                g.keys.append(key)
                g.mems.append(ex.memory(key))
                g.parent.append(i)
                g.via.append(edge)
            lst.append((j, edge))
        g.edges += len(lst)
        g.succ.append(lst)
        i += 1
        if not g.exhaustive and deadline is None:
            continue
    while len(g.succ) < len(g.keys):
        g.succ.append([])
    return g


class _Render:
    def __init__(self, net: Network, g: _Graph, timed: bool, by_text: dict[str, Input]) -> None:
        self.net, self.g, self.timed, self.by_text = net, g, timed, by_text

    def states(self, mem: Sequence[Value]) -> str:
        parts = [f"{m.name}={mem[m.index]}" for m in self.net.machines]
        return " ".join(parts)

    def line(self, edge: Edge, mem: Sequence[Value], tick: int) -> TraceLine:
        _, event, fired = edge
        steps = tuple(
            tuple((t.machine_name, t.text, str(t.span)) for t in self.net.steps[s].members)
            for s in fired
        )
        inputs = (self.by_text[event],) if self.timed and event in self.by_text else ()
        return TraceLine(
            tick if self.timed else None, event, steps, self.states(mem), inputs, fired
        )

    def path(
        self, state: int, last: Edge | None = None, last_mem: Sequence[Value] | None = None
    ) -> tuple[TraceLine, ...]:
        chain: list[int] = []
        j = state
        while j > 0:
            chain.append(j)
            j = self.g.parent[j]
        chain.reverse()
        out: list[TraceLine] = []
        tick = 0
        if not chain and last is None:
            return (
                TraceLine(
                    0 if self.timed else None,
                    "",
                    (),
                    "(the initial state) " + self.states(self.g.mems[0]),
                ),
            )
        for j in chain:
            edge = self.g.via[j]
            assert edge is not None
            tick += edge[0]
            out.append(self.line(edge, self.g.mems[j], tick))
        if last is not None:
            tick += last[0]
            out.append(
                self.line(last, last_mem if last_mem is not None else self.g.mems[state], tick)
            )
        return tuple(out)


def _can_reach(g: _Graph, goal: Sequence[bool]) -> list[bool]:
    reverse: list[list[int]] = [[] for _ in g.keys]
    for i, lst in enumerate(g.succ):
        for j, _ in lst:
            reverse[j].append(i)
    ok = list(goal)
    queue = deque(i for i, v in enumerate(ok) if v)
    while queue:
        j = queue.popleft()
        for i in reverse[j]:
            if not ok[i]:
                ok[i] = True
                queue.append(i)
    return ok


def _run(
    net: Network,
    mode: str,
    budget: int,
    clock: Callable[[], float] | None,
    max_seconds: float | None,
) -> tuple[list[Finding], _Graph, _Explorer]:
    ex: _Explorer = _AnyExplorer(net) if mode == "any" else _EngineExplorer(net)
    g = _explore(ex, budget, clock, max_seconds)
    r = _Render(net, g, mode == "engine", ex.by_text)
    findings: list[Finding] = [
        Finding("warning", "load", w.split(": ", 1)[1], w.split(": ", 1)[0], subject=w)
        for w in net.warnings
    ]
    for t in ex.troubles.values():
        findings.append(
            Finding("error", t.kind, t.message, t.where, r.path(t.state, t.edge, t.mem), t.name)
        )
    if ex.deadlocks:
        d = min(ex.deadlocks)
        findings.append(
            Finding(
                "error",
                "deadlock",
                f"deadlock: no step can fire, no timer is counting and no input would be accepted "
                f"in {r.states(g.mems[d])} (declare final: states if the rig may stop there)",
                net.file,
                r.path(d),
                "(network)",
            )
        )
    if not g.exhaustive:
        return findings, g, ex
    # machines that can never move again
    for m in net.machines:
        moves = [
            any(
                any(m.index in {t.machine for t in net.steps[s].members} for s in e[2])
                for _, e in lst
            )
            for lst in g.succ
        ]
        ok = _can_reach(g, moves)
        bad = next(
            (
                i
                for i, v in enumerate(ok)
                if not v and g.mems[i][m.index] not in m.final and i not in ex.deadlocks
            ),
            None,
        )
        if bad is not None:
            findings.append(
                Finding(
                    "error",
                    "deadlock",
                    f"deadlock of {m.name}: it can never move again once in "
                    f"{r.states(g.mems[bad])} (waiting forever in {g.mems[bad][m.index]}; declare "
                    "that state final if it may stop there)",
                    str(m.span),
                    r.path(bad),
                    m.name,
                )
            )
    for k, p in enumerate(net.reach):
        goal = [bool(p.fn(mem)) or i in ex.mid_goal[k] for i, mem in enumerate(g.mems)]
        ok = _can_reach(g, goal)
        bad = next((i for i, v in enumerate(ok) if not v), None)
        if bad is not None:
            findings.append(
                Finding(
                    "error",
                    "always_can_reach",
                    f"always_can_reach {p.text!r} fails: from {r.states(g.mems[bad])} it can never "
                    "be reached again",
                    str(p.span),
                    r.path(bad),
                    p.text,
                )
            )
    seen_states: list[set[Value]] = [set() for _ in net.machines]
    for slot, st in ex.seen:
        seen_states[slot].add(st)
    for mem in g.mems:
        for m in net.machines:
            seen_states[m.index].add(mem[m.index])
    for m in net.machines:
        for s in m.states:
            if s not in seen_states[m.index]:
                findings.append(
                    Finding(
                        "warning",
                        "unreachable_state",
                        f"state {m.name}.{s} is never reached",
                        str(m.span),
                    )
                )
    fired_t: set[int] = set()
    for lst in g.succ:
        for _, e in lst:
            for sid in e[2]:
                fired_t.update(tr.id for tr in net.steps[sid].members)
    for tr in net.transitions:
        if tr.id not in fired_t:
            findings.append(
                Finding(
                    "warning",
                    "never_fires",
                    f"transition never fires: {tr.machine_name}: {tr.text}",
                    str(tr.span),
                    subject=tr.text,
                )
            )
    for state, a, b in ex.choices.values():
        first, second = (a, b) if a.id < b.id else (b, a)
        findings.append(
            Finding(
                "warning",
                "order_choice",
                f"choice resolved only by firing order: [{first.label}] and [{second.label}] are "
                f"both enabled in {r.states(g.mems[state])}; the engine always takes "
                f"[{first.label}] (add guards or a priority to say which you mean)",
                str(first.members[0].span),
                r.path(state),
                f"{first.label} | {second.label}",
            )
        )
    return findings, g, ex


def _order(findings: list[Finding]) -> tuple[Finding, ...]:
    rank = {"error": 0, "warning": 1, "note": 2}
    return tuple(sorted(findings, key=lambda f: rank[f.severity]))


def check(
    network: Network,
    mode: str = "any",
    budget: int | None = None,
    *,
    clock: Callable[[], float] | None = None,
    max_seconds: float | None = None,
) -> CheckReport:
    """Verify ``network``.

    Args:
        network: a loaded network.
        mode: ``"any"`` (every interleaving, untimed), ``"engine"`` (exact ticks and timers)
            or ``"both"``.
        budget: the most states to explore (default: the config's ``check.max_states`` or
            :data:`DEFAULT_BUDGET`).
        clock: a monotonic clock [s] for ``max_seconds`` (the controllers have no clock).
        max_seconds: a time budget [s] (needs ``clock``).

    Returns:
        The report; ``report.ok`` is True only for an exhaustive search with no error.
    """
    if mode not in ("any", "engine", "both"):
        raise ValueError(f"mode must be 'any', 'engine' or 'both' (got {mode!r})")
    limit = budget or network.budget_states or DEFAULT_BUDGET
    if mode != "both":
        findings, g, _ = _run(network, mode, limit, clock, max_seconds)
        return CheckReport(
            network.file,
            mode,
            len(g.keys),
            g.edges,
            g.exhaustive,
            _order(findings),
            limit,
            {mode: len(g.keys)},
        )
    any_f, g_any, _ = _run(network, "any", limit, clock, max_seconds)
    eng_f, g_eng, _ = _run(network, "engine", limit, clock, max_seconds)
    engine_keys = {(f.kind, f.subject) for f in eng_f if f.severity == "error"}
    merged: list[Finding] = list(eng_f)
    for f in any_f:
        if f.severity == "error" and (f.kind, f.subject) not in engine_keys:
            merged.append(
                Finding(
                    "warning",
                    "timing_only",
                    f"holds only because of priorities/timing: in the engine it holds, but under "
                    f"another scheduler — {f.message}",
                    f.where,
                    f.counterexample,
                    f.subject,
                )
            )
        elif f.kind == "order_choice":
            merged.append(f)
    exhaustive = g_any.exhaustive and g_eng.exhaustive
    return CheckReport(
        network.file,
        "both",
        len(g_any.keys) + len(g_eng.keys),
        g_any.edges + g_eng.edges,
        exhaustive,
        _order(merged),
        limit,
        {"any": len(g_any.keys), "engine": len(g_eng.keys)},
    )
