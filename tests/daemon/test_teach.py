"""Teaching by demonstration in the loop (daemon/loop_teach.py, daemon/teach_clip.py).

Luxo's loop on the real drivers over simulated XL330s that drive its kinematic tree under gravity
(tests/daemon/physics_run.py), in virtual time; the simulator's hand (sim_backend/hand.py) moves
the taught joints along closed-form paths.  Oracles: the joints' positions the test itself
records while the hand moves them; the simulated shaft angles; the clip file loaded by the clip
loader; the servos' Torque Enable registers; Python's allocator trace.
"""

from __future__ import annotations

import gc
import math
import re
import tracemalloc
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from motiond.controllers.motion import BlendIn, load_clip_text
from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.loop_state import JointStatus, LoopPhase
from motiond.daemon.planner import PlanJob
from motiond.daemon.runner import rig_info
from motiond.daemon.service import (
    ClipPlay,
    Command,
    CommandOutcome,
    EStop,
    Goto,
    RequestRejected,
    Reset,
    StartPlan,
    Stop,
    Teach,
    TeachMode,
    TeachStop,
    Torque,
    validate,
)
from motiond.sim_backend.rig import SimulatedRig
from tests.daemon.physics_run import PhysicsRun, with_feedforward
from tests.daemon.rig_support import load

FloatArray = npt.NDArray[np.float64]
TAUGHT = ("shoulder", "elbow")
DEG = math.radians(1.0)


class Teaching:
    """Luxo under gravity with a hand, the loop's events kept."""

    def __init__(self, feedforward: bool = True) -> None:
        self.run = PhysicsRun(with_feedforward(load("luxo"), feedforward))
        self.events: list[tuple[str, dict[str, Any]]] = []
        self.run.loop.log_event = self._log
        self.s = self.run.loop.state
        rig = next(iter(self.run.lines.values())).rig
        assert isinstance(rig, SimulatedRig)
        self.rig = rig
        self.run.ticks(self.run.seconds(1.5))  # armed, the feedforward faded in

    def _log(self, tick: int, t: float, kind: str, data: Any) -> int:
        self.events.append((kind, dict(data)))
        return len(self.events)

    def send(self, command: Command) -> CommandOutcome:
        answer: Future[CommandOutcome] = Future()
        self.run.loop.take_commands = lambda: [(command, answer)]
        self.run.ticks(1)
        self.run.loop.take_commands = list
        return answer.result(timeout=0)

    def q(self, joints: tuple[str, ...] = TAUGHT) -> FloatArray:
        return np.array([self.s.q[self.s.index[j]] for j in joints])

    def shafts(self, joints: tuple[str, ...] = TAUGHT) -> FloatArray:
        return np.array([self.run.shaft(j) for j in joints])

    def move_by_hand(
        self, path: Callable[[float], FloatArray], seconds: float
    ) -> tuple[FloatArray, FloatArray]:
        """The hand takes the taught joints along ``path(t)`` for ``seconds``; the times and
        positions the loop measured meanwhile (each tick)."""
        t0 = self.s.time
        times, positions = [], []
        for _ in range(self.run.seconds(seconds)):
            target = path(min(self.s.time - t0, seconds))
            for j, x in zip(TAUGHT, target, strict=True):
                self.rig.hand(j, float(x), speed=20.0)
            self.run.ticks(1)
            times.append(self.s.time)
            positions.append(self.q())
        return np.array(times), np.array(positions)

    def release(self) -> None:
        for j in TAUGHT:
            self.rig.release(j)

    def planned(self, motion_id: int) -> dict[str, Any]:
        for kind, data in reversed(self.events):
            if kind == "motion" and data.get("id") == motion_id and data["status"] != "planning":
                return dict(data)
        raise AssertionError(f"no record of motion {motion_id}")

    def kinds(self, kind: str) -> list[dict[str, Any]]:
        return [d for k, d in self.events if k == kind]


def _wave(q0: FloatArray, period: float) -> Callable[[float], FloatArray]:
    """The taught path: shoulder 1 − cos, elbow twice as fast, at rest at 0 and ``period``."""

    def path(t: float) -> FloatArray:
        t = min(t, period)  # then at rest
        q: FloatArray = q0 + np.array(
            [
                0.30 * (1.0 - math.cos(2.0 * math.pi * t / period)),
                -0.25 * (1.0 - math.cos(4.0 * math.pi * t / period)),
            ]
        )
        return q

    return path


