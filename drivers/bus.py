"""The seam between the daemon and any servo bus: the :class:`Bus` protocol and its values.

Everything here is SI (rad, rad/s, A, N·m, V, °C, s).  Arrays are in the order of
``BusConfig.servos``.  Errors are :class:`~motiond.drivers.errors.DriverError` subclasses; a
servo that fails to answer within a tick is *not* an exception — it is reported stale in
:class:`BusState` (``fresh[i]`` False, ``age[i]`` growing, ``faults[i]`` with ``NO_REPLY``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
import numpy.typing as npt

from .errors import ConfigurationError
from .faults import Fault
from .found_state import FoundState
from .models import Capabilities, CommandMode, ModelSpec
from .models import Protocol as WireProtocol
from .units import JointCalibration
from .wire import PingReply

__all__ = [
    "Bus",
    "BusConfig",
    "BusState",
    "BusStats",
    "ServoConfig",
    "ServoIdentity",
    "ServoTools",
    "StartupReport",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True)
class ServoConfig:
    """One servo on a bus, as configured.

    Attributes:
        servo_id: Bus ID.
        model: Model name (``"XL330-M288"``, ``"STS3215"``, ``"AX-12A"``).
        joint: The joint it drives (for messages).
        calibration: Shaft ↔ joint mapping (offset, direction, gear ratio:
            :class:`~.units.JointCalibration`); every value the bus takes or returns is in
            joint units.  ``None`` → identity (the model's centre is joint zero).
        mode: Command mode to configure.
        min_position: Lower joint limit [rad] written to the servo's limits (EEPROM) and
            clamping every goal, or None.
        max_position: Upper joint limit [rad], or None.
        profile_velocity: Dynamixel Profile Velocity [rad/s] (0 = unlimited), or None.
        profile_acceleration: Profile Acceleration [rad/s²], or None.
        current_limit: Current Limit [A] (current-capable models), or None.
        torque_constant: Override of the model's torque constant [N·m/A].
        stiffness: Override of the position-loop stiffness at the joint [N·m/rad] (a
            calibration); None → derived from the model and its P gain
            (:func:`~motiond.drivers.stiffness.position_stiffness`) times ``gear_ratio²``.
        gains: Raw gain registers by name (``{"Position P Gain": 640}``).
        shutdown: Shutdown mask (which hardware errors cut torque), or None for the default.
        min_firmware: Refuse servos with older firmware, or None.
        homing_offset: The raw Homing Offset (Feetech: Ofs) the rig's calibration file
            records motiond wrote to this servo (``motiond calibrate --write-servo``), or None:
            none recorded. A recorded one is motiond's own: the servo's frame counts in it and
            start-up refuses a servo that carries another value
            (:func:`~.startup.decide_found_state`).
    """

    servo_id: int
    model: str
    joint: str = ""
    calibration: JointCalibration | None = None
    mode: CommandMode = CommandMode.POSITION
    min_position: float | None = None
    max_position: float | None = None
    profile_velocity: float | None = None
    profile_acceleration: float | None = None
    current_limit: float | None = None
    torque_constant: float | None = None
    stiffness: float | None = None
    gains: Mapping[str, int] = field(default_factory=dict)
    shutdown: int | None = None
    min_firmware: int | None = None
    homing_offset: int | None = None

    def __post_init__(self) -> None:
        if not 0 <= self.servo_id <= 252:
            raise ConfigurationError(f"servo ID must be 0..252 (got {self.servo_id})")
        if self.stiffness is not None and not (
            self.stiffness > 0 and math.isfinite(self.stiffness)
        ):
            raise ConfigurationError(
                f"servo {self.servo_id}: stiffness must be a positive finite N·m/rad "
                f"(got {self.stiffness})"
            )


@dataclass(frozen=True)
class BusConfig:
    """One bus (one adapter, one protocol, one baud rate).

    Attributes:
        port: Device path (``/dev/ttyUSB0``) or a name for an injected port.
        protocol: Wire protocol of every servo on it.
        servos: The servos, in the order of every array the bus returns.
        baud: Bus rate [bit/s].
        name: Name used in messages (default: the port).
        return_delay: Return Delay Time to configure [s] (0 recommended).
        timeout: How long a transaction waits for its status packet(s) beyond the wire time
            and the servos' return delays [s] (the config's ``timeout``): it covers the USB
            adapter's latency timer and the host's scheduling jitter, so it must exceed
            ``latency``.  During :meth:`Bus.configure` each status packet is also allowed the
            longest Return Delay Time (508 µs: the servos may still be at factory settings).
        latency: The USB adapter's latency timer [s] (the config's ``latency``; 1 ms when set
            right, 16 ms on an un-tuned FTDI): every reply reaches the host up to this late.
        health_period: How often to read temperature/voltage/hardware error [s].
        probe_period: How often to ping a servo that stopped answering [s].
        watchdog_period: Bus Watchdog period to arm (Dynamixel X) [s], or None to leave it off.
        fast_sync_read: Use Fast Sync Read where every servo supports it.
        reboot_attempts: Reboots tried by :meth:`Bus.recover` before giving up.
        sysfs_root: Where to look for the FTDI ``latency_timer`` (tests inject a tree).
        tick_budget: Time a state read may take [s]; when set, servos whose answer was
            corrupt are asked again (one READ each) while the retry still fits. ``None``: no
            retry within the tick — the next tick is the retry.
        restore_budget: Time a state read may spend restoring the RAM settings of servos
            that rebooted [s] (at least one transaction per read): a restore takes tens of
            transactions, spread over reads so the other servos' readings stay fresh.
        request_low_latency: At start-up, set the FTDI latency timer to 1 ms where the sysfs
            file is writable (else only warn).
        foreign_calibration: What start-up does with calibration another tool left on a
            servo (Homing Offset, Drive Mode, position limits other than motiond's):
            ``"refuse"`` (default: stop and say what was found), ``"adopt"`` (use the servo's
            frame and limits for this run) or ``"reset"`` (write the factory values) —
            :func:`~.startup.decide_found_state`, ``motiond --adopt|--reset``.
        check_wire_timing: Reject status packets that complete sooner than the wire could
            carry them after the request (late answers to an earlier request). ``None``: on,
            except for pseudo-terminals (``/dev/pts/*``), which deliver bytes at once.
        echo: The adapter returns its own TX on RX (a half-duplex board with TX and RX tied;
            the config's ``echo: true``): every transmission reads its echo back and checks
            it before the reply is read (:mod:`.ports`); ``motiond doctor`` says which.
    """

    port: str
    protocol: WireProtocol
    servos: tuple[ServoConfig, ...]
    baud: int = 1_000_000
    name: str = ""
    return_delay: float = 0.0
    timeout: float = 0.004
    latency: float = 0.001
    health_period: float = 0.1
    probe_period: float = 0.25
    watchdog_period: float | None = 0.1
    fast_sync_read: bool = True
    reboot_attempts: int = 3
    sysfs_root: str = "/sys"
    check_wire_timing: bool | None = None
    request_low_latency: bool = True
    tick_budget: float | None = None
    restore_budget: float = 0.001
    foreign_calibration: Literal["refuse", "adopt", "reset"] = "refuse"
    echo: bool = False

    def __post_init__(self) -> None:
        ids = [s.servo_id for s in self.servos]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise ConfigurationError(f"duplicate servo IDs {dup}", bus=self.label)
        if not self.servos:
            raise ConfigurationError("a bus needs at least one servo", bus=self.label)
        if not (self.timeout > 0 and math.isfinite(self.timeout)):
            raise ConfigurationError(
                f"timeout must be a positive number of seconds (got {self.timeout})",
                bus=self.label,
            )
        if not (self.latency >= 0 and math.isfinite(self.latency)):
            raise ConfigurationError(f"latency must be ≥ 0 s (got {self.latency})", bus=self.label)
        if self.timeout <= self.latency:
            raise ConfigurationError(
                f"timeout {self.timeout * 1e3:g} ms does not exceed the adapter's latency "
                f"{self.latency * 1e3:g} ms: every reply would arrive after it; raise the bus's "
                f"`timeout` to at least {(self.latency + 0.002) * 1e3:g} ms, or set the "
                "adapter's latency timer to 1 ms (docs/drivers.md) and `latency` with it",
                bus=self.label,
            )
        if not (self.restore_budget >= 0 and math.isfinite(self.restore_budget)):
            raise ConfigurationError(
                f"restore_budget must be ≥ 0 s (got {self.restore_budget})", bus=self.label
            )
        if self.watchdog_period is not None and not 0.02 <= self.watchdog_period <= 2.54:
            raise ConfigurationError(
                f"watchdog_period must be 0.02..2.54 s (got {self.watchdog_period})", bus=self.label
            )

    @property
    def label(self) -> str:
        """The name used in messages."""
        return self.name or self.port


@dataclass(frozen=True)
class ServoIdentity:
    """What start-up found at a configured ID.

    Attributes:
        servo_id: Bus ID.
        model: Model name found.
        model_number: Model number read.
        firmware: Firmware version read.
        indirect_data: Address of Indirect Data 1 that the health read uses on this servo —
            asked of the servo at start-up where the model's table depends on its firmware
            (X330: 208 or 224), else its table's; ``None`` when the health read does not go
            through the Indirect Address map (Feetech, Protocol 1.0, a mixed-layout bus).
        found: What the servo carried when start-up met it (:mod:`.found_state`), or None.
        calibration: What start-up adopted or reset of another tool's calibration, one line
            each (empty: nothing was found).
        limits: The servo's own position limits in joint units [rad or m] when adopted
            (``--adopt``), or None: the daemon intersects them with the soft limits.
    """

    servo_id: int
    model: str
    model_number: int
    firmware: int
    indirect_data: int | None = None
    found: FoundState | None = None
    calibration: tuple[str, ...] = ()
    limits: tuple[float, float] | None = None


@dataclass(frozen=True)
class StartupReport:
    """Result of :meth:`Bus.configure`.

    Attributes:
        servos: Identity of every configured servo, in configuration order.
        fast_sync_read: Whether the state read uses Fast Sync Read.
        watchdog_armed: Whether the Bus Watchdog was armed.
        warnings: Things that work but should be fixed (each says how).
    """

    servos: tuple[ServoIdentity, ...]
    fast_sync_read: bool
    watchdog_armed: bool
    warnings: tuple[str, ...]


class BusState:
    """One bus's reading in joint units: caller-owned buffers, filled in place.

    Allocate one per bus at start-up (:meth:`empty`) and hand it to every
    :meth:`Bus.read_state`; a warm read allocates nothing.  Arrays are in ``BusConfig.servos``
    order; a stale servo keeps its last good values.

    Attributes:
        ids: Servo IDs (the order of every array).
        time: When the read completed (bus clock) [s].
        position: Joint position [rad or m] (the joint calibration applied; NaN before the
            first good reading).
        velocity: Joint velocity [rad/s or m/s].
        current: Motor current [A], joint sign convention (NaN: no current sensor).
        torque: Joint effort estimate [N·m or N] from current × torque constant × gear (NaN
            if unknown).
        load: Load as a fraction of maximum torque, joint sign convention (NaN where not
            reported).
        stamp: Time of each servo's last good state reading [s] (−inf before any).
        age: ``time − stamp`` [s].
        fresh: This tick's read got a valid reply from the servo.
        missed_reads: State reads each servo gave no valid answer to, since the bus was built.
        error_byte: Each servo's last status-packet error byte, as sent.
        faults: Each servo's current faults (one :class:`Fault` flag set per servo).
        temperature: [°C] from the last health read (NaN before any).
        voltage: Input voltage [V] from the last health read.
        hardware_error: Raw hardware-error bits from the last health read.
        health_stamp: Time of each servo's last good health read [s].
    """

    __slots__ = (
        "_floats", "_ints", "age", "current", "error_byte", "faults", "fresh", "hardware_error",
        "health_stamp", "ids", "load", "missed_reads", "position", "stamp", "temperature",
        "time", "torque", "velocity", "voltage",
    )  # fmt: skip

    def __init__(self, ids: Sequence[int]) -> None:
        n = len(ids)
        self.ids: tuple[int, ...] = tuple(ids)
        self.time = -math.inf
        # The float arrays are rows of one block and the integer ones of another, so that a
        # whole reading is copied with one call per block (:meth:`copy_from`): at a few
        # servos numpy's per-call overhead, not the bytes, is the cost.  Fill them in place.
        f = np.empty((10, n))
        f[:5] = np.nan
        f[5] = -np.inf
        f[6] = np.inf
        f[7:9] = np.nan
        f[9] = -np.inf
        self._floats: FloatArray = f
        self.position: FloatArray = f[0]
        self.velocity: FloatArray = f[1]
        self.current: FloatArray = f[2]
        self.torque: FloatArray = f[3]
        self.load: FloatArray = f[4]
        self.stamp: FloatArray = f[5]
        self.age: FloatArray = f[6]
        self.temperature: FloatArray = f[7]
        self.voltage: FloatArray = f[8]
        self.health_stamp: FloatArray = f[9]
        k = np.zeros((3, n), dtype=np.int64)
        self._ints: IntArray = k
        self.missed_reads: IntArray = k[0]
        self.error_byte: IntArray = k[1]
        self.hardware_error: IntArray = k[2]
        self.fresh: BoolArray = np.zeros(n, dtype=np.bool_)
        self.faults: list[Fault] = [Fault.NONE] * n

    def copy_from(self, other: BusState, now: float) -> None:
        """Every reading of ``other`` (same servos) into these buffers, ``age`` at ``now`` [s]
        (allocates nothing; the fault list is copied element by element)."""
        self.time = now
        np.copyto(self._floats, other._floats)
        np.subtract(now, self.stamp, out=self.age)
        np.copyto(self._ints, other._ints)
        np.copyto(self.fresh, other.fresh)
        self.faults[:] = other.faults

    @classmethod
    def empty(cls, ids: Sequence[int]) -> BusState:
        """Buffers for a bus with these servo IDs (nothing read yet)."""
        return cls(ids)


@dataclass
class BusStats:
    """Counters since open (mutable; read them, do not write)."""

    ticks: int = 0
    state_reads: int = 0
    health_reads: int = 0
    writes: int = 0
    timeouts: int = 0
    corrupt: int = 0
    stray: int = 0
    fast_fallbacks: int = 0
    retries: int = 0
    register_retries: int = 0
    probes: int = 0
    recoveries: int = 0


class Bus(Protocol):
    """A servo bus as the control loop drives it, in joint units (each servo's
    :class:`~.units.JointCalibration` applied inside).  One thread per bus; no method blocks
    longer than its transaction budgets (wire time + return delay + latency margin).

    :class:`~.servo_bus.ServoBus` implements it (hardware, or the simulator's port) and adds
    the tools' operations (:class:`ServoTools`: ping, scan, registers, recovery)."""

    @property
    def name(self) -> str:
        """Name for messages."""
        ...

    @property
    def ids(self) -> tuple[int, ...]:
        """Configured IDs, in array order."""
        ...

    def open(self) -> None:
        """Open the port at the configured baud. Raises ``PortLost``."""
        ...

    def close(self, *, torque_off: bool = True) -> None:
        """Disable torque where possible (unless ``torque_off`` is False: a rig that exits
        holding) and close the port (never raises)."""
        ...

    def configure(self) -> StartupReport:
        """Ping and verify every servo, write the configuration (torque stays off).
        Raises ``ModelMismatch``, ``BusTimeout``, ``ServoRejected``, ``ConfigurationError``."""
        ...

    def read_state(self, out: BusState | None = None, *, health: bool | None = None) -> BusState:
        """One group read of position, velocity and current/load into ``out`` (a new
        :class:`BusState` when None), plus the health read: when due (``health`` None, every
        ``health_period``), now (True) or not in this call (False).  Never raises for one
        servo's silence; raises ``PortLost`` if the port is gone."""
        ...

    def write_commands(self, position: npt.ArrayLike, current: npt.ArrayLike | None = None) -> None:
        """One Sync Write of goal joint positions [rad or m] (and goal currents [A] where the
        servos' mode takes them; NaN entries keep position-only).  Feeds the Bus Watchdog."""
        ...

    def enable_torque(self, ids: Sequence[int] | None = None) -> None:
        """Goal := present position, then torque on (no joint moves)."""
        ...

    def disable_torque(self, ids: Sequence[int] | None = None) -> None:
        """Torque off (servos go limp)."""
        ...

    def reboot(self, servo_id: int) -> None:
        """Reboot one servo (clears a hardware-error shutdown; torque comes back off).  Its RAM
        settings (gains, profiles, health map, Bus Watchdog) are put back over the state reads
        it answers (``restore_budget`` of each), torque left off.  On a family without a Reboot
        instruction (Dynamixel 1.0: AX-12A) its alarm shutdown is released instead
        (``clear_alarm``: Torque Limit restored, read back)."""
        ...

    def set_bus_watchdog(self, period: float | None) -> None:
        """(Re-)arm every servo's Bus Watchdog at ``period`` [s] (clearing a trip), or disarm
        it (None or 0: servos keep their last goal when packets stop).  Servos without one
        are skipped."""
        ...

    def position_stiffness(self, servo_id: int) -> float:
        """Position-loop stiffness at the joint [N·m/rad or N/m]: the configured override, else
        derived from the model and the P gain read from the servo, times ``gear_ratio²``;
        ``inf`` when unknown or the servo is not in a position mode (no offset can stand in for
        torque then): a joint effort τ is held by a goal offset τ/K."""
        ...


class ServoTools(Bus, Protocol):
    """What :class:`~.servo_bus.ServoBus` offers beyond the loop's :class:`Bus`: discovery,
    named registers and recovery (``motiond scan``/``doctor``/``torque-off``, tests)."""

    @property
    def stats(self) -> BusStats:
        """Counters."""
        ...

    def reopen(self) -> bool:
        """Try to reopen a lost port and re-verify the servos; True when the bus is back."""
        ...

    def ping(self, servo_id: int) -> PingReply:
        """Ping one ID. Raises ``BusTimeout`` / ``CorruptPacket``."""
        ...

    def scan(self, ids: Sequence[int] = ...) -> list[PingReply]:
        """Ping each ID once at the current baud; the ones that answered."""
        ...

    def model(self, servo_id: int) -> ModelSpec:
        """The model found at an ID (after :meth:`configure`)."""
        ...

    def capabilities(self, servo_id: int) -> Capabilities:
        """What the servo at an ID can do."""
        ...

    def restore(self, servo_id: int) -> None:
        """Re-apply a rebooted servo's RAM settings (gains, profiles, health map, Bus
        Watchdog), torque left off; call it before re-arming a servo rebooted with
        :meth:`reboot`."""
        ...

    def recover(self, servo_id: int) -> bool:
        """Reboot a shut-down servo and re-arm it at its present position, within the
        configured number of attempts; True when it is back with torque on."""
        ...

    def read_register(self, servo_id: int, name: str) -> int:
        """Read a named register (decoded integer: sign and byte order applied)."""
        ...

    def write_register(self, servo_id: int, name: str, value: int) -> None:
        """Write a named register (EEPROM rules apply: torque off, Feetech Lock)."""
        ...
