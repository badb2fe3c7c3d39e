"""What to write to each servo at start-up, as data: a plan of register writes.

Planning is pure (config + model → writes) so it is tested without a bus; the bus executes the
plan, skipping registers that already hold the value (EEPROM wears, and an unchanged EEPROM
needs no torque-off), with Feetech's Lock opened around EEPROM writes.

Before planning, what the servo carries (:class:`~.found_state.FoundState`) is judged by
:func:`decide_found_state`: calibration another tool left is refused, adopted or reset
(``BusConfig.foreign_calibration``) — never overwritten silently.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from .bus import BusConfig, ServoConfig
from .errors import ConfigurationError
from .family import family_of
from .found_state import (
    DRIVE_MODE,
    DRIVE_MODE_REVERSE,
    HOMING_OFFSET_POSITION_MODE_MAX,
    PHASE,
    PHASE_REVERSE,
    Finding,
    ForeignCalibration,
    FoundState,
    foreign_findings,
    register_frame,
)
from .models import CommandMode, ModelSpec
from .models import Protocol as WireProtocol
from .names import (
    CURRENT_LIMIT,
    GOAL_CURRENT,
    GOAL_POSITION,
    GOAL_VELOCITY,
    HOMING_OFFSET,
    MAX_POSITION_LIMIT,
    MIN_POSITION_LIMIT,
    OPERATING_MODE,
    PROFILE_ACCELERATION,
    PROFILE_VELOCITY,
    RETURN_DELAY_TIME,
    SHUTDOWN,
    TORQUE_ENABLE,
)
from .units import JointCalibration, UnitConverter

__all__ = [
    "FoundDecision",
    "RegisterWrite",
    "converter_for",
    "decide_found_state",
    "goal_block",
    "is_eeprom",
    "plan_configuration",
]

RETURN_DELAY_UNIT = 2e-6  # [s] per raw unit (Dynamixel; Feetech uses the same)
WATCHDOG_UNIT = 0.020  # [s]


@dataclass(frozen=True)
class RegisterWrite:
    """One register to set.

    Attributes:
        name: Register name.
        value: Decoded integer value.
        why: What it is for (appears in error messages).
    """

    name: str
    value: int
    why: str


_CURRENT_BASED_GOALS = (
    GOAL_CURRENT,
    GOAL_VELOCITY,
    PROFILE_ACCELERATION,
    PROFILE_VELOCITY,
    GOAL_POSITION,
)
"""The registers a current-based position goal may carry, in the X series' address order."""


def goal_block(model: ModelSpec, mode: CommandMode) -> tuple[tuple[str, ...], int, int]:
    """The goal registers ``mode`` takes on ``model`` and the block of the Sync Write that
    carries them: ``(names, address, length [bytes])``; no names (and ``(0, 0)``) for a mode
    that takes no position or current goal.

    In current-based position mode the block runs from Goal Current to Goal Position and holds
    the profile registers where the model has them inside it (Dynamixel X: 102..131, so they
    are resent with every goal, as configured); where they lie elsewhere (Dynamixel Y: 240 and
    244, outside 526..535) they are left out: written once at start-up, never overwritten.

    Raises:
        ConfigurationError: The registers do not fill the block (a byte of it would be written
            as 0 into a register nobody asked for).
    """
    t = model.table
    if mode is CommandMode.CURRENT_BASED_POSITION:
        first, last = t[GOAL_CURRENT], t[GOAL_POSITION]
        end = last.address + last.size
        names = tuple(
            n for n in _CURRENT_BASED_GOALS if n in t and first.address <= t[n].address < end
        )
    elif mode is CommandMode.CURRENT:
        names = (GOAL_CURRENT,)
    elif mode in (CommandMode.POSITION, CommandMode.EXTENDED_POSITION):
        names = (GOAL_POSITION,)
    else:
        return (), 0, 0
    names = tuple(sorted(names, key=lambda n: t[n].address))
    address, length = t.span(names[0], names[-1])
    covered = sum(t[n].size for n in names)
    at = address
    for n in names:
        if t[n].address != at:
            covered = -1
            break
        at += t[n].size
    if covered != length:
        raise ConfigurationError(
            f"{model.name}: the goal registers of {mode.value} mode "
            f"({', '.join(f'{n} at {t[n].address}' for n in names)}) do not fill the "
            f"{length} bytes from {address}: motiond cannot send them in one Sync Write "
            "— use another mode for this model"
        )
    return names, address, length


