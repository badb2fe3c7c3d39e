"""Teach by demonstration: the taught joints give way to a hand, their positions are recorded.

:class:`TeachStage` runs a teach session (:class:`~motiond.daemon.service.Teach` starts it,
:class:`~motiond.daemon.service.TeachStop` ends it):

* **limp** — the taught joints are torqued off (status ``off``) and moved freely by hand.
* **compliant** — the taught joints keep their torque, and every tick their hold position is
  their measured one: the motion stage's reference is where the joint *is*, the feedforward
  stage computes the gravity torque there, and the safety stage sends it as the goal offset
  τ/K (:mod:`motiond.daemon.bus_io`).  The servo's position loop then pushes with the gravity
  torque and nothing else — zero stiffness toward any set point, its velocity damping kept —
  so the rig floats under the hand and stays where it is let go.  The command still passes the
  safety stage: within the soft limits (a wall there), the velocity and acceleration limits
  and the feedforward bound.  It needs the rig's model and ``feedforward.enabled``.

The rest of the rig holds.  The measured positions of the taught joints are recorded every
k-th tick (``k = round(loop rate / rate)``) into a buffer allocated when the session starts,
for at most ``limit`` seconds (then recording stops: ``full``); a recording tick writes one row
of it and allocates no array.  :meth:`TeachStage.stop` re-arms the joints at their present
pose (limp: goal := present, then torque on — as ``reset`` does; compliant: the hold is already
the present pose) and hands the samples to the planner, which simplifies them into the keys of
a clip (:mod:`motiond.daemon.teach_clip`) and shows it (``planned``) until it is started.
A sample is skipped (counted, ``skipped``) while a taught joint's data is stale: no sample holds
a reading older than ``safety.stale_after``.

Safety: a session starts only while the daemon runs, with no motion on the taught joints (nor
a plan that will start one when it arrives) and every one of them ok — a shown plan waiting for
its start (``planned``: the last taught clip, say) does not move them and stays shown; while it
runs, commands that would move the rig are refused (the behaviour network's motions on the
taught joints are cancelled); an e-stop, a shutdown or a fault on a taught joint (rebooting,
disabled, lost, re-armed or torqued off by something else; a compliant joint's passing
``stale`` excepted) ends it (``teach`` event ``aborted``, the recording dropped) and the e-stop
and fault handling work as always.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import numpy.typing as npt

from motiond.daemon.loop_cartesian import CartesianTargets
from motiond.daemon.loop_events import LoopEvents
from motiond.daemon.loop_motions import MotionStage
from motiond.daemon.loop_servos import ServoActions
from motiond.daemon.loop_state import FloatArray, JointStatus, LoopPhase, LoopState
from motiond.daemon.planner import PlanJob
from motiond.daemon.service import CommandOutcome, Teach, TeachMode, TeachStop, Torque
from motiond.daemon.teach_clip import taught_clip

__all__ = ["TeachSession", "TeachStage"]


@dataclass
class TeachSession:
    """A teach session in progress.

    Attributes:
        idx: the taught joints (loop indices).
        joints: the same, as Python ints.
        mask: per loop joint, whether it is taught.
        names: their names.
        mode: ``limp`` or ``compliant``.
        every: a sample every this many ticks.
        rate: the recording rate [Hz] (the loop rate / ``every``).
        limit: the longest recording [s].
        started: when it started [s] (loop time).
        times: the sample times [s], preallocated (``capacity``).
        samples: (capacity, joints) measured positions [rad or m], preallocated.
        count: samples recorded so far.
        next_tick: the tick of the next sample.
        full: the buffer is full (recording stopped at ``limit``).
        skipped: samples not taken because a taught joint's data was stale.
    """

    idx: npt.NDArray[np.intp]
    joints: tuple[int, ...]
    mask: npt.NDArray[np.bool_]
    names: tuple[str, ...]
    mode: TeachMode
    every: int
    rate: float
    limit: float
    started: float
    times: FloatArray
    samples: FloatArray
    count: int = 0
    next_tick: int = 0
    full: bool = False
    skipped: int = 0

    @property
    def seconds(self) -> float:
        """How long has been recorded [s]."""
        return 0.0 if self.count < 2 else float(self.times[self.count - 1] - self.times[0])


class TeachStage:
    """Teach sessions: start, the tick's compliance and recording, stop, abort.

    Args:
        state: the loop's state.
        events: where ``teach`` events go.
        motions: what the sessions refuse around (active motions, plans) and where the
            recording goes to be simplified (the planner).
        servos: torque off and re-arm.
        cartesian: the rig's model (None: no kinematics, no compliant mode).
    """

    reads: ClassVar[frozenset[str]] = frozenset(
        {"rig", "names", "index", "status", "phase", "q", "age", "active", "plans", "tick_count",
         "feedforward_enabled", "motion_limits", "ref"}
    )  # fmt: skip
    writes: ClassVar[frozenset[str]] = frozenset({"teach", "hold"})

    def __init__(
        self,
        state: LoopState,
        events: LoopEvents,
        motions: MotionStage,
        servos: ServoActions,
        cartesian: CartesianTargets,
    ) -> None:
        self.state = state
        self.events = events
        self.motions = motions
        self.servos = servos
        self.cartesian = cartesian
        self.ended = ""
        """How the last session ended when it did not end by :meth:`stop` ("" otherwise)."""

    # --- start -----------------------------------------------------------------------------------

    def start(self, c: Teach, t: float) -> CommandOutcome:
        """Start a session (validated against the rig's description already)."""
        s = self.state
        k = s.tick_count
        if s.teach is not None:
            return CommandOutcome(
                False,
                f"already teaching {', '.join(s.teach.names)} ({s.teach.mode}): stop it first "
                "(POST /v1/teach/stop)",
                k,
            )
        names = c.joints or s.names
        idx = np.array([s.index[n] for n in names], dtype=np.intp)
        taught = set(idx.tolist())
        # a plan that starts by itself when it arrives would move a taught joint; a shown one
        # (``planned``, e.g. the last taught clip) moves nothing until it is started, and no
        # start is taken while teaching: it stays shown
        moving = sorted(
            {a.label for a in s.active if taught & set(a.idx.tolist())}
            | {p.label for p in s.plans.values() if not p.show and taught & set(p.idx.tolist())}
        )
        if moving:
            return CommandOutcome(
                False,
                f"a motion runs on these joints ({', '.join(moving)}): wait for it to end or "
                "send hold, then teach",
                k,
            )
        states = self.motions.not_ok(idx)
        if states:
            return CommandOutcome(False, f"cannot teach: {states}; reset first", k)
        if c.mode == "compliant":
            why = self._no_compliance()
            if why:
                return CommandOutcome(False, why, k)
        every = max(1, round(s.rig.loop.rate / c.rate))
        rate = s.rig.loop.rate / every
        capacity = math.floor(c.limit * rate + 1e-9) + 1
        mask = np.zeros(len(s.names), dtype=np.bool_)
        mask[idx] = True
        session = TeachSession(
            idx=idx,
            joints=tuple(int(i) for i in idx),
            mask=mask,
            names=tuple(names),
            mode=c.mode,
            every=every,
            rate=rate,
            limit=c.limit,
            started=t,
            times=np.empty(capacity),
            samples=np.empty((capacity, idx.size)),
            next_tick=k,
        )
        self.ended = ""
        if c.mode == "limp":
            self.servos.torque(Torque(False, tuple(names)), t)
        s.teach = session
        self._record(t)  # the first sample: where the joints were when teaching started
        data = {"joints": list(names), "mode": c.mode, "rate": rate, "limit": c.limit}
        self.events.event(t, "teach", {"status": "started", **data})
        return CommandOutcome(True, f"teaching ({c.mode}): move the rig by hand", k, data)

    def _no_compliance(self) -> str:
        """Why the compliant mode is not available here ("" when it is)."""
        s = self.state
        if self.cartesian.model is None:
            return (
                "compliant teaching needs the rig's kinematics: (the gravity feedforward); "
                "this rig has none: teach with mode limp"
            )
        if not s.feedforward_enabled:
            return (
                "compliant teaching floats the rig on the gravity feedforward, and "
                "feedforward.enabled is false in the config: enable it, or teach with mode limp"
            )
        return ""

    # --- the tick --------------------------------------------------------------------------------

    def step(self, t: float) -> None:
        """The teach stage, before the motions stage: end the session on an e-stop, shutdown or
        fault; cancel motions the network started on the taught joints; make the compliant
        joints' hold their measured position; record a sample when one is due."""
        s = self.state
        session = s.teach
        if session is None:
            return
        if s.phase is not LoopPhase.RUNNING:
            self.abort(t, f"the daemon is {s.phase.value}", rearm=False)
            return
        expected = JointStatus.OFF if session.mode == "limp" else JointStatus.OK
        for i in session.joints:
            # a compliant joint's stale data (a late reply) passes: it holds meanwhile and
            # rejoins by itself; its samples are skipped (_record)
            if s.status[i] != expected and not (
                s.status[i] == JointStatus.STALE and session.mode == "compliant"
            ):
                status = JointStatus(s.status[i]).name.lower()
                self.abort(t, f"{s.names[i]} is {status}", rearm=True)
                return
        if s.active:  # the network may start a motion by itself; none drives a taught joint
            self.motions.cancel_on(session.idx, t, "teaching: the joints follow the hand")
        if session.mode == "compliant":  # the reference is where the joint is
            np.copyto(s.hold, s.q, where=session.mask)
        self._record(t)

    def _record(self, t: float) -> None:
        s = self.state
        session = s.teach
        assert session is not None
        if session.full or s.tick_count < session.next_tick:
            return
        n = session.count
        if n == session.times.size:
            session.full = True
            self.events.event(
                t,
                "teach",
                {"status": "full", "samples": n, "limit": session.limit,
                 "reason": f"the recording reached its limit of {session.limit:g} s"},
            )  # fmt: skip
            return
        session.next_tick += session.every
        stale_after = s.rig.safety.stale_after
        for i in session.joints:
            if s.age[i] > stale_after:  # no fresh reading of this joint: no sample now
                session.skipped += 1
                return
        session.times[n] = t
        np.take(s.q, session.idx, out=session.samples[n])
        session.count = n + 1

    # --- stop and abort --------------------------------------------------------------------------

    def stop(self, c: TeachStop, t: float) -> CommandOutcome:
        """End the session: the joints re-armed at their present pose, the recording handed to
        the planner to be simplified into a clip, shown (``planned``) under a motion id."""
        s = self.state
        k = s.tick_count
        session = s.teach
        if session is None:
            why = f" (the last one ended: {self.ended})" if self.ended else ""
            return CommandOutcome(
                False, f"not teaching{why}: start with POST /v1/teach (motionctl teach)", k
            )
        tolerance = self._tolerances(c.tolerance, session)
        if isinstance(tolerance, str):
            return CommandOutcome(False, tolerance, k)
        if session.count < 2:
            return CommandOutcome(
                False, "fewer than two samples recorded yet: move the rig, then stop", k
            )
        if self.motions.planner is None:
            return CommandOutcome(False, "this daemon has no planner to simplify the motion", k)
        times = session.times[: session.count].copy()
        samples = session.samples[: session.count].copy()
        jobs = self.motions.jobs
        job = PlanJob(
            taught_clip,
            (
                session.names,
                times,
                samples,
                tolerance,
                s.motion_limits,
                c.name,
                session.rate,
                None if jobs is None else jobs.model.model,
                None if jobs is None else jobs.model.at(s.ref).copy(),
                () if jobs is None else jobs.drives,
                s.rig.safety.temperature_derate,
            ),
            what=f"keys of the taught clip {c.name}",
        )
        every = np.arange(len(s.names), dtype=np.intp)
        outcome = self.motions.plan(job, every, t, c.name, "client", show=True, any_joints=True)
        if not outcome.accepted:  # the planner refused it (busy): still teaching, nothing lost
            return CommandOutcome(False, f"{outcome.reason}; still teaching: stop again", k)
        self._end(t, rearm=True)
        data = {
            **outcome.data,
            "joints": list(session.names),
            "samples": session.count,
            "seconds": session.seconds,
            "rate": session.rate,
            "skipped": session.skipped,
        }
        self.events.event(t, "teach", {"status": "stopped", **data})
        reason = "simplifying the taught motion: its record goes planned with the clip"
        return CommandOutcome(True, reason, k, data)

    def _tolerances(
        self, tolerance: float | Mapping[str, float], session: TeachSession
    ) -> FloatArray | str:
        """Per taught joint, its tolerance [rad or m], or why the request does not fit."""
        if not isinstance(tolerance, Mapping):
            return np.full(session.idx.size, float(tolerance))
        other = sorted(set(tolerance) - set(session.names))
        if other:
            return (
                f"tolerance given for {', '.join(other)}, which are not taught (taught: "
                f"{', '.join(session.names)})"
            )
        smallest = min(float(v) for v in tolerance.values())
        return np.array([float(tolerance.get(n, smallest)) for n in session.names])

    def abort(self, t: float, reason: str, *, rearm: bool) -> None:
        """End the session without a clip (the recording dropped), e.g. on an e-stop or a
        fault; ``rearm``: the limp joints that are still off re-arm at their present pose."""
        s = self.state
        session = s.teach
        if session is None:
            return
        self._end(t, rearm=rearm)
        self.ended = f"{reason} at t = {t:.3f} s"
        self.events.event(
            t,
            "teach",
            {"status": "aborted", "reason": f"teaching ended: {reason}; the recording is "
             "dropped", "joints": list(session.names), "samples": session.count},
        )  # fmt: skip

    def _end(self, t: float, *, rearm: bool) -> None:
        s = self.state
        session = s.teach
        assert session is not None
        s.teach = None
        if session.mode == "compliant":
            s.hold[session.idx] = s.q[session.idx]  # hold where the hand left them
        elif rearm:
            for i in session.joints:
                if s.status[i] == JointStatus.OFF:
                    self.servos.arm(i, t)
