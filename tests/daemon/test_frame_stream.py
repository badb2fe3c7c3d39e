"""Frame streams (daemon/frame_stream.py): one rig's frame as another rig's Cartesian target.

Oracles: the closed form of a rigid placement (a rotation about z and a shift, written out by
hand), the project's forward kinematics of the measured joints, the lamp's IK within its soft
limits checked again by forward kinematics, and the loop's own tracker report (its target) and
event log.  The rigs run on ideal servo buses in virtual time (tests/daemon/rig_support.py);
the stream inbox has a stepped clock of its own (the receiver's monotonic clock).
"""

from __future__ import annotations

import math
import os
import socket
import time
from collections.abc import Mapping
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from motiond.controllers.local import (
    FrameTask,
    IKOptions,
    forward_kinematics,
    frame_pose,
    solve_ik,
)
from motiond.controllers.motion.tracking import GOAL_RESTARTS
from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.frame_stream import (
    RETARGET_MOVE,
    FrameStreamReceiver,
    FrameStreams,
    StreamedTargets,
    StreamInbox,
    frame_key,
    target_in_base,
    world_position,
)
from motiond.daemon.loop_model import RigModel
from motiond.daemon.loop_service import LoopService
from motiond.daemon.loop_state import LoopState
from motiond.daemon.network_file import read_rig_network, resolve_network
from motiond.daemon.runner import rig_info
from motiond.daemon.service import Command, CommandOutcome, SendEvent
from tests.daemon.rig_support import Running, load, start

# A placement like the shipped example's (configs/networks/lamp_follows_arm.yaml, read by
# the geometry test itself): the lamp 0.35 m in front of the arm, turned to face it, its head
# 0.10 m above the arm's tool.
LAMP_BASE = (0.35, 0.0, 0.0), math.pi
OFFSET = (0.0, 0.0, 0.10)


