"""Calibrating a joint by hand: the steps ``motiond calibrate`` takes the person through.

Per joint, on its servo with torque off (the drivers' calibration helpers,
:mod:`motiond.drivers.calibration`): the servo's frame put back to the factory's (another
tool's Homing Offset or reversed direction, after the person agrees — ``--yes``), then

1. "move the joint to its zero pose, press Enter": the shaft angle there is the **offset**
   (the drivers' convention: the servo's shaft angle at joint zero, from the model's centre);
2. "move it in its positive direction": the sign of the shaft's motion is the **direction**;
3. "move it through its whole range, to both ends, Enter when done": Present Position sampled
   all the while (unwrapped across the encoder's seam), the extremes in joint units are the
   **range**;

(or, guided, the range found with torque on under a low cap: :func:`guided_range`), and with
``write_servo`` the servo's Homing Offset set so it reads its centre at the joint's
zero (Dynamixel X, Feetech STS), recorded in the file. The person is an :class:`Operator`: a
terminal, a script answering on stdin, or a test moving the simulator's hand.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Protocol

from motiond import drivers
from motiond.daemon.calibration_file import CalibratedJoint, CalibratedServo
from motiond.daemon.rig_config import RigConfig
from motiond.drivers.calibration import (
    frame_resets,
    homing_offset_for,
    shaft_angle,
    write_eeprom,
)
from motiond.drivers.found_state import read_found_state
from motiond.drivers.names import (
    BUS_WATCHDOG,
    GOAL_POSITION,
    HOMING_OFFSET,
    PRESENT_POSITION,
    TORQUE_ENABLE,
)
from motiond.drivers.startup import RegisterWrite

__all__ = [
    "MIN_DIRECTION_MOVE",
    "MIN_RANGE",
    "CalibrationAborted",
    "Operator",
    "by_id_path",
    "calibrate_by_hand",
    "guided_range",
]

MIN_DIRECTION_MOVE = math.radians(5.0)  # [rad at the shaft] less is not a direction
MIN_RANGE = math.radians(10.0)  # [rad at the joint] less is not a range
ZERO_READS = 5  # reads averaged at the zero pose and after the positive move
PING_TRIES = 3  # a joint's servo is pinged this many times before it counts as not answering


GUIDED_STEP = math.radians(2.0)  # [rad at the shaft] per goal step of the guided range
GUIDED_PERIOD = 0.1  # [s] between goal steps
GUIDED_STALL = math.radians(6.0)  # [rad] the shaft this far behind its goal: a stop
GUIDED_TORQUE = 0.3  # fraction of the servo's output the guided range may use


class CalibrationAborted(RuntimeError):
    """The person declined, or what they did cannot be a calibration (said why and what to do)."""


class Operator(Protocol):
    """The person calibrating (or whoever stands in for them)."""

    def say(self, text: str) -> None:
        """Tell them something."""

    def confirm(self, question: str) -> bool:
        """Ask yes or no."""

    def wait(self, prompt: str, sample: Callable[[], None]) -> None:
        """Ask them to do something and wait until they say it is done, calling ``sample()``
        again and again meanwhile (every few tens of milliseconds)."""


def by_id_path(port: str, folder: Path = Path("/dev/serial/by-id")) -> str | None:
    """The stable ``/dev/serial/by-id/`` link to ``port``'s device, or None (no such link)."""
    try:
        target = os.path.realpath(port)
        for link in sorted(folder.iterdir()):
            if os.path.realpath(link) == target:
                return str(link)
    except OSError:
        return None
    return None


class _Track:
    """Present Position sampled into a continuous shaft angle [rad] (unwrapped across the
    encoder's seam), with its extremes."""

    def __init__(self, bus: drivers.ServoBus, servo_id: int) -> None:
        self.bus, self.servo_id = bus, servo_id
        self.model = bus.model(servo_id)
        self.last: float | None = None
        self.low = math.inf
        self.high = -math.inf

    def read(self) -> float:
        ticks = self.bus.read_register(self.servo_id, PRESENT_POSITION)
        theta = shaft_angle(self.model, ticks)
        if self.last is not None:  # the nearest turn to the last sample
            theta += 2.0 * math.pi * round((self.last - theta) / (2.0 * math.pi))
        self.last = theta
        self.low, self.high = min(self.low, theta), max(self.high, theta)
        return theta

    def sample(self) -> None:
        # a lost reply while the person moves the joint: the next sample counts
        with contextlib.suppress(drivers.BusTimeout, drivers.CorruptPacket):
            self.read()

    def settled(self) -> float:
        return sum(self.read() for _ in range(ZERO_READS)) / ZERO_READS


