"""The ``motionctl`` command: talk to a running motiond.

Examples::

    motionctl status
    motionctl goto shoulder=0.4 elbow=20deg --duration 1
    motionctl event nod
    motionctl watch                   # a live table, refreshed in place
    motionctl --json faults           # JSON for scripts

Human-readable output shows revolute joints in degrees and prismatic ones in millimetres; values
given on the command line are SI (rad, m) unless they carry a unit (``20deg``, ``15 mm``).

Exit codes: 0 done, 1 the daemon refused or failed the request, 2 bad command line, 3 no daemon.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import shutil
import sys
from collections.abc import Callable, Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any, TextIO

from motiond.controllers.config_source import parse_quantity
from motiond.daemon.api.models import COMMAND_ROUTES
from motiond.daemon.behaviour_live import BehaviourLive
from motiond.daemon.client import (
    ApiError,
    Client,
    ClientError,
    ClipNotTaught,
    DaemonNotRunning,
    StreamClosed,
    TaughtClip,
)
from motiond.daemon.kinds import DEFAULT_GOTO_PROFILE, GOTO_PROFILES, MOTION_ENDS, JointKind
from motiond.daemon.service import CLIP_NAME, TEACH_MODES
from motiond.daemon.telemetry import (
    ActiveMotion,
    LoopTiming,
    MotionRecord,
    NetworkStatus,
    OutcomeResponse,
    Reply,
    RigInfoResponse,
    Status,
)
from motiond.daemon.text_table import format_table
from motiond.daemon.zenoh_tls import ClientTLS

__all__ = ["build_parser", "main", "render_status", "render_timing"]

EXIT_OK, EXIT_REFUSED, EXIT_USAGE, EXIT_NO_DAEMON = 0, 1, 2, 3

Handler = Callable[[Client, argparse.Namespace, TextIO], int]


class UsageError(ValueError):
    """A command-line value that cannot be understood (exit code 2)."""


# --- formatting -----------------------------------------------------------------------------


def _num(value: Any, scale: float = 1.0, digits: int = 1, unit: str = "") -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return "-"
    if not math.isfinite(value):
        return "-"
    text = f"{value * scale:.{digits}f}"
    if text.startswith("-") and not text.strip("-0."):
        text = text[1:]  # no "-0.0°" for a joint at rest
    return text + unit


def _scalar(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


def render_timing(timing: LoopTiming) -> str:
    """The loop's timing statistics on one line: rate, misses, jitter, tick duration."""
    parts: list[str] = []
    target = f"/{1000.0 / timing.period_ms:.4g}" if timing.period_ms else ""
    parts.append(f"rate {timing.achieved_rate_hz:.4g}{target} Hz")
    parts.append(f"misses {timing.deadline_misses}")
    parts.append("jitter " + _percentiles(timing.jitter_ms) + " ms")
    tick = timing.stages_ms.get("tick")
    if tick is not None:
        parts.append("tick " + _percentiles(tick) + " ms")
    parts.append(f"ticks={timing.ticks}   window={timing.window}")
    return "   ".join(parts)


def _percentiles(p: Reply) -> str:
    return " ".join(f"{k} {_scalar(v)}" for k, v in p.model_dump().items())


def _kinds(info: RigInfoResponse) -> dict[str, JointKind]:
    return {j.name: j.kind for j in info.joints}


def _motion(motion: ActiveMotion) -> str:
    """``goto [shoulder, elbow] 0.12/0.50 s`` from a snapshot's ``motions`` entry."""
    names = f" [{', '.join(motion.joints)}]" if motion.joints else ""
    progress = f" {_num(motion.elapsed, 1, 2)}"
    progress += f"/{_num(motion.duration, 1, 2)} s" if motion.duration is not None else " s"
    return f"{motion.motion}{names}{progress}"


def _scale(kind: JointKind | None) -> tuple[float, str, str]:
    """Display scale, position unit and velocity unit of a joint: degrees or millimetres."""
    if kind == "prismatic":
        return 1000.0, " mm", " mm/s"
    return 180.0 / math.pi, "°", "°/s"


def render_status(status: Status, info: RigInfoResponse) -> list[str]:
    """The status snapshot as lines of a plain-text table.

    Args:
        status: the snapshot (``GET /v1/status`` or a telemetry message).
        info: the rig description (``GET /v1/info``), for joint kinds and order.
    """
    kinds = _kinds(info)
    estop = "E-STOP" if status.estop else "no"
    torque = "on" if status.torque else "off"
    head = (
        f"rig {status.rig}   tick {status.tick} (t = {_num(status.time, 1, 2)} s)"
        f"   state {status.state}   torque {torque}   e-stop {estop}"
    )
    lines = [head]
    if status.esm is not None and status.esm.states:
        lines.append("ESM: " + "  ".join(f"{m}={s}" for m, s in status.esm.states.items()))
    if status.tick >= 0:
        lines.append("loop: " + render_timing(status.timing))
    if status.network is not None:
        lines.append(_network_line(status.network))
    if status.motions:
        lines.append("motion: " + "   ".join(_motion(m) for m in status.motions))
    if status.teach is not None:
        t = status.teach
        full = "" if t.recording else " — the limit reached, recording stopped"
        lines.append(
            f"teaching: {', '.join(t.joints)} ({t.mode}, {t.rate:g} Hz): {t.samples} samples, "
            f"{t.seconds:.1f} s of {t.limit:g} s{full} (motionctl teach stops with Enter)"
        )
    if status.faults:
        lines.append(f"faults: {len(status.faults)} active (motionctl faults)")
    columns = ("joint", "position", "velocity", "effort", "goal", "temp", "volt", "age", "status")
    rows = [columns]
    joints = status.joints
    order = [n for n in kinds if n in joints] + [n for n in joints if n not in kinds]
    for name in order:
        j = joints[name]
        scale, unit, vunit = _scale(kinds.get(name))
        rows.append(
            (
                name,
                _num(j.position, scale, 1, unit),
                _num(j.velocity, scale, 1, vunit),
                _num(j.effort, 1, 3),
                _num(j.goal, scale, 1, unit),
                _num(j.temperature, 1, 1, " °C"),
                _num(j.voltage, 1, 2, " V"),
                _num(j.age, 1000, 0, " ms"),
                j.status,
            )
        )
    lines += format_table(rows, (False,) + (True,) * (len(columns) - 1))
    return lines


