"""The tick engine: rounds, timers, inputs, rejections, determinism and event-driven skipping."""

from __future__ import annotations

import random
import textwrap
from importlib import resources
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from motiond.controllers.esm import (
    ClientEvent,
    DriverFault,
    Engine,
    Input,
    MotionFinished,
    Network,
    SensorSample,
    TickResult,
    load_network_text,
)
from motiond.controllers.esm.explore import AnyExplorer, explore

EXAMPLES = Path(str(resources.files("motiond.controllers.esm") / "examples"))


def net(text: str, rate_hz: float | None = None) -> Network:
    return load_network_text(textwrap.dedent(text), "t.yaml", rate_hz=rate_hz)


def example(name: str) -> Network:
    path = EXAMPLES / f"{name}.yaml"
    return load_network_text(path.read_text(encoding="utf-8"), str(path))


def run_with_motions(network: Network, ticks: int, seed: int) -> list[TickResult]:
    """Drive a network whose motions finish 1..5 ticks after they start (a fake local
    controller: a real implementation of the seam, with seeded durations)."""
    rng = random.Random(seed)
    engine = Engine(network)
    due: dict[int, list[Input]] = {}
    out = []
    for tick in range(1, ticks + 1):
        inputs = due.pop(tick, [])
        if network.client_events and rng.random() < 0.1:
            inputs.append(ClientEvent(rng.choice(sorted(network.client_events))))
        result = engine.step(inputs)
        for cmd in result.outputs:
            if cmd.name == "motion.play":
                due.setdefault(tick + rng.randint(1, 5), []).append(
                    MotionFinished(str(cmd.args[0]))
                )
        out.append(result)
    return out


def test_biped_case1_alternates_the_legs_and_never_lifts_both() -> None:
    results = run_with_motions(example("biped_case1"), 300, seed=1)
    played = [str(c.args[0]) for r in results for c in r.outputs if c.name == "motion.play"]
    assert len(played) > 40
    # the thesis' controller: right, left, right, left, ...
    assert played == ["step_right", "step_left"] * (len(played) // 2) + (
        ["step_right"] if len(played) % 2 else []
    )
    for r in results:
        states = r.snapshot.states
        assert not (states["leg_left"] == "T" and states["leg_right"] == "T")


def test_a_recorded_input_log_replays_to_the_identical_trace() -> None:
    network = example("biped_case2")
    first = run_with_motions(network, 200, seed=7)
    second = run_with_motions(network, 200, seed=7)
    assert [(r.tick, r.fired, r.outputs, r.rejected, r.snapshot.memory) for r in first] == [
        (r.tick, r.fired, r.outputs, r.rejected, r.snapshot.memory) for r in second
    ]


def test_every_engine_state_is_a_state_of_the_interleaving_model() -> None:
    network = example("biped_case2")
    graph = explore(AnyExplorer(network), 100_000, None, None)
    reachable = set(graph.mems)
    for seed in range(5):
        for r in run_with_motions(network, 150, seed):
            assert r.snapshot.memory in reachable


def test_crossing_timers_follow_the_closed_form_schedule() -> None:
    # 20 Hz; dt_y = 1 s = 20 ticks, dt_g = 3 s = 60 ticks; the controller's transitions fire
    # at 20, 80, 100, 160, 180, ...: light 1 is red for dt_y + dt_g = 80 ticks.
    engine = Engine(example("crossing"))
    changes: list[tuple[int, str]] = []
    for _ in range(400):
        r = engine.step()
        for sid in r.fired:
            t = engine.network.steps[sid].members[0]
            if t.machine_name == "controller":
                changes.append((r.tick, t.target))
    assert changes[:6] == [
        (20, "L2"),
        (80, "L3"),
        (100, "L4"),
        (160, "L1"),
        (180, "L2"),
        (240, "L3"),
    ]


def test_event_driven_skipping_gives_exactly_the_periodic_trace() -> None:
    network = net("""
        rate: 10 Hz
        inputs: {client: [poke]}
        machines:
          blink:
            states: [Lit, Dark]
            vars: {n: "int 0..1000"}
            transitions:
              - "Lit -> Dark after 0.7s: n := n + 1"
              - "Dark -> Lit after 1.2s"
              - "Dark -> Lit on poke: torque.off()"
        """)
    inputs_at = {5: [ClientEvent("poke")], 31: [ClientEvent("poke")], 77: [ClientEvent("poke")]}
    periodic = Engine(network)
    expected = []
    for tick in range(1, 200):
        r = periodic.step(inputs_at.get(tick, []))
        if not r.quiet:
            expected.append((r.tick, r.fired, r.outputs, r.rejected, r.snapshot.memory))
    driven = Engine(network)
    got = []
    while driven.tick < 199:
        idle = driven.idle_ticks()
        next_input = min((t for t in inputs_at if t > driven.tick), default=200)
        limit = min(next_input, 200) - driven.tick - 1
        jump = limit if idle is None else min(idle, limit)
        driven.skip(jump)
        if driven.tick >= 199:
            break
        r = driven.step(inputs_at.get(driven.tick + 1, []))
        if not r.quiet:
            got.append((r.tick, r.fired, r.outputs, r.rejected, r.snapshot.memory))
    assert got == expected
    assert len(expected) > 10


