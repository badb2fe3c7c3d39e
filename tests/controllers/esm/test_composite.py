"""Composite (hierarchical) states: flattened for the checker and the engine, against a
hand-flattened equivalent; a timer leaving a composite state against its closed form; the
diagrams nest them."""

from __future__ import annotations

import json
import math
import re
import textwrap
from importlib import resources
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from motiond.controllers.config_source import ConfigError
from motiond.controllers.esm import (
    ClientEvent,
    Engine,
    Network,
    TickResult,
    check,
    load_network_text,
    to_dot,
    to_mermaid,
)

LAMP = """
    rate: 10 Hz
    inputs: {client: [power, cut, up, down, ack]}
    machines:
      lamp:
        states: [Idle, Lit]
        vars: {n: "int 0..3"}
        composite:
          Lit:
            states: [Dim, Bright, Blink]
            transitions:
              - "Dim -> Bright on up: client.notify(bright)"
              - "Dim -> Bright on cut: client.notify(late)"   # the outer cut wins
              - "Bright -> Dim on down"
              - "Bright -> Blink on up when n < 3: n := n + 1"
              - "Blink -> Dim on down"
            composite:
              Blink:
                states: [A, B]
                transitions:
                  - "A -> B after 0.3s"
                  - "B -> A after 0.3s"
                  - "A -> A when state == Lit.Blink.A: m!blink"
        transitions:
          - "Idle -> Lit on power"
          - "Lit -> Idle on cut: n := 0"
          - "Lit.Blink -> Lit.Bright on up"
      observer:
        states: [Wait, Seen]
        transitions:
          - "Wait -> Seen: m?blink"
          - "Seen -> Wait on ack"
    never: ["lamp == Lit.Blink.B and lamp.n == 0"]
    always_can_reach: "lamp == Idle"
    """

# The same behaviour flattened by hand: one state per leaf (Lit_Blink_A for Lit.Blink.A), a
# transition leaving a composite state written once per state inside it, the parent's
# transitions before its children's.
LAMP_BY_HAND = """
    rate: 10 Hz
    inputs: {client: [power, cut, up, down, ack]}
    machines:
      lamp:
        states: [Idle, Lit_Dim, Lit_Bright, Lit_Blink_A, Lit_Blink_B]
        vars: {n: "int 0..3"}
        transitions:
          - "Idle -> Lit_Dim on power"
          - "Lit_Dim -> Idle on cut: n := 0"
          - "Lit_Bright -> Idle on cut: n := 0"
          - "Lit_Blink_A -> Idle on cut: n := 0"
          - "Lit_Blink_B -> Idle on cut: n := 0"
          - "Lit_Blink_A -> Lit_Bright on up"
          - "Lit_Blink_B -> Lit_Bright on up"
          - "Lit_Dim -> Lit_Bright on up: client.notify(bright)"
          - "Lit_Dim -> Lit_Bright on cut: client.notify(late)"
          - "Lit_Bright -> Lit_Dim on down"
          - "Lit_Bright -> Lit_Blink_A on up when n < 3: n := n + 1"
          - "Lit_Blink_A -> Lit_Dim on down"
          - "Lit_Blink_B -> Lit_Dim on down"
          - "Lit_Blink_A -> Lit_Blink_B after 0.3s"
          - "Lit_Blink_B -> Lit_Blink_A after 0.3s"
          - "Lit_Blink_A -> Lit_Blink_A when state == Lit_Blink_A: m!blink"
      observer:
        states: [Wait, Seen]
        transitions:
          - "Wait -> Seen: m?blink"
          - "Seen -> Wait on ack"
    never: ["lamp == Lit_Blink_B and lamp.n == 0"]
    always_can_reach: "lamp == Idle"
    """


def net(text: str) -> Network:
    return load_network_text(textwrap.dedent(text), "lamp.yaml")


def flat(text: str) -> str:
    """A state's or message's text with the composite's dots as the hand version's ``_``."""
    return re.sub(r"(?<=[A-Za-z])\.(?=[A-Z])", "_", text)