def is_eeprom(model: ModelSpec, name: str) -> bool:
    """EEPROM items sit below Torque Enable on every supported family (writes need torque off)."""
    return model.table[name].address < model.table[TORQUE_ENABLE].address


def converter_for(cfg: ServoConfig, model: ModelSpec) -> UnitConverter:
    """The unit converter of a configured servo (model defaults where the config is silent;
    a Homing Offset the calibration recorded moves the servo's frame, :func:`register_frame`)."""
    conv = UnitConverter(
        ticks_per_rev=model.ticks_per_rev,
        calibration=cfg.calibration or JointCalibration(),
        velocity_unit=model.velocity_unit,
        current_unit=model.current_unit,
        load_unit=model.load_unit,
        voltage_unit=model.voltage_unit,
        torque_constant=cfg.torque_constant
        if cfg.torque_constant is not None
        else model.torque_constant,
        zero_ticks=model.zero_ticks,
        multi_turn=cfg.mode in (CommandMode.EXTENDED_POSITION, CommandMode.CURRENT_BASED_POSITION),
    )
    if not cfg.homing_offset:
        return conv
    frame = register_frame(FoundState(cfg.servo_id, model.name, homing_offset=cfg.homing_offset),
                           model)  # fmt: skip
    return replace(conv, zero_ticks=frame.zero_ticks, goal_range_start=frame.goal_range_start)


def _recorded_homing_offset(
    cfg: ServoConfig, model: ModelSpec, bus: BusConfig, found: FoundState
) -> list[Finding]:
    """Check the servo's Homing Offset against the one the calibration recorded (none: 0 is
    motiond's own). Returns the findings that remain another tool's.

    Raises:
        ConfigurationError: the servo carries another Homing Offset than the recorded one.
    """
    own = _own_limits(cfg, model)
    findings = foreign_findings(found, model, own)
    recorded = cfg.homing_offset
    if recorded is None or found.homing_offset is None:
        return findings
    if found.homing_offset != recorded:
        joint = f"joint {cfg.joint}, " if cfg.joint else ""
        raise ConfigurationError(
            f"{joint}servo ID {cfg.servo_id} ({model.name}): {HOMING_OFFSET} on the servo is "
            f"{found.homing_offset}, the rig's calibration file says {recorded} (motiond "
            "calibrate --write-servo wrote it): the servo was recalibrated or replaced since. "
            f"Calibrate the joint again (`motiond calibrate CONFIG --joint {cfg.joint or 'JOINT'}"
            f"`), or put the recorded value back (`motiond servo CONFIG write "
            f"{cfg.joint or cfg.servo_id} homing_offset {recorded}`)",
            bus=bus.label, servo_id=cfg.servo_id,
        )  # fmt: skip
    return [f for f in findings if f.register != HOMING_OFFSET]


def _limit_ticks(cfg: ServoConfig, model: ModelSpec, conv: UnitConverter) -> tuple[int, int]:
    lo = cfg.min_position if cfg.min_position is not None else -math.inf
    hi = cfg.max_position if cfg.max_position is not None else math.inf
    if lo >= hi:
        raise ConfigurationError(
            f"min_position {lo} must be below max_position {hi} [rad]", servo_id=cfg.servo_id
        )
    ends = []
    for q, default in ((lo, None), (hi, None)):
        del default
        ends.append(conv.position_ticks(q) if math.isfinite(q) else None)
    a, b = ends
    d = conv.calibration.direction
    # map joint-space ends to raw min/max (direction may swap them)
    raw_lo, raw_hi = (a, b) if d > 0 else (b, a)
    tmin = model.position_min_ticks if raw_lo is None else raw_lo
    tmax = model.position_max_ticks if raw_hi is None else raw_hi
    if not model.position_min_ticks <= tmin < tmax <= model.position_max_ticks:
        raise ConfigurationError(
            f"joint limits [{cfg.min_position}, {cfg.max_position}] rad map to raw "
            f"[{tmin}, {tmax}], outside the servo's range [{model.position_min_ticks}, "
            f"{model.position_max_ticks}] or across its 0/{model.position_max_ticks} seam; "
            "recalibrate the joint's offset or use extended-position mode",
            servo_id=cfg.servo_id,
        )
    return tmin, tmax


