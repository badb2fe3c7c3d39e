"""The network file (docs/networks.md "The network file"): reading, every bad binding's error
text and line, the placements, and the hashes.

The rigs are the bundled arm and lamp with a small behaviour of their own (written to a
temporary folder beside the network file), so each binding's error can be provoked alone.
Oracles: the line of each offending value in the text written here; the rotation closed form
Rz(yaw)·Ry(pitch)·Rx(roll); the hash's definition (stable under key order and comments,
changed by any edit of what the engine runs).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from motiond.controllers.config_source import ConfigError
from motiond.controllers.esm import ClientEvent
from motiond.daemon import cli
from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.network_file import (
    DEFAULT_CAPACITY,
    Placement,
    RigNetwork,
    bundled_networks,
    check_rig_network,
    link_event,
    part_hash,
    read_rig_network,
    resolve_network,
)
from motiond.daemon.rig_loader import load_rig_file

CONFIGS = Path(__file__).resolve().parents[2] / "configs"

ARM_BEHAVIOUR = """\
behaviour:
  inputs:
    client: [reach, stop]
    peers: [luxo]
  outputs: [reaching, count]
  machines:
    arm:
      states: [Ready, Reaching]
      final: [Ready]
      vars:
        n: "int 0..3"
      transitions:
        - "Ready -> Reaching on reach: reaching!start, ik.track(tool, target)"
        - "Reaching -> Ready on stop: reaching!stop, ik.stop(tool)"
        - "Reaching -> Ready on lost(luxo): ik.stop(tool)"
        - "Reaching -> Reaching after 0.5 s: reaching!start, count!n"
"""

LAMP_BEHAVIOUR = """\
behaviour:
  inputs:
    client: [{arm_reaching: [start, stop]}, {arm_count: "int 0..3"}, poke, stop]
    peers: [arm]
  machines:
    lamp:
      states: [Idle, Following]
      final: [Idle]
      vars:
        k: "int 0..3"
      transitions:
        - "Idle -> Following: arm_reaching?start, ik.track(head, desk)"
        - "Idle -> Idle: arm_reaching?stop"
        - "Following -> Following: arm_reaching?start"
        - "Following -> Idle: arm_reaching?stop, ik.stop(head)"
        - "Following -> Following: arm_count?k"
        - "Idle -> Idle on poke"
        - "Following -> Idle on lost(arm): ik.stop(head)"
        - "Following -> Idle on stop: ik.stop(head)"
"""

NETWORK = """\
# a test network
network:
  name: test-net
  description: the lamp follows the arm
  peer_lost: 0.5 s
  rigs:
    arm: {config: arm.yaml}
    luxo: {config: luxo.yaml, base: {xyz: [0.30, 0, 0], rpy: [0, 0, 180 deg]}}
  links:
    - {from: arm.reaching, to: luxo.arm_reaching, capacity: 2}
    - {from: arm.count, to: luxo.arm_count}
  streams:
    - {from: arm.tool, to: luxo.desk, offset: [0, 0, 0.10], rate: 20 Hz}
