"""The checker's search: the cases the mutation run (tests/bench/mutation_run.py) found
unchecked — a driver fault with a kind in a counterexample, a sensor the checker cannot
enumerate declared before one it can, an engine tick that changes only a sensor, and an
``ik.stop`` that stops IK tracking only (run of seed 23: explore.py:311); then the seed-23
survivors of the triage: a compiled round's tick count, when the tick is compiled, the quiet
round standing for an input nobody takes, states where time may pass forever, goals met
mid-round, a replay under symmetry past a step that cannot fire, and the memory budget; and
the seed-24 survivors: the budget's boundary and the estimate's parts (key values, rounds),
a rendezvous's step error located, a frame tracked twice, fault(joint) and joined(peer) in
engine mode, the rounds memo of a mid-sized search and its bound, two timers of one state
(also across the switch to the compiled tick), a motion bounded by ends_within, a step
error's tick after an odd count of idle ticks, a sensor change that ends a wait (no
deadlock), and the budget looked at only before an expansion of few successors; then, in the
seed-26 session, what the fast set did not reach at all: ``possibly:`` witnessed by its
shortest example (also within a round) or failing, ``motion.stop(name)`` stopping one motion,
``on fault`` and ``lost(peer)`` in engine mode (replayed through the engine), a reduced
counterexample's sensor step past a float sensor, and a transition two steps share being no
choice of its machine; and the seed-26 survivors: a step error's counterexample naming the
steps its tick fired, the cap of 100 order choices, each client value explored with its own
receivers' values in engine mode, and torque commands leaving a motion running; then the
seed-27 and seed-28 survivors (wave 3): a quiet round's later state taking more than an
earlier one, the real step behind every edge of an unreduced graph (replay), the compile after
exactly 256 rounds, a sensor of exactly 4096 values, ``client.notify`` stopping no tracking,
and a motion bounded by ends_within whose failure alone is awaited.

Oracle: networks small enough to explore by hand (docs/global-control.md): each has exactly
one path to the state a ``never:`` forbids, so the checker must report it, with that path;
for the others the engine ticked by hand, the full search without symmetry with the trace
replayed by ``apply_step``, counts by hand, the search on the engine alone for a search that
switches to the compiled tick, and the documented memory estimate.
"""

from __future__ import annotations

import sys
import textwrap
from typing import cast

import pytest

from motiond.controllers.esm import Network, load_network_text
from motiond.controllers.esm.checker import check
from motiond.controllers.esm.engine import ClientEvent, Engine
from motiond.controllers.esm.explore import (
    EDGE_BYTES,
    STATE_BYTES,
    AnyExplorer,
    AnyState,
    EngineExplorer,
    SearchBudget,
    _size,
    explore,
)
from motiond.controllers.esm.report import Finding
from motiond.controllers.esm.semantics import apply_step
from motiond.controllers.esm.tick_codegen import compiled_tick, is_compiled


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


def assert_wave_finishes_after(command: str, mode: str) -> None:
    """m plays wave, then runs ``command``, then waits for finished(wave): the check must
    reach D (the ``never:`` state) by that finish, so ``command`` left wave running."""
    finding = violation(
        f"""
        machines:
          m:
            states: [A, B, C, D]
            transitions: ["A -> B: motion.play(wave)", "B -> C: {command}",
                          "C -> D on finished(wave)", "D -> D"]
        never:
          - "m == D"
        """,
        mode,
    )
    assert finding.counterexample[-1].event == "finished(wave)"
    assert finding.counterexample[-1].states == "m=D"


@pytest.mark.parametrize("stop", ["ik.stop()", "ik.stop(wave)"])
@pytest.mark.parametrize("mode", ["any", "engine"])
def test_an_ik_stop_leaves_a_playing_motion_running_to_its_finish(stop: str, mode: str) -> None:
    # docs/global-control.md: ik.stop ends IK tracking (of that frame, or every frame); a
    # motion started by motion.play is no tracking and still raises finished(wave).
    assert_wave_finishes_after(stop, mode)


# --- the seed-23 survivors of explore.py (issue 20 point 7) --------------------------------


def timed_net(text: str) -> Network:
    """A network read at 1 Hz: a timer of ``n s`` is ``n`` ticks."""
    return load_network_text(textwrap.dedent(text), "t.yaml", rate_hz=1.0)


OVERFLOW = """
    machines:
      m:
        states: [A, B, C]
        vars: {n: "int 0..1"}
        transitions: ["A -> B after 3 s", "B -> C: n := n + 2", "C -> C"]
    """
"""B -> C can never fire (n := 2 leaves 0..1); it is first tried in the round of the tick at
which A's timer runs out, after the idle ticks before it (nothing arrives: they are skipped)."""


@pytest.mark.parametrize("compiled", [False, True])
def test_a_step_error_is_reported_at_the_tick_the_engine_meets_it(compiled: bool) -> None:
    # Oracle: the engine itself, ticked with no input until the step error shows.  With the
    # compiled tick (the network compiled before the check, as by a caller that checks it
    # again) the round's report must carry the same tick count: the skipped idle ticks + 1.
    network = timed_net(OVERFLOW)
    engine = Engine(timed_net(OVERFLOW))
    first_error = next(t for t in (engine.step() for _ in range(10)) if t.errors).tick
    assert first_error == 3  # the timer counts ticks 1, 2, 3 and runs out at the third
    if compiled:
        compiled_tick(network)
    report = check(network, "engine")
    (finding,) = [f for f in report.errors if f.kind == "step_error"]
    assert "leaves its range 0..1" in finding.message
    assert [line.tick for line in finding.counterexample] == [first_error]


def test_a_one_off_check_of_a_small_network_runs_on_the_engines_tick() -> None:
    # docs/global-control.md §8: the compile costs more than a thesis model's whole search,
    # so check() compiles the tick only after COMPILE_AFTER_ROUNDS rounds or
    # COMPILE_AFTER_STATES states; a 3-state check leaves the network uncompiled.
    network = timed_net(OVERFLOW)
    assert not check(network, "engine").ok
    assert not is_compiled(network)
    ex = EngineExplorer(network)
    explore(ex, 1000)
    assert ex.tick is None
    assert ex.switched_at is None
    assert not is_compiled(network)


def test_the_engine_reference_never_runs_the_compiled_tick() -> None:
    # compiled=False is the reference the compiled tick is tested against: it must run on the
    # engine even when the network's tick is compiled already (compiled=None then uses it).
    network = timed_net(OVERFLOW)
    assert compiled_tick(network) is not None
    reference = EngineExplorer(network, compiled=False)
    explore(reference, 1000)
    assert reference.tick is None
    assert EngineExplorer(network).tick is compiled_tick(network)


PING_PONG = """
    inputs: {client: [go, back]}
    machines:
      m:
        states: [A, B]
        transitions: ["A -> B on go", "B -> A on back"]
    """


@pytest.mark.parametrize("compiled", [False, True])
def test_an_input_nobody_takes_is_the_quiet_round_not_a_round_of_its_own(compiled: bool) -> None:
    # docs/global-control.md §8: an input no state of the quiet round could take is the quiet
    # round, not run again.  By hand: in A only go is taken, in B only back, so the rounds run
    # are A quiet, A with go, B quiet, B with back — 4, not the 6 (memory, input) pairs.
    network = timed_net(PING_PONG)
    ex = EngineExplorer(network, compiled=compiled)
    g = explore(ex, 1000)
    assert [k[0] for k in g.keys] == [("A",), ("B",)]  # type: ignore[index]
    assert g.succ == [[(1, (1, "client event go", (0,)))], [(0, (1, "client event back", (1,)))]]
    assert ex.rounds_run == 4


def test_a_lazily_compiled_search_switches_after_the_rounds_it_was_given() -> None:
    # compiled=None on a network not compiled yet: the engine runs the first compile_after
    # rounds (A's two), the compiled tick the rest (B's two), with the same graph.
    network = timed_net(PING_PONG)
    ex = EngineExplorer(network, compile_after=2)
    assert not is_compiled(network)  # not compiled at the start
    g = explore(ex, 1000)
    assert ex.switched_at == 2
    assert ex.rounds_run == 4
    assert ex.tick is not None
    assert is_compiled(network)
    assert g.succ == explore(EngineExplorer(timed_net(PING_PONG), compiled=False), 1000).succ


