"""daemon/network_part.py: what a daemon started with ``--network`` decides before any servo,
and two loops running their parts (ideal buses in virtual time, two real Zenoh sessions).

Files: the ``pair`` network of tests/daemon/two_rigs_support.py written to tmp, then changed one
thing at a time. Oracles: the network file itself (its links, peers and hash as
:func:`read_rig_network` reads them), ``part_hash`` of the rig config as written, and the
design's refusals (docs/networks.md "Running a network"), each checked by its message.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("zenoh", reason="the zenoh extra is not installed (motiond[zenoh])")

from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.loop_service import LoopService
from motiond.daemon.network_file import part_hash, read_rig_network
from motiond.daemon.network_part import NetworkPart, NetworkRefused, plan_part, wiring_of
from motiond.daemon.rig_loader import load_rig_file
from motiond.daemon.runner import rig_info
from motiond.daemon.service import SendEvent
from motiond.daemon.zenoh_config import ZenohConfig
from motiond.daemon.zenoh_links import Inbound
from motiond.daemon.zenoh_server import open_session
from tests.daemon.rig_support import Running, start
from tests.daemon.two_rigs_support import Pair, free_port, write_pair


@pytest.fixture
def pair(tmp_path: Path) -> Pair:
    return write_pair(tmp_path, tmp_path)


def test_a_part_of_a_verified_network_is_planned_with_its_links_and_refusals(pair: Pair) -> None:
    right = load_rig_file(pair.right)
    plan = plan_part(right, str(pair.network), {})
    net = read_rig_network(pair.network)
    assert plan.network.hash == net.hash
    assert plan.part.part_hash == part_hash(right)
    assert plan.wiring == wiring_of(net, "right")
    assert plan.wiring.inbound == (Inbound("left", "hello", "left_hello", 4, True),)
    assert plan.wiring.peers == ("left",)
    assert plan.wiring.outbound == {}
    assert plan.key is None
    assert plan.refused_events == {
        "left_hello": "left_hello comes from the left over network pair (left.hello); it is "
        "not taken from clients while the network runs"
    }
    assert any("$MOTIOND_NETWORK_KEY is not set" in w for w in plan.warnings)
    left = plan_part(load_rig_file(pair.left), str(pair.network), {"MOTIOND_NETWORK_KEY": "k"})
    assert left.wiring.outbound == {"hello": "right"}
    assert left.key == b"k"
    assert not any("MOTIOND_NETWORK_KEY" in w for w in left.warnings)


def test_a_rig_that_is_not_a_part_is_refused(pair: Pair, tmp_path: Path) -> None:
    other = tmp_path / "middle.yaml"
    other.write_text(re.sub(r"^name: left$", "name: middle", pair.left.read_text(), flags=re.M))
    with pytest.raises(NetworkRefused, match=r"rig 'middle' is not a part of network pair"):
        plan_part(load_rig_file(other), str(pair.network), {})


def test_a_changed_behaviour_is_refused_naming_both_files(pair: Pair, tmp_path: Path) -> None:
    changed = tmp_path / "left-changed.yaml"
    changed.write_text(pair.left.read_text().replace("after 0.5 s", "after 0.7 s"))
    rig = load_rig_file(changed)
    verified = read_rig_network(pair.network).parts["left"].part_hash
    assert part_hash(rig) != verified
    with pytest.raises(NetworkRefused, match=r"the behaviour of rig 'left' is not") as refused:
        plan_part(rig, str(pair.network), {})
    text = str(refused.value)
    assert text.startswith(f"{changed}: the behaviour of rig 'left' is not the one network pair")
    assert f"verified from {pair.left}" in text
    assert f"part hash {part_hash(rig)[:12]} here, {verified[:12]} verified" in text


def test_a_rig_without_zenoh_is_told_what_to_add(pair: Pair, tmp_path: Path) -> None:
    bare = tmp_path / "bare" / "left.yaml"
    bare.parent.mkdir()
    bare.write_text(re.sub(r"^  zenoh:\n(?:    .*\n)*", "", pair.left.read_text(), flags=re.M))
    network = bare.parent / "pair.yaml"
    network.write_text(pair.network.read_text().replace("right.yaml", str(pair.right)))
    with pytest.raises(
        NetworkRefused,
        match=r"neither this rig config has an api\.zenoh nor the network file gives left an "
        r"endpoint: add `zenoh: tcp/127\.0\.0\.1:<port>` to every rig of .*pair\.yaml \(rigs on "
        r"one machine\), or `api: \{zenoh: ",
    ):
        plan_part(load_rig_file(bare), str(network), {})


def test_the_network_files_endpoints_serve_a_config_without_zenoh(
    pair: Pair, tmp_path: Path
) -> None:
    """``rigs: {left: {zenoh: tcp/127.0.0.1:P}}``: listen there, connect to each peer's; a
    config's own api.zenoh wins."""
    bare = tmp_path / "bare" / "left.yaml"
    bare.parent.mkdir()
    bare.write_text(re.sub(r"^  zenoh:\n(?:    .*\n)*", "", pair.left.read_text(), flags=re.M))
    network = bare.parent / "pair.yaml"
    text = pair.network.read_text().replace("right.yaml", str(pair.right))
    text = text.replace(
        "left: {config: left.yaml}", "left: {config: left.yaml, zenoh: tcp/127.0.0.1:7461}"
    )
    text = text.replace("}\n  links", ", zenoh: tcp/127.0.0.1:7462}\n  links")
    network.write_text(text)
    plan = plan_part(load_rig_file(bare), str(network), {})
    assert plan.zenoh == ZenohConfig(
        listen=("tcp/127.0.0.1:7461",), connect=("tcp/127.0.0.1:7462",)
    )
    own = plan_part(load_rig_file(pair.right), str(network), {})
    assert own.zenoh is None  # right.yaml has api.zenoh: it is used as written


