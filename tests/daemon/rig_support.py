"""Start a bundled rig on ideal servo buses in virtual time, and step its control loop."""

from __future__ import annotations

import math
from concurrent.futures import Future
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from motiond import drivers
from motiond.daemon.control_loop import ControlLoop
from motiond.daemon.planner import InlinePlanner, PlanDone
from motiond.daemon.rig_config import RigConfig
from motiond.daemon.rig_loader import load_rig_file
from motiond.daemon.scheduler import TickScheduler
from motiond.daemon.service import Command, CommandOutcome
from motiond.daemon.startup import bring_up
from motiond.sim_backend.clock import VirtualClock
from tests.daemon.ideal_bus import IdealServoBus

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
RIGS = ("luxo", "luxo-feetech", "arm", "hand")


def load(name: str) -> RigConfig:
    """A bundled rig config, validated."""
    return load_rig_file(CONFIGS / f"{name}.yaml")


def ideal_buses(
    rig: RigConfig, clock: VirtualClock, seed: int = 7, **kwargs: object
) -> dict[str, IdealServoBus]:
    """One ideal bus per config bus, servos at random poses inside their soft limits."""
    rng = np.random.default_rng(seed)
    out: dict[str, IdealServoBus] = {}
    for name, bus in rig.buses.items():
        joints = rig.joints_on(name)
        ids = tuple(rig.servos[j.servo].id for j in joints if j.servo is not None)
        q = np.array([rng.uniform(j.soft_lower * 0.5, j.soft_upper * 0.5) for j in joints])
        theta = np.array([j.servo_from_joint(x) for j, x in zip(joints, q, strict=True)])
        model = rig.servos[joints[0].servo].model if joints[0].servo else "?"
        out[name] = IdealServoBus(
            name,
            ids,
            model,
            clock,
            initial=theta,
            calibration=[j.calibration for j in joints],
            bus_watchdog=rig.watchdog.bus_watchdog,
            health_period=1.0 / rig.loop.status_rate,
            # Dynamixel: a stiff ideal position servo (no offset τ/K reaches it); Feetech: one
            # that takes the feedforward as a goal offset at K = 5 N·m/rad.
            stiffness=math.inf if bus.family == "dynamixel" else 5.0,
            **kwargs,  # type: ignore[arg-type]
        )
        out[name].voltage[:] = 5.0 if bus.family == "dynamixel" else 7.4  # nominal supply [V]
    return out


@dataclass
class Running:
    """A rig brought up on ideal buses, with its loop and scheduler."""

    rig: RigConfig
    clock: VirtualClock
    buses: dict[str, IdealServoBus]
    loop: ControlLoop
    scheduler: TickScheduler

    def step(self, ticks: int = 1) -> None:
        """Run ``ticks`` control ticks in virtual time."""
        for _ in range(ticks):
            self.loop.tick(self.scheduler.wait())

    def run_for(self, seconds: float) -> None:
        """Run the loop for ``seconds`` of virtual time."""
        self.step(round(seconds * self.rig.loop.rate))

    def send(self, command: Command) -> CommandOutcome:
        """Hand ``command`` to the loop at its next tick, as the service does; run that tick."""
        future: Future[CommandOutcome] = Future()
        pending = [(command, future)]

        def take() -> list[tuple[Command, Future[CommandOutcome]]]:
            out = list(pending)
            pending.clear()
            return out

        self.loop.take_commands = take
        self.step()
        return future.result(timeout=0)

    def joint_position(self, joint: str) -> float:
        """The ideal servo's true joint position [rad or m]."""
        j = self.rig.joints[joint]
        assert j.servo is not None
        servo = self.rig.servos[j.servo]
        bus = self.buses[servo.bus]
        return j.joint_from_servo(float(bus.position[bus.ids.index(servo.id)]))


def inline_planner(loop: ControlLoop) -> None:
    """Plans in the loop's own thread, each played from the next tick (deterministic in virtual
    time), as the daemon's worker process would hand them back."""
    done: list[PlanDone] = []

    def take() -> list[PlanDone]:
        out = list(done)
        done.clear()
        return out

    loop.motions.planner = InlinePlanner(done.append)
    loop.commands.take_plans = take


def start(name: str | RigConfig, seed: int = 7, **kwargs: object) -> Running:
    """Bring a rig up on ideal buses at virtual time 0 (see :func:`bring_up`)."""
    rig = load(name) if isinstance(name, str) else name
    clock = VirtualClock()
    buses = ideal_buses(rig, clock, seed, **kwargs)

    def make(bus: str) -> drivers.Bus:
        return buses[bus]

    loop, _ = bring_up(rig, make, clock.now)
    inline_planner(loop)
    sched = TickScheduler(rig.loop.period, clock.now, clock.advance_to)
    return Running(rig, clock, buses, loop, sched)
