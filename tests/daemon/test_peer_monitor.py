"""daemon/peer_monitor.py: each peer's Unknown/Up/Lost on a stepped clock (docs/networks.md).

Oracle: the design's rules, restated here as arithmetic on the fake clock — a peer is lost
exactly when its silence exceeds ``peer_lost`` (not at it), the bound is ``peer_lost +
peer_lost / 5 + tick``, a restarted peer is lost then joined, duplicates never refresh.
"""

from __future__ import annotations

import pytest

from motiond.daemon.peer_monitor import Heartbeat, PeerMonitor, PeerState

NET = "lamp-follows-arm"
HASH = "ab" * 32
OTHER = "cd" * 32


class Clock:
    """A clock stepped by hand [s]."""

    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def beat(run: str = "r1", seq: int = 1, digest: str = HASH, network: str = NET) -> Heartbeat:
    return Heartbeat(network, digest, run, seq, sent=seq * 0.1)


def monitor(clock: Clock, peer_lost: float = 0.5) -> PeerMonitor:
    return PeerMonitor(NET, HASH, ["arm"], peer_lost, clock)


def test_first_heartbeat_joins_and_the_bound_is_peer_lost_plus_a_period_plus_a_tick() -> None:
    clock = Clock()
    m = monitor(clock)
    assert m.state("arm") is PeerState.UNKNOWN
    assert m.poll() == []  # an Unknown peer is never lost
    (joined,) = m.heard("arm", beat())
    assert (joined.event, joined.peer, joined.run, joined.last_arrival) == (
        "joined",
        "arm",
        "r1",
        100.0,
    )
    assert m.is_up("arm")
    assert m.is_up("arm", "r1")
    assert not m.is_up("arm", "r2")
    assert m.heartbeat_period == pytest.approx(0.1)
    assert m.bound(0.005) == pytest.approx(0.5 + 0.1 + 0.005)


@pytest.mark.parametrize(
    ("silence", "lost"), [(0.499, False), (0.5, False), (0.5000001, True), (0.7, True)]
)
def test_lost_exactly_when_the_silence_exceeds_peer_lost(silence: float, lost: bool) -> None:
    clock = Clock(0.0)
    m = monitor(clock)
    m.heard("arm", beat())
    assert m.next_deadline() == pytest.approx(0.5)
    clock.t = silence
    reports = m.poll()
    assert (m.state("arm") is PeerState.LOST) is lost
    assert [r.event for r in reports] == (["lost"] if lost else [])
    if lost:
        assert reports[0].age(clock.t) == pytest.approx(silence)
        assert "no heartbeat for" in reports[0].reason
        assert m.next_deadline() is None
        assert m.poll() == []  # lost once


def test_each_heartbeat_restarts_the_silence() -> None:
    clock = Clock(0.0)
    m = monitor(clock)
    for seq in range(1, 20):
        clock.t = seq * 0.1
        m.heard("arm", beat(seq=seq))
        assert m.poll() == []
    clock.t = 1.9 + 0.5
    assert m.poll() == []
    clock.t = 1.9 + 0.51
    assert [r.event for r in m.poll()] == ["lost"]


def test_a_newer_heartbeat_after_lost_joins_again_and_an_old_one_does_not() -> None:
    clock = Clock(0.0)
    m = monitor(clock)
    m.heard("arm", beat(seq=5))
    clock.t = 1.0
    m.poll()
    assert m.heard("arm", beat(seq=5)) == []  # the same heartbeat again
    assert m.heard("arm", beat(seq=3)) == []  # an older one, late
    assert m.state("arm") is PeerState.LOST
    (again,) = m.heard("arm", beat(seq=6))
    assert again.event == "joined"
    assert again.reason == "heard again"


def test_duplicates_and_reordered_heartbeats_never_refresh_the_age() -> None:
    clock = Clock(0.0)
    m = monitor(clock)
    m.heard("arm", beat(seq=2))
    clock.t = 0.4
    assert m.heard("arm", beat(seq=2)) == []
    assert m.heard("arm", beat(seq=1)) == []
    assert m.view()["arm"].heartbeat_age == pytest.approx(0.4)
    assert m.view()["arm"].heartbeats == 1
    clock.t = 0.51
    assert [r.event for r in m.poll()] == ["lost"]  # counted from seq 2's arrival at 0


def test_a_restarted_peer_is_lost_then_joined_and_its_old_run_is_ignored() -> None:
    clock = Clock(0.0)
    m = monitor(clock)
    m.heard("arm", beat("r1", 7))
    clock.t = 0.2
    lost, joined = m.heard("arm", beat("r2", 1))
    assert (lost.event, lost.run) == ("lost", "r1")
    assert "restarted" in lost.reason
    assert (joined.event, joined.run) == ("joined", "r2")
    assert m.heard("arm", beat("r1", 8)) == []  # the replaced run, late
    assert m.run("arm") == "r2"
    clock.t = 0.69
    assert m.poll() == []  # r1's late heartbeat did not count; r2's did (at 0.2)


def test_a_peer_restarted_after_lost_joins_on_the_new_run() -> None:
    clock = Clock(0.0)
    m = monitor(clock)
    m.heard("arm", beat("r1", 1))
    clock.t = 0.6
    assert [r.event for r in m.poll()] == ["lost"]
    (joined,) = m.heard("arm", beat("r2", 1))
    assert (joined.event, joined.run) == ("joined", "r2")
    assert joined.reason == "restarted (new run r2)"


