"""Benchmark of the ESM engine, checker and command line; prints JSON.

- engine step time (median and p99 [µs]) for biped case 2 (driven by a stand-in local
  controller whose motions finish a few ticks after they start), the street crossing, and a
  10-machine network (a token ring of 10 stations, each reporting to the next);
- checker time [ms], states and states/s per mode for every shipped example, and the search
  alone (``explore``: states/s, ms, the ticks or edges explored, in engine mode the rounds
  run, and the load average beside each figure); in engine mode the search on the network's
  compiled tick (the default) and on the engine itself (``compiled=False``, the path before
  issue 18's tick compiler) interleaved, with µs per state, the compile time per network, and
  the whole ``check`` of a freshly loaded network (the compile included) both ways;
- n free 4-state fingers, n = 5..10: with the symmetry reduction (the default; C(n+3, 3)
  orbits) and without it (``symmetry=False``, 4^n states; up to ``--full-upto``, default 7:
  8 took 16-18 s before issue 18);
- start-up of ``motiond check``, ``diagram`` and ``trace`` (median wall time of 5 runs in a
  fresh interpreter) and of the full command line (every sub-command's parser: the old path).

Targets: step <= 50 µs for <= 10 machines; each thesis model checked in < 100 ms; 8 fingers
<= 1 s and 10 within the default budget; >= 50 000 states/s on the shipped examples (search);
the offline tools start in <= 0.3 s.
Run: ``python tests/bench/bench_esm.py [--full-upto N] [--repeat N]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import statistics
import subprocess
import sys
import tempfile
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
    tick_codegen,
)
from motiond.controllers.esm import explore as explore_module
from motiond.controllers.esm.explore import AnyExplorer, EngineExplorer, explore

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


def fingers_text(n: int) -> str:
    return "machines:\n" + "".join(
        f"  finger{i}:\n    states: [Open, Closing, Closed, Opening]\n"
        '    transitions: ["Open -> Closing", "Closing -> Closed", "Closed -> Opening",'
        ' "Opening -> Open"]\n'
        for i in range(n)
    )


FINGERS = fingers_text(5)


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


def check_time(
    network: Network, mode: str, repeat: int = 3, symmetry: bool = True
) -> dict[str, object]:
    best = float("inf")
    report = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        report = check(network, mode, symmetry=symmetry, clock=time.monotonic)
        best = min(best, time.perf_counter() - t0)
    assert report is not None
    return {
        "ms": round(best * 1e3, 2),
        "states": report.states,  # both modes together for mode "both"
        "per_mode": report.detail,
        "states_per_s": round(report.states / best),
        "ok": report.ok,
        "exhaustive": report.exhaustive,
    }


def search_rate(
    network: Network, mode: str, repeat: int = 20, compiled: bool = True
) -> dict[str, object]:
    """The breadth-first search alone, best of ``repeat`` (a fresh explorer each time, its
    construction not timed): states/s, µs per state, ms, the ticks (edges) it explored and,
    in engine mode, how many rounds it ran (the others it knew); the 1-minute load average
    of the machine while it ran.  ``compiled=False``: engine mode on the engine's own tick."""
    best, states, edges, rounds = float("inf"), 0, 0, None
    load0 = os.getloadavg()[0]
    for _ in range(repeat):
        ex = AnyExplorer(network) if mode == "any" else EngineExplorer(network, compiled)
        t0 = time.perf_counter()
        g = explore(ex, 10**6)
        best = min(best, time.perf_counter() - t0)
        states, edges = len(g.keys), g.edges
        rounds = ex.rounds_run if isinstance(ex, EngineExplorer) else None
    out: dict[str, object] = {
        "states_per_s": round(states / best),
        "us_per_state": round(best * 1e6 / states, 2),
        "ms": round(best * 1e3, 3),
        "ticks" if mode == "engine" else "edges": edges,
    }
    if rounds is not None:
        out["rounds_run"] = rounds
    out["load_avg_1min"] = round(max(load0, os.getloadavg()[0]), 2)
    return out


def engine_search_ab(network: Network, repeat: int, runs: int = 5) -> dict[str, object]:
    """Engine-mode search, compiled tick vs the engine's own, ``runs`` interleaved runs of
    best-of-``repeat`` each: the median states/s and µs per state of each, every run's
    states/s, and the compile time [ms] of the network's tick (median of ``runs``)."""
    fast: list[dict[str, object]] = []
    slow: list[dict[str, object]] = []
    compile_ms: list[float] = []
    for _ in range(runs):
        tick_codegen._COMPILED.pop(network, None)
        t0 = time.perf_counter()
        tick_codegen.compiled_tick(network)
        compile_ms.append((time.perf_counter() - t0) * 1e3)
        fast.append(search_rate(network, "engine", repeat, compiled=True))
        slow.append(search_rate(network, "engine", repeat, compiled=False))

    def summary(results: list[dict[str, object]]) -> dict[str, object]:
        rates = [int(str(r["states_per_s"])) for r in results]
        per = [float(str(r["us_per_state"])) for r in results]
        return {
            "states_per_s_median": round(statistics.median(rates)),
            "us_per_state_median": round(statistics.median(per), 2),
            "states_per_s_runs": rates,
            "ms_best": min(float(str(r["ms"])) for r in results),
            "rounds_run": results[0].get("rounds_run"),
            "load_avg_1min": max(float(str(r["load_avg_1min"])) for r in results),
        }

    return {
        "compiled": summary(fast),
        "engine_tick (before)": summary(slow),
        "compile_ms_median": round(statistics.median(compile_ms), 2),
    }


