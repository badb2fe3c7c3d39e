"""A bundled rig's control loop on the real drivers over simulated servos that drive the rig's
kinematic tree under gravity, in stepped virtual time — the oracle for feedforward tests.

The *plant* (what the simulator moves) and the *config* (what the loop believes, feedforward
included) are separate, so a test can give the simulated rig a payload the config omits.
"""

from __future__ import annotations

import dataclasses
from concurrent.futures import Future

import numpy as np
import numpy.typing as npt

from motiond import drivers
from motiond.controllers.local import KinematicModel
from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.control_loop import ControlLoop
from motiond.daemon.driver_bus import driver_bus_config, simulated_lines
from motiond.daemon.rig_config import RigConfig
from motiond.daemon.scheduler import TickScheduler
from motiond.daemon.service import CommandOutcome, Goto
from motiond.daemon.startup import bring_up
from motiond.sim_backend.bus import SimulatedBus
from motiond.sim_backend.clock import VirtualClock
from tests.daemon.rig_support import inline_planner

FloatArray = npt.NDArray[np.float64]


def with_feedforward(rig: RigConfig, enabled: bool) -> RigConfig:
    """``rig`` with ``feedforward.enabled`` set (its bounds and ramp kept)."""
    return dataclasses.replace(
        rig, feedforward=dataclasses.replace(rig.feedforward, enabled=enabled)
    )


class PhysicsRun:
    """``config`` brought up on simulated lines whose servos drive ``plant`` under gravity.

    Args:
        config: what the loop runs (its model, payloads and feedforward settings).
        plant: the simulated rig's model; None → the config's own (payloads included).
    """

    def __init__(self, config: RigConfig, plant: KinematicModel | None = None) -> None:
        self.rig = config.with_sim()
        behaviour = load_behaviour(self.rig)
        assert behaviour.model is not None
        self.model: KinematicModel = behaviour.model
        self.clock = VirtualClock()
        self.lines: dict[str, SimulatedBus] = simulated_lines(
            self.rig, self.clock, plant or self.model
        )
        self.loop: ControlLoop
        self.loop, _ = bring_up(self.rig, self._bus, self.clock.now)
        self.loop.attach_behaviour(behaviour)
        inline_planner(self.loop)
        self.scheduler = TickScheduler(self.rig.loop.period, self.clock.now, self.clock.advance_to)

    def _bus(self, name: str) -> drivers.Bus:
        cfg = driver_bus_config(self.rig, name)
        return drivers.ServoBus(cfg, serial=self.lines[name].port, clock=self.clock.now)

    def shaft(self, joint: str) -> float:
        """The simulated shaft angle mapped to the joint [rad]."""
        j = self.rig.joints[joint]
        assert j.servo is not None
        s = self.rig.servos[j.servo]
        return j.joint_from_servo(self.lines[s.bus].servo(s.id).firmware.position)

    def ticks(self, n: int) -> None:
        """Run ``n`` control ticks."""
        for _ in range(n):
            self.loop.tick(self.scheduler.wait())

    def seconds(self, t: float) -> int:
        """The number of ticks in ``t`` [s]."""
        return round(t * self.rig.loop.rate)

    def goto(self, goal: dict[str, float], duration: float) -> None:
        """Start a joint goto (one tick), asserting the loop accepted it."""
        answer: Future[CommandOutcome] = Future()
        self.loop.take_commands = lambda: [(Goto(goal, duration=duration), answer)]
        self.ticks(1)
        self.loop.take_commands = list
        assert answer.result(timeout=0).accepted, answer.result(timeout=0).reason

    def tracking_errors(self, joints: list[str], n: int) -> FloatArray:
        """``n`` ticks of shaft − reference per joint [rad], shape (n, len(joints))."""
        out = np.zeros((n, len(joints)))
        idx = [self.loop.state.names.index(j) for j in joints]
        for k in range(n):
            self.ticks(1)
            out[k] = [
                self.shaft(j) - self.loop.state.ref[i] for j, i in zip(joints, idx, strict=True)
            ]
        return out


def rms(errors: FloatArray) -> float:
    """RMS over ticks of the joint-error vector's norm [rad]."""
    return float(np.sqrt(np.mean(np.sum(errors**2, axis=1))))


def round_trip_errors(
    config: RigConfig,
    start: dict[str, float],
    goal: dict[str, float],
    duration: float,
    plant: KinematicModel | None = None,
) -> FloatArray:
    """Tracking errors [rad] of gotos ``start`` → ``goal`` → ``start`` (``duration`` [s] each,
    the second started as the first ends) and 0.5 s after them; before, the rig is brought to
    ``start`` (0.5 s at rest, a 1 s goto, 1 s to settle).  Out and back, so a load helping one
    direction of motion hinders the other."""
    run = PhysicsRun(config, plant)
    run.ticks(run.seconds(0.5))
    run.goto(start, 1.0)
    run.ticks(run.seconds(2.0))
    joints = list(goal)
    run.goto(goal, duration)
    out = run.tracking_errors(joints, run.seconds(duration) - 1)
    run.goto({j: start.get(j, 0.0) for j in joints}, duration)
    back = run.tracking_errors(joints, run.seconds(duration + 0.5))
    return np.concatenate([out, back])
