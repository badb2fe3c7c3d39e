"""Planned motions through the loop: asked for in a tick, computed off it, started later.

The rig is Luxo on ideal servo buses in virtual time (tests/daemon/rig_support.py), with an
:class:`~motiond.daemon.planner.InlinePlanner` whose outcomes the test hands to the loop when it
chooses (so "the plan arrives N ticks later" is exact).  The jobs are real planners of the motion
layer (a minimum-jerk goto stands in for any planner: what is under test is the loop's seam),
and one that fails.  Oracles: the motion records' status sequence, the reference against the
planned motion's own samples, the servos' true positions, and the network's facts.

The worker process (:class:`~motiond.daemon.planner.ProcessPlanner`) is tested at the end: a
plan computed in another process, a plan over its time limit killed (and the next still
planned), a failing plan's reason, and close() failing what waits.
"""

from __future__ import annotations

import dataclasses
import re
import threading
from collections.abc import Mapping
from concurrent.futures import Future
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from motiond.controllers.config_source import ConfigError
from motiond.controllers.local import forward_kinematics, frame_pose, inverse_dynamics
from motiond.controllers.motion import clips as motion_clips
from motiond.controllers.motion.base import JointLimits, Motion
from motiond.controllers.motion.goto import minimum_jerk_goto
from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.loop_motions import PLAN_START_TOLERANCE
from motiond.daemon.loop_service import LoopService
from motiond.daemon.planner import InlinePlanner, PlanDone, PlanJob, ProcessPlanner
from motiond.daemon.rig_loader import load_rig
from motiond.daemon.runner import rig_info
from motiond.daemon.service import (
    MAX_CLIP_TEXT,
    ClipText,
    Command,
    CommandOutcome,
    EStop,
    Goto,
    PlanPath,
    RequestRejected,
    Reset,
    SendEvent,
    Stop,
    validate,
)
from tests.daemon.plan_standins import mj_goto, no_plan, slow_plan
from tests.daemon.rig_support import CONFIGS, Running, start

Pending = list[tuple[Command, "Future[CommandOutcome]"]]


class _Rig:
    """Luxo with its network, an inline planner whose outcomes wait for the test, and a record
    of the loop's motion events."""

    def __init__(self, name: str = "luxo", text: str | None = None) -> None:
        self.run: Running = start(name if text is None else load_rig(text, f"{name}.yaml"))
        self.loop = self.run.loop
        self.loop.attach_behaviour(load_behaviour(self.run.rig))
        self.pending: Pending = []
        self.arrived: list[PlanDone] = []
        self.held: list[PlanDone] = []
        self.events: list[tuple[str, dict[str, Any]]] = []

        def take() -> Pending:
            out = list(self.pending)
            self.pending.clear()
            return out

        def take_plans() -> list[PlanDone]:
            out = list(self.arrived)
            self.arrived.clear()
            return out

        def record(tick: int, t: float, kind: str, data: Mapping[str, Any]) -> int:
            self.events.append((kind, dict(data)))
            return len(self.events)

        self.loop.take_commands = take
        self.loop.commands.take_plans = take_plans
        self.loop.log_event = record
        self.loop.motions.planner = InlinePlanner(self.held.append)

    def send(self, c: Command) -> CommandOutcome:
        f: Future[CommandOutcome] = Future()
        self.pending.append((c, f))
        self.run.step()
        return f.result(timeout=0)

    def ask(self, job: PlanJob, names: tuple[str, ...], label: str = "goto") -> CommandOutcome:
        """Ask the loop for a planned motion of ``names`` (as a command stage would) in the
        next tick."""
        s = self.loop.state
        idx = np.array([s.index[n] for n in names], dtype=np.intp)
        return self.loop.motions.plan(job, idx, s.time, label, "client")

    def deliver(self) -> None:
        """The held plan outcomes arrive (the next tick takes them)."""
        self.arrived.extend(self.held)
        self.held.clear()

    def statuses(self, motion_id: int) -> list[str]:
        return [d["status"] for k, d in self.events if k == "motion" and d["id"] == motion_id]

    def record(self, motion_id: int) -> dict[str, Any]:
        return [d for k, d in self.events if k == "motion" and d["id"] == motion_id][-1]


