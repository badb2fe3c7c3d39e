"""Benchmark of the bounded loaders on hostile and large files; prints JSON.

For each input: its size [bytes], the outcome (``accepted`` or the refusal's first words),
the load time [s] (median of a few runs, without tracing) and the peak of Python allocations
[MB] (tracemalloc, one traced run), plus the process's peak RSS at the end.  Inputs: the
largest accepted (a 1 MB rig-like file just under the 200 000-value limit, a 1 MB behaviour,
the biggest bundled config), the worst refused (a billion laughs, a 50 MB file, 20 000-deep
brackets, a 1 MB list of 500 000 values, 20 000 nested parentheses in a guard, a 30 000-term
guard — accepted — a 5001-digit literal, non-UTF-8) and the range cases (``int 0..10^32``
without ``initial``, ``int 0..10^7``) loaded *and* checked.

Target (issue 12): every file up to 1 MB accepted or refused within 2 s and 100 MB.
Run: ``python tests/bench/bench_loaders.py [--runs N]``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import resource
import statistics
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from importlib import resources
from pathlib import Path

from motiond.controllers.config_source import ConfigError, load_yaml_text
from motiond.controllers.esm import check, load_network
from motiond.daemon.feasibility import validate_rig
from motiond.daemon.rig_loader import load_rig, read_config_file

CONFIGS = Path(str(resources.files("motiond.configs")))


def laughs() -> bytes:
    lines = ['a0: &a0 "lol"']
    lines += [f"a{k}: &a{k} [{', '.join([f'*a{k - 1}'] * 9)}]" for k in range(1, 10)]
    return ("\n".join(lines) + "\n").encode()


def rows(limit: int) -> bytes:
    out: list[str] = []
    size, i = 0, 0
    while True:
        line = f"k{i:06d}: {{x: 1.5, y: [1, 2, 3], name: joint}}\n"
        if size + len(line) > limit:
            return "".join(out).encode()
        out.append(line)
        size += len(line)
        i += 1


def behaviour(guard: str, var: str = "bool") -> bytes:
    return (
        "machines:\n  m:\n    states: [A, B]\n"
        f"    vars: {{x: {{type: {var}}}}}\n"
        f"    transitions:\n      - 'A -> B when {guard}'\n      - 'B -> A'\n"
    ).encode()


def big_behaviour(limit: int, machines: int = 10**9) -> bytes:
    """Many machines of a few transitions each, up to ``limit`` bytes or ``machines``."""
    head = "machines:\n"
    body: list[str] = []
    size, i = len(head), 0
    while i < machines:
        part = (
            f"  m{i}:\n    states: [A, B, C]\n    vars: {{n: 'int 0..9'}}\n    transitions:\n"
            "      - 'A -> B when n < 5 and not (n == 3)'\n      - 'B -> C: n := 4'\n"
            "      - 'C -> A'\n"
        )
        if size + len(part) > limit:
            return (head + "".join(body)).encode()
        body.append(part)
        size += len(part)
        i += 1
    return (head + "".join(body)).encode()


def long_guards(limit: int) -> bytes:
    """Four machines, 1000 transitions each, guards as long as it takes to reach ``limit``."""
    per = limit // 4000
    terms = max(1, (per - 40) // 20)
    guard = " and ".join(["(n < 5 or n > 7)"] * terms)
    parts = ["machines:\n"]
    for i in range(4):
        parts.append(f"  m{i}:\n    states: [A, B]\n    vars: {{n: 'int 0..9'}}\n")
        parts.append("    transitions:\n")
        parts += [f"      - 'A -> B when {guard}'\n"] * 999
        parts.append("      - 'B -> A'\n")
    return "".join(parts).encode()


def sensor(range_text: str) -> bytes:
    return (
        f"inputs:\n  sensors: {{d: '{range_text}'}}\n"
        "machines:\n  m:\n    states: [A, B]\n"
        "    transitions: ['A -> B when d < 20', 'B -> A when d >= 25']\n"
    ).encode()


def load_config(raw: bytes) -> object:
    with tempfile.NamedTemporaryFile("wb", suffix=".yaml", delete=False) as f:
        f.write(raw)
    try:
        text = read_config_file(f.name)
    finally:
        Path(f.name).unlink()
    return load_yaml_text(text, "bench.yaml")


def load_rig_raw(raw: bytes) -> object:
    return load_rig(raw.decode(), "rig.yaml", check_sections=validate_rig)


def load_and_check(raw: bytes) -> object:
    network = load_network(load_yaml_text(raw.decode("utf-8"), "b.yaml"))
    return check(network, "both", clock=time.monotonic)


def measure(name: str, load: Callable[[bytes], object], raw: bytes, runs: int) -> dict[str, object]:
    outcome = "accepted"
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        try:
            result = load(raw)
            if hasattr(result, "ok"):
                outcome = "checked: " + ("ok" if result.ok else "not ok")
        except ConfigError as exc:
            outcome = "refused: " + exc.problem[:70]
        times.append(time.perf_counter() - t0)
    tracemalloc.start()
    with contextlib.suppress(ConfigError):
        load(raw)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {
        "input": name,
        "bytes": len(raw),
        "outcome": outcome,
        "seconds": round(statistics.median(times), 4),
        "peak_mb": round(peak / 2**20, 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    runs = parser.parse_args().runs
    results = [
        measure("largest accepted: ~0.8 MB of mappings", load_config, rows(800_000), runs),
        measure(
            "largest accepted: 256 machines (the limit)",
            load_and_check,
            big_behaviour(2**20, 256),
            1,
        ),
        measure(
            "largest accepted: 4000 transitions (the limit), 150 000 characters",
            load_and_check,
            long_guards(200_000),
            1,
        ),
        measure(
            "1 MB behaviour: 4000 transitions with long guards",
            load_and_check,
            long_guards(2**20 - 4096),
            runs,
        ),
        measure("1 MB behaviour of 6500 machines", load_and_check, big_behaviour(2**20), runs),
        measure(
            "bundled hand.yaml (whole daemon loader)",
            load_rig_raw,
            (CONFIGS / "hand.yaml").read_bytes(),
            runs,
        ),
        measure("billion laughs (9 x 9)", load_config, laughs(), runs),
        measure("50 MB file", load_config, b"# pad\n" * (50 * 2**20 // 6), runs),
        measure("1 MB of mappings (over 200 000 values)", load_config, rows(2**20), runs),
        measure(
            "1 MB flow list of 500 000 values",
            load_config,
            b"[" + b"1," * (2**19 - 2) + b"1]",
            runs,
        ),
        measure("20 000-deep brackets", load_config, b"[" * 20_000 + b"]" * 20_000, runs),
        measure("recursive alias", load_config, b"a: &x [*x]\n", runs),
        measure("non-UTF-8", load_config, b"a: caf\xe9\n", runs),
        measure(
            "20 000 nested parentheses",
            load_and_check,
            behaviour("(" * 20_000 + "x" + ")" * 20_000),
            runs,
        ),
        measure(
            "30 000-term and chain", load_and_check, behaviour(" and ".join(["x"] * 30_000)), runs
        ),
        measure("5001-digit literal", load_and_check, behaviour("1" * 5001 + " > 0"), runs),
        measure(
            "int 0..10^32 without initial",
            load_and_check,
            behaviour("x > 5", "int 0..99999999999999999999999999999999"),
            runs,
        ),
        measure(
            "int 0..10^7 variable", load_and_check, behaviour("x > 5", "int 0..10000000"), runs
        ),
        measure("sensor int 0..100000 (abstracted)", load_and_check, sensor("int 0..100000"), runs),
    ]
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"loaders": results, "peak_rss_mb": round(rss_mb, 1)}, indent=2))


if __name__ == "__main__":
    main()
