"""``whenever:`` (bounded response, leads-to) and ``possibly:`` (issue 18, point 2).

Oracles: the crossing's closed form (a light is red for yellow + green = 4 s = 80 ticks at
20 Hz) measured on the engine's own trace; a mutant's counterexample replayed through the
engine and through ``motiond trace``; and, on small random networks, a brute force written
here — the engine's tick graph built by running the engine on every input sequence, and the
properties decided by enumerating the paths of the bound's length (``within``/``exactly``) or
of the number of states (leads-to: a path that long avoiding B repeats a state).
"""

from __future__ import annotations

import json
import re
import textwrap
from collections.abc import Callable
from functools import cache
from importlib import resources
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from motiond.controllers.config_source import ConfigError
from motiond.controllers.esm import (
    ClientEvent,
    Engine,
    Input,
    MotionFinished,
    Network,
    load_network_text,
)
from motiond.controllers.esm.checker import check
from motiond.controllers.esm.report import CheckReport, Finding
from motiond.daemon import cli

EXAMPLES = Path(str(resources.files("motiond.controllers.esm") / "examples"))


def shipped(name: str) -> str:
    """A shipped example without its own ``whenever:`` (the tests append theirs)."""
    return (EXAMPLES / f"{name}.yaml").read_text(encoding="utf-8").split("  whenever:")[0]


CROSSING = shipped("crossing")
BIPED2 = shipped("biped_case2")

RED = "light1 == R then light1 == G"
LINE = CROSSING.count("\n") + 1  # the line of a property appended to the crossing


def with_props(text: str, props: str, rate_hz: float | None = None) -> Network:
    """``text`` (a shipped example) with extra top-level behaviour keys appended."""
    return load_network_text(
        text + textwrap.indent(textwrap.dedent(props), "  "), "t.yaml", rate_hz
    )


def responses(report: CheckReport) -> dict[str, Finding]:
    return {f.subject: f for f in report.findings if f.kind == "response"}


def red_spells(network: Network, ticks: int) -> list[int]:
    """How many ticks light 1 stays red, each time, on the engine's own trace."""
    engine = Engine(network)
    spells, since = [], None
    for _ in range(ticks):
        state = engine.step().snapshot.states["light1"]
        if state == "R" and since is None:
            since = engine.tick
        elif state != "R" and since is not None:
            spells.append(engine.tick - since)
            since = None
    return spells


@pytest.mark.parametrize(("name", "count"), [("crossing", 3), ("biped_case2", 1)])
def test_the_shipped_examples_timed_properties_hold(name: str, count: int) -> None:
    path = EXAMPLES / f"{name}.yaml"
    network = load_network_text(path.read_text(encoding="utf-8"), str(path))
    assert len(network.responses) == count
    report = check(network, "both")
    assert report.ok, report.render()
    assert not responses(report)


def test_the_crossing_keeps_red_for_yellow_plus_green() -> None:
    network = with_props(
        CROSSING,
        f"""
        whenever:
          - "{RED} within green + yellow"
          - "{RED} exactly green + yellow"
          - "{RED} exactly 80 ticks"
          - "{RED}"
          - "light1 == R then light1 == G within 79 ticks"
          - "light1 == R then light1 == G exactly 81 ticks"
        """,
    )
    spells = red_spells(network, 1000)
    assert len(spells) >= 5
    assert set(spells) == {80}  # closed form: (1 s + 3 s) x 20 Hz
    report = check(network, "engine")
    failed = responses(report)
    assert set(failed) == {
        "light1 == R then light1 == G within 79 ticks",
        "light1 == R then light1 == G exactly 81 ticks",
    }
    early = failed["light1 == R then light1 == G exactly 81 ticks"]
    assert "holds already at tick 100" in early.message
    late = failed["light1 == R then light1 == G within 79 ticks"]
    assert "does not hold by tick 99" in late.message
    assert [line.tick for line in late.counterexample] == [20, 80, 100]


