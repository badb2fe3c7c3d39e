"""Peer facts: ``inputs: {peers: [arm]}`` and transitions on ``lost(arm)`` / ``joined(arm)``.

Oracles: the engine's fact rule of docs/global-control.md §7 (a fact is taken in the tick it
arrives, by the first step in firing order that waits for it, or dropped), and, for the
checker, the same network without the transition a lost peer enables (no deadlock there, so
the deadlock found is the one the lost peer causes).
"""

from __future__ import annotations

import textwrap

import pytest

from motiond.controllers.config_source import ConfigError
from motiond.controllers.esm import (
    ClientEvent,
    Engine,
    Network,
    PeerJoined,
    PeerLost,
    check,
    load_network_text,
)

LAMP = """\
inputs:
  client: [go]
  peers: [arm]
machines:
  lamp:
    states: [Idle, Tracking, Holding]
    final: [Idle]
    transitions:
      - "Idle -> Tracking on go"
      - "Tracking -> Idle on go"
      - "Tracking -> Holding on lost(arm)"
      - "Holding -> Tracking on joined(arm)"
"""


def net(text: str) -> Network:
    return load_network_text(textwrap.dedent(text), "t.yaml")


def test_the_peers_and_their_fact_keys_are_loaded() -> None:
    n = net(LAMP)
    assert n.peers == ("arm",)
    assert n.fact_keys == frozenset({"lost(arm)", "joined(arm)"})


def test_the_engine_takes_a_lost_and_a_joined_peer_as_facts() -> None:
    e = Engine(net(LAMP))
    assert e.step([ClientEvent("go")]).snapshot.states == {"lamp": "Tracking"}
    r = e.step([PeerLost("arm")])
    assert r.snapshot.states == {"lamp": "Holding"}
    assert not r.rejected
    assert not r.dropped
    r = e.step([PeerJoined("arm")])
    assert r.snapshot.states == {"lamp": "Tracking"}
    assert not r.rejected
    assert not r.dropped


def test_a_peer_fact_no_state_waits_for_now_is_dropped_as_every_fact_is() -> None:
    e = Engine(net(LAMP))
    r = e.step([PeerLost("arm")])  # Idle does not wait for lost(arm)
    assert r.snapshot.states == {"lamp": "Idle"}
    (drop,) = r.dropped
    assert drop.input == PeerLost("arm")
    assert "lost(arm) not taken now (lamp is Idle)" in drop.reason
    # it is not kept: going to Tracking afterwards does not take the old fact
    r = e.step([ClientEvent("go")])
    assert r.snapshot.states == {"lamp": "Tracking"}
    assert e.step().snapshot.states == {"lamp": "Tracking"}


def test_a_fact_about_a_peer_nobody_waits_for_is_rejected() -> None:
    e = Engine(net(LAMP))
    r = e.step([PeerLost("hand"), PeerJoined("hand")])
    assert [x.input for x in r.rejected] == [PeerLost("hand"), PeerJoined("hand")]
    assert all(x.reason == "no transition waits for this event" for x in r.rejected)


def test_two_facts_in_one_tick_are_taken_in_turn_by_the_firing_order() -> None:
    e = Engine(net(LAMP))
    e.step([ClientEvent("go")])
    # lost then joined in the same tick: Tracking -> Holding -> Tracking, each once
    r = e.step([PeerLost("arm"), PeerJoined("arm")])
    assert r.snapshot.states == {"lamp": "Tracking"}
    assert len(r.fired) == 2
    assert not r.dropped


@pytest.mark.parametrize(
    ("edit", "line", "message"),
    [
        (
            ('"Tracking -> Holding on lost(arm)"', '"Tracking -> Holding on lost(amr)"'),
            11,
            "lost(amr) names a peer rig the behaviour does not declare; did you mean 'arm'? "
            "(the peers declared: arm); declare it under inputs: {peers: [amr]}",
        ),
        (
            ("  peers: [arm]\n", ""),
            10,
            "lost(arm) names a peer rig the behaviour does not declare (no peer is "
            "declared); declare it under inputs: {peers: [arm]}",
        ),
        (("peers: [arm]", "peers: arm"), 3, "must be a list of peer rig names"),
        (("peers: [arm]", "peers: [arm, arm]"), 3, "peer 'arm' is listed twice"),
        (("peers: [arm]", "peers: [lost]"), 3, "'lost' is a reserved word"),
        (("peers: [arm]", "peer: [arm]"), 3, "unknown key 'peer' in inputs; did you mean 'peers'?"),
        (("on lost(arm)", "on lost"), 11, "lost(...) takes the peer rig's name, e.g. lost(arm)"),
    ],
)
def test_bad_peer_declarations_and_uses_are_refused_at_their_line(
    edit: tuple[str, str], line: int, message: str
) -> None:
    text = LAMP.replace(*edit)
    assert text != LAMP
    with pytest.raises(ConfigError, match=r"t\.yaml:") as info:
        net(text)
    assert f"t.yaml:{line}:" in str(info.value)
    assert message in str(info.value)


@pytest.mark.parametrize("mode", ["any", "engine"])
def test_the_checker_finds_the_deadlock_only_a_lost_peer_causes(mode: str) -> None:
    stuck = LAMP.replace('      - "Holding -> Tracking on joined(arm)"\n', "")
    fine = check(net(LAMP), mode)
    assert fine.ok, fine.render()
    report = check(net(stuck), mode)
    deadlocks = [f for f in report.errors if f.kind in ("deadlock", "stuck")]
    assert deadlocks, report.render()
    dead = deadlocks[0]
    # the shortest path: go, then the peer is lost; Holding waits for nothing
    events = [line.event for line in dead.counterexample]
    assert events == ["client event go", "lost(arm)"]
    assert "lamp=Holding" in dead.counterexample[-1].states
    # without the lost(arm) transition, the same lamp cannot deadlock
    no_peer = stuck.replace('      - "Tracking -> Holding on lost(arm)"\n', "").replace(
        "  peers: [arm]\n", ""
    )
    assert check(net(no_peer), mode).ok


def test_the_engine_mode_counterexample_replays_through_the_engine() -> None:
    stuck = LAMP.replace('      - "Holding -> Tracking on joined(arm)"\n', "")
    network = net(stuck)
    dead = next(f for f in check(network, "engine").errors if f.kind in ("deadlock", "stuck"))
    e = Engine(network)
    for line in dead.counterexample:
        assert line.tick is not None
        while e.tick < line.tick - 1:
            e.step()
        states = e.step(line.inputs).snapshot.states
    assert states == {"lamp": "Holding"}
    assert PeerLost("arm") in dead.counterexample[-1].inputs
