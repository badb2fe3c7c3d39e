"""The behaviour network's step and the dispatch of its outputs.

Each tick the ESM engine (:class:`~motiond.controllers.esm.Engine`) steps with the tick's
inputs — client events, ``finished``/``failed`` facts of the motions it started, driver faults
— and its outputs become motions and actions: ``motion.play``/``pose.goto`` (a clip or a named
pose), ``motion.stop``, ``ik.track``/``ik.stop`` (a Cartesian target), ``torque.on``/``off``,
``client.notify``/``send``.  An output that cannot run becomes a ``failed(m)`` fact, never an
exception.

Each output is registered in :data:`motiond.controllers.esm.commands.OUTPUTS` with the name of
its handler; the handler is the method ``_output_<handler>`` here, and
:data:`OUTPUT_HANDLERS` (command → handler) is built once, when this module is imported, and
refuses a command without a handler or a handler that no command names.

A fact is an edge (the engine drops what no step took in its tick, logged as ``dropped``): a
fault cancels what runs at the tick it happens and nothing started later.  A client event is
answered after its tick's outputs ran, with the motion ids they started
(``data.motions``); an event the network took but whose motion could not start (a joint
rebooting, stale, disabled) is answered *not accepted* with that reason — never "accepted"
for work that will not run.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, ClassVar

from motiond.controllers.esm import (
    ClientEvent,
    DriverFault,
    Engine,
    Input,
    MotionFailed,
    MotionFinished,
    PeerJoined,
    PeerLost,
    TickResult,
)
from motiond.controllers.esm.commands import OUTPUTS, SEND, CommandSignature
from motiond.controllers.motion.base import MotionError
from motiond.daemon.behaviour import RigBehaviour
from motiond.daemon.behaviour_live import BehaviourHistory
from motiond.daemon.kinds import DEFAULT_GOTO_PROFILE
from motiond.daemon.loop_cartesian import CartesianTargets
from motiond.daemon.loop_events import LoopEvents
from motiond.daemon.loop_motions import MotionStage
from motiond.daemon.loop_servos import ServoActions
from motiond.daemon.loop_state import LoopState
from motiond.daemon.service import CommandOutcome, PlanPath, Pose, Torque

if TYPE_CHECKING:
    from motiond.daemon.frame_stream import StreamedTargets

__all__ = [
    "OUTPUT_HANDLERS",
    "BehaviourStage",
    "HandlerMismatch",
    "OutputHandler",
    "output_handlers",
]

if TYPE_CHECKING:  # the network part's port (motiond --network)
    from motiond.daemon.network_part import NetworkPart


class BehaviourStage:
    """The behaviour network of the loop: step and dispatch.

    Args:
        state: the loop's state.
        events: where its events go.
        motions, cartesian, servos: the stages its outputs act through.

    Attributes:
        behaviour: the rig's clips, poses, targets, kinematics and network
            (:meth:`attach`).
        engine: the network's engine (None: the rig has no network).
    """

    reads: ClassVar[frozenset[str]] = frozenset({"tick_count", "active", "plans"})
    writes: ClassVar[frozenset[str]] = frozenset(
        {"esm_inputs", "esm_result", "client_waiting", "network"}
    )

    def __init__(
        self,
        state: LoopState,
        events: LoopEvents,
        motions: MotionStage,
        cartesian: CartesianTargets,
        servos: ServoActions,
    ) -> None:
        self.state = state
        self.events = events
        self.motions = motions
        self.cartesian = cartesian
        self.servos = servos
        self.behaviour = RigBehaviour()
        self.peers: NetworkPart | None = None
        """This rig's part of a network of rigs (``motiond --network FILE``): peer facts and link
        messages come in at the start of each step, sends on linked channels go out."""
        self._peer_origins: dict[int, str] = {}
        """The inputs of this tick that came from peers (by id) → their origin."""
        self.engine: Engine | None = None
        self.history: BehaviourHistory | None = None
        """The network's last transitions and refused inputs (``GET /v1/esm/live``)."""
        self._tick_faults: tuple[DriverFault, ...] = ()
        """The driver faults fed into this tick's step (named in a ``motion.stop``'s reason)."""
        self._dispatched: list[dict[str, Any]] = []
        """What this tick's outputs started or failed to start (motion id, name, status,
        reason): the answer of the client events taken in this tick."""
        self.streams: StreamedTargets | None = None
        """The targets another rig streams to this one (a network's ``streams:``; None:
        every target is its ``targets:`` value)."""

    def attach(self, behaviour: RigBehaviour) -> None:
        """Use ``behaviour``'s clips and poses, and run its network (if any) every tick."""
        self.behaviour = behaviour
        self.engine = Engine(behaviour.network) if behaviour.network is not None else None
        self.history = BehaviourHistory(behaviour.network) if behaviour.network else None
        self.state.network = self.engine is not None

    def step(self, t: float) -> None:
        """Step the network with this tick's client events, motion and fault facts, run its
        outputs, then answer the client events taken in this tick."""
        if self.peers is not None:  # a network part: what the peers sent, and their facts
            self._take_peers(t)
        s = self.state
        engine = self.engine
        if engine is None:
            s.esm_inputs.clear()  # nothing listens (nothing appends either, without a network)
            return
        if self.streams is not None:  # streamed targets retarget their trackers first
            self.streams.step(t)
        inputs, s.esm_inputs = s.esm_inputs, []
        self._tick_faults = tuple(i for i in inputs if isinstance(i, DriverFault))
        result = engine.step(inputs)
        s.esm_result = result
        listed: list[dict[str, Any]] = []
        if self.history is not None:  # the transition records and refused inputs, kept
            records = engine.transitions(result) if result.fired else ()
            listed = self.history.record(result, records, engine.timer_counts, t)
        if result.fired:  # with each machine's move: from, to, the transition, why, file:line
            self.events.event(
                t, "transition", {"states": dict(result.snapshot.states), "transitions": listed}
            )
        if result.dropped:  # one entry per tick, however many facts
            self.events.event(
                t,
                "dropped",
                {
                    "inputs": [_describe(d.input) for d in result.dropped],
                    "states": dict(result.snapshot.states),
                    "reason": "no transition takes them now; a fact is not kept for later",
                },
            )
        self._dispatched.clear()
        for cmd in result.outputs:
            self.dispatch(cmd.name, cmd.args, t)
        self._answer_events(result, t)

    def _answer_events(self, result: TickResult, t: float) -> None:
        """Resolve the futures of this tick's client events: not accepted with the network's
        reason; not accepted because a motion it started could not start; or accepted with the
        ids of the motions it started (``data.motions``) and the states after the tick."""
        if self._peer_origins:  # a peer's message or fact not taken: rejected, as a client's
            self._peers_rejected(result, t)
        s = self.state
        rejected = {id(r.input): r.reason for r in result.rejected}
        work = [dict(d) for d in self._dispatched]
        failed = [d for d in work if d["status"] == "failed"]
        states = dict(result.snapshot.states)
        data = {"motions": work, "states": states}
        for event, future in s.client_waiting:
            reason = rejected.get(id(event))
            if reason is None and failed:
                reason = f"{event.label!r} was taken by the network, but " + "; ".join(
                    f"{d['motion']} (motion {d['id']}) could not start: {d['reason']}"
                    for d in failed
                )
                reason += (
                    " — the network hears failed("
                    + ", ".join(sorted({str(d["fact"]) for d in failed}))
                    + ")"
                )
            if not future.done():
                accepted = reason is None
                future.set_result(
                    CommandOutcome(
                        accepted, reason or "accepted", s.tick_count, data if accepted else {}
                    )
                )
            if reason is not None:
                self.events.event(
                    t, "rejected", {"command": "SendEvent", "label": event.label, "reason": reason}
                )
                if self.history is not None and id(event) not in rejected:
                    self.history.refuse(event, reason, result.tick, t)  # taken, but not started
        s.client_waiting.clear()

    def _stopped_why(self, what: str) -> str:
        """The reason of a ``motion.stop``/``ik.stop``: the network, and the fault of this tick
        that it reacted to, if any."""
        why = f"{what} by the behaviour network"
        if self._tick_faults:
            why += " on fault " + ", ".join(
                f"{f.joint} {f.kind}".strip() for f in self._tick_faults
            )
        return why

    def dispatch(self, name: str, args: tuple[object, ...], t: float) -> None:
        """Execute one network output through its handler (never raises: a failure becomes
        ``failed(m)``)."""
        handler = OUTPUT_HANDLERS.get(name)
        if handler is None:  # not a registered output (a network built without the loader)
            self._unsupported(name, args, t)
        else:
            handler(self, name, args, t)

    def _unsupported(self, name: str, args: tuple[object, ...], t: float) -> None:
        self.events.event(t, "unsupported", {"command": name, "args": [str(a) for a in args]})

    def _take_peers(self, t: float) -> None:
        """The network part's inputs into this tick (origin ``peer:<rig>``) and its notes into
        the event log (``peer``, ``link``, ``dropped``)."""
        assert self.peers is not None
        inputs, notes = self.peers.take()
        for kind, data in notes:
            self.events.event(t, kind, data)
        self._peer_origins.clear()
        for item, origin in inputs:
            self.state.esm_inputs.append(item)
            self._peer_origins[id(item)] = origin

    def _peers_rejected(self, result: TickResult, t: float) -> None:
        """Log each input from a peer that the network did not take in this tick (never
        retried: the link is lossy, docs/networks.md)."""
        for r in result.rejected:
            origin = self._peer_origins.get(id(r.input))
            if origin is not None:
                self.events.event(
                    t,
                    "rejected",
                    {"input": _describe(r.input), "origin": origin, "reason": r.reason},
                )
        self._peer_origins.clear()

    # --- the output handlers (named by controllers/esm/commands.py, ``handler=``) -------------

    def _output_start_motion(self, name: str, args: tuple[object, ...], t: float) -> None:
        """``motion.play(m)``, ``pose.goto(m)``: play clip ``m`` or go to pose ``m``."""
        s = self.state
        label = str(args[0]) if args else ""
        clip = self.behaviour.clips.get(label)
        pose = self.behaviour.poses.get(label)
        try:
            if clip is not None:
                outcome = self.motions.play(clip, label, t, "behaviour")
            elif pose is not None:
                outcome = self.motions.goto(pose, None, DEFAULT_GOTO_PROFILE, t, label, "behaviour")
            else:
                outcome = CommandOutcome(False, f"no clip or pose {label!r}")
        except MotionError as exc:
            outcome = CommandOutcome(False, str(exc))
        if not outcome.accepted:
            s.esm_inputs.append(MotionFailed(label, outcome.reason))
            motion_id = self.motions.refused(label, "behaviour", outcome.reason, t)
            self._dispatched.append(
                {
                    "id": motion_id,
                    "motion": label,
                    "status": "failed",
                    "reason": outcome.reason,
                    "fact": label,
                }
            )
        else:
            self._dispatched.append(
                {"id": outcome.data["motion_id"], "motion": label, "status": "started"}
            )

    def _output_plan_goto(self, name: str, args: tuple[object, ...], t: float) -> None:
        """``plan.goto(p)``: a minimum-effort goto to pose ``p``, planned off the tick."""
        label = str(args[0]) if args else ""
        pose = self.behaviour.poses.get(label)
        if pose is None:
            outcome = CommandOutcome(False, f"no pose {label!r} in poses:")
        else:
            try:
                outcome = self.motions.goto(pose, None, "min_effort", t, label, "behaviour")
            except MotionError as exc:
                outcome = CommandOutcome(False, str(exc))
        self._started_or_failed(label, label, outcome, t)

    def _output_plan_path(self, name: str, args: tuple[object, ...], t: float) -> None:
        """``plan.path(frame, target)``: a path of ``frame`` to the named target around the
        obstacles, planned off the tick; its facts are the frame's."""
        if len(args) != 2:
            self._unsupported(name, args, t)
            return
        frame, target = str(args[0]), str(args[1])
        point = self._target(target)
        if isinstance(point, str):
            outcome = CommandOutcome(False, point)
        else:
            outcome = self.cartesian.plan_path(PlanPath(frame, point), t, origin="behaviour")
        self._started_or_failed(f"path:{frame}", frame, outcome, t)

    def _started_or_failed(self, label: str, fact: str, outcome: CommandOutcome, t: float) -> None:
        """Record what an output started (or planned), or its failure as the ``failed`` fact."""
        if outcome.accepted:
            status = "planning" if outcome.reason == "planning" else "started"
            self._dispatched.append(
                {"id": outcome.data["motion_id"], "motion": label, "status": status}
            )
            return
        self.state.esm_inputs.append(MotionFailed(fact, outcome.reason))
        motion_id = self.motions.refused(label, "behaviour", outcome.reason, t)
        self._dispatched.append(
            {
                "id": motion_id,
                "motion": label,
                "status": "failed",
                "reason": outcome.reason,
                "fact": fact,
            }
        )

    def _output_stop_motion(self, name: str, args: tuple[object, ...], t: float) -> None:
        """``motion.stop([m])``: cancel motion ``m`` (a clip, a pose, a planned path by its
        frame), or every motion — also while it is being planned."""
        s = self.state
        label = str(args[0]) if args else ""
        why = self._stopped_why("motion.stop")
        for a in list(s.active):
            if not label or (a.fact or a.label) == label:
                a.origin = "stopped"  # the network stopped it: no failed() fact
                self.motions.cancel_on(a.idx, t, why)
        for plan_id, plan in list(s.plans.items()):
            if not label or (plan.fact or plan.label) == label:
                plan.origin = "stopped"  # no failed() fact either
                self.motions.plan_failed(plan_id, why, t, status="cancelled")

    def _output_torque(self, name: str, args: tuple[object, ...], t: float) -> None:
        """``torque.on``, ``torque.off``: every joint."""
        self.servos.torque(Torque(name == "torque.on"), t)

    def _output_notify(self, name: str, args: tuple[object, ...], t: float) -> None:
        """``client.notify(label[, value])`` and a send on an environment channel: a
        ``notify`` log entry — or, for a channel a network's link carries, its publication
        to the peer (a ``link`` entry; ``dropped`` when the hand-over queue is full)."""
        if name == SEND and self.peers is not None and len(args) == 2:
            note = self.peers.send(str(args[0]), args[1])
            if note is not None:
                self.events.event(t, note[0], note[1])
                return
        self.events.event(t, "notify", {"command": name, "args": [str(a) for a in args]})

    def _output_track(self, name: str, args: tuple[object, ...], t: float) -> None:
        """``ik.track(frame, target)``: track the named target (``targets:``) with the frame."""
        s = self.state
        if len(args) != 2:
            self._unsupported(name, args, t)
            return
        frame, target = str(args[0]), str(args[1])
        point = self._target(target)
        if isinstance(point, str):
            outcome = CommandOutcome(False, point)
        elif self.streams is not None:  # a streamed target: its tracker follows the samples
            outcome = self.streams.track(frame, target, point, t)
        else:
            outcome = self.cartesian.pose(Pose(frame, point), t, origin="ik")
        if outcome.accepted:
            self._dispatched.append(
                {
                    "id": outcome.data["motion_id"],
                    "motion": f"pose:{frame}",
                    "status": "retargeted" if outcome.data.get("retarget") else "started",
                }
            )
        else:
            s.esm_inputs.append(MotionFailed(frame, outcome.reason))
            motion_id = self.motions.refused(f"pose:{frame}", "ik", outcome.reason, t)
            self._dispatched.append(
                {
                    "id": motion_id,
                    "motion": f"pose:{frame}",
                    "status": "failed",
                    "reason": outcome.reason,
                    "fact": frame,
                }
            )
            self.events.event(
                t,
                "ik",
                {
                    "frame": frame,
                    "target": target,
                    "status": "failed",
                    "reason": outcome.reason,
                },
            )

    def _target(self, target: str) -> tuple[float, float, float] | str:
        """The named target [m]: a stream's fresh sample, else its ``targets:`` value; a
        refusal (str) when it has neither (or its stream's sample is stale)."""
        if self.streams is not None:
            streamed = self.streams.point(target)
            if streamed is not None:
                return streamed
        point = self.behaviour.targets.get(target)
        return f"no target {target!r} in targets:" if point is None else point

    def _output_stop_tracking(self, name: str, args: tuple[object, ...], t: float) -> None:
        """``ik.stop([frame])``: stop tracking with ``frame``, or every tracking."""
        s = self.state
        frame = str(args[0]) if args else ""
        for a in list(s.active):
            if a.label == f"pose:{frame}" or (not frame and a.label.startswith("pose:")):
                a.origin = "stopped"  # the network stopped it: no failed() fact
                self.motions.cancel_on(a.idx, t, self._stopped_why("ik.stop"))


