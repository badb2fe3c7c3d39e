"""The thesis' clips played by the rigs' behaviour networks on the simulated rigs: the real
drivers over the byte-level simulator, whose servos drive the rig's kinematic tree under
gravity (:class:`tests.daemon.physics_run.PhysicsRun`, stepped virtual time).

Each case brings the rig to the clip's first pose (a joint goto, then a settle), sends the
client event (``SendEvent("jump")``), and steps the loop until the network is back in its
resting state: the event must start the clip (the machine in the clip's state), the clip must
run to its end (``finished(jump)`` takes the machine back), and while it plays

* the loop's reference must be the planned clip at the clip's own time (what plays is what
  was planned and checked at load), and
* the measured joints (the simulated shafts) must follow it within a stated bound — the
  servos' own lag under load, deterministic in virtual time;
* for the arm's line and circle, the tool's path error — the forward kinematics of the
  measured joints against the planned path (the forward kinematics of the plan at that time),
  an independent product of the L-3's modified DH transforms (thesis §10.3,
  :mod:`tests.controllers.motion.thesis_chains`) — within a bound.

The figures are printed (``pytest -s``); docs/motion.md quotes them.  The bounds sit above the
measured figures with margin; they are what the servos do, not what the planner promises.
"""

from __future__ import annotations

import json
import math
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from motiond.controllers.local import forward_kinematics, frame_pose
from motiond.controllers.motion.cartesian import PlannedClip
from motiond.controllers.motion.clip import KeyframeClip
from motiond.daemon import cli
from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.service import CommandOutcome, SendEvent
from tests.controllers.motion.thesis_chains import ARM_JOINTS, l3_tool
from tests.daemon.physics_run import FloatArray, PhysicsRun, with_feedforward
from tests.daemon.rig_support import CONFIGS, load

D = math.radians


@dataclass(frozen=True)
class Case:
    """A clip and how its rig's network offers it.

    Attributes:
        rig: the bundled config.
        event: the client event that starts the clip (the clip has the same name).
        machine: the network's machine.
        playing: its state while the clip plays.
        rest: its state before and after (``after``: after, when another).
        bound: [rad] the largest |shaft − reference| allowed on any joint while it plays.
        rms_bound: [rad] the RMS of |shaft − reference| over the clip's joints and ticks.
        before: client events that bring the network to ``rest`` first (the arm's ready).
    """

    rig: str
    event: str
    machine: str
    playing: str
    rest: str
    bound: float
    rms_bound: float
    before: tuple[str, ...] = ()
    after: str | None = None

    @property
    def end(self) -> str:
        """The machine's state once the clip has finished."""
        return self.after or self.rest


CASES = [
    Case("luxo", "jump", "lamp", "Jumping", "Idle", D(12.0), D(3.5)),  # 9.98° / 2.38°
    Case("luxo", "walking", "lamp", "Walking", "Idle", D(12.0), D(3.5)),  # 7.03° / 2.71°
    Case("luxo", "shy", "lamp", "Shy", "Idle", D(12.0), D(3.5)),  # 8.11° / 1.51°
    Case("luxo-feetech", "jump", "lamp", "Jumping", "Idle", D(12.0), D(3.5)),  # 10.01° / 2.35°
    Case("luxo-feetech", "walking", "lamp", "Walking", "Idle", D(12.0), D(3.5)),  # 6.94° / 2.67°
    Case("luxo-feetech", "shy", "lamp", "Shy", "Idle", D(12.0), D(3.5)),  # 8.05° / 1.39°
    Case("hand", "okay", "hand", "ToOkay", "Open", D(8.0), D(4.5), after="Okay"),  # 6.01°/3.21°
    Case("hand", "h_loose", "hand", "Loosening", "Open", D(8), D(4.5), after="Loose"),  # 5.21/1.37
    Case("arm", "line", "arm", "Drawing", "Ready", D(4.5), D(1.5), ("ready",)),  # 2.56° / 0.94°
    Case("arm", "circle", "arm", "Drawing", "Ready", D(5.0), D(1.5), ("ready",)),  # 3.17° / 0.78°
    Case("arm", "pick", "arm", "Picking", "Ready", D(8.0), D(2.0), ("ready",)),  # 6.09° / 1.36°
]
"""Measured (max / RMS over the clip's joints and ticks) in the comments: deterministic."""


