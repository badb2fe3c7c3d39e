"""The safety stage's feedforward fade-in and its frozen joints, and the shutdown's joint
statuses: the cases the mutation run (tests/bench/mutation_run.py) found unchecked.

Oracles: docs/configuration.md's ``feedforward.ramp`` — "a joint's feedforward fades in over
this long after it is armed", linear, so after k ticks of dt the effort is
τ·min(k·dt/ramp, 1), and ``ramp: 0`` (allowed: minimum 0 s) applies it at once; the loop's rule
that a joint that is not ok holds its last command with no effort (docs/operations.md); and
the exit path "torque off" after which every joint that was driven reads ``off``.  A second
``Shutdown`` during the park changes nothing: the park goes on and ends the sequence at its
``park_duration`` (loop_shutdown.py:54-55, a path the shutdown's fast set never ran at seed 26);
a park longer than ``shutdown.timeout`` ends at the timeout's very tick in torque off, even with
``then: hold`` (:83, :87, :92; no test had reached the timeout).  The derating factor is the
closed form of docs/configuration.md's ``safety`` table — linear from 1 at ``derate`` to
``derate_floor`` at ``shutdown``, for temperature and low voltage, the smaller of the two, NaN
not derating — also on threshold pairs whose span is not the defaults' (safety.py:57-58, seed
28); and the shaped goal and effort match their closed form per joint (safety.py:99-111).

The stage tests drive the real :class:`SafetyStage` of a luxo loop brought up on ideal buses,
with a feedforward set by hand well inside every clamp, so the fade is all that shapes it.
"""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import Future
from typing import Literal

import numpy as np
import numpy.typing as npt
import pytest

from motiond.daemon.control_loop import JointStatus, LoopPhase
from motiond.daemon.loop_state import LoopState
from motiond.daemon.safety import JointArrays, derating
from motiond.daemon.scheduler import TickScheduler
from motiond.daemon.service import Command, CommandOutcome, Shutdown
from tests.daemon.rig_support import Running, load, start


def with_feedforward(ramp: float) -> Running:
    """luxo with the feedforward enabled and faded in over ``ramp`` [s], brought up."""
    rig = load("luxo")
    ff = dataclasses.replace(rig.feedforward, enabled=True, ramp=ramp)
    return start(dataclasses.replace(rig, feedforward=ff))


def inside_every_clamp(s: LoopState) -> npt.NDArray[np.float64]:
    """A feedforward [N·m] of alternating sign at a tenth of the smallest clamp per joint."""
    torque = np.array([j.limits.torque for j in s.joints])
    bound = np.minimum(torque * s.derate, s.feedforward_limit)
    assert np.all(bound > 0.0)
    sign = np.array([(-1.0) ** k for k in range(len(bound))])
    out: npt.NDArray[np.float64] = 0.1 * bound * sign
    return out


def armed(run: Running) -> LoopState:
    """The loop's state with every joint ok, the fade at zero (just armed) and no slow read."""
    s = run.loop.state
    s.status[:] = JointStatus.OK
    s.feedforward_ramp[:] = 0.0
    s.slow = False
    s.ref[:] = s.command_prev  # hold still: the command is not what is under test
    return s


def logged(run: Running) -> list[tuple[int, str, dict[str, object]]]:
    """The loop's events from now on, as (tick, kind, data)."""
    log: list[tuple[int, str, dict[str, object]]] = []

    def keep(tick: int, t: float, kind: str, data: object) -> int:
        log.append((tick, kind, dict(data)))  # type: ignore[call-overload]
        return 0

    run.loop.log_event = keep
    return log


