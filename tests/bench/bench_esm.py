"""Benchmark of the ESM engine, checker and command line; prints JSON.

- engine step time (median and p99 [µs]) for biped case 2 (driven by a stand-in local
  controller whose motions finish a few ticks after they start), the street crossing, and a
  10-machine network (a token ring of 10 stations, each reporting to the next);
- checker time [ms], states and states/s per mode for every shipped example, and the search
  alone (``explore``: states/s, ms, the ticks or edges explored, in engine mode the rounds
  run, and the load average beside each figure); in engine mode the search on the network's
  compiled tick (compiled before the search) and on the engine itself (``compiled=False``)
  interleaved, with µs per state, the explorer's construction and the search together, the
  compile time per network, and the whole ``check`` of a freshly loaded network three ways:
  as ``check`` runs it (the tick compiled only once the search has run
  ``COMPILE_AFTER_ROUNDS`` rounds or expanded ``COMPILE_AFTER_STATES`` states: never for
  the thesis models), compiled first (the compile included), and on the engine's tick;
- with ``--against REV``: the same engine-mode search and cold check interleaved with the
  search of git revision REV (its ``explore.py`` and ``tick_codegen.py`` loaded beside the
  working tree's; the rest of the package shared): the before/after of a change;
- n free 4-state fingers, n = 5..10: with the symmetry reduction (the default; C(n+3, 3)
  orbits) and without it (``symmetry=False``, 4^n states; up to ``--full-upto``, default 7:
  8 took 16-18 s before issue 18);
- start-up of ``motiond check``, ``diagram`` and ``trace`` (median wall time of 5 runs in a
  fresh interpreter) and of the full command line (every sub-command's parser: the old path).

Targets: step <= 50 µs for <= 10 machines; each thesis model checked in < 100 ms; 8 fingers
<= 1 s and 10 within the default budget; >= 50 000 states/s on the shipped examples (search);
the offline tools start in <= 0.3 s.
Run: ``python tests/bench/bench_esm.py [--full-upto N] [--repeat N] [--against REV]
[--only search]`` (``--only search``: the engine-mode search figures alone, quickly).
"""

from __future__ import annotations

import argparse
import importlib.util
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
from types import ModuleType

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
from motiond.controllers.esm import checker as checker_module
from motiond.controllers.esm import explore as explore_module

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
    network: Network,
    mode: str,
    repeat: int = 20,
    compiled: bool | None = True,
    module: ModuleType = explore_module,
) -> dict[str, object]:
    """The breadth-first search alone, best of ``repeat`` (a fresh explorer each time, its
    construction not timed; ``setup_and_search_us``: the best of construction and search
    together; ``cpu_states_per_s``: by the thread's CPU time, which pre-emption by other
    processes does not inflate): states/s, µs per state, ms, the ticks (edges) it explored
    and, in engine mode, how many rounds it ran (the others it knew); the 1-minute load
    average of the machine while it ran.  ``compiled``: engine mode on the network's compiled
    tick (True, compiled before the search), on the engine's own (False), or as ``check``
    runs it (None); ``module``: the explorer's module (another revision's, ``--against``)."""
    best, whole, cpu, states, edges, rounds = float("inf"), float("inf"), float("inf"), 0, 0, None
    load0 = os.getloadavg()[0]
    for _ in range(repeat):
        t0 = time.perf_counter()
        ex = (
            module.AnyExplorer(network)
            if mode == "any"
            else module.EngineExplorer(network, compiled)
        )
        c1, t1 = time.thread_time(), time.perf_counter()
        g = module.explore(ex, 10**6)
        t2, c2 = time.perf_counter(), time.thread_time()
        best, whole, cpu = min(best, t2 - t1), min(whole, t2 - t0), min(cpu, c2 - c1)
        states, edges = len(g.keys), g.edges
        rounds = getattr(ex, "rounds_run", None)
    out: dict[str, object] = {
        "states_per_s": round(states / best),
        "us_per_state": round(best * 1e6 / states, 2),
        "ms": round(best * 1e3, 3),
        "setup_and_search_us": round(whole * 1e6, 1),
        "cpu_states_per_s": round(states / cpu),  # the thread's CPU time: no pre-emption
        "ticks" if mode == "engine" else "edges": edges,
    }
    if rounds is not None:
        out["rounds_run"] = rounds
    out["load_avg_1min"] = round(max(load0, os.getloadavg()[0]), 2)
    return out