def test_a_state_the_client_may_leave_forever_fails_a_leads_to() -> None:
    # docs/global-control.md "the environment owes nothing": in Asked nothing need arrive, and
    # with nothing arriving nothing changes, so Done may never come — although every input
    # that does arrive (go) leads to Done.
    network = timed_net(
        """
        inputs: {client: [go]}
        machines:
          m:
            states: [Idle, Asked, Done]
            final: [Done]
            transitions: ["Idle -> Asked", "Asked -> Done on go"]
        whenever:
          - "m == Asked then m == Done"
        """
    )
    report = check(network, "engine")
    (finding,) = [f for f in report.errors if f.kind == "response"]
    assert "can then wait forever without m == Done" in finding.message
    assert finding.counterexample[0].tick == 1
    assert finding.counterexample[0].states == "m=Asked"


def test_a_goal_met_mid_round_does_not_count_for_another_goal() -> None:
    # Two goals; from End every tick with go passes through Mid within its round (End -> Mid
    # -> End), which meets goal 1 (m == Mid) but not goal 0 (m == G0).  By hand: G0 is entered
    # only from Start (on home) and End never leaves {End, Mid}, so goal 0 fails from End and
    # goal 1 holds everywhere (every state reaches End, whose rounds pass through Mid).
    network = timed_net(
        """
        inputs: {client: [go, home, leave]}
        machines:
          m:
            states: [Start, G0, End, Mid]
            transitions: ["Start -> G0 on home", "G0 -> Start on home", "Start -> End on leave",
                          "End -> Mid on go", "Mid -> End"]
        always_can_reach: ["m == G0", "m == Mid"]
        """
    )
    report = check(network, "engine")
    assert report.exhaustive
    (finding,) = [f for f in report.errors if f.kind == "always_can_reach"]
    assert finding.subject == "m == G0"
    assert "from m=End it can never be reached again" in finding.message
    assert [line.event for line in finding.counterexample] == ["client event leave"]


def test_a_counterexample_under_symmetry_replays_past_a_step_that_cannot_fire() -> None:
    # Three interchangeable fingers may each grip once: a second close leaves grips' range.
    # The reduced search's deadlock trace closes all three, then opens them; replaying it into
    # real steps passes states where an earlier finger's close cannot fire (a step error) and
    # must go on to the real step behind the reduced one.  Oracle: the full search's findings,
    # and the trace replayed step by step with apply_step.
    text = "machines:\n" + "".join(
        f'  f{i}:\n    states: [Open, Shut]\n    vars: {{grips: "int 0..1"}}\n'
        '    transitions: ["Open -> Shut: grips := grips + 1", "Shut -> Open"]\n'
        for i in range(3)
    )
    network = net(text)
    reduced, full = check(network, "any"), check(net(text), "any", symmetry=False)
    assert reduced.states < full.states
    (dead,) = [f for f in reduced.errors if f.kind == "deadlock" and f.subject == "(network)"]
    (expected,) = [f for f in full.errors if f.kind == "deadlock" and f.subject == "(network)"]
    assert len(dead.counterexample) == len(expected.counterexample) == 6
    mem = list(network.initial_memory)
    for line in dead.counterexample:
        for sid in line.fired:
            apply_step(network.steps[sid], mem)
        assert line.states == " ".join(f"{m.name}={mem[m.index]}" for m in network.machines)
    assert dead.counterexample[-1].states == "f0=Open f1=Open f2=Open"
    assert sorted((f.kind, f.subject) for f in reduced.errors) == sorted(
        (f.kind, f.subject) for f in full.errors
    )


def _chain(n: int) -> str:
    """One machine stepping S0 -> S1 -> ... -> S(n-1): n states, n - 1 edges."""
    states = ", ".join(f"S{i}" for i in range(n))
    steps = ", ".join(f'"S{i} -> S{i + 1}"' for i in range(n - 1))
    return (
        f"machines:\n  m:\n    states: [{states}]\n    final: [S{n - 1}]\n"
        f"    transitions: [{steps}]\n"
    )


def _fan(n: int) -> str:
    """One machine whose S0 leads to each of S1..S(n-1) and back: S0 has n - 1 successors."""
    states = ", ".join(f"S{i}" for i in range(n))
    steps = ", ".join(f'"S0 -> S{i}", "S{i} -> S0"' for i in range(1, n))
    return f"machines:\n  m:\n    states: [{states}]\n    transitions: [{steps}]\n"


@pytest.mark.parametrize("shape", [_chain(900), _fan(1000)], ids=["chain", "fan"])
def test_a_memory_budget_stops_the_search_at_its_estimate(shape: str) -> None:
    # docs/global-control.md §8: the memory estimate is each state's key plus STATE_BYTES,
    # each edge EDGE_BYTES, looked at before every expansion and every 64 successors within
    # one.  So at 0.1 MB the search holds at most 1e5 / STATE_BYTES states, plus the 64 found
    # between two looks (the chain: 900 states in a row; the fan: S0 alone has 999
    # successors, and 5 MB hold either whole).
    budget_bytes = 0.1e6
    report = check(net(shape), "any", max_memory=budget_bytes / 1e6)
    assert not report.exhaustive
    assert not report.ok
    assert report.stopped == "its memory budget of 0.1 MB (estimated)"
    assert "NOT EXHAUSTIVELY VERIFIED" in report.render()
    assert report.states * STATE_BYTES <= budget_bytes + 64 * STATE_BYTES, report.states
    generous = check(net(shape), "any", max_memory=5.0)
    assert generous.exhaustive
    assert generous.ok


# --- the seed-24 survivors of explore.py (issue 20 point 7) --------------------------------


def test_a_memory_budget_of_exactly_what_the_search_holds_is_enough() -> None:
    # SearchBudget.out_of_memory: the search stops when its estimate EXCEEDS the budget.  The
    # estimate looked at before expanding S1 of S0 -> S1 is the whole graph's: two states and
    # one edge (S1 is final: no successor).  A budget of exactly that is enough, one byte
    # less is not (the estimate is that sum to the byte).
    text = _chain(2)
    ex = AnyExplorer(net(text))
    whole = explore(ex, 1000)
    assert whole.exhaustive
    assert (len(whole.keys), whole.edges) == (2, 1)
    # 150 bytes an edge: explore.EDGE_BYTES's documented figure ("estimated bytes per
    # explored edge"), the estimate being states x (key + STATE_BYTES) + edges x 150
    assert whole.bytes == 2 * ex.state_bytes + 1 * 150
    exact = SearchBudget(1000, memory=whole.bytes)
    assert explore(AnyExplorer(net(text)), exact).exhaustive
    assert exact.stopped == ""
    short = SearchBudget(1000, memory=whole.bytes - 1)
    g = explore(AnyExplorer(net(text)), short)
    assert not g.exhaustive
    assert [len(lst) for lst in g.succ] == [1, 0]  # S0 expanded, S1 not
    assert short.stopped == f"its memory budget of {(whole.bytes - 1) / 1e6:g} MB (estimated)"


def test_a_state_of_long_values_is_estimated_larger() -> None:
    # The estimate of a state is its key's bytes (explore._size: its tuples and frozensets two
    # levels down, the memory tuple's values among them) plus STATE_BYTES.  The same chain
    # with 2000-letter state names (str values in the memory) holds 2000 bytes more per
    # name: the estimate must grow with them — by a good part of them (values shared between
    # states are counted in part: a quarter) and by no more than their whole size.
    short = AnyExplorer(net(_chain(3)))
    long_names = _chain(3).replace("S", "S" + "x" * 2000)
    long = AnyExplorer(net(long_names))
    explore(short, 100)
    explore(long, 100)
    grown = long.state_bytes - short.state_bytes
    extra = sys.getsizeof("S" + "x" * 2000 + "0") - sys.getsizeof("S0")  # 2000 bytes a name
    assert extra // 8 < grown <= extra, (grown, extra)


