"""Telemetry recordings (daemon/recording.py): a virtual-time run recorded through the real API
server and client reads back equal to the snapshots the loop published and to its event log;
the size limit and Ctrl+C leave valid files; a cut, corrupt or foreign file is refused at its
line.  Oracle: the lock-step daemon's own snapshots (kept by a publish listener) and log."""

from __future__ import annotations

import functools
import io
import json
import re
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from motiond.daemon import motionctl, recording
from motiond.daemon.api import ApiServer
from motiond.daemon.api.server import ApiSettings
from motiond.daemon.client import Client
from motiond.daemon.recording import (
    FORMAT,
    RecordingEnd,
    RecordingError,
    RecordingHeader,
    RecordingWriter,
    parse_size,
    read_recording,
    record_telemetry,
)
from motiond.daemon.service import SendEvent
from motiond.daemon.telemetry import LogEntryModel, RigInfoResponse, Status
from tests.daemon.lockstep_daemon import LockstepDaemon
from tests.daemon.test_api_support import short_tmp

MAX_TICKS = 4000
"""A run that has not ended by then is a failure (the recorder never stopped)."""


class Run:
    """Luxo in lock-step behind the real API server; every published snapshot kept by tick."""

    def __init__(self, socket: Path) -> None:
        self.daemon = LockstepDaemon()
        self.published: dict[int, Status] = {}
        mailbox = self.daemon.mailbox

        def keep() -> None:
            snap = mailbox.snapshot()
            self.published[snap.tick] = snap

        mailbox.add_publish_listener(keep)
        self.socket = socket
        self.server = ApiServer(self.daemon.service, ApiSettings(socket=socket))
        self.seen = threading.Condition()
        self.last_tick = -1
        self.frames = 0

    def on_frame(self, snapshot: Status) -> None:
        with self.seen:
            self.last_tick = snapshot.tick
            self.frames += 1
            self.seen.notify_all()

    def _has(self, tick: int) -> bool:
        return self.last_tick >= tick

    def drive(self, recorder: Callable[[], Any], during: Callable[[Run], None]) -> Any:
        """Run ``recorder()`` in a thread; step the loop one tick at a time, each once the
        recorder has its snapshot (or after 10 ms: the stream skips a tick that comes sooner
        than 0.8 of its period after the last it sent), calling
        ``during(self)`` once after the recorder's first snapshot; return what it returned."""
        result: list[Any] = []
        failure: list[BaseException] = []

        def work() -> None:
            try:
                result.append(recorder())
            except BaseException as exc:  # re-raised in the test's thread
                failure.append(exc)

        thread = threading.Thread(target=work, daemon=True)
        thread.start()
        called = False
        for _ in range(MAX_TICKS):
            if not thread.is_alive():
                break
            self.daemon.step()
            tick = self.daemon.mailbox.snapshot().tick
            with self.seen:
                self.seen.wait_for(functools.partial(self._has, tick), timeout=0.01)
            if not called and self.frames >= 1:
                called = True
                during(self)
        thread.join(timeout=30)
        assert not thread.is_alive(), "the recorder did not stop"
        if failure:
            raise failure[0]
        return result[0]


@pytest.fixture(scope="module")
def run() -> Iterator[Run]:
    """One daemon for the module's recordings (each test records a stretch of its run)."""
    with short_tmp() as tmp:
        r = Run(tmp / "rig.sock")
        r.server.start()
        try:
            yield r
        finally:
            r.server.stop()


def _behave(r: Run) -> None:
    """Behaviour events during the recording: a nod, and one refused (Nodding takes no hop)."""
    assert r.daemon.service.submit(SendEvent("nod")).result(timeout=0).accepted
    assert not r.daemon.service.submit(SendEvent("hop")).result(timeout=0).accepted


