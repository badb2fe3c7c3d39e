"""Frame streams between rigs: one rig's frame position as another rig's Cartesian target.

A network file's ``streams:`` entry ``arm.tool -> lamp.arm_tool`` (offset [m] in the network's
world frame, rate [Hz]; docs/networks.md "Streams") runs as two halves on the two daemons'
Zenoh sessions:

- **sender** (:class:`FrameStreamSender`, on the arm): at the stream's rate, from a thread of
  its own woken by the loop's publish hand-off (never in the tick), the frame's position in the
  world frame — forward kinematics of the *measured* joints of the last published snapshot, the
  rig's base placement applied — is published on ``motiond/<rig>/frames/<frame>`` as
  ``{"frame", "position", "sent", "seq"}`` (``sent``: the sender's loop time [s]; ``seq`` counts
  the frame's samples of this run) with the attachment ``{"rig", "run"}``;
- **receiver** (:class:`FrameStreamReceiver`, on the lamp): each sample is moved into the
  receiver's base frame, ``target = base⁻¹ · (position + offset)``, stamped with its local
  arrival time and kept in a :class:`StreamInbox` (the latest per target; a repeated or older
  ``seq`` of the same run is dropped); the loop reads it through :class:`StreamedTargets`.

In the loop a streamed target replaces the ``targets:`` entry of the same name — while it is
fresh: a sample older than ``peer_lost`` (its local arrival age; clocks of two machines are never
compared) is not used, and ``ik.track`` of a target with no fresh sample is refused (the network
hears ``failed(<frame>)``).  A tracker started by ``ik.track(frame, target)`` on a streamed target
is retargeted at most once per tick, only when the target moved more than
:data:`RETARGET_MOVE` since its last retarget.  The retarget's IK is warm-started at the
tracker's last goal solution with :data:`STREAM_IK_ITERATIONS` iterations
(:meth:`CartesianTargets.retarget_tracker`): a sample it cannot reach is refused and the tracker
keeps its last reachable target (logged once, not per sample).  The full goal search with
restarts (``ik.track``'s first goal check) is not repeated per sample: it costs 10–14 ms on
a loaded host, more than a 200 Hz tick.
"""

from __future__ import annotations

import contextlib
import hmac
import json
import logging
import math
import os
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import numpy.typing as npt

from motiond.controllers.local import KinematicModel, forward_kinematics, frame_pose
from motiond.daemon.loop_cartesian import STREAM_IK_ITERATIONS, CartesianTargets
from motiond.daemon.loop_events import LoopEvents
from motiond.daemon.loop_state import LoopState
from motiond.daemon.peer_monitor import PeerState
from motiond.daemon.service import CommandOutcome, Pose, RigService
from motiond.daemon.zenoh_config import rig_key
from motiond.daemon.zenoh_links import NetworkLinks, mac_of

if TYPE_CHECKING:
    from motiond.daemon.network_model import RigNetwork
    from motiond.daemon.rig_config import RigConfig

__all__ = [
    "DEFAULT_RATE",
    "RETARGET_MOVE",
    "STREAM_IK_ITERATIONS",
    "FrameStreamReceiver",
    "FrameStreamSender",
    "FrameStreams",
    "StreamBinding",
    "StreamInbox",
    "StreamSample",
    "StreamedTargets",
    "frame_key",
    "open_frame_streams",
    "peer_gate",
    "target_in_base",
    "world_position",
]

_log = logging.getLogger(__name__)

Array = npt.NDArray[np.float64]

DEFAULT_RATE = 20.0
"""A stream's rate when the network file gives none [Hz]."""

RETARGET_MOVE = 0.5e-3
"""A streamed target retargets its tracker only when it moved more than this [m]."""


class StreamBinding(Protocol):
    """One ``streams:`` entry of a network file (``motiond.daemon.network_file.Stream``)."""

    @property
    def sender(self) -> str: ...
    @property
    def frame(self) -> str: ...
    @property
    def receiver(self) -> str: ...
    @property
    def target(self) -> str: ...
    @property
    def offset(self) -> tuple[float, float, float]: ...
    @property
    def rate_hz(self) -> float: ...


def frame_key(rig: str, frame: str) -> str:
    """The key a frame's samples are published on: ``motiond/<rig>/frames/<frame>``."""
    return rig_key(rig, "frames", frame)