def cold_check(path: Path, mode: str, compiled: bool, runs: int = 7) -> float:
    """Median wall time [ms] of ``check`` on a freshly loaded network (loading not timed;
    with ``compiled`` its tick is compiled within the call, as a one-off check does)."""
    text = path.read_text(encoding="utf-8")
    times = []
    names = vars(explore_module)  # the explorer's binding of compiled_tick
    saved = names["compiled_tick"]
    try:
        if not compiled:
            names["compiled_tick"] = lambda net: None
        for _ in range(runs):
            network = load_network_text(text, str(path))
            t0 = time.perf_counter()
            check(network, mode, clock=time.monotonic)
            times.append(time.perf_counter() - t0)
    finally:
        names["compiled_tick"] = saved
    return round(statistics.median(times) * 1e3, 3)


def startup(argv: list[str], runs: int = 5) -> float:
    """Median wall time [s] of ``python -m motiond.daemon.cli ARGV`` in a fresh interpreter."""
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "motiond.daemon.cli", *argv],
            capture_output=True,
            check=False,
        )
        times.append(time.perf_counter() - t0)
    return round(statistics.median(times), 3)


def cli_startup() -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        inputs = Path(tmp) / "in.yaml"
        inputs.write_text("ticks: 20\nauto_finish: 3\ninputs:\n  - {tick: 2, client: walk}\n")
        return {
            "check biped_case1": startup(["check", "biped_case1"]),
            "diagram crossing": startup(["diagram", "crossing"]),
            "trace biped_case2": startup(["trace", "biped_case2", "--inputs", str(inputs)]),
            "python -c pass": startup_code("pass"),
            "full command line (every parser, the old path)": startup_code(
                "from motiond.daemon.cli import build_parser; build_parser()"
            ),
        }


def startup_code(code: str, runs: int = 5) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], capture_output=True, check=False)
        times.append(time.perf_counter() - t0)
    return round(statistics.median(times), 3)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--full-upto", type=int, default=7, help="fingers checked unreduced")
    parser.add_argument("--repeat", type=int, default=20, help="searches per figure (best of)")
    args = parser.parse_args()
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
    for path in sorted(EXAMPLES.glob("*.yaml")):
        network = example(path.stem)
        for mode in ("any", "engine"):
            entry = check_time(network, mode)
            search = search_rate(network, mode, repeat=args.repeat)
            entry["search_states_per_s"] = search.pop("states_per_s")
            entry["search"] = search
            if mode == "engine":
                entry["search_ab"] = engine_search_ab(network, args.repeat)
                entry["check_cold_ms"] = {
                    "compiled (compile included)": cold_check(path, mode, True),
                    "engine_tick (before)": cold_check(path, mode, False),
                }
            checker[f"{path.stem}/{mode}"] = entry
    fingers: dict[str, dict[str, object]] = {}
    for n in range(5, 11):
        network = load_network_text(fingers_text(n), "fingers.yaml")
        entry = check_time(network, "both", repeat=1)
        entry["orbits_closed_form"] = math.comb(n + 3, 3)
        fingers[f"{n}/reduced"] = entry
        if n <= args.full_upto:
            fingers[f"{n}/full"] = check_time(network, "both", repeat=1, symmetry=False)
    print(
        json.dumps(
            {
                "engine_step": engine,
                "checker": checker,
                "fingers_both_modes": fingers,
                "cli_startup_s": cli_startup(),
                "targets": {
                    "step_us": 50,
                    "thesis_check_ms": 100,
                    "fingers8_check_s": 1.0,
                    "search_states_per_s": 50_000,
                    "cli_startup_s": 0.3,
                },
                "notes": [
                    "crossing/any is not ok by design: 'a car never moves on red' holds only "
                    "with the engine's round, not under an arbitrary scheduler",
                    "the mutants are not ok by design",
                    "p99 includes pre-emption by other processes on a shared machine",
                    "start-up includes the interpreter (python -c pass)",
                    "engine-mode search: a tick's round is run once per (memory, timers run "
                    "out, input) and reused; graphs of 3-22 states run nearly every round "
                    "once, so their states/s is the cost of a first round, not of the store",
                    "search_ab: the compiled tick (tick_codegen, the default) against the "
                    "engine's own tick (compiled=False, the path before), interleaved runs of "
                    "best-of-repeat; the compile (compile_ms_median, once per network) is not "
                    "in the search's time: check_cold_ms has it, on a freshly loaded network",
                    "PYTHONDONTWRITEBYTECODE (set on the dev machine) makes every start-up "
                    "compile motiond from source",
                ],
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