def observed(r: TickResult) -> tuple[object, ...]:
    """What a tick shows, in the hand-flattened names."""
    return (
        r.tick,
        {k: flat(v) for k, v in r.snapshot.states.items()},
        r.snapshot.variables,
        [(c.name, c.args, c.machine) for c in r.outputs],
        [(str(x.input), flat(x.reason)) for x in r.rejected],
        len(r.fired),
    )


def test_the_flattening_has_the_leaves_as_states() -> None:
    lamp = net(LAMP).machine("lamp")
    assert lamp.states == ("Idle", "Lit.Dim", "Lit.Bright", "Lit.Blink.A", "Lit.Blink.B")
    assert lamp.initial == "Idle"
    assert {c.name: (c.children, c.initial) for c in lamp.composites} == {
        "Lit": (("Lit.Dim", "Lit.Bright", "Lit.Blink"), "Lit.Dim"),
        "Lit.Blink": (("Lit.Blink.A", "Lit.Blink.B"), "Lit.Blink.A"),
    }


EVENTS = st.lists(
    st.one_of(st.none(), st.sampled_from(["power", "cut", "up", "down", "ack"])),
    min_size=1,
    max_size=60,
)


@settings(max_examples=60, deadline=None)
@given(events=EVENTS)
def test_the_engine_runs_a_composite_like_its_hand_flattened_equivalent(
    events: list[str | None],
) -> None:
    composite, by_hand = Engine(net(LAMP)), Engine(net(LAMP_BY_HAND))
    for e in events + [None] * 8:
        inputs = [ClientEvent(e)] if e else []
        assert observed(composite.step(inputs)) == observed(by_hand.step(inputs))


@pytest.mark.parametrize("mode", ["any", "engine"])
def test_the_checker_finds_the_same_as_on_the_hand_flattened_equivalent(mode: str) -> None:
    a, b = check(net(LAMP), mode), check(net(LAMP_BY_HAND), mode)
    assert (a.ok, a.exhaustive, a.states, a.edges) == (b.ok, b.exhaustive, b.states, b.edges)
    assert [(f.severity, f.kind) for f in a.findings] == [(f.severity, f.kind) for f in b.findings]
    assert a.ok, a.render()


def test_an_invariant_over_inner_states_is_checked() -> None:
    # the mutant resets n on entering Blink: Blink.B with n == 0 is reachable
    mutant = LAMP.replace("when n < 3: n := n + 1", "when n < 3: n := 0")
    report = check(net(mutant), "engine")
    assert not report.ok
    bad = next(f for f in report.findings if f.kind == "invariant")
    assert "lamp == Lit.Blink.B and lamp.n == 0" in bad.message
    assert "lamp=Lit.Blink.B" in bad.counterexample[-1].states


TIMED = """
    rate: 10 Hz
    inputs: {client: [power, poke]}
    machines:
      lamp:
        states: [Idle, Lit]
        composite:
          Lit:
            states: [A, B]
            transitions: ["A -> B after 0.3s", "B -> A after 0.2s", "A -> B on poke"]
        transitions:
          - "Idle -> Lit on power"
          - "Lit -> Idle after 2s"
    """


@settings(max_examples=20, deadline=None)
@given(
    enter=st.integers(min_value=1, max_value=30),
    pokes=st.lists(st.integers(min_value=1, max_value=60), max_size=6),
)
def test_a_timer_leaving_a_composite_counts_from_entering_it(enter: int, pokes: list[int]) -> None:
    # closed form: Lit -> Idle fires ceil(2 s x 10 Hz) = 20 ticks after Lit was entered,
    # whatever the inner machine does meanwhile (its own timers and the pokes)
    engine = Engine(net(TIMED))
    left: list[int] = []
    entered: list[int] = []
    for tick in range(1, 120):
        inputs = [ClientEvent("power")] if tick in (enter, enter + 40) else []
        inputs += [ClientEvent("poke")] if tick - enter in pokes else []
        r = engine.step(inputs)
        for sid in r.fired:
            t = engine.network.steps[sid].members[0]
            if t.text == "Idle -> Lit on power":
                entered.append(r.tick)
            if t.text == "Lit -> Idle after 2s":
                left.append(r.tick)
    assert entered == [enter, enter + 40]
    assert left == [e + math.ceil(2.0 * 10) for e in entered]