def _summary(results: list[dict[str, object]]) -> dict[str, object]:
    rates = [int(str(r["states_per_s"])) for r in results]
    per = [float(str(r["us_per_state"])) for r in results]
    return {
        "states_per_s_median": round(statistics.median(rates)),
        "us_per_state_median": round(statistics.median(per), 2),
        "states_per_s_runs": rates,
        "cpu_states_per_s_median": round(
            statistics.median(int(str(r["cpu_states_per_s"])) for r in results)
        ),
        "ms_best": min(float(str(r["ms"])) for r in results),
        "setup_and_search_us_median": round(
            statistics.median(float(str(r["setup_and_search_us"])) for r in results), 1
        ),
        "rounds_run": results[0].get("rounds_run"),
        "load_avg_1min": max(float(str(r["load_avg_1min"])) for r in results),
    }


def engine_search_ab(
    network: Network, repeat: int, runs: int = 5, before: ModuleType | None = None
) -> dict[str, object]:
    """Engine-mode search, compiled tick vs the engine's own (and, with ``before``, that
    revision's compiled search), ``runs`` interleaved runs of best-of-``repeat`` each: the
    median states/s and µs per state of each, every run's states/s, and the compile time
    [ms] of the network's tick (median of ``runs``)."""
    fast: list[dict[str, object]] = []
    slow: list[dict[str, object]] = []
    old: list[dict[str, object]] = []
    compile_ms: list[float] = []
    for _ in range(runs):
        tick_codegen._COMPILED.pop(network, None)
        t0 = time.perf_counter()
        tick_codegen.compiled_tick(network)
        compile_ms.append((time.perf_counter() - t0) * 1e3)
        fast.append(search_rate(network, "engine", repeat, compiled=True))
        slow.append(search_rate(network, "engine", repeat, compiled=False))
        if before is not None:
            old.append(search_rate(network, "engine", repeat, compiled=True, module=before))
    out = {
        "compiled": _summary(fast),
        "engine_tick": _summary(slow),
        "compile_ms_median": round(statistics.median(compile_ms), 2),
    }
    if before is not None:
        out["compiled, before (--against)"] = _summary(old)
    return out


def cold_check(
    path: Path, mode: str, compiled: bool | None, runs: int = 7, module: ModuleType | None = None
) -> dict[str, float]:
    """Median wall and CPU (the thread's) time [ms] of ``check`` on a freshly loaded network
    (loading not timed):
    ``compiled=None`` as ``check`` runs it, True with the tick compiled first within the
    call, False on the engine's tick; ``module``: another revision's explorer (its check as
    it ran it)."""
    text = path.read_text(encoding="utf-8")
    times, cpu = [], []
    mod = module or explore_module
    names = vars(mod)  # the explorer's binding of compiled_tick
    saved = names["compiled_tick"]
    saved_cls = names["EngineExplorer"]
    checker = vars(checker_module)
    bound = ("EngineExplorer", "explore", "SearchBudget", "Graph")  # the checker's names
    saved_checker = {n: checker[n] for n in bound}
    try:
        if compiled is False:
            names["compiled_tick"] = lambda net: None
        elif compiled is True and module is None:
            names["EngineExplorer"] = lambda net: saved_cls(net, True)
        checker.update({n: names[n] for n in bound})
        for _ in range(runs):
            network = load_network_text(text, str(path))
            c0, t0 = time.thread_time(), time.perf_counter()
            check(network, mode, clock=time.monotonic)
            times.append(time.perf_counter() - t0)
            cpu.append(time.thread_time() - c0)
    finally:
        names["compiled_tick"], names["EngineExplorer"] = saved, saved_cls
        checker.update(saved_checker)
    return {
        "wall_ms": round(statistics.median(times) * 1e3, 3),
        "cpu_ms": round(statistics.median(cpu) * 1e3, 3),
    }