def world_position(
    model: KinematicModel, q: npt.ArrayLike, frame: str, world_from_base: Array
) -> Array:
    """The origin of ``frame`` in the world frame [m]: forward kinematics at ``q`` (the whole
    model's configuration [rad or m per DOF]), then the base placement (4×4, world ← base)."""
    p = frame_pose(model, forward_kinematics(model, q), frame)[:3, 3]
    out: Array = world_from_base[:3, :3] @ p + world_from_base[:3, 3]
    return out


def target_in_base(position: npt.ArrayLike, offset: npt.ArrayLike, world_from_base: Array) -> Array:
    """A world point plus ``offset`` (both [m], world frame) in the receiver's base frame:
    ``base⁻¹ · (position + offset)`` (a rigid placement: ``Rᵀ · (p + offset − t)``)."""
    p = np.asarray(position, dtype=np.float64) + np.asarray(offset, dtype=np.float64)
    out: Array = world_from_base[:3, :3].T @ (p - world_from_base[:3, 3])
    return out


@dataclass(frozen=True)
class StreamSample:
    """One received sample, in the receiver's base frame.

    Attributes:
        target: the receiver's target it sets.
        position: the target point in the receiver's base frame [m] (offset applied).
        source: ``<sender>.<frame>``.
        run: the sender's run id.
        seq: the sender's sample count of this run.
        sent: the sender's loop time when it measured the frame [s] (its clock: shown, never
            compared with ours).
        arrived: when it arrived, on the receiver's monotonic clock [s].
    """

    target: str
    position: tuple[float, float, float]
    source: str
    run: str
    seq: int
    sent: float
    arrived: float


class StreamInbox:
    """The latest sample of each streamed target, handed from Zenoh's thread to the loop's.

    Each call holds a lock for a few dictionary operations: the loop never waits on the
    network.

    Args:
        max_age: a sample older than this (local arrival age) is not used [s]
            (the network's ``peer_lost``).
        clock: the receiver's monotonic clock [s].
    """

    def __init__(self, max_age: float, clock: Callable[[], float] = time.monotonic) -> None:
        if not max_age > 0:
            raise ValueError(f"max_age must be > 0 s (got {max_age})")
        self.max_age = max_age
        self.clock = clock
        self._lock = threading.Lock()
        self._latest: dict[str, StreamSample] = {}
        self._new: set[str] = set()
        self._last_seq: dict[tuple[str, str], int] = {}
        self.dropped = 0
        """Samples dropped as repeated or out of order (a seq already passed in its run)."""

    def offer(
        self,
        target: str,
        position: npt.ArrayLike,
        source: str,
        run: str,
        seq: int,
        sent: float,
    ) -> bool:
        """Keep a sample as ``target``'s latest; False (dropped) when its ``seq`` is not newer
        than the last one of the same ``run`` (a new run starts again)."""
        p = np.asarray(position, dtype=np.float64)
        point = (float(p[0]), float(p[1]), float(p[2]))
        with self._lock:
            key = (source, run)
            last = self._last_seq.get(key)
            if last is not None and seq <= last:
                self.dropped += 1
                return False
            self._last_seq[key] = seq
            self._latest[target] = StreamSample(target, point, source, run, seq, sent, self.clock())
            self._new.add(target)
        return True

    def latest(self, target: str) -> tuple[StreamSample, float] | None:
        """``target``'s latest sample and its age [s] (None: none arrived yet)."""
        with self._lock:
            sample = self._latest.get(target)
        if sample is None:
            return None
        return sample, self.clock() - sample.arrived

    def take_new(self) -> list[StreamSample]:
        """The samples that arrived since the last call and are still fresh (the latest per
        target; an older one was replaced)."""
        with self._lock:
            if not self._new:
                return []
            names, self._new = self._new, set()
            samples = [self._latest[n] for n in sorted(names)]
        now = self.clock()
        return [s for s in samples if now - s.arrived <= self.max_age]


