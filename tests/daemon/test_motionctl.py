"""``motionctl`` against the real API server on a Unix socket, on an in-memory rig."""

from __future__ import annotations

import io
import json
import math
from collections.abc import Iterator
from pathlib import Path

import pytest

from motiond.daemon import motionctl
from motiond.daemon.api import ApiServer
from motiond.daemon.service import (
    ClipPlay,
    Command,
    CommandOutcome,
    Goto,
    Pose,
    SendEvent,
    Shutdown,
    Stop,
    Torque,
)
from motiond.daemon.telemetry import (
    ActiveMotion,
    LoopTiming,
    NetworkStatus,
    OutcomeResponse,
    PeerStatus,
    RigInfoResponse,
    Status,
    TeachState,
)
from tests.daemon.test_api_support import TOKEN, FakeRig, serving, short_tmp


@pytest.fixture
def rig() -> FakeRig:
    return FakeRig()


@pytest.fixture
def server(rig: FakeRig) -> Iterator[ApiServer]:
    with serving(rig, command_timeout=1.0) as srv:
        yield srv


def run(server: ApiServer, *argv: str) -> tuple[int, str]:
    out = io.StringIO()
    code = motionctl.main(["--socket", str(server.socket_path), *argv], out=out)
    return code, out.getvalue()


def last(rig: FakeRig) -> Command:
    return rig.commands[-1]


def test_goto_with_units_as_in_the_issue(server: ApiServer, rig: FakeRig) -> None:
    code, out = run(server, "goto", "shoulder=0.4", "elbow=20deg", "slide=15mm", "--duration", "1")
    assert code == 0
    assert out == f"goto: accepted (tick {rig.tick_count}, 1.00 s)\n"
    assert rig.commands == [
        Goto({"shoulder": 0.4, "elbow": math.radians(20), "slide": 0.015}, duration=1.0)
    ]


def test_status_table(server: ApiServer, rig: FakeRig) -> None:
    rig.positions["elbow"] = math.radians(-45)
    rig.positions["slide"] = 0.02
    code, out = run(server, "status")
    assert code == 0
    lines = out.splitlines()
    assert lines[0].startswith(f"rig testrig   tick {rig.tick_count}")
    assert "e-stop no" in lines[0]
    assert lines[1] == "ESM: lamp=idle"
    table = {line.split()[0]: line.split() for line in lines if line.split()[0] in rig.positions}
    assert table["elbow"][1] == "-45.0°"
    assert table["slide"][1:3] == ["20.0", "mm"]  # prismatic: millimetres
    assert "-" in table["slide"]  # the slide's temperature is unknown (null)
    assert table["shoulder"][-1] == "ok"


def test_json_output_is_the_api_answer(server: ApiServer, rig: FakeRig) -> None:
    code, out = run(server, "--json", "status")
    assert code == 0
    assert json.loads(out)["joints"]["slide"]["temperature"] is None
    code, out = run(server, "play", "hop", "--speed", "2", "--json")  # --json after, too
    assert code == 0
    assert json.loads(out) == {
        "accepted": True,
        "reason": "",
        "tick": rig.tick_count,
        "data": {"duration": 0.6},
    }
    assert rig.commands == [ClipPlay("hop", 2.0)]


def test_event_values(server: ApiServer, rig: FakeRig) -> None:
    assert run(server, "event", "nod")[0] == 0
    assert run(server, "event", "look", "0.5")[0] == 0
    assert run(server, "event", "look", "true")[0] == 0
    assert run(server, "event", "look", "left")[0] == 0
    assert rig.commands == [
        SendEvent("nod"),
        SendEvent("look", 0.5),
        SendEvent("look", True),
        SendEvent("look", "left"),
    ]


def test_rejection_goes_to_stderr_with_exit_1(
    server: ApiServer, rig: FakeRig, capsys: pytest.CaptureFixture[str]
) -> None:
    run(server, "event", "nod")
    code, out = run(server, "event", "nod")
    assert (code, out) == (1, "")
    assert (
        capsys.readouterr().err
        == "motionctl event: rejected: not accepted in states: lamp=nodding\n"
    )


