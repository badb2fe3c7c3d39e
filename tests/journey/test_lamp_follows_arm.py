"""The shipped network ``lamp_follows_arm`` end to end, as a user runs it: two real
``motiond --sim --network lamp_follows_arm`` daemons (the arm and Luxo; Zenoh on two loopback
ports, the lamp connecting to the arm), ``motionctl`` for every command.

The arm's ``reach`` makes it send ``reaching!start`` over the link; the lamp's behaviour goes to
``Following`` and tracks its ``arm_tool`` target, which the arm's frame stream sets 10 cm above
the arm's tool.  Oracles, read from outside through each daemon's API: the arm's tool by the
project's forward kinematics of the arm's *measured* joints, placed in the lamp's base by the
network file's placements (written out by hand: the lamp 0.35 m in front of the arm, turned
180°); the lamp's head in closed form from the lamp's measured joints (its DH parameters,
independent of motiond's kinematics).  Stopping the arm stops the following; killing it makes
the lamp hear ``lost(arm)`` and hold.

Tolerance of "the head is on the arm's tool" once both rigs are still: the arm's measured tool
is its servos' resolution away from the truth (STS3215, 4096 steps per turn: 1.5 mrad, ≤ 0.4 mm
per joint on its ≤ 0.28 m links), the lamp tracks to its 1 mm tolerance and reads its XL330s to
1.5 mrad (≤ 0.5 mm per joint at 0.30 m): 5 mm covers the sum with room.  While the arm moves the
lamp's target lags by one stream period (50 ms at 20 Hz) plus the delivery (tens of ms on
loopback) at the arm's tool speed (≤ 0.2 m/s): a few cm, which the test does not pin — it waits
for both rigs to be still, then compares.
"""

from __future__ import annotations

import functools
import math
import os
import signal
import socket
import threading
from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

pytest.importorskip("zenoh", reason="the Zenoh extra is not installed")

from motiond.controllers.local import forward_kinematics, frame_pose
from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.rig_loader import load_rig_file
from motiond.daemon.rigs import bundled_configs
from tests.journey.support import Daemon, DaemonRig, Motionctl, wait_for

pytestmark = [pytest.mark.journey, pytest.mark.flaky(reruns=1)]

NETWORK = "lamp_follows_arm"
LAMP_BASE = (0.35, 0.0, 0.0)  # [m] the network file's luxo base (turned 180° about z)
OFFSET = (0.0, 0.0, 0.10)  # [m] the stream's offset, in the world frame
SETTLED = 5e-3  # [m] head vs the arm's tool once both are still (module docstring)
WAIT = 30.0  # [s] generous: two daemons and their Zenoh sessions on a shared host


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def _config(rig: str, tmp: Path, listen: str, connect: list[str]) -> Path:
    """The bundled ``rig`` config with its API on a socket in ``tmp`` and Zenoh on ``listen``
    (the behaviour untouched: the network's part hash is of the bundled file's)."""
    data = yaml.safe_load(bundled_configs()[rig].read_text(encoding="utf-8"))
    data["api"] = {
        "socket": str(tmp / "api.sock"),
        "zenoh": {"listen": [listen], "connect": connect},
    }
    path = tmp / f"{rig}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


class Rig(DaemonRig):
    """A daemon of the network and motionctl on its socket."""

    def state(self, machine: str) -> str:
        esm = self.status()["esm"]
        return str(esm["states"][machine])


def peer_up(rig: Rig, peer: str) -> bool:
    """Whether ``rig``'s network part sees ``peer`` Up (its status' ``network``)."""
    network = rig.status().get("network") or {}
    return bool(network.get("peers", {}).get(peer, {}).get("state") == "up")


def _start(rig: str, tmp: Path, listen: str, connect: list[str]) -> Rig:
    tmp.mkdir()
    daemon = Daemon(
        _config(rig, tmp, listen, connect),
        tmp,
        ["--sim", "--network", NETWORK, "--status-every", "0"],
    )
    return Rig(daemon, Motionctl(daemon.socket))