def test_a_lan_endpoint_needs_the_network_key(pair: Pair, tmp_path: Path) -> None:
    lan = tmp_path / "lan" / "left.yaml"
    lan.parent.mkdir()
    text = re.sub(r"^    connect: \[.*\]\n", "", pair.left.read_text(), flags=re.M)
    lan_api = "    listen: [tcp/0.0.0.0:7447]\n    plaintext_lan: true"  # accepted, with a warning
    text = re.sub(r"(?m)^    listen: \[.*\]$", lan_api, text)
    lan.write_text(text)
    network = lan.parent / "pair.yaml"
    network.write_text(pair.network.read_text().replace("right.yaml", str(pair.right)))
    rig = load_rig_file(lan)
    with pytest.raises(NetworkRefused, match=r"MOTIOND_NETWORK_KEY is not set") as refused:
        plan_part(rig, str(network), {})
    assert str(refused.value) == (
        f"{lan}: network pair: $MOTIOND_NETWORK_KEY is not set and api.zenoh reaches beyond "
        "this machine (tcp/0.0.0.0:7447): no anonymous write from the network; set "
        "$MOTIOND_NETWORK_KEY to the same secret for every part"
    )
    assert plan_part(rig, str(network), {"MOTIOND_NETWORK_KEY": "secret"}).key == b"secret"


def test_a_network_that_does_not_verify_is_refused_at_its_line(pair: Pair) -> None:
    text = pair.network.read_text() + '  never:\n    - "right.right == Holding"\n'
    pair.network.write_text(text)
    with pytest.raises(NetworkRefused, match=r"network pair does not verify: ") as refused:
        plan_part(load_rig_file(pair.right), str(pair.network), {})
    assert str(refused.value).startswith(str(pair.network))
    assert "motiond check" in str(refused.value)


