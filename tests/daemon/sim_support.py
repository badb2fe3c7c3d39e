"""A rig on the real drivers over the simulator's serial line, in virtual time."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from motiond import drivers
from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.control_loop import ControlLoop
from motiond.daemon.driver_bus import (
    driver_bus_config,
    simulated_lines,
    simulated_port,
)
from motiond.daemon.loop_service import LoopService
from motiond.daemon.rig_config import RigConfig
from motiond.daemon.runner import RunResult, StopFlag, run
from motiond.daemon.scheduler import TickScheduler
from motiond.daemon.startup import bring_up
from motiond.sim_backend.bus import SimulatedBus
from motiond.sim_backend.clock import VirtualClock


def without_feedforward(rig: RigConfig) -> RigConfig:
    """``rig`` with its feedforward off, for servos that drive no simulated rig: without
    gravity (``physics=False``) a gravity offset τ/K would push each servo off its reference."""
    return dataclasses.replace(rig, feedforward=dataclasses.replace(rig.feedforward, enabled=False))


class SimRig:
    """The daemon's runner on simulated buses; ``lines`` gives each bus's simulated line."""

    def __init__(
        self, rig: RigConfig, initial: dict[int, float] | None = None, *, physics: bool = False
    ) -> None:
        self.rig = rig.with_sim()
        self.clock = VirtualClock()
        self.lines: dict[str, SimulatedBus] = {}
        if physics:  # the servos drive the rig's kinematic tree under gravity
            model = load_behaviour(self.rig).model
            assert model is not None
            self.lines = simulated_lines(self.rig, self.clock, model)
        self.initial = initial or {}
        self.service: LoopService | None = None
        self.loop: ControlLoop | None = None

    def make_bus(self, name: str) -> drivers.Bus:
        line = self.lines.get(name) or simulated_port(self.rig, name, self.clock, self.initial)
        self.lines[name] = line
        cfg = driver_bus_config(self.rig, name)
        return drivers.ServoBus(cfg, serial=line.port, clock=self.clock.now)

    def shaft(self, joint: str) -> float:
        """The simulated servo's shaft angle mapped to the joint [rad]."""
        j = self.rig.joints[joint]
        assert j.servo is not None
        s = self.rig.servos[j.servo]
        return j.joint_from_servo(self.lines[s.bus].servo(s.id).firmware.position)

    def run(
        self, on_tick: Callable[[ControlLoop, LoopService], None], stop: StopFlag | None = None
    ) -> RunResult:
        """Run until stopped; ``on_tick`` sees the loop and its service after every tick."""
        flag = stop or StopFlag()

        def ready(service: LoopService, loop: ControlLoop) -> None:
            self.service, self.loop = service, loop

        def tick(loop: ControlLoop) -> None:
            assert self.service is not None
            on_tick(loop, self.service)

        return run(
            self.rig,
            self.make_bus,
            self.clock.now,
            self.clock.advance_to,
            flag,
            on_ready=ready,
            on_tick=tick,
            announce=lambda text: None,
        )

    def bring_up(self) -> tuple[ControlLoop, TickScheduler]:
        """The loop alone (no runner, no exit path): for modelling a killed process."""
        loop, _ = bring_up(self.rig, self.make_bus, self.clock.now)
        self.loop = loop
        return loop, TickScheduler(self.rig.loop.period, self.clock.now, self.clock.advance_to)