@pytest.fixture(scope="module")
def rigs(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Rig, Rig]]:
    """The arm and the lamp, both READY, each having heard the other (peer Up)."""
    tmp = tmp_path_factory.mktemp("net")
    arm_at = f"tcp/127.0.0.1:{_free_port()}"
    lamp_at = f"tcp/127.0.0.1:{_free_port()}"
    os.environ.pop("MOTIOND_NETWORK_KEY", None)  # loopback only: allowed without the key
    with ExitStack() as stack:
        arm = _start("arm", tmp / "arm", arm_at, [])
        stack.callback(arm.daemon.close)
        lamp = _start("luxo", tmp / "luxo", lamp_at, [arm_at])
        stack.callback(lamp.daemon.close)
        arm.daemon.wait_ready()
        lamp.daemon.wait_ready()
        for me, peer in ((arm, "luxo"), (lamp, "arm")):
            wait_for(f"{peer} Up", functools.partial(peer_up, me, peer), timeout=WAIT)
        yield arm, lamp


# --- the oracles ---------------------------------------------------------------------------

_ARM = load_rig_file(bundled_configs()["arm"])
_ARM_MODEL = load_behaviour(_ARM).model


def arm_tool_in_lamp(status: dict[str, Any]) -> np.ndarray:
    """The arm's tool from its measured joints (forward kinematics), plus the offset, in the
    lamp's base: Rz(180°)ᵀ · (p + offset − (0.35, 0, 0)) = (0.35 − x, −y, z + 0.10)."""
    assert _ARM_MODEL is not None
    q = _ARM_MODEL.q_from({n: j["position"] for n, j in status["joints"].items()})
    x, y, z = frame_pose(_ARM_MODEL, forward_kinematics(_ARM_MODEL, q), "tool")[:3, 3]
    return np.array([LAMP_BASE[0] - x - OFFSET[0], -y - OFFSET[1], z + OFFSET[2] - LAMP_BASE[2]])


def lamp_head(status: dict[str, Any]) -> np.ndarray:
    """The lamp's head [m, its base] in closed form from its measured joints (luxo.yaml's DH:
    base_yaw d = 0.03; the shoulder–elbow chain planar with a = 0.15 each, q = 0 upright)."""
    j = {n: s["position"] for n, s in status["joints"].items()}
    yaw, q2, q3 = j["base_yaw"], j["shoulder"], j["elbow"]
    r = 0.15 * (math.sin(q2) + math.sin(q2 + q3))
    z = 0.03 + 0.15 * (math.cos(q2) + math.cos(q2 + q3))
    return np.array([r * math.cos(yaw), r * math.sin(yaw), z])


def still(rig: Rig) -> dict[str, Any] | None:
    """The status when every joint's measured speed is below 1 mrad/s (the rig holds)."""
    status = rig.status()
    if all(abs(j["velocity"]) < 1e-3 for j in status["joints"].values()):
        return status
    return None


def tracker(status: dict[str, Any]) -> dict[str, Any] | None:
    """The lamp's head tracker (None: it tracks nothing)."""
    for m in status["motions"]:
        if m["motion"] == "pose:head":
            tracking: dict[str, Any] = m["tracking"]
            return tracking
    return None


def head_on_tool(arm: Rig, lamp: Rig) -> float | None:
    """The distance head–tool [m] once both rigs hold still and the lamp's tracker says it
    reached its target (None before)."""
    a = still(arm)
    b = still(lamp)
    if a is None or b is None:
        return None
    t = tracker(b)
    if t is None or t["status"] != "reached":
        return None
    a = still(arm)  # the arm did not move while the lamp was read
    if a is None:
        return None
    return float(np.linalg.norm(lamp_head(b) - arm_tool_in_lamp(a)))


# --- the journey ----------------------------------------------------------------------------


def ready(arm: Rig, lamp: Rig) -> None:
    """The arm Ready (from Home, or from Reaching after a rerun) and the lamp Idle."""
    if arm.state("arm") == "Home":
        assert arm.ctl("event", "ready", "--wait").code == 0
    elif arm.state("arm") == "Reaching":
        assert arm.ctl("event", "stop").code == 0
    wait_for("the arm Ready", lambda: arm.state("arm") == "Ready", timeout=WAIT)
    wait_for("the lamp Idle", lambda: lamp.state("lamp") == "Idle", timeout=WAIT)