class Played:
    """A rig's network and loop on the simulated rig, with events sent as a client would."""

    def __init__(self, rig: str, feedforward: bool = True) -> None:
        config = load(rig)
        self.run = PhysicsRun(with_feedforward(config, feedforward))
        self.loop = self.run.loop
        self.names = self.loop.state.names

    def send(self, label: str) -> CommandOutcome:
        """``SendEvent(label)`` taken in one tick."""
        answer: Future[CommandOutcome] = Future()
        self.loop.take_commands = lambda: [(SendEvent(label), answer)]
        self.run.ticks(1)
        self.loop.take_commands = list
        return answer.result(timeout=0)

    def state(self, machine: str) -> str:
        snap = self.loop.snapshot().esm
        assert snap is not None
        return dict(snap.states)[machine]

    def measured(self) -> FloatArray:
        """The simulated shafts of the loop's joints [rad]."""
        return np.array([self.run.shaft(n) for n in self.names])

    def settle_at(self, pose: dict[str, float], machine: str, rest: str) -> None:
        """A 1.5 s goto to ``pose`` and 1.5 s to settle (the network stays where it is)."""
        self.run.ticks(self.run.seconds(0.5))
        self.run.goto(pose, 1.5)
        self.run.ticks(self.run.seconds(3.0))
        assert self.state(machine) == rest


@dataclass
class Record:
    """One played clip, tick by tick from the tick the event was taken.

    Attributes:
        t: [s] clip time of each tick (0 at the tick that started it).
        reference: (ticks, loop joints) the loop's reference [rad].
        measured: (ticks, loop joints) the simulated shafts [rad].
        planned: (ticks, clip joints) the clip sampled at ``t`` [rad].
        idx: the clip's joints' columns in ``reference`` and ``measured``.
        states: the machine's state after each tick.
    """

    t: FloatArray
    reference: FloatArray
    measured: FloatArray
    planned: FloatArray
    idx: list[int]
    states: list[str]

    def tracking(self) -> FloatArray:
        """|shaft − reference| of the clip's joints [rad], (ticks, clip joints)."""
        err: FloatArray = np.abs(self.measured[:, self.idx] - self.reference[:, self.idx])
        return err


def play(p: Played, case: Case, clip: KeyframeClip) -> Record:
    """Send ``case.event``, then step until the machine leaves the clip's state (at most the
    clip's duration and 3 s)."""
    idx = [p.names.index(j) for j in clip.joint_names]
    out = p.send(case.event)
    assert out.accepted, out.reason
    assert p.state(case.machine) == case.playing
    dt = p.loop.state.dt
    ts, ref, meas = [0.0], [p.loop.state.ref.copy()], [p.measured()]
    states = [case.playing]
    for k in range(1, round((clip.duration + 3.0) / dt)):
        p.run.ticks(1)
        ts.append(k * dt)
        ref.append(p.loop.state.ref.copy())
        meas.append(p.measured())
        states.append(p.state(case.machine))
        if states[-1] != case.playing:
            break
    t = np.array(ts)
    planned = clip.sample_grid(np.minimum(t, clip.duration))[0]
    return Record(t, np.array(ref), np.array(meas), planned, idx, states)


def tool_path_error(p: Played, clip: KeyframeClip, rec: Record) -> FloatArray:
    """|tool(measured joints) − tool(planned joints)| [m] per tick: the L-3's tool point by
    :func:`l3_tool` from the simulated shafts, and from the plan at the clip's time (the
    joints the clip does not move where the plan holds them, at its base pose)."""
    assert isinstance(clip, PlannedClip)
    model = p.loop.behaviour.model
    assert model is not None
    measured = rec.measured[:, [p.names.index(j) for j in ARM_JOINTS]]
    plan = np.tile(clip.base[[model.dof_index(j) for j in ARM_JOINTS]], (rec.t.size, 1))
    for c, name in enumerate(clip.joint_names):
        if name in ARM_JOINTS:
            plan[:, ARM_JOINTS.index(name)] = rec.planned[:, c]
    tool_measured = np.array([l3_tool(row) for row in measured])
    tool_plan = np.array([l3_tool(row) for row in plan])
    error: FloatArray = np.linalg.norm(tool_measured - tool_plan, axis=1)
    return error