"""


def _rig(name: str, behaviour: str) -> str:
    """The bundled rig ``name`` with ``behaviour`` in place of its own ``behaviour:``."""
    text = (CONFIGS / f"{name}.yaml").read_text(encoding="utf-8")
    head, sep, tail = text.partition("\nbehaviour:\n")
    assert sep, f"{name}.yaml has no behaviour: section"
    rest = re.search(r"\n(?=[a-z_]+:)", tail)  # any top-level section after the behaviour
    after = tail[rest.end() :] if rest else ""
    return head + "\n" + behaviour + after


def write(
    folder: Path,
    network: str = NETWORK,
    arm: str = ARM_BEHAVIOUR,
    lamp: str = LAMP_BEHAVIOUR,
) -> Path:
    (folder / "arm.yaml").write_text(_rig("arm", arm), encoding="utf-8")
    (folder / "luxo.yaml").write_text(_rig("luxo", lamp), encoding="utf-8")
    path = folder / "net.yaml"
    path.write_text(network, encoding="utf-8")
    return path


def line_of(text: str, needle: str) -> int:
    """The 1-based line of the first line of ``text`` containing ``needle``."""
    for i, line in enumerate(text.splitlines(), 1):
        if needle in line:
            return i
    raise AssertionError(f"{needle!r} not in the text")


def refused(tmp_path: Path, network: str = NETWORK, **rigs: str) -> ConfigError:
    path = write(tmp_path, network, **rigs)
    with pytest.raises(ConfigError, match=r"net\.yaml") as info:
        read_rig_network(path)
    return info.value


# ---------------------------------------------------------------------------- the good file


def test_a_network_file_is_read_with_its_parts_links_and_streams(tmp_path: Path) -> None:
    net = read_rig_network(write(tmp_path))
    assert isinstance(net, RigNetwork)
    assert net.name == "test-net"
    assert net.description == "the lamp follows the arm"
    assert list(net.parts) == ["arm", "luxo"]
    assert net.peer_lost == 0.5
    assert net.heartbeat_period == pytest.approx(0.1)
    assert net.key_env == "MOTIOND_NETWORK_KEY"
    arm, lamp = net.parts["arm"], net.parts["luxo"]
    assert arm.config == tmp_path / "arm.yaml"
    assert arm.base == Placement()
    assert lamp.base.xyz == (0.30, 0.0, 0.0)
    assert lamp.base.rpy == pytest.approx((0.0, 0.0, math.pi))
    assert arm.span.line == line_of(NETWORK, "arm: {config")
    reach, count = net.links
    assert (reach.sender, reach.channel, reach.receiver, reach.event) == (
        "arm",
        "reaching",
        "luxo",
        "arm_reaching",
    )
    assert reach.capacity == 2
    assert count.capacity == DEFAULT_CAPACITY
    assert reach.describe() == "arm.reaching→luxo.arm_reaching"
    (stream,) = net.streams
    assert (stream.sender, stream.frame, stream.receiver, stream.target) == (
        "arm",
        "tool",
        "luxo",
        "desk",
    )
    assert stream.offset == (0.0, 0.0, 0.10)
    assert stream.rate_hz == 20.0
    assert net.peers_of("arm") == ("luxo",)
    assert net.peers_of("luxo") == ("arm",)
    assert net.links_from("arm") == net.links
    assert net.links_to("luxo") == net.links
    assert net.links_to("arm") == ()
    assert net.streams_from("arm") == net.streams
    assert net.streams_to("luxo") == net.streams
    assert net.bound_event("luxo", "arm_count") is count
    assert net.bound_event("luxo", "poke") is None
    assert re.fullmatch(r"[0-9a-f]{64}", net.hash)
    assert arm.part_hash == part_hash(load_rig_file(tmp_path / "arm.yaml"))


def test_a_message_becomes_the_receivers_client_event(tmp_path: Path) -> None:
    net = read_rig_network(write(tmp_path))
    reach, count = net.links
    assert link_event(net, reach, "start") == ClientEvent("arm_reaching", "start")
    assert link_event(net, count, 2) == ClientEvent("arm_count", 2)


@pytest.mark.parametrize(
    "rpy",
    [(0.0, 0.0, math.pi), (0.3, -0.7, 1.9), (math.pi / 2, 0.1, -2.5)],
)
def test_the_placement_matrix_is_rz_ry_rx_and_the_offset(rpy: tuple[float, float, float]) -> None:
    r, p, y = rpy

    def rot(axis: int, a: float) -> np.ndarray:
        c, s = math.cos(a), math.sin(a)
        m = np.eye(3)
        i, j = [(1, 2), (2, 0), (0, 1)][axis]
        m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
        return m

    placed = Placement((0.1, -0.2, 0.3), rpy).matrix()
    expected = rot(2, y) @ rot(1, p) @ rot(0, r)
    np.testing.assert_allclose(placed[:3, :3], expected, atol=1e-12)
    np.testing.assert_allclose(placed[:3, 3], [0.1, -0.2, 0.3])
    np.testing.assert_allclose(placed[3], [0, 0, 0, 1])


def test_a_bundled_network_is_found_by_name() -> None:
    bundled = bundled_networks()
    assert "lamp_follows_arm" in bundled
    assert resolve_network("lamp_follows_arm") == bundled["lamp_follows_arm"]
    with pytest.raises(ConfigError, match="not a bundled network") as info:
        resolve_network("lamp_follows_amr")
    assert "lamp_follows_arm" in str(info.value)


def test_a_rig_may_be_named_by_its_bundled_name(tmp_path: Path) -> None:
    text = """\