@pytest.mark.parametrize("mode", ["limp", "compliant"])
def test_teach_clip_replay_reproduces_the_taught_path(mode: str) -> None:
    rig = Teaching()
    start = rig.q()
    answer = rig.send(Teach(TAUGHT, mode, rate=50.0, limit=30.0))  # type: ignore[arg-type]
    assert answer.accepted, answer.reason
    assert answer.data["rate"] == 50.0
    snap = rig.run.loop.snapshot()
    assert snap.teach is not None
    assert (snap.teach.mode, snap.teach.joints) == (mode, list(TAUGHT))
    expected = JointStatus.OFF if mode == "limp" else JointStatus.OK
    assert all(rig.s.status[rig.s.index[j]] == expected for j in TAUGHT)
    times, taught = rig.move_by_hand(_wave(start, 3.0), 3.5)  # 0.5 s at rest at the end
    # the hand moved them (not a rig standing still)
    assert np.ptp(taught[:, 0]) > 0.5
    assert np.ptp(taught[:, 1]) > 0.4
    tolerance = 1.0 * DEG
    stopped = rig.send(TeachStop(tolerance, "wave"))
    assert stopped.accepted, stopped.reason
    rig.release()
    assert rig.run.loop.snapshot().teach is None
    assert all(rig.s.status[rig.s.index[j]] == JointStatus.OK for j in TAUGHT)  # re-armed
    rig.run.ticks(1)  # the plan arrives (the inline planner: at the next tick)
    record = rig.planned(stopped.data["motion_id"])
    assert record["status"] == "planned", record.get("reason")
    plan = record["plan"]
    assert plan["keys"] < plan["samples"] / 5
    assert plan["samples"] == stopped.data["samples"]
    # Oracle: the clip file, loaded as `motionctl play` sends it, against the samples the loop
    # measured at the sample times (every 4th tick from the start of teaching).
    clip = load_clip_text(plan["text"], "wave.yaml", rig.s.motion_limits)
    assert clip.joint_names == TAUGHT
    recorded_t = np.concatenate([[times[0] - rig.s.dt], times])[::4][: plan["samples"]]
    recorded_q = np.concatenate([[start], taught])[::4][: plan["samples"]]
    deviation = np.max(np.abs(clip.sample_grid(recorded_t - recorded_t[0])[0] - recorded_q), 0)
    assert np.all(deviation <= tolerance), np.degrees(deviation)
    np.testing.assert_allclose(list(plan["max_deviation"].values()), deviation, atol=1e-12)
    # Replay: back to where teaching started, then the clip; after its blend-in the measured
    # joints follow the taught path within the tolerance plus the rig's own tracking error.
    assert rig.send(Goto(dict(zip(TAUGHT, start.tolist(), strict=True)), 1.5)).accepted
    rig.run.ticks(rig.run.seconds(2.0))
    started = rig.send(StartPlan(stopped.data["motion_id"]))
    assert started.accepted, started.reason
    motion = rig.s.active[0].motion
    assert isinstance(motion, BlendIn)
    blend = motion.blend_time
    t_start = rig.s.time - rig.s.dt
    replay_t, replay_q, tracking = [], [], []
    for _ in range(rig.run.seconds(clip.duration)):
        rig.run.ticks(1)
        replay_t.append(rig.s.time - t_start)
        replay_q.append(rig.shafts())
        tracking.append(rig.shafts() - rig.s.ref[[rig.s.index[j] for j in TAUGHT]])
    replay = np.array(replay_t)
    after = replay > blend
    taught_then = np.array(
        [np.interp(replay[after], recorded_t - recorded_t[0], recorded_q[:, j]) for j in (0, 1)]
    ).T
    error = np.max(np.abs(np.array(replay_q)[after] - taught_then), axis=0)
    track = np.max(np.abs(np.array(tracking)[after]), axis=0)
    print(f"{mode}: replay vs taught max {np.degrees(error)} deg, tracking {np.degrees(track)}")
    assert np.all(track < 4.0 * DEG), np.degrees(track)  # XL330s at K ≈ 1.2 N·m/rad
    assert np.all(error <= tolerance + track + 0.2 * DEG), (np.degrees(error), np.degrees(track))


def test_compliant_joints_stay_where_the_hand_lets_go_and_limp_ones_fall() -> None:
    moved = {}
    modes: tuple[TeachMode, ...] = ("limp", "compliant")
    for mode in modes:
        rig = Teaching()
        assert rig.send(Teach(TAUGHT, mode)).accepted
        start = rig.q()

        def reach(t: float, q0: FloatArray = start) -> FloatArray:
            q: FloatArray = q0 + np.array([0.5, -0.4]) * min(t, 1.0)
            return q

        rig.move_by_hand(reach, 1.5)
        rig.release()
        before = rig.shafts()
        rig.run.ticks(rig.run.seconds(1.0))
        moved[mode] = np.abs(rig.shafts() - before)
        rig.send(TeachStop(DEG, "hold"))
    assert np.all(moved["compliant"] < 0.5 * DEG), np.degrees(moved["compliant"])
    assert np.max(moved["limp"]) > 10.0 * DEG, np.degrees(moved["limp"])