def run_case(case: Case, feedforward: bool = True) -> tuple[Played, KeyframeClip, Record]:
    """The rig brought to the clip's first pose (after ``case.before``), the event sent, the
    clip played to its end."""
    p = Played(case.rig, feedforward)
    clip = p.loop.behaviour.clips[case.event]
    for label in case.before:
        assert p.send(label).accepted
        p.run.ticks(p.run.seconds(3.0))
    p.settle_at(start_pose(clip), case.machine, case.rest)
    return p, clip, play(p, case, clip)


def start_pose(clip: KeyframeClip) -> dict[str, float]:
    q0 = clip.sample(0.0)[0]
    return {n: float(x) for n, x in zip(clip.joint_names, q0, strict=True)}


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c.rig}-{c.event}")
def test_the_event_plays_the_clip_to_its_end_within_the_tracking_bound(case: Case) -> None:
    _, clip, rec = run_case(case)
    # finished(clip) took the machine on, at the end of the clip (not before, not long after)
    assert rec.states[-1] == case.end, rec.states[-1]
    assert clip.duration - 0.05 <= rec.t[-1] <= clip.duration + 0.1, (rec.t[-1], clip.duration)
    # what plays is what was planned: the reference is the clip at its own time (the blend-in
    # from the settled start pose is a fraction of a degree)
    drift = np.abs(rec.reference[:, rec.idx] - rec.planned)
    assert float(drift.max()) < D(0.2), float(np.degrees(drift.max()))
    err = rec.tracking()
    worst = int(np.argmax(err.max(axis=0)))
    rms = float(np.sqrt(np.mean(err**2)))
    print(
        f"\n{case.rig} {case.event}: {clip.duration:.2f} s; |shaft - reference| max "
        f"{math.degrees(float(err.max())):.2f}° ({clip.joint_names[worst]}), RMS "
        f"{math.degrees(rms):.2f}°"
    )
    assert float(err.max()) < case.bound
    assert rms < case.rms_bound


PATH_BOUNDS = {"line": (5e-3, 9e-3), "circle": (4e-3, 9e-3)}
"""[m] RMS and max of the arm's tool path error, feedforward on (measured: line 3.46 / 5.87 mm,
circle 2.63 / 5.75 mm — the STS3215s' lag behind a moving reference, which the gravity and
inertia feedforward does not remove: tests/bench/bench_thesis_clips.py has it without)."""


@pytest.mark.parametrize("name", sorted(PATH_BOUNDS))
def test_the_arm_draws_its_line_and_circle_within_the_tool_path_bound(name: str) -> None:
    case = next(c for c in CASES if c.rig == "arm" and c.event == name)
    p, clip, rec = run_case(case)
    error = tool_path_error(p, clip, rec)
    rms, peak = float(np.sqrt(np.mean(error**2))), float(error.max())
    print(f"\narm {name}: tool path error RMS {rms * 1e3:.2f} mm, max {peak * 1e3:.2f} mm")
    bound_rms, bound_max = PATH_BOUNDS[name]
    assert rms < bound_rms
    assert peak < bound_max


def test_the_independent_l3_product_is_the_models_tool_point() -> None:
    """The oracle above against the rig's own kinematics at the ready pose and a few others
    (the forward kinematics the planner's IK uses): they must agree before either is trusted."""
    p = Played("arm")
    model = p.loop.behaviour.model
    assert model is not None
    rng = np.random.default_rng(3)
    for q5 in [np.radians([0.0, -20.0, 60.0, -30.0, 0.0]), *rng.uniform(-1.5, 1.5, (5, 5))]:
        q = np.zeros(model.n)
        for name, x in zip(ARM_JOINTS, q5, strict=True):
            q[model.dof_index(name)] = x
        want = frame_pose(model, forward_kinematics(model, q), "tool")[:3, 3]
        np.testing.assert_allclose(l3_tool(q5), want, atol=1e-12)


