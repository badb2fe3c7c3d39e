"""``motiond setup-motors CONFIG``: give each new servo of a rig its ID and baud rate, one at a
time.

Every servo leaves the factory with the same ID (1) and baud rate, so they cannot share a bus
until each has the ID and rate the rig config gives it.  For each servo of the config, in its
order: "connect only the shoulder servo (XL330-M288, will become ID 2 at 1000000 bit/s), then
press Enter"; the servo is found wherever it answers, its model checked against the config, its
ID and Baud Rate written (EEPROM, torque off) and read back at the new rate
(:mod:`motiond.drivers.motor_setup`).  More than one motor answering is refused, naming them,
before anything is written.

It resumes where it stopped: each servo set up is recorded in a progress file
(``$XDG_STATE_HOME/motiond/setup-motors-<rig>.json``, ``~/.local/state`` by default) and skipped
on the next run (``--restart`` forgets it); a servo already at its ID and rate is recognised and
left as it is.  ``--yes`` asks nothing, ``--joint NAME`` sets up one servo, ``--json`` prints one
JSON object.  Exit 0: every servo asked for is set up; 1: one was refused (the message says why
and what to do; the ones before it stay done); 2: bad config; 3: cannot run (the port is in use,
a daemon runs on the rig).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from motiond import drivers
from motiond.controllers.config_source import ConfigError
from motiond.daemon.rig_config import RigConfig
from motiond.daemon.rig_loader import load_rig_file
from motiond.daemon.rigs import ConfigNotFound, resolve_config
from motiond.drivers.motor_setup import (
    MotorTarget,
    SetupRefused,
    SetupResult,
    baud_register_value,
    set_up_motor,
)
from motiond.drivers.scan import FoundServo

__all__ = [
    "EXIT_BAD_CONFIG",
    "EXIT_CANNOT_RUN",
    "EXIT_DONE",
    "EXIT_REFUSED",
    "Step",
    "ask",
    "progress_path",
    "register",
    "run_setup",
]

EXIT_DONE, EXIT_REFUSED, EXIT_BAD_CONFIG, EXIT_CANNOT_RUN = 0, 1, 2, 3

DESCRIPTION = (
    "For each servo of the config, in its order: connect only that servo, press Enter; it is "
    "found at whatever baud rate, protocol and ID it has (factory defaults first), its model "
    "checked against the config, its ID and baud rate written (EEPROM, torque off) and read "
    "back at the new rate. More than one motor answering is refused before anything is written. "
    "Servos set up are recorded in $XDG_STATE_HOME/motiond/setup-motors-RIG.json and skipped "
    "by the next run (--restart forgets them). Exit 0: done; 1: a servo refused; 2: bad "
    "config; 3: the port cannot be opened or a motiond runs on the rig."
)
"""The ``--help`` description (the module docstring as plain text)."""

OpenLine = Callable[[str, int], drivers.SerialLike]
"""Opens a port at a baud rate [bit/s] for this process alone (the daemon's locked open)."""


@dataclass(frozen=True)
class Step:
    """One servo of the config to set up.

    Attributes:
        servo: The config's servo name.
        joint: The joint it drives (the servo's name when none).
        bus: The config's bus name.
        port: The bus's port.
        target: What it is to become.
    """

    servo: str
    joint: str
    bus: str
    port: str
    target: MotorTarget

    def record(self) -> dict[str, Any]:
        """Its entry in the progress file."""
        t = self.target
        return {"id": t.servo_id, "baud": t.baud, "model": t.model.name, "port": self.port}


def progress_path(rig: RigConfig, environ: dict[str, str] | None = None) -> Path:
    """The progress file of ``rig``: ``$XDG_STATE_HOME/motiond/setup-motors-<name>.json``."""
    env = os.environ if environ is None else environ
    base = env.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "motiond" / f"setup-motors-{rig.name}.json"


def _read_progress(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    done = data.get("done") if isinstance(data, dict) else None
    return done if isinstance(done, dict) else {}


def _write_progress(path: Path, config: Path, done: dict[str, Any]) -> None:
    """Write, fsync, rename: a crash leaves the previous file or the new one, never half."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump({"config": str(config), "done": done}, f, indent=2)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def plan(rig: RigConfig, joints: Sequence[str] = (), port: str | None = None) -> list[Step]:
    """The servos of ``rig`` in config order (only those of ``joints``, by joint or servo
    name, when given), each on its bus's port (or ``port``).

    Raises:
        ConfigError: An unknown name in ``joints``, a model the drivers do not know, or a baud
            rate the model has not (at the config's line).
    """
    joint_of = {j.servo: j.name for j in rig.joints.values() if j.servo is not None}
    steps = []
    for s in rig.servos.values():
        bus = rig.buses[s.bus]
        try:
            model = drivers.model_by_name(s.model)
        except drivers.ConfigurationError as exc:
            raise rig.document.error(("servos", s.name, "model"), str(exc)) from None
        try:
            baud_register_value(model, bus.baud)
        except drivers.ConfigurationError as exc:
            raise rig.document.error(("buses", s.bus, "baud"), f"servo {s.name}: {exc}") from None
        name = joint_of.get(s.name, s.name)
        target = MotorTarget(name, model, s.id, bus.baud)
        steps.append(Step(s.name, name, s.bus, port or bus.port, target))
    if joints:
        known = {n for st in steps for n in (st.servo, st.joint)}
        unknown = [j for j in joints if j not in known]
        if unknown:
            raise ConfigError(str(rig.file), 1, "--joint",
                              f"no joint or servo {', '.join(unknown)}; the rig has "
                              + ", ".join(st.joint for st in steps))  # fmt: skip
        steps = [st for st in steps if st.servo in joints or st.joint in joints]
    return steps


def _found_dict(r: SetupResult) -> dict[str, Any]:
    f = r.found
    return {"id": f.servo_id, "baud": f.baud, "protocol": f.protocol.value,
            "model": f.model or None, "model_number": f.model_number,
            "firmware": f.firmware}  # fmt: skip


def _describe(r: SetupResult) -> str:
    f, t = r.found, r.target
    head = f"found ID {f.servo_id} at {f.baud} bit/s ({f.model}, firmware {f.firmware})"
    if not r.changed:
        return f"{head}: already ID {t.servo_id} at {t.baud} bit/s, nothing to write"
    return (f"{head}; wrote {' and '.join(r.changed)} (EEPROM, torque off); now ID "
            f"{t.servo_id} at {t.baud} bit/s, read back")  # fmt: skip


def ask(text: str) -> str:
    """``input(text)``; when stdin is not a terminal (a script, a pipe) the Enter typed is not
    echoed, so a newline is printed for it: what follows starts on its own line."""
    answer = input(text)
    if not sys.stdin.isatty():
        print(flush=True)
    return answer


def _left_connected(
    found: Sequence[FoundServo], step: Step, steps: Sequence[Step], done: dict[str, Any]
) -> str:
    """For a refusal: which of the servos that answered is one set up earlier, answering where
    its joint's servo now does — the last one of a daisy chain left connected ("" if none)."""
    named = [
        f"{_where_found(f)} is the {other.joint} servo, set up earlier: disconnect it"
        for f in found
        for other in steps
        if other.servo != step.servo
        and other.port == step.port
        and done.get(other.servo) == other.record()
        and (f.servo_id, f.baud, f.protocol)
        == (other.target.servo_id, other.target.baud, other.target.protocol)
    ]
    return f" ({'; '.join(named)})" if named else ""


def _where_found(f: FoundServo) -> str:
    return f"ID {f.servo_id} at {f.baud} bit/s"


def run_setup(
    rig: RigConfig,
    steps: Sequence[Step],
    *,
    open_line: OpenLine,
    progress: Path,
    yes: bool = False,
    as_json: bool = False,
    full: bool = False,
    clock: drivers.Clock = time.monotonic,
    prompt: Callable[[str], str] = ask,
    out: Callable[[str], None] = print,
) -> int:
    """Set up ``steps`` one servo at a time (module docstring); the exit code."""
    config = Path(rig.file).resolve()
    done = _read_progress(progress)
    lines: dict[str, drivers.SerialLike] = {}  # port → the line, opened once
    report: list[dict[str, Any]] = []
    code = EXIT_DONE

    def say(text: str) -> None:
        if not as_json:
            out(text)

    try:
        for step in steps:
            t = step.target
            entry: dict[str, Any] = {"joint": step.joint, "servo": step.servo, "bus": step.bus,
                                     "target": step.record()}  # fmt: skip
            report.append(entry)
            if done.get(step.servo) == step.record():
                entry["status"] = "skipped"
                say(f"{step.joint}: set up earlier (ID {t.servo_id} at {t.baud} bit/s; "
                    f"{progress}; --restart to do it again)")  # fmt: skip
                continue
            if not yes:
                try:
                    prompt(f"connect only the {step.joint} servo ({t.model.name}, will become ID "
                           f"{t.servo_id} at {t.baud} bit/s), then press Enter ")  # fmt: skip
                except EOFError:
                    entry["status"] = "not asked"
                    say("motiond setup-motors: no answer on stdin; run with --yes (and "
                        "--joint NAME) to set up without prompts")  # fmt: skip
                    code = EXIT_REFUSED
                    break
            if step.port not in lines:
                lines[step.port] = open_line(step.port, t.baud)
            serial = lines[step.port]
            try:
                result = set_up_motor(step.port, t, serial, clock=clock, full=full, say=say)
            except (SetupRefused, drivers.ConfigurationError) as exc:
                entry["status"] = "refused"
                entry["error"] = str(exc)
                found = getattr(exc, "found", ())
                entry["found"] = [{"id": f.servo_id, "baud": f.baud, "model": f.model or None,
                                   "protocol": f.protocol.value} for f in found]  # fmt: skip
                entry["error"] += _left_connected(found, step, plan(rig), done)
                say(f"{step.joint}: refused: {entry['error']}")
                code = EXIT_REFUSED
                break
            entry["status"] = "set up" if result.changed else "already set up"
            entry["found"] = [_found_dict(result)]
            entry["wrote"] = list(result.changed)
            say(f"{step.joint}: {_describe(result)}")
            done[step.servo] = step.record()
            _write_progress(progress, config, done)
    except drivers.PortLost as exc:
        say(f"motiond setup-motors: {exc}")
        report.append({"error": str(exc)})
        code = EXIT_CANNOT_RUN
    finally:
        for serial in lines.values():
            serial.close()
    if code == EXIT_DONE:
        left = [s.joint for s in steps if done.get(s.servo) != s.record()]
        every = [s for s in plan(rig) if done.get(s.servo) != s.record()]
        if not every:
            say(f"every servo of {rig.name} is set up: connect them all, then calibrate "
                f"(motiond calibrate {rig.file}) and run motiond --config {rig.file}")  # fmt: skip
        elif not left:
            say("still to set up: " + ", ".join(s.joint for s in every))
    if as_json:
        out(json.dumps({"rig": rig.name, "progress": str(progress), "servos": report,
                        "ok": code == EXIT_DONE}, indent=2))  # fmt: skip
    return code


def _run(args: argparse.Namespace) -> int:
    from motiond.daemon.api import default_socket_path
    from motiond.daemon.commands.torque_off import daemon_answering
    from motiond.daemon.serial_lock import open_locked

    try:
        rig = load_rig_file(resolve_config(args.config))
        steps = plan(rig, args.joint or (), args.port)
    except (ConfigError, ConfigNotFound) as exc:
        print(f"motiond setup-motors: {exc}", file=sys.stderr)
        return EXIT_BAD_CONFIG
    simulated = [n for n, b in rig.buses.items() if b.backend == "sim"]
    if simulated and args.port is None:
        print(f"motiond setup-motors: {rig.file}: bus {', '.join(simulated)} is simulated "
              "(backend: sim): it has no servos to set up; to try set-up without hardware run "
              "`motiond sim CONFIG --factory --unplugged` and give its pty as --port",
              file=sys.stderr)  # fmt: skip
        return EXIT_BAD_CONFIG
    api = Path(rig.api.socket) if rig.api.socket else default_socket_path(rig.name)
    if daemon_answering(api):
        print(f"motiond setup-motors: a motiond answers on {api}: it owns the bus; stop it "
              f"first (motionctl --socket {api} stop)", file=sys.stderr)  # fmt: skip
        return EXIT_CANNOT_RUN
    progress = Path(args.progress) if args.progress else progress_path(rig)
    if args.restart:
        progress.unlink(missing_ok=True)
    try:
        return run_setup(rig, steps, open_line=open_locked, progress=progress, yes=args.yes,
                         as_json=args.json, full=args.full_search)  # fmt: skip
    except KeyboardInterrupt:
        print(f"\nmotiond setup-motors: interrupted; the servos set up so far are kept in "
              f"{progress}: run it again to go on", file=sys.stderr)  # fmt: skip
        return 130


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``setup-motors`` to the ``motiond`` command line."""
    p = sub.add_parser(
        "setup-motors",
        help="give each new servo its ID and baud rate from the config, one at a time",
        description=DESCRIPTION,
    )
    p.add_argument("config", help="rig YAML path or bundled rig name")
    p.add_argument("--joint", action="append", metavar="NAME",
                   help="set up only this joint's (or servo's) servo; repeatable")  # fmt: skip
    p.add_argument("--yes", action="store_true", help="ask nothing (the servo is connected)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--port", help="the adapter's port instead of the config's (every bus)")
    p.add_argument("--full-search", action="store_true",
                   help="search every baud rate even when a servo answered at the usual ones "
                   "(sees a second motor at an unusual rate)")  # fmt: skip
    p.add_argument("--restart", action="store_true",
                   help="forget the progress file: set up every servo again")  # fmt: skip
    p.add_argument("--progress", metavar="FILE", help=argparse.SUPPRESS)
    p.set_defaults(handler=_run)