def test_a_copy_of_a_machine_with_composite_states() -> None:
    text = LAMP.replace(
        "      observer:",
        "      lamp2:\n        like: lamp\n        rename: {m: m2, Dim: Low}\n      observer:",
    )
    seen = '          - "Wait -> Seen: m?blink"'
    text = text.replace(seen, seen + '\n          - "Wait -> Wait: m2?blink"')
    network = net(text)
    assert network.machine("lamp2").states[1] == "Lit.Low"
    assert check(network, "engine").exhaustive


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("composite:\n          Lit:", "composite:\n          Lot:"),
         r"composite state 'Lot' is not one of its states \(Idle, Lit\); did you mean 'Lit'"),
        (('"Dim -> Bright on up', '"Dim -> Brite on up'),
         r"unknown target state 'Brite' inside Lit; did you mean 'Bright'"),
        (('"Idle -> Lit on power"', '"Idle -> Lit.Dark on power"'),
         r"unknown target state 'Lit.Dark'.*lamp's states: Idle, Lit.Dim"),
        (("            states: [Dim, Bright, Blink]", "            vars: {k: bool}\n"
          "            states: [Dim, Bright, Blink]"),
         r"unknown key 'vars' in composite state 'Lit'.*its variables are the machine's vars"),
        (("              Blink:\n                states: [A, B]",
          "              Blink:\n                initial: C\n                states: [A, B]"),
         r"composite state 'Lit.Blink': initial state 'C' is not one of its states"),
    ],
)  # fmt: skip
def test_mistakes_in_composite_states_name_the_line(change: tuple[str, str], message: str) -> None:
    assert change[0] in LAMP
    with pytest.raises(ConfigError, match=message) as info:
        net(LAMP.replace(*change))
    assert info.value.line > 0


def test_composite_states_nest_at_most_eight_deep() -> None:
    def nested(depth: int) -> str:
        body: dict[str, object] = {"states": ["X"]}
        for _ in range(depth):
            body = {"states": ["X"], "composite": {"X": body}}
        return json.dumps({"machines": {"m": body}})

    leaf = load_network_text(nested(8), "deep.yaml").machines[0].states
    assert leaf == (".".join(["X"] * 9),)
    with pytest.raises(ConfigError, match="composite states nest at most 8 deep"):
        load_network_text(nested(9), "deep.yaml")


def test_the_diagrams_nest_composite_states() -> None:
    network = net(LAMP)
    mermaid = to_mermaid(network)
    assert "    state lamp_Lit {\n" in mermaid
    assert "      state lamp_Lit__Blink {\n" in mermaid
    # a transition leaving a composite state is drawn once, from the composite
    assert mermaid.count("lamp_Lit --> lamp_Idle : on cut / n ꞉= 0") == 1
    assert "      lamp_Lit__Blink --> lamp_Lit__Bright : on up" in mermaid
    assert "        [*] --> lamp_Lit__Blink__A" in mermaid
    dot = to_dot(network)
    assert "subgraph cluster_lamp__Lit {" in dot
    assert "subgraph cluster_lamp__Lit__Blink {" in dot
    declared = set(re.findall(r"^\s*(\w+) \[", dot, re.M))
    for a, b in re.findall(r"^\s*(\w+) -> (\w+)", dot, re.M):
        assert a in declared, a
        assert b in declared, b
    clusters = set(re.findall(r"subgraph (cluster_\w+)", dot))
    assert set(re.findall(r"l(?:head|tail)=(cluster_\w+)", dot)) <= clusters
    assert 'lamp__Lit__Dim -> lamp__Idle [label="on cut / n := 0", ltail=cluster_lamp__Lit];' in dot
    assert dot.count('label="on cut / n := 0"') == 1


