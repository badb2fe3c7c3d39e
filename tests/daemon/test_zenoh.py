"""The real ``motiond --sim`` with ``api.zenoh`` on 127.0.0.1 (multicast scouting off), driven
over Zenoh and compared with the same daemon over its Unix socket (the oracle: the HTTP API the
rest of tests/daemon verifies).

One daemon for the module (its start-up costs seconds); the tests leave the lamp idle.
"""

from __future__ import annotations

import io
import itertools
import json
import os
import socket
import threading
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from motiond.daemon import motionctl
from motiond.daemon.api.zenoh_bridge import parse_answer_attachment
from motiond.daemon.client import (
    ApiError,
    Client,
    CommandRejected,
    DaemonNotRunning,
    InvalidRequest,
    NotFound,
    StreamClosed,
    Unauthorized,
)
from motiond.daemon.service import EventLogEntry
from motiond.daemon.telemetry import Status
from tests.daemon.zenoh_support import ANSWER, TOKEN, Daemon, raw_session, zenoh_daemon

zenoh = pytest.importorskip("zenoh", reason="the zenoh extra is not installed (motiond[zenoh])")


@pytest.fixture(scope="module")
def daemon() -> Iterator[Daemon]:
    with zenoh_daemon() as running:
        yield running


_raw_session = raw_session


def _raw_get(
    session: Any, key: str, payload: bytes | None, attachment: bytes | None
) -> tuple[int | None, bytes]:
    replies = list(session.get(key, payload=payload, attachment=attachment, timeout=ANSWER))
    assert len(replies) == 1, f"{len(replies)} replies to {key}"
    sample = replies[0].ok
    assert sample is not None, replies[0].err.payload.to_string()
    att = None if sample.attachment is None else sample.attachment.to_bytes()
    return parse_answer_attachment(att), sample.payload.to_bytes()


def _error_of(call: Any) -> tuple[type[ApiError], int, str, str, str]:
    with pytest.raises(ApiError, match=r"\S") as info:  # any error: the caller compares every field
        call()
    e = info.value
    return type(e), e.status, e.error, e.field, e.reason


def _idle(status: Status) -> bool:
    return status.esm is not None and status.esm.states == {"lamp": "Idle"} and not status.motions


def _wait_idle(client: Client, after: int = -1) -> None:
    """Until a snapshot published after tick ``after`` shows the lamp idle (the snapshot the
    API serves is the last published one: it may predate a command just answered); waits on
    the telemetry stream, each snapshot as it is published."""
    status = client.status()
    if status.tick > after and _idle(status):
        return
    with client.telemetry(rate=50) as stream:
        while not ((status := stream.receive(ANSWER)).tick > after and _idle(status)):
            pass


def test_reads_are_those_of_the_unix_socket(daemon: Daemon) -> None:
    with daemon.unix() as unix, daemon.zenoh(token=None) as z:
        assert z.info() == unix.info()
        assert z.diagram() == unix.diagram()
        assert z.esm_live(5).model_dump().keys() == unix.esm_live(5).model_dump().keys()
        before = unix.status()
        over = z.status()
        after = unix.status()
        assert before.tick <= over.tick <= after.tick  # the same loop's snapshot, in between
        assert over.joints.keys() == before.joints.keys()
        assert set(over.model_dump()) == set(before.model_dump())
        zj, uj = z.joints(), unix.joints()
        assert {n: (j.lower, j.upper, j.kind) for n, j in zj.items()} == {
            n: (j.lower, j.upper, j.kind) for n, j in uj.items()
        }
        log_u = unix.log(since=0)
        log_z = z.log(since=0)
        assert log_z.entries[: len(log_u.entries)] == log_u.entries


def test_errors_are_those_of_the_unix_socket(daemon: Daemon) -> None:
    with daemon.unix() as unix, daemon.zenoh() as z:
        _wait_idle(unix)
        for name, call in [
            ("out of limits", lambda c: c.goto({"elbow": 9.0})),
            ("unknown joint", lambda c: c.goto({"tail": 0.1})),
            ("NaN", lambda c: c.goto({"elbow": float("nan")})),
            ("unknown clip", lambda c: c.play("moonwalk")),
            ("unknown event", lambda c: c.event("dance")),
            ("not in this state", lambda c: c.event("rest")),
            ("no such motion", lambda c: c.motion(987654)),
            ("unknown frame", lambda c: c.pose("tail", [0.1, 0.0, 0.2])),
        ]:
            over_socket = _error_of(lambda c=unix, f=call: f(c))
            over_zenoh = _error_of(lambda c=z, f=call: f(c))
            assert over_zenoh == over_socket, name
        for rate in (500.0, 0.5):  # a stream's bad parameter: the WebSocket stream's refusal
            over_socket = _error_of(lambda c=unix, r=rate: c.telemetry(rate=r).receive(ANSWER))
            over_zenoh = _error_of(lambda c=z, r=rate: c.telemetry(rate=r).receive(ANSWER))
            assert over_zenoh == over_socket
            assert over_zenoh[3] == "rate"
        assert _error_of(lambda: z.event("rest"))[0] is CommandRejected
        assert _error_of(lambda: z.goto({"elbow": 9.0}))[0] is InvalidRequest
        assert _error_of(lambda: z.motion(987654))[0] is NotFound