def _own_limits(cfg: ServoConfig, model: ModelSpec) -> tuple[int, int] | None:
    """The raw Min/Max Position Limit motiond writes, or None where it writes none."""
    if cfg.mode is not CommandMode.POSITION or MIN_POSITION_LIMIT not in model.table:
        return None
    return _limit_ticks(cfg, model, converter_for(cfg, model))


@dataclass(frozen=True)
class FoundDecision:
    """What start-up does about one servo's found state (:func:`decide_found_state`).

    Attributes:
        policy: The choice it was made under.
        findings: Another tool's values found (empty: nothing to decide).
        converter: The servo's unit converter for this run (the adopted frame and limits, or
            the factory frame with motiond's limits as the goal window).
        writes: Factory values to write first (``--reset``), each logged.
        keep_limits: The servo's own Min/Max Position Limit stay (``--adopt``): the plan
            writes none.
        actions: What was adopted or reset, one line each, for the log and the readiness table.
        limits: The adopted position limits in joint units [rad or m] (low, high), or None.
    """

    policy: ForeignCalibration
    findings: tuple[Finding, ...]
    converter: UnitConverter
    writes: tuple[RegisterWrite, ...] = ()
    keep_limits: bool = False
    actions: tuple[str, ...] = ()
    limits: tuple[float, float] | None = None


_FRAME_REGISTERS = (HOMING_OFFSET, DRIVE_MODE, PHASE)
"""The registers of a servo's frame: reset by writing their factory value, adopted into the
converter (the limits are the other half of a calibration: written by the plan, or kept)."""


def _joint_at_raw(conv: UnitConverter, ticks: int) -> float:
    """Joint position at a raw value of the servo's linear range (not folded)."""
    shaft = (-1 if conv.reverse else 1) * (ticks - conv.zero_ticks)
    return conv.calibration.joint_from_servo(shaft * 2.0 * math.pi / conv.ticks_per_rev)


def decide_found_state(
    cfg: ServoConfig, model: ModelSpec, bus: BusConfig, found: FoundState
) -> FoundDecision:
    """Judge what a servo carries under ``bus.foreign_calibration``.

    Values equal to the factory's or to what motiond writes need no choice.  Another tool's
    Homing Offset, Drive Mode or position limits are, by the policy: refused (the message
    names the servo, the joint, each register and value, why it matters and the command that
    resolves it); adopted — the converter takes the servo's frame (offset, reverse bit) so joint
    values stay the shaft's (the joint calibration is of the shaft: :mod:`.units`), its goals
    stay inside the servo's limits, which are also returned in joint units; or reset to the
    factory values.

    Raises:
        ConfigurationError: Refused, or a state ``--adopt`` cannot take (said how to reset).
    """
    own = _own_limits(cfg, model)
    base = converter_for(cfg, model)
    if own is not None:
        base = replace(base, goal_min_ticks=own[0], goal_max_ticks=own[1])
    policy = ForeignCalibration(bus.foreign_calibration)
    findings = tuple(_recorded_homing_offset(cfg, model, bus, found))
    if not findings:
        return FoundDecision(policy, (), base)
    label = f"{model.name}{f' ({cfg.joint})' if cfg.joint else ''}"
    listed = "; ".join(f"{f.register} = {f.value} (factory {f.factory}: {f.why})"
                       for f in findings)  # fmt: skip
    if policy is ForeignCalibration.REFUSE:
        lo, hi = model.position_min_ticks, model.position_max_ticks
        raise ConfigurationError(
            f"{label} carries another tool's calibration (LeRobot, DYNAMIXEL Wizard, FT SCServo "
            f"Debug): {listed}. The joint calibration in the config is of the servo's shaft, so "
            "positions would be off by it and goals could leap. Start motiond again with "
            "--adopt to use the servo's offset, direction and limits for this run, or with "
            f"--reset to write the factory values (Homing Offset 0, Drive Mode 0 / Phase "
            f"direction bits clear, limits {lo}..{hi}); `motiond doctor --deep CONFIG` lists "
            "what each servo carries",
            bus=bus.label, servo_id=cfg.servo_id,
        )  # fmt: skip
    if policy is ForeignCalibration.RESET:
        writes = tuple(
            RegisterWrite(f.register, f.factory, f"--reset: {f.register} {f.value} → {f.factory}")
            for f in findings
            if f.register in _FRAME_REGISTERS
        )
        actions = tuple(f"reset {f.register} {f.value} → {f.factory}" for f in findings)
        return FoundDecision(policy, findings, base, writes, False, actions)
    return _adopt(cfg, model, bus, found, findings, base, label)