def test_leaving_teach_rearms_at_the_present_pose_without_a_jolt() -> None:
    rig = Teaching()
    assert rig.send(Teach(TAUGHT, "limp")).accepted
    start = rig.q()
    rig.move_by_hand(lambda t: start + np.array([0.4, -0.3]) * min(t, 1.0), 1.5)
    here = rig.q()
    assert rig.send(TeachStop(DEG, "x")).accepted
    # goal := present at torque-on: the goal registers are where the joints were, and the rig
    # does not lurch while the hand still holds it
    goal = rig.s.command[[rig.s.index[j] for j in TAUGHT]]
    np.testing.assert_allclose(goal, here, atol=0.5 * DEG)
    rig.run.ticks(rig.run.seconds(0.5))
    assert np.all(np.abs(rig.q() - here) < 1.0 * DEG)


def test_the_recording_stops_at_its_limit_and_the_status_says_so() -> None:
    rig = Teaching()
    assert rig.send(Teach(("head",), "compliant", rate=20.0, limit=1.0)).accepted
    rig.run.ticks(rig.run.seconds(2.0))
    snap = rig.run.loop.snapshot()
    assert snap.teach is not None
    assert (snap.teach.samples, snap.teach.recording) == (21, False)
    assert snap.teach.seconds == pytest.approx(1.0)
    full = [d for d in rig.kinds("teach") if d["status"] == "full"]
    assert full
    assert "limit of 1 s" in full[0]["reason"]


def test_bad_requests_are_refused_before_anything_changes() -> None:
    info = rig_info(load("luxo"), load_behaviour(load("luxo")))
    cases: list[tuple[Command, str, str]] = [
        (Teach(rate=400.0), "rate", "at most the loop's rate (200 Hz"),
        (Teach(rate=0.0), "rate", "> 0"),
        (Teach(("knee",)), "joints", "unknown joint 'knee'"),
        (Teach(("head", "head")), "joints", "listed twice"),
        (Teach(mode="floppy"), "mode", "limp, compliant"),  # type: ignore[arg-type]
        (Teach(limit=700.0), "limit", "at most 600 s"),
        (TeachStop(0.0), "tolerance", "must be > 0"),
        (TeachStop(-1.0), "tolerance", "must be > 0"),
        (TeachStop(math.nan), "tolerance", "finite"),
        (TeachStop({"knee": 0.01}), "joints", "unknown joint 'knee'"),
        (TeachStop({"head": 0.0}), "tolerance.head", "must be > 0"),
        (TeachStop(0.01, "../x"), "name", "clip name"),
    ]
    for command, field, text in cases:
        with pytest.raises(RequestRejected, match=re.escape(text)) as err:
            validate(command, info)
        assert err.value.field == field, command
        assert text in err.value.reason, (command, err.value.reason)


def test_the_loop_refuses_teach_while_a_motion_runs_and_stop_without_teach() -> None:
    rig = Teaching()
    no = rig.send(TeachStop(DEG, "x"))
    assert not no.accepted
    assert "not teaching" in no.reason
    assert rig.send(ClipPlay("nod")).accepted
    busy = rig.send(Teach(("head",), "limp"))
    assert not busy.accepted
    assert "a motion runs on these joints (nod)" in busy.reason
    # nothing half-applied: the head's servo still holds torque, the motion still runs
    assert rig.s.status[rig.s.index["head"]] == JointStatus.OK
    assert rig.s.active
    assert rig.s.active[0].label == "nod"
    assert rig.run.loop.snapshot().teach is None


def test_while_teaching_moves_are_refused_and_hold_ends_it() -> None:
    rig = Teaching()
    assert rig.send(Teach(TAUGHT, "compliant")).accepted
    again = rig.send(Teach(("head",), "limp"))
    assert not again.accepted
    assert "already teaching shoulder, elbow" in again.reason
    for command in (Goto({"head": 0.1}, 1.0), ClipPlay("nod"), Torque(True, ("head",))):
        refused = rig.send(command)
        assert not refused.accepted
        assert "teaching shoulder, elbow (compliant)" in refused.reason
    untaught = rig.send(TeachStop({"head": DEG}, "x"))
    assert not untaught.accepted
    assert "head, which are not taught" in untaught.reason
    assert rig.run.loop.snapshot().teach is not None  # still teaching: nothing changed
    assert rig.send(Stop()).accepted
    assert rig.run.loop.snapshot().teach is None
    gone = rig.send(TeachStop(DEG, "x"))
    assert not gone.accepted
    assert "the last one ended: hold" in gone.reason


