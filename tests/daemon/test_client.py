"""The Python client against the real API server on a Unix socket (and TCP), on an in-memory rig."""

from __future__ import annotations

import math
from collections.abc import Iterator
from concurrent.futures import Future
from pathlib import Path

import pytest

from motiond.daemon.api import ApiServer, create_app
from motiond.daemon.api.models import COMMAND_ROUTES, GotoRequest
from motiond.daemon.client import (
    Client,
    ClientError,
    CommandRejected,
    DaemonNotRunning,
    InvalidRequest,
    LoopTimeout,
    NotFound,
    StreamClosed,
    Unauthorized,
    Unavailable,
    UnexpectedReply,
    find_socket,
)
from motiond.daemon.service import Command, CommandOutcome, Goto, Shutdown, Stop, Torque
from motiond.daemon.telemetry import RigInfoResponse, Status
from tests.daemon.test_api_support import TOKEN, FakeRig, serving, short_tmp


@pytest.fixture
def rig() -> FakeRig:
    return FakeRig()


@pytest.fixture
def server(rig: FakeRig) -> Iterator[ApiServer]:
    with serving(rig, command_timeout=1.0) as srv:
        yield srv


@pytest.fixture
def client(server: ApiServer) -> Iterator[Client]:
    assert server.socket_path is not None
    with Client(server.socket_path) as c:
        yield c


def test_goto_as_in_the_issue(server: ApiServer, rig: FakeRig) -> None:
    with Client(server.socket_path) as rig_client:
        outcome = rig_client.goto({"shoulder": 0.4}, duration=1.0)
    assert outcome.accepted
    assert outcome.data == {"duration": 1.0}
    assert outcome.tick == rig.tick_count
    assert rig.positions["shoulder"] == 0.4
    assert rig.commands == [Goto({"shoulder": 0.4}, 1.0)]


def test_reading(client: Client, rig: FakeRig) -> None:
    info = client.info()
    assert isinstance(info, RigInfoResponse)
    assert info.name == "testrig"
    assert [(j.name, j.kind) for j in info.joints][2] == ("slide", "prismatic")
    rig.positions["elbow"] = 0.5
    status = client.status()
    assert isinstance(status, Status)
    assert status == rig.snapshot().model_copy(update={"joints": status.joints})
    assert status.joints["elbow"].position == 0.5
    assert status.joints["slide"].temperature is None  # NaN at the service, null on the wire
    assert client.joints()["elbow"].upper == 2.0
    assert client.joints()["elbow"].position == 0.5
    esm = client.esm()
    assert esm.esm is not None
    assert esm.esm.states == {"lamp": "idle"}
    assert client.diagram().startswith("stateDiagram-v2")
    assert client.diagram("dot").startswith("digraph")
    rig.raise_fault("elbow", "overheat", "72 °C")
    faults = client.faults()
    assert [(f.joint, f.status) for f in faults.active] == [("elbow", "disabled")]
    log = client.log(kinds=["fault"])
    assert [e.data["message"] for e in log.entries] == ["72 °C"]
    assert faults.recent == log.entries
    assert client.log(since=log.seq).entries == []


def test_replies_still_read_by_key_for_older_scripts(client: Client, rig: FakeRig) -> None:
    rig.positions["elbow"] = 0.25
    status = client.status()
    assert status["joints"]["elbow"]["position"] == 0.25 == status.joints["elbow"].position
    assert status.get("esm", {})["states"] == {"lamp": "idle"}
    assert status.get("nonsense", 7) == 7
    assert "tick" in status
    assert "nonsense" not in status
    with pytest.raises(KeyError, match="nonsense"):
        status["nonsense"]


def test_commands(client: Client, rig: FakeRig) -> None:
    assert client.event("nod").accepted
    assert rig.state == "nodding"
    assert client.event("look", value=0.25).accepted
    assert client.pose("head", (0.1, 0.0, 0.3), orientation=(1, 0, 0, 0), duration=2).accepted
    assert client.play("hop", speed=2.0).data == {"duration": 0.6}
    assert client.torque(False, ["slide"]).accepted
    assert not rig.torque["slide"]
    assert client.hold().reason == "holding"
    assert rig.commands[-1] == Stop()  # the service's Stop is the hold command
    assert client.stop().reason == "parking, then torque off"
    assert rig.commands[-1:] == [Shutdown()]  # a slice: mypy narrowed [-1] to Stop above
    assert client.shutdown().reason == "parking, then torque off"  # an alias of stop
    assert client.estop().reason == "torque off"
    assert client.status().estop is True
    assert client.reset().accepted
    assert client.status().estop is False
    assert Stop() in rig.commands
    assert Torque(False, ("slide",)) in rig.commands


