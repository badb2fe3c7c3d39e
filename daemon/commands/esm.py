"""``motiond check``, ``motiond diagram`` and ``motiond trace``: behaviours (ESM networks) offline.

FILE is a behaviour file, a rig config with a ``behaviour:`` section, or the name of a shipped
example (``biped_case2``, ``crossing``, …).  These handlers do the file I/O and the clock; the
work is done by :mod:`motiond.controllers.esm`.  ``check`` and ``diagram`` also take a network
file (top-level ``network:``, or a bundled network's name such as ``lamp_follows_arm``): the
rigs it names composed into one network (:mod:`motiond.daemon.network_file`, docs/networks.md).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from collections.abc import Iterable, Iterator
from importlib import resources
from pathlib import Path
from typing import Any

from motiond.controllers.config_source import (
    ConfigDocument,
    ConfigError,
    load_yaml_text,
    parse_quantity,
)
from motiond.controllers.esm import (
    ClientEvent,
    DriverFault,
    Engine,
    Input,
    MotionFailed,
    MotionFinished,
    Network,
    PeerJoined,
    PeerLost,
    SensorSample,
    TickResult,
    check,
    load_network,
    to_dot,
    to_mermaid,
    trace_to_mermaid,
)
from motiond.daemon import exit_codes
from motiond.daemon.config_file import read_config_file
from motiond.daemon.exit_codes import quiet_stdout

__all__ = ["examples", "register"]


def examples() -> dict[str, Path]:
    """The shipped example behaviours: name → path."""
    folder = resources.files("motiond.controllers.esm") / "examples"
    return {Path(str(p)).stem: Path(str(p)) for p in folder.iterdir() if str(p).endswith(".yaml")}


MAX_TRACE_TICKS = 100_000
"""The most ticks ``motiond trace`` runs (1000 s at 100 Hz)."""


def _read(name: str) -> tuple[str, str]:
    path = Path(name)
    if path.exists():
        return read_config_file(path), str(path)
    shipped = examples()
    if name in shipped:  # reported under a short name; `motiond where`-style paths are long
        return read_config_file(shipped[name], f"examples/{name}.yaml"), f"examples/{name}.yaml"
    raise ConfigError(
        name,
        0,
        "(file)",
        f"no such file (and no shipped example of that name: {', '.join(sorted(shipped))})",
    )


def _cli_params(args: argparse.Namespace) -> dict[str, Any]:
    """``--param NAME=VALUE`` (repeatable) → the overrides (VALUE read as YAML: ``20 s``,
    ``3``, ``0.5``, ``true``)."""
    out: dict[str, Any] = {}
    for item in getattr(args, "param", None) or []:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ConfigError("--param", 0, item, "expected NAME=VALUE, e.g. green=20s")
        out[name.strip()] = load_yaml_text(value.strip() or "''", "--param").data
    return out


def _load(args: argparse.Namespace) -> Network | None:
    """The network of ``args.file`` with ``--param`` overrides; a rig whose ``behaviour:`` is
    ``{file: PATH, params: {...}}`` loads PATH (relative to the rig) with the rig's parameters,
    ``--param`` taking precedence."""
    try:
        text, file = _read(args.file)
        doc = load_yaml_text(text, file)
        overrides: ConfigDocument | None = None
        data = doc.data
        section = data.get("behaviour") if isinstance(data, dict) else None
        if isinstance(section, dict) and "file" in section and "machines" not in section:
            rig = doc.sub(("behaviour",))
            if "params" in section:
                overrides = rig.sub(("params",))
            path = Path(file).parent / str(section["file"])
            doc = load_yaml_text(read_config_file(path), str(path))
        cli = _cli_params(args)
        if cli:
            merged = dict(overrides.data or {}) if overrides is not None else {}
            overrides = ConfigDocument("--param", merged | cli, {})
        return load_network(doc, rate_hz=_rate(args, data), params=overrides)
    except ConfigError as exc:
        print(f"motiond: {exc}", file=sys.stderr)
        return None


def _rate(args: argparse.Namespace, data: Any) -> float | None:
    """``--rate``, else a rig config's ``loop: {rate: …}`` (the rate the daemon runs its
    behaviour at), else None (the behaviour's own ``rate:``)."""
    if args.rate is not None:
        return float(args.rate)
    loop = data.get("loop") if isinstance(data, dict) else None
    if isinstance(loop, dict) and "rate" in loop:
        try:
            return parse_quantity(loop["rate"], "frequency", where="loop.rate")
        except ValueError:
            return None  # the behaviour's own rate: (check-config reports the rig's error)
    return None


def _emit(lines: Iterable[str], code: int) -> int:
    """Print ``lines``; a reader that went away (``| head``) keeps the verdict's ``code``."""
    try:
        for line in lines:
            print(line, end="")
        sys.stdout.flush()
    except BrokenPipeError:
        quiet_stdout()
    return code


def _network_path(name: str) -> Path | None:
    """The network file ``name`` means, if it is one: a file whose top key is ``network:``,
    or a network bundled in ``configs/networks/`` (not a shipped example of that name)."""
    path = Path(name)
    if path.is_file():
        try:
            head = read_config_file(path)
        except ConfigError:
            return None  # reported by the behaviour path, as before
        return path if re.search(r"^network\s*:", head, re.M) else None
    if name in examples():
        return None
    bundled = resources.files("motiond.configs.networks") / f"{name.removesuffix('.yaml')}.yaml"
    return Path(str(bundled)) if bundled.is_file() else None


def _check_network(args: argparse.Namespace, path: Path) -> int:
    """``motiond check NETWORK``: the rigs, links and peers as one network, mode any."""
    from motiond.daemon.network_file import check_rig_network, read_rig_network

    try:
        net = read_rig_network(path)
        report = check_rig_network(
            net,
            "any",
            budget=args.max_states,
            clock=time.monotonic,
            max_seconds=args.max_seconds,
            max_memory=args.max_memory,
        )
    except ConfigError as exc:
        print(f"motiond: {exc}", file=sys.stderr)
        return exit_codes.REFUSED
    rigs = ", ".join(f"{p.rig} ({p.config.name})" for p in net.parts.values())
    lines = [
        f"network {net.name} (hash {net.hash[:12]}): rigs {rigs}; {len(net.links)} links, "
        f"{len(net.streams)} streams; checked in mode any (every interleaving, any delay, any "
        "loss); timed properties (whenever:) are checked per rig, the rigs' clocks not being "
        "synchronised\n",
        report.render() + "\n",
    ]
    return _emit(lines, exit_codes.OK if report.ok else exit_codes.FAILED)


def _check(args: argparse.Namespace) -> int:
    path = _network_path(args.file)
    if path is not None:
        return _check_network(args, path)
    network = _load(args)
    if network is None:
        return exit_codes.REFUSED
    report = check(
        network,
        args.mode,
        args.max_states,
        clock=time.monotonic,
        max_seconds=args.max_seconds,
        max_memory=args.max_memory,
        symmetry=not args.no_symmetry,
    )
    lines = [report.render() + "\n"]
    if args.mermaid:
        for finding in report.findings:
            if finding.counterexample:
                lines.append(f"\n%% {finding.where}: {finding.message}\n")
                lines.append(trace_to_mermaid(network, finding.counterexample))
    code = exit_codes.OK if report.ok else exit_codes.FAILED
    strict = args.strict and any(f.kind == "timing_only" for f in report.findings)
    if report.ok and strict:
        code = exit_codes.FAILED
    code = _emit(lines, code)
    if report.ok and strict:
        print(
            "motiond: --strict: a property holds only because of priorities/timing", file=sys.stderr
        )
    return code


def _diagram(args: argparse.Namespace) -> int:
    path = _network_path(args.file)
    network: Network | None
    if path is not None:
        from motiond.daemon.network_file import compose_rig_network, read_rig_network

        try:
            network = compose_rig_network(read_rig_network(path))
        except ConfigError as exc:
            print(f"motiond: {exc}", file=sys.stderr)
            return exit_codes.REFUSED
    else:
        network = _load(args)
    if network is None:
        return exit_codes.REFUSED
    if args.format == "dot":
        text = to_dot(network)
    else:
        text = to_mermaid(network, composition=args.composition)
    return _emit([text], exit_codes.OK)


def _input(doc: ConfigDocument, i: int, item: Any) -> tuple[int, Input]:
    path = ("inputs", i)
    if not isinstance(item, dict) or "tick" not in item:
        raise doc.error(
            path,
            "each input is a mapping with tick: and one of client:, "
            "finished:, failed:, fault:, lost:, joined:, sensor:",
        )
    tick = item["tick"]
    if isinstance(tick, bool) or not isinstance(tick, int) or not 1 <= tick <= MAX_TRACE_TICKS:
        raise doc.error(
            (*path, "tick"), f"tick must be an integer in 1..{MAX_TRACE_TICKS} (got {tick!r})"
        )
    if "client" in item:
        return tick, ClientEvent(str(item["client"]), item.get("value"))
    if "finished" in item:
        return tick, MotionFinished(str(item["finished"]))
    if "failed" in item:
        return tick, MotionFailed(str(item["failed"]), str(item.get("reason", "")))
    if "fault" in item:
        return tick, DriverFault(str(item["fault"]), str(item.get("kind", "")))
    if "lost" in item:
        return tick, PeerLost(str(item["lost"]))
    if "joined" in item:
        return tick, PeerJoined(str(item["joined"]))
    if "sensor" in item:
        if "value" not in item:
            raise doc.error(path, "a sensor sample needs value:")
        return tick, SensorSample(str(item["sensor"]), item["value"])
    raise doc.error(
        path, "an input needs one of client:, finished:, failed:, fault:, lost:, joined:, sensor:"
    )


def _ticks(doc: ConfigDocument, value: Any, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_TRACE_TICKS:
        raise doc.error(
            (key,) if key else (),
            f"{key or 'the last tick'} must be an integer in 1..{MAX_TRACE_TICKS} (got {value!r})",
        )
    return value


def _trace(args: argparse.Namespace) -> int:
    network = _load(args)
    if network is None:
        return exit_codes.REFUSED
    try:
        doc = load_yaml_text(read_config_file(args.inputs), args.inputs)
        data = doc.data or {}
        if not isinstance(data, dict):
            raise doc.error((), "the inputs file is a mapping: ticks:, auto_finish:, inputs:")
        raw_inputs = data.get("inputs", []) or []
        if not isinstance(raw_inputs, list):
            raise doc.error(("inputs",), "inputs: is a list of {tick: N, client: …} items")
        timed: dict[int, list[Input]] = {}
        for i, item in enumerate(raw_inputs):
            tick, event = _input(doc, i, item)
            timed.setdefault(tick, []).append(event)
        if args.ticks is not None:
            if not 1 <= args.ticks <= MAX_TRACE_TICKS:
                raise ConfigError(
                    "--ticks", 0, "--ticks", f"must be in 1..{MAX_TRACE_TICKS} (got {args.ticks})"
                )
            ticks = int(args.ticks)
        elif data.get("ticks") is not None:
            ticks = _ticks(doc, data["ticks"], "ticks")
        else:
            ticks = _ticks(doc, max(timed, default=0) + 10, "")
        auto = data.get("auto_finish")
    except ConfigError as exc:
        print(f"motiond: {exc}", file=sys.stderr)
        return exit_codes.REFUSED
    engine = Engine(network)
    results: list[TickResult] = []
    for tick in range(1, ticks + 1):
        result = engine.step(timed.pop(tick, []))
        if isinstance(auto, int) and not isinstance(auto, bool):
            # a stand-in local controller: every motion finishes `auto_finish` ticks later
            for cmd in result.outputs:
                if cmd.name == "motion.play":
                    timed.setdefault(tick + auto, []).append(MotionFinished(str(cmd.args[0])))
        results.append(result)
    if args.format == "mermaid":
        return _emit([trace_to_mermaid(network, results)], exit_codes.OK)
    return _emit(_trace_lines(results, args.format), exit_codes.OK)


def _trace_lines(results: list[TickResult], fmt: str) -> Iterator[str]:
    for r in results:
        if r.quiet:
            continue
        if fmt == "json":
            record = {
                "tick": r.tick,
                "states": r.snapshot.states,
                "variables": r.snapshot.variables,
                "fired": list(r.snapshot.fired_steps),
                "outputs": [
                    {"command": c.name, "args": list(c.args), "machine": c.machine}
                    for c in r.outputs
                ],
                "rejected": [{"input": repr(x.input), "reason": x.reason} for x in r.rejected],
                "errors": list(r.errors),
            }
            yield json.dumps(record) + "\n"
            continue
        yield f"tick {r.tick}: " + " ".join(f"{k}={v}" for k, v in r.snapshot.states.items()) + "\n"
        for s in r.snapshot.fired_steps:
            yield f"  fired  {s}\n"
        for c in r.outputs:
            yield f"  output {c}   [{c.machine}]\n"
        for x in r.rejected:
            yield f"  reject {x.input}: {x.reason}\n"
        for e in r.errors:
            yield f"  error  {e}\n"


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``check``, ``diagram`` and ``trace`` to the ``motiond`` command line."""
    file_help = (
        "a behaviour YAML, a rig YAML with a behaviour: section, a shipped example, or a "
        "network file (network:, or a bundled network's name)"
    )
    p = sub.add_parser(
        "check",
        help="validate and verify a behaviour (exit 0 verified, 1 failed, 2 refused input, "
        "70 internal error)",
    )
    p.add_argument("file", help=file_help)
    p.add_argument(
        "--mode",
        choices=("any", "engine", "both"),
        default="both",
        help="any: every interleaving; engine: exact ticks; both (default)",
    )
    p.add_argument("--rate", type=float, default=None, help="control rate [Hz] for after:")
    p.add_argument("--max-states", type=int, default=None, help="state budget")
    p.add_argument(
        "--max-seconds",
        type=float,
        default=None,
        help="time budget [s] (default: the behaviour's verify: max_seconds, else 60)",
    )
    p.add_argument(
        "--max-memory",
        type=float,
        default=None,
        help="memory budget [MB] (default: the behaviour's verify: max_memory, else 1000)",
    )
    p.add_argument(
        "--mermaid",
        action="store_true",
        help="also print each counterexample as a Mermaid sequence diagram",
    )
    p.add_argument(
        "--no-symmetry",
        action="store_true",
        help="explore every state: no symmetry reduction of interchangeable machines",
    )
    p.add_argument(
        "--strict",
        action="store_true",
        help="fail when a property holds only because of priorities/timing",
    )
    p.add_argument(
        "--param",
        action="append",
        metavar="NAME=VALUE",
        help="override a parameter of the behaviour (params:), e.g. --param green=20s; repeatable",
    )
    p.set_defaults(handler=_check)
    d = sub.add_parser("diagram", help="draw a behaviour as Mermaid or Graphviz DOT")
    d.add_argument("file", help=file_help)
    d.add_argument("--format", choices=("mermaid", "dot"), default="mermaid")
    d.add_argument(
        "--composition",
        action="store_true",
        help="Mermaid: the machines and their channels instead of the states",
    )
    d.add_argument("--rate", type=float, default=None, help=argparse.SUPPRESS)
    d.add_argument(
        "--param",
        action="append",
        metavar="NAME=VALUE",
        help="override a parameter of the behaviour (params:), e.g. --param green=20s; repeatable",
    )
    d.set_defaults(handler=_diagram)
    t = sub.add_parser("trace", help="run a behaviour on timed inputs and print the trace")
    t.add_argument("file", help=file_help)
    t.add_argument(
        "--inputs",
        required=True,
        help="YAML: ticks: N, auto_finish: K, inputs: [{tick: 3, client: walk}, …]",
    )
    t.add_argument("--ticks", type=int, default=None, help="how many ticks to run")
    t.add_argument("--rate", type=float, default=None, help="control rate [Hz] for after:")
    t.add_argument("--format", choices=("text", "json", "mermaid"), default="text")
    t.add_argument(
        "--param",
        action="append",
        metavar="NAME=VALUE",
        help="override a parameter of the behaviour (params:), e.g. --param green=20s; repeatable",
    )
    t.set_defaults(handler=_trace)