def test_a_step_error_in_a_rendezvous_is_located_at_the_failing_transition() -> None:
    # The sender's assignment leaves its range: the finding points to the sender's
    # transition (line 6), not to the receiver's (line 9).
    report = check(
        net(
            """
            machines:
              a:
                states: [A, B]
                vars: {n: "int 0..1"}
                transitions: ["A -> B: n := n + 2; c!go", "B -> B"]
              b:
                states: [P, Q]
                transitions: ["P -> Q: c?go", "Q -> Q"]
            """
        ),
        "any",
    )
    (finding,) = [f for f in report.errors if f.kind == "step_error"]
    assert "leaves its range 0..1" in finding.message
    assert finding.where == "t.yaml:6", finding.where


@pytest.mark.parametrize("mode", ["any", "engine"])
def test_a_frame_tracked_twice_is_still_tracked(mode: str) -> None:
    # docs/global-control.md: the frame counts as running from ik.track until its fact or
    # ik.stop; a second ik.track of the same frame (a new target) keeps it running, so
    # finished(hand) may still come.
    finding = violation(
        """
        machines:
          m:
            states: [A, B, C, D]
            transitions: ["A -> B: ik.track(hand, cup)", "B -> C: ik.track(hand, cup)",
                          "C -> D on finished(hand)", "D -> D"]
        never:
          - "m == D"
        """,
        mode,
    )
    assert [line.event for line in finding.counterexample][-1] == "finished(hand)"


@pytest.mark.parametrize("mode", ["any", "engine"])
def test_a_fault_of_one_joint_without_a_kind_is_explored(mode: str) -> None:
    # docs/global-control.md: fault(joint) waits for a driver fault of that joint, any kind.
    finding = violation(
        """
        machines:
          m:
            states: [A, B]
            transitions: ["A -> B on fault(shoulder)", "B -> B"]
        never:
          - "m == B"
        """,
        mode,
    )
    assert [line.event for line in finding.counterexample] == ["fault(shoulder)"]


@pytest.mark.parametrize("mode", ["any", "engine"])
def test_a_peer_heard_again_is_explored(mode: str) -> None:
    # docs/global-control.md §5: joined(arm) waits for the peer arm to be heard (again).
    finding = violation(
        """
        inputs: {peers: [arm]}
        machines:
          m:
            states: [A, B]
            transitions: ["A -> B on joined(arm)", "B -> B"]
        never:
          - "m == B"
        """,
        mode,
    )
    assert [line.event for line in finding.counterexample] == ["joined(arm)"]


def _ring(n: int, seconds: int) -> str:
    """S0 -> S1 -> ... -> S(n-1) -> S0, each after ``seconds`` s; a client event nobody takes."""
    steps = ", ".join(f'"S{i} -> S{(i + 1) % n} after {seconds} s"' for i in range(n))
    states = ", ".join(f"S{i}" for i in range(n))
    return (
        f"inputs: {{client: [go]}}\nmachines:\n  m:\n    states: [{states}]\n"
        f"    transitions: [{steps}]\n"
    )


@pytest.mark.parametrize("compiled", [False, True])
def test_rounds_are_kept_for_every_memory_of_a_mid_sized_search(compiled: bool) -> None:
    # docs/global-control.md §8: a tick's round is kept under (memory, which timers have run
    # out) and run once; MAX_ROUND_MEMO (2^16) such keys are kept.  By hand, at 1 Hz with
    # 3 s timers: each Si is held 3 ticks — states (Si, counted 0, 1, 2) — whose rounds are
    # keyed (Si, not run out) twice and (Si, run out) once: 2 rounds per memory, go (taken
    # by nobody) being the quiet round.  40 memories: 120 states, 80 rounds, well within the
    # memo; a search that ran a round again per state would run 120.
    network = timed_net(_ring(40, 3))
    ex = EngineExplorer(network, compiled=compiled)
    g = explore(ex, 10_000)
    assert g.exhaustive
    assert len(g.keys) == 120
    assert ex.rounds_run == 80


def test_the_engine_search_estimates_600_bytes_for_each_round_it_keeps() -> None:
    # docs/global-control.md (max_memory): the graphs, estimated from the size of a state
    # and of an edge, and the rounds an engine-mode search keeps (600 bytes each).
    network = timed_net(_ring(40, 3))
    ex = EngineExplorer(network, compiled=False)
    g = explore(ex, 10_000)
    assert ex.rounds_run == 80
    assert g.bytes == len(g.keys) * ex.state_bytes + g.edges * EDGE_BYTES + 80 * 600


TWO_TIMERS = """
    inputs: {client: [go]}
    machines:
      m:
        states: [A, B, C]
        vars: {armed: bool}
        transitions: ["A -> A on go: armed := true", "A -> B after 2 s when armed",
                      "A -> C after 4 s", "B -> B", "C -> C"]
    never: ["m == C", "m == B"]
    """
"""Two timers in A: 2 s while armed (go arms m without leaving A), 4 s in any case."""


def _by_hand(go_at: int | None, ticks: int) -> tuple[str, tuple[int, ...]]:
    """The engine ticked at 1 Hz with go at tick ``go_at``: m's state and the timers."""
    engine = Engine(timed_net(TWO_TIMERS))
    for k in range(1, ticks + 1):
        result = engine.step([ClientEvent("go")] if k == go_at else [])
    return result.snapshot.states["m"], engine.timer_counts


@pytest.mark.parametrize("compiled", [False, True])
def test_two_timers_of_one_state_are_both_looked_at(compiled: bool) -> None:
    # Oracle: the engine ticked by hand.  With nothing arriving the 4 s timer runs out at
    # tick 4 (the 2 s one never counts): A -> C.  The rounds of (A, not armed) at ticks 1-3
    # and at tick 4 differ only in that second timer, so the search must keep them apart
    # to find C, at tick 4 (each tick one line: go may come at any of them); B comes first
    # with go at tick 1, at tick 3.
    assert _by_hand(None, 3) == ("A", (0, 3))
    assert _by_hand(None, 4)[0] == "C"
    assert _by_hand(1, 2) == ("A", (1, 2))
    assert _by_hand(1, 3)[0] == "B"
    network = timed_net(TWO_TIMERS)
    if compiled:
        compiled_tick(network)
    report = check(network, "engine")
    assert report.exhaustive
    found = {f.subject: f for f in report.errors if f.kind == "invariant"}
    to_c = [(line.tick, line.event, line.states) for line in found["m == C"].counterexample]
    assert to_c == [(1, "", "m=A"), (2, "", "m=A"), (3, "", "m=A"), (4, "", "m=C")]
    to_b = [(line.tick, line.event, line.states) for line in found["m == B"].counterexample]
    assert to_b == [(1, "client event go", "m=A"), (2, "", "m=A"), (3, "", "m=B")]


@pytest.mark.parametrize("after", [1, 2, 3, 4, 5, 6, 8])
def test_a_search_that_compiles_its_tick_midway_finds_the_same_graph(after: int) -> None:
    # docs/global-control.md §8: the compiled tick runs the engine's rules, so a search that
    # switches to it after ``after`` rounds (a round kept before the switch reused after
    # it) finds the graph of the search on the engine alone, state for state.
    reference = explore(EngineExplorer(timed_net(TWO_TIMERS), compiled=False), 1000)
    ex = EngineExplorer(timed_net(TWO_TIMERS), compile_after=after)
    g = explore(ex, 1000)
    assert ex.switched_at is not None
    assert g.keys == reference.keys
    assert g.succ == reference.succ