def _network_line(net: NetworkStatus) -> str:
    """``network lamp-follows-arm (3322eae9e70f): arm up (heartbeat 0.04 s ago)``."""
    peers = []
    for name, p in net.peers.items():
        age = "" if p.heartbeat_age is None else f", heartbeat {p.heartbeat_age:.2f} s ago"
        why = "" if p.state == "up" else f": {p.reason}"
        peers.append(f"{name} {p.state}{age}{why}")
    lost = f"lost after {net.peer_lost:g} s of silence"
    return f"network {net.name} ({net.hash}): " + "; ".join(peers) + f" ({lost})"


def _outcome_line(what: str, outcome: OutcomeResponse) -> str:
    """``event hop: accepted (tick 8932)``, ``goto: moving (tick 12, 1.00 s)``: the daemon's
    answer said once, with the tick that decided."""
    details = [f"tick {outcome.tick}"]
    duration = outcome.data.get("duration")
    if isinstance(duration, (int, float)):
        details.append(f"{duration:.2f} s")
    return f"{what}: {outcome.reason or 'accepted'} ({', '.join(details)})"


def _print_json(out: TextIO, value: Any) -> None:
    """``value`` as indented JSON; a reply as the daemon sent it."""
    if isinstance(value, Reply):
        value = value.model_dump(mode="json")
    print(json.dumps(value, indent=2, sort_keys=False), file=out)


def _outcome_json(outcome: OutcomeResponse) -> dict[str, Any]:
    return {
        "accepted": outcome.accepted,
        "reason": outcome.reason,
        "tick": outcome.tick,
        "data": dict(outcome.data),
    }


# --- parsing command-line values ------------------------------------------------------------


def _event_value(text: str | None) -> float | bool | str | None:
    if text is None:
        return None
    try:
        value = json.loads(text)
    except ValueError:
        return text
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise UsageError(f"event value must be a number, true/false or a string (got {text!r})")


def _targets(pairs: Sequence[str], kinds: Mapping[str, JointKind]) -> dict[str, float]:
    targets: dict[str, float] = {}
    for pair in pairs:
        name, sep, text = pair.partition("=")
        if not sep or not name or not text:
            raise UsageError(f"goto targets look like shoulder=0.4 or elbow=20deg (got {pair!r})")
        kind = "length" if kinds.get(name) == "prismatic" else "angle"
        try:
            targets[name] = parse_quantity(text, kind, where=name)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    return targets


def _lengths(values: Sequence[str], what: str) -> list[float]:
    try:
        return [parse_quantity(v, "length", where=what) for v in values]
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _seconds(text: str | None) -> float | None:
    if text is None:
        return None
    try:
        return parse_quantity(text, "time", where="--duration")
    except ValueError as exc:
        raise UsageError(str(exc)) from None


# --- sub-commands ---------------------------------------------------------------------------


def _status(rig: Client, args: argparse.Namespace, out: TextIO) -> int:
    status = rig.status()
    if args.json:
        _print_json(out, status)
    else:
        print("\n".join(render_status(status, rig.info())), file=out)
    return EXIT_OK


def _watch(rig: Client, args: argparse.Namespace, out: TextIO) -> int:
    info = rig.info()
    in_place = not args.json and out.isatty()
    shown = 0
    previous = 0
    try:
        with rig.telemetry(rate=args.rate) as stream:
            for snapshot in stream:
                if args.json:
                    print(snapshot.model_dump_json(), file=out, flush=True)
                else:
                    lines = render_status(snapshot, info)
                    if in_place:
                        # A wrapped line would break the count of lines to go back over.
                        width = shutil.get_terminal_size().columns
                        lines = [line[: max(width - 1, 20)] for line in lines]
                    if in_place and previous:
                        # Back to the first line of the last table, then clear below it.
                        out.write(f"\x1b[{previous}F\x1b[J")
                    elif shown:
                        out.write("\n")
                    out.write("\n".join(lines) + "\n")
                    out.flush()
                    previous = len(lines)
                shown += 1
                if args.count and shown >= args.count:
                    break
            else:
                print("motionctl: the daemon closed the stream (stopping?)", file=sys.stderr)
                return EXIT_NO_DAEMON
    except KeyboardInterrupt:
        return EXIT_OK
    return EXIT_OK


def _record_telemetry(rig: Client, args: argparse.Namespace, out: TextIO) -> int:
    """``record OUT.jsonl``: every telemetry snapshot and event-log entry of the run, in the
    recording format of :mod:`motiond.daemon.recording`, which motiond render draws."""
    from motiond.daemon.recording import DEFAULT_MAX_BYTES, parse_size, record_telemetry

    duration = _wait_seconds(args.duration) if args.duration is not None else None
    try:
        limit = DEFAULT_MAX_BYTES if args.max_size is None else parse_size(args.max_size)
    except ValueError as exc:
        raise UsageError(f"--max-size: {exc}") from None
    if not 1 <= args.rate <= 200:
        raise UsageError(f"--rate {args.rate:g}: give 1 to 200 snapshots per second")
    try:
        end = record_telemetry(
            rig, args.path, rate=args.rate, duration=duration, max_bytes=limit,
            motiond=metadata.version("motiond"),
        )  # fmt: skip
    except OSError as exc:
        raise UsageError(f"cannot write {args.path}: {exc.strerror or exc}") from None
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    missed = f", {end.missed} log entries the daemon no longer had" if end.missed else ""
    print(
        f"recorded {end.frames} snapshots and {end.events} events to {args.path} "
        f"({end.reason.replace('_', ' ')}{missed})",
        file=out,
    )
    if end.reason == "size_limit":
        print(
            f"motionctl record: stopped at the size limit ({limit} bytes) before the end; "
            "give a larger --max-size (e.g. 200MB) or a lower --rate",
            file=sys.stderr,
        )
        return EXIT_REFUSED
    return EXIT_OK if end.frames >= 1 else EXIT_REFUSED