def test_a_mutant_with_a_long_red_fails_with_the_shortest_counterexample_replayed() -> None:
    mutant = CROSSING.replace(
        '"L3 -> L4 after(yellow): n2!yr, n1!rg"', '"L3 -> L4 after(green): n2!yr, n1!rg"'
    )
    assert mutant != CROSSING
    network = with_props(mutant, f'whenever: ["{RED} within green + yellow"]\n')
    assert set(red_spells(network, 1000)) == {120}  # green + green
    report = check(network, "both")
    assert not report.ok
    finding = responses(report)[f"{RED} within green + yellow"]
    assert finding.where == f"t.yaml:{LINE}"
    assert "within green + yellow (80 ticks) fails" in finding.message
    assert "light1 == R became true at tick 20" in finding.message
    # shortest: the tick light 1 turns red, the next change (tick 80) and the first tick past
    # the bound (tick 140: the red has lasted 120 > 80 ticks)
    cex = finding.counterexample
    assert [line.tick for line in cex] == [20, 80, 140]
    engine = Engine(network)
    for line in cex:
        assert line.tick is not None
        while engine.tick < line.tick - 1:
            engine.step()
        states = engine.step(line.inputs).snapshot.states
        assert " ".join(f"{k}={v}" for k, v in states.items()) == line.states
    assert states["light1"] == "G"  # green only after the bound