@pytest.mark.parametrize("bound", [2, 3, 4])
def test_a_bounded_motion_ends_within_its_bound(bound: int) -> None:
    # docs/global-control.md §4 ends_within: a bounded motion raises finished or failed at
    # most its bound after it starts (any tick up to then); at its last tick its end is the
    # only input.  wave starts at tick 1 (A -> B), B's 5 s timer would run out at tick 6:
    # ending within 2-4 s, wave always ends first, so C is never reached and the latest
    # finished(wave) comes at tick 1 + bound.
    network = timed_net(
        f"""
        machines:
          m:
            states: [A, B, C, D]
            transitions: ["A -> B: motion.play(wave)", "B -> C after 5 s",
                          "B -> D on finished(wave)", "C -> C", "D -> D"]
        ends_within: {{wave: {bound} s}}
        never: ["m == C"]
        whenever: ["m == B then m == D within {bound} s"]
        """
    )
    report = check(network, "engine")
    assert report.exhaustive
    assert [f.kind for f in report.errors] == []
    late = timed_net(
        f"""
        machines:
          m:
            states: [A, B, D]
            transitions: ["A -> B: motion.play(wave)", "B -> D on finished(wave)", "D -> D"]
        ends_within: {{wave: {bound} s}}
        whenever: ["m == B then m == D within {bound - 1} s"]
        """
    )
    (finding,) = [f for f in check(late, "engine").errors if f.kind == "response"]
    assert finding.counterexample[-1].event == "finished(wave)"
    assert finding.counterexample[-1].tick == 1 + bound


def test_the_rounds_memo_stops_growing_at_its_bound(monkeypatch: pytest.MonkeyPatch) -> None:
    # MAX_ROUND_MEMO bounds the keys whose rounds are kept; beyond it a round from a new key
    # is run again each time it is needed.  The bound at 300 keys (patched; 2^16 in use),
    # on the 3 s ring of 200 memories: the first 150 memories' keys (2 each, in the order
    # the search meets them) are kept — 2 rounds each; each of the other 50 is run once per
    # state — 3 each.  By hand: 150 x 2 + 50 x 3 = 450 rounds, 600 states.
    monkeypatch.setattr("motiond.controllers.esm.explore.MAX_ROUND_MEMO", 300)
    ex = EngineExplorer(timed_net(_ring(200, 3)), compiled=False)
    g = explore(ex, 10_000)
    assert g.exhaustive
    assert len(g.keys) == 600
    assert ex.rounds_run == 450


@pytest.mark.parametrize("seconds", [2, 3, 4])
@pytest.mark.parametrize("compiled", [False, True])
def test_a_step_error_after_idle_ticks_is_reported_at_the_engines_tick(
    seconds: int, compiled: bool
) -> None:
    # OVERFLOW with A's timer at 2, 3 and 4 s: the idle ticks before it (1, 2, 3) are skipped
    # in one edge, and the error's tick is the engine's own, that of the timer running out.
    text = OVERFLOW.replace("after 3 s", f"after {seconds} s")
    engine = Engine(timed_net(text))
    first_error = next(t for t in (engine.step() for _ in range(10)) if t.errors).tick
    assert first_error == seconds
    network = timed_net(text)
    if compiled:  # else the one-off check runs on the engine's tick
        compiled_tick(network)
    report = check(network, "engine")
    (finding,) = [f for f in report.errors if f.kind == "step_error"]
    assert [line.tick for line in finding.counterexample] == [seconds]


def test_a_state_a_sensor_change_can_move_on_from_is_no_deadlock() -> None:
    # docs/global-control.md: a deadlock is no step, no timer, no acceptable input and no
    # final state.  In A nothing is enabled until bumper rises, which enables A -> B: the
    # sensor is an input the environment may deliver, so A is no deadlock; in C nothing
    # any input could change enables a step, and C is one.
    report = check(
        net(
            """
            inputs: {sensors: {bumper: bool}}
            machines:
              m:
                states: [A, B, C]
                transitions: ["A -> B when bumper", "B -> C"]
            """
        ),
        "any",
    )
    assert report.exhaustive
    dead = [f for f in report.errors if f.kind == "deadlock"]
    assert [f.counterexample[-1].states for f in dead] == ["m=C"], [
        (f.subject, f.message) for f in dead
    ]


def test_an_expansion_of_few_successors_is_looked_at_only_before_it() -> None:
    # docs/global-control.md §8: the memory budget is looked at before every expansion and
    # every 64 successors within one.  With a budget of exactly what S0 alone holds, S0 (two
    # successors, each consuming a client event) is expanded whole; the look before S1 then
    # stops the search: 3 states, S0's two edges.
    text = """
        inputs: {client: [a, b]}
        machines:
          m:
            states: [S0, S1, S2]
            final: [S1, S2]
            transitions: ["S0 -> S1 on a", "S0 -> S2 on b"]
        """
    ex = AnyExplorer(net(text))
    whole = explore(ex, 100)
    assert (len(whole.keys), whole.edges) == (3, 2)
    budget = SearchBudget(100, memory=ex.state_bytes)  # S0 alone, before its expansion
    g = explore(AnyExplorer(net(text)), budget)
    assert not g.exhaustive
    assert len(g.keys) == 3
    assert [len(lst) for lst in g.succ] == [2, 0, 0]


def test_a_motion_bounded_by_hundreds_of_ticks_ends_within_them() -> None:
    # The ends_within case at 100 Hz: wave bounded by 3 s is 300 ticks (beyond the small
    # integers CPython shares), B's timer 5 s.  wave always ends first, so C is never reached,
    # and the latest finished(wave) is at tick 1 + 300.
    network = load_network_text(
        textwrap.dedent(
            """
            machines:
              m:
                states: [A, B, C, D]
                transitions: ["A -> B: motion.play(wave)", "B -> C after 5 s",
                              "B -> D on finished(wave)", "C -> C", "D -> D"]
            ends_within: {wave: 3 s}
            never: ["m == C"]
            whenever: ["m == B then m == D within 2.99 s"]
            """
        ),
        "t.yaml",
        rate_hz=100.0,
    )
    report = check(network, "engine", 2000)  # 302 states (a motion running on: unbounded)
    assert report.exhaustive
    assert [f.kind for f in report.errors] == ["response"]
    (finding,) = report.errors
    assert finding.counterexample[-1].event == "finished(wave)"
    assert finding.counterexample[-1].tick == 1 + 300


def test_a_search_given_no_states_keeps_only_its_root() -> None:
    # explore's state budget: a new state beyond it is not kept and the search is not
    # exhaustive.  With a budget of 0 (explore called directly: check() and the loader take
    # at least 1) the root is all there is.
    budget = SearchBudget(0)
    g = explore(AnyExplorer(net(_chain(3))), budget)
    assert not g.exhaustive
    assert len(g.keys) == 1
    assert budget.stopped == "its budget of 0 states"


def test_two_bounded_motions_due_in_one_tick_end_in_consecutive_ticks() -> None:
    # docs/global-control.md §4 ends_within: two bounded motions due in the same tick end in
    # consecutive ticks (one input per tick).  x and y start together at tick 1, each bounded
    # by 2 s (1 Hz): both are due at tick 3, x ends then, y at tick 4 at the latest — so wy's
    # 5 s timer never runs out, and y's latest end is at tick 4.
    network = timed_net(
        """
        machines:
          starter:
            states: [S0, S1]
            transitions: ["S0 -> S1: motion.play(x); motion.play(y)", "S1 -> S1"]
          wx:
            states: [X0, X1]
            transitions: ["X0 -> X1 on finished(x)", "X1 -> X1"]
          wy:
            states: [Y0, Y1, Late]
            transitions: ["Y0 -> Y1 on finished(y)", "Y0 -> Late after 5 s", "Y1 -> Y1",
                          "Late -> Late"]
        ends_within: {x: 2 s, y: 2 s}
        never: ["wy == Late"]
        whenever: ["starter == S1 then wy == Y1 within 2 s"]
        """
    )
    report = check(network, "engine", 100)  # 7 states (a motion running on: unbounded)
    assert report.exhaustive
    assert [f.kind for f in report.errors] == ["response"]
    (finding,) = report.errors
    assert [(line.tick, line.event) for line in finding.counterexample][-2:] == [
        (3, "finished(x)"),
        (4, "finished(y)"),
    ]


# --- seed-26 session: behaviour the fast set did not reach (coverage of explore.py) ---------


POSSIBLY = """
    machines:
      m:
        states: [A, B, C, D]
        transitions: ["A -> B", "B -> C", "C -> D", "D -> D", "A -> C"]
    possibly: ["m == C", "m == D"]
    never: ["m == D"]
    """