def placement(xyz: tuple[float, float, float], yaw: float) -> np.ndarray:
    """world ← base for a base at ``xyz`` [m] turned by ``yaw`` [rad] about z (by hand)."""
    c, s = math.cos(yaw), math.sin(yaw)
    m = np.eye(4)
    m[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    m[:3, 3] = xyz
    return m


class FakeClock:
    """The receiver's monotonic clock, stepped by hand [s]."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


# --- the transform -------------------------------------------------------------------------


def test_a_world_point_lands_in_a_turned_and_shifted_base_as_the_closed_form_says() -> None:
    base = placement((0.1, -0.2, 0.05), math.pi / 2)  # x_base = y_world, y_base = −x_world
    p = np.array([0.25, 0.07, 0.3])
    off = np.array([0.0, 0.01, 0.1])
    a, b, c = p + off
    expected = [b + 0.2, -(a - 0.1), c - 0.05]  # Rz(−90°) · (p + offset − t), written out
    np.testing.assert_allclose(target_in_base(p, off, base), expected, atol=1e-15)
    # the round trip: a base point sent to the world and back
    q = np.array([0.3, -0.1, 0.2])
    world = base[:3, :3] @ q + base[:3, 3]
    np.testing.assert_allclose(target_in_base(world, (0, 0, 0), base), q, atol=1e-15)


def test_a_frames_world_position_is_its_forward_kinematics_placed() -> None:
    rig = load("arm")
    model = load_behaviour(rig).model
    assert model is not None
    q = model.q_from({"waist": 0.4, "shoulder": -0.3, "elbow": 0.9, "wrist_pitch": -0.2})
    x, y, z = frame_pose(model, forward_kinematics(model, q), "tool")[:3, 3]
    base = placement((0.1, -0.2, 0.05), math.pi / 2)
    expected = [-y + 0.1, x - 0.2, z + 0.05]  # Rz(90°) · p + t, written out
    np.testing.assert_allclose(world_position(model, q, "tool", base), expected, atol=1e-15)
    assert frame_key("arm", "tool") == "motiond/arm/frames/tool"


# --- the example's geometry -----------------------------------------------------------------


def _lamp_ik() -> tuple[RigModel, np.ndarray, LoopState]:
    """The lamp's IK model within its soft limits (as the loop builds it), and its rest pose."""
    rig = load("luxo")
    behaviour = load_behaviour(rig)
    assert behaviour.model is not None
    state = LoopState(rig, np.full(len(rig.actuated()), np.inf))
    model = RigModel(state, behaviour.model)
    rest = model.at(np.array([behaviour.poses["rest"][n] for n in state.names])).copy()
    return model, rest, state


def _arm_reach_tool_positions() -> list[np.ndarray]:
    """The arm's tool [m, arm base] at every tick of its behaviour's ``ready`` then ``reach``
    (ik.track(tool, target)) until the tracker reports reached: the motion the lamp follows."""
    run = start("arm")
    loop = run.loop
    loop.attach_behaviour(load_behaviour(run.rig))
    model = loop.behaviour.model
    assert model is not None
    assert run.send(SendEvent("ready")).accepted
    run.run_for(3.0)
    assert loop.snapshot().esm is not None
    assert run.send(SendEvent("reach")).accepted
    names = loop.state.names
    out = []
    status = ""
    for _ in range(round(4.0 / loop.state.dt)):
        run.step()
        q = model.q_from({n: run.joint_position(n) for n in names})
        out.append(frame_pose(model, forward_kinematics(model, q), "tool")[:3, 3].copy())
        tracking = loop.snapshot().motions[0].tracking
        assert tracking is not None
        status = tracking.status
        if status == "reached":
            break
    assert status == "reached"
    return out


def _arm_clip_tool_positions() -> dict[str, list[np.ndarray]]:
    """The tool [m, arm base] along the arm's other programs (line, circle, pick: 20 samples
    each, from the ready pose) and at its home pose."""
    rig = load("arm")
    behaviour = load_behaviour(rig)
    model = behaviour.model
    assert model is not None
    ready = behaviour.poses["ready"]
    out: dict[str, list[np.ndarray]] = {}
    for name in ("line", "circle", "pick"):
        clip = behaviour.clips[name]
        points = []
        for t in np.linspace(0.0, clip.duration, 20):
            q, _, _ = clip.sample(float(t))
            joints = dict(ready) | dict(zip(clip.joint_names, map(float, q), strict=True))
            qm = model.q_from(joints)
            points.append(frame_pose(model, forward_kinematics(model, qm), "tool")[:3, 3].copy())
        out[name] = points
    qm = model.q_from(behaviour.poses["home"])
    out["home"] = [frame_pose(model, forward_kinematics(model, qm), "tool")[:3, 3].copy()]
    return out


def _lamp_reaches(
    model: RigModel, rest: np.ndarray, state: LoopState, point: np.ndarray
) -> tuple[bool, float]:
    """The daemon's goal check of ik.track(head, point): IK within the soft limits from the
    rest pose and GOAL_RESTARTS more starts; (reached, FK residual [m]) — the residual is
    computed again from the solution by forward kinematics, not taken from the solver."""
    task = FrameTask.position("head", point)
    options = IKOptions(locked=model.virtual, restarts=GOAL_RESTARTS)
    res = solve_ik(model.ik_model, task, q0=rest, options=options)
    head = frame_pose(model.model, forward_kinematics(model.model, res.q), "head")[:3, 3]
    residual = float(np.linalg.norm(head - point))
    inside = all(
        state.limits.lower[i] - 1e-9 <= res.q[model.dof[i]] <= state.limits.upper[i] + 1e-9
        for i in range(len(state.names))
    )
    return bool(res.success) and inside, residual


def test_the_example_places_the_rigs_as_written_out_by_hand() -> None:
    net = read_rig_network(resolve_network("lamp_follows_arm"))
    np.testing.assert_allclose(net.parts["arm"].base.matrix(), np.eye(4), atol=1e-15)
    np.testing.assert_allclose(net.parts["luxo"].base.matrix(), placement(*LAMP_BASE), atol=1e-15)
    (stream,) = net.streams
    assert (stream.sender, stream.frame, stream.receiver, stream.target) == (
        "arm",
        "tool",
        "luxo",
        "arm_tool",
    )
    assert stream.offset == OFFSET


def test_every_tool_position_of_the_arms_reach_is_within_the_lamps_reach() -> None:
    """The example's placements and offset put the lamp's head above the arm's tool over the
    whole reach (every tick of it) and over the arm's programs; the arm's home (its tool high
    and near its own base) is the one pose out of the lamp's reach, and is refused."""
    net = read_rig_network(resolve_network("lamp_follows_arm"))
    (stream,) = net.streams
    arm_base = net.parts[stream.sender].base.matrix()
    lamp_base = net.parts[stream.receiver].base.matrix()
    model, rest, state = _lamp_ik()
    reach = _arm_reach_tool_positions()
    assert len(reach) > 50  # a motion of a few hundred ms, sampled every 5 ms
    others = _arm_clip_tool_positions()
    for what, points in {"reach": reach, **others}.items():
        for p in points:
            world = arm_base[:3, :3] @ p + arm_base[:3, 3]
            target = target_in_base(world, stream.offset, lamp_base)
            ok, residual = _lamp_reaches(model, rest, state, target)
            if what == "home":
                assert not ok, f"the arm's home tool {p} is expected out of the lamp's reach"
                continue
            assert ok, f"{what}: tool {p} → lamp target {target} not reached within limits"
            assert residual < 1e-3, f"{what}: residual {residual * 1e3:.2f} mm at {target}"


# --- the inbox ------------------------------------------------------------------------------


def test_the_inbox_keeps_the_latest_fresh_sample_and_drops_repeats_and_stale_ones() -> None:
    clock = FakeClock()
    inbox = StreamInbox(0.5, clock)
    assert inbox.offer("t", (0.1, 0.0, 0.2), "arm.tool", "run-a", 1, 3.0)
    assert inbox.offer("t", (0.2, 0.0, 0.2), "arm.tool", "run-a", 2, 3.05)
    assert not inbox.offer("t", (0.9, 0.0, 0.2), "arm.tool", "run-a", 2, 3.05)  # repeated
    assert not inbox.offer("t", (0.9, 0.0, 0.2), "arm.tool", "run-a", 1, 3.0)  # older
    assert inbox.dropped == 2
    taken = inbox.take_new()
    assert [(s.position, s.seq) for s in taken] == [((0.2, 0.0, 0.2), 2)]
    assert inbox.take_new() == []  # nothing new
    # a restarted sender (a new run) counts from 1 again
    assert inbox.offer("t", (0.3, 0.0, 0.2), "arm.tool", "run-b", 1, 0.1)
    clock.now += 0.5  # exactly max_age: still used
    assert [s.run for s in inbox.take_new()] == ["run-b"]
    assert inbox.offer("t", (0.4, 0.0, 0.2), "arm.tool", "run-b", 2, 0.2)
    clock.now += 0.5001  # older than max_age when the loop looks: not used
    assert inbox.take_new() == []
    got = inbox.latest("t")
    assert got is not None
    assert got[0].position == (0.4, 0.0, 0.2)
    assert got[1] == pytest.approx(0.5001)
    with pytest.raises(ValueError, match="max_age must be > 0 s"):
        StreamInbox(0.0, clock)


class _Session:
    """Stands in for the Zenoh session in the receiver's checks (no subscriber declared)."""


def test_the_receiver_moves_a_sample_into_its_base_and_drops_malformed_ones() -> None:
    clock = FakeClock()
    inbox = StreamInbox(0.5, clock)

    class Binding:
        sender, frame, receiver, target = "arm", "tool", "lamp", "arm_tool"
        offset = OFFSET
        rate_hz = 20.0

    base = placement(*LAMP_BASE)
    receiver = FrameStreamReceiver(_Session(), [Binding()], inbox, base)
    meta = b'{"rig":"arm","run":"0123456789abcdef"}'
    body = b'{"frame":"tool","position":[0.2,0.063,0.076],"sent":12.5,"seq":7}'
    assert receiver.take(Binding(), body, meta)
    got = inbox.latest("arm_tool")
    assert got is not None
    # Rz(180°)ᵀ · (p + offset − (0.35, 0, 0)) = (0.35 − x, −y, z + 0.10)
    np.testing.assert_allclose(got[0].position, (0.15, -0.063, 0.176), atol=1e-15)
    assert (got[0].source, got[0].run, got[0].seq, got[0].sent) == (
        "arm.tool",
        "0123456789abcdef",
        7,
        12.5,
    )
    bad = [
        (body, b'{"rig":"hand","run":"x"}'),  # another rig's attachment
        (body, None),  # no attachment
        (b'{"frame":"tool","position":[0.2,NaN,0.0],"sent":1,"seq":8}', meta),
        (b'{"frame":"tool","position":[0.2,0.0],"sent":1,"seq":8}', meta),
        (b'{"frame":"tool","position":[0.2,0.0,0.1],"sent":1,"seq":true}', meta),
        (b"not json", meta),
    ]
    for payload, attachment in bad:
        assert not receiver.take(Binding(), payload, attachment), payload
    assert receiver.received == {"arm.tool": 1}
    # with the part's peer monitor: a sample from a sender not Up on its run is dropped
    up = {("arm", "0123456789abcdef")}
    gated = FrameStreamReceiver(
        _Session(), [Binding()], inbox, base, peer_up=lambda peer, run: (peer, run) in up
    )
    later = b'{"frame":"tool","position":[0.2,0.063,0.076],"sent":12.6,"seq":8}'
    assert gated.take(Binding(), later, meta)
    other_run = b'{"rig":"arm","run":"fedcba9876543210"}'
    assert not gated.take(Binding(), later, other_run)  # a run the monitor has not seen Up
    up.clear()  # the arm lost
    assert not gated.take(
        Binding(), b'{"frame":"tool","position":[0.2,0,0],"sent":13,"seq":9}', meta
    )
    assert gated.not_up == 2
    assert gated.received == {"arm.tool": 1}


# --- in the loop ----------------------------------------------------------------------------


class _Lamp:
    """Luxo on ideal buses with its network; its ``desk`` target streamed (as ``arm.tool``)."""

    def __init__(self) -> None:
        self.run: Running = start("luxo")
        loop = self.run.loop
        loop.attach_behaviour(load_behaviour(self.run.rig))
        self.loop = loop
        self.events: list[tuple[str, Mapping[str, Any]]] = []

        def record(tick: int, t: float, kind: str, data: Mapping[str, Any]) -> int:
            self.events.append((kind, dict(data)))
            return len(self.events)

        loop.log_event = record
        self.clock = FakeClock()
        self.inbox = StreamInbox(0.5, self.clock)
        self.streams = StreamedTargets(
            self.inbox, {"desk": "arm.tool"}, loop.state, loop.events, loop.cartesian
        )
        loop.network.streams = self.streams
        self.seq = 0
        self.run.run_for(0.2)

    def sample(self, p: np.ndarray | tuple[float, float, float]) -> None:
        self.seq += 1
        assert self.inbox.offer("desk", p, "arm.tool", "run", self.seq, self.seq * 0.05)

    def send(self, c: Command) -> CommandOutcome:
        f: Future[CommandOutcome] = Future()
        pending = [(c, f)]

        def take() -> list[tuple[Command, Future[CommandOutcome]]]:
            out = list(pending)
            pending.clear()
            return out

        self.loop.take_commands = take
        self.run.step()
        return f.result(timeout=0)

    def target(self) -> np.ndarray:
        """The target the head's tracker reports [m, the lamp's base]."""
        motions = self.loop.snapshot().motions
        assert [m.motion for m in motions] == ["pose:head"]
        tracking = motions[0].tracking
        assert tracking is not None
        return np.array(tracking.target)

    def state(self) -> str:
        esm = self.loop.snapshot().esm
        assert esm is not None
        return esm.states["lamp"]

    def head(self) -> np.ndarray:
        """FK of the servos' true positions (virtual joints at home)."""
        model = self.loop.behaviour.model
        assert model is not None
        q = model.q_from({n: self.run.joint_position(n) for n in self.loop.state.names})
        out: np.ndarray = frame_pose(model, forward_kinematics(model, q), "head")[:3, 3]
        return out

    def stream_events(self) -> list[Mapping[str, Any]]:
        return [d for k, d in self.events if k == "stream"]


def test_ik_track_of_a_streamed_target_refuses_without_a_fresh_sample() -> None:
    lamp = _Lamp()
    out = lamp.send(SendEvent("look"))  # ik.track(head, desk), desk streamed, nothing arrived
    assert not out.accepted
    assert "target 'desk' comes from arm.tool over the network and no sample arrived" in (
        out.reason
    )
    lamp.run.step()
    assert lamp.state() == "Idle"  # the network heard failed(head): Looking -> Idle
    lamp.sample((0.2, 0.0, 0.2))
    lamp.clock.now += 0.6  # older than peer_lost (0.5 s) when the event comes
    out = lamp.send(SendEvent("look"))
    assert not out.accepted
    assert "its last sample arrived 0.60 s ago, older than peer_lost 0.5 s" in out.reason
    lamp.run.step()
    assert lamp.state() == "Idle"
    assert lamp.loop.snapshot().motions == []


def test_a_streamed_target_retargets_its_tracker_only_when_it_moved() -> None:
    lamp = _Lamp()
    p1 = np.array([0.2, 0.02, 0.2])
    lamp.sample(p1)
    assert lamp.send(SendEvent("look")).accepted
    assert lamp.state() == "Looking"
    np.testing.assert_allclose(lamp.target(), p1, atol=1e-12)  # the sample, not targets:'s
    assert lamp.streams.retargets == 0
    # a move of 0.3 mm (under RETARGET_MOVE): no retarget
    small = p1 + np.array([0.3e-3, 0.0, 0.0])
    assert np.linalg.norm(small - p1) < RETARGET_MOVE
    lamp.sample(small)
    lamp.run.step()
    assert lamp.streams.retargets == 0
    np.testing.assert_allclose(lamp.target(), p1, atol=1e-12)
    # three samples before one tick: one retarget, to the latest
    for dz in (0.002, 0.004, 0.006):
        lamp.sample(p1 + np.array([0.0, 0.0, dz]))
    lamp.run.step()
    assert lamp.streams.retargets == 1
    p2 = p1 + np.array([0.0, 0.0, 0.006])
    np.testing.assert_allclose(lamp.target(), p2, atol=1e-12)
    # a sample that waited longer than peer_lost before the loop looked is not used
    lamp.sample(p2 + np.array([0.0, 0.01, 0.0]))
    lamp.clock.now += 0.51
    lamp.run.step()
    assert lamp.streams.retargets == 1
    np.testing.assert_allclose(lamp.target(), p2, atol=1e-12)
    # and the head gets to the latest target it took
    lamp.run.run_for(1.5)
    np.testing.assert_allclose(lamp.head(), p2, atol=1.5e-3)
    assert lamp.stream_events() == []


def test_a_streamed_target_out_of_reach_is_refused_once_and_the_tracker_holds() -> None:
    lamp = _Lamp()
    p1 = np.array([0.2, 0.02, 0.2])
    lamp.sample(p1)
    assert lamp.send(SendEvent("look")).accepted
    lamp.run.run_for(1.0)
    far = np.array([0.5, 0.0, 0.2])  # 0.48 m from the shoulder: the lamp's links are 0.30 m
    for k in range(5):  # five samples out of reach, one tick each
        lamp.sample(far + np.array([0.0, 0.001 * k, 0.0]))
        lamp.run.step()
    refused = lamp.stream_events()
    assert len(refused) == 1  # logged once, not per sample
    assert refused[0]["status"] == "refused"
    assert refused[0]["frame"] == "head"
    assert refused[0]["source"] == "arm.tool"
    assert "no IK solution for head at [0.5000, 0.0000, 0.2000] m" in refused[0]["reason"]
    assert "the tracker keeps its last reachable target" in refused[0]["reason"]
    np.testing.assert_allclose(lamp.target(), p1, atol=1e-12)
    assert lamp.state() == "Looking"  # no failed(head): the network keeps tracking
    solves = lamp.streams.solves
    for _ in range(3):  # the sender holds still out of reach: its samples are not solved again
        lamp.sample(far + np.array([0.0, 0.004, 0.0003]))
        lamp.run.step()
    assert lamp.streams.solves == solves
    assert len(lamp.stream_events()) == 1
    np.testing.assert_allclose(lamp.head(), p1, atol=1.5e-3)
    # back within reach: followed again, and said once
    p3 = p1 + np.array([-0.01, 0.01, -0.01])
    lamp.sample(p3)
    lamp.run.step()
    np.testing.assert_allclose(lamp.target(), p3, atol=1e-12)
    assert [e["status"] for e in lamp.stream_events()] == ["refused", "following"]
    lamp.run.run_for(1.0)
    np.testing.assert_allclose(lamp.head(), p3, atol=1.5e-3)


def test_a_stopped_tracker_is_no_longer_retargeted() -> None:
    lamp = _Lamp()
    p1 = np.array([0.2, 0.02, 0.2])
    lamp.sample(p1)
    assert lamp.send(SendEvent("look")).accepted
    assert lamp.send(SendEvent("stop")).accepted  # ik.stop(head)
    lamp.sample(p1 + np.array([0.0, 0.0, 0.01]))
    lamp.run.step()
    assert lamp.streams.retargets == 0
    assert [m.motion for m in lamp.loop.snapshot().motions] == []


# --- over Zenoh -----------------------------------------------------------------------------


@dataclass(frozen=True)
class _Binding:
    """A ``streams:`` entry (as the network file gives it)."""

    sender: str = "arm"
    frame: str = "tool"
    receiver: str = "lamp"
    target: str = "arm_tool"
    offset: tuple[float, float, float] = OFFSET
    rate_hz: float = 20.0


def _fifo_allowed() -> bool:
    """Whether this process may use SCHED_FIFO at all (a container may refuse it)."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except OSError:
        return False
    finally:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    return True


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def test_a_frame_crosses_two_zenoh_sessions_into_the_receivers_base_with_its_mac() -> None:
    """The arm's loop (ideal buses, virtual time) publishes snapshots into a real LoopService;
    its tool streams over a real Zenoh session to a second one on 127.0.0.1, where the sample
    lands in the lamp's base: the arm's FK at the servos' true positions, turned by 180° and
    shifted (written out by hand). A receiver with another key drops every sample."""
    pytest.importorskip("zenoh", reason="the Zenoh extra is not installed")
    from motiond.daemon.zenoh_server import open_session

    run = start("arm")
    loop = run.loop
    behaviour = load_behaviour(run.rig)
    loop.attach_behaviour(behaviour)
    model = behaviour.model
    assert model is not None
    service = LoopService(rig_info(run.rig, behaviour), lambda fmt: "")
    loop.publish = service.publish
    port = _free_port()
    a = open_session("peer", (f"tcp/127.0.0.1:{port}",))
    b = open_session("peer", (f"tcp/127.0.0.1:{_free_port()}",), (f"tcp/127.0.0.1:{port}",))
    binding = _Binding()
    lamp_base = placement(*LAMP_BASE)
    arm = FrameStreams([binding], "arm", np.eye(4), model, {}, a, "run-arm", service, 0.5, b"k")
    lamp = FrameStreams([binding], "lamp", lamp_base, None, {}, b, "run-lamp", service, 0.5, b"k")
    wrong = FrameStreamReceiver(b, [binding], StreamInbox(0.5), lamp_base, key=b"another key")
    try:
        lamp.start()
        wrong.start()
        arm.start()
        assert lamp.receiver is not None
        deadline = time.monotonic() + 30.0
        while lamp.receiver.received["arm.tool"] < 5:  # the loop runs; samples come at 20 Hz
            assert time.monotonic() < deadline, f"no samples: {arm.sender and arm.sender.published}"
            run.step()
            time.sleep(0.001)  # the loop's tick, in wall time for the sender's thread
        got = lamp.inbox.latest("arm_tool")
        assert got is not None
        sample = got[0]
        assert (sample.source, sample.run) == ("arm.tool", "run-arm")
        assert sample.seq >= 5
        q = model.q_from({n: run.joint_position(n) for n in loop.state.names})
        x, y, z = frame_pose(model, forward_kinematics(model, q), "tool")[:3, 3]
        # Rz(180°)ᵀ · ((x, y, z) + (0, 0, 0.10) − (0.35, 0, 0)): the servos hold still
        np.testing.assert_allclose(sample.position, (0.35 - x, -y, z + 0.10), atol=1e-3)
        assert wrong.received == {"arm.tool": 0}
        assert wrong.inbox.latest("arm_tool") is None
        # the daemon gives the sender's thread SCHED_FIFO one below the loop's
        assert arm.sender is not None
        thread = arm.sender._thread
        assert thread is not None
        assert thread.native_id is not None
        assert os.sched_getscheduler(thread.native_id) == os.SCHED_OTHER
        if _fifo_allowed():
            arm.realtime(1)
            deadline = time.monotonic() + 30.0
            while os.sched_getscheduler(thread.native_id) != os.SCHED_FIFO:
                assert time.monotonic() < deadline, "the sender's thread did not take SCHED_FIFO"
                run.step()  # its wake-up: the loop's publish hand-off
                time.sleep(0.001)
            assert os.sched_getparam(thread.native_id).sched_priority == 1
    finally:
        arm.stop()
        lamp.stop()
        wrong.stop()
        a.close()
        b.close()


def test_ik_track_of_a_streamed_point_found_out_of_reach_is_not_searched_again() -> None:
    """A behaviour that retries ik.track on an out-of-reach stream (the lamp on each renewed
    start) does not run the goal search with restarts in every retry's tick while the point
    stays the same; a point that moved is searched again."""
    lamp = _Lamp()
    far = np.array([0.5, 0.0, 0.2])
    lamp.sample(far)
    first = lamp.send(SendEvent("look"))
    assert not first.accepted
    assert "no IK solution for head at [0.5000, 0.0000, 0.2000] m" in first.reason
    assert "not searched again" not in first.reason
    lamp.run.step()
    assert lamp.state() == "Idle"
    lamp.sample(far + np.array([0.0, 0.0003, 0.0]))  # 0.3 mm: the same point
    again = lamp.send(SendEvent("look"))
    assert not again.accepted
    assert "(the same point, within 0.5 mm, was searched at t = " in again.reason
    assert "not searched again)" in again.reason
    lamp.run.step()
    lamp.sample(far + np.array([0.0, 0.002, 0.0]))  # 2 mm away: searched
    moved = lamp.send(SendEvent("look"))
    assert not moved.accepted
    assert "no IK solution for head at [0.5000, 0.0020, 0.2000] m" in moved.reason
    assert "not searched again" not in moved.reason
    lamp.run.step()
    reachable = (0.2, 0.02, 0.2)
    lamp.sample(reachable)
    assert lamp.send(SendEvent("look")).accepted
    np.testing.assert_allclose(lamp.target(), reachable, atol=1e-12)