def test_the_mutants_counterexample_replays_through_motiond_trace(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mutant = CROSSING.replace(
        '"L3 -> L4 after(yellow): n2!yr, n1!rg"', '"L3 -> L4 after(green): n2!yr, n1!rg"'
    )
    behaviour = tmp_path / "mutant.yaml"
    behaviour.write_text(mutant + f'  whenever: ["{RED} within green + yellow"]\n')
    code = cli.main(["check", str(behaviour), "--mode", "engine"])
    out = capsys.readouterr().out
    assert code == 1
    assert "shortest counterexample (3 steps)" in out
    inputs = tmp_path / "in.yaml"
    inputs.write_text("ticks: 140\ninputs: []\n")  # the crossing takes no input
    assert cli.main(["trace", str(behaviour), "--inputs", str(inputs), "--format", "json"]) == 0
    ticks = {t["tick"]: t["states"] for t in map(json.loads, capsys.readouterr().out.splitlines())}
    assert ticks[20]["light1"] == "R"
    assert ticks[80]["light1"] == "R"
    assert ticks[140]["light1"] == "G"
    assert 100 not in ticks  # a quiet tick: nothing changed at the bound, light 1 still red


def test_biped_the_gait_reacts_in_the_tick_but_a_landing_needs_the_motion_to_end() -> None:
    network = with_props(
        BIPED2,
        """
        whenever:
          - "leg_left == S and leg_right == S and trunk == M
             then leg_left == T or leg_right == T within 0 ticks"
          - "leg_right == T then leg_right == S within 2 s"
        possibly: ["leg_left == T and trunk == P"]
        """,
        rate_hz=100.0,
    )
    report = check(network, "both")
    failed = responses(report)
    assert set(failed) == {"leg_right == T then leg_right == S within 2 s"}
    finding = failed["leg_right == T then leg_right == S within 2 s"]
    assert "step_right running" in finding.message
    assert len(finding.counterexample) == 1  # walk: the right leg lifts, and may stay up
    assert finding.counterexample[0].inputs == (ClientEvent("walk"),)
    notes = [f for f in report.findings if f.kind == "possibly"]
    assert [f.severity for f in notes] == ["note"]
    assert len(notes[0].counterexample) == 3  # walk, finished(step_right), stop


def test_possibly_fails_exactly_when_never_holds() -> None:
    for cond, reachable in [("car1 == M and light1 == R", False), ("car1 == M", True)]:
        assert CROSSING.rstrip().endswith('"car2 == M and light2 == R"')  # never: is last
        crossing = CROSSING.rstrip() + f'\n    - "{cond}"\n'  # one more never:
        network = with_props(crossing, f'possibly: ["{cond}"]\n')
        report = check(network, "engine")
        kinds = {(f.kind, f.severity) for f in report.findings if f.subject == cond}
        if reachable:
            assert kinds == {("possibly", "note"), ("invariant", "error")}
        else:
            assert kinds == {("possibly", "error")}


@pytest.mark.parametrize(
    ("prop", "problem"),
    [
        ('"light1 == R within 2 s"', "each property is text 'A then B"),
        ('"light1 == R then light1 == G within 2 apples"', "neither a duration"),
        ('"light1 == R then light1 == G exactly 0.01 s"', "not a whole number"),
        ('"light1 == R then light1 == Q"', "then: in 'light1 == Q'"),
        ('"light1 == R then light1 == G within green * green"', "is not a duration"),
    ],
)
def test_a_bad_property_is_a_load_error_at_its_line(prop: str, problem: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(problem)) as err:
        with_props(CROSSING, f"whenever: [{prop}]\n")
    assert str(err.value).startswith(f"t.yaml:{LINE}:")
    assert problem in str(err.value)


def test_seconds_need_a_rate_and_the_trigger_is_a_change() -> None:
    plain = 'machines:\n  a:\n    states: [X, Y]\n    transitions: ["X -> Y"]\n    final: [Y]\n'
    with pytest.raises(ConfigError, match="has no rate"):
        load_network_text(plain + 'whenever: ["a == X then a == Y within 1 s"]\n', "t.yaml")
    # X at the start is no trigger: only becoming X is (W -> X in tick 1, X -> Y in tick 2)
    assert check(load_network_text(plain + 'whenever: ["a == X then a == X"]\n'), "engine").ok
    text = (
        "machines:\n  a:\n    states: [W, X, Y]\n    final: [Y]\n"
        '    transitions: ["W -> X", "X -> Y after 0.1 s"]\n'
    )
    for bound, ok in [
        ("within 0 ticks", False),
        ("within 1 tick", True),
        ("within 0.1 s", True),
        ("exactly 1 tick", True),
        ("exactly 0.2 s", False),
    ]:
        network = load_network_text(
            text + f'whenever: ["a == X then a == Y {bound}"]\n', rate_hz=10.0
        )
        assert check(network, "engine").ok == ok, bound


def test_the_conditions_are_read_between_ticks() -> None:
    # W -> X in tick 1, then X -> Y -> X within every tick's round: Y is never published
    text = (
        'machines:\n  a:\n    states: [W, X, Y]\n    transitions: ["W -> X", "X -> Y", "Y -> X"]\n'
    )
    network = load_network_text(text + 'whenever: ["a == X then a == Y"]\npossibly: ["a == Y"]\n')
    report = check(network, "engine")
    assert {(f.kind, f.severity) for f in report.findings} == {
        ("response", "error"),
        ("possibly", "note"),  # possibly, like never:, sees the states within a round too
    }


# ---------------------------------------------------------------- random networks, brute force

STATES = ("S0", "S1", "S2")
Prop = tuple[str, str, str, str, str, int]  # machine A, state A, machine B, state B, bound, D


@st.composite
def networks(draw: st.DrawFn) -> tuple[str, list[Prop]]:
    """2 or 3 machines of 2-3 states, transitions plain, on a client event or after 1-3 ticks
    (rate 1 Hz), one rendezvous between m0 and m1; and 4 properties over their states."""
    n = draw(st.integers(2, 3))
    clients = draw(st.integers(0, 2)) > 0
    lines = ["inputs:", "  client: [e0, e1]" if clients else "  client: []", "machines:"]
    for m in range(n):
        k = draw(st.integers(2, 3))
        lines += [f"  m{m}:", f"    states: [{', '.join(STATES[:k])}]", "    transitions:"]
        for _ in range(draw(st.integers(2, 4))):
            a, b = draw(st.sampled_from(STATES[:k])), draw(st.sampled_from(STATES[:k]))
            timers = [" after 1s", " after 2s", " after 3s"]
            events = [" on e0", " on e1"] if clients else timers
            trigger = draw(st.sampled_from(["", *events, *timers]))
            lines.append(f'      - "{a} -> {b}{trigger}"')
        if m == 0:
            lines.append(f'      - "{draw(st.sampled_from(STATES[:k]))} -> S1: c!go"')
        if m == 1:
            lines.append(f'      - "{draw(st.sampled_from(STATES[:k]))} -> S0: c?go"')
        if m == 0 and draw(st.booleans()):  # a motion: its end comes from the environment
            a, b, c = (draw(st.sampled_from(STATES[:k])) for _ in range(3))
            lines.append(f'      - "{a} -> {b}: motion.play(mv)"')
            lines.append(f'      - "{b} -> {c} on finished(mv)"')
            ticks = draw(st.integers(0, 3))  # 0: no ends_within
            if ticks:
                lines.insert(0, f"ends_within: {{mv: {ticks} ticks}}")
    props: list[Prop] = []
    for _ in range(4):
        ia, ib = draw(st.integers(0, n - 1)), draw(st.integers(0, n - 1))
        sa, sb = draw(st.sampled_from(STATES[:2])), draw(st.sampled_from(STATES[:2]))
        bound = draw(st.sampled_from(["within", "exactly", ""]))
        props.append((f"m{ia}", sa, f"m{ib}", sb, bound, draw(st.integers(0, 4))))
    lines.append("whenever:")
    for ma, sa, mb, sb, bound, d in props:
        tail = f" {bound} {d} ticks" if bound else ""
        lines.append(f'  - "{ma} == {sa} then {mb} == {sb}{tail}"')
    lines.append("possibly:")
    lines += [f'  - "{ma} == {sa} and {mb} == {sb}"' for ma, sa, mb, sb, _, _ in props]
    return "\n".join(lines) + "\n", props


class TickGraph:
    """The engine's states between ticks, found by running the engine on input sequences.

    The environment delivers at most one input per tick: nothing, a client event, or the end
    of a running motion — which a motion bounded by ``ends_within`` must get by its last tick
    (then nothing else may come), counted here from the engine's own outputs.
    """

    def __init__(self, network: Network) -> None:
        self.network = network
        clients: list[tuple[Input, ...]] = [
            (ClientEvent(e),) for e in sorted(network.client_events)
        ]
        bounds = dict(network.ends_within)
        self.states: list[dict[str, str]] = []
        self.succ: list[list[int]] = []
        index: dict[object, int] = {}
        paths: list[list[tuple[Input, ...]]] = []
        runs: list[dict[str, int]] = []  # per state: running motion -> ticks since its start

        def add(engine: Engine, path: list[tuple[Input, ...]], running: dict[str, int]) -> int:
            key = (engine._save(), tuple(sorted(running.items())))
            if key not in index:
                index[key] = len(self.states)
                self.states.append(dict(engine.snapshot().states))
                self.succ.append([])
                paths.append(path)
                runs.append(running)
            return index[key]

        add(Engine(network), [], {})
        i = 0
        while i < len(self.states):
            running = runs[i]
            due = [m for m, age in sorted(running.items()) if m in bounds and age + 1 >= bounds[m]]
            choices: list[tuple[Input, ...]]
            if due:
                choices = [(MotionFinished(due[0]),)]
            else:
                choices = [(), *clients, *((MotionFinished(m),) for m in sorted(running))]
            for inputs in choices:
                engine = Engine(network)
                for earlier in paths[i]:
                    engine.step(earlier)
                result = engine.step(inputs)
                after = {m: age + 1 for m, age in running.items()}
                for x in inputs:
                    if isinstance(x, MotionFinished):
                        after.pop(x.motion, None)
                for cmd in result.outputs:
                    if cmd.name == "motion.play":
                        after[str(cmd.args[0])] = 0
                tracked = {m: a if m in bounds else 0 for m, a in after.items()}
                self.succ[i].append(add(engine, [*paths[i], inputs], tracked))
            i += 1

    def holds(self, prop: Prop) -> bool:
        ma, sa, mb, sb, bound, d = prop
        a = [s[ma] == sa for s in self.states]
        b = [s[mb] == sb for s in self.states]
        n = len(self.states)

        @cache
        def within(v: int, k: int) -> bool:  # every path of k ticks from v meets B
            return b[v] or (k > 0 and all(within(w, k - 1) for w in self.succ[v]))

        @cache
        def exactly(v: int, k: int) -> bool:  # on every path B first holds after k ticks
            if k == 0:
                return b[v]
            return not b[v] and all(exactly(w, k - 1) for w in self.succ[v])

        @cache
        def avoid(v: int, k: int) -> bool:  # some path of k ticks from v never meets B
            return not b[v] and (k == 0 or any(avoid(w, k - 1) for w in self.succ[v]))

        ok: Callable[[int], bool]
        if bound == "within":
            ok = lambda v: within(v, d)  # noqa: E731
        elif bound == "exactly":
            ok = lambda v: exactly(v, d)  # noqa: E731
        else:
            ok = lambda v: not avoid(v, n)  # noqa: E731
        triggers = {w for v in range(n) if not a[v] for w in self.succ[v] if a[w]}
        return all(ok(v) for v in triggers)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(networks())
def test_each_property_kind_against_a_brute_force_on_random_networks(
    case: tuple[str, list[Prop]],
) -> None:
    text, props = case
    try:
        network = load_network_text(text, "r.yaml", rate_hz=1.0)
    except ConfigError:
        return  # e.g. a state nothing declares final that the composition refuses
    report = check(network, "engine")
    if not report.exhaustive:
        return
    graph = TickGraph(network)
    failed = responses(report)
    for prop in props:
        ma, sa, mb, sb, bound, d = prop
        subject = f"{ma} == {sa} then {mb} == {sb}" + (f" {bound} {d} ticks" if bound else "")
        assert (subject not in failed) == graph.holds(prop), (text, subject, report.render())
        cond = f"{ma} == {sa} and {mb} == {sb}"
        seen_at_a_tick = any(s[ma] == sa and s[mb] == sb for s in graph.states)
        possible = [f for f in report.findings if f.kind == "possibly" and f.subject == cond]
        if seen_at_a_tick:  # a tick state satisfies it: possibly holds
            assert {f.severity for f in possible} == {"note"}, text
        else:  # reached only within a round, or never
            assert possible, text


# ---------------------------------------------------------------- ends_within: bounded motions

ARM = """
inputs: {client: [go]}
machines:
  arm:
    states: [Rest, Moving]
    transitions: ["Rest -> Moving on go: motion.play(reach)", "Moving -> Rest on finished(reach)"]
"""


@pytest.mark.parametrize("n", [1, 3, 5])
def test_a_bounded_motion_makes_its_landing_provable_closed_form(n: int) -> None:
    """The motion ends at most n ticks after it starts, at any tick 1..n: "Moving then Rest
    within D" holds iff D >= n, "exactly D" only when n == D == 1."""
    for d in range(7):
        for bound, holds in (("within", d >= n), ("exactly", n == d == 1)):
            text = ARM + f"ends_within: {{reach: {n} ticks}}\n"
            text += f'whenever: ["arm == Moving then arm == Rest {bound} {d} ticks"]\n'
            report = check(load_network_text(text, "arm.yaml"), "engine")
            assert report.ok == holds, (n, d, bound, report.render())
            if not holds:
                (finding,) = responses(report).values()
                network = load_network_text(text, "arm.yaml")
                engine = Engine(network)
                for line in finding.counterexample:  # replayed: the same states
                    assert line.tick is not None
                    while engine.tick < line.tick - 1:
                        engine.step()
                    states = engine.step(line.inputs).snapshot.states
                    assert f"arm={states['arm']}" == line.states


def test_without_a_bound_the_landing_cannot_be_proved() -> None:
    text = ARM + 'whenever: ["arm == Moving then arm == Rest within 100 ticks"]\n'
    (finding,) = responses(check(load_network_text(text, "arm.yaml"), "engine")).values()
    assert "reach running" in finding.message
    assert "bound it with ends_within:" in finding.message
    assert len(finding.counterexample) == 1  # go: it moves, and may never stop


def test_biped_a_lift_is_followed_by_a_put_down_within_the_step_bound() -> None:
    props = """
    ends_within: {step_left: 1 s, step_right: 1 s}
    whenever:
      - "leg_right == T then leg_right == S within 1 s"
      - "leg_right == T then leg_right == S within 0.99 s"
    """
    report = check(with_props(BIPED2, props, rate_hz=100.0), "both")
    assert set(responses(report)) == {"leg_right == T then leg_right == S within 0.99 s"}
    finding = responses(report)["leg_right == T then leg_right == S within 0.99 s"]
    assert finding.counterexample[-1].event == "finished(step_right)"
    assert finding.counterexample[-1].tick == 101  # lifted at tick 1, down 100 ticks later


@pytest.mark.parametrize(
    ("value", "problem"),
    [
        ("{rech: 3 ticks}", "'rech' is no motion, pose or frame the behaviour starts"),
        ("{reach: 0 ticks}", "less than one tick"),
        ("{reach: 1 s}", "has no rate"),
        ("[reach]", "a mapping motion -> duration"),
    ],
)
def test_a_bad_bound_on_a_motion_is_a_load_error(value: str, problem: str) -> None:
    with pytest.raises(ConfigError, match=problem):
        load_network_text(ARM + f"ends_within: {value}\n", "arm.yaml")


def test_a_due_motion_ends_on_time_while_timers_count_elsewhere() -> None:
    """At a bounded motion's last tick its end is the one input: no idle ticks are skipped to
    the next timer (a clock here counts 5 ticks each way)."""
    clock = (
        "  clock:\n    states: [A, B]\n"
        '    transitions: ["A -> B after 0.5 s", "B -> A after 0.5 s"]\n'
    )
    text = ARM.replace("machines:\n", "machines:\n" + clock)
    text += "ends_within: {reach: 2 ticks}\n"
    text += 'whenever: ["arm == Moving then arm == Rest within 2 ticks"]\n'
    report = check(load_network_text(text, "arm.yaml", rate_hz=10.0), "engine")
    assert report.ok, report.render()
