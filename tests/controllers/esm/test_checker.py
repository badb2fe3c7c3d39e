"""The checker on the thesis' models, their mutants, and small networks with known answers."""

from __future__ import annotations

import textwrap
from importlib import resources
from pathlib import Path

import pytest

from motiond.controllers.esm import Engine, Network, load_network_text
from motiond.controllers.esm.checker import check
from motiond.controllers.esm.report import CheckReport, Finding

EXAMPLES = Path(str(resources.files("motiond.controllers.esm") / "examples"))


def net(text: str, rate_hz: float | None = None) -> Network:
    return load_network_text(textwrap.dedent(text), "t.yaml", rate_hz=rate_hz)


def example(name: str) -> Network:
    path = EXAMPLES / f"{name}.yaml"
    return load_network_text(path.read_text(encoding="utf-8"), str(path))


def errors(report: CheckReport, kind: str) -> list[Finding]:
    return [f for f in report.errors if f.kind == kind]


def replay(network: Network, finding: Finding) -> list[dict[str, str]]:
    """Run the engine on an engine-mode counterexample's inputs; the states after each tick."""
    engine = Engine(network)
    out = []
    for line in finding.counterexample:
        assert line.tick is not None
        while engine.tick < line.tick - 1:
            engine.step()
        out.append(engine.step(line.inputs).snapshot.states)
    return out


@pytest.mark.parametrize("name", ["biped_case1", "biped_case2", "crossing"])
def test_the_thesis_models_pass_both_modes_exhaustively(name: str) -> None:
    report = check(example(name), "both")
    assert report.ok, report.render()
    assert report.exhaustive
    assert report.render().splitlines()[0].endswith(f"{report.edges} steps)")
    assert ": OK (" in report.render()


def test_the_crossing_car_rule_holds_only_because_of_the_engine_round() -> None:
    network = example("crossing")
    untimed = check(network, "any")
    failed = {f.subject for f in errors(untimed, "invariant")}
    assert failed == {"car1 == M and light1 == R", "car2 == M and light2 == R"}
    both = check(network, "both")
    timing = {f.subject for f in both.findings if f.kind == "timing_only"}
    assert timing == failed
    assert check(network, "engine").ok


def test_biped_case1_mutant_both_legs_lifted_with_a_replayable_counterexample() -> None:
    network = example("biped_case1_mutant_skip_wait")
    report = check(network, "engine")
    assert not report.ok
    (finding,) = errors(report, "invariant")
    assert finding.subject == "leg_left == T and leg_right == T"
    assert finding.where.endswith("biped_case1_mutant_skip_wait.yaml:28")
    # the shortest counterexample: one tick to lift the right leg, one for it to land (and the
    # controller to lift both)
    assert [line.tick for line in finding.counterexample] == [1, 2]
    assert "L2 -> L3: c_right!lift" in report.render()
    final = replay(network, finding)[-1]
    assert final["leg_left"] == "T"
    assert final["leg_right"] == "T"


def test_biped_case2_as_the_thesis_writes_it_lifts_both_legs_after_a_stop() -> None:
    network = example("biped_case2_thesis")
    report = check(network, "engine")
    (finding,) = errors(report, "invariant")
    events = [line.event for line in finding.counterexample]
    assert "client event stop" in events
    assert "client event walk" in events
    final = replay(network, finding)[-1]
    assert (final["leg_left"], final["leg_right"]) == ("T", "T")
    choices = {f.subject for f in check(network, "any").findings if f.kind == "order_choice"}
    assert len(choices) == 2  # L4 and L7 race the stop test against a leg read


def test_biped_case2_mutant_deadlocks_the_controller_and_the_legs() -> None:
    report = check(example("biped_case2_mutant_deadlock"), "both")
    stuck = {f.subject for f in errors(report, "deadlock")}
    assert {"controller", "leg_right"} <= stuck
    assert "trunk" not in stuck  # the trunk still answers walk/stop
    assert errors(report, "always_can_reach")


def test_crossing_mutant_shows_both_lights_green() -> None:
    network = example("crossing_mutant_skip_wait")
    report = check(network, "engine")
    (finding,) = errors(report, "invariant")
    assert finding.subject == "light1 == G and light2 == G"
    # 20 Hz: the controller's first two timers are dt_y = 20 ticks and dt_g = 60 ticks
    assert [line.tick for line in finding.counterexample] == [20, 80]
    final = replay(network, finding)[-1]
    assert (final["light1"], final["light2"]) == ("G", "G")


FINGERS = """
machines:
""" + "".join(
    f"""
  finger{i}:
    states: [Open, Closing, Closed, Opening]
    transitions: ["Open -> Closing", "Closing -> Closed", "Closed -> Opening", "Opening -> Open"]
"""
    for i in range(5)
)


def test_five_independent_four_state_fingers_have_4_to_the_5_states() -> None:
    report = check(net(FINGERS), "any", symmetry=False)  # reduced: C(8, 3) = 56 orbits
    assert report.ok
    assert report.states == 4**5
    assert report.edges == 5 * 4**5  # every finger can move in every state
    # in the engine each step fires at most once per tick, so every finger runs its whole
    # cycle within one tick and every tick ends where it started
    assert check(net(FINGERS), "engine").states == 1