def test_skip_refuses_to_jump_over_a_tick_that_does_something() -> None:
    engine = Engine(
        net(
            """
        machines:
          m:
            states: [A, B]
            transitions: ["A -> B after 1s"]
        """,
            rate_hz=10,
        )
    )
    assert engine.idle_ticks() == 9
    with pytest.raises(ValueError, match="only 9"):
        engine.skip(10)
    engine.skip(9)
    assert engine.step().snapshot.states == {"m": "B"}
    assert engine.tick == 10
    assert engine.idle_ticks() is None


def test_each_step_fires_at_most_once_per_tick() -> None:
    engine = Engine(
        net("""
        machines:
          m:
            states: [A]
            vars: {n: "int 0..100"}
            transitions: ["A -> A when n < 100: n := n + 1"]
        """)
    )
    for tick in range(1, 11):
        assert engine.step().snapshot.variables["m.n"] == tick


def test_a_value_leaving_its_range_stops_the_step_and_writes_nothing() -> None:
    engine = Engine(
        net("""
        machines:
          m:
            states: [A, B]
            vars: {n: "int 0..2"}
            transitions: ["A -> B: n := n + 1", "B -> A"]
        """)
    )
    values = [engine.step().snapshot.variables["m.n"] for _ in range(3)]
    assert values == [1, 2, 2]
    r = engine.step()
    assert r.errors
    assert "leaves its range 0..2" in r.errors[0]
    # the round tried A -> B (n := 3): refused, so m stays in A with n = 2
    assert r.snapshot.states == {"m": "A"}
    assert r.snapshot.variables["m.n"] == 2


def test_client_events_not_accepted_are_rejected_with_a_reason() -> None:
    engine = Engine(example("biped_case2"))
    r = engine.step([ClientEvent("stop")])  # the trunk starts stopped
    assert len(r.rejected) == 1
    reason = r.rejected[0].reason
    assert "trunk is P" in reason
    assert "trunk in M" in reason
    r = engine.step([ClientEvent("wlak")])
    assert "did you mean 'walk'" in r.rejected[0].reason
    r = engine.step([ClientEvent("walk", 3)])
    assert "carries no value" in r.rejected[0].reason
    r = engine.step([ClientEvent("walk")])
    assert not r.rejected
    assert r.snapshot.states["trunk"] == "M"
    assert [str(c) for c in r.outputs] == ["motion.play(step_right)"]


VALUES = """
inputs:
  client: [{speed: "int 0..3"}, halt]
  sensors: {bumper: bool}
machines:
  m:
    states: [Idle, Run, Blocked]
    vars: {v: "int 0..3"}
    transitions:
      - "Idle -> Run when not bumper: speed?v, motion.play(gait)"
      - "Run -> Idle on halt priority 1: motion.stop()"
      - "Run -> Run: speed?v"
      - "Run -> Blocked when bumper: torque.off()"
      - "Blocked -> Idle on fault(knee)"
      - "Run -> Idle on finished(gait)"
"""


def test_value_events_sensors_priorities_and_facts() -> None:
    engine = Engine(net(VALUES))
    r = engine.step([ClientEvent("speed", 7)])
    assert "int 0..3" in r.rejected[0].reason
    r = engine.step([ClientEvent("speed", 2)])
    assert r.snapshot.states == {"m": "Run"}
    assert r.snapshot.variables["m.v"] == 2
    assert [str(c) for c in r.outputs] == ["motion.play(gait)"]
    # the client inbox is FIFO: the speed event at its head is consumed first, then halt
    r = engine.step([ClientEvent("speed", 1), ClientEvent("halt")])
    assert r.snapshot.states == {"m": "Idle"}
    assert r.snapshot.variables["m.v"] == 1
    assert [str(c) for c in r.outputs] == ["motion.stop()"]
    # a fact is an edge: one that nobody waits for now is dropped (and said so), not kept
    # for a state that waits for it later
    r = engine.step([DriverFault("knee", "overload")])
    assert not r.rejected
    assert [d.reason for d in r.dropped] == ["fault(knee) not taken now (m is Idle); not kept"]
    assert r.snapshot.states == {"m": "Idle"}
    engine.step([ClientEvent("speed", 3)])
    r = engine.step([SensorSample("bumper", True)])
    assert r.snapshot.states == {"m": "Blocked"}  # the earlier knee fault is gone
    assert [str(c) for c in r.outputs] == ["torque.off()"]
    assert len(r.fired) == 1
    assert not r.dropped
    r = engine.step([DriverFault("knee", "overload")])  # taken in the tick it arrives
    assert r.snapshot.states == {"m": "Idle"}
    assert not r.dropped
    r = engine.step([SensorSample("bumper", 3), MotionFinished("hop")])
    assert [x.reason for x in r.rejected] == [
        "sensor 'bumper' is bool (got 3)",
        "no transition waits for this event",
    ]