def test_the_shipped_pick_cycle_bounds_every_pick_by_its_budget() -> None:
    # examples/pick_composite.yaml: a stop, a fault or the cycle budget leaves Working from any
    # state inside it; the budget's one shared timer counts from entering Working, so every pick
    # ends (Idle or Homing) within cycle = 10 s — and not within 9 s (the motions may take
    # longer: the timer is what ends it, at exactly 500 ticks).
    path = (
        Path(str(resources.files("motiond.controllers.esm") / "examples")) / "pick_composite.yaml"
    )
    text = path.read_text(encoding="utf-8")
    report = check(load_network_text(text, str(path)), "both")
    assert report.ok, report.render()
    mutant = load_network_text(text.replace("within cycle", "within 9 s"), str(path))
    failed = check(mutant, "engine")
    (finding,) = [f for f in failed.findings if f.severity == "error"]
    assert "within 9 s (450 ticks) fails" in finding.message
    assert len(finding.counterexample) == 452  # pick, then 451 ticks in Working (it leaves at 501)
    with_longer_budget = load_network_text(text, str(path), params={"cycle": "12 s"})
    assert check(with_longer_budget, "engine").ok


def test_a_composite_state_in_a_set_stands_for_the_states_inside_it() -> None:
    text = LAMP.replace(
        'never: ["lamp == Lit.Blink.B and lamp.n == 0"]',
        'never: ["lamp in {Lit.Blink} and lamp.n == 0", "lamp not in {Idle, Lit} "]',
    )
    network = net(text)
    assert check(network, "engine").ok
    # the same set written out: Lit stands for its four leaves, Lit.Blink for two
    spelled = net(
        text.replace("lamp in {Lit.Blink}", "lamp in {Lit.Blink.A, Lit.Blink.B}").replace(
            "lamp not in {Idle, Lit} ",
            "lamp not in {Idle, Lit.Dim, Lit.Bright, Lit.Blink.A, Lit.Blink.B}",
        )
    )
    engine, by_hand = Engine(network), Engine(spelled)
    for e in ["power", "up", "up", None, None, None, "down", "cut"]:
        inputs = [ClientEvent(e)] if e else []
        a, b = engine.step(inputs), by_hand.step(inputs)
        memory = a.snapshot.memory
        assert [p.fn(memory) for p in network.invariants] == [
            p.fn(memory) for p in spelled.invariants
        ]
        assert a.snapshot.memory == b.snapshot.memory
    # a bad inner name is still refused
    with pytest.raises(ConfigError, match="'Lot' is not a value"):
        net(text.replace("lamp in {Lit.Blink}", "lamp in {Lot}"))


@settings(max_examples=15, deadline=None)
@given(
    inputs=st.dictionaries(
        st.integers(min_value=1, max_value=150), st.sampled_from(["power", "poke"]), max_size=8
    )
)
def test_event_driven_skipping_keeps_the_shared_timer(inputs: dict[int, str]) -> None:
    # idle_ticks()/skip() count a timer leaving a composite state like step() does: the same
    # trace as the periodic engine, whichever inner states the machine passes through
    network = net(TIMED)
    periodic = Engine(network)
    expected = []
    for tick in range(1, 160):
        r = periodic.step([ClientEvent(inputs[tick])] if tick in inputs else [])
        if not r.quiet:
            expected.append((r.tick, r.fired, r.rejected, r.snapshot.memory))
    driven = Engine(network)
    got = []
    while driven.tick < 159:
        idle = driven.idle_ticks()
        limit = min((t for t in inputs if t > driven.tick), default=160) - driven.tick - 1
        driven.skip(limit if idle is None else min(idle, limit))
        if driven.tick >= 159:
            break
        tick = driven.tick + 1
        r = driven.step([ClientEvent(inputs[tick])] if tick in inputs else [])
        if not r.quiet:
            got.append((r.tick, r.fired, r.rejected, r.snapshot.memory))
    assert got == expected