def _record(rig: Client, args: argparse.Namespace, out: TextIO) -> int:
    """``record OUT.csv``: the run's joint trajectory, as it happens, in the joint-trajectory CSV
    of ``motiond export`` (``t,<joint>,...`` in SI units, t from the first sample): it plays
    back as a clip and exports to link poses.  Measured positions, or ``--reference``.
    ``record OUT.jsonl`` (or ``--format telemetry``): the run's telemetry recording."""
    telemetry = args.format == "telemetry" or (args.format is None and args.path.endswith(".jsonl"))
    if telemetry:
        return _record_telemetry(rig, args, out)
    duration = _wait_seconds(args.duration) if args.duration is not None else None
    info = rig.info()
    names = [j.name for j in info.joints]
    if args.joints:
        unknown = [n for n in args.joints if n not in names]
        if unknown:
            raise UsageError(f"unknown joints {', '.join(unknown)}; joints are {', '.join(names)}")
        names = list(args.joints)
    field = "reference" if args.reference else "position"
    rows = skipped = 0
    t0: float | None = None
    last_tick = -1
    t = 0.0
    try:
        with open(args.path, "w", encoding="utf-8", newline="") as f:
            f.write(",".join(["t", *names]) + "\n")
            with rig.telemetry(rate=args.rate) as stream:
                for snapshot in stream:
                    if snapshot.tick == last_tick or snapshot.tick < 0:
                        continue
                    last_tick = snapshot.tick
                    values = [getattr(snapshot.joints[n], field) for n in names]
                    if t0 is None:
                        t0 = snapshot.time
                    t = snapshot.time - t0
                    if duration is not None and t > duration + 1e-9:
                        break
                    if not all(math.isfinite(v) for v in values):
                        skipped += 1  # a joint without a measurement (stale, lost)
                        continue
                    f.write(",".join([repr(t), *(repr(float(v)) for v in values)]) + "\n")
                    rows += 1
                    if rows % 50 == 0:
                        f.flush()
    except KeyboardInterrupt:
        pass
    except OSError as exc:
        raise UsageError(f"cannot write {args.path}: {exc.strerror or exc}") from None
    note = f" ({skipped} samples without a measurement left out)" if skipped else ""
    print(
        f"recorded {rows} samples of {', '.join(names)} over {t:.2f} s to {args.path}{note}",
        file=out,
    )
    return EXIT_OK if rows >= 2 else EXIT_REFUSED


TEACH_WAIT = 60.0
"""How long ``motionctl teach`` waits for the daemon's clip [s] (the planner's limit is 10 s)."""


def _tolerance(text: str) -> float:
    """``--tolerance``: an angle (``1deg``, ``0.02``) or a length (``2mm``) [rad or m]."""
    for kind in ("angle", "length"):
        try:
            value = parse_quantity(text, kind, where="--tolerance")
        except ValueError:
            continue
        if not (math.isfinite(value) and value > 0.0):
            break
        return value
    raise UsageError(
        f"--tolerance takes an angle or a length > 0, e.g. 1deg, 0.5deg, 2mm (got {text!r})"
    )


def _teach(rig: Client, args: argparse.Namespace, out: TextIO) -> int:
    """``teach OUT.yaml``: the joints limp or compliant, moved by hand until Enter (or for
    ``--duration``), then the recording simplified by the daemon into a clip file."""
    path = Path(args.path)
    if path.suffix not in (".yaml", ".yml"):
        raise UsageError(f"the clip file must end in .yaml or .yml (got {args.path!r})")
    name = path.stem
    if not re.fullmatch(CLIP_NAME, name):
        raise UsageError(
            f"the file's name {name!r} is the clip's name: letters, digits, _ . - (at most 64)"
        )
    if not path.parent.is_dir() or not os.access(path.parent, os.W_OK):
        raise UsageError(f"cannot write {path}: {path.parent} is not a writable folder")
    tolerance = _tolerance(args.tolerance)
    duration = _seconds(args.duration)
    if duration is not None and not duration > 0.0:
        raise UsageError(f"--duration must be > 0 s (got {args.duration!r})")
    limit = _seconds(args.limit) or 120.0
    if duration is not None:
        limit = max(limit, duration + 1.0)
    outcome = rig.teach(args.joints or (), args.mode, args.rate, limit)
    joints = ", ".join(outcome.data.get("joints", args.joints or ()))
    rate = outcome.data.get("rate", args.rate)
    until = f"for {duration:g} s" if duration is not None else "Enter to stop"
    print(
        f"teaching {joints} ({args.mode}, {rate:g} Hz): move the rig by hand; {until}",
        file=sys.stderr if args.json else out,
        flush=True,
    )
    try:
        if duration is None:
            sys.stdin.readline()
        else:
            _wait_teaching(rig, duration)
    except KeyboardInterrupt:
        rig.hold()
        print(
            "motionctl teach: cancelled; the recording is dropped, the rig holds", file=sys.stderr
        )
        return EXIT_REFUSED
    try:
        clip = rig.teach_stop(tolerance, name, TEACH_WAIT)
    except ClipNotTaught as exc:
        print(f"motionctl teach: no clip: {exc.reason}", file=sys.stderr)
        return EXIT_REFUSED
    except TimeoutError:
        print(f"motionctl teach: no clip after {TEACH_WAIT:g} s", file=sys.stderr)
        return EXIT_REFUSED
    _write_atomically(path, clip.text)
    if args.json:
        # "file" is where it was written (the plan's figures name the clip's file, no folder)
        _print_json(out, {**clip.figures, "file": str(path), "motion_id": clip.motion_id})
    else:
        for line in _taught_lines(clip, path):
            print(line, file=out)
    if not args.play:
        return EXIT_OK
    started = rig.start_plan(clip.motion_id)
    return _follow(rig, "start", started, _wait_seconds(args.wait), args, out)


def _wait_teaching(rig: Client, duration: float) -> None:
    """Until the session has recorded ``duration`` [s] (the daemon's clock), or ended."""
    with rig.telemetry(rate=20) as stream:
        for snapshot in stream:
            teach = snapshot.teach
            if snapshot.tick >= 0 and (teach is None or teach.seconds >= duration):
                return
            if teach is not None and not teach.recording:
                return  # the limit was reached


