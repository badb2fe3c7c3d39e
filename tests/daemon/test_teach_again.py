"""Teaching again while the last taught clip is shown (daemon/loop_teach.py, "Safety").

The journey (tests/journey/test_teach.py) teaches twice on one daemon: the first session's clip
waits ``planned`` for ``motionctl start`` (120 s) while the user teaches the next one.  A shown
plan moves nothing, so it must not refuse the next session ("a motion runs on these joints"
while the status lists no motion was the limp journey's failure); a plan that *starts by
itself* when it arrives still does.  Luxo under gravity on the real drivers over the simulated
XL330s, in virtual time (:class:`tests.daemon.test_teach.Teaching`); oracles: the loop's motion
records, its plans, the servos' Torque Enable registers and shafts.
"""

from __future__ import annotations

import numpy as np

from motiond.controllers.motion import load_clip_text
from motiond.daemon.loop_state import JointStatus
from motiond.daemon.planner import InlinePlanner, PlanJob
from motiond.daemon.service import Goto, StartPlan, Teach, TeachStop
from tests.daemon.test_teach import DEG, TAUGHT, Teaching


def _torque_on(rig: Teaching, joint: str) -> bool:
    """The simulated servo's Torque Enable (its own register, not the loop's belief)."""
    servo = rig.run.rig.servos[rig.run.rig.joints[joint].servo or ""]
    return rig.run.lines[servo.bus].servo(servo.id).torque_on


def _teach_a_lift(rig: Teaching, name: str) -> int:
    """A limp session moving the taught joints by hand (0.3 rad, -0.2 rad over 1 s, then at
    rest), stopped: the motion id of its clip, once it is ``planned``."""
    assert rig.send(Teach(TAUGHT, "limp")).accepted
    start = rig.q()
    rig.move_by_hand(lambda t: start + np.array([0.3, -0.2]) * min(t, 1.0), 1.5)
    stopped = rig.send(TeachStop(DEG, name))
    assert stopped.accepted, stopped.reason
    rig.release()
    rig.run.ticks(1)  # the inline planner's answer arrives
    motion_id = int(stopped.data["motion_id"])
    assert rig.planned(motion_id)["status"] == "planned"
    return motion_id


def test_a_shown_clip_does_not_refuse_the_next_session_and_stays_startable() -> None:
    rig = Teaching()
    first = _teach_a_lift(rig, "first")
    plan_text = rig.planned(first)["plan"]["text"]
    assert not rig.s.active  # nothing moves: the status lists no motion
    again = rig.send(Teach(TAUGHT, "limp"))
    assert again.accepted, again.reason
    assert all(rig.s.status[rig.s.index[j]] == JointStatus.OFF for j in TAUGHT)
    assert not any(_torque_on(rig, j) for j in TAUGHT)
    # while teaching, the shown clip cannot be started (no move is taken) and stays shown
    refused = rig.send(StartPlan(first))
    assert not refused.accepted
    assert "teaching shoulder, elbow (limp)" in refused.reason
    assert first in rig.s.plans
    here = rig.q()
    rig.move_by_hand(lambda t: here, 1.0)  # held still by hand: a record at rest
    stopped = rig.send(TeachStop(DEG, "second"))
    assert stopped.accepted, stopped.reason
    rig.release()
    rig.run.ticks(1)
    second = int(stopped.data["motion_id"])
    assert rig.planned(second)["status"] == "planned"
    assert rig.planned(first)["status"] == "planned"  # never cancelled
    # the first clip is still startable: blended in from wherever the joints are now
    started = rig.send(StartPlan(first))
    assert started.accepted, started.reason
    assert all(_torque_on(rig, j) for j in TAUGHT)
    rig.run.ticks(rig.run.seconds(float(started.data["duration"]) + 1.0))
    assert rig.planned(first)["status"] == "finished"
    # it ends at the first clip's last key (the shafts; XL330s hold within 2° under gravity)
    clip = load_clip_text(str(plan_text), "first.yaml")
    assert clip.joint_names == TAUGHT
    error = np.abs(rig.shafts() - clip.positions[-1])
    assert np.all(error < 2.0 * DEG), np.degrees(error)


class _HeldPlanner:
    """A planner that takes each job and answers only when :meth:`release` is called (a worker
    still computing), then as the inline planner does."""

    def __init__(self, inline: InlinePlanner) -> None:
        self.inline = inline
        self.held: list[tuple[int, PlanJob]] = []

    def dispatch(self, plan_id: int, job: PlanJob) -> str:
        self.held.append((plan_id, job))
        return ""

    def release(self) -> None:
        for plan_id, job in self.held:
            self.inline.dispatch(plan_id, job)
        self.held.clear()

    def close(self) -> None:
        """Nothing to stop."""


def test_a_plan_that_will_start_by_itself_still_refuses_teaching() -> None:
    rig = Teaching()
    inline = rig.run.loop.motions.planner
    assert isinstance(inline, InlinePlanner)
    held = _HeldPlanner(inline)
    rig.run.loop.motions.planner = held
    head = rig.s.q[rig.s.index["head"]]
    goto = Goto({"head": float(head) + 0.3}, 1.0, "min_effort")  # starts when planned
    planning = rig.send(goto)
    assert planning.accepted, planning.reason
    assert held.held  # still being planned:
    assert not rig.s.active  # nothing moves yet
    busy = rig.send(Teach(("head",), "limp"))
    assert not busy.accepted
    assert "a motion runs on these joints (goto)" in busy.reason
    assert rig.s.status[rig.s.index["head"]] == JointStatus.OK  # nothing half-applied
    assert rig.run.loop.snapshot().teach is None
    held.release()
    rig.run.ticks(1)
    assert [a.label for a in rig.s.active] == ["goto"]