class StreamedTargets:
    """The loop's side of the streams: a streamed target's value, and the trackers on it.

    :class:`~motiond.daemon.loop_behaviour.BehaviourStage` asks :meth:`point` for a target
    before ``targets:`` (``ik.track``, ``plan.path``), runs ``ik.track`` through :meth:`track`,
    and calls :meth:`step` once per tick before the network's step.

    Args:
        inbox: the received samples.
        sources: streamed target → ``<sender>.<frame>`` (named in refusals and log entries).
        state, events, cartesian: the loop's state, its event log, its Cartesian targets.
    """

    def __init__(
        self,
        inbox: StreamInbox,
        sources: Mapping[str, str],
        state: LoopState,
        events: LoopEvents,
        cartesian: CartesianTargets,
    ) -> None:
        self.inbox = inbox
        self.sources = dict(sources)
        self.state = state
        self.events = events
        self.cartesian = cartesian
        self._tracked: dict[str, tuple[str, int]] = {}
        """frame → (streamed target, the motion id of its tracker)."""
        self._aimed: dict[str, Array] = {}
        """frame → the point its tracker was last retargeted to (receiver base frame) [m]."""
        self._refused: set[str] = set()
        """Frames whose latest sample was refused (logged once until one is taken again)."""
        self._refused_at: dict[str, Array] = {}
        """frame → the sample last refused for its tracker [m] (one within
        :data:`RETARGET_MOVE` of it is not solved again)."""
        self._unreachable: dict[str, tuple[Array, str, float]] = {}
        """Streamed target → the last point ``ik.track``'s goal search refused, its reason and
        when [s]."""
        self.retargets = 0
        """Trackers retargeted by a sample so far."""
        self.solves = 0
        """Retarget IK solves run so far (taken or refused)."""

    def point(self, target: str) -> tuple[float, float, float] | str | None:
        """The streamed target's fresh value [m, base frame]; a refusal (str) when it has no
        fresh sample; None when ``target`` is not streamed (``targets:`` holds it)."""
        source = self.sources.get(target)
        if source is None:
            return None
        got = self.inbox.latest(target)
        if got is None:
            return (
                f"target {target!r} comes from {source} over the network and no sample "
                "arrived yet; is that rig running and publishing it?"
            )
        sample, age = got
        if age > self.inbox.max_age:
            return (
                f"target {target!r} comes from {source}: its last sample arrived "
                f"{age:.2f} s ago, older than peer_lost {self.inbox.max_age:g} s "
                "(a stale target is never used)"
            )
        return sample.position

    def track(
        self, frame: str, target: str, point: tuple[float, float, float], t: float
    ) -> CommandOutcome:
        """``ik.track(frame, target)`` at ``point`` [m] (the target's value now): start or
        retarget the tracker (:meth:`CartesianTargets.pose`) and, when ``target`` is streamed,
        follow its samples with it.  A streamed point the goal search found out of reach is
        not searched again while the samples stay within :data:`RETARGET_MOVE` of it (a
        behaviour that retries ``ik.track`` would run the 10-14 ms search in every retry's
        tick)."""
        p = np.array(point)
        known = self._unreachable.get(target) if target in self.sources else None
        if known is not None and float(np.linalg.norm(p - known[0])) <= RETARGET_MOVE:
            return CommandOutcome(
                False,
                f"{known[1]} (the same point, within {RETARGET_MOVE * 1000:g} mm, was searched "
                f"at t = {known[2]:.2f} s: not searched again)",
                self.state.tick_count,
            )
        outcome = self.cartesian.pose(Pose(frame, point), t, origin="ik")
        if not outcome.accepted:
            if target in self.sources and outcome.data.get("unreachable"):
                self._unreachable[target] = (p, outcome.reason, t)
            return outcome
        if target in self.sources:
            self._unreachable.pop(target, None)
            self._tracked[frame] = (target, int(outcome.data["motion_id"]))
            self._aimed[frame] = p
            self._refused.discard(frame)
        else:  # a target of targets: — the stream no longer steers this tracker
            self._forget(frame)
        return outcome

    def _forget(self, frame: str) -> None:
        self._tracked.pop(frame, None)
        self._aimed.pop(frame, None)
        self._refused_at.pop(frame, None)
        self._refused.discard(frame)

    def step(self, t: float) -> None:
        """Retarget each tracker on a streamed target that moved more than
        :data:`RETARGET_MOVE` (at most once per tick: the latest fresh sample)."""
        samples = self.inbox.take_new()
        if not samples or not self._tracked:
            return
        latest = {s.target: s for s in samples}
        for frame, (target, motion_id) in list(self._tracked.items()):
            sample = latest.get(target)
            if sample is None:
                continue
            active = next((a for a in self.state.active if a.id == motion_id), None)
            if active is None or active.tracker is None or active.origin != "ik":
                self._forget(frame)  # ended, stopped, or a client took it over (motionctl pose)
                continue
            point = np.array(sample.position)
            aimed = self._aimed.get(frame)
            if aimed is not None and float(np.linalg.norm(point - aimed)) <= RETARGET_MOVE:
                continue
            refused = self._refused_at.get(frame)
            if refused is not None and float(np.linalg.norm(point - refused)) <= RETARGET_MOVE:
                continue  # the point just refused, again (a still sender): not solved again
            outcome = self.cartesian.retarget_tracker(frame, sample.position)
            self.solves += 1
            self._refused_at.pop(frame, None)
            if outcome.accepted:
                self._aimed[frame] = point
                self.retargets += 1
                if frame in self._refused:
                    self._refused.discard(frame)
                    self.events.event(
                        t,
                        "stream",
                        {
                            "frame": frame,
                            "target": target,
                            "source": sample.source,
                            "status": "following",
                            "position": list(sample.position),
                        },
                    )
                continue
            self._refused_at[frame] = point
            if frame not in self._refused:  # once, not per sample
                self._refused.add(frame)
                self.events.event(
                    t,
                    "stream",
                    {
                        "frame": frame,
                        "target": target,
                        "source": sample.source,
                        "status": "refused",
                        "position": list(sample.position),
                        "reason": outcome.reason + "; the tracker keeps its last reachable target",
                    },
                )


