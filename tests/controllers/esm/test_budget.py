"""The checker's budgets (states, time, memory) and its abstraction of sensor and client ranges.

Oracles: the same network checked with the abstraction switched off (every value enumerated,
on a range small enough for that) gives the same verdicts; an injected clock counts how often
the budget is looked at; the issue's cases (a sensor ``int 0..100000``, a ten-finger hand) end
within their budget.
"""

from __future__ import annotations

import dataclasses
import textwrap
import tracemalloc

import pytest

from motiond.controllers.config_source import ConfigError
from motiond.controllers.esm import Network, load_network_text
from motiond.controllers.esm.checker import DEFAULT_SECONDS, check
from motiond.controllers.esm.explore import MAX_ENUMERATED_VALUES, MAX_ORDER_CHOICES
from motiond.controllers.esm.report import CheckReport


def net(text: str) -> Network:
    return load_network_text(textwrap.dedent(text), "t.yaml")


def verdicts(report: CheckReport) -> set[tuple[str, str, str]]:
    return {(f.severity, f.kind, f.subject) for f in report.findings}


def bumper(hi: int, guard: str = "d < 20", never: str = "m == B and d > 30") -> str:
    return f"""
    inputs:
      sensors: {{d: "int 0..{hi}"}}
    machines:
      m:
        states: [A, B]
        transitions:
          - "A -> B when {guard}"
          - "B -> A when d >= 25"
    never: "{never}"
    """


def enumerated(network: Network) -> Network:
    """The network without the abstraction: the checker enumerates every value."""
    return dataclasses.replace(network, abstract_values={})


@pytest.mark.parametrize("never", ["m == B and d > 30", "m == B and d > 22", "m == A and d < 3"])
@pytest.mark.parametrize("mode", ["any", "engine", "both"])
def test_the_abstraction_keeps_the_verdicts_of_full_enumeration(never: str, mode: str) -> None:
    network = net(bumper(60, never=never))
    assert network.abstract_values  # d is only compared with constants
    abstract = check(network, mode)
    full = check(enumerated(network), mode)
    assert abstract.exhaustive
    assert full.exhaustive
    assert verdicts(abstract) == verdicts(full)
    assert abstract.ok == full.ok
    assert abstract.states < full.states


def test_a_counterexample_uses_a_real_sensor_value() -> None:
    report = check(net(bumper(100_000, never="m == B and d > 22")), "any")
    (bad,) = [f for f in report.errors if f.kind == "invariant"]
    last = bad.counterexample[-1].event
    assert last.startswith("sensor d = ")
    value = int(last.split("= ")[1])
    assert 22 < value < 25  # B is left at d >= 25: only 23 or 24 can break it


def test_a_sensor_of_100000_values_compared_with_constants_is_checked_at_once() -> None:
    network = net(bumper(100_000))
    tracemalloc.start()
    report = check(network, "both")
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert report.ok, report.render()
    assert report.exhaustive
    # d's intervals: 0, 19|20|21, 24|25|26, 29|30|31, 100000 — states (m, d) on those only
    assert network.abstract_values[network.sensors[0].slot] == (
        0, 19, 20, 21, 24, 25, 26, 29, 30, 31, 100_000,
    )  # fmt: skip
    assert report.detail["any"] <= 2 * 11
    assert peak < 20 * 2**20


def test_a_sensor_read_by_arithmetic_is_not_abstracted_and_a_huge_one_is_not_verified() -> None:
    network = net(bumper(100_000, guard="d + 1 < 20"))
    assert network.sensors[0].slot not in network.abstract_values
    report = check(network, "any")
    assert not report.exhaustive
    assert not report.ok
    assert "sensor d (int 0..100000) has 100001 values" in report.stopped
    assert report.detail["any"] <= MAX_ENUMERATED_VALUES + 1  # stopped at the first state
    assert "not exhaustively verified within sensor d" in report.render()
    # a small range read by arithmetic is still enumerated in full
    assert check(net(bumper(50, guard="d + 1 < 20")), "any").exhaustive


def test_a_client_value_is_abstracted_through_the_variable_it_is_received_into() -> None:
    text = """
    inputs:
      client: [{speed: "int 0..%d"}]
    machines:
      m:
        states: [Slow, Fast]
        vars: {v: "int 0..%d"}
        transitions:
          - "Slow -> Slow: speed?v"
          - "Fast -> Fast: speed?v"
          - "Slow -> Fast when v > 50"
          - "Fast -> Slow when v <= 50"
    never: "m == Fast and m.v < %d"
    """
    for low, fails in ((40, True), (0, False)):  # Fast, then speed 45 arrives: v < 40? no
        big = net(text % (1_000_000, 1_000_000, low))
        assert big.abstract_values
        small = net(text % (80, 80, low))
        for mode in ("any", "engine", "both"):
            report = check(big, mode)
            assert report.exhaustive
            assert report.states < 100
            full = check(enumerated(small), mode)
            assert verdicts(report) == verdicts(full) == verdicts(check(small, mode))
            assert report.ok == full.ok == (not fails), report.render()


