"""The daemon's loop behind the real API server, driven over its Unix socket (end to end)."""

from __future__ import annotations

import shutil
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx

from motiond.daemon.api import ApiServer, ApiSettings
from motiond.daemon.control_loop import ControlLoop
from motiond.daemon.loop_service import LoopService
from motiond.daemon.runner import RunResult, StopFlag, run
from motiond.sim_backend.clock import VirtualClock
from tests.daemon.ideal_bus import IdealServoBus
from tests.daemon.rig_support import ideal_buses, load


def _luxo_behind_the_api(
    client: Callable[[Path], None],
    stop: StopFlag,
    on_tick: Callable[[ControlLoop], None] | None = None,
) -> tuple[RunResult, dict[str, IdealServoBus]]:
    """Run the Luxo on ideal buses in virtual time behind the real API server on a Unix socket;
    ``client(socket)`` runs in a thread once the rig is armed."""
    rig = load("luxo")
    clock = VirtualClock()
    buses = ideal_buses(rig, clock)
    tmp = Path(tempfile.mkdtemp(prefix="md", dir="/tmp"))
    socket = tmp / "luxo.sock"
    servers: list[ApiServer] = []

    def ready(service: LoopService, loop: ControlLoop) -> None:
        server = ApiServer(service, ApiSettings(socket=socket, command_timeout=10.0))
        server.start()
        servers.append(server)
        threading.Thread(target=client, args=(socket,), daemon=True).start()

    try:
        result = run(
            rig,
            lambda name: buses[name],
            clock.now,
            clock.advance_to,
            stop,
            on_ready=ready,
            on_tick=on_tick,
            announce=lambda t: None,
        )
    finally:
        for server in servers:
            server.stop()
        shutil.rmtree(tmp, ignore_errors=True)
    return result, buses


def test_luxo_through_the_http_api() -> None:
    stop = StopFlag()
    replies: dict[str, Any] = {}
    errors: list[BaseException] = []

    def client(socket: Path) -> None:
        try:
            transport = httpx.HTTPTransport(uds=str(socket))
            with httpx.Client(transport=transport, base_url="http://motiond", timeout=10) as c:
                replies["info"] = c.get("/v1/info").json()
                replies["hop"] = c.post("/v1/event", json={"label": "hop"})
                replies["again"] = c.post("/v1/event", json={"label": "rest"})
                replies["nan"] = c.post("/v1/goto", json={"positions": {"elbow": "NaN"}})
                replies["far"] = c.post("/v1/goto", json={"positions": {"elbow": 9.0}})
                replies["status"] = c.get("/v1/status").json()
        except BaseException as exc:
            errors.append(exc)
        finally:
            stop.request("test done")

    result, buses = _luxo_behind_the_api(client, stop)
    assert not errors, errors
    assert result.code == 0
    info = replies["info"]
    assert info["name"] == "luxo"
    assert set(info["events"]) == {
        "nod", "hop", "jump", "walking", "shy", "look", "rest", "stop",
        "arm_reaching",  # the arm's word in configs/networks/lamp_follows_arm (a client's alone)
    }  # fmt: skip
    assert "shade" in info["frames"]
    assert "hop" in info["clips"]
    assert replies["hop"].status_code == 200, replies["hop"].text
    assert replies["again"].status_code == 409  # not taken while hopping
    assert "not accepted now" in replies["again"].text
    assert replies["nan"].status_code == 422
    assert replies["far"].status_code == 422
    assert "outside the joint's limits" in replies["far"].text
    # the loop runs on in virtual time while the client talks: hopping, or already done
    assert replies["status"]["esm"]["states"]["lamp"] in ("Hopping", "Idle")
    assert replies["status"]["rig"] == "luxo"
    assert not buses["main"].torque_on.any()  # and the exit path ran


def test_motionctl_drives_the_daemon() -> None:
    import contextlib
    import io
    import json

    from motiond.daemon import motionctl

    stop = StopFlag()
    runs: list[tuple[int, str]] = []
    errors: list[BaseException] = []

    def ctl(socket: Path, *args: str) -> None:
        out = io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
            code = motionctl.main(["--socket", str(socket), "--timeout", "10", *args])
        runs.append((code, out.getvalue()))

    def client(socket: Path) -> None:
        try:
            ctl(socket, "goto", "shoulder=0.3", "--duration", "0.5")
            ctl(socket, "goto", "shoulder=5")  # outside the limits: refused, nothing moves
            ctl(socket, "event", "nod")
            ctl(socket, "--json", "status")
        except BaseException as exc:
            errors.append(exc)
        finally:
            stop.request("test done")

    result, _ = _luxo_behind_the_api(client, stop)
    assert not errors, errors
    assert result.code == 0
    (goto, _), (refused, why), (nod, _), (status, text) = runs
    assert goto == 0
    assert nod == 0
    assert refused != 0
    assert "shoulder" in why
    snap = json.loads(text)
    assert status == 0
    assert snap["rig"] == "luxo"


def test_a_client_shutdown_parks_then_turns_torque_off_and_ends_the_run() -> None:
    stop = StopFlag()
    replies: dict[str, Any] = {}
    errors: list[BaseException] = []
    states: list[str] = []

    def client(socket: Path) -> None:
        try:
            transport = httpx.HTTPTransport(uds=str(socket))
            with httpx.Client(transport=transport, base_url="http://motiond", timeout=10) as c:
                replies["shutdown"] = c.post("/v1/shutdown", json={})
        except BaseException as exc:
            errors.append(exc)
            stop.request("client failed")

    def on_tick(loop: ControlLoop) -> None:
        if not states or states[-1] != loop.state.phase.value:
            states.append(loop.state.phase.value)
        if loop.state.tick_count > 200_000:  # 1000 s of virtual time: the shutdown never ended
            stop.request("guard")

    result, buses = _luxo_behind_the_api(client, stop, on_tick)
    assert not errors, errors
    assert replies["shutdown"].status_code == 200, replies["shutdown"].text
    assert "parking" in replies["shutdown"].json()["reason"]
    assert result.code == 0
    assert result.reason == "shutdown command"
    assert "parking" in states
    assert states[-1] == "stopped"
    assert not buses["main"].torque_on.any()  # config: then torque_off