def _taught_lines(clip: TaughtClip, path: Path) -> list[str]:
    worst = ", ".join(
        f"{j} {math.degrees(d):.2f}° (≤ {math.degrees(clip.tolerance[j]):.2f}°)"
        for j, d in clip.max_deviation.items()
    )
    return [
        f"wrote {path}: {clip.keys} keys from {clip.samples} samples over {clip.duration:.2f} s "
        f"({clip.rate:g} Hz)",
        f"  the clip deviates from the taught motion by at most: {worst}",
        f"  replay it: motionctl play {path}  (or: motionctl start {clip.motion_id}, within 120 s)",
    ]


def _write_atomically(path: Path, text: str) -> None:
    """``text`` to ``path``: a temporary file beside it, flushed, then renamed over it."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from None


def _command(what: str, call: Callable[[Client, argparse.Namespace], OutcomeResponse]) -> Handler:
    def run(rig: Client, args: argparse.Namespace, out: TextIO) -> int:
        outcome = call(rig, args)
        if args.json:
            _print_json(out, _outcome_json(outcome))
        else:
            label = what
            if what == "event":
                label = f"event {args.label}"
            elif what == "send":  # said as the command's own: "goto: moving (tick 12, 1.00 s)"
                label = str(args.name)
            print(_outcome_line(label, outcome), file=out)
        return EXIT_OK

    return run


def _event(rig: Client, args: argparse.Namespace, out: TextIO) -> int:
    """``event LABEL [VALUE] [--wait]``: the answer; with ``--wait``, then each motion the
    event started, until it finished (exit 0) or was cancelled or failed (exit 1, reason)."""
    wait: float | None = None
    if args.wait is not None:  # checked before the event is sent
        try:
            wait = parse_quantity(args.wait, "time", where="--wait")
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    outcome = rig.event(args.label, _event_value(args.value))
    if wait is None:
        if args.json:
            _print_json(out, _outcome_json(outcome))
        else:
            print(_outcome_line(f"event {args.label}", outcome), file=out)
        return EXIT_OK
    if not args.json:
        print(_outcome_line(f"event {args.label}", outcome), file=out, flush=True)
    records = []
    for started in outcome.motions:
        try:
            record = rig.wait_motion(started.id, wait)
        except TimeoutError:
            print(
                f"motionctl event: motion {started.id} ({started.motion}) had not ended "
                f"after --wait {args.wait}; it still runs (motionctl log follows it)",
                file=sys.stderr,
            )
            return EXIT_REFUSED
        records.append(record)
        if not args.json:
            reason = f" — {record.reason}" if record.reason else ""
            print(
                f"motion {record.id} {record.motion}: {record.status}{reason} "
                f"(tick {record.updated.tick})",
                file=out,
            )
            for line in _plan_lines(record):  # a planned motion's figures, a path's error
                print(line, file=out)
    if args.json:
        ended = [r.model_dump(mode="json") for r in records]
        _print_json(out, {**_outcome_json(outcome), "ended": ended})
    ok = all(r.status in MOTION_ENDS for r in records)
    return EXIT_OK if ok else EXIT_REFUSED


def _fields(pairs: Sequence[str]) -> dict[str, Any]:
    """``FIELD=VALUE`` pairs as a body: each VALUE read as JSON (``0.4``, ``true``,
    ``{"elbow": 0.2}``), else as text."""
    body: dict[str, Any] = {}
    for pair in pairs:
        name, sep, text = pair.partition("=")
        if not sep or not name:
            raise UsageError(f"fields look like name=value (got {pair!r})")
        try:
            body[name] = json.loads(text)
        except ValueError:
            body[name] = text
    return body


def _send(rig: Client, args: argparse.Namespace) -> OutcomeResponse:
    return rig.send(args.name, _fields(args.fields))


def _goto(rig: Client, args: argparse.Namespace) -> OutcomeResponse:
    targets = _targets(args.targets, _kinds(rig.info()))
    return rig.goto(targets, duration=_seconds(args.duration), profile=args.profile)


def _pose(rig: Client, args: argparse.Namespace) -> OutcomeResponse:
    position = _lengths(args.position, "position")
    orientation = None
    if args.quat is not None:
        try:
            orientation = [float(q) for q in args.quat]
        except ValueError:
            raise UsageError(f"--quat takes four numbers w x y z (got {args.quat})") from None
    return rig.pose(args.frame, position, orientation, duration=_seconds(args.duration))


def _plan_lines(record: MotionRecord) -> list[str]:
    """A plan's figures as ``  key: value`` lines (numbers to 4 significant digits; per-joint
    mappings on one line; lists by their length)."""

    def text(value: Any) -> str:
        if isinstance(value, bool) or value is None:
            return str(value).lower()
        if isinstance(value, float):
            return f"{value:.4g}"
        if isinstance(value, Mapping):
            return ", ".join(f"{k} {text(v)}" for k, v in value.items())
        if isinstance(value, (list, tuple)):
            if all(isinstance(v, str) for v in value):
                return ", ".join(value)
            if len(value) <= 4 and all(isinstance(v, (int, float)) for v in value):
                return "[" + ", ".join(f"{v:.4g}" for v in value) + "]"
            return f"{len(value)} points"
        return str(value)

    lines = [f"  {key}: {text(value)}" for key, value in (record.plan or {}).items()]
    if record.planning_s is not None:
        lines.append(f"  planned in: {record.planning_s:.3g} s")
    for frame, e in (record.path_error or {}).items():
        lines.append(
            f"  path error of {frame}: rms {e['rms_mm']:.3g} mm, max {e['max_mm']:.3g} mm "
            f"({e['samples']:.0f} samples)"
        )
    return lines


def _wait_seconds(text: str | None) -> float | None:
    if text is None:
        return None
    try:
        return parse_quantity(text, "time", where="--wait")
    except ValueError as exc:
        raise UsageError(str(exc)) from None


PLAN_WAIT = 30.0
"""How long ``motionctl plan`` waits for the daemon's plan [s] (the planner's limit is 10 s)."""


def _follow(
    rig: Client,
    what: str,
    outcome: OutcomeResponse,
    wait: float | None,
    args: argparse.Namespace,
    out: TextIO,
) -> int:
    """After a command that started (or is planning) motion ``outcome.motion_id``: with
    ``wait``, wait until it ends and say how (exit 1 unless it finished)."""
    if not args.json:
        print(_outcome_line(what, outcome), file=out, flush=True)
    motion_id = outcome.motion_id
    if wait is None or motion_id is None:
        if args.json:
            _print_json(out, _outcome_json(outcome))
        return EXIT_OK
    try:
        record = rig.wait_motion(motion_id, wait)
    except TimeoutError:
        print(
            f"motionctl {what}: motion {motion_id} had not ended after --wait {args.wait}; it "
            "still runs (motionctl log follows it)",
            file=sys.stderr,
        )
        return EXIT_REFUSED
    if args.json:
        _print_json(out, {**_outcome_json(outcome), "ended": record.model_dump(mode="json")})
    else:
        reason = f" — {record.reason}" if record.reason else ""
        print(f"motion {record.id} {record.motion}: {record.status}{reason}", file=out)
        for line in _plan_lines(record):
            print(line, file=out)
    return EXIT_OK if record.status in MOTION_ENDS else EXIT_REFUSED


def _goto_run(rig: Client, args: argparse.Namespace, out: TextIO) -> int:
    """``goto JOINT=VALUE ... [--profile P] [--wait]``."""
    wait = _wait_seconds(args.wait)
    return _follow(rig, "goto", _goto(rig, args), wait, args, out)


def _plan(rig: Client, args: argparse.Namespace, out: TextIO) -> int:
    """``plan FRAME X Y Z``: plan a path around the obstacles, show it, then start it on
    ``--yes`` or a "y" at the prompt (a terminal), else leave it shown for ``motionctl start``."""
    position = _lengths(args.position, "position")
    wait = _wait_seconds(args.wait)
    extra = []
    for text in args.obstacle or ():
        try:
            extra.append(json.loads(text))
        except ValueError:
            raise UsageError(
                f'--obstacle takes a JSON object, e.g. \'{{"type": "sphere", "centre": '
                f'[0.2, 0, 0.1], "radius": 0.03, "clearance": 0.01}}\' (got {text!r})'
            ) from None
    outcome = rig.plan(args.frame, position, _seconds(args.duration), False, extra)
    motion_id = outcome.motion_id
    if motion_id is None:  # pragma: no cover - a daemon that does not say which motion
        raise UsageError("the daemon's answer named no motion")
    try:
        record = rig.wait_motion(motion_id, PLAN_WAIT, until=("planned",))
    except TimeoutError:
        print(
            f"motionctl plan: no plan after {PLAN_WAIT:g} s (motion {motion_id})", file=sys.stderr
        )
        return EXIT_REFUSED
    if record.status != "planned":
        if args.json:
            _print_json(out, record.model_dump(mode="json"))
        else:
            print(f"plan {motion_id} {record.motion}: {record.status} — {record.reason}", file=out)
        return EXIT_REFUSED
    if args.json and not args.yes:
        _print_json(out, record.model_dump(mode="json"))
    elif not args.json:
        duration = f", {record.duration:.2f} s" if record.duration is not None else ""
        print(f"plan {motion_id} {record.motion}: planned{duration}", file=out)
        for line in _plan_lines(record):
            print(line, file=out)
    go = args.yes
    if not go and not args.json and sys.stdin.isatty():
        go = input("start it? [y/N] ").strip().lower() in ("y", "yes")
    if not go:
        if not args.json:
            print(
                f"not started: motionctl start {motion_id} starts it (within 120 s, if the rig "
                "has not moved)",
                file=out,
            )
        return EXIT_OK
    started = rig.start_plan(motion_id)
    return _follow(rig, "start", started, wait, args, out)


def _play(rig: Client, args: argparse.Namespace, out: TextIO) -> int:
    """``play CLIP|FILE [--speed] [--loop] [--wait]``: a clip of the rig by name, or a clip file
    (``.yaml``/``.yml``/``.csv``) sent to the daemon, which plans and checks it first."""
    wait = _wait_seconds(args.wait)
    path = Path(args.clip)
    if path.suffix in (".yaml", ".yml", ".csv") and path.is_file():
        if args.loop:
            raise UsageError("--loop plays a clip of the rig; a clip file plays once")
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise UsageError(f"cannot read {path}: {exc}") from None
        outcome = rig.play_text(text, path.name, speed=args.speed)
    else:
        outcome = rig.play(args.clip, speed=args.speed, loop=args.loop)
    return _follow(rig, "play", outcome, wait, args, out)


def _start(rig: Client, args: argparse.Namespace, out: TextIO) -> int:
    """``start MOTION_ID [--wait]``: start a plan shown first."""
    wait = _wait_seconds(args.wait)
    return _follow(rig, "start", rig.start_plan(args.motion_id), wait, args, out)


def _torque(rig: Client, args: argparse.Namespace) -> OutcomeResponse:
    return rig.torque(args.state == "on", args.joints)


def _faults(rig: Client, args: argparse.Namespace, out: TextIO) -> int:
    faults = rig.faults()
    if args.json:
        _print_json(out, faults)
        return EXIT_OK
    if not faults.active:
        print("no active faults", file=out)
    for fault in faults.active:
        fields = fault.model_dump(mode="json")
        print("ACTIVE  " + "  ".join(f"{k}={v}" for k, v in fields.items()), file=out)
    if faults.recent:
        print(f"recent ({len(faults.recent)}):", file=out)
    for entry in faults.recent:
        data = "  ".join(f"{k}={v}" for k, v in entry.data.items())
        print(f"  #{entry.seq} tick {entry.tick}  {entry.kind}  {data}", file=out)
    return EXIT_OK


def _joints(rig: Client, args: argparse.Namespace, out: TextIO) -> int:
    joints = rig.joints()
    if args.json:
        _print_json(out, {name: j.model_dump(mode="json") for name, j in joints.items()})
        return EXIT_OK
    rows = [("joint", "position", "limits")]
    for name, j in joints.items():
        scale, unit, _ = _scale(j.kind)
        limits = f"[{_num(j.lower, scale, 1)}, {_num(j.upper, scale, 1)}]{unit}"
        rows.append((name, _num(j.position, scale, 1, unit), limits))
    for line in format_table(rows, (False, True, False)):
        print(line, file=out)
    return EXIT_OK


def _info(rig: Client, args: argparse.Namespace, out: TextIO) -> int:
    info = rig.info()
    if args.json:
        _print_json(out, info)
        return EXIT_OK
    print(f"rig {info.name} at {info.rate_hz:g} Hz", file=out)
    print("joints: " + ", ".join(j.name for j in info.joints), file=out)
    for key, names in (("frames", info.frames), ("clips", info.clips), ("events", info.events)):
        print(f"{key}: {', '.join(names) or '(none)'}", file=out)
    return EXIT_OK


def _esm(rig: Client, args: argparse.Namespace, out: TextIO) -> int:
    esm = rig.esm()
    try:
        live = rig.esm_live(args.last) if esm.esm is not None else None
    except ApiError as exc:
        if exc.status != 404:  # a daemon without the live view: the states and events only
            raise
        live = None
    if args.json:
        _print_json(out, live if live is not None else esm)
        return EXIT_OK
    states = live.states if live is not None else esm.esm.states if esm.esm is not None else {}
    print("states: " + ("  ".join(f"{m}={s}" for m, s in states.items()) or "-"), file=out)
    if live is not None:
        for line in _esm_live_lines(live):
            print(line, file=out)
    print("events: " + (", ".join(esm.events) or "(none)"), file=out)
    return EXIT_OK


def _short_where(where: str) -> str:
    """``/long/path/crossing.yaml:25`` → ``crossing.yaml:25``."""
    return os.path.basename(where)


def _esm_live_lines(live: BehaviourLive) -> list[str]:
    """What each machine waits for, the last transitions and the refused inputs."""
    lines = [f"tick {live.tick} ({live.time:.3f} s); waiting for:"]
    rows = [["MACHINE", "STATE", "TRANSITION", "NEEDS", "WHERE"]]
    rows += [[w.machine, w.state, w.label, w.needs, _short_where(w.where)] for w in live.waiting]
    lines += ["  " + x for x in format_table(rows)] if live.waiting else ["  (nothing)"]
    lines.append(f"last {len(live.transitions)} transitions (of the {live.kept} kept):")
    if live.transitions:
        rows = [["TICK", "TIME", "MACHINE", "FROM -> TO", "TRANSITION", "WHY"]]
        rows += [
            [
                str(e.tick),
                f"{e.time:.3f}",
                e.machine,
                f"{e.source} -> {e.target}",
                e.label,
                e.reason,
            ]
            for e in live.transitions
        ]
        lines += ["  " + x for x in format_table(rows, right=(True, True))]
    if live.refused:
        lines.append(f"last {len(live.refused)} refused inputs:")
        rows = [["TICK", "TIME", "KIND", "INPUT", "REASON"]]
        rows += [[str(r.tick), f"{r.time:.3f}", r.kind, r.input, r.reason] for r in live.refused]
        lines += ["  " + x for x in format_table(rows, right=(True, True))]
    return lines


def _diagram(rig: Client, args: argparse.Namespace, out: TextIO) -> int:
    out.write(rig.diagram(args.format))
    return EXIT_OK


def _log(rig: Client, args: argparse.Namespace, out: TextIO) -> int:
    log = rig.log(since=args.since, kinds=args.kind or ())
    if args.json:
        _print_json(out, log)
        return EXIT_OK
    if log.missed:
        print(f"({log.missed} older entries are no longer kept)", file=out)
    for e in log.entries:
        data = "  ".join(f"{k}={v}" for k, v in e.data.items())
        print(f"#{e.seq} tick {e.tick} t={e.time:.3f}  {e.kind}  {data}", file=out)
    return EXIT_OK


# --- the parser -----------------------------------------------------------------------------


def _connection_options(parser: argparse.ArgumentParser, suppress: bool) -> None:
    """Options accepted before and after the sub-command (``motionctl --json status`` and
    ``motionctl status --json``)."""

    def default(value: Any) -> Any:
        return argparse.SUPPRESS if suppress else value

    group = parser.add_argument_group("connection and output")
    group.add_argument(
        "--socket", metavar="PATH", default=default(None), help="the daemon's Unix socket"
    )
    group.add_argument("--url", default=default(None), help="http://HOST:PORT of a TCP listener")
    group.add_argument(
        "--token",
        default=default(None),
        help="bearer token for --url or --zenoh (default: $MOTIOND_TOKEN)",
    )
    group.add_argument(
        "--zenoh",
        metavar="ENDPOINT",
        default=default(None),
        help="reach the daemon over Zenoh at ENDPOINT (tcp/127.0.0.1:7447) instead; needs --rig "
        "and pip install 'motiond[zenoh]' (docs/zenoh.md)",
    )
    group.add_argument(
        "--zenoh-ca",
        metavar="PEM",
        default=default(None),
        help="for a tls/ ENDPOINT: the CA certificate that signed the daemon's",
    )
    group.add_argument(
        "--zenoh-cert",
        metavar="PEM",
        default=default(None),
        help="for a daemon with mTLS: this client's certificate (signed by the daemon's CA)",
    )
    group.add_argument(
        "--zenoh-key",
        metavar="PEM",
        default=default(None),
        help="the private key of --zenoh-cert",
    )
    group.add_argument("--rig", default=default(None), help="rig name, to find its default socket")
    group.add_argument(
        "--timeout", type=float, default=default(10.0), help="longest wait for an answer [s]"
    )
    group.add_argument(
        "--json", action="store_true", default=default(False), help="machine-readable output"
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``motionctl``."""
    try:
        version = metadata.version("motiond")
    except metadata.PackageNotFoundError:  # pragma: no cover
        version = "unknown"
    parser = argparse.ArgumentParser(
        prog="motionctl",
        description="Talk to a running motiond (see docs/api.md).",
        epilog="Values are SI (rad, m, s) unless they carry a unit: elbow=20deg, 15mm, 500ms.",
    )
    parser.add_argument("--version", action="version", version=f"motionctl {version}")
    _connection_options(parser, suppress=False)
    common = argparse.ArgumentParser(add_help=False)
    _connection_options(common, suppress=True)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    def add(
        name: str, handler: Handler, help: str, description: str = ""
    ) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help, description=description or help, parents=[common])
        p.set_defaults(handler=handler)
        return p

    add("status", _status, "the rig's state: joints, ESM states, loop timing, torque, e-stop")
    watch = add("watch", _watch, "a live status table, refreshed in place (Ctrl-C to quit)")
    watch.add_argument("--rate", type=float, default=5.0, help="refresh rate [Hz], 1–200")
    watch.add_argument("--count", type=int, default=0, help="stop after N tables (0: never)")
    event = add(
        "event",
        _event,
        "send a client event to the behaviour network",
        "Send a client event to the behaviour network (the events of motionctl info). An "
        "event may be called stop: motionctl event stop goes to the network, which does what "
        "its transitions say; motionctl stop stops the daemon.",
    )
    event.add_argument("label", help="event label (see motionctl info)")
    event.add_argument("value", nargs="?", help="optional value: a number, true/false or text")
    event.add_argument(
        "--wait",
        nargs="?",
        const="60 min",
        metavar="DURATION",
        help="then wait until each motion the event started ends (at most DURATION, default "
        "60 min, e.g. "
        "--wait 30s); exit 1 if one was cancelled or failed",
    )
    wait_help = (
        "then wait until the motion ends (at most DURATION, default 60 min); exit 1 if it was "
        "cancelled or failed"
    )
    goto = add("goto", _goto_run, "move joints: goto shoulder=0.4 elbow=20deg")
    goto.add_argument("targets", nargs="+", metavar="JOINT=VALUE", help="rad/m, or with a unit")
    goto.add_argument("--duration", help="time to get there (e.g. 1, 1.5s, 800ms)")
    goto.add_argument(
        "--profile",
        choices=GOTO_PROFILES,
        default=DEFAULT_GOTO_PROFILE,
        help="minimum_jerk (default), quintic, or min_effort (planned off the loop: the "
        "least ∫τ² through the rig's dynamics; with --wait its figures are shown)",
    )
    goto.add_argument("--wait", nargs="?", const="60 min", metavar="DURATION", help=wait_help)
    plan = add(
        "plan",
        _plan,
        "plan a path around the obstacles: plan tool 0.2 0 0.1 [--yes]",
        "Plan a path of FRAME to the point X Y Z around the rig's obstacles: (thesis ch. 8), "
        "show it (duration, length, clearance, …), then start it with --yes or on 'y' at the "
        "prompt; otherwise it waits, shown, for motionctl start ID (120 s).",
    )
    plan.add_argument("frame", help="frame name (see motionctl info)")
    plan.add_argument("position", nargs=3, metavar="XYZ", help="x y z [m], or with a unit")
    plan.add_argument("--duration", help="time the motion takes (default: within limits)")
    plan.add_argument("--yes", action="store_true", help="start it once planned, no prompt")
    plan.add_argument(
        "--obstacle",
        action="append",
        metavar="JSON",
        help="one more obstacle for this plan, as JSON in SI units (repeatable): "
        '\'{"type": "sphere", "centre": [0.2, 0, 0.1], "radius": 0.03, "clearance": 0.01}\'',
    )
    plan.add_argument("--wait", nargs="?", const="60 min", metavar="DURATION", help=wait_help)
    start = add("start", _start, "start a plan shown first: start 12")
    start.add_argument("motion_id", type=int, help="the plan's motion id (motionctl plan says)")
    start.add_argument("--wait", nargs="?", const="60 min", metavar="DURATION", help=wait_help)
    pose = add("pose", _command("pose", _pose), "move a frame to a point: pose head 0.1 0 0.3")
    pose.add_argument("frame", help="frame name (see motionctl info)")
    pose.add_argument("position", nargs=3, metavar="XYZ", help="x y z [m], or with a unit")
    pose.add_argument("--quat", nargs=4, metavar="Q", help="orientation quaternion w x y z")
    pose.add_argument("--duration", help="time to get there")
    play = add(
        "play",
        _play,
        "play a clip: play hop, or play jump.yaml (a clip file, planned by the daemon)",
    )
    play.add_argument("clip", help="clip name (see motionctl info), or a .yaml/.csv clip file")
    play.add_argument("--wait", nargs="?", const="60 min", metavar="DURATION", help=wait_help)
    play.add_argument("--speed", type=float, default=1.0, help="time scale (1 = as authored)")
    play.add_argument("--loop", action="store_true", help="repeat until stopped")
    torque = add("torque", _command("torque", _torque), "torque on|off [JOINT ...] (all if none)")
    torque.add_argument("state", choices=("on", "off"))
    torque.add_argument("joints", nargs="*", metavar="JOINT")
    # One word, one meaning (CLI, API and Client alike): ``hold`` stops motions and holds;
    # ``stop`` is the daemon's exit path, like Ctrl+C; ``shutdown`` is an alias of ``stop``.
    exit_help = "park, turn torque off (or hold, per shutdown.then) and stop the daemon"
    add("stop", _command("stop", lambda r, a: r.stop()), exit_help)
    add("shutdown", _command("shutdown", lambda r, a: r.stop()), f"alias of stop: {exit_help}")
    add("hold", _command("hold", lambda r, a: r.hold()), "stop every motion and hold the pose")
    add("estop", _command("estop", lambda r, a: r.estop()), "emergency stop until reset")
    add("reset", _command("reset", lambda r, a: r.reset()), "clear an e-stop and latched faults")
    send = add(
        "send",
        _command("send", _send),
        "any command by name, fields as JSON: send goto positions='{\"elbow\": 0.2}'",
        "Send any command of the API by its name (POST /v1/NAME) with FIELD=VALUE body fields, "
        "each VALUE read as JSON, else as text; values are SI, no units. For commands this "
        "motionctl has no sub-command of its own.",
    )
    send.add_argument("name", choices=[r.name for r in COMMAND_ROUTES], help="the command")
    send.add_argument("fields", nargs="*", metavar="FIELD=VALUE", help="its body's fields")
    record = add(
        "record",
        _record,
        "record the run's joints to a CSV: record run.csv --duration 10s",
        "Record the joints' measured positions (or --reference) from the telemetry stream to a "
        "joint-trajectory CSV (t,<joint>,... in SI units, t from the first sample) until "
        "--duration or Ctrl+C. It plays back as a clip (clips: {name: run.csv}) and exports "
        "to link poses with motiond export.",
    )
    record.add_argument("path", help="the CSV file to write")
    record.add_argument("--rate", type=float, default=50.0, help="samples per second (≤ loop)")
    record.add_argument("--duration", help="how long (e.g. 10s); default: until Ctrl+C")
    record.add_argument("--reference", action="store_true", help="the reference, not measured")
    record.add_argument("--joints", nargs="+", metavar="JOINT", help="only these joints")
    record.add_argument(
        "--format",
        choices=("csv", "telemetry"),
        help="csv: the joints (default); telemetry: every snapshot and event, JSON lines "
        "(default for OUT.jsonl; motiond render --recording draws it)",
    )
    record.add_argument("--max-size", help="telemetry: stop at this size (default 64MB)")
    teach = add(
        "teach",
        _teach,
        "teach by demonstration: teach wave.yaml --mode compliant --tolerance 1deg",
        "Teach a motion by hand: the joints (--joints, default all) go limp (torque off) or "
        "compliant (they float on the gravity feedforward and stay where you let go); move the "
        "rig by hand, then press Enter (or give --duration). The daemon simplifies the "
        "recording into the keys of a clip within --tolerance of every sample, which is "
        "written to OUT.yaml (the clip's name is the file's); motionctl play OUT.yaml replays "
        "it, --play at once.",
    )
    teach.add_argument("path", metavar="OUT.yaml", help="the clip file to write")
    teach.add_argument("--joints", nargs="+", metavar="JOINT", help="only these joints")
    teach.add_argument("--mode", choices=TEACH_MODES, default="limp", help="default limp")
    teach.add_argument("--rate", type=float, default=50.0, help="samples per second (≤ loop)")
    teach.add_argument("--tolerance", default="1deg", help="largest deviation (default 1deg)")
    teach.add_argument("--duration", help="record this long, then stop (no Enter needed)")
    teach.add_argument("--limit", help="the longest recording (default 120s, at most 600s)")
    teach.add_argument("--play", action="store_true", help="replay the clip once written")
    teach.add_argument("--wait", nargs="?", const="60 min", metavar="DURATION", help=wait_help)
    add("faults", _faults, "active faults and the recent fault log")
    add("joints", _joints, "joint positions and limits")
    add("info", _info, "the rig: joints, frames, clips, events")
    esm = add(
        "esm",
        _esm,
        "the behaviour network: states, what it waits for, the last transitions and refusals",
    )
    esm.add_argument("--last", type=int, default=10, help="how many transitions (0-1000)")
    diagram = add("diagram", _diagram, "the behaviour network as Mermaid or Graphviz text")
    diagram.add_argument("--format", choices=("mermaid", "dot"), default="mermaid")
    log = add("log", _log, "the event log (transitions, faults, motions, rejections)")
    log.add_argument("--since", type=int, help="only entries after this sequence number")
    log.add_argument("--kind", action="append", help="only this kind (repeatable)")
    return parser


