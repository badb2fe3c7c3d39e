"""Composition cases the mutation run (tests/bench/mutation_run.py, seed 23) found unchecked:
a value received into a variable of each type, a bool constant received, a send on an output
channel, and a label that several machines share.

Oracle: docs/global-control.md — ``c?y`` receives into ``y`` the value sent (a float variable
takes an int or a float, a bool one a bool); ``c?true`` only that value; ``c!m`` on a channel
listed under ``outputs:`` is a command to the environment, which needs no receiver; a label
several machines use fires in all of them together (shared event) and is no local event; a
send on a mistyped channel is refused with the output channel it was meant for as the hint; a
send and its receive that each need their own input are named with both (one step consumes
at most one).  Then (seed-26 session) what the fast set did not reach: each channel refusal at
the first transition that breaks the rule (ESM.md "Objects": one sender machine, one receiver
machine, an open channel bound to the environment — client inputs in, outputs out), a
constant received from an enum or a float sender (equal values meet, others never; one the
sender's type cannot hold is refused), a client value received as a constant (``speed?2``),
and a client value received only into a range that holds the client's; and the seed-26
survivors: a channel from a later-declared machine to an earlier one, and priority first in
the firing order; and the seed-27 survivors: any two explicit priorities (negative ones too)
and a rendezvous's priority being its higher side's.
Networks small enough to follow by hand: each reaches the state a ``never:`` forbids by one
path, so the checker must report it.
"""

from __future__ import annotations

import textwrap

import pytest

from motiond.controllers.config_source import ConfigError
from motiond.controllers.esm import Network, load_network_text
from motiond.controllers.esm.checker import check
from motiond.controllers.esm.engine import ClientEvent, Engine


def net(text: str) -> Network:
    return load_network_text(textwrap.dedent(text), "t.yaml")


def reached(network: Network, mode: str = "any") -> bool:
    """The ``never:`` state is reached (the check is exhaustive)."""
    report = check(network, mode)
    assert report.exhaustive
    return any(f.kind == "invariant" for f in report.errors)


@pytest.mark.parametrize(
    ("sent", "sent_init", "into"),
    [("float", "0.5", "float"), ("int 0..3", "2", "float"), ("bool", "true", "bool"),
     ("int 0..3", "2", "int 0..3")],
)  # fmt: skip
def test_a_value_is_received_into_a_variable_of_a_type_that_takes_it(
    sent: str, sent_init: str, into: str
) -> None:
    init = {"float": "0.0", "bool": "false", "int 0..3": "0"}[into]
    network = net(
        f"""
        machines:
          a:
            states: [A, B]
            vars: {{x: {{type: "{sent}", initial: {sent_init}}}}}
            transitions: ["A -> B: c!x", "B -> B"]
          b:
            states: [P, Q]
            vars: {{y: {{type: "{into}", initial: {init}}}}}
            transitions: ["P -> Q: c?y", "Q -> Q"]
        never:
          - "b == Q"
        """
    )
    assert reached(network)


@pytest.mark.parametrize("mode", ["any", "engine"])
def test_a_bool_constant_is_received_from_a_bool_sender(mode: str) -> None:
    network = net(
        """
        machines:
          a:
            states: [A, B]
            vars: {x: {type: bool, initial: true}}
            transitions: ["A -> B: c!x", "B -> B"]
          b:
            states: [P, Q]
            transitions: ["P -> Q: c?true", "Q -> Q"]
        never:
          - "b == Q"
        """
    )
    assert reached(network, mode)


@pytest.mark.parametrize("mode", ["any", "engine"])
def test_a_send_on_an_output_channel_needs_no_receiver(mode: str) -> None:
    network = net(
        """
        outputs: [lamp]
        machines:
          a:
            states: [A, B]
            transitions: ["A -> B: lamp!lit", "B -> B"]
        never:
          - "a == B"
        """
    )
    assert reached(network, mode)


def test_a_label_two_machines_share_is_no_local_event() -> None:
    network = net(
        """
        machines:
          a:
            states: [A, B]
            transitions: ["A -> B on step", "B -> B"]
          b:
            states: [P, Q]
            transitions: ["P -> Q on step", "Q -> Q"]
        never:
          - "a == B and b == P"
        """
    )
    assert not any("local event" in w for w in network.warnings), network.warnings
    assert not reached(network)  # they move together: never one without the other


def test_a_send_on_a_mistyped_channel_is_refused_naming_the_output_it_was_meant_for() -> None:
    with pytest.raises(ConfigError, match=r"dangling open channel 'lmap'.*did you mean 'lamp'"):
        net(
            """
            outputs: [lamp]
            machines:
              a:
                states: [A, B]
                transitions: ["A -> B: lmap!lit", "B -> B"]
            """
        )