def test_a_missing_network_file_is_refused(pair: Pair) -> None:
    with pytest.raises(NetworkRefused, match=r"no network file 'nowhere\.yaml'"):
        plan_part(load_rig_file(pair.right), "nowhere.yaml", {})


# --- two loops, each running its part, on two real Zenoh sessions -----------------------------


@dataclass
class _Part:
    """A rig of the pair on ideal buses (virtual time) with its part on a real Zenoh session."""

    run: Running
    service: LoopService
    part: NetworkPart

    def log(self, kind: str) -> list[dict[str, Any]]:
        _, entries = self.service.events_since(0)
        return [dict(e.data) for e in entries if e.kind == kind]


def _part(path: Path, network: Path, session: Any, run_id: str) -> _Part:
    rig = load_rig_file(path)
    behaviour = load_behaviour(rig)
    running = start(rig)
    running.loop.attach_behaviour(behaviour)
    service = LoopService(rig_info(rig, behaviour), lambda fmt: "")
    running.loop.log_event = service.log
    running.loop.publish = service.publish
    part = NetworkPart(plan_part(rig, str(network), {}), session, run_id, service, rig.loop.period)
    part.start()
    running.loop.network.peers = part
    return _Part(running, service, part)


def _until(parts: list[_Part], what: Callable[[], bool], timeout: float = 20.0) -> None:
    """Tick every loop (virtual time) until ``what()``, at most ``timeout`` real seconds."""
    deadline = time.monotonic() + timeout
    while not what():
        assert time.monotonic() < deadline, [p.log("peer") for p in parts]
        for p in parts:
            p.run.step()
        time.sleep(0.002)


def test_two_loops_talk_through_their_parts_and_the_receiver_holds_when_the_sender_goes(
    pair: Pair,
) -> None:
    a_port = free_port()
    a = open_session("peer", (f"tcp/127.0.0.1:{a_port}",))
    b = open_session("peer", (f"tcp/127.0.0.1:{free_port()}",), (f"tcp/127.0.0.1:{a_port}",))
    parts: list[_Part] = []
    try:
        left = _part(pair.left, pair.network, a, "run-left")
        parts.append(left)
        right = _part(pair.right, pair.network, b, "run-right")
        parts.append(right)
        _until(parts, lambda: any(d["event"] == "joined" for d in right.log("peer")))
        assert left.run.send(SendEvent("go")).accepted
        (sent,) = left.log("link")
        assert sent == {
            "sent": "left.hello",
            "to": "right",
            "value": "wave",
            "run": "run-left",
            "seq": 1,
        }

        def greeted() -> bool:
            return any(
                t["label"] == "Waiting -> Greeted: left_hello?wave"
                for d in right.log("transition")
                for t in d["transitions"]
            )

        _until(parts, greeted)
        (got, *_) = right.log("link")
        assert (got["origin"], got["value"], got["run"], got["seq"]) == (
            "peer:left",
            "wave",
            "run-left",
            1,
        )
        status = right.service.snapshot().network
        assert status is not None
        assert status.peers["left"].state == "up"
        assert status.bound == pytest.approx(0.5 + 0.1 + right.run.rig.loop.period)
        refused = right.service.submit(SendEvent("left_hello", "wave")).result(timeout=5)
        assert not refused.accepted
        assert refused.reason.startswith("left_hello comes from the left over network pair")

        left.part.stop()  # its heartbeats stop: right loses it after peer_lost of silence
        _until(parts, lambda: any(d["event"] == "lost" for d in right.log("peer")))
        (lost,) = [d for d in right.log("peer") if d["event"] == "lost"]
        assert lost["age"] > 0.5
        assert lost["bound"] == pytest.approx(status.bound)
        right.run.step()
        esm = right.run.loop.snapshot().esm
        assert esm is not None
        assert esm.states == {"right": "Holding"}
    finally:
        for p in parts:
            p.part.stop()
        b.close()
        a.close()
