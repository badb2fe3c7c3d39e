"""Rigs composed into one network (controllers/esm/rig_network.py; docs/networks.md).

Oracles: closed-form state counts (a buffer of capacity k over a message set D holds
sum_{i<=k} |D|^i sequences, times the machines' states); the shape of the model (a message is
delivered only while the receiver sees the sender up, so never while it is Unknown); a
handshake that does not retransmit deadlocks once a message is lost, the same handshake with
a timed retransmission and an idempotent receiver does not; the shortest counterexample of a
handshake whose sides wait for each other first, step by step.
"""

from __future__ import annotations

import textwrap

import pytest

from motiond.controllers.config_source import ConfigError, SourceSpan, load_yaml_text
from motiond.controllers.esm import load_network
from motiond.controllers.esm.rig_network import (
    ComposedNetwork,
    RigLink,
    RigPart,
    check_composed,
    compose_parts,
)
from motiond.controllers.esm.rig_rename import RigNames, rename_behaviour
from motiond.controllers.esm.syntax import parse_expression, parse_transition_line
from motiond.controllers.esm.unparse import unparse_expression, unparse_transition

NET = "net.yaml"


def part(rig: str, text: str) -> RigPart:
    doc = load_yaml_text(textwrap.dedent(text), f"{rig}.yaml")
    return RigPart(rig, doc, None, load_network(doc, rate_hz=100.0), SourceSpan(NET, 3, 5))


def link(sender: str, channel: str, receiver: str, event: str, k: int = 2) -> RigLink:
    return RigLink(sender, channel, receiver, event, k, SourceSpan(NET, 7, 7))


def composed(
    parts: list[RigPart],
    links: list[RigLink],
    pairs: list[tuple[str, str]],
    **kw: object,
) -> ComposedNetwork:
    spans = [(w, p, SourceSpan(NET, 3, 5)) for w, p in pairs]
    return compose_parts(NET, parts, links, spans, **kw)  # type: ignore[arg-type]


SENDER = """\
outputs: [c]
machines:
  a:
    states: [S]
    final: [S]
    transitions:
      - "S -> S: c!x"
      - "S -> S: c!y"
"""

RECEIVER = """\
inputs:
  client: [{e: [x, y]}]
machines:
  r:
    states: [R]
    final: [R]
    vars:
      v: [x, y]
    transitions:
      - "R -> R: e?v"
"""


@pytest.mark.parametrize("k", [1, 2, 3])
def test_the_composed_state_count_is_buffer_sequences_times_machine_states(k: int) -> None:
    net = composed(
        [part("s", SENDER), part("t", RECEIVER)], [link("s", "c", "t", "e", k)], [("t", "s")]
    )
    report = check_composed(net)
    assert report.ok, report.render()
    sequences = sum(2**i for i in range(k + 1))  # the buffer holds a word of length <= k
    # times the sender's one state and (receiver's variable, peer): before the peer is first
    # up nothing is delivered, so Unknown goes with v = x only; Up and Lost with x or y
    assert report.states == sequences * (1 + 2 + 2)
    names = [m.name for m in net.network.machines]
    assert names == ["s__a", "t__r", "link__s__c", "t__sees__s"]


def test_a_label_link_counts_its_messages_only() -> None:
    sender = "outputs: [c]\nmachines:\n  a:\n    states: [S]\n    final: [S]\n    transitions:\n      - 'S -> S: c!poke'\n"  # noqa: E501
    receiver = "inputs: {client: [poke]}\nmachines:\n  r:\n    states: [X, Y]\n    final: [X, Y]\n    transitions:\n      - 'X -> Y on poke'\n      - 'Y -> X on poke'\n"  # noqa: E501
    net = composed(
        [part("s", sender), part("t", receiver)], [link("s", "c", "t", "poke", 3)], [("t", "s")]
    )
    report = check_composed(net)
    assert report.ok, report.render()
    assert report.states == 4 * (1 + 2 + 2)  # Holds0..3 × (Unknown with X, Up/Lost with X/Y)


