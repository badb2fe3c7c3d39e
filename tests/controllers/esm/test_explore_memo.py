"""The engine-mode search with its round memo explores exactly the plain search's graph.

:class:`~motiond.controllers.esm.explore.EngineExplorer` keeps each tick's round under (the
memory after the latch, what arrived, which timers have run out) and reuses the round of
"nothing arrives" for an input no state of that round could take.  The oracle here is a plain
breadth-first search written in this file: every successor is a real :meth:`Engine.step` on a
copy of the engine in that state (idle ticks skipped with :meth:`Engine.idle_ticks` /
:meth:`Engine.skip` where nothing else can happen), and what the search reports from within
a round (invariants, ``possibly:`` witnesses, goals met mid-round, the states entered) is
recomputed by replaying the tick's fired steps with :func:`apply_step` from the memory after
the latch.  Both must give the same states in the same order, the same edges (ticks, event,
fired steps) to the same states, the same deadlocks, the same states where time may pass
forever, and the same first report of each finding — on every shipped example and on random
networks (hypothesis) with timers, guards, client values, sensors, motions, faults, an
``ends_within`` bound, int overflows and every kind of property.  The ``any``-mode search
(an index of steps by source state, a short path for plain steps, each step's event kept) is
held the same way to a plain search that tries every step of the network from every state.
"""

from __future__ import annotations

import copy
from collections import deque
from collections.abc import Hashable, Sequence
from importlib import resources
from pathlib import Path
from typing import cast

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from motiond.controllers.config_source import ConfigError
from motiond.controllers.esm import (
    ClientEvent,
    Engine,
    Input,
    MotionFailed,
    MotionFinished,
    Network,
    SensorSample,
    Step,
    load_network_text,
)
from motiond.controllers.esm.checker import check
from motiond.controllers.esm.explore import (
    _STARTS,
    EDGE_BYTES,
    ROUND_BYTES,
    STATE_BYTES,
    AnyExplorer,
    Edge,
    EngineExplorer,
    SearchBudget,
    _describe_input,
    _running_after,
    _size,
    _without,
    explore,
)
from motiond.controllers.esm.semantics import StepError, apply_step
from motiond.controllers.esm.types import FloatType, Value, is_finite

EXAMPLES = Path(str(resources.files("motiond.controllers.esm") / "examples"))

Key = tuple[
    tuple[Value, ...],
    tuple[int, ...],
    tuple[Input, ...],
    frozenset[str],
    tuple[tuple[str, int], ...],
]


def fork(engine: Engine) -> Engine:
    """A copy of ``engine`` that shares its network and caches but not its state."""
    twin = copy.copy(engine)
    twin._mem = list(engine._mem)
    twin._counters = list(engine._counters)
    twin._inbox = deque(engine._inbox)
    twin._facts = list(engine._facts)
    twin._fired = bytearray(engine._fired)
    return twin


