"""The publish stage: the typed snapshot clients read, at the telemetry rate.

:class:`PublishStage` builds a :class:`~motiond.daemon.telemetry.Status` from the loop's state
every ``loop.rate / loop.telemetry_rate`` ticks (and when the loop stops) and hands it to the
service (``publish``); between snapshots a tick allocates nothing here.  The timing statistics
are summarised twice a second.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar, cast

import numpy as np

from motiond.controllers.motion.tracking import CartesianTracker
from motiond.daemon.bus_io import BusGroup
from motiond.daemon.kinds import JointStatusName
from motiond.daemon.loop_state import ActiveMotion as ActiveMotionState
from motiond.daemon.loop_state import JointStatus, LoopPhase, LoopState, finite_or_none
from motiond.daemon.telemetry import (
    ActiveFault,
    ActiveMotion,
    BusCounters,
    EsmState,
    EsmValue,
    JointState,
    LoopTiming,
    Status,
    TeachState,
    Tracking,
)
from motiond.daemon.timing import TimingStats

__all__ = ["PublishStage"]


def _drop(snapshot: Status) -> None:
    """No listener: the snapshot is dropped."""


class PublishStage:
    """The loop's snapshot and its publication.

    Args:
        state: the loop's state.
        buses: the rig's buses (their counters).
        timing: the loop's timing statistics.

    Attributes:
        publish: where snapshots go (default: dropped; the runner sets the service's).
    """

    reads: ClassVar[frozenset[str]] = frozenset(
        {"names", "joints", "rig", "status", "health", "nonfinite_open", "hardware_error",
         "phase", "q", "qd", "effort", "command", "ref", "command_effort", "temperature",
         "voltage", "age", "derate", "tick_count", "time", "active", "esm_result", "teach"}
    )  # fmt: skip
    writes: ClassVar[frozenset[str]] = frozenset({"events"})

    def __init__(self, state: LoopState, buses: BusGroup, timing: TimingStats) -> None:
        self.state = state
        self.buses = buses
        self.timing = timing
        self.publish: Callable[[Status], None] = _drop
        rate = state.rig.loop.rate
        self._publish_every = max(1, round(rate / state.rig.loop.telemetry_rate))
        self._timing_every = max(1, round(rate / 2.0))
        self._timing_dict: dict[str, Any] = timing.summary().as_dict()
        self._timing_typed: tuple[dict[str, Any], LoopTiming] | None = None

    def step(self) -> None:
        """Summarise the timing (twice a second), publish a snapshot (at the telemetry rate,
        and when the loop has stopped), and clear this tick's events."""
        s = self.state
        if s.tick_count % self._timing_every == 0:
            self._timing_dict = self.timing.summary().as_dict()
        if s.tick_count % self._publish_every == 0 or s.phase is LoopPhase.STOPPED:
            self.publish(self.snapshot())
        s.events.clear()

    def _active_faults(self) -> list[ActiveFault]:
        """The faults in force now: every joint not ok (or off on request), and an e-stop."""
        s = self.state
        out: list[ActiveFault] = []
        for i, name in enumerate(s.names):
            status = JointStatus(s.status[i])
            nonfinite = bool(s.nonfinite_open[i])
            if status in (JointStatus.OK, JointStatus.OFF) and not nonfinite:
                continue
            servo = s.joints[i].servo
            assert servo is not None
            servo_cfg = s.rig.servos[servo]
            out.append(
                ActiveFault(
                    joint=name,
                    status=_STATUS_NAMES[status],
                    # it holds: its last command was not finite
                    fault="non_finite" if nonfinite else None,
                    servo_id=servo_cfg.id,
                    bus=servo_cfg.bus,
                    hardware_error=int(s.hardware_error[i]) or None,
                    # its reboot waits for the supply to be back
                    waiting_for=(
                        "supply"
                        if status is JointStatus.REBOOTING and s.health[i].waiting_for_supply
                        else None
                    ),
                )
            )
        if s.phase is LoopPhase.ESTOP:
            out.append(ActiveFault(fault="estop"))
        return out

    def snapshot(self) -> Status:
        """The state as the typed snapshot clients read (allocates: called at the telemetry
        rate)."""
        s = self.state
        q, qd, effort = s.q.tolist(), s.qd.tolist(), s.effort.tolist()
        goal, ref, ff = s.command.tolist(), s.ref.tolist(), s.command_effort.tolist()
        temperature, voltage, age = (
            s.temperature.tolist(),
            s.voltage.tolist(),
            s.age.tolist(),
        )
        derate, status = s.derate.tolist(), s.status.tolist()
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
            for i, name in enumerate(s.names)
        }
        esm = s.esm_result
        return Status(
            rig=s.rig.name,
            tick=s.tick_count,
            time=s.time,
            state=s.phase.value,
            estop=s.phase is LoopPhase.ESTOP,
            torque=bool(np.any(s.status == JointStatus.OK)),
            joints=joints,
            motions=[self._motion_entry(a) for a in s.active],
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
            teach=None
            if s.teach is None
            else TeachState(
                joints=list(s.teach.names),
                mode=s.teach.mode,
                rate=s.teach.rate,
                samples=s.teach.count,
                seconds=s.teach.seconds,
                limit=s.teach.limit,
                recording=not s.teach.full,
            ),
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

    def _motion_entry(self, a: ActiveMotionState) -> ActiveMotion:
        s = self.state
        return ActiveMotion(
            id=a.id,
            motion=a.label,
            joints=[s.names[i] for i in a.idx],
            elapsed=s.time - a.start,
            # None: no end of its own (tracking, loops)
            duration=finite_or_none(a.motion.duration),
            tracking=None if a.tracker is None else _tracking_entry(a.tracker),
            path_error_mm=None
            if a.monitor is None or not a.monitor.latest
            else {f: round(1000.0 * e, 3) for f, e in a.monitor.latest.items()},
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
