"""Every bundled rig holds every pose and plays every clip within its servos' thermal limits.

Each case is the daemon's real control loop on the real drivers over simulated servos that
drive the rig's kinematic tree under gravity (:class:`PhysicsRun`), in stepped virtual time:
the rig is left at its start-up pose, sent to a named pose, or has an event cycled (``hop``
again whenever the lamp is back in ``Idle``; ``nod`` loops by itself; ``look`` tracks the desk)
for ``MOTIOND_HOLD_MINUTES`` simulated minutes.  The oracle is the simulator's firmware: no
hardware error bit, no overload-integrator build-up, no joint fault, and every winding's steady
temperature at least ``THERMAL_MARGIN`` below the rig's derate point.

The winding is the firmware's first-order thermal model, ``C·dT/dt = I²R − (T − T_amb)/R_th``,
so the temperature it settles at is ``T_amb + R_th·R·⟨I²⟩`` with ``⟨I²⟩`` the mean square of the
winding current once the motion is periodic (or still).  The default run (0.75 min, what the
test command can afford for 17 cases) measures ``⟨I²⟩`` over its last 30 s and asserts that
steady temperature; with ``MOTIOND_HOLD_MINUTES=30`` (the half-hour soak of issue 11; 25 thermal
time constants of ``thermal_capacity × thermal_resistance`` = 72 s) it also asserts that the
winding got there: no warmer in the last minute than the one before, and within 1 K of it.
"""

from __future__ import annotations

import os
from concurrent.futures import Future
from dataclasses import dataclass, field

import pytest

from motiond.daemon.behaviour import load_behaviour
from motiond.daemon.rig_config import RigConfig
from motiond.daemon.service import CommandOutcome, SendEvent
from motiond.sim_backend.firmware import Firmware
from motiond.sim_backend.models import model_info
from motiond.sim_backend.motor import MotorParams, motor_params

from .physics_run import PhysicsRun
from .rig_support import load

HOLD_MINUTES = float(os.environ.get("MOTIOND_HOLD_MINUTES", "0.75"))
SETTLED_AFTER = 6.0  # [min] five thermal time constants: the winding is within 0.7 % of steady
MEAN_WINDOW = 30.0  # [s] the last stretch over which ⟨I²⟩ is measured
THERMAL_MARGIN = 10.0  # [K] below the derate point
SAMPLE = 1.0  # [s] between checks of the servos and the loop
AMBIENT = 25.0  # [°C] the motor table's ambient


@dataclass
class Case:
    """One way of leaving a rig alone: at start-up, at a pose, or cycling events."""

    rig: str
    name: str
    pose: str | None = None  # goto this named pose first
    events: tuple[str, ...] = ()  # sent once, in order, each when the network takes it
    repeat: str | None = None  # sent again whenever the network is back in ``idle``
    idle: tuple[str, str] = ("", "")  # (machine, state) in which ``repeat`` is resent


CASES = [
    Case("luxo", "start"),
    Case("luxo", "rest", pose="rest"),
    Case("luxo", "hop", repeat="hop", idle=("lamp", "Idle")),
    Case("luxo", "nod", events=("nod",)),
    Case("luxo", "look", events=("look",)),
    Case("luxo-feetech", "start"),
    Case("luxo-feetech", "rest", pose="rest"),
    Case("luxo-feetech", "hop", repeat="hop", idle=("lamp", "Idle")),
    Case("luxo-feetech", "nod", events=("nod",)),
    Case("luxo-feetech", "look", events=("look",)),
    Case("arm", "start"),
    Case("arm", "home", pose="home"),
    Case("arm", "ready", pose="ready"),
    Case("arm", "reach", events=("ready", "reach")),
    Case("hand", "start"),
    Case("hand", "close", pose="close"),
    Case("hand", "point", pose="point"),
]


@dataclass
class Record:
    """What the servos did, sampled once a second."""

    peak_temperature: dict[str, float] = field(default_factory=dict)
    peak_overload: dict[str, float] = field(default_factory=dict)
    temperatures: list[dict[str, float]] = field(default_factory=list)
    error_bits: dict[str, int] = field(default_factory=dict)
    square_current: dict[str, float] = field(default_factory=dict)  # ⟨I²⟩ at the end [A²]
    faults: list[object] = field(default_factory=list)
    events_sent: int = 0


def _firmware(run: PhysicsRun) -> dict[str, Firmware]:
    out = {}
    for j in run.rig.actuated():
        assert j.servo is not None
        s = run.rig.servos[j.servo]
        out[j.name] = run.lines[s.bus].servo(s.id).firmware
    return out


def _firmware_models(rig: RigConfig) -> dict[str, MotorParams]:
    out = {}
    for j in rig.actuated():
        assert j.servo is not None
        out[j.name] = motor_params(model_info(rig.servos[j.servo].model).name)
    return out