def _torque_cap(bus: drivers.ServoBus, sid: int, fraction: float) -> tuple[str, int, int]:
    """(register, value to restore, capped value): Dynamixel X's Goal PWM (it caps the output
    in every mode), Feetech's and the AX's Torque Limit (RAM)."""
    model = bus.model(sid)
    for name, limit in (("Goal PWM", "PWM Limit"), ("Torque Limit", "Max Torque Limit"),
                        ("Torque Limit", "Max Torque")):  # fmt: skip
        if name in model.table:
            top = bus.read_register(sid, limit) if limit in model.table else 1000
            return name, bus.read_register(sid, name), max(1, round(fraction * top))
    raise CalibrationAborted(f"{model.name} has no torque cap for a guided range; move it by hand")


def guided_range(
    bus: drivers.ServoBus,
    sid: int,
    zero: float,
    sleep: Callable[[float], None],
    *,
    torque: float = GUIDED_TORQUE,
) -> tuple[float, float]:
    """The shaft angles [rad] of the joint's two stops, found with torque on under a low cap:
    the goal stepped away from ``zero`` by :data:`GUIDED_STEP` every :data:`GUIDED_PERIOD`
    until the shaft stays :data:`GUIDED_STALL` behind it (or the servo's single-turn range
    ends), each way, then back to ``zero`` and torque off, the cap restored.  A Bus Watchdog
    (Dynamixel X) is cleared and disarmed first: one a daemon left armed would trip between
    two steps.

    Raises:
        CalibrationAborted: the servo is not in position mode, or has no torque cap.
    """
    model = bus.model(sid)
    if "Operating Mode" in model.table and bus.read_register(sid, "Operating Mode") not in (
        3 if model.protocol is not drivers.Protocol.FEETECH else 0,
    ):
        raise CalibrationAborted(f"servo ID {sid} is not in position mode: move it by hand")
    name, restore, cap = _torque_cap(bus, sid, torque)
    per_rad = model.ticks_per_rev / (2.0 * math.pi)

    def goal(theta: float) -> None:
        ticks = round(model.zero_ticks + theta * per_rad)
        bus.write_register(sid, GOAL_POSITION, ticks)

    if BUS_WATCHDOG in model.table:
        # A daemon that ran before left it armed (luxo: 100 ms), and the steps below are 0.1 s
        # apart: it would trip between two, and a tripped Bus Watchdog refuses every goal
        # (Range Error, e-Manual).  0 clears a trip and disarms it while a person watches; the
        # daemon arms it again at its start.
        bus.write_register(sid, BUS_WATCHDOG, 0)
    track = _Track(bus, sid)
    ends: list[float] = []
    try:
        bus.write_register(sid, name, cap)
        here = track.read()
        goal(here)
        bus.write_register(sid, TORQUE_ENABLE, 1)
        for sense in (1, -1):
            target = track.read()
            while True:
                step = target + sense * GUIDED_STEP
                ticks = model.zero_ticks + step * per_rad
                if not model.position_min_ticks <= ticks <= model.position_max_ticks:
                    ends.append(track.read())  # the end of the servo's single turn
                    break
                target = step
                goal(target)
                sleep(GUIDED_PERIOD)
                if abs(target - track.read()) > GUIDED_STALL:
                    ends.append(track.read())
                    break
            goal(zero)
            for _ in range(100):  # back to the zero before the other side (at most 10 s)
                sleep(GUIDED_PERIOD)
                if abs(track.read() - zero) < GUIDED_STALL / 2:
                    break
    finally:
        with contextlib.suppress(drivers.DriverError):
            bus.write_register(sid, TORQUE_ENABLE, 0)
        with contextlib.suppress(drivers.DriverError):
            bus.write_register(sid, name, restore)
    return ends[0], ends[1]


def _ping(bus: drivers.ServoBus, sid: int) -> drivers.PingReply:
    """A ping tried :data:`PING_TRIES` times: one late reply (a busy host, the adapter's
    latency timer) must not end a calibration the person is in the middle of (the register
    reads and writes are retried by the bus itself)."""
    for k in range(PING_TRIES):
        try:
            return bus.ping(sid)
        except (drivers.BusTimeout, drivers.CorruptPacket):
            if k == PING_TRIES - 1:
                raise
    raise AssertionError("unreachable")


