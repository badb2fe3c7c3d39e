"""Luxo on the simulator with servos mounted at offsets (and a direction) its config does not
know, and a person who moves its joints with the simulator's hand when ``motiond calibrate``
asks (virtual time)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from motiond import drivers
from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.driver_bus import driver_bus_config, simulated_port
from motiond.daemon.rig_config import RigConfig
from motiond.sim_backend import RigJoint, SimulatedBus, SimulatedRig, VirtualClock
from tests.daemon.rig_support import load

# How each servo is really mounted: (shaft angle at the joint's zero [rad], direction) — the
# config says offset 0 everywhere and direction +1 but for the elbow (−1). The shoulder is
# mounted the other way round from what the config says.
MOUNTED = {
    "base_yaw": (0.20, 1),
    "shoulder": (-0.40, -1),
    "elbow": (0.35, -1),
    "head": (-0.25, 1),
}
HAND_SPEED = 6.0  # [rad/s]
SAMPLE_EVERY = 0.02  # [s] of virtual time between the calibration's samples
SETTLE = 0.2  # [s] the hand holds still before the person presses Enter


class Lamp:
    """The physical lamp: its simulated line, its rig (physics) and its clock."""

    def __init__(self, rig: RigConfig | None = None) -> None:
        self.rig = rig or load("luxo")
        self.clock = VirtualClock()
        self.line: SimulatedBus = simulated_port(self.rig, "main", self.clock)
        model = load_behaviour(self.rig).model
        assert model is not None
        couplings = []
        for j in self.rig.actuated():
            assert j.servo is not None
            offset, direction = MOUNTED[j.name]
            sid = self.rig.servos[j.servo].id
            couplings.append(RigJoint(j.name, sid, 0, direction, offset, j.gear_ratio))
        q0 = np.zeros(model.n)
        self.physics = SimulatedRig(model, [self.line], couplings, q0=q0)
        self.limits: dict[str, tuple[float, float]] = {}
        for joint in model.joints:
            if joint.name in model.dof_names:
                self.limits[joint.name] = (joint.limits.lower, joint.limits.upper)

    def make_bus(self, rig: RigConfig) -> Callable[[str], drivers.ServoBus]:
        def make(name: str) -> drivers.ServoBus:
            cfg = driver_bus_config(rig, name)
            return drivers.ServoBus(cfg, serial=self.line.port, clock=self.clock.now)

        return make

    def hold_all(self) -> None:
        """Hands on every driven joint where it is (the person holds the lamp up)."""
        for j in self.rig.actuated():
            index = self.physics.model.dof_index(j.name)
            self.physics.hand(j.name, float(self.physics.q[index]), speed=HAND_SPEED)

    def release_all(self) -> None:
        for j in self.rig.actuated():
            self.physics.release(j.name)

    def sleep(self, seconds: float) -> None:
        """Virtual time passes for the lamp (a guided range's pause between steps)."""
        self.clock.advance(seconds)
        self.line.run_until(self.clock.now())

    def shaft(self, joint: str) -> float:
        """The simulated servo's shaft angle [rad] from its centre (the oracle)."""
        j = self.rig.joints[joint]
        assert j.servo is not None
        return self.line.servo(self.rig.servos[j.servo].id).firmware.position

    def q(self, joint: str) -> float:
        """The physical joint's position [rad] (the oracle)."""
        return float(self.physics.q[self.physics.model.dof_index(joint)])


class HandOperator:
    """The person: moves the joint a prompt names with the simulator's hand, lets virtual time
    pass while the calibration samples the bus, then "presses Enter"."""

    def __init__(self, lamp: Lamp, *, agree: bool = True, positive: float = 0.3) -> None:
        self.lamp = lamp
        self.agree = agree
        self.positive = positive
        self.said: list[str] = []
        self.asked: list[str] = []
        self.prompts: list[str] = []

    def say(self, text: str) -> None:
        self.said.append(text)

    def confirm(self, question: str) -> bool:
        self.asked.append(question)
        return self.agree

    def _move(self, joint: str, target: float, sample: Callable[[], None]) -> None:
        lamp = self.lamp
        hand = lamp.physics.hand(joint, target, speed=HAND_SPEED)
        while not hand.arrived:
            sample()
            lamp.line.run_until(lamp.clock.now() + SAMPLE_EVERY)
        end = lamp.clock.now() + SETTLE
        while lamp.clock.now() < end:
            sample()
            lamp.line.run_until(lamp.clock.now() + SAMPLE_EVERY)

    def wait(self, prompt: str, sample: Callable[[], None]) -> None:
        self.prompts.append(prompt)
        if prompt.startswith("Let go of "):  # a guided range: the servo moves it now
            self.lamp.physics.release(prompt.split()[3])
            return
        joint = prompt.split()[1]
        lower, upper = self.lamp.limits[joint]
        if "zero pose" in prompt:
            targets = [0.0]
        elif "positive direction" in prompt:
            targets = [self.positive]
        else:  # its whole range: past both stops (the hand pushes into them), then back
            targets = [lower - 0.1, upper + 0.1, 0.0]
        for target in targets:
            self._move(joint, target, sample)
