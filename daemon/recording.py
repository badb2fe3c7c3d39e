"""Telemetry recordings: every status snapshot of a run, its event log, in one JSON-lines file.

``motionctl record run.jsonl`` writes one (``--format telemetry``); ``motiond render CONFIG
--recording run.jsonl`` draws it.  The file is JSON lines (UTF-8, one object per line, ``\\n``):

1. the **header** ``{"format": "motiond-recording", "version": 1, "rig", "model", "rate_hz",
   "loop_rate_hz", "motiond", "started", "joints", "frames"}`` — the rig's name, its kinematic
   model's name (the rig's; ``motiond render`` takes the model from the rig's config), the
   recording's rate and the loop's [Hz], the motiond version that recorded, the start time (UTC,
   ISO 8601) and the rig's joints (``name``, ``kind``, ``lower``, ``upper`` [rad or m],
   ``max_velocity``) and frames as ``GET /v1/info`` gives them;
2. then, in the order they arrived, ``{"frame": STATUS}`` — a telemetry snapshot exactly as
   the stream sends it (``GET /v1/status``'s model, SI units: joints' position, goal, effort,
   feedforward, servo health, timing, motions, faults, the ESM states) — and ``{"event":
   ENTRY}`` — an event-log entry (``seq``, ``tick``, ``time``, ``kind``, ``data``: behaviour
   transitions, refused events, faults raised and cleared, motions);
3. last, ``{"end": {"reason", "frames", "events", "missed"}}`` — why it stopped (``duration``,
   ``interrupted`` by Ctrl+C, ``size_limit``, ``stream_closed``), what it holds, and how many
   log entries the daemon no longer had for it.

Every line is flushed as it is written, so a recorder stopped by Ctrl+C (or killed) leaves a
file that reads up to its last whole line; one killed mid-line leaves a cut line, which the
reader refuses at its line number (a file without its ``end`` line reads, and says so).  The
writer stops at a size limit (:data:`DEFAULT_MAX_BYTES`) with a clear message rather than fill
a Raspberry Pi's SD card.

:func:`read_recording` refuses what it cannot read — not a recording, a newer format version, a
line that is not JSON, a snapshot that does not validate, a cut last line — as
:class:`RecordingError` ``file:line: what — what to do``.
"""

from __future__ import annotations

import datetime
import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Literal

from pydantic import ValidationError

from motiond.daemon.telemetry import JointModel, LogEntryModel, RigInfoResponse, Status

if TYPE_CHECKING:
    from motiond.daemon.client import Client, Stream
    from motiond.daemon.service import EventLogEntry

__all__ = [
    "DEFAULT_MAX_BYTES",
    "FORMAT",
    "MAX_READ_BYTES",
    "VERSION",
    "EndReason",
    "Recording",
    "RecordingEnd",
    "RecordingError",
    "RecordingHeader",
    "RecordingWriter",
    "parse_size",
    "read_recording",
    "record_telemetry",
]

FORMAT = "motiond-recording"
"""The header's ``format``: what makes a JSON-lines file a recording."""

VERSION = 1
"""The format version this motiond writes and the newest it reads."""

DEFAULT_MAX_BYTES = 64 * 1024 * 1024
"""The writer's default size limit [bytes] (64 MB: about 12 min of Luxo at 50 Hz)."""

MAX_READ_BYTES = 1024 * 1024 * 1024
"""The largest recording the reader accepts [bytes]."""

_END_RESERVE = 256
"""Bytes kept free under the size limit for the ``end`` line."""

EndReason = Literal["duration", "interrupted", "size_limit", "stream_closed"]


_UNITS = {"": 1, "b": 1, "kb": 10**3, "mb": 10**6, "gb": 10**9, "kib": 2**10, "mib": 2**20}


def parse_size(text: str) -> int:
    """A size limit as written on a command line (``64MB``, ``500 kB``, ``1000000``) [bytes].

    Raises:
        ValueError: not a size.
    """
    s = text.strip().lower().replace(" ", "")
    number = s.rstrip("kmgib")
    unit = s[len(number) :]
    try:
        value = float(number) * _UNITS[unit]
    except (ValueError, KeyError):
        raise ValueError(f"{text!r} is not a size: give bytes, or kB, MB, GB (e.g. 64MB)") from None
    if not (math.isfinite(value) and value >= 1):
        raise ValueError(f"{text!r}: a size must be at least 1 byte")
    return int(value)


