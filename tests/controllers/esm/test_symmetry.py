"""Symmetry reduction of interchangeable machines (issue 18, point 3).

Oracles: the full search (``symmetry=False``) — the same findings, kind by kind and subject by
subject, with the same counterexample lengths, on every shipped example and on random
networks of identical copies coupled to an observer (hypothesis); the closed form of the
orbits of n free 4-state fingers, the multisets C(n + 3, 3); and every reduced counterexample
replayed step by step through the untimed semantics (``apply_step``) from the initial state.
"""

from __future__ import annotations

import math
import textwrap
from importlib import resources
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from motiond.controllers.config_source import ConfigError
from motiond.controllers.esm import Network, load_network_text
from motiond.controllers.esm.checker import check
from motiond.controllers.esm.report import CheckReport, Finding
from motiond.controllers.esm.semantics import StepError, apply_step
from motiond.controllers.esm.symmetry import find_groups

EXAMPLES = Path(str(resources.files("motiond.controllers.esm") / "examples"))


def fingers(n: int, extra: str = "") -> Network:
    text = "machines:\n" + "".join(
        f"  finger{i}:\n    states: [Open, Closing, Closed, Opening]\n"
        '    transitions: ["Open -> Closing", "Closing -> Closed", "Closed -> Opening",'
        ' "Opening -> Open"]\n'
        for i in range(n)
    )
    return load_network_text(text + extra, "fingers.yaml")


def verdicts(report: CheckReport) -> list[tuple[str, str, str, int]]:
    """Every finding but the note that says the search was reduced."""
    return sorted(
        (f.severity, f.kind, f.subject, len(f.counterexample))
        for f in report.findings
        if f.kind != "symmetry"
    )


def replays(network: Network, finding: Finding) -> bool:
    """Whether an any-mode counterexample is a real trace: from the initial memory, each line's
    fired step is enabled and leads to the states the line shows."""
    mem = list(network.initial_memory)
    for line in finding.counterexample:
        if line.states.startswith("(the initial state)"):
            continue
        for sid in line.fired:
            step = network.steps[sid]
            if not all(mem[i] == src for i, src in step.sources):
                return False
            if not all(g(mem) for g in step.guards):
                return False
            try:
                apply_step(step, mem, None)
            except StepError:
                return finding.kind == "step_error" and line is finding.counterexample[-1]
        shown = " ".join(f"{m.name}={mem[m.index]}" for m in network.machines)
        if line.fired and shown != line.states and finding.kind != "step_error":
            return False
    return True


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.yaml")), ids=lambda p: p.stem)
def test_every_shipped_example_gives_the_same_verdicts(path: Path) -> None:
    network = load_network_text(path.read_text(encoding="utf-8"), str(path))
    assert find_groups(network) == ()  # the legs and lights are renamed copies: not reduced
    for mode in ("any", "both"):
        assert verdicts(check(network, mode)) == verdicts(check(network, mode, symmetry=False))


@pytest.mark.parametrize("n", [2, 5, 8, 10])
def test_free_fingers_have_one_state_per_multiset(n: int) -> None:
    network = fingers(n)
    (group,) = find_groups(network)
    assert len(group.members) == n
    report = check(network, "both")
    assert report.ok
    assert report.detail["any"] == math.comb(n + 3, 3)  # multisets of n over 4 states
    (note,) = [f for f in report.findings if f.kind == "symmetry"]
    assert note.severity == "note"
    assert note.subject == ", ".join(f"finger{i}" for i in range(n))
    if n <= 5:
        full = check(network, "both", symmetry=False)
        assert full.detail["any"] == 4**n
        assert verdicts(report) == verdicts(full)