def test_a_rendezvous_whose_sides_need_two_inputs_is_named_with_both() -> None:
    # docs/global-control.md: one step consumes at most one input; a send and its receive
    # that each wait for their own client event never fire: the loader says which inputs.
    network = net(
        """
        inputs: {client: [go, stop]}
        machines:
          a:
            states: [A, B]
            transitions: ["A -> B on go: c!lift", "B -> B"]
          b:
            states: [P, Q]
            transitions: ["P -> Q on stop: c?lift", "Q -> Q"]
        """
    )
    (warning,) = network.warnings
    assert "would fire together but each needs its own input (go, stop)" in warning
    assert "a: A -> B on go: c!lift (t.yaml:6) + b: P -> Q on stop: c?lift (t.yaml:9)" in warning


# --- the seed-24 survivors of compose.py (issue 20 point 7) --------------------------------


def test_a_local_event_is_warned_at_its_own_transition() -> None:
    # docs/global-control.md: a label only one machine uses (and no client sends) is a local
    # event, which fires by itself; the warning names that transition's line and machine.
    network = net(
        """
        machines:
          a:
            states: [A, B]
            transitions: ["A -> B", "B -> A"]
          b:
            states: [P, Q]
            transitions: ["P -> Q on poke", "Q -> P"]
        """
    )
    (warning,) = network.warnings
    assert warning.startswith("t.yaml:8: 'on poke' is a local event of b"), warning


def test_a_misspelt_client_event_is_refused_at_its_own_transition() -> None:
    # A local event whose label is close to a client event's is taken for a typo: refused at
    # the transition that uses it, with the client event meant.
    with pytest.raises(
        ConfigError,
        match=r"^t\.yaml:9: .*'on stopp': 'stopp' is no client event; did you mean 'stop'",
    ):
        net(
            """
            inputs: {client: [stop]}
            machines:
              a:
                states: [A, B]
                transitions: ["A -> B", "B -> A"]
              b:
                states: [P, Q]
                transitions: ["P -> Q on stopp", "Q -> P"]
            """
        )


def test_a_constant_sent_that_no_receiver_takes_is_refused() -> None:
    # docs/global-control.md: c!x and c?x rendezvous only on equal values; b takes only lift
    # on c, so a's c!drop could never fire: refused at the line, naming what b receives.
    with pytest.raises(
        ConfigError, match=r"c!drop: b never receives 'drop' on 'c'.*\(it receives: lift\)"
    ):
        net(
            """
            machines:
              a:
                states: [A, B]
                transitions: ["A -> B: c!lift", "B -> A: c!drop"]
              b:
                states: [P, Q]
                transitions: ["P -> Q: c?lift", "Q -> P"]
            """
        )


RECEIVE_AND_ASSIGN = """
    machines:
      a:
        states: [A, B]
        vars: {x: {type: "int 0..3", initial: 2}}
        transitions: ["A -> B: c!x", "B -> B"]
      b:
        states: [P, Q]
        vars: {y: "int 0..3", z: "int 0..3"}
        transitions: ["P -> Q: c?y; {assign} := 1", "Q -> Q"]
    never:
      - "b == Q and b.y == 2 and b.z == 1"
    """


def test_a_step_may_receive_into_one_variable_and_assign_another() -> None:
    network = net(RECEIVE_AND_ASSIGN.replace("{assign}", "z"))
    assert reached(network)


def test_a_variable_both_received_and_assigned_in_one_step_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"b\.y is both assigned and received in one step"):
        net(RECEIVE_AND_ASSIGN.replace("{assign}", "y"))


@pytest.mark.parametrize(("wanted", "meets"), [(1, True), (2, False)])
@pytest.mark.parametrize("mode", ["any", "engine"])
def test_a_constant_received_from_a_computed_send_meets_only_that_value(
    wanted: int, meets: bool, mode: str
) -> None:
    # docs/global-control.md: c?2 takes only the value 2.  a counts n from 0 to 1 and then
    # sends it (c!n, computed when the step fires): c?1 meets it, c?2 never can.
    network = net(
        f"""
        machines:
          a:
            states: [A, B]
            vars: {{n: "int 0..3"}}
            transitions: ["A -> A when n < 1: n := n + 1", "A -> B when n == 1: c!n", "B -> B"]
          b:
            states: [P, Q]
            transitions: ["P -> Q: c?{wanted}", "Q -> Q"]
        never:
          - "b == Q"
        """
    )
    assert reached(network, mode) is meets