"""C is one step from A (A -> C) and two by B; D is one step past C.  In engine mode the one
tick's round runs A -> B -> C -> D (each step once, the first enabled in order)."""


def test_a_possibly_condition_is_witnessed_by_its_shortest_example() -> None:
    """docs/global-control.md §4: a ``possibly:`` that holds is a note with the shortest
    example that reaches it: C by A -> C (one step, not the two by B), D one step further.
    Watching goes on after the first witness until every condition is reported, so the
    ``never: m == D`` met only after both witnesses' first is still found."""
    # seed 26 (coverage): explore.py:245-249, the possibly witnesses and their gating
    report = check(net(POSSIBLY), "any")
    assert report.exhaustive
    notes = {f.subject: f for f in report.findings if f.kind == "possibly"}
    assert set(notes) == {"m == C", "m == D"}
    assert all(f.severity == "note" and f.where == "t.yaml:6" for f in notes.values())
    assert notes["m == C"].message == "possibly 'm == C': reached"
    assert [line.states for line in notes["m == C"].counterexample] == ["m=C"]
    assert [line.states for line in notes["m == D"].counterexample] == ["m=C", "m=D"]
    (never,) = [f for f in report.errors if f.kind == "invariant"]
    assert [line.states for line in never.counterexample] == ["m=C", "m=D"]


def test_a_possibly_condition_passed_through_within_a_round_is_witnessed() -> None:
    """docs/global-control.md §4: ``possibly:``, like ``never:``, sees the states a tick's
    round passes through.  Oracle: the engine ticked once goes A -> B -> C -> D in one round
    (each step at most once a tick, the first enabled in order), so C — never a state
    between ticks — is witnessed at tick 1, as is D and the ``never:``."""
    # seed 26 (coverage): explore.py:245-249 in engine mode (the round's on_fire watch)
    engine = Engine(net(POSSIBLY))
    assert engine.step().snapshot.states["m"] == "D"
    report = check(net(POSSIBLY), "engine")
    assert report.exhaustive
    notes = {f.subject: f for f in report.findings if f.kind == "possibly"}
    assert set(notes) == {"m == C", "m == D"}
    assert [line.tick for line in notes["m == C"].counterexample] == [1]
    assert [f.subject for f in report.errors] == ["m == D"]


def test_a_possibly_condition_no_state_satisfies_fails() -> None:
    """docs/global-control.md: a ``possibly:`` that fails is an error (no counterexample:
    nothing reaches it); its state is never reached, and the one that is reached is a note."""
    # seed 26 (coverage): the witness must be of a state that satisfies the condition
    report = check(
        net(
            """
            machines:
              m:
                states: [A, B, C]
                transitions: ["A -> B", "B -> A"]
            possibly: ["m == C", "m == B"]
            """
        ),
        "any",
    )
    (failed,) = [f for f in report.errors if f.kind == "possibly"]
    assert failed.subject == "m == C"
    assert failed.message == "possibly 'm == C' fails: no reachable state satisfies it"
    assert failed.counterexample == ()
    (note,) = [f for f in report.findings if f.kind == "possibly" and f.severity == "note"]
    assert note.subject == "m == B"
    assert [line.states for line in note.counterexample] == ["m=B"]


STOP_ONE = """
    machines:
      m:
        states: [A, B, C, D, E]
        transitions: ["A -> B: motion.play(wave); motion.play(hop)", "B -> C: motion.stop(wave)",
                      "C -> D on finished(wave)", "C -> E on finished(hop)", "D -> D", "E -> E"]
    never: ["m == D", "m == E"]
    """


@pytest.mark.parametrize("mode", ["any", "engine"])
def test_stopping_one_motion_leaves_the_others_running(mode: str) -> None:
    """docs/global-control.md §6: ``motion.stop(name)`` stops that motion only, and stopping
    raises nothing: hop still raises finished(hop) (E is reached), wave never raises
    finished(wave) (D is not, and C -> D never fires)."""
    # seed 26 (coverage): explore.py:327, motion.stop with a name
    report = check(net(STOP_ONE), mode)
    assert report.exhaustive
    assert [f.subject for f in report.errors] == ["m == E"]
    (to_e,) = report.errors
    assert to_e.counterexample[-1].event == "finished(hop)"
    never_fires = [f.message for f in report.findings if f.kind == "never_fires"]
    assert "transition never fires: m: C -> D on finished(wave)" in never_fires


@pytest.mark.parametrize("mode", ["any", "engine"])
def test_any_fault_and_a_lost_peer_are_explored(mode: str) -> None:
    """docs/global-control.md §5: ``on fault`` waits for a driver fault of any joint and
    ``lost(arm)`` for the peer to go silent, both facts that may come at any time.  In
    engine mode the counterexample's inputs replay through the engine to the same state."""
    # seed 26 (coverage): explore.py:637 (fault of any joint), :642 and :1071 (lost(peer))
    text = """
        inputs: {peers: [arm]}
        machines:
          m:
            states: [A, B, C]
            transitions: ["A -> B on fault", "B -> C on lost(arm)", "C -> C"]
        never: ["m == C"]
        """
    finding = violation(text, mode)
    events = [line.event for line in finding.counterexample]
    if mode == "any":
        assert events == ["fault", "lost(arm)"]
        return
    assert events == ["fault(<any joint>)", "lost(arm)"]
    engine = Engine(net(text))
    for tick, line in enumerate(finding.counterexample, 1):
        assert line.tick == tick
        assert engine.step(list(line.inputs)).snapshot.states["m"] == line.states[2:]
    assert line.states == "m=C"


def test_a_sensor_step_under_symmetry_past_an_unenumerable_sensor_is_replayed() -> None:
    """A float sensor (never enumerated) declared before the bool one: the replay of the
    reduced counterexample into real steps skips the float and finds the bool's step, and
    the trace is the full search's."""
    # seed 26 (coverage): explore.py:512, real_successor's non-finite sensor skipped
    text = textwrap.dedent(
        """
        inputs: {sensors: {d: float, alarm: bool}}
        machines:
          obs:
            states: [A, B]
            transitions: ["A -> B when alarm", "B -> B"]
        """
    )
    text += "".join(
        f'  f{i}:\n    states: [Open, Shut]\n    transitions: ["Open -> Shut", "Shut -> Open"]\n'
        for i in range(3)
    )
    text += 'never: ["obs == B"]\n'
    reduced, full = check(net(text), "any"), check(net(text), "any", symmetry=False)
    assert reduced.states < full.states
    (finding,) = [f for f in reduced.errors if f.kind == "invariant"]
    (expected,) = [f for f in full.errors if f.kind == "invariant"]
    assert [(x.event, x.states) for x in finding.counterexample] == [
        ("sensor alarm = True", "obs=A f0=Open f1=Open f2=Open"),
        ("", "obs=B f0=Open f1=Open f2=Open"),
    ]
    assert len(expected.counterexample) == 2


def test_a_transition_two_steps_share_is_no_choice_of_its_machine() -> None:
    """docs/global-control.md: a choice resolved only by firing order is two alternatives
    of one machine enabled together.  a's A -> B (and later B -> C) rendezvous with either of
    b's receives: the choice is b's (P -> Q or P -> R), reported once, at its first state;
    a's one transition in both steps is no alternative of a's, in either state."""
    # seed 26 (coverage): explore.py:536, the pair of a transition with itself
    report = check(
        net(
            """
            machines:
              a:
                states: [A, B, C]
                transitions: ["A -> B: c!x", "B -> C: c!x", "C -> C"]
              b:
                states: [P, Q, R]
                transitions: ["P -> Q: c?x", "P -> R: c?x", "Q -> P", "R -> P"]
            """
        ),
        "any",
    )
    (choice,) = [f for f in report.findings if f.kind == "order_choice"]
    assert choice.subject == "a A->B + b P->Q | a A->B + b P->R"
    assert [line.states for line in choice.counterexample] == ["(the initial state) a=A b=P"]