class RecordingError(ValueError):
    """A recording that cannot be read: ``file:line: what — what to do``."""

    def __init__(self, file: str, line: int, problem: str) -> None:
        super().__init__(f"{file}:{line}: {problem}")
        self.file = file
        self.line = line
        self.problem = problem


@dataclass(frozen=True)
class RecordingHeader:
    """The first line of a recording.

    Attributes:
        rig: the rig's name.
        model: the name of the rig's kinematic model (the rig's name: its config holds it).
        rate_hz: the recording's snapshot rate [Hz].
        loop_rate_hz: the control loop's rate [Hz].
        motiond: the version of motiond that recorded.
        started: the start time, UTC, ISO 8601.
        joints: the rig's joints as ``GET /v1/info`` gives them.
        frames: the rig's named frames.
        version: the format version.
    """

    rig: str
    model: str
    rate_hz: float
    loop_rate_hz: float
    motiond: str
    started: str
    joints: tuple[JointModel, ...] = ()
    frames: tuple[str, ...] = ()
    version: int = VERSION

    @classmethod
    def of(cls, info: RigInfoResponse, rate_hz: float, motiond: str) -> RecordingHeader:
        """The header of a recording of the rig ``info`` at ``rate_hz`` starting now."""
        now = datetime.datetime.now(datetime.timezone.utc)
        return cls(
            rig=info.name,
            model=info.name,
            rate_hz=float(rate_hz),
            loop_rate_hz=float(info.rate_hz),
            motiond=motiond,
            started=now.isoformat(timespec="milliseconds").replace("+00:00", "Z"),
            joints=tuple(info.joints),
            frames=tuple(info.frames),
        )

    def to_json(self) -> dict[str, Any]:
        """The header line's object."""
        return {
            "format": FORMAT,
            "version": self.version,
            "rig": self.rig,
            "model": self.model,
            "rate_hz": self.rate_hz,
            "loop_rate_hz": self.loop_rate_hz,
            "motiond": self.motiond,
            "started": self.started,
            "joints": [j.model_dump(mode="json") for j in self.joints],
            "frames": list(self.frames),
        }


@dataclass(frozen=True)
class RecordingEnd:
    """The last line: why the recorder stopped and what the file holds.

    Attributes:
        reason: ``duration``, ``interrupted``, ``size_limit`` or ``stream_closed``.
        frames: snapshots written.
        events: log entries written.
        missed: log entries the daemon no longer had when the recorder asked for them.
    """

    reason: EndReason
    frames: int
    events: int
    missed: int = 0


@dataclass(frozen=True)
class Recording:
    """A recording read back.

    Attributes:
        header: its first line.
        frames: the snapshots, in file order.
        events: the log entries, in file order.
        end: its last line; None when the recorder did not finish it (killed).
        file: where it was read from.
    """

    header: RecordingHeader
    frames: tuple[Status, ...]
    events: tuple[LogEntryModel, ...]
    end: RecordingEnd | None
    file: str = "<recording>"


class RecordingWriter:
    """Writes a recording line by line, flushing each, within a size limit.

    Args:
        stream: the open text file (UTF-8, newline translation off).
        header: written at once.
        max_bytes: the size limit [bytes]; a line that would pass it is not written and
            :meth:`frame` / :meth:`event` answer False (then call :meth:`end` with
            ``size_limit``).

    Raises:
        ValueError: a limit too small to hold the header and the end line.
    """

    def __init__(
        self, stream: IO[str], header: RecordingHeader, max_bytes: int = DEFAULT_MAX_BYTES
    ) -> None:
        self._stream = stream
        self.max_bytes = int(max_bytes)
        self.size = 0
        self.frames = 0
        self.events = 0
        self.full = False
        self.ended: RecordingEnd | None = None
        line = json.dumps(header.to_json(), allow_nan=False, separators=(",", ":"))
        if len(line.encode()) + 1 + _END_RESERVE > self.max_bytes:
            raise ValueError(
                f"a size limit of {self.max_bytes} bytes cannot hold the recording's header "
                f"({len(line.encode()) + 1} bytes) and its end; give a larger --max-size"
            )
        self._write(line)

    def _write(self, line: str) -> None:
        data = line + "\n"
        self._stream.write(data)
        self._stream.flush()
        self.size += len(data.encode())

    def _room(self, line: str) -> bool:
        if self.full or len(line.encode()) + 1 + self.size + _END_RESERVE > self.max_bytes:
            self.full = True
            return False
        return True

    def frame(self, status: Status) -> bool:
        """Write one snapshot (as the telemetry stream sends it); False: no room left."""
        line = '{"frame":' + status.model_dump_json() + "}"
        if not self._room(line):
            return False
        self._write(line)
        self.frames += 1
        return True

    def event(self, entry: LogEntryModel) -> bool:
        """Write one event-log entry; False: no room left."""
        line = '{"event":' + entry.model_dump_json() + "}"
        if not self._room(line):
            return False
        self._write(line)
        self.events += 1
        return True

    def end(self, reason: EndReason, missed: int = 0) -> RecordingEnd:
        """Write the last line (once; later calls return the first end)."""
        if self.ended is None:
            self.ended = RecordingEnd(reason, self.frames, self.events, int(missed))
            body = {
                "reason": reason,
                "frames": self.frames,
                "events": self.events,
                "missed": int(missed),
            }
            self._write(json.dumps({"end": body}, separators=(",", ":")))
        return self.ended