def test_a_recorded_run_reads_back_as_the_published_snapshots_and_the_log(
    run: Run, tmp_path: Path
) -> None:
    out = tmp_path / "run.jsonl"
    start_seq = run.daemon.mailbox.events_since(0)[0]

    def recorder() -> RecordingEnd:
        with Client(run.socket) as rig:
            return record_telemetry(
                rig, out, rate=200, duration=1.0, motiond="test", on_frame=run.on_frame
            )

    end = run.drive(recorder, _behave)
    rec = read_recording(out)
    assert end.reason == "duration"
    assert rec.end == end
    assert (rec.header.rig, rec.header.model, rec.header.motiond) == ("luxo", "luxo", "test")
    assert rec.header.rate_hz == 200.0
    info = run.daemon.service.info()
    assert rec.header.loop_rate_hz == info.rate_hz
    assert rec.header.joints == tuple(RigInfoResponse.of(info).joints)
    assert rec.header.frames == tuple(info.frames)
    # Every snapshot is the one the loop published at its tick, value for value.
    assert len(rec.frames) == end.frames >= 40
    for frame in rec.frames:
        assert frame == run.published[frame.tick]
    ticks = [f.tick for f in rec.frames]
    assert ticks == sorted(set(ticks))
    assert rec.frames[-1].time - rec.frames[0].time <= 1.0 + 1e-9
    # The events are the log's entries from the recorder's start on, in order, none left out.
    _, log = run.daemon.mailbox.events_since(start_seq)
    expected = [LogEntryModel.of(e) for e in log]
    assert len(rec.events) == end.events
    assert list(rec.events) == expected[: len(rec.events)]
    kinds = {e.kind for e in rec.events}
    assert {"transition", "rejected", "motion"} <= kinds
    moved = [t for e in rec.events if e.kind == "transition" for t in e.data["transitions"]]
    assert next((t["source"], t["target"], t["reason"]) for t in moved) == (
        "Idle",
        "Nodding",
        "client event nod",
    )
    assert [e.data["label"] for e in rec.events if e.kind == "rejected"] == ["hop"]