def _adopt(
    cfg: ServoConfig,
    model: ModelSpec,
    bus: BusConfig,
    found: FoundState,
    findings: tuple[Finding, ...],
    base: UnitConverter,
    label: str,
) -> FoundDecision:
    """``--adopt``: the servo's frame and limits into this run's converter."""

    def refuse(what: str) -> ConfigurationError:
        return ConfigurationError(
            f"{label}: --adopt cannot take {what}; start with --reset to write the factory "
            "values instead", bus=bus.label, servo_id=cfg.servo_id,
        )  # fmt: skip

    drive = found.drive_mode or 0
    if drive & ~DRIVE_MODE_REVERSE:
        raise refuse(f"Drive Mode = {drive} (only its reverse bit, 0x01, is a calibration)")
    phase = found.phase or 0
    if phase & PHASE_REVERSE not in (0, PHASE_REVERSE):
        raise refuse(f"Phase = {phase}: one direction bit without the other (0x01 drive, 0x80 "
                     "feedback) makes the servo run away")  # fmt: skip
    h = found.homing_offset or 0
    single_turn = not base.multi_turn
    if (single_turn and model.protocol is not WireProtocol.FEETECH
            and abs(h) > HOMING_OFFSET_POSITION_MODE_MAX):  # fmt: skip
        raise refuse(f"Homing Offset = {h}: outside ±{HOMING_OFFSET_POSITION_MODE_MAX}, which "
                     "the servo ignores in position mode (e-Manual)")  # fmt: skip
    frame = register_frame(found, model)
    conv = replace(base, zero_ticks=frame.zero_ticks, reverse=frame.reverse,
                   goal_range_start=frame.goal_range_start)  # fmt: skip
    actions = [
        f"adopted {f.register} {f.value}" + ("" if f.register == HOMING_OFFSET else " (reverse)")
        for f in findings
        if f.register in _FRAME_REGISTERS
    ]
    limits: tuple[float, float] | None = None
    keep = found.min_position_limit is not None and base.goal_min_ticks is not None
    if keep:
        assert found.min_position_limit is not None
        assert found.max_position_limit is not None
        lo, hi = found.min_position_limit, found.max_position_limit
        if single_turn:  # the goals the servo can reach: its limits within its linear range
            start = frame.goal_range_start
            lo = max(lo, start)
            hi = min(hi, start + math.ceil(model.ticks_per_rev) - 1)
        if lo >= hi:
            raise refuse(
                f"Min/Max Position Limit = {found.min_position_limit}/{found.max_position_limit}"
                f" (with Homing Offset {h} they leave no goal range)"
            )
        conv = replace(conv, goal_min_ticks=lo, goal_max_ticks=hi)
        a, b = sorted((_joint_at_raw(conv, lo), _joint_at_raw(conv, hi)))
        limits = (a, b)
        own_limits = (found.min_position_limit, found.max_position_limit)
        why = (
            ""
            if (lo, hi) == own_limits
            else (f" (its limits {own_limits[0]}..{own_limits[1]} within the offset's reach)")
        )
        actions.append(f"adopted position limits {lo}..{hi} raw{why} = joint {a:.3f}..{b:.3f}")
    return FoundDecision(ForeignCalibration.ADOPT, findings, conv, (), keep, tuple(actions),
                         limits)  # fmt: skip


