"""Parameters (``params:``) and assumptions (``assume:``): values in guards, timers, ranges and
assignments, overrides, and the thesis' crossing constraint checked at load."""

from __future__ import annotations

import math
import re
import textwrap
from importlib import resources
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from motiond.controllers.config_source import ConfigError, load_yaml_text
from motiond.controllers.esm import (
    ClientEvent,
    Engine,
    Network,
    SensorSample,
    check,
    load_network_text,
)
from motiond.controllers.esm.params import time_power
from motiond.controllers.esm.syntax import parse_expression

EXAMPLES = Path(str(resources.files("motiond.controllers.esm") / "examples"))
CROSSING = (EXAMPLES / "crossing.yaml").read_text(encoding="utf-8")


def crossing(**params: str) -> Network:
    return load_network_text(CROSSING, "crossing.yaml", params=params or None)


def net(text: str, **params: object) -> Network:
    return load_network_text(textwrap.dedent(text), "p.yaml", params=params or None)


def controller_changes(network: Network, ticks: int) -> list[int]:
    engine = Engine(network)
    out: list[int] = []
    for _ in range(ticks):
        r = engine.step()
        for sid in r.fired:
            if network.steps[sid].members[0].machine_name == "controller":
                out.append(r.tick)
    return out


def schedule(yellow: float, green: float, rate: float, n: int) -> list[int]:
    """The controller's closed-form schedule: yellow, green, yellow, green, … each
    ceil(d·rate) ticks after the previous change."""
    ticks, t, out = [math.ceil(yellow * rate), math.ceil(green * rate)], 0, []
    for k in range(n):
        t += ticks[k % 2]
        out.append(t)
    return out


def test_the_crossing_timing_is_its_parameters() -> None:
    network = crossing()
    assert {k: (p.value, p.duration) for k, p in network.params.items()} == {
        "yellow": (1.0, True),
        "green": (3.0, True),
    }
    assert network.assumptions[0][0] == "yellow < green"
    assert controller_changes(network, 400)[:6] == schedule(1.0, 3.0, 20.0, 6)


@settings(max_examples=15, deadline=None)
@given(yellow=st.integers(min_value=1, max_value=40), extra=st.integers(min_value=1, max_value=40))
def test_an_override_sets_the_timers_and_the_crossing_still_verifies(
    yellow: int, extra: int
) -> None:
    y, g = yellow / 10, (yellow + extra) / 10  # yellow < green, as the thesis assumes
    network = crossing(yellow=f"{y} s", green=f"{g * 1000:g} ms")
    assert network.params["green"].value == pytest.approx(g)
    assert controller_changes(network, 600)[:5] == schedule(y, g, 20.0, 5)
    report = check(network, "engine")
    assert report.ok, report.render()


def test_a_mutant_override_breaking_the_thesis_constraint_is_refused() -> None:
    rig = load_yaml_text(
        "behaviour:\n  file: crossing.yaml\n  params:\n    yellow: 4 s\n", "rig.yaml"
    )
    with pytest.raises(ConfigError, match="assumption 'yellow < green' does not hold") as info:
        load_network_text(CROSSING, "crossing.yaml", params=rig.sub(("behaviour", "params")))
    err = info.value
    lines = CROSSING.splitlines()
    assume_line = next(i for i, x in enumerate(lines, 1) if x.startswith('    - "yellow < green"'))
    assert (err.file, err.line) == ("crossing.yaml", assume_line)
    assert "assumption 'yellow < green' does not hold" in err.problem
    assert "yellow = 4 s (rig.yaml:4, overriding crossing.yaml:" in err.problem
    assert "green = 3 s (crossing.yaml:" in err.problem
    # equal is not shorter either
    with pytest.raises(ConfigError, match="does not hold"):
        crossing(yellow="3 s")


def test_params_in_ranges_guards_assignments_and_properties() -> None:
    text = """
        params: {top: 5, step: 2, start: 1}
        machines:
          counter:
            states: [Up, Done]
            vars: {n: {type: "int 0..top", initial: start}}
            transitions:
              - "Up -> Up when n + step <= top: n := n + step"
              - "Up -> Done when n + step > top"
            final: [Done]
        never: ["counter.n > top"]
        """
    network = net(text)
    var = network.variables[0]
    assert (var.type.lo, var.type.hi, var.initial) == (0, 5, 1)  # type: ignore[union-attr]
    report = check(network, "any")
    assert report.ok, report.render()
    # 1, 3, 5 in Up and 5 in Done: one state per value the closed form visits
    assert report.states == 4
    bigger = net(text, top=11)
    assert check(bigger, "any").states == len(range(1, 12, 2)) + 1


def test_an_override_must_name_a_declared_parameter_of_the_same_kind() -> None:
    with pytest.raises(ConfigError, match=r"no parameter 'gren'.*did you mean 'green'"):
        crossing(gren="5 s")
    with pytest.raises(ConfigError, match=r"declared as a duration.*the override 5 is an integer"):
        load_network_text(CROSSING, "crossing.yaml", params={"green": 5})
    with pytest.raises(ConfigError, match=r"declared as an integer.*is a number"):
        net("params: {n: 3}\nmachines: {m: {states: [A]}}\n", n=2.5)