@pytest.mark.parametrize("compiled", [False, True])
def test_a_step_errors_counterexample_names_the_steps_its_tick_fired(compiled: bool) -> None:
    """Oracle: the engine ticked by hand.  At tick 3 A's timer runs out: the round fires
    A -> B, then B -> C cannot fire (n := 2 leaves 0..1).  The finding's one line is that
    tick, with the steps the engine fired in it (A -> B), on the engine's tick and on the
    compiled one alike."""
    # seed 26: explore.py:843 known[1] -> known[2] (the compiled round's commands, not its steps)
    engine = Engine(timed_net(OVERFLOW))
    ticks = [engine.step() for _ in range(3)]
    assert [(t.fired, bool(t.errors)) for t in ticks] == [((), False), ((), False), ((0,), True)]
    network = timed_net(OVERFLOW)
    if compiled:
        compiled_tick(network)
    (finding,) = [f for f in check(network, "engine").errors if f.kind == "step_error"]
    (line,) = finding.counterexample
    assert (line.tick, line.fired) == (3, ticks[2].fired)
    assert line.steps == ((("m", "A -> B after 3 s", "t.yaml:6"),),)


def _alternatives(n: int) -> str:
    """One machine with ``n`` guard-free transitions out of A: n(n - 1)/2 order choices."""
    steps = "".join(f'      - "A -> S{i}"\n      - "S{i} -> A"\n' for i in range(n))
    states = ", ".join(["A"] + [f"S{i}" for i in range(n)])
    return f"machines:\n  m:\n    states: [{states}]\n    transitions:\n{steps}"


@pytest.mark.parametrize(("n", "warned"), [(14, 91), (15, 100)])
def test_at_most_100_order_choices_are_warned(n: int, warned: int) -> None:
    """docs/global-control.md §8 limits: at most 100 "choice resolved only by firing order"
    pairs are recorded.  14 alternatives from A are 14 x 13 / 2 = 91 pairs, each warned;
    15 are 105, of which 100 are."""
    # seed 26: explore.py:59 MAX_ORDER_CHOICES = 100 -> 99
    report = check(net(_alternatives(n)), "any")
    assert report.exhaustive
    assert len([f for f in report.findings if f.kind == "order_choice"]) == warned


TWO_CLIENT_VALUES = """
    inputs: {client: [{a: "int 0..100"}, {b: "int 0..100"}]}
    machines:
      p:
        states: [P, Q]
        vars: {x: {type: "int 0..100", initial: 50}}
        transitions: ["P -> P: a?x", "P -> Q when x < 10"]
      r:
        states: [R, S]
        vars: {y: "int 0..100"}
        transitions: ["R -> R: b?y", "R -> S when y == 42"]
    never: ["r == S"]
    """


def test_each_client_value_is_explored_with_the_values_its_own_receivers_tell_apart() -> None:
    """docs/global-control.md §8: a client value received into a variable that every
    expression only compares with constants is tried at one value per interval — the
    bounds, the initial value and c - 1, c, c + 1 of each constant c.  a goes into x (x < 10,
    initial 50): {0, 9, 10, 11, 50, 100}; b into y (y == 42, initial 0): {0, 41, 42, 43, 100}.
    The engine-mode search tries each label with its own receiver's values, not the other's
    (b = 42 reaches S) nor the whole range (101 values)."""
    # seed 26: explore.py:685 (key == label -> <, kind == "client_value" -> <) and :688
    # (x is None -> is not None), EngineExplorer._client_values
    network = net(TWO_CLIENT_VALUES)
    slot = {v.qualified: v.slot for m in network.machines for v in m.variables}
    g = explore(EngineExplorer(network), 100)  # 30 states; the whole ranges would be thousands
    assert g.exhaustive
    assert sorted({mem[slot["p.x"]] for mem in g.mems}) == [0, 9, 10, 11, 50, 100]
    assert sorted({mem[slot["r.y"]] for mem in g.mems}) == [0, 41, 42, 43, 100]
    finding = violation(TWO_CLIENT_VALUES, "engine")
    assert [line.event for line in finding.counterexample] == ["client event b = 42"]


# torque.on() — registered (commands.py) and documented (docs/global-control.md §6) — could not
# be written until this test: the parser read each part of a command name as a name, which
# refuses the keywords ('on' among them); a keyword is a verb between '.' and '(' now.
@pytest.mark.parametrize("command", ["torque.off()", "torque.on()"])
@pytest.mark.parametrize("mode", ["any", "engine"])
def test_torque_commands_leave_a_playing_motion_running(command: str, mode: str) -> None:
    """docs/global-control.md §6: only ``motion.stop`` stops a motion (and ``ik.stop`` a
    tracking); ``torque.off()`` / ``torque.on()`` switch the joints' torque (the daemon's
    ``_output_torque`` cancels nothing), so wave still raises finished(wave) afterwards."""
    # seed 26: explore.py:326 c.name == "motion.stop" -> >= (torque.* sorts after it)
    assert_wave_finishes_after(command, mode)


def test_a_search_of_few_rounds_compiles_its_tick_at_its_1024th_state() -> None:
    """docs/global-control.md §8: the tick is compiled once the search has run 256 rounds or
    expanded 1024 states, then the search goes on on it from the next state.  The 32 s ring
    of 40 memories at 1 Hz: each Si held 32 ticks, states 32i .. 32i + 31, and 2 rounds a
    memory (go, taken by nobody, is the quiet round) — 1280 states, 80 rounds, never 256.
    State 1024 is S32's first: the switch comes before its expansion, after S0..S31's 64
    rounds; the graph is the engine's alone."""
    # seed 26: explore.py:569 COMPILE_AFTER_STATES = 1024 -> 1025 (the switch one state late)
    ex = EngineExplorer(timed_net(_ring(40, 32)))
    g = explore(ex, 10_000)
    assert (len(g.keys), ex.rounds_run) == (1280, 80)
    assert g.keys[1024][0] == ("S32",)  # type: ignore[index]
    assert ex.switched_at == 2 * 32
    reference = explore(EngineExplorer(timed_net(_ring(40, 32)), compiled=False), 10_000)
    assert g.keys == reference.keys
    assert g.succ == reference.succ


def test_a_third_goal_met_mid_round_counts_for_itself_alone() -> None:
    """As the two-goal case above, with three goals: from End every tick with go passes
    through Mid within its round (End -> Mid -> End), which meets goal 2 (m == Mid) and no
    other.  By hand: G0 and G1 are entered only from Start (home, home) and End never leaves
    {End, Mid}, so goals 0 and 1 fail from End, and goal 2 holds everywhere."""
    # seed 26: explore.py:996 sum(1 << k) -> sum(1 + k) (goal 2 alone would read as 0 and 1)
    network = timed_net(
        """
        inputs: {client: [go, home, leave]}
        machines:
          m:
            states: [Start, G0, G1, End, Mid]
            transitions: ["Start -> G0 on home", "G0 -> G1 on home", "G1 -> Start on home",
                          "Start -> End on leave", "End -> Mid on go", "Mid -> End"]
        always_can_reach: ["m == G0", "m == G1", "m == Mid"]
        """
    )
    report = check(network, "engine")
    assert report.exhaustive
    failed = [f for f in report.errors if f.kind == "always_can_reach"]
    assert [f.subject for f in failed] == ["m == G0", "m == G1"]
    for f in failed:
        assert "from m=End it can never be reached again" in f.message


def test_a_state_is_estimated_at_its_key_plus_400_bytes() -> None:
    """The memory estimate of a state is its key's bytes (explore._size: its tuples and
    frozensets two levels down) plus 400 (explore.STATE_BYTES's documented figure: "bytes
    per explored state besides its key" — index entry, parent, edge lists); with a memory
    budget the search's graph is estimated from it: two states and one edge of 150."""
    # seed 26: explore.py:63 STATE_BYTES = 400 -> 399
    ex = AnyExplorer(net(_chain(2)))
    g = explore(ex, SearchBudget(1000, memory=1e9))
    assert ex.state_bytes == _size(ex.initial()) + 400
    assert g.bytes == 2 * (_size(ex.initial()) + 400) + 1 * 150