def test_the_command_line_can_switch_the_reduction_off(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from motiond.daemon import cli

    path = tmp_path / "hand.yaml"
    path.write_text(
        "machines:\n"
        + "".join(
            f'  f{i}:\n    states: [A, B]\n    transitions: ["A -> B", "B -> A"]\n'
            for i in range(6)
        )
    )
    assert cli.main(["check", str(path), "--mode", "any"]) == 0
    out = capsys.readouterr().out
    assert "(mode any; any: 7 states" in out  # C(6 + 1, 1) orbits
    assert "interchangeable machines, explored one state per orbit: f0, f1, f2" in out
    assert cli.main(["check", str(path), "--mode", "any", "--no-symmetry"]) == 0
    out = capsys.readouterr().out
    assert "(mode any; any: 64 states" in out
    assert "interchangeable" not in out


def test_a_property_that_names_a_finger_turns_its_reduction_off() -> None:
    network = fingers(4, 'never: ["finger0 == Closed and finger1 == Closed"]\n')
    (group,) = find_groups(network)
    assert group.members == (2, 3)  # finger0 and finger1 are named: kept apart
    report = check(network, "any")
    full = check(network, "any", symmetry=False)
    assert verdicts(report) == verdicts(full)
    (finding,) = report.errors
    assert finding.kind == "invariant"
    assert replays(network, finding)


def test_a_stuck_member_is_reported_for_every_member_with_a_real_trace() -> None:
    text = textwrap.dedent(
        """
        inputs: {client: [go]}
        machines:
          hand:
            states: [Idle, Busy]
            transitions: ["Idle -> Busy on go", "Busy -> Idle on go"]
        """
    ) + "".join(
        f"  f{i}:\n    states: [Open, Shut, Jammed]\n"
        '    transitions: ["Open -> Shut", "Shut -> Open", "Shut -> Jammed"]\n'
        for i in range(3)
    )
    network = load_network_text(text, "jam.yaml")
    report = check(network, "any")
    full = check(network, "any", symmetry=False)
    assert report.states < full.states == 2 * 3**3
    assert verdicts(report) == verdicts(full)
    stuck = {f.subject: f for f in report.errors if f.kind == "deadlock"}
    assert set(stuck) == {"f0", "f1", "f2"}
    for name, finding in stuck.items():
        assert "waiting forever in Jammed" in finding.message
        assert f"{name}=Jammed" in finding.counterexample[-1].states
        assert replays(network, finding)


STATES = ("S0", "S1", "S2")


@st.composite
def symmetric_networks(draw: st.DrawFn) -> str:
    """2-3 identical copies of a random machine (an int variable, guards, assignments, a label
    shared with an observer, a client event), the observer, and properties over it."""
    k = draw(st.integers(2, 3))
    n = draw(st.integers(2, 3))
    lines = []
    for _ in range(draw(st.integers(2, 5))):
        a, b = draw(st.sampled_from(STATES[:n])), draw(st.sampled_from(STATES[:n]))
        extra = draw(
            st.sampled_from(
                [
                    "",
                    " when x < 2: x := x + 1",
                    " when x > 0: x := x - 1",
                    ": x := x + 1",  # may leave its range: a step error
                    " on tick",
                    " on go",
                ]
            )
        )
        lines.append(f'"{a} -> {b}{extra}"')
    final = draw(st.sampled_from(["", "    final: [S0]\n"]))
    body = (
        f"    states: [{', '.join(STATES[:n])}]\n"
        '    vars: {x: "int 0..2"}\n'
        f"{final}"
        f"    transitions: [{', '.join(lines)}]\n"
    )
    copies = "".join(f"  c{i}:\n{body}" for i in range(k))
    observer = draw(
        st.sampled_from(
            [
                '["A -> B on tick", "B -> A on tick"]',
                '["A -> B on tick", "B -> A"]',
                '["A -> B on tick"]',
            ]
        )
    )
    props = draw(
        st.sampled_from(
            [
                "",
                'never: ["obs == B"]\n',
                'always_can_reach: ["obs == A"]\n',
                'possibly: ["obs == B"]\n',
            ]
        )
    )
    return (
        "inputs: {client: [go]}\nmachines:\n"
        + copies
        + f"  obs:\n    states: [A, B]\n    transitions: {observer}\n"
        + props
    )


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(symmetric_networks())
def test_reduction_gives_the_full_searchs_verdicts_on_random_networks(text: str) -> None:
    try:
        network = load_network_text(text, "r.yaml")
    except ConfigError:
        return  # e.g. a shared label some copy never uses in a way the composition refuses
    assert len(find_groups(network)) == 1
    for mode in ("any", "both"):
        reduced = check(network, mode)
        full = check(network, mode, symmetry=False)
        assert reduced.exhaustive
        assert reduced.detail["any"] <= full.detail["any"]
        assert verdicts(reduced) == verdicts(full), (text, reduced.render(), full.render())
    for finding in check(network, "any").findings:
        if finding.counterexample and finding.kind != "load":
            assert replays(network, finding), (text, finding)


def test_a_step_that_cannot_fire_is_reported_for_every_member() -> None:
    text = "machines:\n" + "".join(
        f'  c{i}:\n    states: [A, B]\n    vars: {{x: "int 0..1"}}\n'
        '    transitions: ["A -> B: x := x + 1", "B -> A"]\n'
        for i in range(3)
    )
    network = load_network_text(text, "s.yaml")
    report = check(network, "any")
    assert verdicts(report) == verdicts(check(network, "any", symmetry=False))
    errors = {f.subject: f for f in report.errors if f.kind == "step_error"}
    assert set(errors) == {"c0 A->B", "c1 A->B", "c2 A->B"}
    for i in range(3):
        finding = errors[f"c{i} A->B"]
        assert finding.message == f"a step cannot fire: c{i}.x := 2 leaves its range 0..1"
        assert finding.where == f"s.yaml:{5 + 4 * i}"
        assert finding.counterexample[-1].steps[0][0][0] == f"c{i}"
        assert replays(network, finding)