@pytest.mark.parametrize("ramp", [0.5, 0.1, 0.0123])
def test_the_feedforward_fades_in_linearly_over_the_ramp(ramp: float) -> None:
    run = with_feedforward(ramp)
    s = armed(run)
    tau = inside_every_clamp(s)
    ticks = int(np.ceil(ramp / s.dt)) + 3
    for k in range(1, ticks + 1):
        s.feedforward[:] = tau
        run.loop.safety.step()
        fade = min(k * s.dt / ramp, 1.0)
        np.testing.assert_allclose(s.command_effort, tau * fade, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(s.command_effort, tau, rtol=1e-12)  # fully in after the ramp


def test_a_zero_ramp_applies_the_feedforward_at_once() -> None:
    run = with_feedforward(0.0)  # a valid config (minimum 0 s): no division by it
    s = armed(run)
    tau = inside_every_clamp(s)
    s.feedforward[:] = tau
    run.loop.safety.step()
    np.testing.assert_allclose(s.command_effort, tau, rtol=1e-12)


@pytest.mark.parametrize(
    "status",
    [JointStatus.STALE, JointStatus.REBOOTING, JointStatus.DISABLED, JointStatus.LOST],
)
def test_a_joint_that_is_not_ok_holds_its_command_with_no_effort(status: JointStatus) -> None:
    run = with_feedforward(0.0)
    s = armed(run)
    tau = inside_every_clamp(s)
    held = s.command_prev.copy()
    s.status[1] = status
    s.ref[:] = held + 0.001  # everyone is asked to move a little
    s.feedforward[:] = tau
    run.loop.safety.step()
    assert s.command_effort[1] == 0.0  # exactly nothing, whatever the feedforward wants
    assert s.command[1] == held[1]  # held
    others = np.arange(len(tau)) != 1
    np.testing.assert_allclose(s.command_effort[others], tau[others], rtol=1e-12)
    assert np.all(s.command[others] > held[others])  # the others follow their reference


def test_a_joint_ok_again_after_a_fault_fades_its_feedforward_in_from_zero() -> None:
    """A joint that was not ok (its feedforward faded out) and is re-armed fades in again as
    a joint just armed does: τ·min(k·dt/ramp, 1) from its re-arm, never against τ."""
    ramp = 0.1
    run = with_feedforward(ramp)
    s = armed(run)
    tau = inside_every_clamp(s)
    for _ in range(int(np.ceil(ramp / s.dt)) + 2):  # fully in
        s.feedforward[:] = tau
        run.loop.safety.step()
    s.status[1] = JointStatus.REBOOTING
    for _ in range(3):
        s.feedforward[:] = tau
        run.loop.safety.step()
        assert s.command_effort[1] == 0.0
    s.status[1] = JointStatus.OK  # re-armed
    for k in range(1, int(np.ceil(ramp / s.dt)) + 3):
        s.feedforward[:] = tau
        run.loop.safety.step()
        fade = min(k * s.dt / ramp, 1.0)
        assert s.command_effort[1] == pytest.approx(tau[1] * fade, rel=1e-9)
        assert s.command_effort[1] * tau[1] > 0.0


Then = Literal["torque_off", "hold"]


def shut_down(then: Then) -> Running:
    """luxo with ``shutdown.then: then``, stopped by a Shutdown and run until it has parked."""
    rig = load("luxo")
    run = start(dataclasses.replace(rig, shutdown=dataclasses.replace(rig.shutdown, then=then)))
    run.run_for(0.1)
    future: Future[CommandOutcome] = Future()
    pending: list[tuple[Command, Future[CommandOutcome]]] = [(Shutdown(), future)]

    def take() -> list[tuple[Command, Future[CommandOutcome]]]:
        out = list(pending)
        pending.clear()
        return out

    run.loop.take_commands = take
    run.step()
    assert future.result(timeout=0).accepted
    run.run_for(run.rig.shutdown.park_duration + 0.2)
    assert run.loop.state.phase is LoopPhase.STOPPED
    return run


def test_after_a_torque_off_exit_every_joint_reads_off() -> None:
    run = shut_down("torque_off")
    assert not run.buses["main"].torque_on.any()
    statuses = [JointStatus(int(v)) for v in run.loop.state.status]
    assert statuses == [JointStatus.OFF] * len(run.loop.state.names)


def test_after_a_holding_exit_every_joint_is_still_ok() -> None:
    run = shut_down("hold")
    assert run.buses["main"].torque_on.all()
    assert np.all(run.loop.state.status == JointStatus.OK)


def test_an_emergency_stop_turns_ok_joints_off_and_keeps_the_faulted_ones_named() -> None:
    # The runner's last resort (a second stop request, an exception during the shutdown):
    # torque off at once.  The joint statuses (daemon/loop_state.py): ``off`` is torque off on
    # request, so an ok joint reads off; ``disabled`` and ``lost`` keep saying why the joint was
    # out (only Reset, or the port coming back, re-arms them) — as after a torque-off exit.
    run = start(load("luxo"))
    run.run_for(0.1)
    s = run.loop.state
    assert np.all(s.status == JointStatus.OK)
    s.status[1] = JointStatus.DISABLED
    s.status[2] = JointStatus.LOST
    run.loop.emergency_stop_now("SIGINT (repeated: park skipped)")
    assert not run.buses["main"].torque_on.any()
    assert s.phase is LoopPhase.STOPPED
    assert s.stop_reason == "SIGINT (repeated: park skipped)"
    want = [JointStatus.OFF] * len(s.names)
    want[1], want[2] = JointStatus.DISABLED, JointStatus.LOST
    assert [JointStatus(int(v)) for v in s.status] == want


def test_a_second_shutdown_during_the_park_changes_nothing() -> None:
    """A ``Shutdown`` while the rig parks (a client asking again) is accepted but changes
    nothing: the park started by the first goes on — not cancelled and started afresh from
    wherever the joints are, which would move the end of the sequence (and its
    ``shutdown.timeout``) later — and the rig stops when that park is done, at its
    ``park_duration`` (docs/operations.md: park, then torque off, within ``shutdown.timeout``)."""
    # seed 26 (fast-set gap): loop_shutdown.py:54-55, a request while parking returns
    run = start(load("luxo"))
    run.run_for(0.1)
    log = logged(run)
    s = run.loop.state
    first = run.send(Shutdown())
    assert first.accepted
    started = s.tick_count
    deadline = s.shutdown_deadline
    run.run_for(0.5)
    again = run.send(Shutdown())
    assert again.accepted, again.reason
    assert s.shutdown_deadline == deadline
    rate = run.rig.loop.rate
    run.run_for(run.rig.shutdown.park_duration)
    assert s.phase is LoopPhase.STOPPED
    states = [str(d["state"]) for _, kind, d in log if kind == "state"]
    assert states == ["parking", "stopped"], log
    motions = [(d["motion"], d["status"]) for _, kind, d in log if kind == "motion"]
    assert motions == [("park", "started"), ("park", "finished")], motions
    [stopped_at] = [k for k, kind, d in log if kind == "state" and d["state"] == "stopped"]
    park_ticks = run.rig.shutdown.park_duration * rate
    assert started + park_ticks - 1 <= stopped_at <= started + park_ticks + 2, (started, stopped_at)
    for name, goal in run.rig.shutdown.park.items():
        assert run.joint_position(name) == pytest.approx(goal, abs=1e-3), name


@pytest.mark.parametrize(("timeout", "ticks"), [(0.5, 128), (0.5 + 1 / 512, 129)])
@pytest.mark.parametrize("then", ["hold", "torque_off"])
def test_a_park_longer_than_the_shutdown_timeout_ends_in_torque_off_at_the_timeout(
    then: Then, timeout: float, ticks: int
) -> None:
    """docs/operations.md: the exit sequence parks, then turns torque off or holds, within
    ``shutdown.timeout``: "on expiry torque off regardless" — even with ``then: hold``.  A
    park of 1.5 s with a timeout of 0.5 s: the sequence ends at the timeout — at 256 Hz from
    t = 1 s (a period of 1/256 s, exact in binary) the very tick 128 after the request —
    with every servo limp and the outcome ``torque off (shutdown timed out)``; a timeout half
    a tick longer (0.5 s + 1/512 s, between two ticks) ends it at the first tick past it, 129."""
    # seed 26 (fast-set gap): loop_shutdown.py:83 't >= s.shutdown_deadline', :87, :92;
    # seed 28: :83 '>=' -> '==' (a deadline between two ticks is never met exactly)
    rig = load("luxo")
    rig = dataclasses.replace(
        rig,
        loop=dataclasses.replace(rig.loop, rate=256.0),
        shutdown=dataclasses.replace(rig.shutdown, then=then, timeout=timeout),
    )
    assert rig.shutdown.park_duration > rig.shutdown.timeout
    run = start(rig)
    assert run.clock.now() < 1.0
    run.scheduler = TickScheduler(rig.loop.period, run.clock.now, run.clock.advance_to, 1.0)
    run.run_for(0.2)
    log = logged(run)
    asked = run.loop.state.tick_count
    assert run.send(Shutdown()).accepted
    run.run_for(1.0)
    [(tick, stopped)] = [
        (k, d) for k, kind, d in log if kind == "state" and d["state"] == "stopped"
    ]
    assert tick == asked + ticks, (asked, tick)
    assert stopped == {
        "state": "stopped",
        "reason": "shutdown command",
        "outcome": "torque off (shutdown timed out)",
    }
    assert not run.buses["main"].torque_on.any()
    assert np.all(run.loop.state.status == JointStatus.OFF)


def _linear_derate(x: float, full: float, floor_at: float, floor: float) -> float:
    """docs/configuration.md's derating, in closed form: 1 up to ``full``, shrinking linearly
    to ``floor`` at ``floor_at`` and staying there past it (``full`` < ``floor_at`` for
    temperature; for low voltage pass both negated)."""
    frac = min(max((x - full) / (floor_at - full), 0.0), 1.0)
    return 1.0 + (floor - 1.0) * frac


@pytest.mark.parametrize(
    ("t_derate", "t_shutdown", "v_derate", "v_shutdown"),
    [
        (60.0, 70.0, 4.5, 4.0),  # the defaults
        (30.0, 70.0, 11.0, 5.0),  # spans (40 K, 6 V) larger than the lower thresholds
        (45.0, 80.0, 7.0, 3.2),
    ],
)
def test_the_derating_is_linear_between_each_threshold_pair(
    t_derate: float, t_shutdown: float, v_derate: float, v_shutdown: float
) -> None:
    """The derating factor is 1 below ``temperature.derate`` (above ``voltage.derate_below``),
    ``derate_floor`` at and past ``shutdown`` (``shutdown_below``), linear between, the smaller
    of the temperature's and the voltage's; an unread value (NaN) does not derate.

    Oracle: docs/configuration.md's ``safety`` table — "above ``derate`` the joint's velocity
    and torque limits shrink linearly to ``derate_floor`` at ``shutdown`` … the same for low
    supply" — as the closed form :func:`_linear_derate`, on threshold pairs whose span is
    not the difference of anything else (40 K from 30 °C to 70 °C, 6 V from 11 V to 5 V)."""
    # seed 28: safety.py:57 't_span = shutdown - derate' -> 'shutdown % derate' (the same
    # 10 K on the defaults, 70 % 60); its voltage twin at :58
    rig = load("luxo")
    floor = 0.3
    safety = dataclasses.replace(
        rig.safety,
        temperature_derate=t_derate,
        temperature_shutdown=t_shutdown,
        voltage_low_derate=v_derate,
        voltage_low_shutdown=v_shutdown,
        derate_floor=floor,
    )
    temps = [t_derate - 5.0, t_derate, 0.75 * t_derate + 0.25 * t_shutdown]
    temps += [(t_derate + t_shutdown) / 2, t_shutdown, t_shutdown + 3.0, math.nan]
    volts = [v_derate + 0.5, v_derate, 0.7 * v_derate + 0.3 * v_shutdown]
    volts += [(v_derate + v_shutdown) / 2, v_shutdown, v_shutdown - 0.2, math.nan]
    pairs = [(t, v) for t in temps for v in volts]
    joints = tuple(rig.joints[n] for n in rig.joints if rig.joints[n].servo is not None)
    limits = JointArrays((joints[0],) * len(pairs))
    out = np.zeros(len(pairs))
    derating(np.array([t for t, _ in pairs]), np.array([v for _, v in pairs]), safety, limits, out)
    for k, (t, v) in enumerate(pairs):
        by_t = 1.0 if math.isnan(t) else _linear_derate(t, t_derate, t_shutdown, floor)
        by_v = 1.0 if math.isnan(v) else _linear_derate(-v, -v_derate, -v_shutdown, floor)
        assert out[k] == pytest.approx(min(by_t, by_v), abs=1e-12), (t, v)


def test_the_shaped_command_is_the_clamped_rate_limited_reference_in_closed_form() -> None:
    """Each tick's goal is the reference clipped to the soft limits, moved from the previous
    command by at most ``velocity · derate · dt``, and clipped to the soft limits again; the
    effort is the feedforward clipped to ``± torque · derate`` — element by element, on
    random references, previous commands, feedforwards and derating factors (fixed seed),
    many of them past a limit (a previous command past a soft limit: the pose a joint was
    armed at).

    Oracle: docs/configuration.md's joint ``limits`` and ``safety`` derating (velocity and
    torque limits scaled by the factor), as the closed form written out here per joint."""
    # wave 3 read-through: safety.py:99-111 (each clip's bounds, the step's factors)
    from motiond.daemon.safety import shape_commands

    rig = load("luxo")
    joints = tuple(j for j in rig.joints.values() if j.servo is not None)
    rng = np.random.default_rng(28)
    n = 400
    chosen = tuple(joints[k] for k in rng.integers(0, len(joints), n))
    limits = JointArrays(chosen)
    lo, hi = limits.lower, limits.upper
    span = hi - lo
    reference = lo - 0.2 * span + 1.4 * span * rng.random(n)
    previous = lo - 0.1 * span + 1.2 * span * rng.random(n)  # some past a limit (a start pose)
    derate = rng.choice([0.3, 0.55, 1.0], n)
    dt = 0.005
    torque = limits.torque
    feedforward = (rng.random(n) - 0.5) * 3.0 * torque
    command, effort = np.zeros(n), np.zeros(n)
    shape_commands(reference, previous, feedforward, limits, derate, dt, command, effort)
    for k in range(n):
        step = chosen[k].limits.velocity * derate[k] * dt
        wanted = min(max(reference[k], lo[k]), hi[k])
        moved = previous[k] + min(max(wanted - previous[k], -step), step)
        assert command[k] == pytest.approx(min(max(moved, lo[k]), hi[k]), abs=1e-12), k
        bound = chosen[k].limits.torque * derate[k]
        assert effort[k] == pytest.approx(min(max(feedforward[k], -bound), bound), abs=1e-12), k
    assert np.any(np.abs(command - previous) >= 0.99 * limits.velocity * derate * dt)  # limited
    assert np.any(np.abs(effort) < np.abs(feedforward))  # clipped
