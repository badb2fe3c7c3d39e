"""The engine-mode search on the compiled tick (:mod:`motiond.controllers.esm.tick_codegen`)
against the same search on the engine itself (``EngineExplorer(network, compiled=False)``, the
reference kept for it).

Oracles: the reference search — the engine's own ``_round``, ``idle_ticks``, ``skip`` and
``counted`` — must give the same graph (states in the same order, the same edges), the same
rounds run, the same reports (first occurrence of each invariant, witness, step error, with
its state, edge and memory), deadlocks, goals met mid-round, and ``check`` the same findings
with the same shortest counterexamples, which replay through a fresh :class:`Engine` tick by
tick.  On every shipped example and on random networks (hypothesis) richer in expressions
than ``test_explore_memo``'s: arithmetic chains, division (by zero too), negation, sets,
three-way ``and``/``or``, float variables, a client value matched against a constant, int
overflows, timers, motions, faults and sensors.  Every expression the generator writes inline
is evaluated against its closure on random memories (the same value or the same exception).
``test_explore_memo`` holds the compiled search to a plain search of real engine ticks too.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Iterator, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from motiond.controllers.config_source import ConfigError
from motiond.controllers.esm import Engine, Network, load_network_text, tick_codegen
from motiond.controllers.esm import explore as explore_module
from motiond.controllers.esm.checker import check
from motiond.controllers.esm.explore import EngineExplorer, Graph, explore
from motiond.controllers.esm.expr import code_of
from motiond.controllers.esm.report import CheckReport
from motiond.controllers.esm.tick_codegen import _call, _Names, compiled_tick
from motiond.controllers.esm.types import BoolType, EnumType, FloatType, IntType, Value

EXAMPLES = Path(str(resources.files("motiond.controllers.esm") / "examples"))


def example(path: Path) -> Network:
    return load_network_text(path.read_text(encoding="utf-8"), str(path))


def search(
    network: Network, compiled: bool | None, compile_after: int = 0, states: int = 10**9
) -> tuple[EngineExplorer, Graph]:
    ex = EngineExplorer(network, compiled, compile_after, states)
    return ex, explore(ex, 20_000)


def assert_same_search(
    network: Network, compile_after: int | None = None, states: int = 10**9
) -> EngineExplorer:
    """The search on the compiled tick (from the start; or, with ``compile_after``, on the
    engine until that many rounds have run or ``states`` states have been expanded, and on
    the tick compiled then) is the search on the engine."""
    if compile_after is None:
        fast, g = search(network, True)
        assert fast.tick is not None
    else:
        tick_codegen._COMPILED.pop(network, None)
        fast, g = search(network, None, compile_after, states)
        # switched between two states once compile_after rounds had run (or states)
        assert (fast.tick is not None) == (fast.switched_at is not None)
        if fast.switched_at is not None and states >= len(g.keys):
            assert compile_after <= fast.switched_at <= fast.rounds_run
    ref, h = search(network, False)
    assert ref.tick is None
    assert g.keys == h.keys
    assert g.succ == h.succ
    assert (g.exhaustive, g.edges, g.bytes) == (h.exhaustive, h.edges, h.bytes)
    assert fast.rounds_run == ref.rounds_run
    assert fast.stays == ref.stays
    assert fast.deadlocks == ref.deadlocks
    assert fast.mid_goal == ref.mid_goal
    assert fast.seen == ref.seen
    assert fast.by_text == ref.by_text
    assert list(fast.troubles.items()) == list(ref.troubles.items())  # the same order too
    assert list(fast.witnesses.items()) == list(ref.witnesses.items())
    return fast


def findings(report: CheckReport) -> list[tuple[object, ...]]:
    return [
        (f.severity, f.kind, f.subject, f.message, f.where, f.counterexample)
        for f in report.findings
    ]


def reference_check(
    network: Network, monkeypatch: pytest.MonkeyPatch, mode: str = "engine"
) -> CheckReport:
    """``check`` with the engine-mode search on the engine (the tick not compiled)."""
    with monkeypatch.context() as patch:
        patch.setattr(explore_module, "compiled_tick", lambda net: None)
        assert EngineExplorer(network).tick is None
        return check(network, mode)


def assert_replays(network: Network, report: CheckReport) -> None:
    """Every engine-mode counterexample, fed to a fresh engine at its ticks, fires the steps
    it prints and passes through the states it prints (its last tick may stop mid-round, at
    the violation: there its steps are the first the engine fires; a step error's last line
    shows the state the failing step was to leave)."""
    for f in report.findings:
        lines = f.counterexample
        if not lines or lines[0].tick is None:
            continue
        engine = Engine(network)
        for i, line in enumerate(lines):
            assert line.tick is not None
            if line.tick == 0:  # the initial state itself
                now = " ".join(f"{m}={s}" for m, s in engine.snapshot().states.items())
                assert line.states.endswith(") " + now)
                continue
            while engine.tick < line.tick - 1:
                engine.step()
            snap = engine.step(line.inputs).snapshot
            last = i == len(lines) - 1
            if last and snap.fired != line.fired:
                assert snap.fired[: len(line.fired)] == line.fired
                continue
            assert snap.fired == line.fired, (f.kind, f.message, lines)
            if last and f.kind == "step_error":
                continue  # printed at the state the failing step left, not after the tick
            now = " ".join(f"{m}={s}" for m, s in snap.states.items())
            assert now == line.states, (f.kind, f.message, lines)


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.yaml")), ids=lambda p: p.stem)
def test_every_shipped_example_searches_as_on_the_engine(
    path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    network = example(path)
    for after in (0, 3, 20):  # switched over to the compiled tick mid-search
        assert_same_search(network, after)
    assert_same_search(network, 10**9, 2)  # after two states
    assert_same_search(network)
    report = check(network, "engine")
    assert findings(report) == findings(reference_check(network, monkeypatch))
    assert (report.ok, report.states, report.exhaustive) == (
        reference_check(network, monkeypatch).ok,
        reference_check(network, monkeypatch).states,
        True,
    )
    assert_replays(network, report)


def test_the_mutants_fail_with_the_same_shortest_counterexamples() -> None:
    for name, kind in (
        ("crossing_mutant_skip_wait", "invariant"),
        ("biped_case1_mutant_skip_wait", "invariant"),
        ("biped_case2_mutant_deadlock", "deadlock"),
    ):
        network = example(EXAMPLES / f"{name}.yaml")
        report = check(network, "engine")
        assert not report.ok
        assert any(f.kind == kind and f.counterexample for f in report.findings), name
        assert_replays(network, report)


# ---------------------------------------------------------------- random networks

GUARDS = (
    "x + 1 > 2",
    "x * 2 - 1 <= 1",
    "x - 1 - 1 < 0",
    "x / 2 < 0.5",
    "-x >= 1",
    "x in {0, 2}",
    "x not in {1}",
    "not (x == 1)",
    "x == 1 or x == 2 or x == -1",
    "x > -2 and x < 2 and y < 1.5",
    "y * 2 > x",
    "d > 2",
    "not d > 4",
)
WRITES = (
    "x := x + 1",
    "x := x * 2 - 1",
    "x := -x",
    "x := x - 1",
    "y := 1 / x",
    "y := x / 2 + 0.25",
    "x := 0",
)
OTHER = ("", " on go", " on finished(mv)", " on fault(knee)", " after 1s", " after 2s")
ACTIONS = ("", ": motion.play(mv)", ": v?2", ": v?x", ": motion.stop()")


@st.composite
def rich_networks(draw: st.DrawFn) -> str:
    """Two machines; m0 has ``x: int -2..2`` and a float ``y``, guards and assignments drawn
    from :data:`GUARDS` and :data:`WRITES`, triggers from client events (``v`` with a value,
    matched against a constant or received), motions, faults, timers and a sensor ``d``;
    m1 synchronises with m0 on a channel and has its own triggers; every property kind."""
    lines = ["inputs:", '  client: [go, {v: "int 0..3"}]', '  sensors: {d: "int 0..5"}']
    if draw(st.booleans()):
        lines.append(f"ends_within: {{mv: {draw(st.integers(1, 3))} ticks}}")
    lines += ["machines:", "  m0:", "    states: [S0, S1, S2]"]
    lines += ['    vars: {x: "int -2..2", y: float}', "    transitions:"]
    states = ("S0", "S1", "S2")
    for _ in range(draw(st.integers(2, 6))):
        a, b = draw(st.sampled_from(states)), draw(st.sampled_from(states))
        trigger = draw(st.sampled_from(OTHER))
        if draw(st.booleans()):
            trigger += f" when {draw(st.sampled_from(GUARDS))}"
        action = draw(st.sampled_from(ACTIONS))
        if "v?" in action and trigger.startswith(" on"):
            action = ""
        if draw(st.booleans()):
            write = draw(st.sampled_from(WRITES))
            action = f"{action}, {write}" if action else f": {write}"
        lines.append(f'      - "{a} -> {b}{trigger}{action}"')
    lines.append(f'      - "{draw(st.sampled_from(states))} -> S1: c!go"')
    lines += ["  m1:", "    states: [S0, S1]", "    transitions:"]
    for _ in range(draw(st.integers(1, 3))):
        a, b = draw(st.sampled_from(states[:2])), draw(st.sampled_from(states[:2]))
        trigger = draw(st.sampled_from(("", " on go", " after 1s", " when d > 2")))
        lines.append(f'      - "{a} -> {b}{trigger}"')
    lines.append(f'      - "{draw(st.sampled_from(states[:2]))} -> S0: c?go"')
    a, b = draw(st.sampled_from(states)), draw(st.sampled_from(states[:2]))
    lines += [
        f'never: "m0 == {a} and m1 == {b} and m0.x == {draw(st.integers(-2, 2))}"',
        f'possibly: ["m1 == {b} and m0 == S1", "d > 3 and m0 == {a}"]',  # d: a sensor
        f'always_can_reach: ["m0 == {a}", "m1 == S1 or m0.x > 0"]',
        "whenever:",
        f'  - "m0 == {a} then m1 == {b} within {draw(st.integers(0, 3))} ticks"',
    ]
    return "\n".join(lines) + "\n"


def load(text: str) -> Network | None:
    try:
        return load_network_text(text, "r.yaml", rate_hz=1.0)
    except ConfigError:
        return None  # a combination the loader refuses (a rendezvous it cannot compose)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rich_networks(), st.integers(0, 12))
def test_random_networks_search_as_on_the_engine(text: str, after: int) -> None:
    network = load(text)
    assume(network is not None)
    assert network is not None
    assert_same_search(network, after)  # the switch-over after a drawn number of rounds
    assert_same_search(network)


def test_a_search_switches_to_the_compiled_tick_mid_search() -> None:
    """biped case 2 as the thesis wrote it runs 65 rounds over 22 states: compiled after 20,
    the rest of the search runs on the tick, and the graph, reports and rounds are the
    engine's."""
    network = example(EXAMPLES / "biped_case2_thesis.yaml")
    ex = assert_same_search(network, 20)
    assert ex.switched_at is not None
    assert 20 <= ex.switched_at < ex.rounds_run - 20
    pick = example(EXAMPLES / "pick_composite.yaml")  # 1499 states, 35 rounds
    ex = assert_same_search(pick, 10**9, 100)
    assert ex.switched_at is not None
    assert ex.switched_at < ex.rounds_run