def test_motionctl_record_jsonl_writes_a_recording(
    run: Run, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "run.jsonl"
    real = recording.record_telemetry
    monkeypatch.setattr(
        recording, "record_telemetry", functools.partial(real, on_frame=run.on_frame)
    )
    text = io.StringIO()
    argv = ["--socket", str(run.socket), "record", str(out), "--duration", "0.3s", "--rate", "200"]
    code = run.drive(lambda: motionctl.main(argv, out=text), lambda r: None)
    assert code == 0, text.getvalue()
    rec = read_recording(out)
    assert rec.end is not None
    assert rec.end.reason == "duration"
    assert f"recorded {rec.end.frames} snapshots" in text.getvalue()
    for frame in rec.frames:
        assert frame == run.published[frame.tick]
    # --format telemetry does the same for another extension; the CSV stays the default
    parser = motionctl.build_parser()
    assert parser.parse_args(["record", "x.csv"]).format is None
    assert parser.parse_args(["record", "x.log", "--format", "telemetry"]).format == "telemetry"


def test_the_size_limit_stops_the_recorder_with_a_valid_file(run: Run, tmp_path: Path) -> None:
    out = tmp_path / "run.jsonl"
    limit = 40_000

    def recorder() -> RecordingEnd:
        with Client(run.socket) as rig:
            return record_telemetry(
                rig, out, rate=200, duration=None, max_bytes=limit, on_frame=run.on_frame
            )

    end = run.drive(recorder, lambda r: None)
    assert end.reason == "size_limit"
    assert out.stat().st_size <= limit
    rec = read_recording(out)
    assert rec.end == end
    assert len(rec.frames) == end.frames > 5


def test_ctrl_c_leaves_a_valid_file(run: Run, tmp_path: Path) -> None:
    out = tmp_path / "run.jsonl"

    first = run.frames  # the module's run has recorded before

    def interrupt_at_the_tenth(snapshot: Status) -> None:
        run.on_frame(snapshot)
        if run.frames - first == 10:
            raise KeyboardInterrupt

    def recorder() -> RecordingEnd:
        with Client(run.socket) as rig:
            return record_telemetry(
                rig, out, rate=200, duration=None, on_frame=interrupt_at_the_tenth
            )

    end = run.drive(recorder, lambda r: None)
    assert (end.reason, end.frames) == ("interrupted", 10)
    rec = read_recording(out)
    assert rec.end == end
    assert [f.tick for f in rec.frames] == [f.tick for f in rec.frames if f.tick in run.published]


# --- refusals, without a server ---------------------------------------------------------------


@pytest.fixture(scope="module")
def good_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A recording of 20 ticks of Luxo written by the writer (frames, one event, the end)."""
    daemon = LockstepDaemon()
    info = RigInfoResponse.of(daemon.mailbox.info())
    path = tmp_path_factory.mktemp("rec") / "good.jsonl"
    with open(path, "w", encoding="utf-8", newline="") as f:
        writer = RecordingWriter(f, RecordingHeader.of(info, 200.0, "test"))
        for _ in range(20):
            daemon.step()
            assert writer.frame(daemon.mailbox.snapshot())
        writer.event(LogEntryModel(seq=1, tick=3, time=0.1, kind="fault", data={"joint": "head"}))
        writer.end("duration")
    return path


def _lines(path: Path) -> list[str]:
    return path.read_text(encoding="utf-8").splitlines(keepends=True)


def _refused(tmp_path: Path, lines: list[str]) -> RecordingError:
    bad = tmp_path / "bad.jsonl"
    bad.write_text("".join(lines), encoding="utf-8")
    with pytest.raises(RecordingError, match=f"^{re.escape(str(bad))}:\\d+: ") as info:
        read_recording(bad)
    assert str(info.value).startswith(f"{bad}:{info.value.line}: ")
    return info.value


def test_the_good_file_reads(good_file: Path) -> None:
    rec = read_recording(good_file)
    assert len(rec.frames) == 20
    assert rec.events[0].data == {"joint": "head"}
    assert rec.end == RecordingEnd("duration", 20, 1, 0)


def test_a_cut_last_line_is_refused_at_its_line(good_file: Path, tmp_path: Path) -> None:
    lines = _lines(good_file)[:12]
    lines[-1] = lines[-1][: len(lines[-1]) // 2]  # killed while writing line 12
    err = _refused(tmp_path, lines)
    assert err.line == 12
    assert "cut" in err.problem


def test_a_file_without_its_end_reads_and_says_so(good_file: Path, tmp_path: Path) -> None:
    path = tmp_path / "killed.jsonl"
    path.write_text("".join(_lines(good_file)[:8]), encoding="utf-8")
    rec = read_recording(path)
    assert rec.end is None
    assert len(rec.frames) == 7


@pytest.mark.parametrize(
    ("line", "text", "words"),
    [
        (5, '{"frame": {"rig": "luxo", "tick": "soon"}}\n', "frame that does not read: tick"),
        (7, "{not json\n", "not JSON"),
        (3, '{"frame": {}, "event": {}}\n', "expected one of"),
        (4, '{"picture": {}}\n', "unknown line 'picture'"),
        (9, '{"end": {"reason": "bored"}}\n', "reason, one of"),
    ],
)
def test_a_corrupt_line_is_refused_at_its_line(
    good_file: Path, tmp_path: Path, line: int, text: str, words: str
) -> None:
    lines = _lines(good_file)
    lines[line - 1] = text
    err = _refused(tmp_path, lines)
    assert err.line == line
    assert words in err.problem


def test_a_line_after_the_end_is_refused(good_file: Path, tmp_path: Path) -> None:
    lines = _lines(good_file)
    err = _refused(tmp_path, [*lines, lines[1]])
    assert (err.line, err.problem) == (len(lines) + 1, "a line after the recording's end line")


def test_headers_it_cannot_read_are_refused_at_line_1(good_file: Path, tmp_path: Path) -> None:
    lines = _lines(good_file)
    head = json.loads(lines[0])
    newer = json.dumps({**head, "version": 2, "motiond": "9.0"}) + "\n"
    err = _refused(tmp_path, [newer, *lines[1:]])
    assert err.line == 1
    assert "format version 2 by a newer motiond (9.0)" in err.problem
    assert "upgrade" in err.problem
    csv = _refused(tmp_path, ["t,shoulder\n", "0,0.1\n"])
    assert (csv.line, "not JSON") == (1, csv.problem.split(" (")[0])
    other = _refused(tmp_path, ['{"format": "something-else"}\n'])
    assert other.line == 1
    assert FORMAT in other.problem
    lacking = {k: v for k, v in head.items() if k != "rate_hz"}
    err = _refused(tmp_path, [json.dumps(lacking) + "\n"])
    assert "lacks rate_hz" in err.problem
    assert "empty" in _refused(tmp_path, []).problem


def test_a_limit_too_small_for_the_header_is_refused() -> None:
    info = RigInfoResponse(name="r", rate_hz=100.0, joints=[], frames=[], clips=[], events=[])
    with pytest.raises(ValueError, match="cannot hold the recording's header"):
        RecordingWriter(io.StringIO(), RecordingHeader.of(info, 10.0, "x"), max_bytes=300)


def test_sizes() -> None:
    assert parse_size("64MB") == 64_000_000
    assert parse_size("500 kB") == 500_000
    assert parse_size("1000") == 1000
    assert parse_size("2MiB") == 2 * 1024 * 1024
    for bad in ("lots", "-5MB", "0", "5TB"):
        with pytest.raises(ValueError, match="size"):
            parse_size(bad)