class PlainSearch:
    """The engine-mode graph, one real tick per (state, input), and what a search reports.

    The input choices, their order and the bookkeeping of what runs are the checker's
    (``client_choices``, ``fault_choices``, its value abstraction, ``_running_after``): the
    thing compared is every tick, run here by :meth:`Engine.step`.
    """

    def __init__(self, network: Network) -> None:
        self.net = network
        self.ex = EngineExplorer(network)  # its input lists only
        self.keys: list[Key] = []
        self.succ: list[list[tuple[int, Edge]]] = []
        self.stays: set[int] = set()
        self.deadlocks: list[int] = []
        self.mid_goal: list[set[int]] = [set() for _ in network.reach]
        self.seen: set[tuple[int, Value]] = set()
        self.reports: dict[tuple[str, str], tuple[int, Edge | None, tuple[Value, ...] | None]] = {}
        root_engine = Engine(network)
        root: Key = (network.initial_memory, root_engine.timer_counts, (), frozenset(), ())
        index: dict[Hashable, int] = {root: 0}
        self.keys.append(root)
        engines = [root_engine]
        self.watch(network.initial_memory, 0, None)
        i = 0
        while i < len(self.keys):
            out: list[tuple[int, Edge]] = []
            for edge, key, engine in self.successors(self.keys[i], engines[i], i):
                j = index.get(key)
                if j is None:
                    j = index[key] = len(self.keys)
                    self.keys.append(key)
                    engines.append(engine)
                out.append((j, edge))
            self.succ.append(out)
            i += 1

    def watch(self, mem: Sequence[Value], state: int, edge: Edge | None) -> None:
        for p in self.net.possibly:
            if p.fn(mem):
                self.reports.setdefault(("possibly", p.text), (state, edge, tuple(mem)))
        for p in self.net.invariants:
            if p.fn(mem):
                self.reports.setdefault(("invariant", p.text), (state, edge, tuple(mem)))

    def choices(self, key: Key) -> list[Input | None]:
        mem, _, facts, running, ages = key
        bounded = self.ex.bounded
        fact_keys = self.net.fact_keys
        due = next((m for m, age in ages if age + 1 >= bounded[m]), None)
        ends = [
            i
            for m in ([due] if due is not None else sorted(running))
            for i in (MotionFinished(m), MotionFailed(m))
            if f"{'finished' if isinstance(i, MotionFinished) else 'failed'}({m})" in fact_keys
        ]
        if due is not None:
            return list(ends)
        out: list[Input | None] = [None, *self.ex.client_choices, *ends]
        out += [f for f in self.ex.fault_choices if f not in facts]
        for s in self.net.sensors:
            if is_finite(s.type):
                out += [
                    SensorSample(s.name, v)
                    for v in self.ex.values(s.slot, s.type, s.name)
                    if v != mem[s.slot]
                ]
        return out

    def successors(self, key: Key, engine: Engine, state: int) -> list[tuple[Edge, Key, Engine]]:
        mem, _, _, running, ages = key
        choices = self.choices(key)
        out: list[tuple[Edge, Key, Engine]] = []
        for choice in choices:
            e = fork(engine)
            skipped = 0
            if len(choices) == 1 and choice is None:
                idle = e.idle_ticks()
                if idle:
                    e.skip(idle)
                    skipped = idle
            latched = list(e._mem)
            if isinstance(choice, SensorSample):
                slot = next(s for s in self.net.sensors if s.name == choice.name)
                v = choice.value
                latched[slot.slot] = float(v) if isinstance(slot.type, FloatType) else v
            result = e.step(() if choice is None else (choice,))
            event = "" if choice is None else _describe_input(choice)
            fired = result.fired
            edge: Edge = (skipped + 1, event, fired)
            # what happened within the round: replay its fired steps from the latched memory
            value = choice.value if isinstance(choice, ClientEvent) else None
            for n, sid in enumerate(fired):
                step = self.net.steps[sid]
                apply_step(step, latched, value if step.input is not None else None)
                self.seen.update(step.targets)
                self.watch(latched, state, (skipped + 1, event, fired[: n + 1]))
                for k, p in enumerate(self.net.reach):
                    if p.fn(latched):
                        self.mid_goal[k].add(state)
            assert tuple(latched) == result.snapshot.memory
            if result.errors:
                self.reports.setdefault(("step_error", result.errors[0]), (state, edge, None))
            r2 = running
            if isinstance(choice, (MotionFinished, MotionFailed)):
                r2 = _without(r2, choice.motion)
            r2 = _running_after(r2, result.outputs)
            ages2: tuple[tuple[str, int], ...] = ()
            if self.ex.bounded:
                before = dict(ages)
                if isinstance(choice, (MotionFinished, MotionFailed)):
                    before.pop(choice.motion, None)
                started = {str(c.args[0]) for c in result.outputs if c.name in _STARTS and c.args}
                ages2 = tuple(
                    (m, before[m] + skipped + 1 if m in before and m not in started else 0)
                    for m in sorted(r2)
                    if m in self.ex.bounded
                )
            new: Key = (result.snapshot.memory, e.timer_counts, (), r2, ages2)
            self.watch(new[0], state, edge)
            if new == key and not fired:
                if choice is None:
                    self.stays.add(state)
                continue
            out.append((edge, new, e))
        if not out and not any(mem[m.index] in m.final for m in self.net.machines):
            self.deadlocks.append(state)
        return out