def test_a_message_is_delivered_only_while_the_receiver_sees_the_sender_up() -> None:
    parts = [
        part("s", SENDER),
        part(
            "t",
            RECEIVER.replace("v: [x, y]", "v: [x, y]\n      got: bool").replace(
                '"R -> R: e?v"', '"R -> R: e?v, got := true"'
            ),
        ),
    ]
    ok = composed(
        parts,
        [link("s", "c", "t", "e")],
        [("t", "s")],
        never=[("t__sees__s == Unknown and t.r.got", SourceSpan(NET, 9, 5))],
    )
    assert check_composed(ok).ok
    bad = composed(
        parts,
        [link("s", "c", "t", "e")],
        [("t", "s")],
        never=[("t__sees__s == Lost and t.r.got", SourceSpan(NET, 9, 5))],
    )
    report = check_composed(bad)
    (finding,) = report.errors
    assert finding.kind == "invariant"
    assert finding.where == f"{NET}:9"
    # joined, sent, delivered, lost: the shortest way to a message received from a lost peer
    words = [text for line in finding.counterexample for step in line.steps for _, text, _ in step]
    assert "s joined (no transition takes it)" in words
    assert "s lost (no transition takes it)" in words


ARM = """\
outputs: [offer]
inputs:
  client: [ack]
  peers: [hand]
machines:
  arm:
    states: [Idle, Offering, Done]
    final: [Done]
    transitions:
      - "Idle -> Offering: offer!offer"
      - "Offering -> Done on ack"
"""

HAND = """\
outputs: [ack]
inputs:
  client: [offer]
machines:
  hand:
    states: [Waiting, Acked]
    final: [Acked]
    transitions:
      - "Waiting -> Acked on offer: ack!ack"
"""


def handshake(arm: str = ARM, hand: str = HAND, **kw: object) -> ComposedNetwork:
    return composed(
        [part("arm", arm), part("hand", hand)],
        [link("arm", "offer", "hand", "offer"), link("hand", "ack", "arm", "ack")],
        [("arm", "hand"), ("hand", "arm")],
        **kw,
    )


def test_a_handshake_that_does_not_retransmit_deadlocks_once_a_message_is_lost() -> None:
    report = check_composed(handshake())
    dead = [f for f in report.errors if f.kind == "deadlock"]
    assert dead, report.render()
    first = dead[0]
    assert "deadlock of arm.arm: it can never move again while no peer is lost" in first.message
    assert first.where == "arm.yaml:6"  # the machine, in the rig's own file
    words = [text for line in first.counterexample for step in line.steps for _, text, _ in step]
    assert words == ["Idle -> Offering: offer!offer", "sent", "lost (or not taken)"]


def test_the_same_handshake_with_a_retransmission_and_an_idempotent_receiver_verifies() -> None:
    arm = (
        ARM
        + '      - "Offering -> Offering after 0.2 s: offer!offer"\n      - "Done -> Done on ack"\n'
    )
    hand = HAND + '      - "Acked -> Acked on offer: ack!ack"\n'
    done = [("arm.arm == Done", SourceSpan(NET, 12, 7))]
    report = check_composed(handshake(arm, hand, always_can_reach=done))
    assert report.ok, report.render()
    assert not [f for f in report.findings if f.severity == "warning"], report.render()
    # without the re-ack, once the hand's one ack is lost the arm offers forever in vain
    report = check_composed(handshake(arm, HAND, always_can_reach=done))
    (finding,) = report.errors
    assert finding.kind == "always_can_reach"
    assert "hand.hand=Acked" in finding.counterexample[-1].states
    words = [text for line in finding.counterexample for step in line.steps for _, text, _ in step]
    assert words[-1] == "lost (or not taken)"  # the ack