def test_a_one_off_check_of_a_small_model_does_not_compile() -> None:
    """A check that runs fewer rounds than COMPILE_AFTER_ROUNDS never compiles the tick
    (compiling costs more than the whole search); one that runs more compiles it once."""
    small = example(EXAMPLES / "biped_case2_thesis.yaml")
    report = check(small, "engine")
    assert not report.ok
    assert not tick_codegen.is_compiled(small)
    counter = load_network_text(  # 301 states, two rounds each (nothing, up)
        "inputs: {client: [up]}\nmachines:\n  m:\n    states: [A]\n"
        '    vars: {n: "int 0..300"}\n'
        '    transitions: ["A -> A on up when n < 300: n := n + 1"]\n',
        "counter.yaml",
    )
    ex = EngineExplorer(counter)
    g = explore(ex, 20_000)
    assert g.exhaustive
    assert ex.rounds_run > explore_module.COMPILE_AFTER_ROUNDS
    assert ex.switched_at is not None
    assert tick_codegen.is_compiled(counter)
    assert_same_search(counter, explore_module.COMPILE_AFTER_ROUNDS)


@settings(
    max_examples=15,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(text=rich_networks())
def test_random_networks_check_as_on_the_engine(text: str, monkeypatch: pytest.MonkeyPatch) -> None:
    network = load(text)
    assume(network is not None)
    assert network is not None
    compiled_tick(network)  # the check's search then runs on it from the start
    assert EngineExplorer(network).tick is not None
    for mode in ("engine", "both"):
        report = check(network, mode)
        assert findings(report) == findings(reference_check(network, monkeypatch, mode))
        assert_replays(network, report)


FEATURES = """\
inputs:
  client: [go, {v: "int 0..3"}]
  sensors: {d: "int 0..5"}
machines:
  m0:
    states: [S0, S1, S2]
    vars: {x: "int -2..2", y: float}
    transitions:
      - "S0 -> S1 when x / 2 < 0.5 and x * 2 - 1 <= 1: x := x + 1"
      - "S1 -> S2 when x in {0, 2} or -x >= 1: y := 1 / x"
      - "S2 -> S0 when x not in {1}: v?2, x := x - 1"
      - "S1 -> S0 on go: motion.play(mv)"
      - "S0 -> S2 on finished(mv) when d > 2: c!go"
  m1:
    states: [A, B]
    transitions: ["A -> B: c?go", "B -> A after 2s"]
never: "m0 == S2 and m1 == B and m0.x == 2"
possibly: "d > 3 and m0 == S1"
always_can_reach: "m0 == S0"
"""


def test_a_network_of_every_construct_searches_as_on_the_engine(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    network = load_network_text(FEATURES, "features.yaml", rate_hz=1.0)
    tick = compiled_tick(network)
    assert tick is not None
    for piece in (" / ", " * ", " in _k", "not in", "raise _Bad", "val == 2", "(-s", "c[0] >="):
        assert piece in tick.source.split("def advance")[0], piece  # inline, checked, timed
    ex = assert_same_search(network)
    assert any(k[0] == "step_error" for k in ex.troubles)  # 1 / 0 and x leaving -2..2
    report = check(network, "engine")
    assert findings(report) == findings(reference_check(network, monkeypatch))
    assert_replays(network, report)


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rich_networks())
def test_the_memory_kept_as_a_list_searches_as_on_the_engine(text: str) -> None:
    """Beyond MAX_LOCAL_SLOTS slots the round keeps the memory as a list (only the machine
    states as locals): the same search, on random networks, every construct and every
    shipped example."""
    saved = tick_codegen.MAX_LOCAL_SLOTS
    tick_codegen.MAX_LOCAL_SLOTS = 0
    try:
        for network in (
            load(text),
            load_network_text(FEATURES, "features.yaml", rate_hz=1.0),
            *(example(p) for p in sorted(EXAMPLES.glob("*.yaml"))),
        ):
            if network is None:
                continue
            tick = compiled_tick(network)
            assert tick is not None
            assert "m = list(mem)" in tick.source
            assert_same_search(network)
    finally:
        tick_codegen.MAX_LOCAL_SLOTS = saved


# ---------------------------------------------------------------- expressions inline


def memories(network: Network, rng: random.Random, n: int) -> Iterator[list[Value]]:
    """Random memories of the network's slot types (ints somewhat beyond their ranges)."""
    choices: list[Sequence[Value] | None] = [m.states for m in network.machines]
    for v in network.variables:
        t = v.type
        if isinstance(t, IntType):
            lo, hi = (t.lo if t.lo is not None else -5), (t.hi if t.hi is not None else 5)
            choices.append(range(lo - 1, hi + 2))
        elif isinstance(t, BoolType):
            choices.append((False, True))
        elif isinstance(t, EnumType):
            choices.append(t.values)
        else:
            assert isinstance(t, FloatType)
            choices.append(None)  # a float: a few fixed values or a uniform one
    for _ in range(n):
        yield [
            rng.choice(c) if c is not None else rng.choice([0.0, -1.5, 0.25, rng.uniform(-3, 3)])
            for c in choices
        ]


def expressions(network: Network) -> Iterator[Callable[[Sequence[Value]], Value]]:
    for s in network.steps:
        yield from s.guards
        yield from (w.fn for w in s.writes)
        yield from (f for _, op in s.commands for f in op.args)
    yield from (p.fn for p in (*network.invariants, *network.reach, *network.possibly))


def outcome(fn: Callable[[Sequence[Value]], Value], mem: Sequence[Value]) -> tuple[str, Any]:
    try:
        return "value", fn(mem)
    except Exception as exc:  # the kind of failure is what is compared
        return "raises", type(exc)


@settings(max_examples=20, deadline=None)
@given(rich_networks(), st.integers(0, 2**16))
def test_every_inline_expression_computes_what_its_closure_does(text: str, seed: int) -> None:
    network = load(text)
    assume(network is not None)
    assert network is not None
    rng = random.Random(seed)
    fns = list(expressions(network))
    names = _Names()
    inline = [eval(f"lambda m: {_call(f, names)}", names.namespace) for f in fns]
    assert any(code_of(f) is not None for f in fns)
    for mem in memories(network, rng, 20):
        for f, g in zip(fns, inline, strict=True):
            want, got = outcome(f, mem), outcome(g, mem)
            assert got == want
            if want[0] == "value":
                assert type(got[1]) is type(want[1])


def test_a_deep_expression_is_inlined_only_up_to_its_node_budget() -> None:
    terms = " or ".join(f"x == {i}" for i in range(400))
    network = load_network_text(
        'machines:\n  m:\n    states: [A, B]\n    vars: {x: "int 0..3"}\n'
        f'    transitions: ["A -> B when {terms}", "B -> A: x := x + 1"]\n',
        "deep.yaml",
    )
    tick = compiled_tick(network)
    assert tick is not None
    assert "(m) or " not in tick.source.split("def advance")[0][:100]
    assert "_k" in tick.source  # beyond the budget, the closures are called
    assert_same_search(network)


def test_a_network_beyond_the_compiled_size_is_searched_on_the_engine(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    network = example(EXAMPLES / "biped_case2.yaml")
    monkeypatch.setattr(tick_codegen, "MAX_COMPILED_STEPS", len(network.steps) - 1)
    tick_codegen._COMPILED.pop(network, None)
    ex, g = search(network, True)
    assert ex.tick is None
    ref, h = search(network, False)
    assert (g.keys, g.succ, ex.rounds_run) == (h.keys, h.succ, ref.rounds_run)


def test_the_tick_is_compiled_once_per_network() -> None:
    network = example(EXAMPLES / "crossing.yaml")
    assert compiled_tick(network) is compiled_tick(network)
    assert EngineExplorer(network).tick is compiled_tick(network)
