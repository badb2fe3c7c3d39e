"""What runs inside a servo: the control cycle (the law of each mode is in
:mod:`.control_laws`), limits, protections (overload, overheat, voltage), the Bus Watchdog,
the motor's physics, and the present values it publishes.

Time advances in fixed control cycles of :data:`CONTROL_PERIOD` (1 ms, i.e. 1 kHz); the state
reported on the bus is the state at the last whole cycle. The cycles count from the servo's
power-on (:meth:`Firmware.power_on_at`: the clock's time when it is put on a bus, else the
first time it is given), not from 0, so a bus on a clock that reads 10⁶ s — ``time.monotonic()``
eleven days after boot — runs as one that starts at 0; the Realtime Tick counts from power-on.
Gains are the control table's, in
the firmware's raw units (e-Manual controller diagrams: KPP = P/128, KPI = I/65536, KPD = D/16,
KVP = P/128, KVI = I/65536; output in PWM units of 885 = 100 % duty).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from . import control_laws
from .control_laws import DXL_CURRENT_UNIT, PWM_FULL, RPM_0229, TWO_PI
from .control_table import BlockWriter, ItemSpec, WriteRefusal

if TYPE_CHECKING:
    from .servo import SimServo

__all__ = ["CONTROL_PERIOD", "Firmware", "HardwareError"]

CONTROL_PERIOD = 1e-3  # [s]
FEETECH_CURRENT_UNIT = 6.5e-3  # STS Present Current [A] (Feetech memory table)
WATCHDOG_UNIT = 0.020  # [s]
GOAL_ITEMS = ("Goal PWM", "Goal Current", "Goal Velocity", "Goal Position")
HOMING_OFFSET_POSITION_MODE = 1024
"""Dynamixel X: in Position Control Mode a Homing Offset outside ±1024 is ignored (e-Manual,
Homing Offset(20): "any invalid Homing Offset(20) values will be ignored (valid range : -1,024 ~
1,024)")."""
FEETECH_DRIVE_REVERSE = 0x01  # Phase (18) BIT0: driver direction phase (STS and SCSCL tables)
AX_HARDWARE_BITS = 0x25
"""The AX-12A status error bits that are the servo's condition, not a packet's: input voltage
(0x01), overheating (0x04), overload (0x20) — the same bit positions as Hardware Error Status."""

_Limits = tuple[float | None, float, float, float, bool, float]


class HardwareError:
    """Dynamixel X Hardware Error Status (70) bits (e-Manual, PROTOCOL.md §3.3)."""

    INPUT_VOLTAGE = 0x01
    OVERHEATING = 0x04
    ENCODER = 0x08
    ELECTRICAL_SHOCK = 0x10
    OVERLOAD = 0x20


