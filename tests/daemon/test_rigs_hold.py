"""Every bundled rig holds every pose and plays every clip within its servos' thermal limits.

Each case is the daemon's real control loop on the real drivers over simulated servos that
drive the rig's kinematic tree under gravity (:class:`PhysicsRun`), in stepped virtual time:
the rig is left at its start-up pose, sent to a named pose, tracks a target (``look`` tracks
the desk, ``reach`` the arm's target), or has an event cycled back to back (``hop`` and ``nod``
sent again at the first tick the lamp is back in ``Idle``).  The oracle is the simulator's
firmware: no hardware error bit, no overload-integrator build-up (checked every tick), no joint
fault, and every winding's steady temperature at least ``THERMAL_MARGIN`` below the rig's
derate point.

The winding is the firmware's first-order thermal model, ``C·dT/dt = I²R − (T − T_amb)/R_th``
with constant ``R``, ``R_th`` and ``C``.  It is linear in ``I²``: driven by a current whose
square is periodic, it settles into a periodic temperature whose mean is exactly
``T_amb + R_th·R·⟨I²⟩`` with ``⟨I²⟩`` the mean square over one period (a still pose: any
stretch, the current being constant).  So the steady temperature needs no simulated half hour,
only ``⟨I²⟩`` over whole periods once the motion is periodic, and that is what the default run
measures.  It runs in *windows* — one period of the cycled event (from one send to the tick the
network is back in its idle state: a whole number of ticks, the exact period), or 1 s for a rig
left still — until two consecutive windows have the same length and give every joint the same
steady temperature within ``STEADY`` (0.01 K, a thousandth of the margin), and asserts the
steady temperature of the last window.  The transients (the 1 s feedforward ramp, the goto, the
firmware's integrator, the first hop from the start-up pose) are over within seconds, the
windows' figures closing in by about a factor of ten a window, so once two windows agree to
0.01 K what is left of them is of that order too; a timed run gives the same figures to 0.01 K
(``MOTIOND_HOLD_MINUTES=0.6``, luxo hop and arm start: 25.66/25.86 °C and 38.11 °C).  Nothing in
the loop or the simulated servos depends on the winding temperature below the derate point (the
daemon derates above it; the firmware's motor constants do not vary with it), so the current of
the periodic motion is the one a half-hour run sees.  An overload build-up or a fault shows
within one period of a periodic motion, which the run covers at least twice.  This takes 5–15 s
of virtual time per case instead of 45 s.

With ``MOTIOND_HOLD_MINUTES=30`` (the half-hour soak of issue 11; 25 thermal time constants of
``thermal_capacity × thermal_resistance`` = 72 s) each case runs that long, ``⟨I²⟩`` is taken
over the last whole windows covering at least ``MEAN_WINDOW``, and the test also asserts that
the winding got there: no warmer in the last minute than the one before, and within 1 K of the
steady temperature.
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

_MINUTES = os.environ.get("MOTIOND_HOLD_MINUTES", "")
HOLD_MINUTES: float | None = float(_MINUTES) if _MINUTES else None  # None: until steady
SETTLED_AFTER = 6.0  # [min] five thermal time constants: the winding is within 0.7 % of steady
MEAN_WINDOW = 30.0  # [s] the least stretch over which ⟨I²⟩ is measured in a timed run
STILL_WINDOW = 1.0  # [s] a window of a rig left still
STEADY = 0.01  # [K] consecutive windows agree within this on every joint's steady temperature
MIN_WINDOWS = 2  # windows before the two that must agree (the first ones hold the transients)
SETTLE_LIMIT = 60.0  # [s] of virtual time to become periodic, else the case fails
CYCLE_LIMIT = 30.0  # [s] for a cycled event to bring the network back to its idle state
THERMAL_MARGIN = 10.0  # [K] below the derate point
SAMPLE = 1.0  # [s] between checks of the loop's faults and joint states
AMBIENT = 25.0  # [°C] the motor table's ambient


@dataclass
class Case:
    """One way of leaving a rig alone: at start-up, at a pose, tracking, or cycling an event."""

    rig: str
    name: str
    pose: str | None = None  # goto this named pose first
    events: tuple[str, ...] = ()  # sent once, in order, each when the network takes it
    repeat: str | None = None  # sent again at the first tick the network is back in ``idle``
    idle: tuple[str, str] = ("", "")  # (machine, state) in which ``repeat`` is resent


CASES = [
    Case("luxo", "start"),
    Case("luxo", "rest", pose="rest"),
    Case("luxo", "hop", repeat="hop", idle=("lamp", "Idle")),
    Case("luxo", "nod", repeat="nod", idle=("lamp", "Idle")),
    Case("luxo", "look", events=("look",)),
    Case("luxo-feetech", "start"),
    Case("luxo-feetech", "rest", pose="rest"),
    Case("luxo-feetech", "hop", repeat="hop", idle=("lamp", "Idle")),
    Case("luxo-feetech", "nod", repeat="nod", idle=("lamp", "Idle")),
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
    """What the servos did: every tick (current, overload, error bits), every ``SAMPLE``
    (temperatures, the loop's faults and joint states), and per window."""

    peak_temperature: dict[str, float] = field(default_factory=dict)
    peak_overload: dict[str, float] = field(default_factory=dict)
    temperatures: list[dict[str, float]] = field(default_factory=list)  # one per SAMPLE
    error_bits: dict[str, int] = field(default_factory=dict)
    window_ticks: list[int] = field(default_factory=list)  # the length of each window
    window_squares: list[dict[str, float]] = field(default_factory=list)  # ⟨I²⟩ per window [A²]
    square_current: dict[str, float] = field(default_factory=dict)  # ⟨I²⟩ measured [A²]
    faults: list[object] = field(default_factory=list)
    events_sent: int = 0
    virtual_time: float = 0.0  # [s] simulated, set-up included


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


def steady_temperature(m: MotorParams, square_current: float) -> float:
    """Where the firmware's first-order winding settles for mean square current [A²], [°C]."""
    return m.ambient + m.thermal_resistance * m.resistance * square_current


def _send(run: PhysicsRun, label: str) -> bool:
    answer: Future[CommandOutcome] = Future()
    run.loop.take_commands = lambda: [(SendEvent(label), answer)]
    run.ticks(1)
    run.loop.take_commands = list
    return answer.result(timeout=0).accepted


def _states(run: PhysicsRun) -> dict[str, str]:
    esm = run.loop.snapshot().esm
    return dict(esm.states) if esm else {}


class _Probe:
    """Runs the loop tick by tick and records the servos into a :class:`Record`."""

    def __init__(self, run: PhysicsRun, rec: Record) -> None:
        self.run = run
        self.rec = rec
        self.firmware = _firmware(run)
        self.squares = dict.fromkeys(self.firmware, 0.0)  # Σ I² over all ticks [A²]
        self.count = 0  # ticks recorded
        self.sample = run.seconds(SAMPLE)
        rec.peak_overload = dict.fromkeys(self.firmware, 0.0)
        rec.error_bits = dict.fromkeys(self.firmware, 0)

    def ticks(self, n: int) -> None:
        """Run and record ``n`` ticks."""
        for _ in range(n):
            self.run.ticks(1)
            self.after_tick()

    def send(self, label: str) -> bool:
        """Send client event ``label`` (one recorded tick); accepted?"""
        accepted = _send(self.run, label)
        self.after_tick()
        if accepted:
            self.rec.events_sent += 1
        return accepted

    def after_tick(self) -> None:
        """Record the tick just run."""
        rec = self.rec
        self.count += 1
        for name, fw in self.firmware.items():
            self.squares[name] += fw.current * fw.current
            if fw.overload > rec.peak_overload[name]:
                rec.peak_overload[name] = fw.overload
            rec.error_bits[name] |= fw.hardware_error
        if self.count % self.sample:
            return
        snap = self.run.loop.snapshot()
        rec.faults.extend(snap.faults)
        temps = {}
        for name, fw in self.firmware.items():
            temps[name] = fw.temperature
            rec.peak_temperature[name] = max(rec.peak_temperature.get(name, 0.0), fw.temperature)
            status = snap.joints[name].status
            if status != "ok":
                rec.faults.append((name, status))
        rec.temperatures.append(temps)


def _cycle(probe: _Probe, case: Case) -> None:
    """One period of a cycled event: send it, then run until the network is back in idle."""
    assert case.repeat is not None
    machine, state = case.idle
    assert probe.send(case.repeat), f"{case.rig}: {case.repeat} not accepted in {state}"
    for _ in range(probe.run.seconds(CYCLE_LIMIT)):
        probe.ticks(1)
        if _states(probe.run).get(machine) == state:
            return
    pytest.fail(f"{case.rig}: {machine} not back in {state} {CYCLE_LIMIT:g} s after {case.repeat}")


def _agree(rec: Record, models: dict[str, MotorParams]) -> dict[str, float]:
    """Per joint, how far apart [K] the last two windows put the steady temperature."""
    a, b = rec.window_squares[-2], rec.window_squares[-1]
    return {
        n: abs(steady_temperature(m, b[n]) - steady_temperature(m, a[n])) for n, m in models.items()
    }


def _periodic(rec: Record, models: dict[str, MotorParams]) -> bool:
    return (
        len(rec.window_ticks) >= MIN_WINDOWS + 2
        and rec.window_ticks[-1] == rec.window_ticks[-2]
        and max(_agree(rec, models).values()) <= STEADY
    )


def soak(case: Case, minutes: float | None) -> tuple[RigConfig, Record]:
    """Run ``case`` until its motion is periodic (``minutes`` None) or for ``minutes`` of
    virtual time, and record the servos."""
    rig = load(case.rig)
    run = PhysicsRun(rig)
    models = _firmware_models(rig)
    rec = Record()
    probe = _Probe(run, rec)
    probe.ticks(run.seconds(1.0))  # torque on, feedforward faded in
    if case.pose is not None:
        run.goto(dict(load_behaviour(run.rig).poses[case.pose]), 2.0)
        probe.after_tick()
    for label in case.events:
        for _ in range(run.seconds(5.0)):
            if probe.send(label):
                break
        else:
            pytest.fail(f"{case.rig}: event {label!r} not accepted in 5 s")
    begin = probe.count
    while True:
        before, squares = probe.count, dict(probe.squares)
        if case.repeat is not None:
            _cycle(probe, case)
        else:
            probe.ticks(run.seconds(STILL_WINDOW))
        n = probe.count - before
        rec.window_ticks.append(n)
        rec.window_squares.append({k: (probe.squares[k] - squares[k]) / n for k in squares})
        elapsed = (probe.count - begin) / run.rig.loop.rate
        if minutes is None:
            if _periodic(rec, models):
                break
            if elapsed > SETTLE_LIMIT:
                spread = ", ".join(f"{k} {d:.3f} K" for k, d in _agree(rec, models).items())
                pytest.fail(
                    f"{case.rig} {case.name}: not periodic after {elapsed:.0f} s (last windows "
                    f"{rec.window_ticks[-2:]} ticks; steady temperatures differ by {spread})"
                )
        elif elapsed >= minutes * 60.0:
            break
    ticks, measured = 0, 0
    for k in range(len(rec.window_ticks) - 1, -1, -1):
        ticks += rec.window_ticks[k]
        measured += 1
        if minutes is None or ticks >= run.seconds(MEAN_WINDOW):
            break
    last = range(len(rec.window_ticks) - measured, len(rec.window_ticks))
    rec.square_current = {
        name: sum(rec.window_squares[k][name] * rec.window_ticks[k] for k in last) / ticks
        for name in models
    }
    rec.virtual_time = probe.count / run.rig.loop.rate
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
        f"\n{case.rig} {case.name} {rec.virtual_time:.1f} s simulated, windows "
        f"{rec.window_ticks[-1]} ticks: hottest {hottest} {rec.peak_temperature[hottest]:.1f} °C "
        f"(derate {derate:g} °C), peak overload {max(rec.peak_overload.values()):.3f}, "
        f"events {rec.events_sent}"
    )
    assert not rec.faults, rec.faults[:5]
    assert not any(rec.error_bits.values()), rec.error_bits
    models = _firmware_models(rig)
    # The motion is periodic at the end: its last two windows are equally long and heat
    # every winding alike (what makes the measured ⟨I²⟩ the one of the steady state).
    assert rec.window_ticks[-1] == rec.window_ticks[-2], rec.window_ticks[-5:]
    spread = _agree(rec, models)
    assert max(spread.values()) <= STEADY, spread
    steady = {}
    for name, m in models.items():
        steady[name] = steady_temperature(m, rec.square_current[name])
        assert rec.peak_overload[name] == 0.0, f"{name}'s overload integrator ran"
        assert rec.peak_temperature[name] < derate - THERMAL_MARGIN, (
            f"{name} reached {rec.peak_temperature[name]:.1f} °C"
        )
        assert steady[name] < derate - THERMAL_MARGIN, (
            f"{name} settles at {steady[name]:.1f} °C (⟨I²⟩ {rec.square_current[name]:.3f} A²)"
        )
    print("  steady " + ", ".join(f"{n} {t:.2f} °C" for n, t in steady.items()))
    if HOLD_MINUTES is not None and HOLD_MINUTES >= SETTLED_AFTER:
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
        assert rec.events_sent >= MIN_WINDOWS + 2