def test_the_copies_of_a_composite_states_timer_share_one_counter() -> None:
    # docs/global-control.md "Composite states": a timer on a transition leaving a composite
    # state counts from entering it, the copies (one per leaf) sharing one counter.  Lit ->
    # Lit after 2 s re-enters Lit at Lit.Dim at ticks 2, 4, ... (1 Hz); with up at tick 3 the
    # lamp is in Lit.Bright for one tick, re-entered 2 s after tick 2, at tick 4 — not at
    # once, as a counter of its own in Lit.Bright (counting since tick 1) would have it.
    network = load_network_text(
        textwrap.dedent(
            """
            inputs: {client: [up]}
            machines:
              lamp:
                states: [Idle, Lit]
                initial: Lit
                composite:
                  Lit:
                    states: [Dim, Bright]
                    transitions: ["Dim -> Bright on up", "Bright -> Bright"]
                transitions:
                  - "Lit -> Lit after 2s"
            """
        ),
        "t.yaml",
        rate_hz=1.0,
    )
    engine = Engine(network)
    states = [
        engine.step([ClientEvent("up")] if tick == 3 else []).snapshot.states["lamp"]
        for tick in range(1, 7)
    ]
    assert states == ["Lit.Dim", "Lit.Dim", "Lit.Bright", "Lit.Dim", "Lit.Dim", "Lit.Dim"]
    assert len(engine.timer_counts) == 1  # one counter for both copies


def test_a_dangling_channel_is_refused_with_the_connected_channel_it_was_meant_for() -> None:
    # a sends and b receives lift; c receives lfit, which nobody sends: the hint names lift
    # (every channel of the network is a candidate, connected ones too).
    with pytest.raises(ConfigError, match=r"dangling open channel 'lfit'.*did you mean 'lift'"):
        net(
            """
            machines:
              a:
                states: [A, B]
                transitions: ["A -> B: lift!up", "B -> B"]
              b:
                states: [P, Q]
                transitions: ["P -> Q: lift?up", "Q -> Q"]
              c:
                states: [X, Y]
                transitions: ["X -> Y: lfit?up", "Y -> Y"]
            """
        )


def test_a_channel_with_two_receivers_is_refused_at_the_second_naming_the_first() -> None:
    # docs/global-control.md: a channel connects one sender to one receiver.  b (line 8) and
    # c (line 11) both receive lift: refused at c's line, naming b and its line first.
    with pytest.raises(ConfigError) as info:
        net(
            """
            machines:
              a:
                states: [A, B]
                transitions: ["A -> B: lift!up", "B -> B"]
              b:
                states: [P, Q]
                transitions: ["P -> Q: lift?up", "Q -> Q"]
              c:
                states: [X, Y]
                transitions: ["X -> Y: lift?up", "Y -> Y"]
            """
        )
    assert info.value.line == 11
    assert "channel 'lift' has two receivers, b (line 8) and c;" in info.value.problem


def test_a_value_received_on_a_plain_client_event_is_refused_at_the_first_receive() -> None:
    # go is a client event without a value: 'go?x' is refused, at the first transition that
    # writes it (line 8, not the second's line 9), with the form to use.
    with pytest.raises(ConfigError) as info:
        net(
            """
            inputs: {client: [go]}
            machines:
              m:
                states: [A, B, C]
                vars: {x: bool}
                transitions:
                  - "A -> B: go?x"
                  - "B -> C: go?x"
                  - "C -> C"
            """
        )
    assert "client event 'go' carries no value: write 'on go' instead of 'go?…'" in str(info.value)
    assert info.value.line == 8


def _synchronised(machines: int, plain: int) -> str:
    """``machines`` machines with two transitions each on the shared event go, and a machine
    of ``plain`` transitions on no event."""
    text = "machines:\n"
    for i in range(machines):
        text += f'  m{i}:\n    states: [A, B]\n    transitions: ["A -> B on go", "B -> A on go"]\n'
    states = ", ".join(f"P{i}" for i in range(plain))
    steps = ", ".join(f'"P{i} -> P{(i + 1) % plain}"' for i in range(plain))
    return text + f"  p:\n    states: [{states}]\n    transitions: [{steps}]\n"