def test_rejection_carries_the_loops_reason(client: Client, rig: FakeRig) -> None:
    client.event("nod")
    with pytest.raises(
        CommandRejected, match=r"^not accepted in states: lamp=nodding$"
    ) as rejected:
        client.event("nod")
    assert rejected.value.reason == "not accepted in states: lamp=nodding"
    assert rejected.value.status == 409
    assert rejected.value.tick == rig.tick_count
    assert str(rejected.value) == "not accepted in states: lamp=nodding"


@pytest.mark.parametrize(
    ("positions", "field", "word"),
    [
        ({"shoulder": math.nan}, "positions.shoulder", "finite"),
        ({"shoulder": math.inf}, "positions.shoulder", "finite"),
        ({"shoulder": 3.0}, "positions.shoulder", "limits"),
        ({"wrist": 0.0}, "joints", "shoulder, elbow, slide"),
    ],
)
def test_invalid_requests_name_the_field(
    client: Client, rig: FakeRig, positions: dict[str, float], field: str, word: str
) -> None:
    with pytest.raises(InvalidRequest, match=f"^{field}: .*{word}") as invalid:
        client.goto(positions)
    assert invalid.value.field == field
    assert word in invalid.value.reason
    assert invalid.value.error == "invalid_request"
    assert rig.commands == []


def test_timeout_and_unavailable(rig: FakeRig) -> None:
    rig.hold = True
    with (
        serving(rig, command_timeout=0.1) as srv,
        Client(srv.socket_path) as c,
        pytest.raises(LoopTimeout, match="may yet take effect"),
    ):
        c.stop()

    class Stopped(FakeRig):
        def submit(self, command: Command) -> Future[CommandOutcome]:
            raise RuntimeError("shutting down")

    with (
        serving(Stopped()) as srv,
        Client(srv.socket_path) as c,
        pytest.raises(Unavailable, match="not taking commands: shutting down"),
    ):
        c.stop()


def test_a_daemon_that_is_not_running_is_named() -> None:
    with short_tmp() as tmp:
        path = tmp / "luxo.sock"
        with (
            Client(path) as c,
            pytest.raises(DaemonNotRunning, match="No such file or directory") as missing,
        ):
            c.status()
        message = str(missing.value)
        assert str(path) in message
        assert "No such file or directory" in message
        assert "motiond --config" in message
        assert missing.value.target == str(path)
        with pytest.raises(DaemonNotRunning, match=r"luxo\.sock"):
            Client(path).telemetry()


def test_find_socket(tmp_path: Path) -> None:
    env = {"XDG_RUNTIME_DIR": str(tmp_path)}
    # No such socket anywhere yet: the first runtime folder's (the one a new daemon would use).
    assert find_socket("t-e-s-t", env) == tmp_path / "motiond" / "t-e-s-t.sock"
    assert find_socket(None, {**env, "MOTIOND_SOCKET": "/x/y.sock"}) == Path("/x/y.sock")
    folder = tmp_path / "motiond"
    folder.mkdir()
    (folder / "t-e-s-t.sock").touch()
    assert find_socket("t-e-s-t", env) == folder / "t-e-s-t.sock"
    (folder / "t-e-s-t.sock").unlink()
    # Discovery also looks in /run/motiond: only with no daemon there is the outcome known.
    if not any(Path("/run/motiond").glob("*.sock")):
        with pytest.raises(DaemonNotRunning, match=r"motiond/\*\.sock"):
            find_socket(None, env)
        (folder / "luxo.sock").touch()
        assert find_socket(None, env) == folder / "luxo.sock"
        (folder / "hand.sock").touch()
        with pytest.raises(ClientError, match="several motiond sockets"):
            find_socket(None, env)


def test_streams(client: Client, rig: FakeRig) -> None:
    with client.telemetry(rate=100) as telemetry, client.transitions(since=0) as transitions:
        first = telemetry.receive(timeout=10)
        assert isinstance(first, Status)
        assert first.tick == rig.tick_count
        client.event("nod")
        snapshot = telemetry.receive(timeout=10)
        assert snapshot.esm is not None
        assert snapshot.esm.states == {"lamp": "nodding"}
        transition = transitions.receive(timeout=10)
        assert transition.kind == "transition"
        assert transition.data["destination"] == "nodding"
        assert transition.tick == rig.tick_count
    # Resuming from seq 1 (the transition above): no race with a stream's start.
    with client.fault_events(since=1) as faults, client.events(["estop"], since=1) as estops:
        seq = rig.raise_fault("elbow", "voltage", "4.1 V")
        assert faults.receive(timeout=10).seq == seq
        client.estop()
        assert estops.receive(timeout=10).kind == "estop"
        with pytest.raises(TimeoutError, match="timed out"):
            faults.receive(timeout=0.05)


