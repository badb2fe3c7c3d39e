"""The API server over a real Unix socket (uvicorn in a background thread) on an in-memory rig."""

from __future__ import annotations

import json
import socket
import stat
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import ClientConnection, connect, unix_connect

from motiond.daemon.api import ApiConfigError, ApiServer, ApiSettings, default_socket_path
from motiond.daemon.service import Command, CommandOutcome, EStop, Goto, Shutdown, Stop
from tests.daemon.test_api_support import TOKEN, FakeRig, serving, short_tmp


@pytest.fixture
def rig() -> FakeRig:
    return FakeRig()


@pytest.fixture
def server(rig: FakeRig) -> Iterator[ApiServer]:
    with serving(rig, command_timeout=1.0) as srv:
        yield srv


@pytest.fixture
def http(server: ApiServer) -> Iterator[httpx.Client]:
    assert server.socket_path is not None
    transport = httpx.HTTPTransport(uds=str(server.socket_path))
    with httpx.Client(transport=transport, base_url="http://motiond", timeout=10) as client:
        yield client


def ws(server: ApiServer, path: str) -> ClientConnection:
    assert server.socket_path is not None
    return unix_connect(str(server.socket_path), uri=f"ws://motiond{path}", open_timeout=10)


def recv(conn: ClientConnection) -> dict[str, Any]:
    message = json.loads(conn.recv(timeout=10))
    assert isinstance(message, dict)
    return message


def assert_error(response: httpx.Response, status: int, error: str, field: str) -> str:
    assert response.status_code == status, response.text
    body = response.json()
    assert body["error"] == error
    assert body["field"] == field
    assert isinstance(body["reason"], str)
    assert body["reason"]
    return str(body["reason"])


# --- the socket -----------------------------------------------------------------------------


def test_socket_has_mode_0660_and_is_removed_at_stop(rig: FakeRig) -> None:
    with serving(rig) as srv:
        assert srv.socket_path is not None
        path = srv.socket_path
        mode = path.stat().st_mode
        assert stat.S_ISSOCK(mode)
        assert stat.S_IMODE(mode) == 0o660
    assert not path.exists()


def test_stale_socket_is_replaced_and_a_live_one_is_never_stolen(rig: FakeRig) -> None:
    with short_tmp() as tmp:
        path = tmp / "rig.sock"
        stale = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        stale.bind(str(path))
        stale.close()  # a crashed daemon's leftover: the file stays, nobody listens
        with ApiServer(rig, ApiSettings(socket=path)):
            with pytest.raises(ApiConfigError, match="another process is serving"):
                ApiServer(rig, ApiSettings(socket=path)).start()
            assert path.exists()  # the refused second server did not remove the live socket
            with httpx.Client(transport=httpx.HTTPTransport(uds=str(path))) as client:
                assert client.get("http://motiond/v1/info").status_code == 200


def test_a_regular_file_in_the_way_is_refused(rig: FakeRig) -> None:
    with short_tmp() as tmp:
        path = tmp / "rig.sock"
        path.write_text("not a socket")
        with pytest.raises(ApiConfigError, match="is not a socket"):
            ApiServer(rig, ApiSettings(socket=path)).start()
        assert path.read_text() == "not a socket"


def test_default_socket_path() -> None:
    assert default_socket_path("luxo", {"XDG_RUNTIME_DIR": "/run/user/1000"}) == Path(
        "/run/user/1000/motiond/luxo.sock"
    )
    assert default_socket_path("luxo", {}) == Path("/run/motiond/luxo.sock")
    assert default_socket_path("../evil rig", {}) == Path("/run/motiond/.._evil_rig.sock")


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        (ApiSettings(socket=None), "nowhere to listen"),
        (ApiSettings(socket=None, host="0.0.0.0", port=8080), "without a token"),
        (ApiSettings(socket=None, host="192.0.2.7", port=8080), "without a token"),
        (ApiSettings(socket=None, host="rig.example", port=8080), "without a token"),
        (ApiSettings(socket=None, host="127.0.0.1", port=8080, token="short"), "at least 16"),
        (ApiSettings(socket=Path("/tmp/x.sock"), token="short"), "at least 16"),  # Zenoh's too
        (ApiSettings(socket=None, host="127.0.0.1", port=None), "port must be"),
        (ApiSettings(socket=None, host="127.0.0.1", port=70000), "port must be"),
        (ApiSettings(socket=Path("/tmp/x.sock"), port=8080), "without a host"),
        (ApiSettings(socket=Path("/tmp/" + "x" * 120)), "longer than 107 bytes"),
    ],
)
def test_unsafe_or_impossible_settings_are_refused(settings: ApiSettings, message: str) -> None:
    with pytest.raises(ApiConfigError, match=message):
        settings.check()
    with pytest.raises(ApiConfigError, match=message):
        ApiServer(FakeRig(), settings).start()