def test_unsafe_goto_names_the_field(
    server: ApiServer, rig: FakeRig, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _ = run(server, "goto", "shoulder=100deg")
    assert code == 1
    err = capsys.readouterr().err
    assert err.startswith("motionctl goto: invalid_request (positions.shoulder): 1.745 is outside")
    code, _ = run(server, "--json", "goto", "wrist=1")
    assert code == 1
    body = json.loads(capsys.readouterr().err)
    assert (body["status"], body["field"]) == (422, "joints")
    assert rig.commands == []


@pytest.mark.parametrize(
    ("argv", "word"),
    [
        (["goto", "shoulder"], "shoulder=0.4"),
        (["goto", "shoulder=fast"], "shoulder must be a number"),
        (["goto", "slide=3deg"], "m, cm, mm"),
        (["goto", "elbow=0.1", "--duration", "soon"], "--duration"),
        (["pose", "head", "0", "0", "x"], "position"),
        (["pose", "head", "0", "0", "0", "--quat", "1", "0", "0", "z"], "--quat"),
        (["event", "look", "[1, 2]"], "event value"),
    ],
)
def test_bad_command_line_values_exit_2(
    server: ApiServer, rig: FakeRig, capsys: pytest.CaptureFixture[str], argv: list[str], word: str
) -> None:
    code, _ = run(server, *argv)
    assert code == 2
    assert word in capsys.readouterr().err
    assert rig.commands == []


def test_pose_torque_stop_estop_reset(server: ApiServer, rig: FakeRig) -> None:
    assert run(server, "pose", "head", "10cm", "0", "-0.3", "--quat", "1", "0", "0", "0")[0] == 0
    assert last(rig) == Pose("head", (0.1, 0.0, -0.3), (1.0, 0.0, 0.0, 0.0))
    assert run(server, "torque", "off", "elbow", "slide")[0] == 0
    assert last(rig) == Torque(False, ("elbow", "slide"))
    assert rig.torque == {"shoulder": True, "elbow": False, "slide": False}
    assert run(server, "torque", "on")[0] == 0
    assert all(rig.torque.values())
    assert run(server, "hold")[1] == f"hold: holding (tick {rig.tick_count})\n"
    assert last(rig) == Stop()
    assert run(server, "estop")[0] == 0
    assert rig.estop
    assert run(server, "goto", "elbow=0.1")[0] == 1
    assert run(server, "reset")[0] == 0
    assert run(server, "torque", "on")[0] == 0
    assert run(server, "goto", "elbow=0.1")[0] == 0
    assert rig.positions["elbow"] == 0.1


def test_stop_and_shutdown_are_the_exit_path(server: ApiServer, rig: FakeRig) -> None:
    for word in ("stop", "shutdown"):
        out = run(server, word)
        assert out == (0, f"{word}: parking, then torque off (tick {rig.tick_count})\n")
        assert last(rig) == Shutdown()


def test_an_outcome_is_said_once(server: ApiServer, rig: FakeRig) -> None:
    """The daemon's answer once (the loop answers an event with "accepted"), not
    "accepted (tick N) — accepted"; the event's label is named."""
    outcome = OutcomeResponse(accepted=True, reason="accepted", tick=8932)
    assert motionctl._outcome_line("event hop", outcome) == "event hop: accepted (tick 8932)"
    assert run(server, "event", "nod") == (0, f"event nod: accepted (tick {rig.tick_count})\n")
    with_duration = OutcomeResponse.of(CommandOutcome(True, "moving", 7, {"duration": 1.5}))
    assert motionctl._outcome_line("goto", with_duration) == "goto: moving (tick 7, 1.50 s)"


def test_faults_info_esm_diagram_log_joints(server: ApiServer, rig: FakeRig) -> None:
    assert run(server, "faults")[1] == "no active faults\n"
    seq = rig.raise_fault("elbow", "overload", "servo 3")
    out = run(server, "faults")[1].splitlines()
    assert out[0] == "ACTIVE  joint=elbow  status=disabled  servo_id=1  bus=main"
    assert out[2].startswith(f"  #{seq} tick ")
    info = run(server, "info")[1]
    assert "events: nod, done, look" in info
    assert run(server, "esm")[1].startswith("states: lamp=idle")
    assert run(server, "diagram", "--format", "dot")[1].startswith("digraph")
    log = run(server, "log", "--kind", "fault")[1]
    assert log.startswith(f"#{seq} tick")
    assert "kind=overload" in log
    joints = run(server, "joints")[1].splitlines()
    assert joints[0].split() == ["joint", "position", "limits"]
    assert joints[2].split()[:2] == ["elbow", "0.0°"]
    assert joints[2].endswith("[-114.6, 114.6]°")
    # Columns from the data: every limits cell starts where the header's does.
    start = joints[0].index("limits")
    assert all(line[start - 2 : start] == "  " and line[start] != " " for line in joints)


def test_watch_prints_tables(server: ApiServer, rig: FakeRig) -> None:
    code, out = run(server, "watch", "--count", "1", "--rate", "50")
    assert code == 0
    assert out.startswith("rig testrig   tick")
    code, out = run(server, "watch", "--count", "1", "--json")
    assert json.loads(out)["rig"] == "testrig"


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_watch_refreshes_in_place_on_a_terminal(server: ApiServer, rig: FakeRig) -> None:
    out = _Terminal()
    rig.hold = False
    # Two frames need two ticks: the second comes from a command sent once the first is shown.
    original = out.write
    sent: list[bool] = []

    def write(text: str) -> int:
        n = original(text)
        if not sent and text.endswith("\n") and "slide" in text:
            sent.append(True)
            rig.submit(Goto({"shoulder": 0.5}))
        return n

    out.write = write  # type: ignore[method-assign]
    code = motionctl.main(["--socket", str(server.socket_path), "watch", "--count", "2"], out=out)
    assert code == 0
    text = out.getvalue()
    first, second = text.split("\x1b[")[0], text.split("\x1b[J")[1]
    n = len(first.splitlines())
    assert f"\x1b[{n}F\x1b[J" in text  # back to the first line of the last table and clear
    assert "28.6°" in second  # 0.5 rad
    assert "28.6°" not in first


def test_no_daemon_says_which_socket_and_how_to_start(capsys: pytest.CaptureFixture[str]) -> None:
    with short_tmp() as tmp:
        path = tmp / "luxo.sock"
        assert motionctl.main(["--socket", str(path), "status"]) == 3
    err = capsys.readouterr().err
    assert f"no motiond is answering on {path}" in err
    assert "motiond --config" in err
    assert "--sim" in err


def test_tcp_with_token(rig: FakeRig, capsys: pytest.CaptureFixture[str]) -> None:
    with serving(rig, host="127.0.0.1", port=0, token=TOKEN) as srv:
        url = "http://{}:{}".format(*(srv.tcp_address or ("", 0)))
        assert motionctl.main(["--url", url, "status"], out=io.StringIO()) == 1
        assert "unauthorized" in capsys.readouterr().err
        assert motionctl.main(["--url", url, "--token", TOKEN, "stop"], out=io.StringIO()) == 0


def test_usage(capsys: pytest.CaptureFixture[str]) -> None:
    assert motionctl.main([], out=io.StringIO()) == 2
    capsys.readouterr()
    with pytest.raises(SystemExit, match=r"^2$") as both:  # argparse: the code; words on stderr
        motionctl.main(["--socket", "/x", "--url", "http://y:1", "status"])
    assert both.value.code == 2
    assert "motionctl: error: give --socket or --url, not both" in capsys.readouterr().err
    parser = motionctl.build_parser()
    commands = {"status", "watch", "event", "goto", "pose", "play", "torque", "stop", "estop"}
    help_text = parser.format_help()
    assert all(c in help_text for c in commands | {"reset", "faults"})


def test_timing_line_from_the_loops_statistics() -> None:
    # What the loop's TimingSummary.as_dict() gives, read as the published model.
    timing = LoopTiming.model_validate(
        {
            "ticks": 600,
            "deadline_misses": 3,
            "period_ms": 5.0,
            "achieved_rate_hz": 199.2,
            "jitter_ms": {"p50": 0.0123, "p99": 0.25, "max": 0.5},
            "stages_ms": {"read": {"p50": 0.8}, "tick": {"p50": 0.9, "p99": 1.5, "max": 2.0}},
            "window": 600,
        }
    )
    assert motionctl.render_timing(timing) == (
        "rate 199.2/200 Hz   misses 3   jitter p50 0.0123 p99 0.25 max 0.5 ms   "
        "tick p50 0.9 p99 1.5 max 2 ms   ticks=600   window=600"
    )
    assert motionctl.render_timing(LoopTiming()) == (
        "rate 0 Hz   misses 0   jitter p50 0 p99 0 max 0 ms   ticks=0   window=0"
    )


class _ClosedPipe(io.StringIO):
    def write(self, text: str) -> int:
        raise BrokenPipeError(32, "Broken pipe")


def test_a_reader_that_goes_away_is_not_an_error(server: ApiServer) -> None:
    argv = ["--socket", str(server.socket_path), "watch", "--json"]
    assert motionctl.main(argv, out=_ClosedPipe()) == 0  # motionctl watch --json | head -1


def test_status_shows_running_motions() -> None:
    status = Status(
        rig="luxo",
        tick=7,
        motions=[
            ActiveMotion(
                id=1, motion="goto", joints=["shoulder", "elbow"], elapsed=0.125, duration=0.5
            ),
            ActiveMotion(id=2, motion="clip:hop", joints=[], elapsed=1.0, duration=None),
        ],
    )
    info = RigInfoResponse(name="luxo", rate_hz=100.0, joints=[], frames=[], clips=[], events=[])
    lines = motionctl.render_status(status, info)
    assert lines[1].startswith("loop: rate 0 Hz")
    assert lines[2] == "motion: goto [shoulder, elbow] 0.12/0.50 s   clip:hop 1.00 s"


def test_send_reaches_any_command_by_name(server: ApiServer, rig: FakeRig) -> None:
    code, out = run(server, "send", "goto", 'positions={"elbow": 0.2}', "duration=0.5")
    assert (code, out) == (0, f"goto: accepted (tick {rig.tick_count}, 0.50 s)\n")
    assert last(rig) == Goto({"elbow": 0.2}, duration=0.5)
    assert run(server, "send", "hold")[0] == 0
    assert last(rig) == Stop()
    code, out = run(server, "send", "event", "label=look", "value=text")
    assert code == 0
    assert last(rig) == SendEvent("look", "text")  # not JSON: taken as text
    code, _ = run(server, "send", "goto", 'positions={"elbow": 9}')
    assert code == 1  # the daemon refused it (outside the limits), nothing sent to the loop
    assert last(rig) == SendEvent("look", "text")


def test_status_says_teaching() -> None:
    status = Status(
        rig="luxo",
        tick=7,
        teach=TeachState(
            joints=["shoulder", "elbow"], mode="compliant", rate=50.0, samples=226, seconds=4.5,
            limit=120.0, recording=True,
        ),
    )  # fmt: skip
    info = RigInfoResponse(name="luxo", rate_hz=200.0, joints=[], frames=[], clips=[], events=[])
    lines = motionctl.render_status(status, info)
    assert lines[2] == (
        "teaching: shoulder, elbow (compliant, 50 Hz): 226 samples, 4.5 s of 120 s "
        "(motionctl teach stops with Enter)"
    )


def test_status_names_the_network_and_each_peer() -> None:
    status = Status(
        rig="luxo",
        tick=7,
        network=NetworkStatus(
            name="lamp-follows-arm", hash="3322eae9e70f", rig="luxo", peer_lost=0.5, bound=0.605,
            peers={
                "arm": PeerStatus(state="up", run="a1", heartbeat_age=0.043, heartbeats=12,
                                  reason="first heartbeat"),
                "hand": PeerStatus(state="lost", run="h1", heartbeat_age=3.25, heartbeats=4,
                                   reason="no heartbeat for 0.512 s (peer_lost 0.5 s)"),
            },
        ),
    )  # fmt: skip
    info = RigInfoResponse(name="luxo", rate_hz=200.0, joints=[], frames=[], clips=[], events=[])
    lines = motionctl.render_status(status, info)
    assert lines[2] == (
        "network lamp-follows-arm (3322eae9e70f): arm up, heartbeat 0.04 s ago; hand lost, "
        "heartbeat 3.25 s ago: no heartbeat for 0.512 s (peer_lost 0.5 s) "
        "(lost after 0.5 s of silence)"
    )


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["teach", "wave.txt"], "must end in .yaml or .yml"),
        (["teach", ".wave.yaml"], "is the clip's name"),
        (["teach", "/no/such/folder/wave.yaml"], "is not a writable folder"),
        (["teach", "wave.yaml", "--tolerance", "0deg"], "an angle or a length > 0"),
        (["teach", "wave.yaml", "--tolerance", "1 s"], "an angle or a length > 0"),
        (["teach", "wave.yaml", "--duration", "0s"], "--duration must be > 0 s"),
    ],
)
def test_teach_refuses_a_bad_command_line_before_teaching(
    server: ApiServer,
    rig: FakeRig,
    argv: list[str],
    message: str,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    tmp_path: Path,
) -> None:
    monkeypatch.chdir(tmp_path)
    before = len(rig.commands)
    code, _ = run(server, *argv)
    assert code == 2
    assert message in capsys.readouterr().err
    assert len(rig.commands) == before  # nothing reached the loop