NAMES = ("shoulder", "elbow")


def _goal(rig: _Rig, delta: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    s = rig.loop.state
    idx = [s.index[n] for n in NAMES]
    start_q = s.ref[idx].copy()
    return start_q, start_q + delta


def test_a_plan_starts_when_it_arrives_and_follows_the_planned_motion() -> None:
    rig = _Rig()
    rig.run.run_for(0.2)
    q0, q1 = _goal(rig)
    out = rig.ask(PlanJob(mj_goto, (NAMES, q0, q1, 1.0)), NAMES)
    assert out.accepted
    assert out.reason == "planning"
    mid = out.data["motion_id"]
    rig.run.run_for(0.5)  # the plan has not arrived: the joints hold where they were
    s = rig.loop.state
    idx = [s.index[n] for n in NAMES]
    np.testing.assert_array_equal(s.ref[idx], q0)
    assert rig.statuses(mid) == ["planning"]
    rig.deliver()
    rig.run.step()
    assert rig.statuses(mid) == ["planning", "started"]
    t0 = s.time
    planned = mj_goto(NAMES, q0, q1, 1.0)
    for _ in range(50):
        rig.run.step()
        q, _, _ = planned.sample(s.time - t0)
        np.testing.assert_allclose(s.ref[idx], q, atol=1e-9)
    rig.run.run_for(1.2)
    assert rig.statuses(mid) == ["planning", "started", "finished"]
    true = np.array([rig.run.joint_position(n) for n in NAMES])
    np.testing.assert_allclose(true, q1, atol=5e-3)  # the servos got there


def test_a_failed_plan_fails_its_motion_with_the_planners_reason() -> None:
    rig = _Rig()
    out = rig.ask(PlanJob(no_plan, ("the goal is out of reach by 12 mm",)), NAMES)
    assert out.accepted
    mid = out.data["motion_id"]
    rig.deliver()
    rig.run.step()
    rec = rig.record(mid)
    assert rec["status"] == "failed"
    assert rec["final"]
    assert "out of reach by 12 mm" in rec["reason"]
    assert not rig.loop.state.plans


@pytest.mark.parametrize("command", [Stop(), EStop()])
def test_a_stop_while_planning_cancels_the_plan_and_its_late_arrival_is_dropped(
    command: Command,
) -> None:
    rig = _Rig()
    q0, q1 = _goal(rig)
    mid = rig.ask(PlanJob(mj_goto, (NAMES, q0, q1, 1.0)), NAMES).data["motion_id"]
    assert rig.send(command).accepted
    assert rig.statuses(mid) == ["planning", "cancelled"]
    if isinstance(command, EStop):
        assert rig.send(Reset()).accepted
    rig.deliver()
    rig.run.run_for(0.5)
    assert rig.statuses(mid) == ["planning", "cancelled"]  # nothing started after the stop
    assert not rig.loop.state.active
    assert not rig.loop.state.plans


def test_a_new_motion_on_its_joints_replaces_the_plan() -> None:
    rig = _Rig()
    q0, q1 = _goal(rig)
    mid = rig.ask(PlanJob(mj_goto, (NAMES, q0, q1, 1.0)), NAMES).data["motion_id"]
    out = rig.send(Goto({"elbow": float(q0[1]) - 0.1}, duration=0.5))
    assert out.accepted
    rec = rig.record(mid)
    assert rec["status"] == "cancelled"
    assert "replaced by goto" in rec["reason"]
    rig.deliver()
    rig.run.run_for(0.7)
    assert rig.statuses(mid) == ["planning", "cancelled"]


def test_a_plan_whose_start_the_rig_left_fails_instead_of_lurching() -> None:
    rig = _Rig()
    q0, q1 = _goal(rig)
    stale = q0 + np.array([0.0, 2 * PLAN_START_TOLERANCE])  # planned from elsewhere
    mid = rig.ask(PlanJob(mj_goto, (NAMES, stale, q1, 1.0)), NAMES).data["motion_id"]
    rig.deliver()
    rig.run.step()
    rec = rig.record(mid)
    assert rec["status"] == "failed"
    assert "the rig moved while it was planned (elbow" in rec["reason"]


def test_a_plan_for_other_joints_than_asked_is_refused() -> None:
    rig = _Rig()
    q0, q1 = _goal(rig)
    job = PlanJob(mj_goto, (("elbow", "head"), q0, q1, 1.0))
    mid = rig.ask(job, NAMES).data["motion_id"]
    rig.deliver()
    rig.run.step()
    assert "answered for elbow, head, not for shoulder, elbow" in rig.record(mid)["reason"]


def test_a_plan_of_fewer_joints_than_asked_moves_those_and_holds_the_others() -> None:
    rig = _Rig()
    s = rig.loop.state
    q0, q1 = _goal(rig)
    held = s.ref[s.index["shoulder"]]
    job = PlanJob(mj_goto, (("elbow",), q0[1:], q1[1:], 1.0))
    mid = rig.ask(job, NAMES).data["motion_id"]
    rig.deliver()
    rig.run.run_for(1.2)
    assert rig.statuses(mid) == ["planning", "started", "finished"]
    assert s.ref[s.index["elbow"]] == pytest.approx(q1[1], abs=1e-12)
    assert s.ref[s.index["shoulder"]] == held


def test_a_plan_cannot_start_from_moving_joints() -> None:
    rig = _Rig()
    q0, _ = _goal(rig)
    assert rig.send(Goto({"elbow": float(q0[1]) + 0.5}, duration=1.0)).accepted
    rig.run.run_for(0.3)
    out = rig.ask(PlanJob(mj_goto, (NAMES, q0, q0, 1.0)), NAMES)
    assert not out.accepted
    assert "while these joints move" in out.reason


def test_min_effort_goto_without_kinematics_is_refused_with_what_to_use() -> None:
    rig = _Rig()
    rig.loop.motions.jobs = None
    out = rig.send(Goto({"elbow": 0.2}, profile="min_effort"))
    assert not out.accepted
    assert "use minimum_jerk or quintic" in out.reason


def _effort(model: Any, base: np.ndarray, dof: list[int], motion: Motion, T: float) -> float:
    """∫τᵀτ dt of the moving DOFs along ``motion`` (inverse dynamics, trapezoid, 2 ms)."""
    t = np.linspace(0.0, T, 1001)
    q = np.tile(base, (t.size, 1))
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    for k, tk in enumerate(t):
        a, b, c = motion.sample(float(tk))
        q[k, dof], qd[k, dof], qdd[k, dof] = a, b, c
    tau = inverse_dynamics(model, q, qd, qdd)[:, dof]
    return float(np.trapezoid(np.sum(tau**2, axis=1), t))


def test_a_min_effort_goto_is_planned_then_played_with_less_effort_than_min_jerk() -> None:
    """The arm's shoulder and elbow moved against gravity: the loop plays exactly the plan to
    the goal, and the effort — recomputed here by inverse dynamics along the plan and
    along the min-jerk goto of the same move — is lower, as the record's figures say."""
    rig = _Rig("arm")
    s = rig.loop.state
    rig.run.run_for(0.2)
    goal = {"shoulder": 0.3, "elbow": -0.2}
    out = rig.send(Goto(goal, duration=2.0, profile="min_effort"))
    assert out.accepted
    assert out.reason == "planning"
    mid = out.data["motion_id"]
    idx = [s.index[n] for n in goal]
    q0 = s.ref[idx].copy()
    assert rig.statuses(mid) == ["planning"]
    plan = rig.held[0].motion
    assert plan is not None
    rig.deliver()
    rig.run.step()
    t0 = s.time
    started = rig.record(mid)
    assert started["status"] == "started"
    figures = started["plan"]
    assert figures["planner"] == "min_effort"
    for _ in range(100):
        rig.run.step()
        np.testing.assert_allclose(s.ref[idx], plan.sample(s.time - t0)[0], atol=1e-9)
    rig.run.run_for(2.2)
    assert rig.statuses(mid) == ["planning", "started", "finished"]
    np.testing.assert_allclose(s.ref[idx], list(goal.values()), atol=1e-9)
    model = rig.loop.behaviour.model
    assert model is not None
    base = np.array(
        [float(x) for x in model.q_from({n: float(s.ref[s.index[n]]) for n in s.names})]
    )
    dof = [model.dof_index(n) for n in goal]
    lim = JointLimits.build(tuple(goal), -3.0, 3.0, 10.0, 100.0)
    mj = minimum_jerk_goto(q0, np.array(list(goal.values())), lim, 2.0)
    e_plan, e_mj = _effort(model, base, dof, plan, 2.0), _effort(model, base, dof, mj, 2.0)
    assert e_plan < e_mj
    assert figures["cost"] == pytest.approx(e_plan, rel=0.02)
    assert figures["min_jerk"]["cost"] == pytest.approx(e_mj, rel=0.02)


def test_a_plan_the_servos_cannot_follow_fails_before_any_servo_moves() -> None:
    """The plan is checked like a config clip against the servos' ratings: with the arm's
    STS3215s rated (here) at a tenth of a rad/s, the min-effort goto — within the configured
    limits — is refused for its speed, and nothing moves."""
    rig = _Rig("arm")
    jobs = rig.loop.motions.jobs
    assert jobs is not None
    slow = dataclasses.replace(jobs.drives[0].rating, no_load_speed=0.1)
    jobs.drives = tuple(dataclasses.replace(d, rating=slow) for d in jobs.drives)
    s = rig.loop.state
    before = s.ref.copy()
    out = rig.send(Goto({"shoulder": 0.3, "elbow": -0.2}, duration=2.0, profile="min_effort"))
    mid = out.data["motion_id"]
    rig.deliver()
    rig.run.run_for(0.5)
    rec = rig.record(mid)
    assert rec["status"] == "failed"
    assert "min-effort goto of shoulder, elbow: " in rec["reason"]
    assert "rad/s" in rec["reason"]
    np.testing.assert_array_equal(s.ref, before)


def _tool(rig: _Rig) -> np.ndarray:
    s = rig.loop.state
    model = rig.loop.behaviour.model
    assert model is not None
    q = model.q_from({n: float(s.ref[s.index[n]]) for n in s.names})
    out: np.ndarray = frame_pose(model, forward_kinematics(model, q), "tool")[:3, 3]
    return out


def test_a_path_plan_keeps_clear_of_an_obstacle_sent_with_the_request() -> None:
    """The arm's tool from its ready pose to a point 10 cm along y: straight with the rig's own
    obstacles; with a sphere sent in the request across the straight line, the played path
    (FK of the loop's reference, sampled every tick) keeps the sphere's radius plus clearance."""
    rig = _Rig("arm")
    s = rig.loop.state
    ready = rig.loop.behaviour.poses["ready"]
    assert rig.send(Goto(dict(ready), duration=1.5)).accepted
    rig.run.run_for(1.8)
    start_p = _tool(rig)
    goal = (float(start_p[0]), float(start_p[1] + 0.10), float(start_p[2]))
    mid_p = (start_p + np.array(goal)) / 2
    sphere = {"type": "sphere", "centre": [float(x) for x in mid_p], "radius": 0.015,
              "clearance": 0.01, "name": "ball"}  # fmt: skip
    out = rig.send(PlanPath("tool", goal, obstacles=(sphere,)))
    assert out.accepted
    mid = out.data["motion_id"]
    rig.deliver()
    rig.run.step()
    rec = rig.record(mid)
    assert rec["status"] == "started", rec
    assert rec["plan"]["obstacles"] == 3  # the desk, the block and the ball
    nearest = np.inf
    for _ in range(round(float(rec["duration"]) / s.dt) + 10):
        rig.run.step()
        nearest = min(nearest, float(np.linalg.norm(_tool(rig) - mid_p)))
    assert rig.statuses(mid)[-1] == "finished"
    assert nearest >= 0.015 + 0.01 - 1e-3  # the tool kept out of the ball and its clearance
    np.testing.assert_allclose(_tool(rig), goal, atol=1e-3)


def test_a_malformed_obstacle_in_a_plan_request_is_refused_by_field() -> None:
    rig = _Rig("arm")
    info = rig_info(rig.run.rig, rig.loop.behaviour)
    bad = {"type": "plane", "normal": [0.0, 0.0, 0.0], "clearance": 0.01}
    with pytest.raises(RequestRejected, match=r"POST /v1/plan: obstacles\[0\]") as err:
        validate(PlanPath("tool", (0.2, 0.0, 0.1), obstacles=(bad,)), info)
    assert err.value.field == "obstacles"
    assert "POST /v1/plan: obstacles[0]" in err.value.reason


# --- clips sent as text ---------------------------------------------------------------------

STRETCH = (Path(motion_clips.__file__).parent / "stretch.yaml").read_text(encoding="utf-8")


def test_a_cartesian_clip_sent_as_text_is_planned_checked_and_played() -> None:
    """Luxo's stretch clip (Cartesian keys of the head) sent as text: planned in the worker
    (here inline), then blended in and played; the head follows the clip's planned path, as
    the same text planned here independently of the loop says."""
    rig = _Rig()
    s = rig.loop.state
    out = rig.send(ClipText(STRETCH, "stretch.yaml"))
    assert out.accepted
    assert out.reason == "planning"
    mid = out.data["motion_id"]
    planned = rig.held[0].motion
    assert planned is not None
    assert planned.joint_names == ("base_yaw", "shoulder", "elbow", "head")
    rig.deliver()
    rig.run.step()
    assert rig.statuses(mid) == ["planning", "started"]
    assert rig.record(mid)["plan"]["clip"] == "stretch"
    rig.run.run_for(planned.duration + 0.5)
    assert rig.statuses(mid) == ["planning", "started", "finished"]
    idx = [s.index[n] for n in planned.joint_names]
    np.testing.assert_allclose(s.ref[idx], planned.sample(planned.duration)[0], atol=1e-9)


def test_a_clip_text_that_cannot_be_followed_fails_with_its_line_and_figures() -> None:
    rig = _Rig()
    far = STRETCH.replace("shift: [-20 mm, 0, 40 mm]", "shift: [400 mm, 0, 40 mm]")
    mid = rig.send(ClipText(far, "stretch.yaml")).data["motion_id"]
    rig.deliver()
    rig.run.step()
    rec = rig.record(mid)
    assert rec["status"] == "failed"
    line = far.splitlines().index(
        next(x for x in far.splitlines() if "400 mm" in x)
    )  # 0-based: the key's line is at or above it
    found = re.search(r"<api>/stretch\.yaml:(\d+): ", rec["reason"])
    assert found is not None, rec["reason"]
    assert int(found.group(1)) <= line + 1
    assert "head" in rec["reason"]
    assert "mm" in rec["reason"]  # by how much


def test_a_clip_text_is_refused_before_planning_when_malformed() -> None:
    info = LoopService(
        rig_info(
            load_rig((CONFIGS / "luxo.yaml").read_text(), "luxo.yaml"),
            load_behaviour(load_rig((CONFIGS / "luxo.yaml").read_text(), "luxo.yaml")),
        ),
        lambda fmt: "",
    ).info()
    for bad, field in (
        (ClipText("", "x.yaml"), "text"),
        (ClipText(STRETCH, "../../etc/passwd"), "name"),
        (ClipText(STRETCH, "stretch.txt"), "name"),
        (ClipText(STRETCH, "stretch.yaml", speed=9.0), "speed"),
        (ClipText("x" * (MAX_CLIP_TEXT + 1), "big.csv"), "text"),
    ):
        with pytest.raises(RequestRejected, match=f"^{field}: ") as err:
            validate(bad, info)
        assert err.value.field == field


class _Busy:
    """A planner with no room left."""

    def dispatch(self, plan_id: int, job: PlanJob) -> str:
        return "busy: 4 plans already wait; retry when one has started"

    def close(self) -> None:
        pass


def test_a_plan_the_planner_has_no_room_for_is_refused_once() -> None:
    rig = _glide_rig()
    rig.loop.motions.planner = _Busy()
    assert rig.send(Goto({"shoulder": 0.6}, duration=0.3)).accepted
    rig.run.run_for(0.5)
    busy = "busy: 4 plans already wait; retry when one has started"
    out = rig.send(SendEvent("glide"))  # taken, but what it started could not run
    assert not out.accepted
    assert busy in out.reason
    rig.run.step()
    assert _lamp(rig) == "Idle"  # failed(rest), once: the network took it and went back
    failed = [d for k, d in rig.events if k == "motion" and d["status"] == "failed"]
    assert {d["reason"] for d in failed} == {busy}
    assert not [d for k, d in rig.events if k == "dropped"]  # no second failed(rest) to drop
    out = rig.send(Goto({"elbow": 0.3}, duration=1.0, profile="min_effort"))
    assert not out.accepted
    assert out.reason.startswith("busy: ")


# --- from the behaviour ------------------------------------------------------------------

GLIDE = """
        - "Idle -> Gliding on glide: busy := true, plan.goto(rest)"
        - "Gliding -> Idle on finished(rest): busy := false"
        - "Gliding -> Idle on failed(rest): busy := false"
        - "Gliding -> Idle on stop: busy := false, motion.stop(rest)"
"""


def _glide_rig(extra: str = GLIDE) -> _Rig:
    """Luxo with a ``glide`` event: a minimum-effort goto to its rest pose, from the ESM."""
    text = (CONFIGS / "luxo.yaml").read_text()
    text, n = re.subn(r"states: \[Idle, ", "states: [Idle, Gliding, ", text, count=1)
    assert n == 1
    text, n = re.subn(r"client: \[", "client: [glide, ", text, count=1)
    assert n == 1
    marker = '        - "Looking -> Idle on stop: ik.stop(head)"\n'
    assert marker in text
    text = text.replace(marker, marker + extra.lstrip("\n"))
    return _Rig("luxo", text)


def _lamp(rig: _Rig) -> str:
    snap = rig.loop.snapshot().esm
    assert snap is not None
    return snap.states["lamp"]


def test_plan_goto_from_the_behaviour_plans_then_moves_and_raises_finished() -> None:
    rig = _glide_rig()
    s = rig.loop.state
    assert rig.send(Goto({"shoulder": 0.6, "elbow": 0.3}, duration=0.5)).accepted
    rig.run.run_for(0.7)
    assert rig.send(SendEvent("glide")).accepted
    assert _lamp(rig) == "Gliding"
    planning = [d for k, d in rig.events if k == "motion" and d["status"] == "planning"]
    assert [d["motion"] for d in planning] == ["rest"]
    mid = planning[0]["id"]
    rig.run.run_for(0.3)
    assert _lamp(rig) == "Gliding"  # nothing happens until the plan arrives
    rig.deliver()
    rig.run.step()
    assert rig.statuses(mid) == ["planning", "started"]
    assert rig.record(mid)["plan"]["planner"] == "min_effort"
    rig.run.run_for(float(rig.record(mid)["duration"]) + 0.1)
    assert rig.statuses(mid) == ["planning", "started", "finished"]
    assert _lamp(rig) == "Idle"  # finished(rest) took the network back
    rest = rig.loop.behaviour.poses["rest"]
    for n, q in rest.items():
        assert s.ref[s.index[n]] == pytest.approx(q, abs=1e-9)


def test_stop_while_the_behaviour_plans_cancels_it_without_a_failed_fact() -> None:
    rig = _glide_rig()
    assert rig.send(Goto({"shoulder": 0.6}, duration=0.3)).accepted
    rig.run.run_for(0.5)
    assert rig.send(SendEvent("glide")).accepted
    mid = next(d["id"] for k, d in rig.events if k == "motion" and d["status"] == "planning")
    assert rig.send(SendEvent("stop")).accepted
    assert _lamp(rig) == "Idle"
    assert rig.statuses(mid) == ["planning", "cancelled"]
    rig.deliver()
    rig.run.run_for(0.5)
    assert rig.statuses(mid) == ["planning", "cancelled"]
    assert not rig.loop.state.plans
    assert not [e for k, e in rig.events if k == "dropped"]  # no failed(rest) to drop


def test_a_failed_plan_raises_failed_in_the_behaviour() -> None:
    rig = _glide_rig()
    rig.loop.motions.jobs = _FailingJobs()  # type: ignore[assignment]
    assert rig.send(Goto({"shoulder": 0.6}, duration=0.3)).accepted
    rig.run.run_for(0.5)
    assert rig.send(SendEvent("glide")).accepted
    rig.deliver()
    rig.run.step()
    rig.run.step()
    assert _lamp(rig) == "Idle"  # failed(rest)
    failed = [d for k, d in rig.events if k == "motion" and d["status"] == "failed"]
    assert "no trajectory within the torque limits" in failed[-1]["reason"]


class _FailingJobs:
    """Jobs whose plans all fail (the planner's own refusal, as a user would read it)."""

    def goto(self, *args: object) -> PlanJob:
        return PlanJob(no_plan, ("no trajectory within the torque limits (shoulder 0.41 N·m)",))


def test_plan_goto_of_a_clip_and_plan_path_to_an_unknown_target_are_config_errors() -> None:
    with pytest.raises(ConfigError, match=r"plan.goto\(hop\): hop is a clip"):
        _glide_rig(GLIDE.replace("plan.goto(rest)", "plan.goto(hop)"))
    with pytest.raises(ConfigError, match=r"luxo.yaml:\d+: .*no target 'nowhere' in targets:"):
        _glide_rig(
            GLIDE.replace("plan.goto(rest)", "plan.path(head, nowhere)")
            .replace("finished(rest)", "finished(head)")
            .replace("failed(rest)", "failed(head)")
            .replace("motion.stop(rest)", "motion.stop(head)")
        )


# --- the worker process -------------------------------------------------------------------


class _Outcomes:
    """Collects a planner's outcomes; waits for one (bounded)."""

    def __init__(self) -> None:
        self.done: list[PlanDone] = []
        self.cond = threading.Condition()

    def __call__(self, d: PlanDone) -> None:
        with self.cond:
            self.done.append(d)
            self.cond.notify_all()

    def wait(self, n: int, timeout: float = 120.0) -> list[PlanDone]:
        with self.cond:
            assert self.cond.wait_for(lambda: len(self.done) >= n, timeout), self.done
            return list(self.done)


def test_the_worker_process_plans_kills_a_plan_over_its_time_limit_and_plans_again() -> None:
    out = _Outcomes()
    planner = ProcessPlanner(out, time_limit=6.0)
    try:
        names = ("a", "b")
        q0, q1 = np.zeros(2), np.array([0.5, -0.2])
        assert planner.dispatch(1, PlanJob(mj_goto, (names, q0, q1, 2.0), what="goto")) == ""
        assert planner.dispatch(2, PlanJob(slow_plan, (600.0,), what="slow plan")) == ""
        assert planner.dispatch(3, PlanJob(no_plan, ("no way round the box",), what="path")) == ""
        assert planner.dispatch(4, PlanJob(mj_goto, (names, q1, q0, 1.0), what="back")) == ""
        done = {d.plan_id: d for d in out.wait(4)}
        assert done[1].motion is not None
        assert done[1].reason == ""
        np.testing.assert_allclose(done[1].motion.sample(1.0)[0], (q0 + q1) / 2, atol=1e-12)
        assert done[2].motion is None
        assert "no plan within 6 s" in done[2].reason
        assert done[3].motion is None
        assert done[3].reason == "path: no way round the box"
        assert done[4].motion is not None  # a new worker after the killed one
        np.testing.assert_allclose(done[4].motion.sample(1.0)[0], q0, atol=1e-12)
    finally:
        planner.close()


def test_a_full_queue_refuses_and_close_fails_what_waits() -> None:
    out = _Outcomes()
    planner = ProcessPlanner(out, time_limit=60.0, queue_size=1, prewarm=False)
    accepted = 0
    refused = ""
    try:
        # One plan computes (once the planner's thread took it), one waits; then no room.
        for plan_id in range(1, 4):
            refused = planner.dispatch(plan_id, PlanJob(slow_plan, (600.0,), what="slow"))
            if refused:
                break
            accepted += 1
        assert refused.startswith("busy: 1 plans already wait")
        assert accepted in (1, 2)
    finally:
        planner.close()
    done = out.wait(accepted, timeout=30.0)
    assert all(d.motion is None for d in done)
    assert all("the daemon stopped" in d.reason for d in done), done
    assert planner.dispatch(9, PlanJob(no_plan, ("x",))) == "the planner is closed"