def test_timers_over_parameters_are_checked_for_their_units() -> None:
    params = "rate: 10 Hz\nparams: {d: 2 s, k: 3}\n"
    ok = net(params + "machines: {m: {states: [A, B], transitions: ['A -> B after(k * d)', "
             "'B -> A after(d / 2)']}}\n")  # fmt: skip
    assert [t.timer_ticks for t in ok.transitions] == [60, 10]
    with pytest.raises(ConfigError, match=r"'\+' adds a duration and a plain number"):
        net(params + "machines: {m: {states: [A], transitions: ['A -> A after(d + 1)']}}\n")
    with pytest.raises(ConfigError, match="is not a duration"):
        net(params + "machines: {m: {states: [A], transitions: ['A -> A after k']}}\n")
    with pytest.raises(ConfigError, match="reads only parameters; 'x' is none"):
        net(params + "machines: {m: {states: [A], transitions: ['A -> A after(x)']}}\n")


def test_time_power_is_dimensional_analysis() -> None:
    doc = load_network_text("params: {d: 1 s, n: 2}\nmachines: {m: {states: [A]}}\n")
    p = doc.params
    assert time_power(parse_expression("d"), p) == 1
    assert time_power(parse_expression("n * d + d"), p) == 1
    assert time_power(parse_expression("d / d"), p) == 0
    assert time_power(parse_expression("n / d"), p) == -1


def test_a_parameter_may_not_share_a_name_with_a_state_or_symbol() -> None:
    with pytest.raises(ConfigError, match=r"param 'S' .* is also a state of leg"):
        net("params: {S: 1}\nmachines: {leg: {states: [S, T]}}\n")
    with pytest.raises(ConfigError, match=r"param 'lift' .* is also a symbol"):
        net("params: {lift: 1}\nmachines: {a: {states: [A], vars: {mode: [lift, drop]}}}\n")
    # a parameter in a message is its value: sent and matched as the number
    network = net(
        "params: {lift: 7}\nmachines:\n  a: {states: [A, B], transitions: ['A -> B: c!lift']}\n"
        "  b: {states: [C, D], transitions: ['C -> D: c?7']}\n"
    )
    assert Engine(network).step().snapshot.states == {"a": "B", "b": "D"}


def test_an_assumption_reads_only_parameters_and_must_be_a_condition() -> None:
    base = "params: {a: 1, b: 2}\nmachines: {m: {states: [S]}}\nassume: "
    with pytest.raises(ConfigError, match=r"p.yaml:3: assume\[0\].*'m' is none"):
        net(base + "['m == S']\n")
    with pytest.raises(ConfigError, match="an assumption is bool"):
        net(base + "['a + b']\n")
    with pytest.raises(ConfigError, match=r"assume\[1\]: assumption 'b < a' does not hold: "
                       r"b = 2 \(p.yaml:1\); a = 1 \(p.yaml:1\)"):  # fmt: skip
        net(base + "['a < b', 'b < a']\n")


GUARDED = """
rate: 10 Hz
params: {near: NEAR, far: FAR, settle: SETTLE s, laps: LAPS}
assume: ["near < far"]
inputs: {sensors: {d: "int 0..100"}, client: [go]}
machines:
  m:
    states: [Idle, Close, Away, Done]
    vars: {k: {type: "int 0..laps", initial: 0}}
    transitions:
      - "Idle -> Close on go when d < near"
      - "Idle -> Away on go when d >= far"
      - "Close -> Idle after(settle) when k < laps: k := k + 1"
      - "Away -> Idle after(2 * settle)"
      - "Close -> Done when k == laps"
    final: [Done]
never: ["m == Close and d >= far"]
"""


@settings(max_examples=15, deadline=None)
@given(
    near=st.integers(min_value=1, max_value=50),
    gap=st.integers(min_value=1, max_value=40),
    settle=st.sampled_from(["0.1", "0.25", "1", "1.5"]),
    laps=st.integers(min_value=1, max_value=4),
    samples=st.lists(st.tuples(st.integers(0, 100), st.booleans()), max_size=40),
)
def test_a_parameter_is_its_value(
    near: int, gap: int, settle: str, laps: int, samples: list[tuple[int, bool]]
) -> None:
    # oracle: the same behaviour with the values written in place of the names
    far = near + gap
    with_params = (
        GUARDED.replace("NEAR", str(near)).replace("FAR", str(far))
        .replace("SETTLE", settle).replace("LAPS", str(laps))
    )  # fmt: skip
    literal = with_params.split("params:")[0] + with_params.split("\n", 3)[3].replace(
        'assume: ["near < far"]\n', ""
    )
    for name, value in (("near", near), ("far", far), ("laps", laps)):
        literal = re.sub(rf"\b{name}\b", str(value), literal)
    literal = literal.replace("after(settle)", f"after {settle}s").replace(
        "after(2 * settle)", f"after {2 * float(settle)}s"
    )
    a, b = load_network_text(with_params, "p.yaml"), load_network_text(literal, "l.yaml")
    assert check(a, "engine").states == check(b, "engine").states
    ea, eb = Engine(a), Engine(b)
    for d, go in samples + [(0, False)] * 40:
        inputs = [SensorSample("d", d)] + ([ClientEvent("go")] if go else [])
        ra, rb = ea.step(inputs), eb.step(inputs)
        assert (ra.snapshot.memory, ra.fired) == (rb.snapshot.memory, rb.fired)