def test_a_short_token_is_refused_by_motiond_before_any_servo(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Not a traceback from the TCP listener after bring-up: exit 2 at start, saying what to do."""
    from motiond.daemon import cli

    monkeypatch.setenv("MOTIOND_TOKEN", "short")
    assert cli.main(["--config", "luxo", "--sim"]) == 2
    err = capsys.readouterr().err
    assert "motiond: api: the API token" in err
    assert "at least 16 characters" in err
    assert "token_urlsafe" in err
    assert "Traceback" not in err


def test_any_address_with_a_token_and_loopback_without_one_are_allowed() -> None:
    ApiSettings(socket=None, host="0.0.0.0", port=8080, token=TOKEN).check()
    ApiSettings(socket=None, host="127.0.0.1", port=8080).check()
    ApiSettings(socket=None, host="::1", port=8080).check()


# --- reading --------------------------------------------------------------------------------


def test_openapi_and_docs(http: httpx.Client) -> None:
    schema = http.get("/openapi.json").json()
    paths = set(schema["paths"])
    for endpoint in ("status", "joints", "event", "goto", "pose", "play", "torque", "stop"):
        assert f"/v1/{endpoint}" in paths
    for endpoint in ("estop", "reset", "faults", "log", "esm", "esm/diagram", "info"):
        assert f"/v1/{endpoint}" in paths
    goto = schema["components"]["schemas"]["GotoRequest"]
    assert goto["additionalProperties"] is False
    docs = http.get("/docs")
    assert docs.status_code == 200
    assert "swagger" in docs.text.lower()


def test_info(http: httpx.Client) -> None:
    info = http.get("/v1/info").json()
    assert info["name"] == "testrig"
    assert [j["name"] for j in info["joints"]] == ["shoulder", "elbow", "slide"]
    assert info["joints"][2] == {
        "name": "slide",
        "kind": "prismatic",
        "lower": 0.0,
        "upper": 0.1,
        "max_velocity": 0.2,
    }
    assert info["clips"] == ["hop", "nod"]


def test_status_is_the_snapshot_with_non_finite_numbers_as_null(
    http: httpx.Client, rig: FakeRig
) -> None:
    status = http.get("/v1/status").json()
    assert status["rig"] == "testrig"
    assert status["tick"] == rig.tick_count
    assert status["joints"]["shoulder"]["temperature"] == 31.5
    assert status["joints"]["slide"]["temperature"] is None  # NaN in the snapshot
    assert status["esm"]["states"] == {"lamp": "idle"}


def test_joints_carry_limits_and_state(http: httpx.Client, rig: FakeRig) -> None:
    rig.positions["elbow"] = -0.25
    joints = http.get("/v1/joints").json()
    assert joints["tick"] == rig.tick_count
    elbow = joints["joints"]["elbow"]
    assert elbow["position"] == -0.25
    assert (elbow["lower"], elbow["upper"], elbow["kind"]) == (-2.0, 2.0, "revolute")


# --- commands -------------------------------------------------------------------------------


def test_goto_moves_the_rig(http: httpx.Client, rig: FakeRig) -> None:
    r = http.post("/v1/goto", json={"positions": {"shoulder": 0.4, "slide": 0.05}, "duration": 1})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["accepted"] is True
    assert body["data"] == {"duration": 1.0}
    assert body["tick"] == rig.tick_count
    assert rig.positions == {"shoulder": 0.4, "elbow": 0.0, "slide": 0.05}
    assert rig.commands == [Goto({"shoulder": 0.4, "slide": 0.05}, 1.0)]


BAD_GOTOS: list[tuple[str, int, str, str, str]] = [
    # (raw JSON body, status, error, field, a word of the reason)
    ('{"positions": {"shoulder": NaN}}', 422, "invalid_request", "positions.shoulder", "finite"),
    (
        '{"positions": {"shoulder": Infinity}}',
        422,
        "invalid_request",
        "positions.shoulder",
        "finite",
    ),
    ('{"positions": {"shoulder": 2.0}}', 422, "invalid_request", "positions.shoulder", "limits"),
    ('{"positions": {"slide": -0.01}}', 422, "invalid_request", "positions.slide", "limits"),
    ('{"positions": {"wrist": 0.1}}', 422, "invalid_request", "joints", "shoulder, elbow, slide"),
    ('{"positions": {"shoulder": "0.4"}}', 422, "invalid_request", "positions.shoulder", "number"),
    ('{"positions": {"shoulder": true}}', 422, "invalid_request", "positions.shoulder", "number"),
    ('{"positions": {}}', 422, "invalid_request", "positions", "at least one"),
    ('{"positions": [0.4]}', 422, "invalid_request", "positions", "dictionary"),
    ('{"positions": {"shoulder": 0.4}, "speed": 2}', 422, "invalid_request", "speed", "positions"),
    ('{"positions": {"shoulder": 0.4}, "duration": -1}', 422, "invalid_request", "duration", "> 0"),
    (
        '{"positions": {"shoulder": 0.4}, "profile": "linear"}',
        422,
        "invalid_request",
        "profile",
        "",
    ),
    ("{}", 422, "invalid_request", "positions", "missing"),
    ('{"positions": {"shoulder": 0.4}', 400, "bad_json", "", "JSON"),
    ("[1, 2]", 422, "invalid_request", "", "object"),
]


@pytest.mark.parametrize(("body", "status", "error", "field", "word"), BAD_GOTOS)
def test_bad_goto_is_refused_and_changes_nothing(
    http: httpx.Client, rig: FakeRig, body: str, status: int, error: str, field: str, word: str
) -> None:
    before = (dict(rig.positions), rig.tick_count)
    r = http.post("/v1/goto", content=body, headers={"content-type": "application/json"})
    reason = assert_error(r, status, error, field)
    assert word in reason
    assert rig.commands == []  # never reached the loop
    assert (rig.positions, rig.tick_count) == before


def test_huge_body_is_refused_unread(http: httpx.Client, rig: FakeRig) -> None:
    body = json.dumps({"positions": {"shoulder": 0.1}, "pad": "x" * 100_000})
    r = http.post("/v1/goto", content=body, headers={"content-type": "application/json"})
    assert "at most 65536 bytes" in assert_error(r, 413, "too_large", "")
    assert rig.commands == []


def test_unknown_field_lists_the_fields(http: httpx.Client) -> None:
    r = http.post("/v1/play", json={"clip": "hop", "sped": 2})
    reason = assert_error(r, 422, "invalid_request", "sped")
    assert reason == "unknown field; the fields are: clip, speed, loop"


def test_missing_body_is_explained(http: httpx.Client, rig: FakeRig) -> None:
    no_body = http.post("/v1/goto", headers={"content-type": "application/json"})
    reason = assert_error(no_body, 422, "invalid_request", "")
    assert "JSON object" in reason
    assert rig.commands == []


def test_event_accepted_then_rejected_by_the_loop_with_its_reason(
    http: httpx.Client, rig: FakeRig
) -> None:
    assert http.post("/v1/event", json={"label": "nod"}).json()["accepted"] is True
    assert rig.state == "nodding"
    r = http.post("/v1/event", json={"label": "nod"})
    assert assert_error(r, 409, "rejected", "") == "not accepted in states: lamp=nodding"
    assert r.json()["tick"] == rig.tick_count
    assert rig.state == "nodding"


@pytest.mark.parametrize(
    ("body", "field", "word"),
    [
        ({"label": "jump"}, "label", "nod, done, look"),
        ({"label": 3}, "label", "string"),
        ({"label": "look", "value": [1]}, "value", ""),
        ({"label": "look", "valeu": 1}, "valeu", "label, value"),
    ],
)
def test_bad_event(
    http: httpx.Client, rig: FakeRig, body: dict[str, Any], field: str, word: str
) -> None:
    assert word in assert_error(http.post("/v1/event", json=body), 422, "invalid_request", field)
    assert rig.commands == []


def test_event_with_value(http: httpx.Client, rig: FakeRig) -> None:
    for value in (1, 0.5, True, "left", None):
        assert http.post("/v1/event", json={"label": "look", "value": value}).status_code == 200
    assert [getattr(c, "value", "?") for c in rig.commands] == [1, 0.5, True, "left", None]


def test_pose(http: httpx.Client, rig: FakeRig) -> None:
    body = {"frame": "head", "position": [0.1, 0.0, 0.3], "orientation": [1, 0, 0, 0]}
    r = http.post("/v1/pose", json=body)
    assert r.status_code == 200, r.text
    assert r.json()["data"] == {"frame": "head", "ik_error": 1e-6}


@pytest.mark.parametrize(
    ("body", "field", "word"),
    [
        ({"frame": "tail", "position": [0, 0, 0]}, "frame", "head"),
        ({"frame": "head", "position": [0, 0]}, "position", "3"),
        (
            {"frame": "head", "position": [0, 0, 0], "orientation": [1, 1, 0, 0]},
            "orientation",
            "unit",
        ),
        ({"frame": "head", "position": [0, "a", 0]}, "position[1]", "number"),
    ],
)
def test_bad_pose(
    http: httpx.Client, rig: FakeRig, body: dict[str, Any], field: str, word: str
) -> None:
    assert word in assert_error(http.post("/v1/pose", json=body), 422, "invalid_request", field)
    assert rig.commands == []


def test_play_and_bad_clips(http: httpx.Client, rig: FakeRig) -> None:
    r = http.post("/v1/play", json={"clip": "hop", "speed": 2.0})
    assert r.json()["data"] == {"duration": 0.6}
    reason = assert_error(
        http.post("/v1/play", json={"clip": "jump"}), 422, "invalid_request", "clip"
    )
    assert "hop, nod" in reason
    bad_speed = http.post("/v1/play", json={"clip": "hop", "speed": 10})
    assert "0.05, 4" in assert_error(bad_speed, 422, "invalid_request", "speed")
    assert len(rig.commands) == 1


def test_torque_off_then_goto_is_rejected_by_the_loop(http: httpx.Client, rig: FakeRig) -> None:
    assert http.post("/v1/torque", json={"enable": False, "joints": ["elbow"]}).status_code == 200
    assert rig.torque == {"shoulder": True, "elbow": False, "slide": True}
    r = http.post("/v1/goto", json={"positions": {"elbow": 0.3}})
    assert assert_error(r, 409, "rejected", "") == "torque is off on elbow"
    assert rig.positions["elbow"] == 0.0
    bad = http.post("/v1/torque", json={"enable": False, "joints": ["knee"]})
    assert_error(bad, 422, "invalid_request", "joints")
    assert_error(http.post("/v1/torque", json={"enable": 0}), 422, "invalid_request", "enable")


def test_estop_reset_and_stop(http: httpx.Client, rig: FakeRig) -> None:
    assert http.post("/v1/estop", json={}).json()["reason"] == "torque off"
    assert rig.estop
    assert not any(rig.torque.values())
    r = http.post("/v1/goto", json={"positions": {"shoulder": 0.1}})
    assert assert_error(r, 409, "rejected", "") == "e-stopped: send reset first"
    assert http.post("/v1/hold", json={}).json()["reason"] == "holding"
    assert_error(http.post("/v1/reset", json={"force": True}), 422, "invalid_request", "force")
    assert rig.estop
    assert http.post("/v1/reset", json={}).status_code == 200
    assert not rig.estop


def test_hold_holds_and_stop_is_the_exit_path(http: httpx.Client, rig: FakeRig) -> None:
    """One word, one meaning: hold → the loop's Stop (motions stop, the pose is held);
    stop → Shutdown (park, torque off, the daemon exits), like SIGTERM; shutdown is an alias."""
    assert http.post("/v1/hold", json={}).json()["reason"] == "holding"
    assert rig.commands[-1] == Stop()
    assert http.post("/v1/stop", json={}).json()["reason"] == "parking, then torque off"
    assert rig.commands[-1:] == [Shutdown()]  # a slice: mypy narrowed [-1] to Stop above
    assert http.post("/v1/shutdown", json={}).json()["reason"] == "parking, then torque off"
    assert rig.commands[-2:] == [Shutdown(), Shutdown()]


def test_loop_that_does_not_decide_in_time_is_a_504(rig: FakeRig) -> None:
    rig.hold = True
    with (
        serving(rig, command_timeout=0.2) as srv,
        httpx.Client(
            transport=httpx.HTTPTransport(uds=str(srv.socket_path)), base_url="http://m"
        ) as client,
    ):
        r = client.post("/v1/goto", json={"positions": {"shoulder": 0.2}})
        reason = assert_error(r, 504, "timeout", "")
        assert "0.2 s" in reason
        assert "may yet take effect" in reason
        rig.tick()  # the late loop still decides the queued command; the 504 said so
        assert rig.positions["shoulder"] == 0.2


def test_a_command_waits_for_the_loops_next_tick_without_blocking_it(rig: FakeRig) -> None:
    rig.hold = True
    with (
        serving(rig, command_timeout=30) as srv,
        httpx.Client(
            transport=httpx.HTTPTransport(uds=str(srv.socket_path)), base_url="http://m", timeout=30
        ) as client,
    ):
        result: list[httpx.Response] = []
        request = threading.Thread(
            target=lambda: result.append(client.post("/v1/event", json={"label": "nod"}))
        )
        request.start()
        assert rig.submitted.wait(30)  # the server submitted and now awaits the future
        # Meanwhile the loop and other clients carry on: the server answers status at once.
        with httpx.Client(transport=httpx.HTTPTransport(uds=str(srv.socket_path))) as other:
            assert other.get("http://m/v1/status").json()["esm"]["states"]["lamp"] == "idle"
        rig.tick()
        request.join(30)
        assert result[0].status_code == 200
        assert rig.state == "nodding"


class _StoppedRig(FakeRig):
    def submit(self, command: Command) -> Any:
        raise RuntimeError("the loop has stopped (SIGTERM)")


class _FailingRig(FakeRig):
    def _apply(self, command: Command) -> CommandOutcome:
        raise ZeroDivisionError("IK diverged")

    def tick(self) -> None:
        with self._lock:
            pending, self._pending = self._pending, []
        for _, future in pending:
            future.set_exception(ZeroDivisionError("IK diverged"))


@pytest.mark.parametrize(("cls", "word"), [(_StoppedRig, "SIGTERM"), (_FailingRig, "IK diverged")])
def test_a_loop_that_cannot_take_commands_is_a_503(cls: type[FakeRig], word: str) -> None:
    with (
        serving(cls()) as srv,
        httpx.Client(
            transport=httpx.HTTPTransport(uds=str(srv.socket_path)), base_url="http://m"
        ) as client,
    ):
        r = client.post("/v1/stop", json={})
        assert word in assert_error(r, 503, "unavailable", "")


def test_unknown_endpoint_and_method(http: httpx.Client) -> None:
    assert "/docs" in assert_error(http.get("/v1/jump"), 404, "not_found", "")
    assert_error(http.get("/v1/goto"), 405, "method_not_allowed", "")


# --- faults, log, ESM -----------------------------------------------------------------------


def test_faults_active_and_recent(http: httpx.Client, rig: FakeRig) -> None:
    rig.raise_fault("elbow", "overload", "servo 3 overload")
    faults = http.get("/v1/faults").json()
    # the loop's shape: unset fields are left out, not null
    assert faults["active"] == [
        {"joint": "elbow", "status": "disabled", "servo_id": 1, "bus": "main"}
    ]
    assert [e["kind"] for e in faults["recent"]] == ["fault"]
    assert faults["recent"][0]["data"]["message"] == "servo 3 overload"
    http.post("/v1/reset", json={})
    faults = http.get("/v1/faults").json()
    assert faults["active"] == []
    assert [e["kind"] for e in faults["recent"]] == ["fault", "fault_cleared"]


def test_log_resume_and_gaps() -> None:
    rig = FakeRig(log_size=3)
    with (
        serving(rig) as srv,
        httpx.Client(
            transport=httpx.HTTPTransport(uds=str(srv.socket_path)), base_url="http://m"
        ) as client,
    ):
        for i in range(5):
            rig.raise_fault("elbow", "overload", f"#{i}")
        whole = client.get("/v1/log").json()
        assert whole["seq"] == 5
        assert [e["seq"] for e in whole["entries"]] == [3, 4, 5]
        assert whole["missed"] == 0  # no resume point given: nothing to have missed
        resumed = client.get("/v1/log", params={"since": 1}).json()
        assert resumed["missed"] == 1  # entry 2 is gone
        assert [e["data"]["message"] for e in resumed["entries"]] == ["#2", "#3", "#4"]
        assert client.get("/v1/log", params={"since": 5}).json()["entries"] == []
        only = client.get("/v1/log", params={"kind": "transition"}).json()
        assert only["entries"] == []
        assert_error(client.get("/v1/log", params={"since": -2}), 422, "invalid_request", "since")


def test_esm_and_diagram(http: httpx.Client) -> None:
    esm = http.get("/v1/esm").json()
    assert esm["esm"]["states"] == {"lamp": "idle"}
    assert esm["events"] == ["nod", "done", "look"]
    mermaid = http.get("/v1/esm/diagram")
    assert mermaid.headers["content-type"].startswith("text/plain")
    assert mermaid.text.startswith("stateDiagram-v2")
    assert http.get("/v1/esm/diagram", params={"format": "dot"}).text.startswith("digraph")
    assert_error(http.get("/v1/esm/diagram?format=svg"), 422, "invalid_request", "format")


# --- streams --------------------------------------------------------------------------------


def test_telemetry_sends_each_new_tick(server: ApiServer, http: httpx.Client, rig: FakeRig) -> None:
    with ws(server, "/v1/stream/telemetry?rate=200") as conn:
        first = recv(conn)
        assert first["type"] == "telemetry"
        assert first["data"]["tick"] == rig.tick_count
        assert first["data"]["joints"]["slide"]["temperature"] is None
        http.post("/v1/goto", json={"positions": {"elbow": 1.0}})
        second = recv(conn)  # nothing is sent until the loop has a new tick
        assert second["data"]["tick"] == first["data"]["tick"] + 1
        assert second["data"]["joints"]["elbow"]["position"] == 1.0


@pytest.mark.parametrize(
    ("query", "word"),
    [
        ("rate=0", "[1, 200]"),
        ("rate=500", "[1, 200]"),
        ("rate=fast", "number"),
        ("rate=nan", "[1, 200]"),
    ],
)
def test_telemetry_rate_is_bounded(server: ApiServer, query: str, word: str) -> None:
    with ws(server, f"/v1/stream/telemetry?{query}") as conn:
        error = recv(conn)
        assert error["type"] == "error"
        assert error["field"] == "rate"
        assert word in error["reason"]
        with pytest.raises(ConnectionClosed, match=r"received 1008 \(policy violation\)") as closed:
            conn.recv(timeout=10)
        assert closed.value.rcvd is not None
        assert closed.value.rcvd.code == 1008


def test_transition_and_fault_streams(server: ApiServer, http: httpx.Client, rig: FakeRig) -> None:
    with (
        ws(server, "/v1/stream/transitions?since=0") as transitions,
        ws(server, "/v1/stream/faults?since=0") as faults,
    ):
        # since=0: from the log's start (a fresh rig's log is empty), whenever the stream begins.
        http.post("/v1/event", json={"label": "nod"})
        event = recv(transitions)
        assert event["type"] == "event"
        assert event["kind"] == "transition"
        assert event["data"] == {
            "machine": "lamp",
            "source": "idle",
            "destination": "nodding",
            "event": "nod",
        }
        seq = rig.raise_fault("shoulder", "stale", "no answer for 3 ticks")
        fault = recv(faults)
        assert (fault["kind"], fault["seq"], fault["data"]["joint"]) == ("fault", seq, "shoulder")
        http.post("/v1/event", json={"label": "done"})
        assert recv(transitions)["data"]["destination"] == "idle"  # the fault was not in it


def test_a_stream_without_since_starts_from_now(
    server: ApiServer, http: httpx.Client, rig: FakeRig
) -> None:
    old = rig.raise_fault("elbow", "overload", "before the client came")
    with ws(server, "/v1/stream/events") as conn:
        # The stream read the log's head before this request could be read (same event loop).
        http.post("/v1/event", json={"label": "nod"})
        first = recv(conn)
    assert first["seq"] == old + 1
    assert first["kind"] == "transition"


def test_event_stream_resumes_and_reports_gaps(rig: FakeRig) -> None:
    small = FakeRig(log_size=2)
    with serving(small) as srv:
        for i in range(5):
            small.raise_fault("elbow", "overload", f"#{i}")
        with ws(srv, "/v1/stream/events?since=1") as conn:
            assert recv(conn) == {"type": "gap", "since": 1, "missed": 2}
            assert [recv(conn)["seq"] for _ in range(2)] == [4, 5]
        with ws(srv, "/v1/stream/faults?since=-1") as conn:
            assert recv(conn)["field"] == "since"
    with serving(rig) as srv:
        for i in range(3):
            rig.raise_fault("elbow", "overload", f"#{i}")
        with ws(srv, "/v1/stream/events?since=1&kind=transition&kind=estop") as conn:
            rig.submit(EStop())
            assert recv(conn)["seq"] == 4  # 2 and 3 were faults, filtered out


def test_stream_limit(rig: FakeRig) -> None:
    with serving(rig, max_streams=1) as srv, ws(srv, "/v1/stream/telemetry") as first:
        assert recv(first)["type"] == "telemetry"
        with ws(srv, "/v1/stream/faults") as second:
            assert recv(second)["error"] == "too_many_streams"
            full = r"received 1013 \(try again later\) 1 streams are open already; close one"
            with pytest.raises(ConnectionClosed, match=full) as closed:
                second.recv(timeout=10)
            assert closed.value.rcvd is not None
            assert closed.value.rcvd.code == 1013


def test_stop_closes_open_streams(rig: FakeRig) -> None:
    with serving(rig) as srv, ws(srv, "/v1/stream/faults") as conn:
        srv.stop()
        with pytest.raises(ConnectionClosed, match=r"received 1012 \(service restart\)") as closed:
            conn.recv(timeout=10)
        assert closed.value.rcvd is not None
        assert closed.value.rcvd.code == 1012  # service restart: the client may reconnect


# --- TCP and the token ----------------------------------------------------------------------


def test_tcp_listener_requires_the_token(rig: FakeRig) -> None:
    with serving(rig, host="127.0.0.1", port=0, token=TOKEN) as srv:
        assert srv.tcp_address is not None
        host, port = srv.tcp_address
        base = f"http://{host}:{port}"
        with httpx.Client(base_url=base) as client:
            missing = client.post("/v1/goto", json={"positions": {"shoulder": 0.3}})
            assert "missing bearer token" in assert_error(missing, 401, "unauthorized", "")
            assert missing.headers["www-authenticate"] == "Bearer"
            wrong = client.get("/v1/status", headers={"Authorization": "Bearer " + "x" * 33})
            assert assert_error(wrong, 401, "unauthorized", "") == "wrong bearer token"
            basic = client.get("/v1/status", headers={"Authorization": TOKEN})
            assert_error(basic, 401, "unauthorized", "")
            assert rig.commands == []
            good = client.get("/v1/info", headers={"Authorization": f"Bearer {TOKEN}"})
            assert good.status_code == 200
        with pytest.raises(
            InvalidStatus, match="rejected WebSocket connection: HTTP 403"
        ) as refused:
            connect(f"ws://{host}:{port}/v1/stream/faults", open_timeout=10)
        assert refused.value.response.status_code == 403
        with connect(
            f"ws://{host}:{port}/v1/stream/telemetry",
            additional_headers={"Authorization": f"Bearer {TOKEN}"},
            open_timeout=10,
        ) as conn:
            assert recv(conn)["type"] == "telemetry"
        # The Unix socket is guarded by its file mode, not the token.
        with httpx.Client(transport=httpx.HTTPTransport(uds=str(srv.socket_path))) as local:
            assert local.get("http://m/v1/info").status_code == 200


def test_loopback_tcp_without_token(rig: FakeRig) -> None:
    with serving(rig, host="127.0.0.1", port=0) as srv:
        assert srv.tcp_address is not None
        host, port = srv.tcp_address
        assert httpx.get(f"http://{host}:{port}/v1/info").json()["name"] == "testrig"


def test_server_runs_in_its_own_thread_which_stop_ends(rig: FakeRig) -> None:
    with serving(rig):
        assert any(t.name == "motiond-api" for t in threading.enumerate())
    assert not any(t.name == "motiond-api" for t in threading.enumerate())