def calibrate_by_hand(
    rig: RigConfig,
    joint: str,
    bus: drivers.ServoBus,
    operator: Operator,
    *,
    write_servo: bool = False,
    recorded_homing_offset: int | None = None,
    yes: bool = False,
    guided: Callable[[float], None] | None = None,
) -> CalibratedJoint:
    """Calibrate one joint by hand (see the module docstring).

    Args:
        rig: The config (the joint's servo, gear ratio, bus port).
        joint: The joint's name.
        bus: Its servo's bus, opened.
        operator: The person.
        write_servo: Also set the servo's Homing Offset to the joint's zero.
        recorded_homing_offset: The Homing Offset the rig's present calibration file records
            for the joint (motiond's own: reset without asking).
        yes: Agree to putting another tool's frame back to the factory's without asking.
        guided: Find the range with torque on (:func:`guided_range`) instead of by hand,
            sleeping with this function [s] between steps; None: by hand.

    Raises:
        CalibrationAborted: declined, or a move too small to tell a direction or a range.
        DriverError: the servo did not answer or refused a write.
    """
    j = rig.joints[joint]
    assert j.servo is not None
    servo = rig.servos[j.servo]
    sid = servo.id
    model = bus.model(sid)
    label = f"joint {joint} (servo ID {sid}, {model.name}, bus {servo.bus})"
    reply = _ping(bus, sid)
    number = reply.model_number  # a Feetech ping reads Model's two bytes in its table's order
    if model.protocol is drivers.Protocol.FEETECH and len(reply.model_bytes) == 2:
        number = int.from_bytes(reply.model_bytes, model.table.order.value)
    if number != model.number:
        raise CalibrationAborted(
            f"{label}: the servo answering as ID {sid} is model number {number}, not the "
            f"config's {model.name} ({model.number}): fix the config's model, or the servo's ID "
            "(motiond setup-motors)"
        )
    found = read_found_state(partial(bus.read_register, sid), model, sid)
    resets = frame_resets(found, model)
    ours = (
        recorded_homing_offset is not None
        and [w.name for w in resets] == [HOMING_OFFSET]
        and (found.homing_offset == recorded_homing_offset)
    )
    if resets and not ours and not yes:
        listed = ", ".join(w.why for w in resets)
        if not operator.confirm(
            f"{label} carries calibration another tool left ({listed}); calibrating puts the "
            "factory values back. Continue?"
        ):
            raise CalibrationAborted(f"{label}: left as it was (another tool's calibration)")
    write_eeprom(bus, sid, resets)
    if resets:
        operator.say(f"{label}: " + ", ".join(w.why for w in resets))
    bus.write_register(sid, TORQUE_ENABLE, 0)
    track = _Track(bus, sid)
    track.read()
    operator.wait(f"Move {joint} to its zero pose, then press Enter", track.sample)
    zero = track.settled()
    operator.wait(
        f"Move {joint} a little in its positive direction (at least 5°), then press Enter",
        track.sample,
    )
    moved = track.settled() - zero
    if abs(moved) < MIN_DIRECTION_MOVE:
        raise CalibrationAborted(
            f"{label}: the shaft moved {math.degrees(moved):+.1f}° — too little to tell a "
            f"direction (at least {math.degrees(MIN_DIRECTION_MOVE):.0f}°); calibrate it again"
        )
    direction = 1 if moved > 0 else -1
    if guided is None:
        operator.wait(
            f"Move {joint} through its whole range, to both ends, then press Enter", track.sample
        )
        extremes = (track.low, track.high)
    else:
        operator.wait(
            f"Let go of {joint} and keep clear: it moves by itself to both ends under "
            f"{GUIDED_TORQUE:.0%} torque; press Enter",
            track.sample,
        )
        extremes = guided_range(bus, sid, zero, guided)
    ends = sorted(direction * (t - zero) / j.gear_ratio for t in extremes)
    lower, upper = min(ends[0], 0.0), max(ends[1], 0.0)
    if upper - lower < MIN_RANGE:
        raise CalibrationAborted(
            f"{label}: the range reached is {math.degrees(upper - lower):.1f}° — move the joint "
            f"to both of its ends (at least {math.degrees(MIN_RANGE):.0f}°); calibrate it again"
        )
    offset = math.remainder(zero, 2.0 * math.pi)  # (−π, π]: the centre's side of the seam
    homing: int | None = None
    if write_servo:
        homing = homing_offset_for(model, offset)
        write_eeprom(bus, sid, [RegisterWrite(HOMING_OFFSET, homing, "the joint's zero")])
        operator.say(f"{label}: Homing Offset {homing} written (it reads its centre at zero)")
    port = rig.buses[servo.bus].port
    identity = CalibratedServo(servo.bus, sid, model.name, port, by_id_path(port))
    return CalibratedJoint(joint, offset, direction, j.gear_ratio, lower, upper, identity, homing)