def test_composing_gives_up_past_10000_combinations() -> None:
    # docs/global-control.md §8 limits: composing synchronised steps gives up past 10 000
    # combinations.  By hand: each of the 18 transitions on go (9 machines x 2) starts a
    # search that picks one of 2 transitions in each of the 8 other machines in turn,
    # 1 + 2 + ... + 2^8 = 511 partial combinations, 9198 in all; each of p's transitions
    # tries 1.  With 802 of them the composition tries 10 000 and loads; with 803 it is
    # refused.
    network = load_network_text(_synchronised(9, 802), "sync.yaml")
    assert len(network.steps) == 512 + 802  # every choice of 9 transitions on go, and p's
    with pytest.raises(ConfigError, match=r"takes more than 10000 combinations"):
        load_network_text(_synchronised(9, 803), "sync.yaml")


# --- seed-26 session: what the fast set did not reach, and where each refusal points -------


def refused(text: str) -> ConfigError:
    """The loader's refusal of ``text`` (a ConfigError naming t.yaml and a line)."""
    with pytest.raises(ConfigError, match=r"^t\.yaml:\d+: ") as info:
        net(text)
    return info.value


def _one_machine_using_twice(action: str, head: str = "", vars_: str = "") -> str:
    """One machine a whose A -> B and B -> C both do ``action`` (then C -> C), after the
    top-level ``head`` line and with a ``vars:`` line when given: the refusal must be at the
    first of the two (line 6 with neither line; one more with each)."""
    top = f"\n{head}\n" if head else "\n"  # a blank first line, as a triple-quoted text
    declared = f"    vars: {vars_}\n" if vars_ else ""
    return (
        f"{top}machines:\n  a:\n    states: [A, B, C]\n{declared}    transitions:\n"
        f'      - "A -> B: {action}"\n      - "B -> C: {action}"\n      - "C -> C"\n'
    )


@pytest.mark.parametrize(
    ("text", "line", "problem"),
    [
        (  # sender = receiver, two receives: at the first (line 7), not the second
            """
            machines:
              a:
                states: [A, B, C]
                transitions:
                  - "A -> B: c!go"
                  - "B -> C: c?go"
                  - "C -> A: c?go"
            """,
            7,
            "a: in 'B -> C: c?go': channel 'c' is sent and received by the same machine a; "
            "there is no communication inside one machine (use a variable)",
        ),
        (  # a machine sending on a client input, twice: at the first send
            """
            inputs: {client: [{speed: "int 0..3"}]}
            machines:
              a:
                states: [A, B, C]
                transitions:
                  - "A -> B: speed!1"
                  - "B -> C: speed!2"
                  - "C -> C"
            """,
            7,
            "a: in 'A -> B: speed!1': 'speed' is a client input: only the environment sends "
            "on it",
        ),
        (  # a machine receiving on an output channel, twice: at the first receive
            _one_machine_using_twice("lamp?v", "outputs: [lamp]", "{v: bool}"),
            8,
            "a: in 'A -> B: lamp?v': 'lamp' is an output to the environment: no machine "
            "receives on it",
        ),
        (  # a dangling send, twice: at the first
            _one_machine_using_twice("c!go"),
            6,
            "a: in 'A -> B: c!go': dangling open channel 'c': a sends on it but no machine "
            "receives it and it is not listed under outputs:",
        ),
        (  # a dangling receive, twice: at the first
            _one_machine_using_twice("c?v", vars_="{v: bool}"),
            7,
            "a: in 'A -> B: c?v': dangling open channel 'c': a receives on it but no machine "
            "sends on it and it is not a client input (inputs: client:)",
        ),
    ],
    ids=["same-machine", "send-on-client", "receive-on-output", "dangling-send",
         "dangling-receive"],
)  # fmt: skip
def test_a_channel_refusal_points_to_the_first_transition_that_uses_it(
    text: str, line: int, problem: str
) -> None:
    """docs/global-control.md / ESM.md "Objects": a channel is one-way, between two
    machines, and an open one is bound to the environment (client inputs in, outputs out).
    Each refusal is at the first transition (in file order) that breaks the rule."""
    # seed 26 (coverage): compose.py:168-170 ([0] of the receivers), :175-176 (a send on a
    # client input), :186-187 (a receive on an output), :192, :200 (the first of two)
    error = refused(text)
    assert error.line == line
    assert error.problem.endswith(problem), error.problem


ENUM_SENT = """
    machines:
      a:
        states: [A, B]
        vars: {d: {type: [Down, Up], initial: Up}}
        transitions: ["A -> B: c!d", "B -> B"]
      b:
        states: [P, Q]
        transitions: ["P -> Q: c?{const}", "Q -> Q"]
    never: ["b == Q"]
    """