@given(st.lists(st.sampled_from(["walk", "stop", "left", "right", "none"]), max_size=60))
def test_biped_case2_keeps_a_leg_on_the_ground_for_any_input_sequence(events: list[str]) -> None:
    engine = Engine(example("biped_case2"))
    for e in events:
        inputs: list[Input] = []
        if e in ("walk", "stop"):
            inputs.append(ClientEvent(e))
        elif e in ("left", "right"):
            inputs.append(MotionFinished(f"step_{e}"))
        s = engine.step(inputs).snapshot.states
        assert not (s["leg_left"] == "T" and s["leg_right"] == "T")


def test_biped_case2_stops_when_the_trunk_stops_and_resumes_after() -> None:
    network = example("biped_case2")
    engine = Engine(network)
    running: dict[str, int] = {}  # motion -> tick it finishes (a stand-in local controller)
    lifts: list[int] = []

    def tick(inputs: list[Input]) -> None:
        now = engine.tick + 1
        done = [m for m, t in running.items() if t == now]
        for m in done:
            del running[m]
        result = engine.step(inputs + [MotionFinished(m) for m in done])
        for cmd in result.outputs:
            running[str(cmd.args[0])] = now + 3
            lifts.append(now)

    tick([ClientEvent("walk")])
    for _ in range(30):
        tick([])
    assert len(lifts) >= 8  # walking: a lift every few ticks
    tick([ClientEvent("stop")])
    stopped_at = engine.tick
    for _ in range(40):
        tick([])
    # at most the step in flight finishes; no new lift after the stop was seen
    assert all(t <= stopped_at for t in lifts)
    states = engine.snapshot().states
    assert (states["leg_left"], states["leg_right"]) == ("S", "S")  # no leg left in the air
    tick([ClientEvent("walk")])
    for _ in range(10):
        tick([])
    assert any(t > stopped_at + 40 for t in lifts)  # and it resumes


def test_shared_labels_fire_in_every_machine_together_and_a_refused_head_blocks_the_inbox() -> None:
    network = net("""
        inputs: {client: [go, halt]}
        machines:
          a:
            states: [A0, A1]
            transitions: ["A0 -> A1 on go", "A1 -> A0 on sync"]
          b:
            states: [B0, B1, B2]
            transitions: ["B0 -> B1 on go", "B1 -> B2 on sync", "B2 -> B0 on halt"]
        """)
    labels = {s.label for s in network.steps}
    assert labels == {"a A0->A1 + b B0->B1", "a A1->A0 + b B1->B2", "b B2->B0"}
    engine = Engine(network)
    r = engine.step([ClientEvent("halt"), ClientEvent("go")])
    assert r.snapshot.states == {"a": "A0", "b": "B0"}
    assert r.rejected[0].reason.startswith("not accepted now (b is B0)")
    assert r.rejected[1].reason.startswith("queued behind 'halt', which was not accepted")
    r = engine.step([ClientEvent("go"), ClientEvent("halt")])
    # go (both machines), then the shared sync (both), then halt (b alone)
    assert r.snapshot.states == {"a": "A0", "b": "B0"}
    assert len(r.fired) == 3
    assert not r.rejected


def test_the_daemons_rate_overrides_the_files_rate() -> None:
    at_file_rate = example("crossing")
    assert at_file_rate.rate_hz == 20
    assert [t.timer_ticks for t in at_file_rate.transitions[:4]] == [20, 60, 20, 60]
    path = EXAMPLES / "crossing.yaml"
    at_50 = load_network_text(path.read_text(encoding="utf-8"), str(path), rate_hz=50)
    assert [t.timer_ticks for t in at_50.transitions[:4]] == [50, 150, 50, 150]
