"""Composition cases the mutation run (tests/bench/mutation_run.py, seed 23) found unchecked:
a value received into a variable of each type, a bool constant received, a send on an output
channel, and a label that several machines share.

Oracle: docs/global-control.md — ``c?y`` receives into ``y`` the value sent (a float variable
takes an int or a float, a bool one a bool); ``c?true`` only that value; ``c!m`` on a channel
listed under ``outputs:`` is a command to the environment, which needs no receiver; a label
several machines use fires in all of them together (shared event) and is no local event; a
send on a mistyped channel is refused with the output channel it was meant for as the hint; a
send and its receive that each need their own input are named with both (one step consumes
at most one).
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