@pytest.mark.parametrize("mode", ["any", "engine"])
def test_a_constant_received_from_an_enum_variable_meets_its_value(mode: str) -> None:
    """docs/global-control.md: ``c?Up`` takes only Up; a sends its enum d, which is Up:
    the rendezvous fires.  ``c?Down`` loads (Down is one of d's values) but never meets."""
    # seed 26 (coverage): compose.py:70, _may_equal of an enum sent and a constant received
    assert reached(net(ENUM_SENT.replace("{const}", "Up")), mode)
    assert not reached(net(ENUM_SENT.replace("{const}", "Down")), mode)


def test_a_constant_an_enum_variable_cannot_hold_is_refused() -> None:
    """``c?Left`` where a sends an enum of Down and Up: Left can never come, refused at b's
    receive (line 9), naming the sender."""
    # seed 26 (coverage): compose.py:70, the constant not among the enum's values
    error = refused(ENUM_SENT.replace("{const}", "Left"))
    assert error.line == 9
    assert error.problem.endswith("c?Left: a never sends 'Left' on 'c'"), error.problem


FLOAT_SENT = """
    machines:
      a:
        states: [A, B]
        vars: {x: {type: float, initial: 1.0}}
        transitions: ["A -> B: c!x", "B -> B"]
      b:
        states: [P, Q]
        transitions: ["P -> Q: c?{const}", "Q -> Q"]
    never: ["b == Q"]
    """


@pytest.mark.parametrize(("const", "meets"), [("1", True), ("1.0", True), ("2", False)])
@pytest.mark.parametrize("mode", ["any", "engine"])
def test_a_number_received_from_a_float_variable_meets_an_equal_value(
    const: str, meets: bool, mode: str
) -> None:
    """A float sent (x = 1.0) meets ``c?1`` and ``c?1.0`` (equal numbers), never ``c?2``;
    a number may be received from a float sender (it loads either way)."""
    # seed 26 (coverage): compose.py:75, _may_equal of a float sent and a number received
    assert reached(net(FLOAT_SENT.replace("{const}", const)), mode) is meets


def test_a_bool_constant_received_from_a_float_variable_is_refused() -> None:
    """A float never equals a bool: ``c?true`` from a float sender is refused at line 9."""
    # seed 26 (coverage): compose.py:75, not isinstance(rconst, bool)
    error = refused(FLOAT_SENT.replace("{const}", "true"))
    assert error.line == 9
    assert "a never sends True on 'c'" in error.problem, error.problem


@pytest.mark.parametrize("mode", ["any", "engine"])
def test_a_client_value_received_as_a_constant_takes_only_that_value(mode: str) -> None:
    """docs/global-control.md §5: ``speed?2`` takes only the value 2.  The one way to B is
    speed = 2; in engine mode the counterexample's input is that client event."""
    # seed 26 (coverage): compose.py:409 -> 430, a client value received into no variable
    report = check(
        net(
            """
            inputs: {client: [{speed: "int 0..3"}]}
            machines:
              m:
                states: [A, B]
                transitions: ["A -> B: speed?2", "B -> B"]
            never: ["m == B"]
            """
        ),
        mode,
    )
    assert report.exhaustive
    (finding,) = [f for f in report.errors if f.kind == "invariant"]
    assert [line.event for line in finding.counterexample] == ["client event speed = 2"]
    if mode == "engine":
        assert finding.counterexample[0].inputs == (ClientEvent("speed", 2),)


@pytest.mark.parametrize(
    ("sent", "into", "loads"),
    [("int 0..3", "int 0..3", True), ("int 1..2", "int 0..3", True),
     ("int 0..3", "int 1..3", False), ("int 0..4", "int 0..3", False)],
)  # fmt: skip
def test_a_client_value_is_received_only_into_a_range_that_holds_it(
    sent: str, into: str, loads: bool
) -> None:
    """docs/global-control.md §5: a client value received into a variable must fit its range
    (the client may send any value of its type): the same or a narrower range loads; one
    reaching below or above the variable's is refused, naming both types."""
    # seed 26: compose.py:412-423, the narrower test's bounds (< and > at equal bounds)
    text = f"""
        inputs: {{client: [{{speed: "{sent}"}}]}}
        machines:
          m:
            states: [A, B]
            vars: {{v: "{into}"}}
            transitions: ["A -> B: speed?v", "B -> B"]
        """
    if loads:
        assert len(net(text).steps) == 2
        return
    error = refused(text)
    assert error.line == 7
    assert error.problem.endswith(f"client input 'speed' carries {sent} but m.v is {into}")


