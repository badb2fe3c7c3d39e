"""The checker's search: the cases the mutation run (tests/bench/mutation_run.py) found
unchecked — a driver fault with a kind in a counterexample, a sensor the checker cannot
enumerate declared before one it can, an engine tick that changes only a sensor, and an
``ik.stop`` that stops IK tracking only (run of seed 23: explore.py:311).

Oracle: networks small enough to explore by hand (docs/global-control.md): each has exactly
one path to the state a ``never:`` forbids, so the checker must report it, with that path.
"""

from __future__ import annotations

import textwrap

import pytest

from motiond.controllers.esm import Network, load_network_text
from motiond.controllers.esm.checker import check
from motiond.controllers.esm.report import Finding


def net(text: str) -> Network:
    return load_network_text(textwrap.dedent(text), "t.yaml")


def violation(text: str, mode: str) -> Finding:
    report = check(net(text), mode)
    (finding,) = [f for f in report.errors if f.kind == "invariant"]
    assert report.exhaustive
    return finding


@pytest.mark.parametrize("mode", ["any", "engine"])
def test_a_fault_with_a_kind_is_named_with_it_in_the_counterexample(mode: str) -> None:
    finding = violation(
        """
        machines:
          m:
            states: [A, B]
            transitions: ["A -> B on fault(shoulder, overheating)", "B -> B"]
        never:
          - "m == B"
        """,
        mode,
    )
    assert [line.event for line in finding.counterexample] == ["fault(shoulder,overheating)"]
    assert finding.counterexample[-1].states == "m=B"


@pytest.mark.parametrize("mode", ["any", "engine"])
def test_a_sensor_after_an_unenumerable_one_is_still_explored(mode: str) -> None:
    # d (float) cannot be enumerated and is skipped; bumper, declared after it, must not be.
    finding = violation(
        """
        inputs: {sensors: {d: float, bumper: bool}}
        machines:
          m:
            states: [A, B]
            transitions: ["A -> B when bumper", "B -> B"]
        never:
          - "m == B"
        """,
        mode,
    )
    assert "bumper" in " ".join(line.event for line in finding.counterexample)


def test_an_engine_tick_that_only_drops_a_sensor_is_a_state_of_its_own() -> None:
    # The one path to C: a rises (A -> B fires), a falls (nothing fires: only the sensor
    # changed, to a value that sorts lower), then go with a low (B -> C).
    finding = violation(
        """
        inputs: {client: [go], sensors: {a: bool}}
        machines:
          m:
            states: [A, B, C]
            transitions: ["A -> B when a", "B -> C on go when not a", "C -> C"]
        never:
          - "m == C"
        """,
        "engine",
    )
    events = [line.event for line in finding.counterexample]
    assert events == ["sensor a = True", "sensor a = False", "client event go"], events


def test_a_sensor_step_in_a_counterexample_under_symmetry_is_replayed() -> None:
    # Three interchangeable fingers make the search reduced (one state per multiset of their
    # states); the one way to obs == B is the sensor alarm rising.  The counterexample is
    # rebuilt from the reduced graph step by step, the sensor's step included, and is the
    # one the full search finds.
    text = textwrap.dedent(
        """
        inputs: {sensors: {alarm: bool}}
        machines:
          obs:
            states: [A, B]
            transitions: ["A -> B when alarm", "B -> B"]
        """
    )
    fingers = "".join(
        f'  f{i}:\n    states: [Open, Shut]\n    transitions: ["Open -> Shut", "Shut -> Open"]\n'
        for i in range(3)
    )
    text += fingers + 'never: ["obs == B"]\n'
    reduced, full = check(net(text), "any"), check(net(text), "any", symmetry=False)
    assert reduced.states < full.states
    (finding,) = [f for f in reduced.errors if f.kind == "invariant"]
    (expected,) = [f for f in full.errors if f.kind == "invariant"]
    events = [line.event for line in finding.counterexample]
    assert "sensor alarm = True" in events, events
    assert finding.counterexample[-1].states.startswith("obs=B"), finding.counterexample
    assert len(finding.counterexample) == len(expected.counterexample)


@pytest.mark.parametrize("stop", ["ik.stop()", "ik.stop(wave)"])
@pytest.mark.parametrize("mode", ["any", "engine"])
def test_an_ik_stop_leaves_a_playing_motion_running_to_its_finish(stop: str, mode: str) -> None:
    # docs/global-control.md: ik.stop ends IK tracking (of that frame, or every frame); a
    # motion started by motion.play is no tracking and still raises finished(wave).
    finding = violation(
        f"""
        machines:
          m:
            states: [A, B, C, D]
            transitions: ["A -> B: motion.play(wave)", "B -> C: {stop}",
                          "C -> D on finished(wave)", "D -> D"]
        never:
          - "m == D"
        """,
        mode,
    )
    assert finding.counterexample[-1].event == "finished(wave)"
    assert finding.counterexample[-1].states == "m=D"