def test_a_budget_too_small_says_not_exhaustively_verified() -> None:
    report = check(net(FINGERS), "any", budget=100, symmetry=False)
    assert not report.exhaustive
    assert not report.ok
    assert "NOT EXHAUSTIVELY VERIFIED" in report.render()
    assert report.states == 100


def test_a_time_budget_uses_the_injected_clock() -> None:
    now = [0.0]

    def clock() -> float:
        now[0] += 0.01
        return now[0]

    report = check(net(FINGERS), "any", clock=clock, max_seconds=0.02)
    assert not report.exhaustive


WAIT_FOR_EACH_OTHER = """
machines:
  a:
    states: [X, Y]
    transitions: ["X -> Y: c?go", "Y -> X: d!go"]
  b:
    states: [U, V]
    transitions: ["U -> V: d?go", "V -> U: c!go"]
"""


def test_a_circular_wait_is_a_deadlock_in_the_initial_state() -> None:
    report = check(net(WAIT_FOR_EACH_OTHER), "any")
    (dead,) = errors(report, "deadlock")[:1]
    assert "a=X b=U" in dead.message
    assert "(the initial state)" in dead.counterexample[0].states
    # declaring the states final makes the stop intended
    intended = WAIT_FOR_EACH_OTHER.replace("states: [X, Y]", "states: [X, Y]\n    final: X")
    intended = intended.replace("states: [U, V]", "states: [U, V]\n    final: [U]")
    assert check(net(intended)).ok
    # with only a's state final, b is still reported as deadlocked
    half = WAIT_FOR_EACH_OTHER.replace("states: [X, Y]", "states: [X, Y]\n    final: X")
    assert {f.subject for f in errors(check(net(half)), "deadlock")} == {"b"}


def test_reachability_warnings_and_always_can_reach() -> None:
    report = check(
        net("""
        machines:
          m:
            states: [A, B, C, D]
            transitions: ["A -> B", "B -> B", "C -> D", "A -> C when false"]
        always_can_reach: "m == A"
        """)
    )
    kinds = {(f.kind, f.subject) for f in report.findings}
    assert ("always_can_reach", "m == A") in kinds
    unreachable = {f.message for f in report.findings if f.kind == "unreachable_state"}
    assert unreachable == {"state m.C is never reached", "state m.D is never reached"}
    never = {f.subject for f in report.findings if f.kind == "never_fires"}
    assert never == {"C -> D", "A -> C when false"}


def test_two_unguarded_alternatives_are_an_order_resolved_choice() -> None:
    report = check(
        net("""
        machines:
          m:
            states: [A, B, C]
            transitions: ["A -> B", "A -> C", "B -> A", "C -> A"]
        """)
    )
    (choice,) = [f for f in report.findings if f.kind == "order_choice"]
    assert choice.severity == "warning"
    assert "always takes [m A->B]" in choice.message
    assert report.ok  # a warning does not fail the check


def test_an_int_leaving_its_range_is_an_error_with_its_path() -> None:
    report = check(
        net("""
        inputs: {client: [up]}
        machines:
          m:
            states: [A]
            vars: {n: "int 0..2"}
            transitions: ["A -> A on up: n := n + 1"]
        """)
    )
    (err,) = errors(report, "step_error")
    assert "leaves its range 0..2" in err.message
    assert len(err.counterexample) == 3  # two ups succeed, the third one overflows


RENDEZVOUS_OVERFLOW = """
    machines:
      a:
        states: [A, B]
        vars: {x: {type: "int 0..3", initial: 3}}
        transitions: ["A -> B: c!x", "B -> B"]
      b:
        states: [P, Q]
        vars: {y: "int 0..1", n: "int 0..1"}
        transitions: ["P -> Q: c?y", "Q -> Q"]
    """


@pytest.mark.parametrize("receive", ["c?y", "n := n + 2; c?y"])
def test_a_step_error_in_a_rendezvous_is_located_at_the_failing_side(receive: str) -> None:
    # A rendezvous is one step of two transitions (a's on line 6, b's on line 10): its error
    # points to the one whose assignment leaves its range — here the receiver's, by its own
    # assignment or by the value it receives — not to the step's first member (a's line,
    # as before: the mutation run's explore.py:275 survivor showed the location unchecked).
    report = check(net(RENDEZVOUS_OVERFLOW.replace('"P -> Q: c?y"', f'"P -> Q: {receive}"')))
    (err,) = errors(report, "step_error")
    assert "leaves its range 0..1" in err.message
    assert err.where == "t.yaml:10"


def test_load_warnings_and_the_configs_budget_reach_the_report() -> None:
    network = net("""
        machines:
          m:
            states: [A, B]
            transitions: ["A -> B on tick_tock", "B -> A"]
        check: {max_states: 1}
        """)
    report = check(network)
    assert report.budget == 1
    assert not report.exhaustive
    (load,) = [f for f in report.findings if f.kind == "load"]
    assert load.where == "t.yaml:5"
    assert "local event of m" in load.message