def test_an_estop_ends_teaching_and_reset_rearms() -> None:
    rig = Teaching()
    assert rig.send(Teach(TAUGHT, "limp")).accepted
    assert rig.send(EStop()).accepted
    assert rig.s.phase is LoopPhase.ESTOP
    aborted = [d for d in rig.kinds("teach") if d["status"] == "aborted"]
    assert aborted
    assert "e-stopped" in aborted[0]["reason"]
    assert rig.run.loop.snapshot().teach is None
    stop = rig.send(TeachStop(DEG, "x"))
    assert not stop.accepted
    assert rig.send(Reset()).accepted
    rig.run.ticks(2)
    assert all(rig.s.status[i] == JointStatus.OK for i in range(len(rig.s.names)))
    after = rig.send(TeachStop(DEG, "x"))
    assert not after.accepted
    assert "the last one ended: e-stopped at t =" in after.reason


def test_compliant_needs_the_feedforward() -> None:
    rig = Teaching(feedforward=False)
    refused = rig.send(Teach(TAUGHT, "compliant"))
    assert not refused.accepted
    assert "feedforward.enabled is false" in refused.reason
    assert rig.run.loop.snapshot().teach is None
    assert all(rig.s.status[rig.s.index[j]] == JointStatus.OK for j in TAUGHT)


def test_a_fault_on_a_taught_joint_ends_teaching() -> None:
    rig = Teaching()
    assert rig.send(Teach(TAUGHT, "compliant")).accepted
    # the loop's reaction to a servo fault (what the fault stage does on a reboot budget spent)
    rig.run.loop.servos.disable(rig.s.index["elbow"], rig.s.time, "overload", "test fault")
    rig.run.ticks(1)
    aborted = [d for d in rig.kinds("teach") if d["status"] == "aborted"]
    assert aborted
    assert "elbow is disabled" in aborted[0]["reason"]
    assert rig.run.loop.snapshot().teach is None
    # the other taught joint holds where it is, torque on
    assert rig.s.status[rig.s.index["shoulder"]] == JointStatus.OK


def test_recording_ticks_allocate_no_array() -> None:
    rig = Teaching()
    assert rig.send(Teach(TAUGHT, "compliant", rate=200.0, limit=60.0)).accepted
    rig.run.ticks(50)
    gc.collect()
    tracemalloc.start(1)
    try:
        rig.run.ticks(10)
        before = tracemalloc.take_snapshot()
        rig.run.ticks(400)
        after = tracemalloc.take_snapshot()
    finally:
        tracemalloc.stop()
    ours = [tracemalloc.Filter(True, "*loop_teach.py")]
    grown = after.filter_traces(ours).compare_to(before.filter_traces(ours), "lineno")
    # 400 recorded ticks hold nothing more than the latest counters (two Python ints, 32 B
    # each, above the small-int cache): no row, array or list per sample
    held = sum(max(0, g.size_diff) for g in grown)
    assert held <= 64, [str(g) for g in grown[:5]]
    assert rig.run.loop.snapshot().teach is not None


class _BusyPlanner:
    """A planner whose queue is full (as ProcessPlanner answers with PLAN_QUEUE plans waiting)."""

    def dispatch(self, plan_id: int, job: PlanJob) -> str:
        return "busy planning: 4 plans wait; ask again"

    def close(self) -> None:
        """Nothing to stop."""


def test_a_stop_the_planner_cannot_take_leaves_the_session_running() -> None:
    rig = Teaching()
    assert rig.send(Teach(TAUGHT, "limp")).accepted
    rig.run.ticks(20)
    planner = rig.run.loop.motions.planner
    rig.run.loop.motions.planner = _BusyPlanner()
    busy = rig.send(TeachStop(DEG, "x"))
    assert not busy.accepted
    assert "busy planning" in busy.reason
    assert "still teaching" in busy.reason
    snap = rig.run.loop.snapshot()
    assert snap.teach is not None  # nothing lost: the samples are still there
    assert snap.teach.samples >= 5
    assert all(rig.s.status[rig.s.index[j]] == JointStatus.OFF for j in TAUGHT)
    rig.run.loop.motions.planner = planner
    assert rig.send(TeachStop(DEG, "x")).accepted