network:
  name: two
  rigs:
    arm: {config: arm}
    luxo: {config: luxo}
  streams:
    - {from: arm.tool, to: luxo.desk}
"""
    (tmp_path / "net.yaml").write_text(text, encoding="utf-8")
    net = read_rig_network(tmp_path / "net.yaml")
    assert net.parts["arm"].config.name == "arm.yaml"
    assert net.parts["luxo"].config.name == "luxo.yaml"


# ---------------------------------------------------------------------------- bad bindings


def edit(old: str, new: str, text: str = NETWORK) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


@pytest.mark.parametrize(
    ("old", "new", "line_needle", "message"),
    [
        (
            "to: luxo.arm_reaching",
            "to: lamp.arm_reaching",
            "to: lamp.arm_reaching",
            "no rig 'lamp' in this network (rigs: arm, luxo); add it under rigs: or fix the name",
        ),
        (
            "from: arm.reaching",
            "from: arm.reachin",
            "from: arm.reachin",
            "'reachin' is not an output channel of arm's behaviour",
        ),
        (
            "from: arm.reaching",
            "from: arm.reachin",
            "from: arm.reachin",
            "did you mean 'reaching'? (outputs: count, reaching); list it under the "
            "behaviour's outputs: and send on it (reachin!value)",
        ),
        (
            "to: luxo.arm_reaching",
            "to: luxo.arm_reach",
            "to: luxo.arm_reach",
            "'arm_reach' is not a client event of luxo's behaviour",
        ),
        (
            "to: luxo.arm_reaching, capacity: 2",
            "to: luxo.arm_count, capacity: 2",
            "from: arm.reaching",
            "arm sends the symbol start on reaching",
        ),
        (
            "{from: arm.count, to: luxo.arm_count}",
            "{from: arm.count, to: luxo.poke}",
            "from: arm.count",
            "is a label (no value): send one symbol, named like the event (count!poke), or "
            "give the event a type",
        ),
        (
            "{from: arm.count, to: luxo.arm_count}",
            "{from: arm.reaching, to: luxo.stop}",
            "from: arm.reaching, to: luxo.stop",
            "arm.reaching is already bound by the link at line 10",
        ),
        (
            "{from: arm.count, to: luxo.arm_count}",
            "{from: arm.count, to: luxo.arm_reaching}",
            "from: arm.count, to: luxo.arm_reaching",
            "luxo.arm_reaching is already bound by the link at line 10",
        ),
        (
            "{from: arm.count, to: luxo.arm_count}",
            "{from: arm.count, to: arm.reach}",
            "from: arm.count, to: arm.reach",
            "a link joins two rigs (arm to itself here)",
        ),
        ("capacity: 2", "capacity: 0", "capacity: 0", "an integer in 1..64 (got 0)"),
        ("capacity: 2", "capacity: many", "capacity: many", "(got 'many')"),
        (
            "capacity: 2",
            "capacty: 2",
            "capacty: 2",
            "unknown key 'capacty' in a link; did you mean 'capacity'?",
        ),
        (
            "from: arm.tool",
            "from: arm.toll",
            "from: arm.toll",
            "'toll' is not a frame of arm's kinematics",
        ),
        (
            "to: luxo.desk",
            "to: luxo.arm_tol",
            "to: luxo.arm_tol",
            "'arm_tol' is not a target of luxo",
        ),
        ("rate: 20 Hz", "rate: 500 Hz", "rate: 500 Hz", "at most arm's loop rate (200 Hz)"),
        ("rate: 20 Hz", "rate: fast", "rate: fast", "rate"),
        (
            "offset: [0, 0, 0.10]",
            "offset: [0, 0]",
            "offset: [0, 0]",
            "offset must be three numbers",
        ),
        ("peer_lost: 0.5 s", "peer_lost: 10 ms", "peer_lost", "peer_lost must be between 50 ms"),
        ("peer_lost: 0.5 s", "peer_lost: soon", "peer_lost", "peer_lost"),
        ("name: test-net", "name: Test_Net", "name: Test_Net", "lower-case letters, digits and -"),
        ("peer_lost: 0.5 s", "peer_los: 0.5 s", "peer_los", "did you mean 'peer_lost'?"),
        (
            "rpy: [0, 0, 180 deg]",
            "rpy: [0, 0, 180 degrees]",
            "rpy: [0, 0, 180 degrees]",
            "unknown angle unit",
        ),
        (
            "arm: {config: arm.yaml}",
            "arm: {config: arms.yaml}",
            "arm: {config: arms.yaml}",
            "no rig config 'arms.yaml': not a file relative to the network file's folder",
        ),
        (
            "arm: {config: arm.yaml}",
            "robot: {config: arm.yaml}",
            "robot: {config: arm.yaml}",
            "whose name: is 'arm': a rig is known by its config's name:, so call it 'arm' here",
        ),
        (
            "arm: {config: arm.yaml}",
            "arm: {config: arm.yaml, zenoh: tcp/127.0.0.1}",
            "zenoh: tcp/127.0.0.1}",
            "zenoh: where arm's daemon listens:",
        ),
        (
            "arm: {config: arm.yaml}",
            "arm: {config: arm.yaml, zenoh: tcp/192.168.1.10:7447}",
            "zenoh: tcp/192.168.1.10:7447}",
            "a network file gives only loopback tcp/ endpoints (rigs on one machine); for rigs "
            "on several machines give arm's rig config an api.zenoh with tls/ endpoints",
        ),
    ],
)
def test_every_bad_binding_is_refused_at_its_line_saying_what_to_do(
    tmp_path: Path, old: str, new: str, line_needle: str, message: str
) -> None:
    text = edit(old, new)
    error = refused(tmp_path, text)
    assert message in str(error)
    assert error.line == line_of(text, line_needle), str(error)


def test_each_rig_may_get_a_loopback_endpoint_of_its_own(tmp_path: Path) -> None:
    text = edit("arm: {config: arm.yaml}", "arm: {config: arm.yaml, zenoh: tcp/127.0.0.1:7447}")
    both = edit("luxo: {config: luxo.yaml,", "luxo: {config: luxo.yaml, zenoh: tcp/127.0.0.1:7448,",
                text)  # fmt: skip
    net = read_rig_network(write(tmp_path, both))
    assert (net.parts["arm"].zenoh, net.parts["luxo"].zenoh) == (
        "tcp/127.0.0.1:7447",
        "tcp/127.0.0.1:7448",
    )
    assert net.hash == read_rig_network(write(tmp_path)).hash  # where it listens: not the meaning
    same = edit("zenoh: tcp/127.0.0.1:7448", "zenoh: tcp/127.0.0.1:7447", both)
    error = refused(tmp_path, same)
    assert "zenoh: tcp/127.0.0.1:7447 is also arm's: each rig's daemon listens on an endpoint of " \
        "its own" in str(error)  # fmt: skip
    assert error.line == line_of(same, "luxo: {config: luxo.yaml")


def test_a_peer_whose_name_is_close_to_a_rig_is_refused_as_a_typo(tmp_path: Path) -> None:
    arm = ARM_BEHAVIOUR.replace("peers: [luxo]", "peers: [lux]").replace("lost(luxo)", "lost(lux)")
    error = refused(tmp_path, arm=arm)
    assert str(error).endswith(
        "arm's behaviour declares the peer 'lux' ("
        f"{tmp_path / 'arm.yaml'}; it waits for lost(lux)) but no rig 'lux' is in this "
        "network; did you mean 'luxo'?: connect them with a link or a stream, or fix the "
        "peer's name"
    )
    assert error.line == line_of(NETWORK, "arm: {config")


def test_a_peer_that_is_no_rig_of_this_network_is_allowed(tmp_path: Path) -> None:
    """One rig config takes part in several networks: the arm waits for the hand in another."""
    arm = ARM_BEHAVIOUR.replace("peers: [luxo]", "peers: [luxo, hand]").replace(
        '        - "Reaching -> Ready on lost(luxo): ik.stop(tool)"\n',
        '        - "Reaching -> Ready on lost(luxo): ik.stop(tool)"\n'
        '        - "Reaching -> Ready on lost(hand): ik.stop(tool)"\n',
    )
    assert "lost(hand)" in arm
    net = read_rig_network(write(tmp_path, arm=arm))
    network = net.parts["arm"].network
    assert network is not None
    assert network.peers == ("luxo", "hand")


def test_a_peer_that_is_a_rig_but_not_connected_is_refused(tmp_path: Path) -> None:
    text = """\