@pytest.mark.parametrize("mode", ["any", "engine"])
def test_a_channel_from_a_later_machine_to_an_earlier_one_connects_them(mode: str) -> None:
    """ESM.md "Objects": a channel connects one sender machine to one receiver machine,
    never the same one — in either declaration order.  b (declared first) receives what a
    (declared second) sends: the rendezvous fires, b reaches Q."""
    # seed 26: compose.py:166 s_machines == r_machines -> >= ([1] >= [0]: taken for one machine)
    network = net(
        """
        machines:
          b:
            states: [P, Q]
            transitions: ["P -> Q: c?lift", "Q -> Q"]
          a:
            states: [A, B]
            transitions: ["A -> B: c!lift", "B -> B"]
        never:
          - "b == Q"
        """
    )
    assert reached(network, mode)


def test_the_step_of_higher_priority_fires_first() -> None:
    """ESM.md "One tick": the round fires the first enabled step in a fixed order, higher
    explicit priority first.  A -> B and A -> C (priority 1) are both enabled in A: the
    engine's first tick takes A -> C, though A -> B is declared first."""
    # seed 26: compose.py:321 -step["priority"] -> step["priority"] (lower priority first)
    network = net(
        """
        machines:
          m:
            states: [A, B, C]
            transitions:
              - "A -> B"
              - {from: A, to: C, priority: 1}
              - "B -> B"
              - "C -> C"
        """
    )
    assert [s.label for s in network.steps][:2] == ["m A->C", "m A->B"]
    assert Engine(network).step().snapshot.states["m"] == "C"


@pytest.mark.parametrize("mode", ["any", "engine"])
def test_every_transition_on_a_channel_takes_part_in_its_rendezvous(mode: str) -> None:
    """docs/global-control.md: each matching send and receive on a channel fire together.
    a sends up on lift twice (A -> B, B -> C), b takes it twice (P -> Q, Q -> P): two
    rendezvous in a row bring a to C.  The channel's name is written in four places (four
    strings, equal but not one object): each is the same channel."""
    # seed 26: compose.py:451 s[0] == c -> is, :452 r[0] == c -> is (a one-letter channel
    # name is one cached string object, so c!/c? tests cannot tell them apart)
    network = net(
        """
        machines:
          a:
            states: [A, B, C]
            transitions: ["A -> B: lift!up", "B -> C: lift!up", "C -> C"]
          b:
            states: [P, Q]
            transitions: ["P -> Q: lift?up", "Q -> P: lift?up"]
        never:
          - "a == C"
        """
    )
    assert len(network.steps) == 2 * 2 + 1  # each send with each receive, and C -> C
    assert reached(network, mode)


@pytest.mark.parametrize("mode", ["any", "engine"])
def test_a_machine_receiving_on_two_channels_takes_each_from_its_own_sender(mode: str) -> None:
    """ESM.md "Steps": a send and its matching receive fire as one step.  r receives on a
    (from x) and then on b (from y): the a-rendezvous involves neither y nor a receive on
    b, and fires; then the b one, and r reaches R2."""
    # seed 26: compose.py:445 r[0] == c -> <= (r's receive on a taken for one on b: the
    # a-rendezvous dropped for want of b's sender)
    network = net(
        """
        machines:
          x:
            states: [X0, X1]
            transitions: ["X0 -> X1: a!go", "X1 -> X1"]
          y:
            states: [Y0, Y1]
            transitions: ["Y0 -> Y1: b!go", "Y1 -> Y1"]
          r:
            states: [R0, R1, R2]
            transitions: ["R0 -> R1: a?go", "R1 -> R2: b?go", "R2 -> R2"]
        never:
          - "r == R2"
        """
    )
    assert reached(network, mode)


def test_a_step_that_consumes_an_input_fires_before_one_declared_earlier() -> None:
    """ESM.md "One tick": at equal priority, steps that consume an input come first (so a
    stop pre-empts a command decided in the same tick), then declaration order.  In A both
    A -> B (declared first, no input) and A -> C on stop are enabled when stop arrives: the
    engine takes A -> C; with nothing arriving, A -> B."""
    # seed 26: compose.py:322 `0 if step["input"] is not None else 1` -> `... else 0`
    text = """
        inputs: {client: [stop]}
        machines:
          m:
            states: [A, B, C]
            transitions: ["A -> B", "A -> C on stop", "B -> B", "C -> C"]
        """
    assert Engine(net(text)).step([ClientEvent("stop")]).snapshot.states["m"] == "C"
    assert Engine(net(text)).step().snapshot.states["m"] == "B"