def test_an_event_is_answered_and_its_transition_published(daemon: Daemon) -> None:
    with daemon.unix() as unix, daemon.zenoh() as z:
        _wait_idle(unix)
        raw = _raw_session(daemon.endpoint)
        samples: list[Any] = []
        got = threading.Event()

        def on_sample(sample: Any) -> None:
            samples.append(sample)
            got.set()

        sub = raw.declare_subscriber("motiond/luxo/events/transition", on_sample)
        try:
            with z.transitions() as over_zenoh, unix.transitions() as over_socket:
                outcome = z.event("nod")
                assert outcome.accepted
                assert outcome.data["states"] == {"lamp": "Nodding"}
                published = over_zenoh.receive(ANSWER)
                streamed = over_socket.receive(ANSWER)
            assert published == streamed  # the same entry: seq, sender's tick and time, data
            assert published.kind == "transition"
            assert published.data["states"] == {"lamp": "Nodding"}
            assert got.wait(ANSWER)
        finally:
            sub.undeclare()
            raw.close()
        sample = samples[0]
        body = json.loads(sample.payload.to_bytes())
        assert body["seq"] == published.seq
        meta = json.loads(sample.attachment.to_bytes())
        assert meta["rig"] == "luxo"
        assert len(meta["run"]) == 16
        assert sample.timestamp is not None  # the sender's Zenoh timestamp
        _wait_idle(unix, after=outcome.tick + 1)
        back = unix.log(since=published.seq, kinds=["transition"]).entries
        assert back[0].data["states"] == {"lamp": "Idle"}


def test_a_stream_resumes_from_since_without_a_gap_or_a_repeat(daemon: Daemon) -> None:
    with daemon.unix() as unix, daemon.zenoh() as z:
        _wait_idle(unix)
        newest = unix.log().seq
        nod = z.event("nod")
        _wait_idle(unix, after=nod.tick + 1)
        expected = unix.log(since=newest, kinds=["transition"]).entries
        assert len(expected) == 2
        with z.transitions(since=newest) as stream:
            got = [stream.receive(ANSWER) for _ in expected]
            with pytest.raises(TimeoutError, match="no message within"):
                stream.receive(0.3)
        assert got == [EventLogEntry(e.seq, e.tick, e.time, e.kind, e.data) for e in expected]


def test_a_command_without_credentials_is_refused_and_changes_nothing(daemon: Daemon) -> None:
    with daemon.unix() as unix:
        _wait_idle(unix)
        newest = unix.log().seq
        before = unix.status()
        for token in (None, "wrong-token-wrong-token"):
            env_token = os.environ.pop("MOTIOND_TOKEN", None)
            try:
                with daemon.zenoh(token=token) as z:
                    for call in (lambda: z.event("nod"), lambda: z.goto({"elbow": 0.5}), z.estop):
                        kind, status, error, _, reason = _error_of(call)
                        assert (kind, status, error) == (Unauthorized, 401, "unauthorized")
                        assert ("wrong" in reason) is (token is not None)
                    assert z.status().tick >= before.tick  # reading needs no token
            finally:
                if env_token is not None:
                    os.environ["MOTIOND_TOKEN"] = env_token
        raw = _raw_session(daemon.endpoint)
        try:
            refused, body = _raw_get(raw, "motiond/luxo/v1/hold", b"{}", None)
        finally:
            raw.close()
        assert refused == 401
        assert json.loads(body)["error"] == "unauthorized"
        after = unix.status()
        assert unix.log(since=newest).entries == []  # no command reached the loop
        assert after.esm is not None
        assert before.esm is not None
        assert after.esm.states == before.esm.states
        assert not after.estop
        assert after.motions == before.motions


