"""Benchmark of the ESM engine and checker; prints JSON.

- engine step time (median and p99 [µs]) for biped case 2 (driven by a stand-in local
  controller whose motions finish a few ticks after they start), the street crossing, and a
  10-machine network (a token ring of 10 stations, each reporting to the next);
- checker time [ms] and state counts for the thesis models and for five independent 4-state
  fingers (4^5 = 1024 states in ``any`` mode).

Targets (issue 4): step <= 50 µs for <= 10 machines; each thesis model checked in < 100 ms;
the 1024-state network in < 1 s.  Run: ``python tests/bench/bench_esm.py``.
"""

from __future__ import annotations

import json
import random
import statistics
import time
from importlib import resources
from pathlib import Path

from motiond.controllers.esm import (
    ClientEvent,
    Engine,
    Input,
    MotionFinished,
    Network,
    check,
    load_network_text,
)

EXAMPLES = Path(str(resources.files("motiond.controllers.esm") / "examples"))


def example(name: str) -> Network:
    path = EXAMPLES / f"{name}.yaml"
    return load_network_text(path.read_text(encoding="utf-8"), str(path))


def ring(n: int) -> Network:
    """n stations passing a token around; each in Idle/Hold, the token's hop counted."""
    lines = ["machines:"]
    for i in range(n):
        nxt = (i + 1) % n
        initial = "Hold" if i == 0 else "Idle"
        lines += [
            f"  s{i}:",
            "    states: [Idle, Hold]",
            f"    initial: {initial}",
            '    vars: {hops: "int 0..1000000"}',
            "    transitions:",
            f'      - "Hold -> Idle when hops < 1000000: t{nxt}!token, hops := hops + 1"',
            f'      - "Idle -> Hold: t{i}?token"',
        ]
    return load_network_text("\n".join(lines) + "\n", "ring.yaml")


FINGERS = "machines:\n" + "".join(
    f"  finger{i}:\n    states: [Open, Closing, Closed, Opening]\n"
    '    transitions: ["Open -> Closing", "Closing -> Closed", "Closed -> Opening",'
    ' "Opening -> Open"]\n'
    for i in range(5)
)


def step_times(network: Network, ticks: int, seed: int) -> dict[str, float]:
    rng = random.Random(seed)
    engine = Engine(network)
    due: dict[int, list[Input]] = {}
    samples: list[float] = []
    clients = sorted(network.client_events)
    for tick in range(1, ticks + 1):
        inputs = due.pop(tick, [])
        if clients and rng.random() < 0.02:
            inputs.append(ClientEvent(rng.choice(clients)))
        t0 = time.perf_counter()
        result = engine.step(inputs)
        samples.append(time.perf_counter() - t0)
        for cmd in result.outputs:
            if cmd.name == "motion.play":
                due.setdefault(tick + rng.randint(5, 30), []).append(
                    MotionFinished(str(cmd.args[0]))
                )
    samples.sort()
    return {
        "machines": len(network.machines),
        "steps_fired_per_tick": 0.0,
        "median_us": round(statistics.median(samples) * 1e6, 2),
        "p95_us": round(samples[int(0.95 * len(samples))] * 1e6, 2),
        "p99_us": round(samples[int(0.99 * len(samples))] * 1e6, 2),
    }


def fired_per_tick(network: Network, ticks: int) -> float:
    engine = Engine(network)
    total = 0
    for _ in range(ticks):
        total += len(engine.step().fired)
    return total / ticks


def check_time(network: Network, mode: str, repeat: int = 3) -> dict[str, object]:
    best = float("inf")
    report = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        report = check(network, mode)
        best = min(best, time.perf_counter() - t0)
    assert report is not None
    return {
        "ms": round(best * 1e3, 2),
        "states": report.states,
        "ok": report.ok,
        "exhaustive": report.exhaustive,
    }


def main() -> None:
    ticks = 20_000
    engine: dict[str, dict[str, float]] = {}
    for name, network in [
        ("biped_case2", example("biped_case2")),
        ("crossing", example("crossing")),
        ("ring10", ring(10)),
    ]:
        engine[name] = step_times(network, ticks, seed=1)
        engine[name]["steps_fired_per_tick"] = round(fired_per_tick(network, 500), 2)
    checker: dict[str, dict[str, object]] = {}
    for name in ("biped_case1", "biped_case2", "crossing"):
        network = example(name)
        for mode in ("any", "engine"):
            checker[f"{name}/{mode}"] = check_time(network, mode)
    checker["fingers5/any"] = check_time(load_network_text(FINGERS, "fingers.yaml"), "any")
    print(
        json.dumps(
            {
                "engine_step": engine,
                "checker": checker,
                "targets": {"step_us": 50, "thesis_check_ms": 100, "fingers_check_ms": 1000},
                "notes": [
                    "crossing/any is not ok by design: 'a car never moves on red' holds only "
                    "with the engine's round, not under an arbitrary scheduler",
                    "p99 includes pre-emption by other processes on a shared machine",
                ],
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