def test_the_docs_biped_is_the_shipped_biped_case1() -> None:
    page = Path(__file__).resolve().parents[3] / "docs" / "global-control.md"
    blocks = page.read_text(encoding="utf-8").split("```yaml\n")[1:3]
    text = "".join(b.split("```")[0] for b in blocks)  # §1 (a leg) + §2 (the rest)
    from_docs = load_network_text(text, str(page))
    shipped = example("biped_case1")
    assert [s.label for s in from_docs.steps] == [s.label for s in shipped.steps]
    assert check(from_docs, "both").ok


TRACKING = """
inputs:
  client: [look, stop]
machines:
  lamp:
    states: [Idle, Looking, Done]
    transitions:
      - "Idle -> Looking on look: ik.track(head, desk){stop_now}"
      - "Looking -> Done on finished(head)"
      - "Looking -> Idle on stop: ik.stop({frame})"
never:
  - "lamp == Done"
"""


@pytest.mark.parametrize("mode", ["any", "engine"])
def test_ik_tracking_raises_finished_of_its_frame_in_the_model(mode: str) -> None:
    # ik.track(head, …) runs until the loop reports finished(head) (or failed): the checker
    # must offer that fact, so the invariant is violated after look → finished(head).
    report = check(net(TRACKING.format(stop_now="", frame="head")), mode)
    (finding,) = errors(report, "invariant")
    assert [line.event for line in finding.counterexample][-1] == "finished(head)"


@pytest.mark.parametrize("frame", ["head", ""])
def test_after_ik_stop_no_finished_fact_is_offered(frame: str) -> None:
    # Stopping the tracking (of that frame, or all tracking) in the same step: no finished().
    text = TRACKING.format(stop_now=f", ik.stop({frame})", frame=frame)
    report = check(net(text), "both")
    assert errors(report, "invariant") == []


LEAVES_A_BAD_START = """
machines:
  m:
    states: [A, B]
    transitions: ["A -> B", "B -> B"]
never:
  - "m == A"
"""


@pytest.mark.parametrize("mode", ["any", "engine"])
def test_an_invariant_violated_in_the_initial_state_is_reported(mode: str) -> None:
    # Two states: the network starts in A, where `never: m == A` already fails, and leaves it
    # for good with its first step — no later state violates it, so only a check of the
    # initial state itself can find it.
    report = check(net(LEAVES_A_BAD_START), mode)
    assert not report.ok
    (finding,) = errors(report, "invariant")
    assert finding.subject == "m == A"
    assert finding.where == "t.yaml:7"
    (line,) = finding.counterexample
    assert line.states == "(the initial state) m=A"
    # the same network starting in B, where the invariant holds (A is never entered): no finding
    good_start = net(LEAVES_A_BAD_START.replace("[A, B]", "[B, A]"))
    assert errors(check(good_start, mode), "invariant") == []


TWO_CHANNELS_ONE_PARTNER = """
machines:
  a:
    states: [A1, A2]
    transitions: ["A1 -> A2: c!go, d!go"]
  b:
    states: [B1, B2, B3]
    transitions: ["B1 -> B2: c?go", "B1 -> B3: d?go"]
"""
EVENT_AND_CHANNEL_ONE_PARTNER = """
machines:
  a:
    states: [A1, A2]
    transitions: ["A1 -> A2 on go: c!x"]
  b:
    states: [B1, B2, B3]
    transitions: ["B1 -> B2 on go", "B1 -> B3: c?x"]
"""


@pytest.mark.parametrize("mode", ["any", "engine"])
@pytest.mark.parametrize(
    ("text", "one_transition"),
    [
        (TWO_CHANNELS_ONE_PARTNER, '"B1 -> B2: c?go, d?go"'),
        (EVENT_AND_CHANNEL_ONE_PARTNER, '"B1 -> B2 on go: c?x"'),
    ],
    ids=["two_channels", "event_and_channel"],
)
def test_a_rendezvous_partner_that_meets_only_one_of_two_needs_blocks_the_step(
    text: str, one_transition: str, mode: str
) -> None:
    # a's one transition needs b twice in the same step (to receive on c and on d; or to
    # share the event go and receive on c); each of b's transitions meets only one of the
    # two needs, and b cannot be in two transitions at once — so a's transition has no
    # partner set and can never fire: the network is deadlocked in its initial state.
    network = net(text)
    assert [s.label for s in network.steps] == []  # no step: nothing can ever fire
    report = check(network, mode)
    assert report.states == 1
    (dead,) = errors(report, "deadlock")
    assert "no step can fire" in dead.message
    assert "in a=A1 b=B1" in dead.message
    never = {f.subject for f in report.findings if f.kind == "never_fires"}
    assert never == {t.text for t in network.transitions}
    assert len(never) == 3
    # one transition of b that meets both needs is a partner: the step fires
    lines = text.splitlines()
    lines[-1] = f"    transitions: [{one_transition}]"
    both = net("\n".join(lines) + "\n")
    assert [s.label for s in both.steps] == ["a A1->A2 + b B1->B2"]
    fired = check(both, mode)
    assert fired.states == 2
    assert [f for f in fired.findings if f.kind == "never_fires"] == []