def test_two_sides_that_wait_for_each_other_first_deadlock_with_the_shortest_trace() -> None:
    arm = """\
outputs: [offer]
inputs:
  client: [ready]
  peers: [hand]
machines:
  arm:
    states: [Idle, Offering, Done]
    final: [Done]
    transitions:
      - "Idle -> Offering on ready: offer!offer"
      - "Offering -> Offering after 0.2 s: offer!offer"
      - "Offering -> Done"
      - "Idle -> Idle on lost(hand)"
"""
    hand = """\
outputs: [ready]
inputs:
  client: [offer]
  peers: [arm]
machines:
  hand:
    states: [Waiting, Ready]
    final: [Ready]
    transitions:
      - "Waiting -> Ready on offer: ready!ready"
      - "Waiting -> Waiting on lost(arm)"
"""
    net = composed(
        [part("arm", arm), part("hand", hand)],
        [link("arm", "offer", "hand", "offer"), link("hand", "ready", "arm", "ready")],
        [("arm", "hand"), ("hand", "arm")],
    )
    report = check_composed(net)
    dead = {f.subject: f for f in report.errors if f.kind == "deadlock"}
    assert set(dead) == {"arm.arm", "hand.hand"}, report.render()
    # both wait from the very start: the shortest counterexample is the initial state
    (start,) = dead["arm.arm"].counterexample
    assert start.states.startswith("(the initial state) arm.arm=Idle hand.hand=Waiting")
    assert "[arm sees hand: Unknown] [hand sees arm: Unknown]" in start.states


def test_a_network_property_names_rigs_machines_and_fails_at_the_network_file_line() -> None:
    net = composed(
        [part("arm", ARM), part("hand", HAND)],
        [link("arm", "offer", "hand", "offer"), link("hand", "ack", "arm", "ack")],
        [("arm", "hand"), ("hand", "arm")],
        never=[("arm.arm == Idle and hand.hand == Acked", SourceSpan(NET, 12, 7))],
        always_can_reach=[("hand.hand == Acked", SourceSpan(NET, 13, 7))],
    )
    report = check_composed(net)
    kinds = {f.kind: f for f in report.errors}
    assert "invariant" not in kinds  # the hand acks only an offer, sent from Offering
    assert kinds["always_can_reach"].where == f"{NET}:13"
    with pytest.raises(ConfigError, match=r"net\.yaml:12") as info:
        composed(
            [part("arm", ARM), part("hand", HAND)],
            [link("arm", "offer", "hand", "offer"), link("hand", "ack", "arm", "ack")],
            [("arm", "hand"), ("hand", "arm")],
            never=[("arm.arn == Idle", SourceSpan(NET, 12, 7))],
        )
    assert "arm.arn" in str(info.value)


def test_every_rig_transition_keeps_its_own_file_line_and_text() -> None:
    net = handshake()
    by_text = {t.text: t for t in net.network.transitions}
    offer = by_text["Idle -> Offering: arm__offer!offer"]
    assert str(offer.span) == "arm.yaml:10"
    assert net.steps[("arm__arm", offer.text)] == ("arm.arm", "Idle -> Offering: offer!offer")
    assert str(by_text["Waiting -> Acked on hand__offer: hand__ack!ack"].span) == "hand.yaml:9"


# ---------------------------------------------------------------------------- renaming


@pytest.mark.parametrize(
    "text",
    [
        "a and b and c and d or not e",
        "(a or b) and c",
        "x + 1 < 3 * (y - 2)",
        "-(x + 1) == -3",
        "m in {A, B} and not (n not in {C})",
        "a - (b - c) == a - b - c",
        "x / 2 >= 0.5",
        "not not p",
    ],
)
def test_unparsing_an_expression_reads_back_to_the_same_tree(text: str) -> None:
    tree = parse_expression(text)
    again = parse_expression(unparse_expression(tree))
    assert unparse_expression(again) == unparse_expression(tree)
    assert _strip(again) == _strip(tree)


def _strip(node: object) -> object:
    """A tree without its columns."""
    if isinstance(node, tuple):
        return tuple(_strip(x) for x in node)
    fields = getattr(node, "__slots__", None)
    if not fields:
        return node
    return (type(node).__name__, *(_strip(getattr(node, f)) for f in fields if f != "col"))