def plain_any_graph(
    network: Network,
) -> tuple[list[tuple[tuple[Value, ...], frozenset[str]]], list[list[tuple[int, Edge]]], list[int]]:
    """The ``any``-mode graph by a plain search: every step of the network tried in firing
    order from every state (no index, no cache, no short path), then every other value of
    every finite sensor.  The value lists are the checker's (its abstraction)."""
    values = AnyExplorer(network).values
    root = (network.initial_memory, frozenset[str]())
    keys, succ, deadlocks = [root], [], []
    index = {root: 0}
    i = 0
    while i < len(keys):
        mem, running = keys[i]
        out: list[tuple[Edge, tuple[tuple[Value, ...], frozenset[str]]]] = []

        def enabled(m: Sequence[Value], running: frozenset[str] = running) -> list[Step]:
            return [
                s
                for s in network.steps
                if all(m[j] == src for j, src in s.sources)
                and all(g(m) for g in s.guards)
                and not (
                    s.input is not None
                    and s.input.kind == "fact"
                    and s.input.key.startswith(("finished(", "failed("))
                    and s.input.key[s.input.key.index("(") + 1 : -1] not in running
                )
            ]

        steps = enabled(mem)
        for s in steps:
            inp = s.input
            vals: Sequence[Value | None] = (None,)
            event, r0 = "", running
            if inp is not None and inp.kind == "client_value":
                assert inp.type is not None
                vals = (inp.const,) if inp.const is not None else values(inp.slot, inp.type, "")
            elif inp is not None and inp.kind == "client":
                event = f"client event {inp.key}"
            elif inp is not None:
                event = inp.key
                if inp.key.startswith(("finished(", "failed(")):
                    r0 = _without(running, inp.key[inp.key.index("(") + 1 : -1])
            for v in vals:
                m2 = list(mem)
                try:
                    outs = apply_step(s, m2, v)
                except StepError:
                    continue
                ev = f"client event {inp.key} = {v}" if v is not None and inp else event
                out.append(((0, ev, (s.id,)), (tuple(m2), _running_after(r0, outs))))
        stepped = bool(out)
        for sensor in network.sensors:
            if is_finite(sensor.type):
                for v in values(sensor.slot, sensor.type, ""):
                    if v != mem[sensor.slot]:
                        m2 = list(mem)
                        m2[sensor.slot] = v
                        stepped = stepped or bool(enabled(m2))
                        out.append(((0, f"sensor {sensor.name} = {v}", ()), (tuple(m2), running)))
        if not stepped and not any(mem[m.index] in m.final for m in network.machines):
            deadlocks.append(i)
        lst = []
        for edge, key in out:
            j = index.get(key)
            if j is None:
                j = index[key] = len(keys)
                keys.append(key)
            lst.append((j, edge))
        succ.append(lst)
        i += 1
    return keys, succ, deadlocks


def assert_same_any_graph(network: Network) -> None:
    ex = AnyExplorer(network)
    g = explore(ex, 10**6)
    keys, succ, deadlocks = plain_any_graph(network)
    assert g.exhaustive
    assert g.keys == keys
    assert g.succ == succ
    assert ex.deadlocks == deadlocks


def assert_same_graph(network: Network) -> EngineExplorer:
    ex = EngineExplorer(network)
    g = explore(ex, 10**6)
    plain = PlainSearch(network)
    assert g.exhaustive
    assert g.keys == plain.keys
    assert g.succ == plain.succ
    assert ex.stays == plain.stays
    assert ex.deadlocks == plain.deadlocks
    assert ex.mid_goal == plain.mid_goal
    assert ex.seen == plain.seen
    reports = {k: (t.state, t.edge, t.mem) for k, t in ex.troubles.items()}
    reports.update({("possibly", k): (t.state, t.edge, t.mem) for k, t in ex.witnesses.items()})
    assert reports == plain.reports
    return ex


def example(path: Path) -> Network:
    return load_network_text(path.read_text(encoding="utf-8"), str(path))


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.yaml")), ids=lambda p: p.stem)
def test_every_shipped_example_explores_the_plain_searchs_graph(path: Path) -> None:
    assert_same_graph(example(path))
    assert_same_any_graph(example(path))


def test_the_pick_cycle_shares_rounds_between_states_whose_timer_still_counts() -> None:
    ex = assert_same_graph(example(EXAMPLES / "pick_composite.yaml"))
    g = explore(EngineExplorer(ex.net), 10**6)
    assert len(g.keys) == 1499  # the cycle's 500 ticks in three states, and Idle/Homing
    assert ex.rounds_run < len(g.keys) / 10  # so the memo was used, and the graph is the same


# ---------------------------------------------------------------- random networks

STATES = ("S0", "S1", "S2")
TRIGGERS = (
    "",
    " on e0",
    " on e1",
    " after 1s",
    " after 2s",
    " when bump",
    " when not bump",
    " when x < 2",
    " after 1s when x == 0",
    " on finished(mv)",
    " on failed(mv)",
    " on fault(knee)",
    " on fault",
)
OPEN_WORDS = ("e0", "e1", "bump", "fault")
ACTIONS = ("", ": x := x + 1", ": x := 0", ": motion.play(mv)", ": motion.stop()", ": e1?x")