def main(argv: Sequence[str] | None = None, out: TextIO | None = None) -> int:
    """Run ``motionctl`` with ``argv``; return the exit code.

    Args:
        argv: the arguments (default: the process's).
        out: where results go (default: standard output); errors go to standard error.
    """
    out = sys.stdout if out is None else out
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler | None = getattr(args, "handler", None)
    if handler is None:
        parser.print_help(out)
        return EXIT_USAGE
    if args.socket is not None and args.url is not None:
        parser.error("give --socket or --url, not both")
    if args.zenoh is not None and (args.socket is not None or args.url is not None):
        parser.error("give --zenoh, --socket or --url, not two of them")
    if args.zenoh is not None and args.rig is None:
        parser.error("--zenoh needs --rig NAME (its keys are motiond/<rig>/…)")
    tls_files = (args.zenoh_ca, args.zenoh_cert, args.zenoh_key)
    if any(f is not None for f in tls_files) and (args.zenoh is None or args.zenoh_ca is None):
        parser.error(
            "--zenoh-ca, --zenoh-cert and --zenoh-key go with --zenoh tls/…, the "
            "certificate and key with --zenoh-ca"
        )
    if (args.zenoh_cert is None) != (args.zenoh_key is None):
        parser.error("give --zenoh-cert and --zenoh-key together (the client certificate)")
    token = args.token if args.token is not None else os.environ.get("MOTIOND_TOKEN") or None
    try:
        if args.zenoh is not None:
            tls = None if args.zenoh_ca is None else ClientTLS(*tls_files)
            try:
                client = Client.over_zenoh(
                    args.rig, args.zenoh, token=token, timeout=args.timeout, tls=tls
                )
            except ValueError as exc:  # TLS settings that do not fit the endpoint, a bad file
                parser.error(str(exc))
        else:
            client = Client(
                args.socket, url=args.url, token=token, rig=args.rig, timeout=args.timeout
            )
        with client as rig:
            return handler(rig, args, out)
    except BrokenPipeError:
        # The reader went away (motionctl watch --json | head): not an error of ours. Point
        # stdout at /dev/null so that the interpreter's final flush does not complain again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        with contextlib.suppress(OSError, ValueError):
            os.dup2(devnull, out.fileno())
        os.close(devnull)
        return EXIT_OK
    except UsageError as exc:
        print(f"motionctl {args.command}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except DaemonNotRunning as exc:
        print(f"motionctl: {exc}", file=sys.stderr)
        return EXIT_NO_DAEMON
    except ApiError as exc:
        if args.json:
            body = {"error": exc.error, "field": exc.field, "reason": exc.reason}
            print(json.dumps({**body, "status": exc.status}), file=sys.stderr)
        else:
            where = f" ({exc.field})" if exc.field else ""
            print(f"motionctl {args.command}: {exc.error}{where}: {exc.reason}", file=sys.stderr)
        return EXIT_REFUSED
    except StreamClosed as exc:
        print(f"motionctl {args.command}: {exc}", file=sys.stderr)
        return EXIT_NO_DAEMON
    except ClientError as exc:
        print(f"motionctl: {exc}", file=sys.stderr)
        return EXIT_NO_DAEMON


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