# --- recording from a daemon ---------------------------------------------------------------


def record_telemetry(
    rig: Client,
    path: str | os.PathLike[str],
    *,
    rate: float,
    duration: float | None,
    max_bytes: int = DEFAULT_MAX_BYTES,
    motiond: str = "unknown",
    on_frame: Callable[[Status], None] | None = None,
) -> RecordingEnd:
    """Record the telemetry of the daemon behind ``rig`` (a
    :class:`~motiond.daemon.client.Client`) to ``path`` until ``duration`` [s of the loop's
    clock] has passed since the first snapshot, Ctrl+C, the size limit or the daemon closing
    the stream.

    Each new tick's snapshot at up to ``rate`` [Hz], and every event-log entry logged from the
    start on (drained between snapshots from the events stream).  ``on_frame`` is called with
    each snapshot written (tests wait on it).

    Raises:
        OSError: ``path`` cannot be written.
        ValueError: a size limit too small for the header.
    """
    from motiond.daemon.client import StreamClosed  # the client's imports stay out of readers

    info = rig.info()
    header = RecordingHeader.of(info, rate, motiond)
    reason: EndReason = "stream_closed"
    with open(path, "w", encoding="utf-8", newline="") as f:
        writer = RecordingWriter(f, header, max_bytes)
        events = rig.events()
        missed = 0
        try:
            with events, rig.telemetry(rate=rate) as stream:
                t0: float | None = None
                last_tick = -1
                for snapshot in stream:
                    if snapshot.tick == last_tick or snapshot.tick < 0:
                        continue
                    last_tick = snapshot.tick
                    if t0 is None:
                        t0 = snapshot.time
                    if duration is not None and snapshot.time - t0 > duration + 1e-9:
                        reason = "duration"
                        break
                    if not _drain(events, writer) or not writer.frame(snapshot):
                        reason = "size_limit"
                        break
                    if on_frame is not None:
                        on_frame(snapshot)
                missed = events.missed
        except KeyboardInterrupt:
            reason = "interrupted"
            missed = events.missed
        except StreamClosed:
            reason = "stream_closed"
        return writer.end(reason, missed)


def _drain(events: Stream[EventLogEntry], writer: RecordingWriter) -> bool:
    """Write the entries waiting on the events stream; False when the size limit stopped it."""
    while True:
        try:
            entry = events.receive(timeout=0.0)
        except TimeoutError:
            return True
        if not writer.event(LogEntryModel.of(entry)):
            return False


# --- reading ---------------------------------------------------------------------------------


def _fields(obj: dict[str, Any], keys: Sequence[str], file: str, line: int) -> None:
    missing = [k for k in keys if k not in obj]
    if missing:
        raise RecordingError(
            file, line, f"the header lacks {', '.join(missing)}: not a recording motiond wrote"
        )