def test_stop_ends_a_clip_and_the_lamp_is_idle_with_no_motion_of_its_own() -> None:
    """``stop`` while walking: back to Idle at once, ``busy`` cleared (the network's invariant
    ``lamp != Idle and lamp != Looking and not lamp.busy`` never broken on the way), the lamp
    held where it was stopped — and the next event starts the next clip."""
    p = Played("luxo")
    assert p.send("walking").accepted
    assert p.state("lamp") == "Walking"
    p.run.ticks(p.run.seconds(1.0))
    assert p.send("stop").accepted
    assert p.state("lamp") == "Idle"
    snap = p.loop.snapshot().esm
    assert snap is not None
    assert snap.variables["lamp.busy"] is False
    held = p.loop.state.ref.copy()
    p.run.ticks(p.run.seconds(0.5))
    np.testing.assert_allclose(p.loop.state.ref, held, atol=1e-9)  # nothing plays on
    assert p.send("shy").accepted
    assert p.state("lamp") == "Shy"


def test_the_new_events_are_taken_only_where_the_networks_offer_them() -> None:
    """The arm draws only from Ready; the hand makes a gesture only from Open; a second clip
    event while one plays is refused with the reason, and the first plays on."""
    arm = Played("arm")
    out = arm.send("line")
    assert not out.accepted
    assert "not accepted" in out.reason
    assert arm.state("arm") == "Home"
    hand = Played("hand")
    assert hand.send("okay").accepted
    out = hand.send("h_loose")
    assert not out.accepted
    assert hand.state("hand") == "ToOkay"
    hand.run.ticks(hand.run.seconds(2.5))
    assert hand.state("hand") == "Okay"
    snap = hand.loop.snapshot().esm
    assert snap is not None
    assert snap.variables["hand.ring"] is True
    assert not hand.send("h_loose").accepted  # the ring is let go (open) first
    assert hand.send("open").accepted
    hand.run.ticks(hand.run.seconds(3.0))
    assert hand.state("hand") == "Open"
    # played from the open hand (0°) though it starts at a 10° curl: blended in, it ends where
    # it was planned to
    assert hand.send("h_loose").accepted
    loose = hand.loop.behaviour.clips["h_loose"]
    hand.run.ticks(hand.run.seconds(loose.duration + 1.0))
    assert hand.state("hand") == "Loose"
    idx = [hand.names.index(j) for j in loose.joint_names]
    np.testing.assert_allclose(hand.loop.state.ref[idx], loose.sample(loose.duration)[0], atol=1e-9)
    np.testing.assert_allclose(hand.measured()[idx], loose.sample(loose.duration)[0], atol=D(1.5))


@pytest.mark.parametrize(
    ("name", "moves"),
    [("jump", {"base_z": (0.0, 0.05)}), ("walking", {"base_x": (0.0, 0.12)}),
     ("shy", {"base_x": (-0.03, 0.0), "base_y": (-0.02, 0.0)})],
)  # fmt: skip
def test_the_exported_poses_show_luxo_moving_its_virtual_base(
    name: str, moves: dict[str, tuple[float, float]], tmp_path: Path
) -> None:
    """``motiond export luxo CLIP --joints --poses``: the joint CSV (numpy reads it) has the
    base's columns moving as the clip says, and in the poses JSON the base_yaw frame — the top
    of the base — travels with them while no servo plays them."""
    joints, poses = tmp_path / f"{name}.csv", tmp_path / f"{name}.json"
    config = str(CONFIGS / "luxo.yaml")
    assert cli.main(["export", config, name, "--joints", str(joints), "--poses", str(poses)]) == 0
    table = np.genfromtxt(joints, delimiter=",", names=True)
    doc = json.loads(poses.read_text(encoding="utf-8"))
    top = np.array(doc["position"]["base_yaw"])  # [m] the base_yaw joint's origin
    axis = {"base_x": 0, "base_y": 1, "base_z": 2}
    for joint, (lo, hi) in moves.items():
        assert float(table[joint].min()) == pytest.approx(lo, abs=1e-9)
        assert float(table[joint].max()) == pytest.approx(hi, abs=1e-9)
        rest = 0.03 if joint == "base_z" else 0.0  # base_yaw sits 30 mm up the base
        column = top[:, axis[joint]] - rest
        np.testing.assert_allclose(column, table[joint], atol=1e-12)
    played = load_behaviour(load("luxo")).clips[name]  # the servo joints: the clip it plays
    q = played.sample_grid(table["t"])[0]
    for c, joint in enumerate(played.joint_names):
        np.testing.assert_allclose(table[joint], q[:, c], atol=1e-9)
