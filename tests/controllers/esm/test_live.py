"""The engine's transition records and its "waiting for" view, against the engine's own trace
(fired steps, snapshots) and closed forms (timer progress, guards recomputed from variables)."""

from __future__ import annotations

import random
from importlib import resources
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from motiond.controllers.esm import (
    ClientEvent,
    Engine,
    Input,
    MotionFinished,
    Network,
    TickResult,
    load_network_text,
)

EXAMPLES = Path(str(resources.files("motiond.controllers.esm") / "examples"))


def example(name: str) -> Network:
    path = EXAMPLES / f"{name}.yaml"
    return load_network_text(path.read_text(encoding="utf-8"), f"{name}.yaml")


def drive(network: Network, ticks: int, seed: int) -> tuple[Engine, list[TickResult]]:
    """Client events at random, motions finishing 1..5 ticks after they start (seeded)."""
    rng = random.Random(seed)
    engine = Engine(network)
    due: dict[int, list[Input]] = {}
    out = []
    for tick in range(1, ticks + 1):
        inputs = due.pop(tick, [])
        if network.client_events and rng.random() < 0.15:
            inputs.append(ClientEvent(rng.choice(sorted(network.client_events))))
        result = engine.step(inputs)
        for cmd in result.outputs:
            if cmd.name == "motion.play":
                due.setdefault(tick + rng.randint(1, 5), []).append(
                    MotionFinished(str(cmd.args[0]))
                )
        out.append(result)
    return engine, out


@settings(max_examples=12, deadline=None)
@given(
    name=st.sampled_from(["biped_case1", "biped_case2", "crossing"]),
    seed=st.integers(min_value=0, max_value=10_000),
)
def test_the_records_are_the_engines_trace(name: str, seed: int) -> None:
    network = example(name)
    engine, results = drive(network, 300, seed)
    states = {m.name: m.initial for m in network.machines}
    moves = 0
    for r in results:
        records = engine.transitions(r)
        # one record per member of each fired step, in firing order
        expected = [
            (s.id, t.machine_name, t.source, t.target, t.text)
            for s in (network.steps[i] for i in r.fired)
            for t in s.members
        ]
        assert [(x.step, x.machine, x.source, x.target, x.label) for x in records] == expected
        for x in records:  # each machine's records chain, from its initial state
            assert x.source == states[x.machine]
            states[x.machine] = x.target
            assert x.tick == r.tick
            assert x.time == pytest.approx(r.tick / network.rate_hz) if network.rate_hz else True
        assert states == r.snapshot.states  # and end where the snapshot says
        moves += len(records)
    assert moves > 0


def test_the_reasons_name_what_made_each_transition_fire() -> None:
    crossing = Engine(example("crossing"))
    first = next(r for r in (crossing.step() for _ in range(40)) if r.fired)
    controller = next(x for x in crossing.transitions(first) if x.machine == "controller")
    assert first.tick == 20
    assert controller.reason == (
        "timer 1 s ran out (20 ticks); rendezvous on n1 with light1; rendezvous on n2 with light2"
    )
    assert controller.where == "crossing.yaml:24"
    light1 = next(x for x in crossing.transitions(first) if x.machine == "light1")
    assert light1.reason == "rendezvous on n1 with controller"

    biped = Engine(example("biped_case2"))
    walk = biped.step([ClientEvent("walk")])
    trunk = next(x for x in biped.transitions(walk) if x.machine == "trunk")
    assert (trunk.source, trunk.target, trunk.reason) == ("P", "M", "client event walk")
    played = next(c for c in walk.outputs if c.name == "motion.play")
    done = biped.step([MotionFinished(str(played.args[0]))])
    leg = next(x for x in biped.transitions(done) if x.source == "T")
    assert leg.reason == f"fact finished({played.args[0]})"


@settings(max_examples=15, deadline=None)
@given(ticks=st.integers(min_value=0, max_value=150))
def test_waiting_shows_the_timers_progress_in_closed_form(ticks: int) -> None:
    # the controller's timers: yellow 1 s = 20 ticks from L1, green 3 s = 60 from L2, ...
    engine = Engine(example("crossing"))
    for _ in range(ticks):
        engine.step()
    changes = [20, 80, 100, 160]
    phase = sum(1 for c in changes if c <= ticks)
    since = ticks - (changes[phase - 1] if phase else 0)
    need = [20, 60, 20, 60, 20][phase]
    (waiting,) = [w for w in engine.waiting() if w.machine == "controller"]
    assert waiting.state == f"L{phase % 4 + 1}"
    assert waiting.timer == (since, need)
    assert waiting.after == pytest.approx(need / 20)
    assert f"({since}/{need} ticks)" in waiting.describe()


COUNTER = """
inputs: {client: [poke, reset]}
machines:
  m:
    states: [Wait, Go]
    vars: {k: "int 0..5"}
    transitions:
      - "Wait -> Wait on poke when k < 5: k := k + 1"
      - "Wait -> Go on reset when k >= 3"
      - "Go -> Wait on reset: k := 0"
"""
GUARDS = {"k < 5": lambda k: k < 5, "k >= 3": lambda k: k >= 3}


@settings(max_examples=20, deadline=None)
@given(events=st.lists(st.sampled_from(["poke", "reset", None]), max_size=30))
def test_waiting_evaluates_guards_on_the_present_memory(events: list[str | None]) -> None:
    network = load_network_text(COUNTER, "counter.yaml")
    engine = Engine(network)
    for e in events:
        snapshot = engine.step([ClientEvent(e)] if e else []).snapshot
        k = snapshot.variables["m.k"]
        waiting = engine.waiting()
        assert {w.label for w in waiting} == {
            t.text for t in network.transitions if t.source == snapshot.states["m"]
        }
        for w in waiting:
            assert w.state == snapshot.states["m"]
            assert w.guard_holds == (GUARDS[w.guard](k) if w.guard else None)