def plan_configuration(
    cfg: ServoConfig, model: ModelSpec, bus: BusConfig, decision: FoundDecision | None = None
) -> list[RegisterWrite]:
    """The register writes that put one servo in the configured state (torque stays off).

    Args:
        decision: What start-up decided about the servo's found state
            (:func:`decide_found_state`): its ``--reset`` writes come first; with
            ``keep_limits`` (``--adopt``) no position limits are written.  None: as if nothing
            was found.

    Raises:
        ConfigurationError: A setting the model cannot take (mode, limits, gains), naming the
            servo, the setting and the valid choices.
    """
    t = model.table
    sid = cfg.servo_id
    caps = model.capabilities
    conv = converter_for(cfg, model)
    family = family_of(model.protocol)
    plan: list[RegisterWrite] = list(decision.writes) if decision is not None else []
    keep_limits = decision is not None and decision.keep_limits
    if cfg.mode not in caps.modes:
        valid = ", ".join(sorted(m.value for m in caps.modes))
        raise ConfigurationError(
            f"{model.name} has no {cfg.mode.value} mode (it has: {valid})", servo_id=sid
        )
    rdt = round(bus.return_delay / RETURN_DELAY_UNIT)
    if not 0 <= rdt <= 254:
        raise ConfigurationError(f"return_delay must be 0..508 µs (got {bus.return_delay} s)")
    if RETURN_DELAY_TIME in t:
        plan.append(RegisterWrite(RETURN_DELAY_TIME, rdt, "return delay"))
    if OPERATING_MODE in t:
        value = family.mode_values[cfg.mode]
        plan.append(RegisterWrite(OPERATING_MODE, value, f"{cfg.mode.value} mode"))
    if cfg.mode in (CommandMode.POSITION,) and MIN_POSITION_LIMIT in t and not keep_limits:
        tmin, tmax = _limit_ticks(cfg, model, conv)
        plan.append(RegisterWrite(MIN_POSITION_LIMIT, tmin, "lower position limit"))
        plan.append(RegisterWrite(MAX_POSITION_LIMIT, tmax, "upper position limit"))
    if cfg.shutdown is not None:
        if SHUTDOWN not in t:
            raise ConfigurationError(f"{model.name} has no Shutdown register", servo_id=sid)
        plan.append(RegisterWrite(SHUTDOWN, cfg.shutdown, "shutdown mask"))
    if cfg.current_limit is not None:
        if CURRENT_LIMIT not in t or model.current_unit is None:
            raise ConfigurationError(f"{model.name} has no current limit", servo_id=sid)
        plan.append(
            RegisterWrite(
                CURRENT_LIMIT, round(cfg.current_limit / model.current_unit), "current limit"
            )
        )
    for name, value in cfg.gains.items():
        if name not in t:
            gains = [n for n in t.names() if "Gain" in n]
            raise ConfigurationError(
                f"{model.name} has no register {name!r}; its gains are: {', '.join(gains)}",
                servo_id=sid,
            )
        plan.append(RegisterWrite(name, int(value), "gain"))
    velocity_register = family.profile_velocity_register
    required = family.profile_registers_required
    if cfg.profile_velocity is not None and (required or velocity_register in t):
        raw = round(cfg.profile_velocity / model.velocity_unit)
        plan.append(RegisterWrite(velocity_register, raw, "profile velocity"))
    if cfg.profile_acceleration is not None and (required or PROFILE_ACCELERATION in t):
        raw = round(cfg.profile_acceleration / family.profile_acceleration_unit)
        if family.profile_acceleration_max is not None:
            raw = min(raw, family.profile_acceleration_max)
        plan.append(RegisterWrite(PROFILE_ACCELERATION, raw, "profile acceleration"))
    for w in plan:  # every value must fit its register before anything is sent
        try:
            t[w.name].encode(w.value, t.order)
        except ValueError as exc:
            raise ConfigurationError(f"{w.why}: {exc}", servo_id=sid) from None
    return plan