@pytest.mark.parametrize(
    "text",
    [
        """
        inputs: {client: [go, stop]}
        machines:
          s:
            states: [S0, S1, S2]
            transitions: ["S0 -> S1: a!m", "S0 -> S2 on go: b!m", "S1 -> S1", "S2 -> S2"]
          r:
            states: [R0, R1]
            transitions: ["R0 -> R1 on stop: a?m", "R1 -> R1"]
          q:
            states: [Q0, Q1]
            transitions: ["Q0 -> Q1: b?m", "Q1 -> Q1"]
        """,
        """
        inputs: {client: [go, stop]}
        machines:
          x:
            states: [X0, X1]
            transitions: ["X0 -> X1: a!m", "X1 -> X1"]
          s:
            states: [S0, S1]
            transitions: ["S0 -> S1 on go: b!m", "S1 -> S1"]
          r:
            states: [R0, R1, R2]
            transitions: ["R0 -> R1 on stop: a?m", "R0 -> R2: b?m", "R1 -> R1", "R2 -> R2"]
        """,
    ],
    ids=["sender-of-two-channels", "receiver-of-two-channels"],
)
def test_a_receive_pairs_only_with_a_send_on_its_own_channel(text: str) -> None:
    """ESM.md "Steps": a send ``c!m`` and a receive ``c?r`` on one channel fire together.
    A machine on two channels (a and b): each of its transitions pairs only with the partner
    on the same channel.  Here the a-pair waits for stop and the b-pair for go; a pairing
    across channels would join both inputs in one step, which the loader warns about ("each
    needs its own input") — each rendezvous has one input, so there is no warning, and
    two steps pair a send with its receive."""
    # seed 26: compose.py:277 s[0] == key -> >= (a receive on a pairs with a send on b),
    # :275 r[0] == key -> < (a send on b pairs with a receive on a)
    network = net(text)
    assert network.warnings == ()
    paired = [s for s in network.steps if len(s.members) == 2]
    assert len(paired) == 2


@pytest.mark.parametrize("mode", ["any", "engine"])
def test_an_enum_is_received_into_an_enum_with_more_values(mode: str) -> None:
    """docs/global-control.md: ``c?y`` receives into y the value sent, when y's type takes
    every value the sender's may hold: Down/Up sent into a Down/Up/Left variable loads, and
    the value arrives (b.y == Up)."""
    # seed 26: compose.py:58 set(sent.values) <= set(var_type.values) -> == (refused)
    network = net(
        """
        machines:
          a:
            states: [A, B]
            vars: {x: {type: [Down, Up], initial: Up}}
            transitions: ["A -> B: c!x", "B -> B"]
          b:
            states: [P, Q]
            vars: {y: {type: [Down, Up, Left], initial: Left}}
            transitions: ["P -> Q: c?y", "Q -> Q"]
        never:
          - "b == Q and b.y == Up"
        """
    )
    assert reached(network, mode)


# --- the seed-27 survivors of compose.py (wave 3) -------------------------------------------


@pytest.mark.parametrize(("low", "high"), [(1, 2), (-1, 0), (-3, -2)])
def test_of_two_explicit_priorities_the_higher_fires_first(low: int, high: int) -> None:
    """ESM.md "One tick": the round fires the first enabled step in a fixed order, higher
    explicit priority first — any two integers, not only 0 against the rest.  A -> B
    (priority ``low``, declared first) and A -> C (``high``) are both enabled in A: the
    engine's first tick takes A -> C."""
    # seed 27: compose.py:321 -step["priority"] -> not step["priority"] (1 and 2 both
    # "not" to False: declaration order decides; -1 sorts after 0)
    network = net(
        f"""
        machines:
          m:
            states: [A, B, C]
            transitions:
              - {{from: A, to: B, priority: {low}}}
              - {{from: A, to: C, priority: {high}}}
              - "B -> B"
              - "C -> C"
        """
    )
    from_a = [s.label for s in network.steps if s.label.startswith("m A->")]
    assert from_a == ["m A->C", "m A->B"]
    assert Engine(network).step().snapshot.states["m"] == "C"


def test_a_rendezvous_fires_with_the_higher_priority_of_its_two_sides() -> None:
    """ESM.md "One tick": a step's priority is the highest of its members' (a rendezvous
    is one step of two transitions).  In a's A both A -> B (priority 1, alone) and the
    rendezvous A -> C with b's P -> Q (b's side has priority 2) are enabled: the engine's
    first tick fires the rendezvous, a reaches C and b Q."""
    network = net(
        """
        machines:
          a:
            states: [A, B, C]
            transitions:
              - {from: A, to: B, priority: 1}
              - "A -> C: c!go"
              - "B -> B"
              - "C -> C"
          b:
            states: [P, Q]
            transitions:
              - {from: P, to: Q, do: "c?go", priority: 2}
              - "Q -> Q"
        """
    )
    states = Engine(network).step().snapshot.states
    assert (states["a"], states["b"]) == ("C", "Q")