class Firmware:
    """The firmware and motor of one servo.

    Args:
        servo: The servo it runs in.
        position: Initial output-shaft angle [rad] relative to the encoder's mid value.
    """

    def __init__(self, servo: SimServo, position: float) -> None:
        self.servo = servo
        self.t = 0.0  # [s] the time of the last whole control cycle
        self.power_on: float | None = None  # [s] when the cycles started (power_on_at)
        self.cycles = 0  # whole control cycles run by update() since power-on
        self.supply = servo.motor.voltage  # [V]
        self.external_torque = 0.0  # [N·m] applied by a load or the rig
        self.load_inertia = 0.0  # [kg·m²] added at the output shaft
        # Feetech STS: Present Current is the current's magnitude (the memory table gives it no
        # direction bit; its direction is Present Load's). True: a servo that sets bit 15 for a
        # negative current, as Feetech's SDK (SMS_STS::ReadCurrent) decodes it — the reading
        # the documentation does not rule out (docs/simulator.md).
        self.current_sign_bit = False
        self.coupled = False  # True when something else moves the shaft (a rig, a test)
        self.driven_by_rig = False  # True when a SimulatedRig runs the control cycles
        self.dirty = True  # present values not yet written to the table
        self.law_version = -1  # table version the cached control-law items were read at
        self.law_items: tuple[float, ...] = ()
        self._limits_version = -1
        self._pub: BlockWriter | None = None  # stores the published items
        self._has_present_current = False
        self._current_unit = 1e-3
        self._limits: _Limits = (None, 0.0, 0.0, 0.0, False, 0.0)
        self._frame_version = -1
        self._frame: tuple[float, float, int] = (1.0, 1.0, 0)
        self._law = control_laws.law_of(servo.family)
        info = servo.info
        self.ticks_per_rad = info.ticks_per_rad  # encoder positions per radian [1/rad]
        self._half_turn = info.resolution / 2
        self.restart(position)
        self.temperature = servo.motor.ambient

    # -- state -----------------------------------------------------------------------------
    def restart(self, position: float) -> None:
        """Power-up state at shaft angle ``position`` [rad]: torque off, integrators clear."""
        self.position = position
        self.velocity = 0.0
        self.current = 0.0
        self.duty = 0.0
        self.hardware_error = 0
        self.overload = 0.0
        self.integral = 0.0
        self.last_error = 0.0
        self.traj_position = position
        self.traj_velocity = 0.0
        self.traj_acceleration = 0.0
        self.watchdog_tripped = False
        self.last_packet = self.t
        self.forced_error = 0
        self.condition = 0  # AX-12A: the error condition of the last control cycle
        self.shutdown_bits = 0  # AX-12A: the condition bits that tripped the alarm shutdown
        if not hasattr(self, "temperature"):
            self.temperature = self.servo.motor.ambient
        self._publish()
        # At power-up the goal is the present position: enabling torque holds the shaft still.
        names = self.servo.names
        present = self.servo.table.get(names.present_position)
        self.servo.table.set(names.goal_position, present)

    @property
    def resolution(self) -> int:
        """Number of encoder positions (4096 per turn; 1024 over 300° for AX-12A/SCS0009)."""
        return self.servo.info.resolution

    def _ticks(self, angle: float) -> float:
        return angle * self.ticks_per_rad + self._half_turn

    def frame(self) -> tuple[float, float, int]:
        """How the servo's own frame sits on the shaft: ``(sense, drive, offset)``.

        ``sense`` (±1) is the direction the servo counts positions and velocities in
        (the encoder's raw count of shaft angle θ [rad] is ``sense·θ·ticks_per_rad + mid``);
        ``drive`` (±1) the direction a positive output turns the motor; ``offset`` [ticks]
        the homing offset between the raw count and Present Position (Dynamixel X: present =
        raw + offset; Feetech STS: present = raw − offset).

        Dynamixel X, Drive Mode (10) bit 0 (e-Manual "Drive Mode": Reverse Mode, CCW
        negative, "Goal Position, Present Position will have a inverted direction"): both
        −1 — the whole rotational direction is inverted, so velocity, current and PWM read
        reversed too (the e-Manual's wording for the X540/MX(2.0) pages; its X330/X430 pages
        name only the positions). The e-Manual gives no map for the reversed count; the
        simulator reflects it about the mid value (2048 ↔ 2048, 1000 ↔ 3096). The Homing
        Offset keeps its sign ("the sign of Homing Offset value will not be reversed").

        Feetech, Phase (18) (Feetech's STS memory table, ftservo-wiki
        docs/en/reference/parameter/memory-sts.md §3.1; SCSCL: memory-scscl.md §3.1): BIT0
        "driver direction phase" sets ``drive``, BIT7 "position feedback direction phase"
        sets ``sense`` where the model has it (:attr:`.ModelInfo.feedback_phase_bit`: the
        STS; the SCSCL table has no such bit) — "if the servo runs in
        reverse, the phase value is 128+1=129". One bit without the other turns the position
        loop's feedback positive: the servo runs away, as a real one would.
        """
        table = self.servo.table
        if self._frame_version == table.version:
            return self._frame
        family = self.servo.family
        if family == "dxl2":
            reverse = -1.0 if table.get("Drive Mode") & 0x01 else 1.0
            offset = table.get("Homing Offset")
            if table.get("Operating Mode") == 3 and abs(offset) > HOMING_OFFSET_POSITION_MODE:
                offset = 0
            frame = (reverse, reverse, offset)
        elif family == "feetech":
            phase = table.get("Phase") if table.spec.has("Phase") else 0
            feedback = phase & self.servo.info.feedback_phase_bit
            frame = (
                -1.0 if feedback else 1.0,
                -1.0 if phase & FEETECH_DRIVE_REVERSE else 1.0,
                table.get("Homing_Offset") if table.spec.has("Homing_Offset") else 0,
            )
        else:
            frame = (1.0, 1.0, 0)
        self._frame = frame
        self._frame_version = table.version
        return frame

    def raw_count(self, angle: float) -> float:
        """The encoder's raw count [ticks] of shaft angle ``angle`` [rad] in the servo's own
        direction (:meth:`frame`), before any homing offset; not wrapped."""
        return self._ticks(self.frame()[0] * angle)

    def angle(self, ticks: float) -> float:
        """Shaft angle [rad] of encoder position ``ticks`` (mid value = 0 rad)."""
        return (ticks - self._half_turn) / self.ticks_per_rad

    # -- the host's writes -----------------------------------------------------------------
    def note_packet(self, t: float) -> None:
        """An instruction packet arrived at ``t`` [s] (feeds the Bus Watchdog)."""
        if self.power_on is None:
            self.power_on_at(t)
        self.last_packet = t

    def check_item(self, item: ItemSpec, value: int) -> WriteRefusal | None:
        """The firmware's own write rules, beyond the table's ranges."""
        s = self.servo
        if s.family != "dxl2":
            return None
        if self.watchdog_tripped and item.name in GOAL_ITEMS:
            return WriteRefusal.RANGE
        if item.name == "Goal Position":
            mode = s.table.get("Operating Mode")
            if mode == 3:
                low, high = s.table.get("Min Position Limit"), s.table.get("Max Position Limit")
                if not low <= value <= high:
                    return WriteRefusal.LIMIT
            elif not -1_048_575 <= value <= 1_048_575:
                return WriteRefusal.RANGE
        if item.name == "Bus Watchdog" and value != 0 and self.watchdog_tripped:
            return WriteRefusal.RANGE  # must be cleared with 0 first
        return None

    def on_write(self, item: ItemSpec, old: int, new: int, t: float) -> None:
        """Side effects of an applied write."""
        s = self.servo
        table = s.table
        if item.name == s.names.torque_enable:
            if new and s.family != "dxl1" and self.hardware_error & self._shutdown_mask():
                table.set(item.name, 0)  # a latched shutdown error keeps torque off
            elif new and not old:
                self.traj_position = self.position
                self.traj_velocity = 0.0
                self.integral = 0.0
                self.last_error = 0.0
            if s.family == "feetech" and new == 128:
                # Calibrate: the present position becomes 2048 (Homing_Offset takes the rest).
                if table.spec.has("Homing_Offset"):
                    raw = round(self.raw_count(self.position)) % self.resolution
                    table.set("Homing_Offset", max(-2047, min(2047, raw - 2048)))
                table.set(item.name, 0)
        elif s.family == "dxl2" and item.name == "Operating Mode" and new != old:
            table.set("Profile Velocity", 0)
            table.set("Profile Acceleration", 0)
            table.set("Goal PWM", table.get("PWM Limit"))
            if table.spec.has("Goal Current"):
                table.set("Goal Current", table.get("Current Limit"))
        elif s.family == "dxl1" and item.name == "Torque Limit" and new:
            if self.condition & self._shutdown_mask():
                table.set(item.name, 0)  # the cause persists: the shutdown holds
            else:  # "once error conditions are resolved and Torque Limit is changed to the
                self.shutdown_bits = 0  # value other than 0, the motor can be operated again"
                self.hardware_error = self.condition
        elif s.family == "dxl2" and item.name == "Bus Watchdog":
            if new == 0:
                self.watchdog_tripped = False
            self.last_packet = t
        self._publish()

    def _shutdown_mask(self) -> int:
        s = self.servo
        if s.names.shutdown is None:
            return 0xFF
        return s.table.get(s.names.shutdown)

    def raise_error(self, bits: int) -> None:
        """Latch hardware error ``bits``; a bit in the Shutdown mask turns torque off (on the
        AX-12A: sets Torque Limit to 0, :meth:`alarm`)."""
        self.hardware_error |= bits
        if self.servo.family == "dxl1":
            self.alarm(bits)
        elif bits & self._shutdown_mask() and self.servo.torque_on:
            self.servo.table.set(self.servo.names.torque_enable, 0)
        self._publish()

    def alarm(self, bits: int) -> None:
        """AX-12A Alarm Shutdown (18): status error ``bits`` in its mask set Torque Limit (34)
        to 0 — "the motor output becomes 0 % by resetting the value of Torque Limit to 0"
        (e-Manual); Torque Enable is left as it was.  A condition bit (voltage, overheating,
        overload) stays in every status packet until the host writes Torque Limit ≠ 0 with
        the condition gone (:meth:`on_write`); a packet's own error (instruction, range,
        checksum, angle limit) only trips the shutdown."""
        hit = bits & self._shutdown_mask()
        if not hit:
            return
        self.shutdown_bits |= hit & AX_HARDWARE_BITS
        self.hardware_error |= hit & AX_HARDWARE_BITS
        self.servo.table.set("Torque Limit", 0)

    @property
    def alarm_led(self) -> bool:
        """The Alarm LED blinks: a reported error bit is in the AX-12A's Alarm LED (17) mask
        (other families: a hardware error is latched)."""
        if self.servo.family != "dxl1":
            return self.hardware_error != 0
        return bool(self.hardware_error & self.servo.table.get("Alarm LED"))

    # -- time ------------------------------------------------------------------------------
    def power_on_at(self, t: float) -> None:
        """Power on at ``t`` [s]: the control cycles run from ``t`` (the simulated bus calls it
        with its clock's time when the servo is put on it; :meth:`update` and
        :meth:`note_packet` with the first time they are given, for a servo on no bus). The
        state is kept; the last cycle's and the last packet's time become ``t``."""
        if not math.isfinite(t):
            raise ValueError(f"servo {self.servo.slot}: power-on time must be finite (got {t!r} s)")
        self.power_on = t
        self.cycles = 0
        self.t = t
        self.last_packet = t

    def update(self, t: float) -> None:
        """Run whole control cycles up to time ``t`` [s] (a rig runs its servos itself).

        Cycle ``n`` runs at ``power_on + n * CONTROL_PERIOD``, computed from the count rather
        than summed: at 10⁶ s a float's step is 1.2e-10 s and a running sum of 1 ms would drift
        by 5e-11 s a cycle; the slack of the comparison grows with the clock for the same
        reason."""
        start = self.power_on
        if start is None:
            self.power_on_at(t)
            start = t
        if self.driven_by_rig:
            return
        n = self.cycles
        slack = 1e-12 + 1e-15 * abs(t)  # [s] a float's rounding at the clock's magnitude
        stepped = False
        while start + (n + 1) * CONTROL_PERIOD <= t + slack:
            n += 1
            self.t = start + n * CONTROL_PERIOD
            self.step(CONTROL_PERIOD)
            stepped = True
        self.cycles = n
        if stepped:
            self.dirty = True

    def publish(self, force: bool = False) -> None:
        """Write the present values into the control table (if they changed, unless ``force``:
        a test or fault may have changed the state directly)."""
        if self.dirty or force:
            self._publish()

    def step(self, dt: float) -> None:
        """One control cycle of ``dt`` [s]: control law, motor, shaft, heat, protections."""
        s = self.servo
        table = s.table
        if self._limits_version != table.version:
            self._refresh_limits()
        limits = self._limits
        torque_on = limits[4]
        m = s.motor
        if (
            not torque_on
            and self.velocity == 0.0
            and self.external_torque == 0.0
            and not self.coupled
            and self.temperature == m.ambient
        ):
            # At rest with torque off, nothing moves and nothing heats: only the protections
            # (supply, limits) can change anything.
            self.duty = 0.0
            self.current = 0.0
            self._protect(dt, limits)
            return
        powered = s.powered
        if not powered:
            self.duty = 0.0
            self.current = 0.0
        else:
            if not self.watchdog_tripped:  # the Bus Watchdog
                timeout = limits[5]
                if torque_on and timeout > 0.0 and self.t - self.last_packet > timeout:
                    self.force_watchdog_trip()
            self.duty = self._law(self, dt) if torque_on else 0.0
            if self._limits_version != table.version:  # the watchdog or the law may have cut it
                self._refresh_limits()
            limits = self._limits
            torque_on = limits[4]
        if torque_on and powered:
            current = (self.duty * self.supply - m.ke * self.velocity) / m.resistance
        else:
            current = 0.0
        limit = limits[0]
        if limit is not None and abs(current) > limit:
            current = math.copysign(limit, current)
            self.duty = (current * m.resistance + m.ke * self.velocity) / max(self.supply, 1e-9)
        self.current = current
        if not self.coupled:
            self._integrate_shaft(m.kt * current + self.external_torque, dt)
        # heat: I²R in, cooling to ambient out
        temperature = self.temperature
        power = current * current * m.resistance
        cooling = (temperature - m.ambient) / m.thermal_resistance
        self.temperature = temperature + (power - cooling) * dt / m.thermal_capacity
        self._protect(dt, limits)

    def motor_torque(self) -> float:
        """The motor's torque at the output shaft in the last cycle [N·m]."""
        return self.servo.motor.kt * self.current

    def _integrate_shaft(self, drive: float, dt: float) -> None:
        m = self.servo.motor
        inertia = m.inertia + self.load_inertia
        friction = m.friction(self.velocity, drive)
        velocity = self.velocity + (drive + friction) * dt / inertia
        if self.velocity != 0.0 and velocity * self.velocity < 0.0 and abs(drive) <= m.coulomb:
            velocity = 0.0  # friction stops the shaft; it does not reverse it
        self.velocity = velocity
        self.position += velocity * dt

    def _heat(self, dt: float) -> None:
        m = self.servo.motor
        power = self.current * self.current * m.resistance
        cooling = (self.temperature - m.ambient) / m.thermal_resistance
        self.temperature += (power - cooling) * dt / m.thermal_capacity

    def _protect(self, dt: float, limits: _Limits) -> None:
        """Overload integrator, overheating and input voltage against ``limits`` (this cycle's
        :meth:`_table_limits`); a new error bit is latched (and may cut the torque)."""
        m = self.servo.motor
        current = self.current
        overload_current = m.overload_current
        if abs(current) > overload_current:
            self.overload += (
                ((current / overload_current) ** 2 - 1.0) * dt / (3.0 * m.overload_time)
            )
        elif self.overload != 0.0:
            self.overload = max(0.0, self.overload - dt / m.overload_time)
        bits = self.forced_error
        if self.overload >= 1.0:
            bits |= HardwareError.OVERLOAD
        _, temperature_limit, min_voltage, max_voltage, _, _ = limits
        if self.temperature > temperature_limit:
            bits |= HardwareError.OVERHEATING
        volts = self.supply * 10.0
        if not min_voltage <= volts <= max_voltage:
            bits |= HardwareError.INPUT_VOLTAGE
        if self.servo.family == "dxl1":
            self._ax_condition(bits)
        elif bits & ~self.hardware_error:
            self.raise_error(bits)

    def _ax_condition(self, bits: int) -> None:
        """AX-12A: the status error byte reports this cycle's condition ``bits`` plus the
        bits that tripped the alarm shutdown (latched until Torque Limit is rewritten); a
        new bit may trip it (:meth:`alarm`).  An injected error is a momentary cause (a stall,
        a spike): it trips the alarm once; a lasting one is the physics (temperature, supply,
        a load the servo cannot hold)."""
        self.forced_error = 0
        self.condition = bits
        if bits & ~self.hardware_error:
            self.alarm(bits & ~self.hardware_error)
        reported = bits | self.shutdown_bits
        if reported != self.hardware_error:
            self.hardware_error = reported
            self._publish()

    def clear_turns(self) -> None:
        """Protocol 2.0 Clear: fold the multi-turn position back into one revolution."""
        turns = math.floor(self.position / TWO_PI + 0.5)
        self.position -= turns * TWO_PI
        self.traj_position -= turns * TWO_PI
        self._publish()

    def force_watchdog_trip(self) -> None:
        """Trip the Bus Watchdog now, as if the host had gone silent."""
        s = self.servo
        if s.family != "dxl2":
            return
        self.watchdog_tripped = True
        s.table.set("Bus Watchdog", -1)
        self.traj_position = self.position
        self.traj_velocity = 0.0
        s.table.set("Goal Velocity", 0)

    # -- control laws ----------------------------------------------------------------------
    def _table_limits(self) -> _Limits:
        """(current limit [A] or None, Temperature Limit [°C], Min/Max Voltage Limit [0.1 V],
        torque on, Bus Watchdog [s] or 0), decoded once per table change."""
        if self._limits_version != self.servo.table.version:
            self._refresh_limits()
        return self._limits

    def _refresh_limits(self) -> None:
        s = self.servo
        table = s.table
        watchdog = table.get("Bus Watchdog") if s.family == "dxl2" else 0
        self._limits = (
            self._read_current_limit(),
            float(table.get(s.names.temperature_limit)),
            float(table.get(s.names.min_voltage)),
            float(table.get(s.names.max_voltage)),
            table.get(s.names.torque_enable) != 0,
            watchdog * WATCHDOG_UNIT if watchdog > 0 else 0.0,
        )
        self._limits_version = table.version

    def _read_current_limit(self) -> float | None:
        s = self.servo
        if s.family != "dxl2" or not s.table.spec.has("Current Limit"):
            return None
        unit = DXL_CURRENT_UNIT.get(s.info.name, 1e-3)
        limit = s.table.get("Current Limit") * unit
        if s.table.get("Operating Mode") in (0, 5):
            limit = min(limit, abs(s.table.get("Goal Current")) * unit)
        return limit

    # -- what the host reads ---------------------------------------------------------------
    def _publish(self) -> None:
        """Write the present values into the table's bytes (without bumping its version: no
        cached setting depends on them)."""
        self.dirty = False
        s = self.servo
        t = s.table
        writer = self._pub
        if writer is None:
            writer = self._pub = BlockWriter(t.spec, self._published_items())
        sense, drive, offset = self.frame()
        ticks = self._ticks(sense * self.position)  # the raw count, not wrapped
        volts = round(self.supply * 10.0)
        temp = round(self.temperature)
        if s.family == "dxl2":
            mode = t.get("Operating Mode")
            # Present Position = actual + Homing Offset (e-Manual); in Position Control Mode
            # the actual position is the single-turn count 0..4095, so present may lie
            # anywhere in -1024..5119.
            present = (round(ticks) % 4096 if mode == 3 else ticks) + offset
            velocity_raw = round(sense * self.velocity / RPM_0229)
            if self._has_present_current:
                current = round(drive * self.current / self._current_unit)
            else:
                load = drive * self.current / s.motor.stall_current * 1000.0
                current = round(max(-1000.0, min(1000.0, load)))
            moving = abs(velocity_raw) > t.get("Moving Threshold")
            values = [
                round(present),
                velocity_raw,
                round(drive * self.duty * PWM_FULL),
                current,
                volts,
                temp,
                self.hardware_error,
                int(moving),
                round(sense * self.traj_velocity / RPM_0229),
                round(self._ticks(sense * self.traj_position) + offset),
                round((self.t - (self.power_on if self.power_on is not None else 0.0)) * 1e3)
                % 32768,
            ]
        elif s.family == "feetech":
            step_rate = sense * self.velocity * self.ticks_per_rad
            # Present = raw - Homing_Offset (LeRobot's feetech.py, _get_half_turn_homings:
            # "Present_Position = Actual_Position - Homing_Offset"), not wrapped: Feetech's
            # STS table gives Present Position a direction bit (BIT15), so a present below 0
            # reads sign-magnitude and one above 4095 as it is (a third party measured an
            # STS3215 reading 1825..5638 over its travel).
            values = [
                round(ticks) % self.resolution - offset,
                round(step_rate),
                round(max(-1000.0, min(1000.0, drive * self.duty * 1000.0))),
                volts,
                temp,
            ]
            if self._has_present_current:  # 6.5 mA units, a magnitude (see __init__)
                magnitude = round(abs(self.current) / FEETECH_CURRENT_UNIT)
                if self.current_sign_bit and drive * self.current < 0.0 and magnitude:
                    magnitude |= 0x8000
                values.append(magnitude)
            values += [self._feetech_status(), int(abs(step_rate) > 4)]
        else:
            speed = round(self.velocity / (0.111 * TWO_PI / 60.0))
            values = [
                max(0, min(1023, round(ticks))),
                max(-1023, min(1023, speed)),
                round(max(-1023.0, min(1023.0, self.duty * 1023.0))),
                volts,
                temp,
                int(abs(speed) > 2),
            ]
        t.store(writer, values)

    def _published_items(self) -> list[str]:
        """The published items of this servo's family, in :meth:`_publish`'s order."""
        s = self.servo
        spec = s.table.spec
        if s.family == "dxl2":
            self._has_present_current = spec.has("Present Current")
            self._current_unit = DXL_CURRENT_UNIT.get(s.info.name, 1e-3)
            return [
                "Present Position",
                "Present Velocity",
                "Present PWM",
                "Present Current" if self._has_present_current else "Present Load",
                "Present Input Voltage",
                "Present Temperature",
                "Hardware Error Status",
                "Moving",
                "Velocity Trajectory",
                "Position Trajectory",
                "Realtime Tick",
            ]
        if s.family == "feetech":
            self._has_present_current = spec.has("Present_Current")
            names = ["Present_Position", "Present_Velocity", "Present_Load", "Present_Voltage"]
            names.append("Present_Temperature")
            if self._has_present_current:
                names.append("Present_Current")
            return [*names, "Status", "Moving"]
        return [
            "Present Position",
            "Present Speed",
            "Present Load",
            "Present Voltage",
            "Present Temperature",
            "Moving",
        ]

    def _feetech_status(self) -> int:
        bits = 0
        if self.hardware_error & HardwareError.INPUT_VOLTAGE:
            bits |= 0x01
        if self.hardware_error & HardwareError.ENCODER:
            bits |= 0x02
        if self.hardware_error & HardwareError.OVERHEATING:
            bits |= 0x04
        if self.hardware_error & HardwareError.ELECTRICAL_SHOCK:
            bits |= 0x08
        if self.hardware_error & HardwareError.OVERLOAD:
            bits |= 0x20
        return bits