network:
  name: three
  rigs:
    arm: {config: arm.yaml}
    luxo: {config: luxo.yaml}
    hand: {config: hand.yaml}
  streams:
    - {from: arm.tool, to: luxo.desk}
"""
    arm = ARM_BEHAVIOUR.replace("peers: [luxo]", "peers: [hand]").replace(
        "lost(luxo)", "lost(hand)"
    )
    path = write(tmp_path, text, arm=arm)
    (tmp_path / "hand.yaml").write_text(
        (CONFIGS / "hand.yaml").read_text(encoding="utf-8"), encoding="utf-8"
    )
    with pytest.raises(ConfigError, match="no link or stream between arm and hand") as info:
        read_rig_network(path)
    assert info.value.line == line_of(text, "arm: {config")


def test_a_type_mismatch_names_the_sending_transition(tmp_path: Path) -> None:
    lamp = LAMP_BEHAVIOUR.replace('{arm_count: "int 0..3"}', '{arm_count: "int 0..2"}').replace(
        'k: "int 0..3"', 'k: "int 0..2"'
    )
    error = refused(tmp_path, lamp=lamp)
    arm_text = _rig("arm", ARM_BEHAVIOUR)
    sent_at = line_of(arm_text, "count!n")
    assert f"arm.yaml:{sent_at}: 'Reaching -> Reaching after 0.5 s: reaching!start, count!n'" in (
        str(error)
    )
    assert "an int int 0..3 outside its range" in str(error)
    assert "luxo.arm_count takes int 0..2: make the types agree" in str(error)
    assert error.line == line_of(NETWORK, "from: arm.count")


def test_a_rig_that_does_not_check_alone_is_refused_at_its_own_line(tmp_path: Path) -> None:
    arm = ARM_BEHAVIOUR.replace("lost(luxo)", "lost(lxuo)")
    path = write(tmp_path, arm=arm)
    with pytest.raises(ConfigError, match=r"arm\.yaml") as info:
        read_rig_network(path)
    assert "lost(lxuo) names a peer rig the behaviour does not declare" in str(info.value)
    assert info.value.line == line_of(_rig("arm", arm), "lost(lxuo)")


def test_a_network_needs_two_rigs_and_a_name(tmp_path: Path) -> None:
    one = "network:\n  name: one\n  rigs:\n    arm: {config: arm.yaml}\n"
    assert "at least two rigs" in str(refused(tmp_path, one))
    nameless = NETWORK.replace("  name: test-net\n", "")
    assert "name: the network's name" in str(refused(tmp_path, nameless))
    top = NETWORK + "extra: 1\n"
    error = refused(tmp_path, top)
    assert "unknown key 'extra' in a network file" in str(error)
    assert error.line == line_of(top, "extra: 1")


# ---------------------------------------------------------------------------- hashes


def test_the_hashes_ignore_key_order_comments_and_description(tmp_path: Path) -> None:
    base = read_rig_network(write(tmp_path))
    reordered_net = """\