def _send(run: PhysicsRun, label: str) -> bool:
    answer: Future[CommandOutcome] = Future()
    run.loop.take_commands = lambda: [(SendEvent(label), answer)]
    run.ticks(1)
    run.loop.take_commands = list
    return answer.result(timeout=0).accepted


def _states(run: PhysicsRun) -> dict[str, str]:
    esm = run.loop.snapshot()["esm"]
    return dict(esm["states"]) if esm else {}


def soak(case: Case, minutes: float) -> tuple[RigConfig, Record]:
    """Run ``case`` for ``minutes`` of virtual time and record the servos."""
    rig = load(case.rig)
    run = PhysicsRun(rig)
    firmware = _firmware(run)
    rec = Record()
    run.ticks(run.seconds(1.0))  # torque on, feedforward faded in
    if case.pose is not None:
        run.goto(dict(load_behaviour(run.rig).poses[case.pose]), 2.0)
    for label in case.events:
        for _ in range(run.seconds(5.0)):
            if _send(run, label):
                rec.events_sent += 1
                break
        else:
            pytest.fail(f"{case.rig}: event {label!r} not accepted in 5 s")
        run.ticks(run.seconds(3.0))
    period = run.seconds(SAMPLE)
    samples = round(minutes * 60.0 / SAMPLE)
    window = round(MEAN_WINDOW / SAMPLE)
    squares = dict.fromkeys(firmware, 0.0)
    counted = 0
    for n in range(samples):
        if case.repeat is not None:
            machine, state = case.idle
            if _states(run).get(machine) == state:
                assert _send(run, case.repeat), f"{case.repeat} not accepted in {state}"
                rec.events_sent += 1
        if n >= samples - window:
            for _ in range(period):
                run.ticks(1)
                for name, fw in firmware.items():
                    squares[name] += fw.current * fw.current
            counted += period
        else:
            run.ticks(period)
        snap = run.loop.snapshot()
        rec.faults.extend(snap["faults"])
        temps = {}
        for name, fw in firmware.items():
            temps[name] = fw.temperature
            rec.peak_temperature[name] = max(rec.peak_temperature.get(name, 0.0), fw.temperature)
            rec.peak_overload[name] = max(rec.peak_overload.get(name, 0.0), fw.overload)
            rec.error_bits[name] = rec.error_bits.get(name, 0) | fw.hardware_error
            status = snap["joints"][name]["status"]
            if status != "ok":
                rec.faults.append((name, status))
        rec.temperatures.append(temps)
    rec.square_current = {name: sq / counted for name, sq in squares.items()}
    return rig, rec


def _mean(rows: list[dict[str, float]], name: str) -> float:
    return sum(r[name] for r in rows) / len(rows)


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c.rig}-{c.name}")
def test_the_rig_holds_indefinitely_within_its_thermal_limits(case: Case) -> None:
    rig, rec = soak(case, HOLD_MINUTES)
    derate = rig.safety.temperature_derate
    hottest = max(rec.peak_temperature, key=lambda n: rec.peak_temperature[n])
    print(
        f"\n{case.rig} {case.name} {HOLD_MINUTES:g} min: hottest {hottest} "
        f"{rec.peak_temperature[hottest]:.1f} °C (derate {derate:g} °C), peak overload "
        f"{max(rec.peak_overload.values()):.3f}, events {rec.events_sent}"
    )
    assert not rec.faults, rec.faults[:5]
    assert not any(rec.error_bits.values()), rec.error_bits
    steady = {}
    for name, m in _firmware_models(rig).items():
        steady[name] = m.ambient + m.thermal_resistance * m.resistance * rec.square_current[name]
        assert rec.peak_overload[name] == 0.0, f"{name}'s overload integrator ran"
        assert rec.peak_temperature[name] < derate - THERMAL_MARGIN, (
            f"{name} reached {rec.peak_temperature[name]:.1f} °C"
        )
        assert steady[name] < derate - THERMAL_MARGIN, (
            f"{name} settles at {steady[name]:.1f} °C (⟨I²⟩ {rec.square_current[name]:.3f} A²)"
        )
    print("  steady " + ", ".join(f"{n} {t:.1f} °C" for n, t in steady.items()))
    if HOLD_MINUTES >= SETTLED_AFTER:
        # The winding got there: no warmer in the last minute than in the one before it
        # (after n time constants a first-order winding still rises by ~ΔT·e^(−n) per
        # minute), and at the temperature its mean square current sets.
        last, before = rec.temperatures[-60:], rec.temperatures[-120:-60]
        for name in rec.peak_temperature:
            now = _mean(last, name)
            rise = now - _mean(before, name)
            assert rise < 0.05 + 0.03 * max(0.0, now - AMBIENT), f"{name} still warming"
            assert abs(now - steady[name]) < 1.0, f"{name} at {now:.2f} °C, not {steady[name]:.2f}"
    if case.repeat is not None:
        assert rec.events_sent >= 2