OutputHandler = Callable[[BehaviourStage, str, tuple[object, ...], float], None]
"""Executes one output: ``(loop, command name, its arguments, t [s])``."""

HANDLER_PREFIX = "_output_"
"""A handler named ``h`` in :data:`~motiond.controllers.esm.commands.OUTPUTS` is the method
``_output_h`` of :class:`BehaviourStage`."""


class HandlerMismatch(RuntimeError):
    """The registered outputs and the daemon's handlers do not match (a programming error:
    the daemon refuses to start)."""


def output_handlers(
    outputs: Mapping[str, CommandSignature], owner: type[object]
) -> dict[str, OutputHandler]:
    """Each output command → the handler method of ``owner`` its signature names.

    Raises:
        HandlerMismatch: an output whose handler ``owner`` lacks, or a handler method that no
            output names (naming both, and where each is defined).
    """
    methods = {
        name[len(HANDLER_PREFIX) :]: getattr(owner, name)
        for name in dir(owner)
        if name.startswith(HANDLER_PREFIX) and callable(getattr(owner, name))
    }
    missing = sorted(
        f"{c} (handler {s.handler!r})" for c, s in outputs.items() if s.handler not in methods
    )
    named = {s.handler for s in outputs.values()}
    unused = sorted(f"{HANDLER_PREFIX}{h}" for h in methods if h not in named)
    problems = []
    if missing:
        problems.append(
            f"outputs registered in controllers/esm/commands.py without a handler in "
            f"{owner.__module__}.{owner.__qualname__}: {', '.join(missing)} — add a method "
            f"{HANDLER_PREFIX}<handler>(self, name, args, t)"
        )
    if unused:
        problems.append(
            f"handlers of {owner.__module__}.{owner.__qualname__} that no output in "
            f"controllers/esm/commands.py names: {', '.join(unused)} — register the command "
            "(handler=...) or remove the method"
        )
    if problems:
        raise HandlerMismatch("; ".join(problems))
    return {c: methods[s.handler] for c, s in outputs.items()}


OUTPUT_HANDLERS: Mapping[str, OutputHandler] = output_handlers(OUTPUTS, BehaviourStage)
"""Every output the network may issue → its handler, built and checked when the daemon's loop
is imported (a mismatch stops the daemon before it touches a servo)."""


def _describe(i: Input) -> str:
    """A fact as the network names it: ``fault(shoulder,hardware_error)``, ``failed(hop)``."""
    if isinstance(i, DriverFault):
        return f"fault({i.joint},{i.kind})" if i.kind else f"fault({i.joint})"
    if isinstance(i, MotionFinished):
        return f"finished({i.motion})"
    if isinstance(i, MotionFailed):
        return f"failed({i.motion})"
    if isinstance(i, PeerLost):
        return f"lost({i.peer})"
    if isinstance(i, PeerJoined):
        return f"joined({i.peer})"
    if isinstance(i, ClientEvent):
        return i.label if i.value is None else f"{i.label}({i.value!r})"
    return repr(i)