def _client_fan(n: int) -> str:
    """S leads to each of T0..T(n-1) on its own client event: S has n successors in engine
    mode (one input a tick), each a state of its own."""
    labels = ", ".join(f"e{i}" for i in range(n))
    steps = ", ".join(f'"S -> T{i} on e{i}"' for i in range(n))
    states = ", ".join(["S"] + [f"T{i}" for i in range(n)])
    return (
        f"inputs: {{client: [{labels}]}}\nmachines:\n  m:\n    states: [{states}]\n"
        f"    transitions: [{steps}]\n"
    )


def test_an_engine_mode_expansion_looks_at_the_memory_budget_every_64_successors() -> None:
    """docs/global-control.md §8: time and memory are looked at before every expansion and
    every 64 successors within one.  In engine mode S has 100 successors (one per client
    event); with a budget of 10 states' estimate the look at the 64th stops the expansion,
    so the search never holds more than 10 + 64 states (the whole fan would be 101)."""
    # seed 26: explore.py:887 `not len(out) & 63` -> `not len(out) // 63` (never looked at)
    whole = explore(EngineExplorer(net(_client_fan(100))), 1000)
    assert whole.exhaustive
    assert len(whole.keys) == 101
    ex = EngineExplorer(net(_client_fan(100)))
    budget = SearchBudget(1000, memory=10 * (_size(ex.initial()) + STATE_BYTES))
    g = explore(ex, budget)
    assert not g.exhaustive
    assert budget.stopped.startswith("its memory budget of")
    assert len(g.keys) <= 10 + 64, len(g.keys)


QUIET_PASSES_B = """
    inputs: {client: [a, b]}
    machines:
      m:
        states: [A, B, C, D, X]
        final: [C, D, X]
        transitions: ["A -> X on a", "A -> B", "B -> D on b", "B -> C"]
    never: ["m == D"]
    """
"""With nothing arriving the round from A runs A -> B -> C; A takes only a, B only b."""


def test_an_input_a_state_within_the_quiet_round_takes_is_a_round_of_its_own() -> None:
    """docs/global-control.md §8: an input that no state the quiet round passes through
    could take is the quiet round; one that some state of it takes is not.  From A the
    quiet round passes through B, which takes b (steps that consume an input come first):
    b arriving at tick 1 leads A -> B -> D.  By hand: 4 states (A; C; X by a; D by b)."""
    # seed 26: explore.py:994 `more is not takes` -> `more >= takes` (A's {a} and B's {b},
    # neither within the other, no longer merged)
    finding = violation(QUIET_PASSES_B, "engine")
    assert [(x.tick, x.event, x.states) for x in finding.counterexample] == [
        (1, "client event b", "m=D")
    ]
    g = explore(EngineExplorer(net(QUIET_PASSES_B), compiled=False), 100)
    assert sorted(k[0] for k in g.keys) == [("A",), ("C",), ("D",), ("X",)]  # type: ignore[index]