def test_a_malformed_payload_gets_the_http_apis_error(daemon: Daemon) -> None:
    auth = json.dumps({"authorization": f"Bearer {TOKEN}"}).encode()
    transport = httpx.HTTPTransport(uds=str(daemon.socket))
    raw = _raw_session(daemon.endpoint)
    try:
        with httpx.Client(transport=transport, base_url="http://motiond", timeout=ANSWER) as http:
            for path, payload in [
                ("/v1/goto", b'{"positions": '),
                ("/v1/goto", b'{"positions": {"elbow": NaN}}'),
                ("/v1/goto", b'{"positions": {"elbow": 0.1}, "speed": 3}'),
                ("/v1/event", b'["nod"]'),
                ("/v1/event", b"\xff\xfe"),
            ]:
                want = http.post(
                    path, content=payload, headers={"content-type": "application/json"}
                )
                status, body = _raw_get(raw, f"motiond/luxo{path}", payload, auth)
                assert status == want.status_code, (path, payload)
                assert json.loads(body) == want.json(), (path, payload)
                assert status in (400, 422)
        status, body = _raw_get(raw, "motiond/luxo/v1/status", None, b"not json")
        assert status == 422
        assert json.loads(body)["field"] == "attachment"
    finally:
        raw.close()


# Counts published snapshots of a real daemon in real time: a host stall of a few ticks on the
# shared 2-core machine can cost more than a tenth of them, so it may rerun once (as the journeys).
@pytest.mark.flaky(reruns=1)
def test_telemetry_arrives_at_its_rate(daemon: Daemon) -> None:
    with daemon.unix() as unix, daemon.zenoh(token=None) as z:
        info = unix.info()
        with z.telemetry(rate=200) as stream:
            ticks = [stream.receive(ANSWER).tick for _ in range(41)]
        with z.telemetry(rate=10) as stream:
            slow = [stream.receive(ANSWER).time for _ in range(6)]
    step = round(info.rate_hz / 50.0)  # luxo.yaml: 200 Hz loop, telemetry_rate 50 Hz
    deltas = [b - a for a, b in itertools.pairwise(ticks)]
    assert all(d > 0 and d % step == 0 for d in deltas), deltas  # whole published ticks
    # every snapshot the loop published, bar a rare one the shared host made us miss
    assert sum(d == step for d in deltas) >= 0.9 * len(deltas), deltas
    gaps = [b - a for a, b in itertools.pairwise(slow)]
    assert all(g >= 0.8 / 10.0 - 1e-9 for g in gaps), gaps  # thinned by the sender's stamps


def test_the_daemon_survives_peers_that_vanish_mid_query(daemon: Daemon) -> None:
    auth = json.dumps({"authorization": f"Bearer {TOKEN}"}).encode()
    for _ in range(5):
        raw = _raw_session(daemon.endpoint)
        for key, payload in [
            ("motiond/luxo/v1/status", None),
            ("motiond/luxo/v1/esm/live", None),
            ("motiond/luxo/v1/hold", b"{}"),
        ]:
            raw.get(key, lambda reply: None, payload=payload, attachment=auth, timeout=ANSWER)
        raw.close()  # gone before the answers
    assert daemon.proc.poll() is None
    with daemon.unix() as unix, daemon.zenoh() as z:
        assert z.status().tick >= 0
        assert z.hold().accepted
        assert unix.status().tick >= 0
    assert "Traceback" not in "".join(daemon.output)


def test_motionctl_over_zenoh_prints_what_it_prints_over_the_socket(
    daemon: Daemon, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("MOTIOND_TOKEN", raising=False)
    over = ["--zenoh", daemon.endpoint, "--rig", "luxo"]
    for command in (["info", "--json"], ["diagram"]):
        by_socket, by_zenoh = io.StringIO(), io.StringIO()
        assert motionctl.main(["--socket", str(daemon.socket), *command], by_socket) == 0
        assert motionctl.main([*over, *command], by_zenoh) == 0
        assert by_zenoh.getvalue() == by_socket.getvalue()
        assert by_zenoh.getvalue()
    assert motionctl.main([*over, "hold"], io.StringIO()) == motionctl.EXIT_REFUSED  # no token
    assert motionctl.main([*over, "--token", TOKEN, "hold"], io.StringIO()) == motionctl.EXIT_OK
    nobody = ["--zenoh", f"tcp/127.0.0.1:{_closed_port()}", "--rig", "luxo", "info"]
    assert motionctl.main(nobody, io.StringIO()) == motionctl.EXIT_NO_DAEMON


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
    return port


def test_stop_over_zenoh_ends_the_daemon_and_its_streams(daemon: Daemon) -> None:
    """Last in the module: the daemon exits."""
    with daemon.zenoh() as z:
        _wait_idle(z)
        with z.telemetry(rate=50) as stream:
            assert stream.receive(ANSWER).tick >= 0
            assert z.stop().accepted  # park, torque off, exit (as over HTTP)
            with pytest.raises(StreamClosed, match="closed the stream"):
                _drain(stream)
    assert daemon.proc.wait(timeout=60) == 0
    with pytest.raises(DaemonNotRunning, match="no motiond is answering on"):
        Client.over_zenoh("luxo", daemon.endpoint, timeout=2.0).status()


def _drain(stream: Any) -> None:
    """Receive until the stream ends (raises StreamClosed) or stalls (TimeoutError)."""
    while True:
        stream.receive(ANSWER)