def _header(obj: Any, file: str) -> RecordingHeader:
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        raise RecordingError(
            file,
            1,
            f'not a motiond recording (its first line has no "format": "{FORMAT}"); '
            "record one with motionctl record OUT.jsonl",
        )
    version = obj.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise RecordingError(file, 1, f"format version {version!r} is not a version number")
    if version > VERSION:
        raise RecordingError(
            file,
            1,
            f"written in format version {version} by a newer motiond ({obj.get('motiond')}); "
            f"this motiond reads version {VERSION}: upgrade motiond to read it",
        )
    _fields(obj, ("rig", "model", "rate_hz", "loop_rate_hz", "motiond", "started"), file, 1)
    try:
        joints = tuple(JointModel.model_validate(j) for j in obj.get("joints", []))
        rate = float(obj["rate_hz"])
        loop_rate = float(obj["loop_rate_hz"])
    except (ValidationError, TypeError, ValueError) as exc:
        raise RecordingError(file, 1, f"the header's values do not read: {_first(exc)}") from None
    if not (math.isfinite(rate) and rate > 0.0):
        raise RecordingError(file, 1, f"rate_hz must be > 0 (got {obj['rate_hz']!r})")
    return RecordingHeader(
        rig=str(obj["rig"]),
        model=str(obj["model"]),
        rate_hz=rate,
        loop_rate_hz=loop_rate,
        motiond=str(obj["motiond"]),
        started=str(obj["started"]),
        joints=joints,
        frames=tuple(str(f) for f in obj.get("frames", [])),
        version=version,
    )


def _first(exc: BaseException) -> str:
    if isinstance(exc, ValidationError):
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"])
        return f"{where}: {err['msg']}" if where else str(err["msg"])
    return str(exc)


@dataclass
class _Reading:
    frames: list[Status] = field(default_factory=list)
    events: list[LogEntryModel] = field(default_factory=list)
    end: RecordingEnd | None = None


def _end(body: Any, file: str, line: int) -> RecordingEnd:
    reasons = ("duration", "interrupted", "size_limit", "stream_closed")
    if not isinstance(body, dict) or body.get("reason") not in reasons:
        raise RecordingError(file, line, f"an end line needs a reason, one of {', '.join(reasons)}")
    counts = [body.get(k, 0) for k in ("frames", "events", "missed")]
    if not all(isinstance(c, int) and not isinstance(c, bool) and c >= 0 for c in counts):
        raise RecordingError(file, line, "an end line's frames, events, missed are counts ≥ 0")
    return RecordingEnd(body["reason"], counts[0], counts[1], counts[2])


def read_recording(path: str | os.PathLike[str]) -> Recording:
    """Read the recording at ``path``.

    Raises:
        RecordingError: it cannot be read — at its line (1: the header).
        OSError: no such file, or it cannot be opened.
    """
    file = str(path)
    size = Path(path).stat().st_size
    if size > MAX_READ_BYTES:
        raise RecordingError(
            file, 1, f"{size} bytes is larger than the {MAX_READ_BYTES} a recording may hold"
        )
    if size == 0:
        raise RecordingError(file, 1, "an empty file: not a recording")
    reading = _Reading()
    header: RecordingHeader | None = None
    with open(path, "rb") as f:
        for number, raw in enumerate(f, start=1):
            if not raw.endswith(b"\n"):
                raise RecordingError(
                    file,
                    number,
                    "the line is cut short (no end of line): the recording was cut while it was "
                    "written; remove this last line to read the rest",
                )
            try:
                obj = json.loads(raw.decode("utf-8"))
            except UnicodeDecodeError:
                raise RecordingError(file, number, "not UTF-8 text") from None
            except json.JSONDecodeError as exc:
                raise RecordingError(
                    file, number, f"not JSON ({exc.msg} at column {exc.colno})"
                ) from None
            if header is None:
                header = _header(obj, file)
                continue
            _line(obj, reading, file, number)
    assert header is not None  # a non-empty file has a first line
    return Recording(header, tuple(reading.frames), tuple(reading.events), reading.end, file)


def _line(obj: Any, reading: _Reading, file: str, number: int) -> None:
    if reading.end is not None:
        raise RecordingError(file, number, "a line after the recording's end line")
    if not isinstance(obj, dict) or len(obj) != 1:
        raise RecordingError(file, number, 'expected one of {"frame": …}, {"event": …}, {"end": …}')
    (key, body), *_ = obj.items()
    try:
        if key == "frame":
            reading.frames.append(Status.model_validate(body))
        elif key == "event":
            reading.events.append(LogEntryModel.model_validate(body))
        elif key == "end":
            reading.end = _end(body, file, number)
        else:
            raise RecordingError(
                file, number, f'unknown line {key!r}: expected "frame", "event" or "end"'
            )
    except ValidationError as exc:
        raise RecordingError(file, number, f"a {key} that does not read: {_first(exc)}") from None