class _Ticking:
    """A clock that advances 1 s each time it is read (the budget's only view of time)."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        self.now += 1.0
        return self.now


def test_a_time_budget_stops_a_search_its_clock_says_is_late() -> None:
    """docs/global-control.md §8: a check's time budget (max_seconds with an injected clock)
    is looked at before every expansion; when spent the search stops short and says so.  A
    300-state chain on a clock that gains 1 s per reading, with 2.5 s: stopped within a few
    expansions, "its time budget of 2.5 s"."""
    # seed 26: explore.py:109 `self.clock is not None` -> `is None`, `clock() > deadline` ->
    # `is` (the budget never spent)
    report = check(net(_chain(300)), "any", clock=_Ticking(), max_seconds=2.5)
    assert not report.exhaustive
    assert report.stopped == "its time budget of 2.5 s"
    assert report.states < 10


SENSED = """
    inputs: {{sensors: {{d: "int 0..{hi}"}}}}
    machines:
      m:
        states: [A, B]
        transitions: ["A -> B when d + 1 < 20", "B -> A"]
    """
"""d is read otherwise than by comparisons with constants (d + 1): each value is tried."""


def test_a_sensor_of_more_than_4096_values_makes_the_check_incomplete() -> None:
    """docs/global-control.md §8: a slot read otherwise than by comparisons with constants
    is enumerated, at most 4096 values; a larger one stops the check at once, naming its
    count.  d: int 0..4096 has 4097 values: the explorer tries the first 4096 and says the
    search is incomplete; the check stops after its first expansion with that reason."""
    # seed 26: explore.py:216 `t.hi - t.lo + 1` -> `t.hi - t.lo & 1` (the count never large)
    network = net(SENSED.format(hi=4096))
    (d,) = network.sensors
    ex = AnyExplorer(network)
    assert list(ex.values(d.slot, d.type, "sensor d")) == list(range(4096))
    assert ex.incomplete.startswith("sensor d (int 0..4096) has 4097 values")
    report = check(net(SENSED.format(hi=4096)), "any", 100_000)
    assert not report.exhaustive
    assert report.stopped.startswith("sensor d (int 0..4096) has 4097 values")
    assert report.stopped.endswith("only the first 4096 were: narrow its range")


def test_a_reduced_trace_is_replayed_through_the_step_whose_result_is_the_edges() -> None:
    """docs/global-control.md (symmetry): every counterexample of the reduced search is
    replayed into a real trace, each reduced step matched with the real step whose result
    is that step's canonical state.  Three fingers: Bb -> Aa spends a finger's one grip
    (g := g + 1 in 0..1), and Aa -> Cc needs another, so a finger in Aa never moves again;
    the network deadlocks once all three are in Aa — by hand, three steps.  From a real
    state several steps (event-less, all) are candidates: Bb -> Cc comes before Bb -> Aa
    but leads elsewhere; only the latter is the edge's.  The findings are the full search's."""
    # seed 26: explore.py:508 canon(t2) == target -> >= (an earlier step of a greater
    # canonical result taken for the edge's: the replay goes astray)
    text = "machines:\n" + "".join(
        f'  f{i}:\n    states: [Aa, Bb, Cc]\n    initial: Bb\n    vars: {{g: "int 0..1"}}\n'
        '    transitions: ["Aa -> Cc: g := g + 1", "Bb -> Cc", "Cc -> Aa", '
        '"Bb -> Aa: g := g + 1"]\n'
        for i in range(3)
    )
    reduced, full = check(net(text), "any"), check(net(text), "any", symmetry=False)
    assert reduced.states < full.states
    (dead,) = [f for f in reduced.errors if f.kind == "deadlock" and f.subject == "(network)"]
    assert [line.states for line in dead.counterexample] == [
        "f0=Aa f1=Bb f2=Bb",
        "f0=Aa f1=Aa f2=Bb",
        "f0=Aa f1=Aa f2=Aa",
    ]
    assert sorted((f.kind, f.subject) for f in reduced.errors) == sorted(
        (f.kind, f.subject) for f in full.errors
    )


# --- the seed-27 survivors of explore.py (wave 3) -------------------------------------------


QUIET_TAKES_MORE = """
    inputs: {client: [a, b]}
    machines:
      m:
        states: [A, B, C, D, X]
        final: [C, D, X]
        transitions: ["A -> X on a", "A -> B", "B -> D on b", "B -> X on a", "B -> C"]
    never: ["m == D"]
    """
"""With nothing arriving the round from A runs A -> B -> C; A takes a, B both a and b."""


def test_an_input_only_a_later_state_of_the_quiet_round_takes_is_a_round_of_its_own() -> None:
    """docs/global-control.md §8: an input that some state the quiet round passes through
    could take is a round of its own — also when that state takes everything an earlier
    one does and more.  From A (takes a) the quiet round passes through B (takes a and b):
    b arriving at tick 1 leads A -> B -> D.  By hand: 4 states (A; C; X by a; D by b)."""
    # seed 27: explore.py:994 `not more <= takes` -> `not more >= takes` (B's {a, b}, a
    # superset of A's {a}, no longer merged: b taken for an input nobody takes)
    finding = violation(QUIET_TAKES_MORE, "engine")
    assert [(x.tick, x.event, x.states) for x in finding.counterexample] == [
        (1, "client event b", "m=D")
    ]
    g = explore(EngineExplorer(net(QUIET_TAKES_MORE), compiled=False), 100)
    assert sorted(k[0] for k in g.keys) == [("A",), ("C",), ("D",), ("X",)]  # type: ignore[index]


REPLAYED = """
    inputs: {client: [go, {speed: "int 0..3"}], sensors: {bump: bool}}
    machines:
      m:
        states: [A, B, C, D]
        vars: {x: "int 0..3"}
        transitions:
          - {from: A, to: B, priority: 1}
          - "A -> B on go"
          - "A -> C: speed?x"
          - "C -> D when x + 1 > 2: motion.play(wave)"
          - "D -> A on finished(wave)"
          - "B -> A when bump"
    """
"""From A two steps reach B — A -> B first (priority 1, no event), then on go; A -> C takes
each speed (x is read in a sum, so all four values are tried); bump is a sensor."""


def test_the_real_step_behind_each_edge_of_an_unreduced_graph_is_the_edge_itself() -> None:
    """docs/global-control.md (symmetry): a reduced trace is replayed by finding, from the
    real state, the step with the edge's event whose result is the edge's target.  Without
    symmetry the canonical state is the real one, so for every edge of the full graph the
    step found is the edge's own: its event, its fired step, 0 ticks (the untimed search
    counts none) and the same target and running motions.  A -> B with no event comes before
    A -> B on go, whose edge must still be found as the go step; each speed value is its own
    edge, and a sensor change one with no step."""
    # seed 27: explore.py:499 `ev != event` -> `ev > event` (the earlier A -> B, event "",
    # taken for the go edge), :500 continue -> break (speed = 1..3 never tried after 0),
    # :509 `(0, ev, ...)` -> `(-1, ev, ...)`
    ex = AnyExplorer(net(REPLAYED))
    g = explore(ex, 1000)
    assert g.exhaustive
    events: set[str] = set()
    keys = cast(list[AnyState], g.keys)
    for i, key in enumerate(keys):
        for j, edge in g.succ[i]:
            target, running = keys[j]
            assert ex.real_successor(key, edge, target, running) == (edge, keys[j])
            assert ex.real_successor(key, edge, target, None) == (edge, keys[j])
            events.add(edge[1])
    assert events == {
        "",
        "client event go",
        *(f"client event speed = {v}" for v in range(4)),
        "finished(wave)",
        "sensor bump = True",
        "sensor bump = False",
    }


def _timed_chain(n: int) -> str:
    """One machine stepping S0 -> ... -> S(n-1), each step 1 s after the last (at 1 Hz)."""
    states = ", ".join(f"S{i}" for i in range(n))
    steps = ", ".join(f'"S{i} -> S{i + 1} after 1 s"' for i in range(n - 1))
    return (
        f"machines:\n  m:\n    states: [{states}]\n    final: [S{n - 1}]\n"
        f"    transitions: [{steps}]\n"
    )


def test_a_search_compiles_its_tick_once_it_has_run_256_rounds() -> None:
    """docs/global-control.md §8: an engine-mode search compiles the network's tick once it
    has run COMPILE_AFTER_ROUNDS = 256 rounds on the engine (between two states).  A chain
    of 1 s steps at 1 Hz runs one round per state (nothing can arrive; each tick's round
    fires one step, the next one's timer has only just started), so 256 rounds have run
    when state 256 is to be expanded: the switch is there, not a state earlier or later,
    and the graph is the engine's own."""
    # the constant 256 -> 255 / 257 and the `rounds_run >= at` boundary
    ex = EngineExplorer(timed_net(_timed_chain(260)))
    g = explore(ex, 1000)
    assert ex.switched_at == 256
    assert ex.tick is not None
    reference = explore(EngineExplorer(timed_net(_timed_chain(260)), compiled=False), 1000)
    assert len(g.keys) == 260
    assert g.keys == reference.keys
    assert g.succ == reference.succ


def test_a_sensor_of_exactly_4096_values_is_explored_in_full() -> None:
    """docs/global-control.md §8: a slot read otherwise than by comparisons with constants
    is enumerated, at most 4096 values: int 0..4095 has exactly 4096, all tried, and the
    search is not made incomplete (one more value would: the test above); a search of 2
    states stops at that budget only."""
    # the bound's boundary: `count > MAX_ENUMERATED_VALUES` -> `>=`, the count `+ 1` -> `+ 2`
    network = net(SENSED.format(hi=4095))
    (d,) = network.sensors
    ex = AnyExplorer(network)
    assert list(ex.values(d.slot, d.type, "sensor d")) == list(range(4096))
    assert ex.incomplete == ""
    budget = SearchBudget(2)
    g = explore(AnyExplorer(net(SENSED.format(hi=4095))), budget)
    assert budget.stopped == "its budget of 2 states"  # not the enumeration's bound
    assert len(g.keys) == 2


@pytest.mark.parametrize("mode", ["any", "engine"])
def test_a_client_notify_naming_a_tracked_frame_leaves_it_tracked(mode: str) -> None:
    """docs/global-control.md §6: only ``ik.stop`` ends IK tracking; ``client.notify(hand)``
    tells the clients something (its label happens to be the frame's name) and stops
    nothing, so finished(hand) may still come after it."""
    # seed 28: explore.py:328 c.name == "ik.stop" -> <= ("client.notify" sorts before it
    # and was taken for an ik.stop of its first argument)
    finding = violation(
        """
        machines:
          m:
            states: [A, B, C, D]
            transitions: ["A -> B: ik.track(hand, cup)", "B -> C: client.notify(hand)",
                          "C -> D on finished(hand)", "D -> D"]
        never:
          - "m == D"
        """,
        mode,
    )
    assert finding.counterexample[-1].event == "finished(hand)"
    assert finding.counterexample[-1].states == "m=D"


def test_a_motion_bounded_by_ends_within_whose_failure_alone_is_awaited_ends_in_time() -> None:
    """docs/global-control.md §4 ends_within: a bounded motion raises finished or failed at
    most its bound after it starts — also when only its failed(wave) is waited for (the
    bound applies to a motion whose end anyone awaits).  wave starts at tick 1, B's 5 s timer
    would run out at tick 6; ending within 3 s, wave always fails first, so C is never
    reached, and the latest failed(wave) comes at tick 1 + 3."""
    # the bounded motions: `finished(m) in fact_keys or failed(m) in fact_keys` (the second
    # half dropped or negated: a motion only failed(m) awaits unbounded, C reached)
    network = timed_net(
        """
        machines:
          m:
            states: [A, B, C, D]
            transitions: ["A -> B: motion.play(wave)", "B -> C after 5 s",
                          "B -> D on failed(wave)", "C -> C", "D -> D"]
        ends_within: {wave: 3 s}
        never: ["m == C"]
        """
    )
    report = check(network, "engine")
    assert report.exhaustive
    assert [f.kind for f in report.errors] == []
    late = timed_net(
        """
        machines:
          m:
            states: [A, B, D]
            transitions: ["A -> B: motion.play(wave)", "B -> D on failed(wave)", "D -> D"]
        ends_within: {wave: 3 s}
        whenever: ["m == B then m == D within 2 s"]
        """
    )
    (finding,) = [f for f in check(late, "engine").errors if f.kind == "response"]
    assert finding.counterexample[-1].event == "failed(wave)"
    assert finding.counterexample[-1].tick == 1 + 3


def test_a_time_budget_runs_out_its_seconds_after_the_check_began() -> None:
    """``SearchBudget(seconds=s, clock=c)``: the budget is spent once ``c()`` passes the
    start plus ``s`` — not before (at the start, or at any time up to it), not never — and
    the report names it.  A stepped clock: the instants are exact."""
    # seed 29: explore.py:98 'deadline = clock() + seconds' -> 'clock() // seconds'
    now = [1000.0]
    budget = SearchBudget(10**6, 2.5, None, lambda: now[0])
    for t in (1000.0, 1001.0, 1002.5):
        now[0] = t
        assert not budget.out_of_time(), t
    assert budget.stopped == ""
    now[0] = 1002.5 + 1e-9
    assert budget.out_of_time()
    assert budget.stopped == "its time budget of 2.5 s"