@pytest.mark.parametrize(
    ("sent", "sent_init", "into", "into_init"),
    [("float", "0.5", "int 0..3", "0"), ("bool", "true", "int 0..3", "0"),
     ("int 0..3", "2", "bool", "false"), ("float", "0.5", "bool", "false"),
     ("bool", "true", "float", "0.0"), ("int 0..3", "2", "[Down, Up]", "Up"),
     ("[Down, Up]", "Up", "int 0..3", "0"), ("[Down, Up]", "Up", "float", "0.0"),
     ("[Down, Up]", "Up", "bool", "false")],
)  # fmt: skip
def test_a_value_received_into_a_variable_of_a_type_that_cannot_take_it_is_refused(
    sent: str, sent_init: str, into: str, into_init: str
) -> None:
    """docs/global-control.md: ``c?y`` receives into y the value sent, so y's type must take
    every value the sender's may hold: an int takes ints only, a float ints and floats, a
    bool bools, an enum the values of an enum within it.  Each other pair is refused at the
    receive, naming the sender's type and line and the variable's type."""
    # compose.py:_accepts, each isinstance of the variable's type and of the sent one
    error = refused(
        f"""
        machines:
          a:
            states: [A, B]
            vars: {{x: {{type: "{sent}", initial: {sent_init}}}}}
            transitions: ["A -> B: c!x", "B -> B"]
          b:
            states: [P, Q]
            vars: {{y: {{type: "{into}", initial: {into_init}}}}}
            transitions: ["P -> Q: c?y", "Q -> Q"]
        """
    )
    assert error.line == 10  # b's receive; a's send is on line 6
    assert error.problem.endswith(f"channel 'c': a sends {sent} (line 6) but b.y is {into}"), (
        error.problem
    )


@pytest.mark.parametrize(
    ("sent", "init", "const", "outcome"),
    [("int 0..3", "1", "1", "meets"), ("int 0..3", "1", "2", "never"),
     ("int 0..3", "1", "true", "refused"), ("int 0..3", "1", "1.5", "refused"),
     ("bool", "true", "true", "meets"), ("bool", "true", "false", "never"),
     ("bool", "true", "1", "refused")],
)  # fmt: skip
def test_a_constant_received_from_an_int_or_bool_variable_meets_only_its_kind(
    sent: str, init: str, const: str, outcome: str
) -> None:
    """ESM.md "Steps": ``c?k`` fires with the send only when the value sent equals k, so k
    must be a value the sender's type can hold: an int variable (x = 1) meets ``c?1``, not
    ``c?2`` (loads, never fires); ``c?true`` and ``c?1.5`` are no int and are refused; a
    bool variable (x = true) meets ``c?true``, not ``c?false``; ``c?1`` is no bool."""
    # compose.py:_may_equal, the bool and int branches (a bool is no int here)
    text = f"""
        machines:
          a:
            states: [A, B]
            vars: {{x: {{type: "{sent}", initial: {init}}}}}
            transitions: ["A -> B: c!x", "B -> B"]
          b:
            states: [P, Q]
            transitions: ["P -> Q: c?{const}", "Q -> Q"]
        never: ["b == Q"]
        """
    if outcome == "refused":
        error = refused(text)
        assert error.line == 9  # b's receive
        assert "a never sends" in error.problem, error.problem
    else:
        assert reached(net(text)) is (outcome == "meets")


def test_a_channel_with_two_senders_is_refused_at_the_second_naming_the_first() -> None:
    """ESM.md "Objects": a channel connects one sender machine to one receiver machine.  a
    and b both send on lift: refused at b's send (line 8), naming a and a's line (5)."""
    # compose.py:146-155, the first two of the sorted sender machines
    error = refused(
        """
        machines:
          a:
            states: [A, B]
            transitions: ["A -> B: lift!up", "B -> B"]
          b:
            states: [A, B]
            transitions: ["B -> B", "A -> B: lift!up"]
          r:
            states: [P, Q]
            transitions: ["P -> Q: lift?up", "Q -> Q"]
        """
    )
    assert error.line == 8
    assert error.problem.endswith(
        "channel 'lift' has two senders, a (line 5) and b; a channel connects one sender to "
        "one receiver"
    ), error.problem