network:
  rigs:
    arm: {config: arm.yaml}   # the arm
    luxo: {base: {rpy: [0, 0, 3.141592653589793], xyz: [0.3, 0, 0]}, config: luxo.yaml}
  streams:
    - {rate: 20 Hz, offset: [0, 0, 0.1], to: luxo.desk, from: arm.tool}
  links:
    - {from: arm.count, to: luxo.arm_count, capacity: 4}
    - {capacity: 2, to: luxo.arm_reaching, from: arm.reaching}
  peer_lost: 500 ms
  description: another description
  name: test-net
"""
    arm = ARM_BEHAVIOUR.replace(
        "  inputs:\n    client: [reach, stop]\n    peers: [luxo]\n  outputs: [reaching, count]\n",
        "  outputs: [reaching, count]   # comment\n  inputs:\n    peers: [luxo]\n"
        "    client: [reach, stop]\n",
    )
    assert arm != ARM_BEHAVIOUR
    (tmp_path / "b").mkdir()
    other = read_rig_network(write(tmp_path / "b", reordered_net, arm=arm))
    assert other.parts["arm"].part_hash == base.parts["arm"].part_hash
    assert other.hash == base.hash


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ("reaching!start, ik.track", "reaching!start, n := 1, ik.track"),
        ('n: "int 0..3"', 'n: "int 0..2"'),
        ("after 0.5 s", "after 0.4 s"),
        ("client: [reach, stop]", "client: [stop, reach]"),
    ],
)
def test_any_behaviour_edit_changes_the_part_and_network_hash(
    tmp_path: Path, old: str, new: str
) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    base = read_rig_network(write(tmp_path / "a"))
    arm = edit(old, new, ARM_BEHAVIOUR)
    changed = read_rig_network(write(tmp_path / "b", arm=arm))
    assert changed.parts["arm"].part_hash != base.parts["arm"].part_hash
    assert changed.parts["luxo"].part_hash == base.parts["luxo"].part_hash
    assert changed.hash != base.hash


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ("capacity: 2", "capacity: 3"),
        ("peer_lost: 0.5 s", "peer_lost: 0.6 s"),
        ("offset: [0, 0, 0.10]", "offset: [0, 0, 0.11]"),
        ("xyz: [0.30, 0, 0]", "xyz: [0.31, 0, 0]"),
        ("name: test-net", "name: test-net-2"),
    ],
)
def test_any_network_edit_changes_the_network_hash(tmp_path: Path, old: str, new: str) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    base = read_rig_network(write(tmp_path / "a"))
    changed = read_rig_network(write(tmp_path / "b", edit(old, new)))
    assert changed.hash != base.hash
    assert changed.parts["arm"].part_hash == base.parts["arm"].part_hash


def test_the_part_hash_follows_the_rate_and_the_targets(tmp_path: Path) -> None:
    write(tmp_path)
    path = tmp_path / "arm.yaml"
    base = part_hash(load_rig_file(path))
    text = path.read_text(encoding="utf-8")
    path.write_text(text.replace("rate: 200 Hz", "rate: 100 Hz"), encoding="utf-8")
    assert part_hash(load_rig_file(path)) != base
    path.write_text(
        text.replace("targets:\n", "targets:\n  other: [0.2, 0, 0.1]\n"), encoding="utf-8"
    )
    assert part_hash(load_rig_file(path)) != base
    path.write_text(text + "\n# a comment at the end\n", encoding="utf-8")
    assert part_hash(load_rig_file(path)) == base


# ---------------------------------------------------------------------------- the shipped networks


@pytest.mark.parametrize("name", ["lamp_follows_arm", "arm_hands_to_hand"])
def test_the_shipped_networks_verify_as_one_network(name: str) -> None:
    net = read_rig_network(name)
    report = check_rig_network(net)
    assert report.ok, report.render()
    assert report.exhaustive
    assert report.mode == "any"
    assert report.file == f"configs/networks/{name}.yaml"
    assert not [f for f in report.findings if f.kind == "deadlock"]
    if name == "lamp_follows_arm":  # the arm waits for lost(hand) for the other network only
        (never,) = [f for f in report.findings if f.kind == "never_fires"]
        assert never.message == ("transition never fires: arm.arm: Offering -> Ready on lost(hand)")
        assert never.where.startswith("configs/arm.yaml:")


def test_each_shipped_rig_checks_clean_alone() -> None:
    for name in ("arm", "luxo", "hand"):
        part = load_behaviour(load_rig_file(CONFIGS / f"{name}.yaml"))
        assert part.network is not None
    arm = read_rig_network("arm_hands_to_hand").parts["arm"].network
    assert arm is not None
    assert arm.peers == ("hand",)
    assert {"offer", "reaching"} <= set(arm.outputs)


def test_the_mutant_hand_off_deadlocks_with_its_shortest_counterexamples() -> None:
    net = read_rig_network("arm_hands_to_hand_mutant_deadlock")
    report = check_rig_network(net)
    assert not report.ok
    dead = {f.subject: f for f in report.errors if f.kind == "deadlock"}
    assert set(dead) == {"arm.arm", "hand.hand"}, report.render()
    arm, hand = dead["arm.arm"], dead["hand.hand"]
    assert "deadlock of arm.arm: it can never move again while no peer is lost" in arm.message
    (step,) = arm.counterexample
    assert step.event == "client event arm.hand_over"
    ((machine, text, where),) = step.steps[0]
    assert (machine, text) == ("arm.arm", "Ready -> Waiting on hand_over")
    arm_file = CONFIGS / "networks" / "mutant_rigs" / "arm.yaml"
    line = line_of(arm_file.read_text(encoding="utf-8"), '"Ready -> Waiting on hand_over"')
    assert where == f"configs/networks/mutant_rigs/arm.yaml:{line}"
    assert "arm.arm=Waiting hand.hand=Open" in step.states
    (step,) = hand.counterexample
    assert step.event == "client event hand.take"
    assert "hand.hand=Waiting" in step.states


def test_motiond_check_takes_a_network_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = cli.main(["check", "arm_hands_to_hand_mutant_deadlock"])
    out = capsys.readouterr().out
    assert code == 1
    net = read_rig_network("arm_hands_to_hand_mutant_deadlock")
    assert out.startswith(f"network arm-hands-to-hand-mutant-deadlock (hash {net.hash[:12]}):")
    assert "checked in mode any" in out
    assert "configs/networks/arm_hands_to_hand_mutant_deadlock.yaml: FAILED (mode any;" in out
    assert "deadlock of arm.arm" in out
    bad = write(tmp_path, edit("capacity: 2", "capacity: 0"))
    code = cli.main(["check", str(bad)])
    err = capsys.readouterr().err
    assert code == 2
    assert f"{bad}:{line_of(NETWORK, 'capacity: 2')}: network.links[0].capacity:" in err
    assert cli.main(["diagram", str(write(tmp_path)), "--composition"]) == 0
    drawn = capsys.readouterr().out
    assert "link__arm__reaching" in drawn
    assert "luxo__sees__arm" in drawn


def test_motiond_trace_takes_peer_facts(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    inputs = tmp_path / "inputs.yaml"
    inputs.write_text(
        "ticks: 4\ninputs:\n"
        "  - {tick: 1, client: arm_reaching, value: start}\n"
        "  - {tick: 3, lost: arm}\n",
        encoding="utf-8",
    )
    code = cli.main(["trace", str(CONFIGS / "luxo.yaml"), "--inputs", str(inputs)])
    out = capsys.readouterr().out
    assert code == 0
    assert "tick 1: lamp=Following" in out
    assert "tick 3: lamp=Idle" in out
    assert "Following -> Idle on lost(arm)" in out