FINGERS = "\n".join(
    ["machines:"]
    + [
        f"  f{i}:\n    states: [Open, Closing, Closed, Opening]\n    transitions:\n"
        "      - Open -> Closing\n      - Closing -> Closed\n"
        "      - Closed -> Opening\n      - Opening -> Open"
        for i in range(10)
    ]
)


class CountingClock:
    """A clock that advances ``step`` seconds at every call (and counts the calls)."""

    def __init__(self, step: float, after: int = 0) -> None:
        self.calls = 0
        self.step = step
        self.after = after  # calls before time starts to pass

    def __call__(self) -> float:
        self.calls += 1
        return 0.0 if self.calls <= self.after else (self.calls - self.after) * self.step


def test_a_ten_finger_hand_is_refused_within_its_time_budget() -> None:
    clock = CountingClock(0.001)  # one millisecond per look at the clock
    # ten interchangeable fingers are 286 orbits under symmetry; the full search is the hostile case
    report = check(net(FINGERS), "both", clock=clock, max_seconds=2.0, symmetry=False)
    assert not report.exhaustive
    assert report.stopped == "its time budget of 2 s"
    # looked at before every expansion: about 2000 expansions, then it stopped
    assert report.detail["any"] <= 2000 * 40 + 1
    assert clock.calls <= 2002
    assert "not exhaustively verified within its time budget of 2 s" in report.render()
    assert "max_seconds" in report.render()


def test_the_time_budget_holds_in_the_passes_after_the_search() -> None:
    network = net("\n".join(FINGERS.splitlines()[: 1 + 5 * 7]))  # five fingers: 4^5 states
    exhaustive = check(network, "any", symmetry=False)
    assert exhaustive.ok
    assert exhaustive.states == 4**5
    # the search looks at the clock 4^5 + 1 times; the time is up only in the passes
    clock = CountingClock(1000.0, after=4**5 + 1)
    report = check(network, "any", clock=clock, max_seconds=10.0, symmetry=False)
    assert report.states == 4**5  # the whole graph was built ...
    assert not report.exhaustive  # ... but "can this machine move again" was not finished
    assert report.stopped == "its time budget of 10 s"


def test_the_memory_budget_stops_the_search() -> None:
    report = check(net(FINGERS), "any", max_memory=1.0, symmetry=False)  # 1 MB (estimated)
    assert not report.exhaustive
    assert report.stopped == "its memory budget of 1 MB (estimated)"
    assert 100 < report.states < 10_000


def test_budgets_come_from_the_behaviour_and_are_checked() -> None:
    network = net(FINGERS + "\ncheck: {max_states: 900000, max_seconds: 3 s, max_memory: 50}\n")
    assert network.budget_states == 900_000
    assert network.budget_seconds == 3.0
    assert network.budget_memory == 50e6
    report = check(network, "any", clock=CountingClock(0.001), symmetry=False)
    assert report.stopped == "its time budget of 3 s"
    full = check(network, "any", symmetry=False)
    assert full.stopped == "its memory budget of 50 MB (estimated)"
    assert check(network, "any", 5000, symmetry=False).stopped == "its budget of 5000 states"
    for bad, where in (
        ("max_seconds: 0", "max_seconds"),
        ("max_seconds: 1 h", "max_seconds"),
        ("max_memory: lots", "max_memory"),
        ("max_memory: 0.1", "max_memory"),
        ("max_states: 0", "max_states"),
        ("max_minutes: 3", "check"),
    ):
        with pytest.raises(ConfigError, match=where) as info:
            net(FINGERS + "\ncheck: {" + bad + "}\n")
        assert where in str(info.value)
        assert info.value.line > 0


def test_the_default_time_budget_applies_when_a_clock_is_given() -> None:
    report = check(net(FINGERS), "any", clock=CountingClock(1.0), symmetry=False)
    assert report.stopped == f"its time budget of {DEFAULT_SECONDS:g} s"


def test_the_budget_holds_within_one_expansion_of_thousands_of_successors() -> None:
    """200 independent machines: the initial state alone has 200 successors, each a copy of
    the memory; time is looked at every 64 of them, not only between expansions."""
    text = "machines:\n" + "".join(
        f"  m{i}:\n    states: [A, B]\n    transitions: [A -> B, B -> A]\n" for i in range(200)
    )
    clock = CountingClock(1.0)
    report = check(net(text), "any", clock=clock, max_seconds=2.5, symmetry=False)
    assert report.stopped == "its time budget of 2.5 s"
    assert report.states <= 3 * 64 + 1
    assert clock.calls <= 5


def test_order_choices_are_recorded_up_to_their_cap() -> None:
    """300 alternatives from one state are 44 850 pairs; at most MAX_ORDER_CHOICES are kept."""
    text = (
        "machines:\n  m:\n    states: [A, B]\n    transitions:\n"
        + "".join(f"      - A -> B when {i} > 0\n" for i in range(1, 301))
        + "      - B -> A\n"
    )
    report = check(net(text), "any")
    assert report.ok
    choices = [f for f in report.findings if f.kind == "order_choice"]
    assert len(choices) == MAX_ORDER_CHOICES