@pytest.mark.parametrize(
    "line",
    [
        "S -> T on go when n < 3 after 0.5s priority 2: c!n, n := n + 1, motion.play(hop)",
        "L2 -> L3 when y_left == S: c_right!lift",
        "A -> B after (green + yellow): n1!yr, n2!rg",
        "Lit.Blink -> Lit.Bright on up",
        "T -> S on finished(step_left)",
        "X -> Y on fault(knee,overload): torque.off()",
    ],
)
def test_unparsing_a_transition_reads_back_to_the_same_syntax(line: str) -> None:
    syn = parse_transition_line(line)
    assert _strip(parse_transition_line(unparse_transition(syn))) == _strip(syn)


def test_renaming_is_by_role_symbols_and_states_keep_their_names() -> None:
    text = """\
inputs:
  client: [stop, {arm_reaching: [start, stop]}]
  sensors: {near: bool}
  peers: [arm]
params: {settle: 0.5 s}
outputs: [said]
machines:
  lamp:
    states: [Idle, Following]
    final: [Idle]
    vars: {k: [start, stop]}
    transitions:
      - "Idle -> Following: arm_reaching?start, ik.track(head, desk), said!stop"
      - "Following -> Idle on stop when near: ik.stop(head)"
      - "Following -> Idle on lost(arm)"
      - "Following -> Idle after settle: k := stop"
      - "Following -> Following on failed(head)"
never: ["lamp == Following and lamp.k == start"]
"""
    doc = load_yaml_text(text, "luxo.yaml")
    names = RigNames.of("luxo", load_network(doc, rate_hz=100.0))
    out, peers, path_of = rename_behaviour(
        doc.data, names, bound_events=frozenset({"arm_reaching"})
    )
    assert out["inputs"] == {"client": ["luxo__stop"], "sensors": {"luxo__near": "bool"}}
    assert out["params"] == {"luxo__settle": "0.5 s"}
    assert out["outputs"] == ["luxo__said"]
    lamp = out["machines"]["luxo__lamp"]
    assert lamp["transitions"] == [
        "Idle -> Following: luxo__arm_reaching?start, ik.track(luxo__head, desk), luxo__said!stop",
        "Following -> Idle on luxo__stop when luxo__near: ik.stop(luxo__head)",
        "Following -> Idle on luxo__lost__arm__1",
        "Following -> Idle after (luxo__settle): k := stop",
        "Following -> Following on failed(luxo__head)",
    ]
    assert out["never"] == ["luxo__lamp == Following and luxo__lamp.k == start"]
    assert peers.labels == {("lost", "arm"): ["luxo__lost__arm__1"]}
    assert path_of(("machines", "lamp", "transitions", 2)) == (
        "machines",
        "luxo__lamp",
        "transitions",
        2,
    )
    assert path_of(("inputs", "client", 1)) is None  # the bound event is no client input


def test_a_rigs_parameter_overrides_are_applied_under_its_network_wide_names() -> None:
    text = """\
params: {period: 0.5 s, laps: 2}
outputs: [c]
machines:
  a:
    states: [S]
    final: [S]
    vars: {n: {type: "int 0..laps", initial: laps}}
    transitions:
      - "S -> S after period: c!x"
"""
    doc = load_yaml_text(text, "s.yaml")
    overrides = load_yaml_text("period: 0.2 s\nlaps: 3\n", "rig.yaml")
    sender = RigPart("s", doc, overrides, load_network(doc, rate_hz=100.0), SourceSpan(NET, 3, 5))
    net = composed([sender, part("t", RECEIVER)], [link("s", "c", "t", "e")], [("t", "s")])
    params = net.network.params
    assert params["s__period"].value == pytest.approx(0.2)
    assert params["s__laps"].value == 3
    (n,) = net.network.machine("s__a").variables
    assert n.initial == 3
    timed = next(t for t in net.network.transitions if t.machine_name == "s__a")
    assert timed.after == pytest.approx(0.2)
