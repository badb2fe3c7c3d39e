"""Two rigs as one network, as a user runs them: two real ``motiond --sim --network`` processes
talking over Zenoh on 127.0.0.1 (scouting off), each read through its own Unix socket.

The network (written to tmp, tests/daemon/two_rigs_support.py): ``left`` sends ``hello!wave``
on its linked ``outputs:`` channel when a client sends it ``go`` (again every 0.5 s); ``right``
takes it as its client event ``left_hello`` (``Waiting -> Greeted``) and holds on ``lost(left)``
(``-> Holding: motion.stop()``) until ``joined(left)``. Both rigs are Luxo on the simulator.
Oracles: the receiver's own event log (the message's ``link`` entry names its origin
``peer:left`` and the sender's run and seq, its transition follows; its ``peer`` entries carry
the age of ``lost`` measured on its own clock and the bound it promises), the refused
processes' exit code and one-line message.
Every wait is on a log entry, READY=1 or an exit, with a generous deadline.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("zenoh", reason="the zenoh extra is not installed (motiond[zenoh])")

from motiond.daemon.client import Client, CommandRejected
from motiond.daemon.telemetry import LogEntryModel
from tests.daemon.two_rigs_support import free_port, write_pair

pytestmark = [pytest.mark.journey, pytest.mark.flaky(reruns=1)]

READY_TIMEOUT = 120.0  # [s] two daemons starting on a shared 2-core host (imports, the check)
ANSWER = 30.0  # [s] for a log entry to appear


@dataclass
class Rig:
    """One ``motiond --sim --network`` process."""

    name: str
    proc: subprocess.Popen[str]
    socket: Path
    output: list[str]
    reader: threading.Thread

    def client(self) -> Client:
        return Client(self.socket, timeout=ANSWER)

    def text(self) -> str:
        return "".join(self.output)


@dataclass
class Setup:
    tmp: Path
    network: Path
    left_config: Path
    right_config: Path
    env: dict[str, str]


def start(name: str, config: Path, network: Path, setup: Setup) -> Rig:
    """Start the daemon and read its output on a thread (it may refuse: :func:`refused`)."""
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "motiond.daemon.cli",
            "--config",
            str(config),
            "--sim",
            "--network",
            str(network),
            "--status-every",
            "0",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=setup.env,
    )
    output: list[str] = []

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            output.append(line)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    sock = Path(re.search(r"socket: (\S+)", config.read_text())[1])  # type: ignore[index]
    return Rig(name, proc, sock, output, reader)


@contextlib.contextmanager
def notify_socket(path: Path) -> Iterator[socket.socket]:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(str(path))
    s.settimeout(0.5)
    try:
        yield s
    finally:
        s.close()


def launch(name: str, config: Path, network: Path, setup: Setup) -> Rig:
    """Start the daemon and wait for READY=1 (its output says why not)."""
    notify = setup.tmp / f"{name}-{time.monotonic_ns() % 10**9}.sock"
    env = {**setup.env, "NOTIFY_SOCKET": str(notify)}
    with notify_socket(notify) as s:
        rig = start(name, config, network, dataclasses.replace(setup, env=env))
        deadline = time.monotonic() + READY_TIMEOUT
        while True:
            try:
                if "READY=1" in s.recv(4096).decode().split("\n"):
                    return rig
            except TimeoutError:
                if rig.proc.poll() is not None or time.monotonic() > deadline:
                    stop(rig)
                    raise AssertionError(
                        f"{name} did not send READY=1 (exit {rig.proc.poll()}):\n{rig.text()}"
                    ) from None


def refused(name: str, config: Path, network: Path, setup: Setup) -> Rig:
    """Start a daemon that must refuse: its exit (code and output)."""
    rig = start(name, config, network, setup)
    try:
        rig.proc.wait(timeout=READY_TIMEOUT)
    except subprocess.TimeoutExpired:
        stop(rig)
        raise AssertionError(f"{name} was not refused:\n{rig.text()}") from None
    close(rig)
    return rig


def close(rig: Rig) -> None:
    """Read the exited daemon's output to the pipe's end and close the pipe."""
    rig.reader.join(ANSWER)
    if rig.proc.stdout is not None:
        rig.proc.stdout.close()


def stop(rig: Rig) -> None:
    if rig.proc.poll() is None:
        rig.proc.send_signal(signal.SIGTERM)
        try:
            rig.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            rig.proc.kill()
            rig.proc.wait()
    close(rig)


def entries(rig: Rig, kinds: tuple[str, ...] = ()) -> list[LogEntryModel]:
    with rig.client() as c:
        return list(c.log(since=0, kinds=kinds).entries)


def wait_entry(
    rig: Rig, kind: str, match: Callable[[dict[str, Any]], bool], after: int = 0
) -> LogEntryModel:
    """The first ``kind`` log entry after seq ``after`` whose data ``match`` (polled)."""
    deadline = time.monotonic() + ANSWER
    while True:
        for e in entries(rig, (kind,)):
            if e.seq > after and match(e.data):
                return e
        if time.monotonic() > deadline:
            raise AssertionError(
                f"no {kind} entry as wanted in {rig.name}'s log within {ANSWER} s: "
                f"{[(e.kind, e.data) for e in entries(rig)][-30:]}\n{rig.text()}"
            )
        time.sleep(0.1)


def took(transition: str) -> Callable[[dict[str, Any]], bool]:
    """A ``transition`` entry in which some machine took ``transition`` (its text)."""

    def match(data: dict[str, Any]) -> bool:
        return any(transition in str(t) for t in data.get("transitions", []))

    return match


@pytest.fixture
def setup(tmp_path: Path) -> Setup:
    tmp = Path(os.path.realpath(tmp_path))
    short = Path(f"/tmp/md2r{os.getpid()}")  # Unix socket paths must stay short
    short.mkdir(exist_ok=True)
    pair = write_pair(tmp, short)
    env = {k: v for k, v in os.environ.items() if k not in ("MOTIOND_NETWORK_KEY",)}
    env.update({"PYTHONUNBUFFERED": "1", "MOTIOND_TOKEN": "two-rigs-journey-token"})
    return Setup(tmp, pair.network, pair.left, pair.right, env)


def test_two_rigs_talk_hold_when_one_is_killed_rejoin_and_refuse_a_changed_part(
    setup: Setup,
) -> None:
    left = launch("left", setup.left_config, setup.network, setup)
    rigs = [left]
    try:
        right = launch("right", setup.right_config, setup.network, setup)
        rigs.append(right)
        line = next(x for x in right.output if x.startswith("motiond: network pair"))
        assert "part right; peers left; in left.hello→left_hello" in line
        assert "lost() within 0.605 s of its last heartbeat" in line  # 0.5 + 0.1 + 5 ms
        assert "$MOTIOND_NETWORK_KEY is not set" in right.text()  # loopback only: a warning
        wait_entry(right, "peer", lambda d: d["event"] == "joined" and d["peer"] == "left")
        wait_entry(left, "peer", lambda d: d["event"] == "joined" and d["peer"] == "right")
        with right.client() as c:
            peers = c.status()["network"]["peers"]
            assert peers["left"]["state"] == "up"
            assert 0.0 <= peers["left"]["heartbeat_age"] < 0.5
            # the event a link delivers is not taken from clients while the network runs
            with pytest.raises(CommandRejected, match="left_hello comes from the left"):
                c.event("left_hello", "wave")

        # a send of left's behaviour arrives as right's transition, from peer:left
        with left.client() as c:
            c.event("go")
        sent = wait_entry(left, "link", lambda d: d.get("sent") == "left.hello")
        assert sent.data["value"] == "wave"
        got = wait_entry(right, "link", lambda d: d.get("received") == "left.hello")
        assert (got.data["origin"], got.data["value"]) == ("peer:left", "wave")
        assert got.data["run"] == sent.data["run"]
        wait_entry(right, "transition", took("Waiting -> Greeted"))

        # kill -9 the sender: the receiver hears lost(left) within the bound and holds
        left.proc.send_signal(signal.SIGKILL)
        left.proc.wait(timeout=30)
        lost = wait_entry(right, "peer", lambda d: d["event"] == "lost" and d["peer"] == "left")
        assert lost.data["age"] <= lost.data["bound"], lost.data  # receiver-local stamps
        assert lost.data["bound"] == pytest.approx(0.605)
        wait_entry(right, "transition", took("Greeted -> Holding"), after=lost.seq - 1)
        with right.client() as c:
            assert c.status()["network"]["peers"]["left"]["state"] == "lost"

        # a part whose behaviour differs from the verified one is refused; right keeps running
        changed = setup.tmp / "left-changed.yaml"
        changed.write_text(
            setup.left_config.read_text().replace(
                'after 0.5 s: hello!wave"', 'after 0.7 s: hello!wave"'
            )
        )
        bad = refused("left-changed", changed, setup.network, setup)
        assert bad.proc.returncode == 2, bad.text()
        assert "the behaviour of rig 'left' is not the one network pair verified" in bad.text()
        # a part started from a copy of the network with that change: its hash differs, and
        # the running right's heartbeat says so in the join window
        other_net = setup.tmp / "pair-changed.yaml"
        other_net.write_text(
            setup.network.read_text().replace(setup.left_config.name, changed.name)
        )
        imposter = refused("left-other-net", changed, other_net, setup)
        assert imposter.proc.returncode == 2, imposter.text()
        assert "network_mismatch: right" in imposter.text()
        assert "start every part from the same network file" in imposter.text()
        mismatch = wait_entry(right, "peer", lambda d: d["event"] == "mismatch")
        assert mismatch.data["peer"] == "left"
        assert right.proc.poll() is None
        with right.client() as c:
            assert c.status()["network"]["peers"]["left"]["state"] == "lost"

        # restart the sender: joined(left), the hold ends
        left = launch("left", setup.left_config, setup.network, setup)
        rigs.append(left)
        again = wait_entry(
            right, "peer", lambda d: d["event"] == "joined" and d["peer"] == "left", lost.seq
        )
        assert again.data["run"] != sent.data["run"]
        wait_entry(right, "transition", took("Holding -> Waiting"), after=again.seq - 1)

        # a LAN endpoint without the network key is refused
        lan = setup.tmp / "left-lan.yaml"
        lan_api = f"    listen: [tcp/0.0.0.0:{free_port()}]\n    plaintext_lan: true\n"
        lan.write_text(
            re.sub(r"^    listen: \[.*\]\n", lan_api, setup.left_config.read_text(), flags=re.M)
        )
        lan_rig = refused("left-lan", lan, setup.network, setup)
        assert lan_rig.proc.returncode == 2, lan_rig.text()
        assert "$MOTIOND_NETWORK_KEY is not set and api.zenoh reaches beyond this machine" in (
            lan_rig.text()
        )
        assert "no anonymous write from the network" in lan_rig.text()
    finally:
        for rig in rigs:
            stop(rig)
