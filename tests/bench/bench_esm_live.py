"""Benchmark of what issue 18's points 1, 4 and 5 add to the ESM layer; prints JSON.

- per tick [µs, median / p99, the heap frozen as the daemon freezes it]: the engine's step
  alone, and the daemon's behaviour path — the step, its transition records
  (``Engine.transitions``) and the bounded history
  (``BehaviourHistory.record``) — for biped case 2 (motions finishing 5–30 ticks after they
  start), the crossing (timers over parameters), a 10-station token ring (10 steps a tick) and a
  lamp with composite states (a shared timer over 4 leaves);
- the live view an API call computes (``BehaviourHistory.view``: waiting for, last 20) [µs];
- loading [ms]: the crossing with and without its parameters, the composite lamp against the
  same machine flattened by hand.

Run: ``python tests/bench/bench_esm_live.py``.
"""

from __future__ import annotations

import json
import random
import statistics
import sys
import textwrap
import time
from importlib import resources
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from motiond.controllers.esm import (
    ClientEvent,
    Engine,
    Input,
    MotionFinished,
    Network,
    load_network_text,
)
from motiond.daemon.behaviour_live import BehaviourHistory
from motiond.daemon.realtime import freeze_heap
from tests.controllers.esm.test_composite import LAMP, LAMP_BY_HAND

EXAMPLES = Path(str(resources.files("motiond.controllers.esm") / "examples"))


def example(name: str) -> Network:
    path = EXAMPLES / f"{name}.yaml"
    return load_network_text(path.read_text(encoding="utf-8"), str(path))


def ring(n: int) -> Network:
    lines = ["machines:"]
    for i in range(n):
        lines += [
            f"  s{i}:",
            "    states: [Idle, Hold]",
            f"    initial: {'Hold' if i == 0 else 'Idle'}",
            "    transitions:",
            f'      - "Hold -> Idle: t{(i + 1) % n}!token"',
            f'      - "Idle -> Hold: t{i}?token"',
        ]
    return load_network_text("\n".join(lines) + "\n", "ring.yaml")


def per_tick(network: Network, ticks: int, live: bool, seed: int = 1) -> dict[str, float]:
    rng = random.Random(seed)
    engine = Engine(network)
    history = BehaviourHistory(network)
    due: dict[int, list[Input]] = {}
    clients = sorted(network.client_events)
    samples: list[float] = []
    for tick in range(1, ticks + 1):
        inputs = due.pop(tick, [])
        if clients and rng.random() < 0.05:
            inputs.append(ClientEvent(rng.choice(clients)))
        t0 = time.perf_counter()
        result = engine.step(inputs)
        if live:
            records = engine.transitions(result) if result.fired else ()
            history.record(result, records, engine.timer_counts, tick * 0.01)
        samples.append(time.perf_counter() - t0)
        for cmd in result.outputs:
            if cmd.name == "motion.play":
                due.setdefault(tick + rng.randint(5, 30), []).append(
                    MotionFinished(str(cmd.args[0]))
                )
    samples.sort()
    return {
        "median_us": round(statistics.median(samples) * 1e6, 2),
        "p99_us": round(samples[int(0.99 * len(samples))] * 1e6, 2),
    }


def view_us(network: Network, repeat: int = 200) -> float:
    engine = Engine(network)
    history = BehaviourHistory(network)
    for tick in range(1, 300):
        result = engine.step()
        history.record(result, engine.transitions(result), engine.timer_counts, tick * 0.01)
    t0 = time.perf_counter()
    for _ in range(repeat):
        history.view(20)
    return round((time.perf_counter() - t0) / repeat * 1e6, 1)


def load_ms(text: str, repeat: int = 20) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        load_network_text(text, "bench.yaml")
        best = min(best, time.perf_counter() - t0)
    return round(best * 1e3, 3)


def main() -> None:
    ticks = 20_000
    freeze_heap()  # as the daemon does after start-up (a full collection would be in the p99)
    networks = {
        "biped_case2": example("biped_case2"),
        "crossing": example("crossing"),
        "ring10": ring(10),
        "lamp_composite": load_network_text(textwrap.dedent(LAMP), "lamp.yaml"),
    }
    tick = {
        name: {
            "step": per_tick(n, ticks, live=False),
            "step+records+history": per_tick(n, ticks, live=True),
        }
        for name, n in networks.items()
    }
    crossing = (EXAMPLES / "crossing.yaml").read_text(encoding="utf-8")
    literal = (
        crossing.replace("after(yellow)", "after 1s")
        .replace("after(green)", "after 3s")
        .replace('    - "yellow < green"', "")
        .replace("  assume:\n", "")
    )
    out = {
        "per_tick": tick,
        "live_view_us": {name: view_us(n) for name, n in networks.items()},
        "load_ms": {
            "crossing (params, assume)": load_ms(crossing),
            "crossing (literal durations)": load_ms(literal),
            "lamp (composite states)": load_ms(textwrap.dedent(LAMP)),
            "lamp (flattened by hand)": load_ms(textwrap.dedent(LAMP_BY_HAND)),
        },
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