def test_stream_gaps_are_counted() -> None:
    small = FakeRig(log_size=2)
    with serving(small) as srv, Client(srv.socket_path) as c:
        for i in range(4):
            small.raise_fault("elbow", "overload", f"#{i}")
        with c.fault_events(since=0) as stream:
            assert [stream.receive(timeout=10).seq for _ in range(2)] == [3, 4]
            assert stream.missed == 2


def test_bad_stream_parameters_raise(client: Client) -> None:
    within = r"rate: must be within \[1, 200\] Hz \(got 1000\)"
    with (
        client.telemetry(rate=1000) as stream,
        pytest.raises(InvalidRequest, match=within) as invalid,
    ):
        stream.receive(timeout=10)
    assert invalid.value.field == "rate"


def test_iteration_ends_when_the_daemon_stops(rig: FakeRig) -> None:
    with serving(rig) as srv, Client(srv.socket_path) as c:
        stream = c.telemetry(rate=50)
        first = next(stream)
        assert first.rig == "testrig"
        srv.stop()
        rest = list(stream)  # a few may still have been in flight; then the stream ends
        assert all(s.rig == "testrig" for s in rest)
        with pytest.raises(StreamClosed, match=r"the daemon closed the stream \(1012\)"):
            stream.receive(timeout=10)
        stream.close()


def test_tcp_with_token(rig: FakeRig) -> None:
    with serving(rig, host="127.0.0.1", port=0, token=TOKEN) as srv:
        assert srv.tcp_address is not None
        url = "http://{}:{}".format(*srv.tcp_address)
        with Client(url=url, token=TOKEN) as c:
            assert c.goto({"elbow": -0.5}).accepted
            with c.telemetry(rate=20) as stream:
                assert stream.receive(timeout=10).joints["elbow"].position == -0.5
        with Client(url=url, token="w" * 32) as wrong:
            with pytest.raises(Unauthorized, match="wrong bearer token"):
                wrong.status()
            with pytest.raises(Unauthorized, match="wrong bearer token"):
                wrong.telemetry()
        assert rig.commands == [Goto({"elbow": -0.5})]


def test_token_from_the_environment(rig: FakeRig, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MOTIOND_TOKEN", TOKEN)
    with serving(rig, host="127.0.0.1", port=0, token=TOKEN) as srv:
        url = "http://{}:{}".format(*(srv.tcp_address or ("", 0)))
        with Client(url=url) as c:
            assert c.info().name == "testrig"


def test_bad_url_and_unknown_endpoint(server: ApiServer) -> None:
    with pytest.raises(ClientError, match="url must look like"):
        Client(url="127.0.0.1:8765")
    with Client(server.socket_path) as c, pytest.raises(NotFound, match="/docs"):
        c._get("/v2/status", Status)


def test_a_reply_of_another_shape_is_named(server: ApiServer) -> None:
    # /v1/info is a valid answer, but not a status: the client says what it could not read.
    with (
        Client(server.socket_path) as c,
        pytest.raises(UnexpectedReply, match="rig: Field required") as unexpected,
    ):
        c._get("/v1/info", Status)
    assert unexpected.value.what == "GET /v1/info"
    assert "rig: Field required" in str(unexpected.value)
    assert "same version" in str(unexpected.value)


def test_send_posts_any_command_of_the_table(client: Client, rig: FakeRig) -> None:
    assert client.send("goto", GotoRequest(positions={"elbow": -0.3})).accepted
    assert client.send("torque", {"enable": False, "joints": ["slide"]}).accepted
    assert rig.commands[-2:] == [Goto({"elbow": -0.3}), Torque(False, ("slide",))]
    assert client.send("estop").reason == "torque off"
    with pytest.raises(ClientError, match=r"no command 'blink'; commands are: event, goto, "):
        client.send("blink")


def test_every_command_route_is_served_and_nothing_else() -> None:
    # The route table is the oracle: one POST per entry with its request model as the body.
    app = create_app(FakeRig())
    schema = app.openapi()
    posts = {p for p, ops in schema["paths"].items() if "post" in ops}
    assert posts == {r.path for r in COMMAND_ROUTES}
    for r in COMMAND_ROUTES:
        operation = schema["paths"][r.path]["post"]
        name = r.name.replace("/", "_")  # teach/stop: FastAPI's ids keep word characters only
        assert operation["operationId"] == f"post_{name}{r.path.replace('/', '_')}_post"
        body = operation["requestBody"]["content"]["application/json"]["schema"]
        refs = [body.get("$ref")] + [o.get("$ref") for o in body.get("anyOf", [])]
        assert f"#/components/schemas/{r.request.__name__}" in refs
        assert operation.get("deprecated", False) == r.deprecated