def revision(rev: str) -> ModuleType:
    """``explore`` of git revision ``rev`` with its ``tick_codegen``, loaded beside the
    working tree's (as ``motiond.controllers.esm._explore_<rev>``; the rest shared)."""
    root = Path(__file__).resolve().parents[2]
    pkg = "motiond.controllers.esm"
    tag = "".join(c for c in rev if c.isalnum())
    modules: dict[str, ModuleType] = {}
    for name in ("tick_codegen", "explore"):
        text = subprocess.run(
            ["git", "show", f"{rev}:controllers/esm/{name}.py"],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        if name == "explore":  # its own revision's tick compiler
            text = text.replace("from .tick_codegen import", f"from ._tick_codegen_{tag} import")
        full = f"{pkg}._{name}_{tag}"
        path = Path(tempfile.mkdtemp()) / f"_{name}_{tag}.py"
        path.write_text(text, encoding="utf-8")
        spec = importlib.util.spec_from_file_location(full, path)
        assert spec is not None
        assert spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[full] = module
        spec.loader.exec_module(module)
        modules[name] = module
    return modules["explore"]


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


def search_only(repeat: int, before: ModuleType | None) -> dict[str, object]:
    """The engine-mode search and cold check of every shipped example (``--only search``)."""
    out: dict[str, object] = {}
    for path in sorted(EXAMPLES.glob("*.yaml")):
        network = example(path.stem)
        entry: dict[str, object] = {"search_ab": engine_search_ab(network, repeat, before=before)}
        cold = {
            "as check runs it": cold_check(path, "engine", None),
            "compiled first (compile included)": cold_check(path, "engine", True),
            "engine_tick": cold_check(path, "engine", False),
        }
        if before is not None:
            cold["before (--against), as its check ran it"] = cold_check(
                path, "engine", None, module=before
            )
        entry["check_cold_ms"] = cold
        out[path.stem] = entry
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--full-upto", type=int, default=7, help="fingers checked unreduced")
    parser.add_argument("--repeat", type=int, default=20, help="searches per figure (best of)")
    parser.add_argument("--against", help="a git revision to compare the engine search with")
    parser.add_argument("--only", choices=["search"], help="only the engine-mode search")
    args = parser.parse_args()
    before = revision(args.against) if args.against else None
    if args.only == "search":
        print(json.dumps({"engine_search": search_only(args.repeat, before)}, indent=2))
        return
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
                entry["search_ab"] = engine_search_ab(network, args.repeat, before=before)
                cold = {
                    "as check runs it": cold_check(path, mode, None),
                    "compiled first (compile included)": cold_check(path, mode, True),
                    "engine_tick": cold_check(path, mode, False),
                }
                if before is not None:
                    cold["before (--against), as its check ran it"] = cold_check(
                        path, mode, None, module=before
                    )
                entry["check_cold_ms"] = cold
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
                    "search_ab: the compiled tick (tick_codegen, compiled before the search) "
                    "against the engine's own tick (compiled=False), interleaved runs of "
                    "best-of-repeat; the compile (compile_ms_median, once per network) is not "
                    "in the search's time; setup_and_search_us adds the explorer's "
                    "construction; check_cold_ms is the whole check of a freshly loaded "
                    "network: as check runs it (the tick compiled only after "
                    "COMPILE_AFTER_ROUNDS rounds or COMPILE_AFTER_STATES states, so never for "
                    "the thesis models: their one-off check runs on the engine's tick), "
                    "compiled first, and on the engine's tick",
                    "--against REV: that revision's explorer and tick compiler interleaved "
                    "with the working tree's (its compiled search and its check as it ran it)",
                    "PYTHONDONTWRITEBYTECODE (set on the dev machine) makes every start-up "
                    "compile motiond from source",
                ],
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
