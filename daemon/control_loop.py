"""One control tick: read → events → behaviour → motions → feedforward → safety → write → publish.

:class:`ControlLoop` owns the rig while the daemon runs.  It is driven from outside, one
:meth:`ControlLoop.tick` per release of the :class:`~motiond.daemon.scheduler.TickScheduler`,
so tests step it in virtual time and the runner drives it in real time with the same code.

This module holds the tick itself (the stage order, in :meth:`ControlLoop._tick`), the
feedforward and safety stages, and the snapshot.  The loop's parts, each building on the ones
before it:

* :mod:`~motiond.daemon.loop_core` — the state, gathering it from the buses, events and faults;
  the per-joint states (:class:`JointStatus`) and their reactions;
* :mod:`~motiond.daemon.loop_motions` — the active motions: start, sample, finish, cancel;
* :mod:`~motiond.daemon.loop_cartesian` — Cartesian targets through IK (goto and tracking);
* :mod:`~motiond.daemon.loop_shutdown` — the exit sequence (park, then torque off or hold);
* :mod:`~motiond.daemon.loop_faults` — faults (joints, supply, ports) and the reactions
  (reboot and re-arm, disable, e-stop);
* :mod:`~motiond.daemon.loop_commands` — the API's commands;
* :mod:`~motiond.daemon.loop_behaviour` — the behaviour network's step and its outputs.
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np

from motiond.controllers.esm import Engine
from motiond.controllers.local import inverse_dynamics
from motiond.controllers.motion.tracking import CartesianTracker, with_joint_bounds
from motiond.daemon.behaviour import RigBehaviour
from motiond.daemon.kinds import JointStatusName
from motiond.daemon.loop_behaviour import LoopBehaviour
from motiond.daemon.loop_cartesian import LoopCartesian
from motiond.daemon.loop_commands import LoopCommands
from motiond.daemon.loop_core import ActiveMotion as ActiveMotionState
from motiond.daemon.loop_core import (
    FloatArray,
    JointStatus,
    LoopCore,
    LoopEvent,
    LoopState,
    finite_or_none,
)
from motiond.daemon.loop_faults import LoopFaults
from motiond.daemon.loop_motions import LoopMotions
from motiond.daemon.loop_shutdown import LoopShutdown
from motiond.daemon.safety import derating, shape_commands
from motiond.daemon.scheduler import Release
from motiond.daemon.telemetry import (
    ActiveFault,
    ActiveMotion,
    BusCounters,
    EsmState,
    EsmValue,
    JointState,
    LoopTiming,
    Status,
    Tracking,
)

__all__ = ["ControlLoop", "JointStatus", "LoopEvent", "LoopState"]


class ControlLoop(
    LoopBehaviour, LoopCommands, LoopFaults, LoopShutdown, LoopCartesian, LoopMotions, LoopCore
):
    """The control loop of one rig.

    Args:
        rig: the validated config.
        buses: the rig's buses, opened, verified, configured and armed (see
            :mod:`motiond.daemon.startup`).
        now: the monotonic clock [s] (stage timings).
        log_event: appends to the event log (``tick, time, kind, data``); default: drop.
    """

    # --- construction ----------------------------------------------------------------------------

    def attach_behaviour(self, behaviour: RigBehaviour) -> None:
        """Use ``behaviour``'s clips and poses, and run its network (if any) every tick."""
        self.behaviour = behaviour
        self.engine = Engine(behaviour.network) if behaviour.network is not None else None
        model = behaviour.model
        if model is not None:
            self._dof = np.array([model.dof_index(n) for n in self.names], dtype=np.intp)
            self._virtual = tuple(n for n in model.dof_names if n not in self._index)
            self._qm = np.zeros(model.n)
            self._qdm = np.zeros(model.n)
            self._qddm = np.zeros(model.n)
            for name in self._virtual:  # virtual joints rest at their home position
                j = self.rig.joints.get(name)
                self._qm[model.dof_index(name)] = j.home if j is not None else 0.0
            self.feedforward_model = self._inverse_dynamics
            # IK for Cartesian targets stays within the soft limits (virtual joints keep theirs)
            self._ik_model = with_joint_bounds(model, self._motion_limits)

    def _inverse_dynamics(
        self, q: FloatArray, qd: FloatArray, qdd: FloatArray, out: FloatArray
    ) -> None:
        """τ_ff of the actuated joints: RNEA with gravity and passive torques at the reference."""
        model = self.behaviour.model
        assert model is not None
        self._qm[self._dof] = q
        self._qdm[self._dof] = qd
        self._qddm[self._dof] = qdd
        tau = inverse_dynamics(model, self._qm, self._qdm, self._qddm)
        out[:] = tau[self._dof]

    # --- start -----------------------------------------------------------------------------------

    def arm_from_present(self, t: float) -> None:
        """Take the present pose as hold, reference and last command (goal := present)."""
        self.buses.read(t, slow=True)
        self._update_state(t)
        np.copyto(self.hold, self.q)
        np.copyto(self.ref, self.q)
        np.copyto(self.command_prev, self.q)
        np.copyto(self.command, self.q)
        self.time = t

    # --- one tick --------------------------------------------------------------------------------

    def tick(self, release: Release) -> None:
        """Run one tick released at ``release`` (see the module docstring); a tick that raises
        still counts."""
        try:
            self._tick(release)
        finally:
            self.tick_count += 1

    def _tick(self, release: Release) -> None:
        t = release.actual
        self.time = t
        t0 = self.stage_clock()
        slow = self._force_slow or self.tick_count % self._status_every == 0
        self._force_slow = False
        self._slow_now = slow
        lost = self.buses.read(t, slow)
        t1 = self.stage_clock()
        for b in lost:
            self._bus_lost(b, t)
        self._update_state(t)
        self._faults(t)
        self._commands(t)
        self._behaviour_step(t)
        self._motions(t)
        self.feedforward_model(self.ref, self.ref_v, self.ref_a, self.feedforward)
        self._safety(t)
        t2 = self.stage_clock()
        for b in self.buses.write(self.command, self.command_effort, self.status):
            self._bus_lost(b, t)
        self._nonfinite_guard(t)  # the write guard's reaction: hold, cancel, fault
        t3 = self.stage_clock()
        self._retry_lost(t)
        self._shutdown_progress(t)
        if self.tick_count % self._timing_every == 0:
            self._timing_dict = self.timing.summary().as_dict()
        if self.tick_count % self._publish_every == 0 or self.state is LoopState.STOPPED:
            self.publish(self.snapshot())
        self.events.clear()
        t4 = self.stage_clock()
        self.timing.record(
            release.scheduled, release.lateness, t1 - t0, t2 - t1, t3 - t2, t4 - t0, release.missed
        )

    def _safety(self, t: float) -> None:
        """The safety stage: the reference and feedforward shaped into this tick's command
        (``command``, ``command_effort``) by the derating and the joint limits; the effort
        bounded by ``feedforward.max_offset`` and faded in; joints that are not ok hold their
        last command with no effort."""
        if self._slow_now:  # temperatures and voltages change with the slow read only
            derating(self.temperature, self.voltage, self.rig.safety, self.limits, self.derate)
        # Joints that cannot follow hold their last command.
        frozen = self._frozen
        np.not_equal(self.status, JointStatus.OK, out=frozen)
        np.copyto(self.ref, self.command_prev, where=frozen)
        shape_commands(
            self.ref,
            self.command_prev,
            self.feedforward,
            self.limits,
            self.derate,
            self.dt,
            self.command,
            self.command_effort,
        )
        lim = self.feedforward_limit
        np.minimum(self.command_effort, lim, out=self.command_effort)
        np.negative(lim, out=self._neg_limit)
        np.maximum(self.command_effort, self._neg_limit, out=self.command_effort)
        fade = self.feedforward_ramp
        fade += self._ramp_step
        np.minimum(fade, 1.0, out=fade)
        np.copyto(fade, 0.0, where=frozen)
        self.command_effort *= fade
        if not self.feedforward_enabled:
            self.command_effort.fill(0.0)
        np.copyto(self.command, self.command_prev, where=frozen)
        np.copyto(self.command_effort, 0.0, where=frozen)
        np.copyto(self.command_prev, self.command)

    # --- snapshot --------------------------------------------------------------------------------

    def _active_faults(self) -> list[ActiveFault]:
        """The faults in force now: every joint not ok (or off on request), and an e-stop."""
        out: list[ActiveFault] = []
        for i, name in enumerate(self.names):
            status = JointStatus(self.status[i])
            nonfinite = bool(self._nonfinite_open[i])
            if status in (JointStatus.OK, JointStatus.OFF) and not nonfinite:
                continue
            servo = self.joints[i].servo
            assert servo is not None
            s = self.rig.servos[servo]
            out.append(
                ActiveFault(
                    joint=name,
                    status=_STATUS_NAMES[status],
                    # it holds: its last command was not finite
                    fault="non_finite" if nonfinite else None,
                    servo_id=s.id,
                    bus=s.bus,
                    hardware_error=int(self.hardware_error[i]) or None,
                    # its reboot waits for the supply to be back
                    waiting_for=(
                        "supply"
                        if status is JointStatus.REBOOTING and self._health[i].waiting_for_supply
                        else None
                    ),
                )
            )
        if self.state is LoopState.ESTOP:
            out.append(ActiveFault(fault="estop"))
        return out

    def snapshot(self) -> Status:
        """The state as the typed snapshot clients read (allocates: called at the telemetry
        rate)."""
        q, qd, effort = self.q.tolist(), self.qd.tolist(), self.effort.tolist()
        goal, ref, ff = self.command.tolist(), self.ref.tolist(), self.command_effort.tolist()
        temperature, voltage, age = (
            self.temperature.tolist(),
            self.voltage.tolist(),
            self.age.tolist(),
        )
        derate, status = self.derate.tolist(), self.status.tolist()
        joints = {
            name: JointState(
                position=q[i],
                velocity=qd[i],
                effort=effort[i],
                goal=goal[i],
                reference=ref[i],
                feedforward=ff[i],
                temperature=finite_or_none(temperature[i]),
                voltage=finite_or_none(voltage[i]),
                age=finite_or_none(age[i]),
                status=_STATUS_NAMES[status[i]],
                derate=derate[i],
            )
            for i, name in enumerate(self.names)
        }
        esm = self._esm_result
        return Status(
            rig=self.rig.name,
            tick=self.tick_count,
            time=self.time,
            state=self.state.value,
            estop=self.state is LoopState.ESTOP,
            torque=bool(np.any(self.status == JointStatus.OK)),
            joints=joints,
            motions=[self._motion_entry(a) for a in self._active],
            timing=self._timing,
            faults=self._active_faults(),
            esm=(
                EsmState(
                    tick=esm.snapshot.tick,
                    states=dict(esm.snapshot.states),
                    variables={k: _jsonable(v) for k, v in esm.snapshot.variables.items()},
                )
                if esm is not None
                else None
            ),
            buses={
                name: BusCounters.model_validate(counters)
                for name, counters in self.buses.counters().items()
            },
        )

    @property
    def _timing(self) -> LoopTiming:
        """The timing statistics as last summarised (every half second), typed once each."""
        summary = self._timing_dict
        typed = self._timing_typed
        if typed is None or typed[0] is not summary:
            typed = (summary, LoopTiming.model_validate(summary))
            self._timing_typed = typed
        return typed[1]

    _timing_typed: tuple[dict[str, Any], LoopTiming] | None = None

    def _motion_entry(self, a: ActiveMotionState) -> ActiveMotion:
        return ActiveMotion(
            id=a.id,
            motion=a.label,
            joints=[self.names[i] for i in a.idx],
            elapsed=self.time - a.start,
            # None: no end of its own (tracking, loops)
            duration=finite_or_none(a.motion.duration),
            tracking=None if a.tracker is None else _tracking_entry(a.tracker),
        )


def _tracking_entry(tracker: CartesianTracker) -> Tracking:
    report = tracker.report()
    return Tracking(
        frame=report.frame,
        status=report.status.value,
        error=finite_or_none(report.position_error),
        target=[float(x) for x in tracker.goal],
        reason=report.reason or None,
    )


_STATUS_NAMES: dict[int, JointStatusName] = {
    int(s): cast("JointStatusName", s.name.lower()) for s in JointStatus
}
"""A joint status's name as published, by its value."""


def _jsonable(v: object) -> EsmValue:
    return v if isinstance(v, (bool, int, float, str)) or v is None else str(v)