class FrameStreamSender:
    """Publishes this rig's streamed frames at their rates, from the loop's snapshots.

    Args:
        session: an open ``zenoh.Session``.
        service: the loop's seam (snapshots and the publish hand-off).
        rig: this rig's name.
        run: this daemon run's id (the samples' attachment).
        rates: frame → its rate [Hz] (the fastest of the streams that name it).
        model: the rig's kinematic model.
        home: the model's joints that no servo drives → their position [rad or m].
        world_from_base: the rig's base placement (4×4, world ← base).
        key: the network key: each sample's attachment carries its HMAC-SHA256
            (:func:`~motiond.daemon.zenoh_links.mac_of`; None: no MAC, loopback only).
    """

    def __init__(
        self,
        session: Any,
        service: RigService,
        rig: str,
        run: str,
        rates: Mapping[str, float],
        model: KinematicModel,
        home: Mapping[str, float],
        world_from_base: Array,
        key: bytes | None = None,
    ) -> None:
        for frame, rate in rates.items():
            model.frame_index(frame)  # an unknown frame: ModelError naming the frames
            if not (math.isfinite(rate) and rate > 0):
                raise ValueError(f"stream of {rig}.{frame}: rate must be > 0 Hz (got {rate})")
        self.session = session
        self.service = service
        self.rig = rig
        self.rates = dict(rates)
        self.model = model
        self.world_from_base = np.asarray(world_from_base, dtype=np.float64)
        self._q = model.q_from(home)
        self.run = run
        self.key = key
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._remove: Callable[[], None] | None = None
        self._publishers: dict[str, Any] = {}
        self.published: dict[str, int] = dict.fromkeys(rates, 0)
        """Samples sent so far, by frame (the last one's seq)."""
        self._priority = 0
        self._priority_set = 0

    def realtime(self, priority: int) -> None:
        """Run the sender's thread at SCHED_FIFO ``priority`` from its next wake-up (the daemon
        gives it one below the loop's: on a loaded host a normal thread wakes up to 0.5 s late,
        and a sample older than ``peer_lost`` is of no use to the receiver). A refusal is logged
        and the thread keeps its scheduling."""
        self._priority = priority
        self._wake.set()

    def start(self) -> None:
        """Declare a publisher per frame and start the thread."""
        import zenoh

        for frame in self.rates:
            self._publishers[frame] = self.session.declare_publisher(
                frame_key(self.rig, frame),
                encoding="application/json",
                congestion_control=zenoh.CongestionControl.DROP,  # the next sample replaces it
            )
        self._remove = self.service.add_publish_listener(self._wake.set)  # type: ignore[attr-defined]
        self._thread = threading.Thread(target=self._run, name="motiond-frames", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop publishing."""
        if self._remove is not None:
            self._remove()
            self._remove = None
        self._stopping.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        for publisher in self._publishers.values():
            with contextlib.suppress(Exception):
                publisher.undeclare()
        self._publishers = {}

    def _run(self) -> None:
        try:
            self._loop()
        except Exception:  # a closed session at shutdown, or a bug: never silently
            if not self._stopping.is_set():
                _log.exception("frame streams: the sender stopped")

    def _loop(self) -> None:
        due = dict.fromkeys(self.rates, -math.inf)
        last_tick = -1
        slowest = 2.0 / min(self.rates.values())
        while not self._stopping.is_set():
            self._wake.wait(slowest)
            self._wake.clear()
            if self._stopping.is_set():
                return
            if self._priority != self._priority_set:
                self._raise_priority(self._priority)
            snapshot = self.service.snapshot()
            if snapshot.tick < 0 or snapshot.tick == last_tick:
                continue
            last_tick = snapshot.tick
            ready = [f for f, d in due.items() if snapshot.time >= d]
            if not ready or not self._measured(snapshot.joints):
                continue
            for frame in ready:
                period = 1.0 / self.rates[frame]
                # the next due time keeps the mean rate, a late snapshot does not drift it
                due[frame] = max(due[frame] + period, snapshot.time + 0.5 * period)
                self.publish(frame, snapshot.time)

    def _raise_priority(self, priority: int) -> None:
        """This thread to SCHED_FIFO ``priority`` (Linux: pid 0 is the calling thread)."""
        self._priority_set = priority
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (OSError, AttributeError) as exc:
            _log.warning(
                "frame streams: the sender's thread keeps normal scheduling (SCHED_FIFO %d "
                "refused: %s); on a loaded host samples may go out late",
                priority,
                exc,
            )

    def _measured(self, joints: Mapping[str, Any]) -> bool:
        """Take the snapshot's measured joint positions into the configuration; False when a
        joint of the model has not been read yet (nothing is published from a guess)."""
        for name, state in joints.items():
            if name in self.model.dof_names:
                if state.age is None or not math.isfinite(state.position):
                    return False
                self._q[self.model.dof_index(name)] = state.position
        return True

    def publish(self, frame: str, sent: float) -> None:
        """Publish ``frame``'s world position at the configuration last taken in."""
        p = world_position(self.model, self._q, frame, self.world_from_base)
        self.published[frame] += 1
        body = {
            "frame": frame,
            "position": [float(x) for x in p],
            "sent": sent,
            "seq": self.published[frame],
        }
        payload = json.dumps(body, allow_nan=False, separators=(",", ":")).encode()
        meta: dict[str, str] = {"rig": self.rig, "run": self.run}
        if self.key is not None:
            key_expr = frame_key(self.rig, frame)
            meta["mac"] = mac_of(self.key, key_expr, payload, self.run, self.published[frame])
        attachment = json.dumps(meta, separators=(",", ":")).encode()
        self._publishers[frame].put(payload, attachment=attachment)


class FrameStreamReceiver:
    """Subscribes to the frames streamed to this rig and fills its :class:`StreamInbox`.

    Args:
        session: an open ``zenoh.Session``.
        streams: the network's streams to this rig.
        inbox: where the samples go.
        world_from_base: this rig's base placement (4×4, world ← base).
        key: the network key: a sample without its valid HMAC is dropped (None: no MAC is
            checked, loopback only).
        peer_up: ``(sender, run)`` → whether that peer is Up on that run for this part (its
            heartbeats): a sample from a peer not Up is dropped, as link messages are (None:
            every sender counts as Up).
    """

    def __init__(
        self,
        session: Any,
        streams: Sequence[StreamBinding],
        inbox: StreamInbox,
        world_from_base: Array,
        key: bytes | None = None,
        peer_up: Callable[[str, str], bool] | None = None,
    ) -> None:
        self.session = session
        self.key = key
        self.peer_up = peer_up
        self.not_up = 0
        """Samples dropped because their sender was not Up on their run."""
        self.streams = tuple(streams)
        self.inbox = inbox
        self.world_from_base = np.asarray(world_from_base, dtype=np.float64)
        self._subscribers: list[Any] = []
        self._complained: set[str] = set()
        self.received = dict.fromkeys((f"{s.sender}.{s.frame}" for s in self.streams), 0)
        """Samples taken so far, by ``<sender>.<frame>``."""

    def start(self) -> None:
        """Declare one subscriber per stream."""
        for stream in self.streams:
            self._subscribers.append(
                self.session.declare_subscriber(
                    frame_key(stream.sender, stream.frame), self._callback(stream)
                )
            )

    def stop(self) -> None:
        """Undeclare the subscribers."""
        for subscriber in self._subscribers:
            with contextlib.suppress(Exception):
                subscriber.undeclare()
        self._subscribers = []

    def _callback(self, stream: StreamBinding) -> Callable[[Any], None]:
        def on_sample(sample: Any) -> None:
            attachment = sample.attachment
            self.take(
                stream,
                bytes(sample.payload.to_bytes()),
                None if attachment is None else bytes(attachment.to_bytes()),
            )

        return on_sample

    def take(self, stream: StreamBinding, payload: bytes, attachment: bytes | None) -> bool:
        """Check one sample of ``stream`` and offer it to the inbox; False: dropped (a bad
        sample is logged once per stream)."""
        source = f"{stream.sender}.{stream.frame}"
        try:
            meta = json.loads(attachment or b"null")
            body = json.loads(payload)
            if not isinstance(meta, dict) or meta.get("rig") != stream.sender:
                raise ValueError(f"its attachment names rig {meta!r}, not {stream.sender!r}")
            run = meta.get("run")
            position = body["position"]
            seq, sent = body["seq"], body["sent"]
            if (
                not isinstance(run, str)
                or not isinstance(seq, int)
                or isinstance(seq, bool)
                or not isinstance(sent, int | float)
                or not isinstance(position, list)
                or len(position) != 3
                or not all(isinstance(x, int | float) and math.isfinite(x) for x in position)
            ):
                raise ValueError("it is not {frame, position: [x, y, z], sent, seq} with a run")
            if self.key is not None:
                mac = meta.get("mac")
                good = mac_of(self.key, frame_key(stream.sender, stream.frame), payload, run, seq)
                if not isinstance(mac, str) or not hmac.compare_digest(mac, good):
                    what = "no MAC" if mac is None else "a bad MAC"
                    raise ValueError(
                        f"it carries {what}: give every part the same network key (the "
                        "network's key_env variable)"
                    )
        except (ValueError, KeyError, TypeError) as exc:
            if source not in self._complained:
                self._complained.add(source)
                _log.warning(
                    "frame stream %s: a sample was dropped (%s); later bad samples of this "
                    "stream are dropped silently",
                    source,
                    exc,
                )
            return False
        if self.peer_up is not None and not self.peer_up(stream.sender, run):
            self.not_up += 1  # not logged: the peer's state is (joined, lost, mismatch)
            return False
        point = target_in_base(position, stream.offset, self.world_from_base)
        taken = self.inbox.offer(stream.target, point, source, run, seq, float(sent))
        if taken:
            self.received[source] += 1
        return taken


class FrameStreams:
    """One rig's part of a network's ``streams:``: the sender of its frames, the receiver of
    its streamed targets, on the daemon's Zenoh session.

    Built and started before the loop takes its real-time priority (the sender's thread keeps
    normal scheduling); :meth:`attach` hands the received targets to the loop just before its
    first tick.

    Args:
        streams: every stream of the network.
        rig: this rig's name.
        base: this rig's base placement (4×4, world ← base).
        model: this rig's kinematic model (None: it has none; it can send no frame).
        home: the model's joints that no servo drives → their position [rad or m].
        session: the daemon's open Zenoh session.
        run: the daemon run's id.
        service: the loop's seam (snapshots, the publish hand-off).
        max_age: the network's ``peer_lost`` [s]: an older sample is not used.
        key: the network key (None: no MAC; loopback only).
        clock: the receiver's monotonic clock [s].
        peer_up: ``(sender, run)`` → whether that peer is Up on that run (None: always).

    Raises:
        ValueError: this rig sends a frame but has no kinematic model (or not that frame).
    """

    def __init__(
        self,
        streams: Sequence[StreamBinding],
        rig: str,
        base: Array,
        model: KinematicModel | None,
        home: Mapping[str, float],
        session: Any,
        run: str,
        service: RigService,
        max_age: float,
        key: bytes | None = None,
        clock: Callable[[], float] = time.monotonic,
        peer_up: Callable[[str, str], bool] | None = None,
    ) -> None:
        self.rig = rig
        outgoing = [s for s in streams if s.sender == rig]
        incoming = [s for s in streams if s.receiver == rig]
        rates: dict[str, float] = {}
        for s in outgoing:
            rates[s.frame] = max(rates.get(s.frame, 0.0), s.rate_hz)
        self.sender: FrameStreamSender | None = None
        if rates:
            if model is None:
                raise ValueError(
                    f"rig {rig} streams {', '.join(sorted(rates))} but has no kinematics: "
                    "section to compute a frame from"
                )
            self.sender = FrameStreamSender(
                session, service, rig, run, rates, model, home, base, key
            )
        self.inbox = StreamInbox(max_age, clock)
        self.receiver: FrameStreamReceiver | None = None
        if incoming:
            self.receiver = FrameStreamReceiver(session, incoming, self.inbox, base, key, peer_up)
        self.sources = {s.target: f"{s.sender}.{s.frame}" for s in incoming}
        self.outgoing = tuple(outgoing)
        self.targets: StreamedTargets | None = None
        """The loop's side, once :meth:`attach` ran."""

    def start(self) -> None:
        """Subscribe to the streams to this rig and start sending its frames."""
        if self.receiver is not None:
            self.receiver.start()
        if self.sender is not None:
            self.sender.start()

    def realtime(self, priority: int) -> None:
        """Run the sender's thread at SCHED_FIFO ``priority`` (one below the loop's)."""
        if self.sender is not None:
            self.sender.realtime(priority)

    def attach(self, loop: Any) -> None:
        """Hand the streamed targets to ``loop`` (a ``ControlLoop``; its thread, before the
        first tick)."""
        if not self.sources:
            return
        self.targets = StreamedTargets(
            self.inbox, self.sources, loop.state, loop.events, loop.cartesian
        )
        loop.network.streams = self.targets

    def stop(self) -> None:
        """Stop sending and receiving."""
        if self.sender is not None:
            self.sender.stop()
        if self.receiver is not None:
            self.receiver.stop()

    def startup_line(self) -> str | None:
        """What start-up prints about the streams (None: this rig has none)."""
        out = [f"{s.frame}→{s.receiver}.{s.target} at {s.rate_hz:g} Hz" for s in self.outgoing]
        into = [f"{src}→{target}" for target, src in self.sources.items()]
        if not out and not into:
            return None
        parts = ([f"sends {', '.join(out)}"] if out else []) + (
            [f"follows {', '.join(into)} (samples older than {self.inbox.max_age:g} s unused)"]
            if into
            else []
        )
        return f"motiond: frame streams: {'; '.join(parts)}"


def open_frame_streams(
    net: RigNetwork,
    rig: RigConfig,
    session: Any,
    run: str,
    service: RigService,
    key: bytes | None,
    links: NetworkLinks | None = None,
) -> FrameStreams | None:
    """This rig's streams of ``net`` started on the daemon's Zenoh session (None: it sends and
    receives none); with the part's ``links``, a sample is taken only from a sender Up on that
    run. Call it before the loop takes its real-time priority.

    Raises:
        ValueError: the rig streams a frame but has no kinematic model.
    """
    mine = [s for s in net.streams if rig.name in (s.sender, s.receiver)]
    if not mine:
        return None
    part = net.parts[rig.name]
    behaviour = part.behaviour
    model = behaviour.model if behaviour is not None else None
    home = {j.name: j.home for j in rig.joints.values() if j.servo is None}
    frames = FrameStreams(
        mine,
        rig.name,
        part.base.matrix(),
        model,
        home,
        session,
        run,
        service,
        net.peer_lost,
        key,
        peer_up=None if links is None else peer_gate(links),
    )
    frames.start()
    return frames


def peer_gate(links: NetworkLinks) -> Callable[[str, str], bool]:
    """``(peer, run)`` → whether ``links``' peer monitor has that peer Up on that run."""

    def up(peer: str, run: str) -> bool:
        view = links.view().get(peer)
        return view is not None and view.state is PeerState.UP and view.run == run

    return up