def test_reach_makes_the_lamps_head_follow_the_arms_tool(rigs: tuple[Rig, Rig]) -> None:
    arm, lamp = rigs
    ready(arm, lamp)
    since = lamp.last_seq()
    out = arm.ctl("event", "reach")
    assert out.code == 0, out.err
    wait_for("the lamp Following", lambda: lamp.state("lamp") == "Following", timeout=WAIT)
    # the lamp took arm_reaching from the arm (origin peer:arm), then ik.track(head, arm_tool)
    took = [
        e
        for e in lamp.log(since)
        if e["kind"] == "transition"
        and any(t.get("target") == "Following" for t in e["data"]["transitions"])
    ]
    assert took, lamp.log(since)
    distance = wait_for("the head on the tool", lambda: head_on_tool(arm, lamp), timeout=WAIT)
    assert distance < SETTLED
    # the arm's tool moves 4 cm (a client retargets its tracker): the head follows it there
    status = arm.status()
    assert _ARM_MODEL is not None
    q = _ARM_MODEL.q_from({n: j["position"] for n, j in status["joints"].items()})
    p = frame_pose(_ARM_MODEL, forward_kinematics(_ARM_MODEL, q), "tool")[:3, 3]
    goal = p + np.array([-0.03, -0.02, 0.02])
    before = arm_tool_in_lamp(status)
    after = before + np.array([0.03, 0.02, 0.02])  # the move seen from the lamp: Rz(180°)
    targets: list[np.ndarray] = []
    # every snapshot the lamp publishes (50 Hz) while the tool moves: its tracker's target
    watching = threading.Event()
    watching.set()

    def watch() -> None:
        with lamp.daemon.client() as c, c.telemetry(rate=50) as stream:
            while watching.is_set():
                snap = stream.receive(timeout=WAIT)
                for m in snap.motions:
                    if m.motion == "pose:head" and m.tracking is not None:
                        targets.append(np.array(m.tracking.target))

    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    wait_for("the lamp's telemetry", lambda: len(targets) > 0, timeout=WAIT)
    try:
        out = arm.ctl("pose", "tool", *(f"{x:.4f}" for x in goal))
        assert out.code == 0, out.err
        wait_for(
            "the arm's tool at its new point",
            lambda: (
                (s := still(arm)) is not None
                and float(np.linalg.norm(arm_tool_in_lamp(s) - before)) > 0.03
            ),
            timeout=WAIT,
        )
    finally:
        watching.clear()
        watcher.join(WAIT)
    # the lamp's target went along the way, sample after sample (the stream at 20 Hz, the tool
    # at most 0.2 m/s over 4.1 cm: at least 4 samples), not in one jump at the end
    between = [
        x
        for x in targets
        if np.linalg.norm(x - before) > 0.005 and np.linalg.norm(x - after) > 0.005
    ]
    assert between, f"no target between {before} and {after}: {targets}"
    distance = wait_for("the head on the moved tool", lambda: head_on_tool(arm, lamp), timeout=WAIT)
    assert distance < SETTLED
    s = still(arm)
    assert s is not None
    np.testing.assert_allclose(arm_tool_in_lamp(s), after, atol=SETTLED)
    assert lamp.state("lamp") == "Following"  # the arm's start, again every 0.5 s, renews it


def test_stopping_the_arm_stops_the_lamp(rigs: tuple[Rig, Rig]) -> None:
    arm, lamp = rigs
    if arm.state("arm") != "Reaching":
        assert arm.ctl("event", "reach").code == 0
        wait_for("the lamp Following", lambda: lamp.state("lamp") == "Following", timeout=WAIT)
    assert arm.ctl("event", "stop").code == 0
    wait_for("the arm Ready", lambda: arm.state("arm") == "Ready", timeout=WAIT)
    wait_for("the lamp Idle", lambda: lamp.state("lamp") == "Idle", timeout=WAIT)
    wait_for("the lamp tracking nothing", lambda: not lamp.status()["motions"], timeout=WAIT)


def test_killing_the_arm_makes_the_lamp_hold(rigs: tuple[Rig, Rig]) -> None:
    arm, lamp = rigs
    assert arm.ctl("event", "reach").code == 0
    wait_for("the lamp Following", lambda: lamp.state("lamp") == "Following", timeout=WAIT)
    since = lamp.last_seq()
    arm.daemon.signal(signal.SIGKILL)
    assert arm.daemon.wait_exit() == -signal.SIGKILL
    lost = wait_for(
        "the lamp's lost(arm)",
        lambda: [
            e
            for e in lamp.log(since)
            if e["kind"] == "peer"
            and e["data"].get("peer") == "arm"
            and e["data"].get("event") == "lost"
        ],
        timeout=WAIT,
    )
    assert lost
    wait_for("the lamp Idle", lambda: lamp.state("lamp") == "Idle", timeout=WAIT)
    status = wait_for("the lamp holding", lambda: still(lamp), timeout=WAIT)
    assert status["state"] == "running"
    assert status["motions"] == []
    assert all(j["status"] == "ok" for j in status["joints"].values())
    assert status["network"]["peers"]["arm"]["state"] == "lost"