def test_a_mismatched_hash_is_never_up_and_reported_once() -> None:
    clock = Clock(0.0)
    m = monitor(clock)
    (report,) = m.heard("arm", beat("r1", 1, OTHER))
    assert report.event == "mismatch"
    assert report.their_hash == OTHER
    assert report.reason == (
        f"network_mismatch: arm (run r1) runs network {NET!r} hash {OTHER[:12]}, this part "
        f"runs network {NET!r} hash {HASH[:12]}; start every part from the same network file"
    )
    for seq in range(2, 10):
        assert m.heard("arm", beat("r1", seq, OTHER)) == []
    assert m.heard("arm", beat("r9", 1, OTHER)) == []  # a new run, same wrong hash: said once
    assert m.state("arm") is PeerState.UNKNOWN
    assert not m.is_up("arm")
    assert m.view()["arm"].reason.startswith("network_mismatch: arm")
    (other_network,) = m.heard("arm", beat("r3", 1, HASH, network="elsewhere"))
    assert other_network.event == "mismatch"
    assert "'elsewhere'" in other_network.reason


def test_a_mismatched_heartbeat_does_not_change_an_up_peer() -> None:
    clock = Clock(0.0)
    m = monitor(clock)
    m.heard("arm", beat("r1", 1))
    (mismatch,) = m.heard("arm", beat("r2", 1, OTHER))  # another daemon, another network
    assert mismatch.event == "mismatch"
    assert m.state("arm") is PeerState.UP
    assert m.run("arm") == "r1"
    clock.t = 0.4
    assert m.heard("arm", beat("r1", 2)) == []
    assert m.view()["arm"].heartbeat_age == 0.0


def test_the_liveliness_token_going_loses_an_up_peer_at_once() -> None:
    clock = Clock(0.0)
    m = monitor(clock)
    assert m.token_gone("arm") == []  # not Up: nothing to lose
    m.heard("arm", beat())
    clock.t = 0.05
    (lost,) = m.token_gone("arm")
    assert lost.event == "lost"
    assert lost.age(clock.t) == pytest.approx(0.05)
    assert "liveliness" in lost.reason
    assert m.token_gone("arm") == []


def test_heartbeats_of_rigs_not_watched_are_ignored_and_parse_refuses_junk() -> None:
    m = monitor(Clock())
    assert m.heard("hand", beat()) == []
    assert Heartbeat.parse(beat().body()) == beat()
    for junk, match in [
        ([], "JSON object"),
        ({"network": NET, "hash": HASH, "run": "r", "seq": -1, "sent": 0.0}, "seq"),
        ({"network": NET, "hash": HASH, "run": "r", "seq": True, "sent": 0.0}, "seq"),
        ({"network": NET, "hash": HASH, "run": "r", "seq": 1, "sent": float("nan")}, "sent"),
        ({"network": NET, "run": "r", "seq": 1, "sent": 0.0}, "strings"),
    ]:
        with pytest.raises(ValueError, match=match):
            Heartbeat.parse(junk)
    with pytest.raises(ValueError, match="peer_lost"):
        PeerMonitor(NET, HASH, ["arm"], 0.0, Clock())


def starting(run: str = "r1", seq: int = 1) -> Heartbeat:
    """A heartbeat of a part still bringing its servos up (its loop does not tick yet)."""
    return Heartbeat(NET, HASH, run, seq, sent=seq * 0.1, running=False)


def test_a_starting_peer_is_not_up_and_its_start_up_gaps_are_not_losses() -> None:
    clock = Clock(0.0)
    m = monitor(clock)
    assert m.heard("arm", starting(seq=1)) == []
    assert m.state("arm") is PeerState.UNKNOWN
    assert m.view()["arm"].reason.startswith("starting")
    clock.t = 2.0  # a busy bring-up: 2 s between two heartbeats
    assert m.heard("arm", starting(seq=2)) == []
    assert m.poll() == []
    assert m.next_deadline() is None
    clock.t = 2.1  # its first tick: running
    (joined,) = m.heard("arm", beat(seq=3))
    assert (joined.event, joined.last_arrival) == ("joined", 2.1)
    clock.t = 2.1 + 0.5000001  # from now on silences are losses
    (lost,) = m.poll()
    assert lost.event == "lost"


def test_a_restart_seen_in_its_starting_heartbeats_loses_the_old_run_at_once() -> None:
    clock = Clock(0.0)
    m = monitor(clock)
    m.heard("arm", beat("r1", 1))
    clock.t = 0.1
    (lost,) = m.heard("arm", starting("r2", 1))  # r1 is gone: lost now, not after peer_lost
    assert (lost.event, m.state("arm"), m.run("arm")) == ("lost", PeerState.LOST, "r2")
    clock.t = 3.0
    assert m.poll() == []  # still starting: nothing more
    (joined,) = m.heard("arm", beat("r2", 2))
    assert joined.event == "joined"
    assert m.is_up("arm", "r2")


def test_a_heartbeat_body_says_whether_its_part_runs() -> None:
    body = starting().body()
    assert body["running"] is False
    assert Heartbeat.parse(body) == starting()
    assert Heartbeat.parse({k: v for k, v in beat().body().items() if k != "running"}).running
    with pytest.raises(ValueError, match="running is true or false"):
        Heartbeat.parse({**body, "running": "yes"})