@st.composite
def networks(draw: st.DrawFn) -> str:
    """2-3 machines of 2-3 states; m0 has an int x 0..2 (x := x + 1 may overflow), m0 and m1
    a rendezvous; triggers from client events (one with a value), timers (some guarded),
    a bool sensor, a motion's end, faults — or, closed, only timers, guards and the motion;
    properties of every kind over the states."""
    n = draw(st.integers(2, 3))
    closed = draw(st.booleans())  # no client, sensor or fault: where nothing runs, the only
    # input is none (idle ticks skipped), and a state with a motion running has its end too
    triggers = [t for t in TRIGGERS if not closed or not any(w in t for w in OPEN_WORDS)]
    actions = [a for a in ACTIONS if not closed or "e1" not in a]
    lines = []
    if draw(st.booleans()):
        lines.append(f"ends_within: {{mv: {draw(st.integers(1, 3))} ticks}}")
    if not closed:
        lines += ["inputs:", '  client: [e0, {e1: "int 0..2"}]', "  sensors: {bump: bool}"]
    lines.append("machines:")
    for m in range(n):
        k = draw(st.integers(2, 3))
        lines += [f"  m{m}:", f"    states: [{', '.join(STATES[:k])}]"]
        if m == 0:
            lines.append('    vars: {x: "int 0..2"}')
        lines.append("    transitions:")
        for _ in range(draw(st.integers(2, 5))):
            a, b = draw(st.sampled_from(STATES[:k])), draw(st.sampled_from(STATES[:k]))
            trigger = draw(st.sampled_from(triggers))
            action = draw(st.sampled_from(actions))
            if m != 0:
                if "x" in trigger:  # guards read their own machine's variables only
                    trigger = trigger.split(" when")[0] + ("" if closed else " when bump")
                action = "" if "x" in action else action
            if "e1?x" in action and trigger:
                action = ""
            lines.append(f'      - "{a} -> {b}{trigger}{action}"')
        if m == 0:
            lines.append(f'      - "{draw(st.sampled_from(STATES[:k]))} -> S1: c!go"')
        if m == 1:
            lines.append(f'      - "{draw(st.sampled_from(STATES[:k]))} -> S0: c?go"')
    a, b = draw(st.sampled_from(STATES[:2])), draw(st.sampled_from(STATES[:2]))
    lines += [
        f'never: "m0 == {a} and m1 == {b}"',
        f'possibly: ["m1 == {b} and m0 == S1"]',
        f'always_can_reach: "m0 == {a}"',
        "whenever:",
        f'  - "m0 == {a} then m1 == {b} within {draw(st.integers(0, 3))} ticks"',
    ]
    return "\n".join(lines) + "\n"


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(networks())
def test_random_networks_explore_the_plain_searchs_graph(text: str) -> None:
    try:
        network = load_network_text(text, "r.yaml", rate_hz=1.0)
    except ConfigError:
        return  # e.g. a rendezvous the composition refuses
    assert_same_graph(network)
    assert_same_any_graph(network)


def test_an_input_no_state_of_the_round_takes_costs_no_round() -> None:
    """'e0' is taken in S1 only.  While S0's timer counts, a tick with e0 is the quiet tick
    with e0 refused: the same round, not run again.  At the tick the timer runs out the quiet
    round passes through S1, so e0 is taken there (S0 -> S1 -> S2 -> S0 in one tick) and that
    round is run."""
    network = load_network_text(
        "inputs: {client: [e0]}\nmachines:\n  m0:\n    states: [S0, S1, S2]\n"
        '    transitions: ["S0 -> S1 after 3s", "S1 -> S2 on e0", "S2 -> S0"]\n',
        "r.yaml",
        rate_hz=1.0,
    )
    ex = assert_same_graph(network)
    g = explore(EngineExplorer(network), 10**6)
    keys = cast(list[Key], g.keys)
    assert [(k[0][0], k[1][0]) for k in keys] == [("S0", 0), ("S0", 1), ("S0", 2), ("S1", 0)]
    assert g.succ[1] == [(2, (1, "", ())), (2, (1, "client event e0", ()))]
    assert g.succ[2] == [(3, (1, "", (1,))), (0, (1, "client event e0", (1, 0, 2)))]
    # rounds run: S0 counting, S0 ready (quiet, with e0), S1 (quiet, with e0) -- 5 of 8 ticks
    assert ex.rounds_run == 5
    assert check(network, "engine").ok


def test_a_step_error_is_reported_once_at_its_first_tick() -> None:
    network = load_network_text(
        'machines:\n  m0:\n    states: [S0, S1]\n    vars: {x: "int 0..1"}\n'
        '    transitions: ["S0 -> S1 after 1s: x := x + 1", "S1 -> S0"]\n',
        "r.yaml",
        rate_hz=1.0,
    )
    ex = assert_same_graph(network)
    errors = [t for k, t in ex.troubles.items() if k[0] == "step_error"]
    assert len(errors) == 1
    assert "leaves its range 0..1" in errors[0].message


def test_the_kept_rounds_count_against_the_memory_budget() -> None:
    network = example(EXAMPLES / "pick_composite.yaml")
    ex = EngineExplorer(network)
    g = explore(ex, 10**6)
    graph_only = len(g.keys) * (_size(g.keys[0]) + STATE_BYTES) + g.edges * EDGE_BYTES
    assert g.bytes == graph_only + ex.rounds_run * ROUND_BYTES
    tight = SearchBudget(10**6, memory=graph_only)  # enough for the graph, not its rounds too
    assert not explore(EngineExplorer(network), tight).exhaustive
    assert tight.stopped.startswith("its memory budget")
