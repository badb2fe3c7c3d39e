"""The bus: one group read and one group write per tick, every servo's health, bounded time.

:class:`ServoBus` implements :class:`~motiond.drivers.bus.Bus` for Dynamixel 2.0, Dynamixel 1.0
and Feetech through :mod:`motiond.drivers.wire`.  Ticks and raw units stay inside; the daemon
sees SI arrays.  A servo that stops answering is taken out of the group read after its first
silent tick (so it costs at most one read budget) and pinged every ``probe_period`` until it
answers again; the others' data is never lost with it.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Sequence
from typing import TypeVar

import numpy as np
import numpy.typing as npt

from .bus import BusConfig, BusState, BusStats, ServoIdentity, StartupReport
from .errors import (
    BusTimeout,
    ConfigurationError,
    CorruptPacket,
    DriverError,
    ModelMismatch,
    PortLost,
    ServoRejected,
    UnsupportedOperation,
)
from .faults import (
    Fault,
    decode_dxl1_error,
    decode_dxl2_error,
    decode_dxl_hardware_error,
    decode_feetech_status,
)
from .models import Capabilities, CommandMode, ModelSpec, Protocol, model_by_name, model_by_number
from .ports import Clock, DynamixelPort, FeetechPort, SerialFactory, SerialLike
from .startup import WATCHDOG_UNIT, converter_for, is_eeprom, plan_configuration
from .timing import TimeoutBudget
from .units import UnitConverter
from .wire import GroupReadResult, PingReply, StatusReply, make_wire

__all__ = ["ServoBus"]

_STATE_ITEMS = ("Present Position", "Present Velocity", "Present Current", "Present Load")
_HEALTH_ITEMS = ("Hardware Error Status", "Bus Watchdog", "Present Input Voltage",
                 "Present Temperature", "Moving")  # fmt: skip
_REGISTER_TRIES = 3
_T = TypeVar("_T")
_REBOOT_WAIT = 2.0  # [s] a servo gets to come back after a reboot (Feetech: ≈1.8 s)


class _Block:
    """A contiguous read block and where each item sits in it."""

    def __init__(self, model: ModelSpec, names: Sequence[str], max_span: int = 32) -> None:
        t = model.table
        regs = [t[n] for n in names if n in t]
        self.address = min(r.address for r in regs)
        self.length = max(r.address + r.size for r in regs) - self.address
        if self.length > max_span:
            raise ConfigurationError(f"{model.name}: state items span {self.length} bytes")
        self.items = {r.name: (r, r.address - self.address) for r in regs}
        self.order = t.order

    def get(self, data: bytes, name: str) -> int | None:
        entry = self.items.get(name)
        if entry is None:
            return None
        reg, off = entry
        return reg.decode(data[off : off + reg.size], self.order)


class ServoBus:
    """A servo bus (see :class:`~motiond.drivers.bus.Bus` for the contract).

    Args:
        config: The bus and its servos.
        serial: An already-open pyserial-compatible object (the simulator's port, or a
            ``serial.Serial``); if None the port is opened by path.
        serial_factory: ``(path, baud) -> serial object`` used when ``serial`` is None.
        clock: Monotonic clock [s] (``time.monotonic`` on hardware, the simulator's otherwise).
    """

    def __init__(
        self,
        config: BusConfig,
        *,
        serial: SerialLike | None = None,
        serial_factory: SerialFactory | None = None,
        clock: Clock = time.monotonic,
    ) -> None:
        self.config = config
        self._clock = clock
        budget = TimeoutBudget(config.baud, config.return_delay, config.latency_margin)
        cls = FeetechPort if config.protocol is Protocol.FEETECH else DynamixelPort
        self.port = cls(
            config.port, budget, serial=serial, serial_factory=serial_factory, clock=clock
        )
        if config.check_wire_timing is not None:
            self.port.check_wire_timing = config.check_wire_timing
        self._wire = make_wire(config.protocol, self.port, config.label)
        self._ids = tuple(s.servo_id for s in config.servos)
        self._index = {sid: i for i, sid in enumerate(self._ids)}
        n = len(self._ids)
        self._models: list[ModelSpec] = []
        for s in config.servos:
            m = model_by_name(s.model)
            if m.protocol is not config.protocol:
                raise ConfigurationError(
                    f"{m.name} speaks {m.protocol.value}, but the bus is {config.protocol.value}",
                    bus=config.label, servo_id=s.servo_id,
                )  # fmt: skip
            self._models.append(m)
        self._conv: list[UnitConverter] = [
            converter_for(s, m) for s, m in zip(config.servos, self._models, strict=True)
        ]
        self._stats = BusStats()
        self._state_block: _Block | None = None
        self._health_block: _Block | None = None
        self._health_indirect = False
        self._fast = False
        self._configured = False
        self._write_names: tuple[str, ...] = ("Goal Position",)
        self._write_address = 0
        self._write_length = 0
        self._profile_raw: list[dict[str, int]] = [{} for _ in range(n)]
        # per-servo state
        self._raw_pos = np.zeros(n, dtype=np.int64)
        self._position = np.full(n, np.nan)
        self._velocity = np.full(n, np.nan)
        self._current = np.full(n, np.nan)
        self._torque = np.full(n, np.nan)
        self._load = np.full(n, np.nan)
        self._stamp = np.full(n, -np.inf)
        self._error_byte = np.zeros(n, dtype=np.int64)
        self._faults = [Fault.NONE] * n
        self._hw_faults = [Fault.NONE] * n
        self._comm = [Fault.NONE] * n  # NO_REPLY / CORRUPT_REPLY of the latest state read
        self._fresh = np.zeros(n, dtype=np.bool_)
        self._temperature = np.full(n, np.nan)
        self._voltage = np.full(n, np.nan)
        self._hw = np.zeros(n, dtype=np.int64)
        self._health_stamp = np.full(n, -np.inf)
        self._active = [True] * n
        self._next_probe = [0.0] * n
        self._torque_on = [False] * n
        self._next_health = 0.0

    # -- identity ------------------------------------------------------------------------------
    @property
    def name(self) -> str:
        """Name for messages."""
        return self.config.label

    @property
    def ids(self) -> tuple[int, ...]:
        """Configured IDs, in array order."""
        return self._ids

    @property
    def stats(self) -> BusStats:
        """Counters."""
        return self._stats

    @property
    def fast_sync_read(self) -> bool:
        """Whether the state read currently uses Fast Sync Read."""
        return self._fast

    def model(self, servo_id: int) -> ModelSpec:
        """The model at an ID (refined by firmware after :meth:`configure`)."""
        return self._models[self._i(servo_id)]

    def capabilities(self, servo_id: int) -> Capabilities:
        """What the servo at an ID can do."""
        return self.model(servo_id).capabilities

    def converter(self, servo_id: int) -> UnitConverter:
        """Raw ↔ SI converter of a servo."""
        return self._conv[self._i(servo_id)]

    def _i(self, servo_id: int) -> int:
        try:
            return self._index[servo_id]
        except KeyError:
            raise ConfigurationError(
                f"servo ID {servo_id} is not on this bus (it has {list(self._ids)})", bus=self.name
            ) from None

    def _label(self, i: int) -> str:
        s = self.config.servos[i]
        return f"{s.model}{f' ({s.joint})' if s.joint else ''}"

    # -- port ----------------------------------------------------------------------------------
    def open(self) -> None:
        """Open the port at the configured baud. Raises ``PortLost``/``UnsupportedOperation``."""
        try:
            ok = self.port.openPort()
        except OSError as exc:
            raise PortLost(f"cannot open port: {exc}", bus=self.name) from exc
        if not ok:
            raise UnsupportedOperation(f"baud {self.config.baud} is not supported", bus=self.name)

    def close(self) -> None:
        """Torque off (best effort) and close the port. Never raises."""
        if self.port.is_open:
            with contextlib.suppress(DriverError):
                self.disable_torque()
            self.port.closePort()

    def reopen(self) -> bool:
        """Reopen a port that disappeared and came back, then configure again."""
        self.port.closePort()
        try:
            self.open()
            self.configure()
        except DriverError:
            return False
        return True

    # -- discovery -----------------------------------------------------------------------------
    def ping(self, servo_id: int) -> PingReply:
        """Ping one ID (Feetech/1.0: ping + read of the model number)."""
        return self._wire.ping(servo_id)

    def scan(self, ids: Sequence[int] = range(253)) -> list[PingReply]:
        """Ping each ID once; the ones that answered (corrupt answers are skipped)."""
        found = []
        for sid in ids:
            try:
                found.append(self._wire.ping(sid))
            except (BusTimeout, CorruptPacket):
                continue
        return found

    def _identify(self, i: int, reply: PingReply) -> ModelSpec:
        cfg = self.config.servos[i]
        expected = self._models[i]
        number = reply.model_number
        if self.config.protocol is Protocol.FEETECH and len(reply.model_bytes) == 2:
            number = int.from_bytes(reply.model_bytes, expected.table.order.value)
        found = model_by_number(number, self.config.protocol, reply.firmware)
        if number != expected.number:
            other = found
            if other is None and self.config.protocol is Protocol.FEETECH:
                for order in ("little", "big"):
                    other = other or model_by_number(
                        int.from_bytes(reply.model_bytes, "big" if order == "big" else "little"),
                        Protocol.FEETECH,
                    )
            shown = other.name if other is not None else f"model number {number}"
            raise ModelMismatch(
                f"expected {expected.name} (model number {expected.number}) for "
                f"{cfg.joint or 'this joint'}, found {shown}; fix the config or the servo's ID",
                bus=self.name, servo_id=cfg.servo_id, expected=expected.name, found=shown,
            )  # fmt: skip
        if cfg.min_firmware is not None and reply.firmware < cfg.min_firmware:
            raise ModelMismatch(
                f"{expected.name} firmware {reply.firmware} is older than the required "
                f"{cfg.min_firmware}; update it (Dynamixel Wizard / Feetech FD)",
                bus=self.name, servo_id=cfg.servo_id, expected=expected.name,
                found=f"{expected.name} fw {reply.firmware}",
            )  # fmt: skip
        return found or expected

    # -- registers -----------------------------------------------------------------------------
    def read_register(self, servo_id: int, name: str) -> int:
        """Read a named register (sign and byte order applied)."""
        m = self.model(servo_id)
        reg = m.table[name]
        r = self._retry(lambda: self._wire.read(servo_id, reg.address, reg.size))
        self._checked(r, f"read {name}")
        return reg.decode(r.data, m.table.order)

    def _retry(self, op: Callable[[], _T]) -> _T:
        """Register access outside the tick: retried on a lost or corrupt reply (the
        operations are idempotent), at most ``_REGISTER_TRIES`` times."""
        for attempt in range(_REGISTER_TRIES):
            try:
                return op()
            except (BusTimeout, CorruptPacket):
                if attempt == _REGISTER_TRIES - 1:
                    raise
        raise AssertionError("unreachable")

    def write_register(self, servo_id: int, name: str, value: int) -> None:
        """Write a named register and check the servo accepted it.

        Raises:
            ServoRejected: The servo refused (e.g. EEPROM with torque on: Access Error).
        """
        m = self.model(servo_id)
        reg = m.table[name]
        try:
            data = reg.encode(value, m.table.order)
        except ValueError as exc:
            raise ConfigurationError(str(exc), bus=self.name, servo_id=servo_id) from None
        err = self._retry(lambda: self._wire.write(servo_id, reg.address, data))
        self._check_error(servo_id, err, f"write {name} = {value}")

    def _checked(self, reply: StatusReply, what: str) -> StatusReply:
        self._check_error(reply.servo_id, reply.error, what)
        return reply

    def _check_error(self, servo_id: int, err: int, what: str) -> None:
        proto = self.config.protocol
        if proto is Protocol.DYNAMIXEL_2:
            code = err & 0x7F
            if code:
                names = {1: "result fail", 2: "instruction error", 3: "CRC error",
                         4: "data range error", 5: "data length error", 6: "data limit error",
                         7: "access error (EEPROM needs torque off, or read-only)"}  # fmt: skip
                raise ServoRejected(
                    f"{what}: servo answered {names.get(code, f'error {code}')}",
                    bus=self.name, servo_id=servo_id, code=code,
                )  # fmt: skip
        elif proto is Protocol.DYNAMIXEL_1:
            bad = err & 0x58  # instruction, checksum, range
            if bad:
                raise ServoRejected(
                    f"{what}: servo answered {', '.join(decode_dxl1_error(bad).names())}",
                    bus=self.name, servo_id=servo_id, code=bad,
                )  # fmt: skip
        if servo_id in self._index:
            self._note_error_byte(self._index[servo_id], err)

    # -- start-up ------------------------------------------------------------------------------
    def configure(self) -> StartupReport:
        """Ping and verify every servo, write its configuration, arm the Bus Watchdog.

        Torque stays off.  EEPROM items are written only if they differ from the wanted value;
        if a servo's torque is on and its EEPROM must change, this refuses (turning torque off
        would drop the joint) and says what to do.
        """
        problems: list[DriverError] = []
        replies: list[PingReply | None] = []
        for i, cfg in enumerate(self.config.servos):
            try:
                reply = self._wire.ping(cfg.servo_id)
                self._models[i] = self._identify(i, reply)
                replies.append(reply)
            except (BusTimeout, CorruptPacket) as exc:
                problems.append(
                    BusTimeout(
                        f"{self._label(i)} did not answer ping at {self.config.baud} bit/s "
                        f"({exc}); check power, cable, ID and baud (`motiond scan`)",
                        bus=self.name,
                        servo_id=cfg.servo_id,
                    )
                )
                replies.append(None)
            except ModelMismatch as exc:
                problems.append(exc)
                replies.append(None)
        if problems:
            first = problems[0]
            if len(problems) > 1:
                lines = "\n  ".join(str(p) for p in problems)
                raise type(first)(f"{len(problems)} servos failed start-up:\n  {lines}",
                                  bus=self.name, servo_id=first.servo_id)  # fmt: skip
            raise first
        self._conv = [
            converter_for(s, m) for s, m in zip(self.config.servos, self._models, strict=True)
        ]
        warnings: list[str] = []
        modes = {s.mode for s in self.config.servos}
        if len(modes) > 1:
            raise ConfigurationError(
                f"all servos on one bus must share a command mode for one Sync Write "
                f"(found {sorted(m.value for m in modes)}); split them over two buses",
                bus=self.name,
            )
        for i in range(len(self.config.servos)):
            self._apply_plan(i, warnings)
        self._setup_layouts()
        armed = self._arm_watchdogs()
        self._fast = self._fast_supported(replies)
        self._configured = True
        self._refresh_torque_flags()
        self._read_once()
        warnings.extend(self.adapter_warnings())
        ids = tuple(
            ServoIdentity(s.servo_id, m.name, r.model_number if r else 0, r.firmware if r else 0)
            for s, m, r in zip(self.config.servos, self._models, replies, strict=True)
        )
        return StartupReport(ids, self._fast, armed, tuple(warnings))

    def _apply_plan(self, i: int, warnings: list[str]) -> None:
        cfg, m = self.config.servos[i], self._models[i]
        sid = cfg.servo_id
        plan = plan_configuration(cfg, m, self.config)
        pending = [w for w in plan if self.read_register(sid, w.name) != w.value]
        eeprom = [w for w in pending if is_eeprom(m, w.name)]
        if eeprom and self.read_register(sid, "Torque Enable") != 0:
            items = ", ".join(f"{w.name} → {w.value}" for w in eeprom)
            raise ConfigurationError(
                f"{self._label(i)} has torque on but its EEPROM must change ({items}); "
                "support the joint, turn torque off (`motiond torque off`), and start again",
                bus=self.name, servo_id=sid,
            )  # fmt: skip
        unlock = m.protocol is Protocol.FEETECH and eeprom and "Lock" in m.table
        if unlock:
            self.write_register(sid, "Lock", 0)
        try:
            for w in pending:
                self.write_register(sid, w.name, w.value)
                got = self.read_register(sid, w.name)
                if got != w.value:
                    raise ServoRejected(
                        f"{w.why}: wrote {w.name} = {w.value} but it reads {got}",
                        bus=self.name, servo_id=sid,
                    )  # fmt: skip
        finally:
            if unlock:
                self.write_register(sid, "Lock", 1)
        for w in plan:
            if w.name in ("Profile Velocity", "Profile Acceleration", "Goal Velocity"):
                self._profile_raw[i][w.name] = w.value

    def _setup_layouts(self) -> None:
        m0 = self._models[0]
        for m in self._models[1:]:
            for n in (*_STATE_ITEMS, "Goal Position"):
                a, b = m.table.get(n), m0.table.get(n)
                if (a is None) != (b is None) or (a and b and a.address != b.address):
                    raise ConfigurationError(
                        f"{m.name} and {m0.name} place {n!r} differently; one Sync Read cannot "
                        "serve both: put them on separate buses", bus=self.name,
                    )  # fmt: skip
        names = list(_STATE_ITEMS)
        if self.config.protocol is not Protocol.DYNAMIXEL_2:
            names += ["Present Input Voltage", "Present Temperature", "Hardware Error Status"]
        self._state_block = _Block(m0, names)
        self._health_block = None
        self._health_indirect = False
        if self.config.protocol is Protocol.DYNAMIXEL_2:
            if all(m.capabilities.indirect_addressing for m in self._models):
                self._setup_indirect_health()
            else:
                self._health_block = _Block(m0, ["Present Input Voltage", "Present Temperature"])
        mode = self.config.servos[0].mode
        t = m0.table
        if mode is CommandMode.CURRENT_BASED_POSITION:
            names_w: tuple[str, ...] = ("Goal Current", "Goal Velocity", "Profile Acceleration",
                                        "Profile Velocity", "Goal Position")  # fmt: skip
        elif mode is CommandMode.CURRENT:
            names_w = ("Goal Current",)
        elif mode in (CommandMode.POSITION, CommandMode.EXTENDED_POSITION):
            names_w = ("Goal Position",)
        else:
            names_w = ()
        self._write_names = names_w
        if names_w:
            self._write_address, self._write_length = t.span(names_w[0], names_w[-1])

    def _setup_indirect_health(self) -> None:
        """Map Hardware Error Status, Bus Watchdog, voltage, temperature and Moving into the
        Indirect Data block so the health read is one small Sync Read."""
        addrs: list[int] = []
        layout: list[tuple[str, int, int]] = []
        m0 = self._models[0]
        for n in _HEALTH_ITEMS:
            reg = m0.table.get(n)
            if reg is None:
                continue
            layout.append((n, len(addrs), reg.size))
            addrs.extend(range(reg.address, reg.address + reg.size))
        for i, cfg in enumerate(self.config.servos):
            t = self._models[i].table
            base = t["Indirect Address 1"].address
            for k, a in enumerate(addrs):
                cur = self._wire.read(cfg.servo_id, base + 2 * k, 2)
                if cur.data != a.to_bytes(2, "little"):
                    err = self._wire.write(cfg.servo_id, base + 2 * k, a.to_bytes(2, "little"))
                    self._check_error(cfg.servo_id, err, f"Indirect Address {k + 1} = {a}")
        from .control_table import ControlTable, Register

        data0 = m0.table["Indirect Data 1"].address
        src = {r.name: r for r in m0.table.registers()}
        regs = [Register(n, data0 + off, size, src[n].encoding) for n, off, size in layout]
        self._health_block = _Block(ModelSpec(
            name=m0.name, number=m0.number, protocol=m0.protocol,
            table=ControlTable(m0.name, regs, m0.table.order), ticks_per_rev=m0.ticks_per_rev,
            zero_ticks=m0.zero_ticks, position_min_ticks=m0.position_min_ticks,
            position_max_ticks=m0.position_max_ticks, velocity_unit=m0.velocity_unit,
            current_unit=m0.current_unit, load_unit=m0.load_unit, voltage_unit=m0.voltage_unit,
            torque_constant=m0.torque_constant, default_shutdown=m0.default_shutdown,
            capabilities=m0.capabilities,
        ), [n for n, _, _ in layout])  # fmt: skip
        self._health_indirect = True

    def _arm_watchdogs(self) -> bool:
        period = self.config.watchdog_period
        caps = [m.capabilities.bus_watchdog for m in self._models]
        if period is None or not all(caps):
            return False
        raw = max(1, min(127, round(period / WATCHDOG_UNIT)))
        for sid in self._ids:
            self.write_register(sid, "Bus Watchdog", 0)  # clears a previous trip
            self.write_register(sid, "Bus Watchdog", raw)
        return True

    def _fast_supported(self, replies: Sequence[PingReply | None]) -> bool:
        if not self.config.fast_sync_read or self.config.protocol is not Protocol.DYNAMIXEL_2:
            return False
        return all(
            r is not None and m.capabilities.fast_sync_read(r.firmware)
            for m, r in zip(self._models, replies, strict=True)
        )

    def _refresh_torque_flags(self) -> None:
        for i, sid in enumerate(self._ids):
            try:
                self._torque_on[i] = self.read_register(sid, "Torque Enable") != 0
            except (BusTimeout, CorruptPacket):
                self._torque_on[i] = False

    # -- the tick ------------------------------------------------------------------------------
    def _note_error_byte(self, i: int, err: int) -> None:
        self._error_byte[i] = err
        proto = self.config.protocol
        if proto is Protocol.DYNAMIXEL_2:
            f = decode_dxl2_error(err)
        elif proto is Protocol.DYNAMIXEL_1:
            f = decode_dxl1_error(err)
        else:
            f = decode_feetech_status(err)
        self._faults[i] = f

    def _read_once(self) -> None:
        now = self._clock()
        self._read_state_group(now)
        self._read_health(self._clock())

    def read_state(self) -> BusState:
        """One group read of the state; the health read too when it is due."""
        if not self._configured:
            raise ConfigurationError("call configure() before read_state()", bus=self.name)
        self._stats.ticks += 1
        now = self._clock()
        self._probe_silent(now)
        self._read_state_group(now)
        t = self._clock()
        if t >= self._next_health:
            self._read_health(t)
        return self._snapshot(self._clock())

    def _read_state_group(self, now: float) -> None:
        block = self._state_block
        assert block is not None
        group = [sid for i, sid in enumerate(self._ids) if self._active[i]]
        self._fresh[:] = False
        if not group:
            return
        self._stats.state_reads += 1
        # A reading is stamped with the time of its request (when the servo sampled it,
        # within the request's wire time), not with the end of the transaction.
        t_request = self._clock()
        res = self._group_read(block, group, fast=self._fast)
        stamps = dict.fromkeys(res.replies, t_request)
        if self._fast and res.missing:
            # Fast Sync Read loses every servo after a silent one: ask the rest the slow way,
            # which also tells which one is silent.
            self._stats.fast_fallbacks += 1
            t_retry = self._clock()
            rest = self._group_read(block, res.missing, fast=False)
            res.replies.update(rest.replies)
            stamps.update(dict.fromkeys(rest.replies, t_retry))
            res.missing, res.silent = rest.missing, rest.silent
            res.corrupt += rest.corrupt
        t = self._clock()
        for sid, reply in res.replies.items():
            self._take_state(self._index[sid], reply, block, stamps[sid])
        for k, sid in enumerate(res.missing):
            i = self._index[sid]
            self._comm[i] = Fault.NO_REPLY if res.silent else Fault.CORRUPT_REPLY
            if res.silent and k == 0:
                # Servos answer a Sync Read in turn, so the ones after a silent servo may only
                # be waiting for it: take out the first one; the rest stay in the group.
                self._active[i] = False  # probed every probe_period until it answers
                self._next_probe[i] = t + self.config.probe_period

    def _group_read(self, block: _Block, ids: list[int], *, fast: bool) -> GroupReadResult:
        res = self._wire.sync_read(block.address, block.length, ids, fast=fast)
        self._stats.corrupt += res.corrupt
        self._stats.stray += res.stray
        if res.missing:
            self._stats.timeouts += 1
        return res

    def _take_state(self, i: int, reply: StatusReply, block: _Block, t: float) -> None:
        conv = self._conv[i]
        data = reply.data
        self._note_error_byte(i, reply.error)
        pos = block.get(data, "Present Position")
        vel = block.get(data, "Present Velocity")
        cur = block.get(data, "Present Current")
        load = block.get(data, "Present Load")
        if pos is None or vel is None:
            return
        self._raw_pos[i] = pos
        self._position[i] = conv.position(pos)
        self._velocity[i] = conv.velocity(vel)
        if cur is not None and conv.current_unit is not None:
            self._current[i] = conv.current(cur)
            self._torque[i] = conv.torque(cur)
        if load is not None:
            self._load[i] = conv.load(load)
        self._stamp[i] = t
        volt = block.get(data, "Present Input Voltage")
        if volt is not None:  # Feetech / 1.0: health rides in the state block
            self._voltage[i] = conv.voltage(volt)
            temp = block.get(data, "Present Temperature")
            self._temperature[i] = float(temp) if temp is not None else math.nan
            hw = block.get(data, "Hardware Error Status")
            self._hw[i] = hw if hw is not None else reply.error
            self._health_stamp[i] = t
        self._fresh[i] = True
        self._comm[i] = Fault.NONE
        if self._faults[i] & Fault.HARDWARE_ALERT:
            self._resolve_alert(i)

    def _resolve_alert(self, i: int) -> None:
        """Dynamixel 2.0 alert bit: read Hardware Error Status now, so the fault is exact
        within this tick."""
        sid = self._ids[i]
        try:
            bits = self.read_register(sid, "Hardware Error Status")
        except (BusTimeout, CorruptPacket, ServoRejected):
            return
        self._hw[i] = bits
        self._hw_faults[i] = decode_dxl_hardware_error(bits) | Fault.HARDWARE_ALERT

    def _read_health(self, now: float) -> None:
        self._next_health = now + self.config.health_period
        block = self._health_block
        if block is None:
            return
        group = [sid for i, sid in enumerate(self._ids) if self._active[i]]
        if not group:
            return
        self._stats.health_reads += 1
        res = self._group_read(block, group, fast=self._fast)
        if self._fast and res.missing:
            rest = self._group_read(block, res.missing, fast=False)
            res.replies.update(rest.replies)
        t = self._clock()
        for sid, reply in res.replies.items():
            i = self._index[sid]
            conv = self._conv[i]
            self._note_error_byte(i, reply.error)
            volt = block.get(reply.data, "Present Input Voltage")
            temp = block.get(reply.data, "Present Temperature")
            hw = block.get(reply.data, "Hardware Error Status")
            wd = block.get(reply.data, "Bus Watchdog")
            self._voltage[i] = conv.voltage(volt) if volt is not None else math.nan
            self._temperature[i] = float(temp) if temp is not None else math.nan
            if hw is not None:
                self._hw[i] = hw
                self._hw_faults[i] = decode_dxl_hardware_error(hw)
                if hw or reply.error & 0x80:
                    self._hw_faults[i] |= Fault.HARDWARE_ALERT
            if wd is not None and wd == 0xFF:
                self._hw_faults[i] |= Fault.WATCHDOG_TRIPPED
            self._health_stamp[i] = t

    def _probe_silent(self, now: float) -> None:
        for i, sid in enumerate(self._ids):
            if self._active[i] or now < self._next_probe[i]:
                continue
            self._stats.probes += 1
            try:
                reply = self._wire.ping(sid)
                self._identify(i, reply)
            except (BusTimeout, CorruptPacket, ModelMismatch):
                self._next_probe[i] = self._clock() + self.config.probe_period
                continue
            self._active[i] = True
            self._note_error_byte(i, reply.error)
            if self._torque_on[i]:
                # It answered again; if it lost power its torque is off: recover() re-arms it.
                try:
                    if self.read_register(sid, "Torque Enable") == 0:
                        self._torque_on[i] = False
                        self._hw_faults[i] |= Fault.TORQUE_LOST
                except (BusTimeout, CorruptPacket):
                    self._active[i] = False

    def _snapshot(self, now: float) -> BusState:
        faults = []
        for i in range(len(self._ids)):
            f = self._faults[i] | self._hw_faults[i] | self._comm[i]
            if not self._active[i]:
                f |= Fault.NO_REPLY
            faults.append(f)
        fresh = self._fresh.copy()
        return BusState(
            ids=self._ids,
            time=now,
            position=self._position.copy(),
            velocity=self._velocity.copy(),
            current=self._current.copy(),
            torque=self._torque.copy(),
            load=self._load.copy(),
            stamp=self._stamp.copy(),
            age=now - self._stamp,
            fresh=fresh,
            error_byte=self._error_byte.copy(),
            faults=tuple(faults),
            temperature=self._temperature.copy(),
            voltage=self._voltage.copy(),
            hardware_error=self._hw.copy(),
            health_stamp=self._health_stamp.copy(),
        )

    # -- commands ------------------------------------------------------------------------------
    def write_commands(self, position: npt.ArrayLike, current: npt.ArrayLike | None = None) -> None:
        """One Sync Write of goal positions [rad] (and currents [A] in current-based modes).

        Raises:
            ValueError: Wrong length or a non-finite goal (naming the joint); nothing is sent.
            UnsupportedOperation: Currents for servos whose mode takes none.
        """
        q = np.asarray(position, dtype=np.float64)
        n = len(self._ids)
        if q.shape != (n,):
            raise ValueError(f"bus {self.name}: position must have {n} entries (got {q.shape})")
        cur = None if current is None else np.asarray(current, dtype=np.float64)
        if cur is not None and cur.shape != (n,):
            raise ValueError(f"bus {self.name}: current must have {n} entries (got {cur.shape})")
        if not self._write_names:
            raise UnsupportedOperation(
                f"{self.config.servos[0].mode.value} mode takes no position/current goal",
                bus=self.name,
            )
        takes_current = "Goal Current" in self._write_names
        if cur is not None and not takes_current and not np.all(np.isnan(cur)):
            raise UnsupportedOperation(
                f"{self.config.servos[0].mode.value} mode takes no goal current; apply "
                "torque feed-forward as a position offset τ/K instead",
                bus=self.name,
            )
        data: dict[int, bytes] = {}
        for i, sid in enumerate(self._ids):
            cfg, m, conv = self.config.servos[i], self._models[i], self._conv[i]
            if not math.isfinite(q[i]) and "Goal Position" in self._write_names:
                raise ValueError(
                    f"bus {self.name}, servo ID {sid} ({cfg.joint or m.name}): goal position "
                    f"must be finite (got {q[i]})"
                )
            lo = cfg.min_position if cfg.min_position is not None else -math.inf
            hi = cfg.max_position if cfg.max_position is not None else math.inf
            values = {
                "Goal Position": conv.position_ticks(float(min(max(q[i], lo), hi)))
                if math.isfinite(q[i]) else 0,
                "Goal Velocity": self._profile_raw[i].get("Goal Velocity", 0),
                "Profile Acceleration": self._profile_raw[i].get("Profile Acceleration", 0),
                "Profile Velocity": self._profile_raw[i].get("Profile Velocity", 0),
            }  # fmt: skip
            if takes_current:
                c = cur[i] if cur is not None else math.nan
                if not math.isfinite(c):
                    limit = self._current_limit_raw(i)
                    values["Goal Current"] = limit
                else:
                    values["Goal Current"] = conv.current_raw(float(c))
            chunk = bytearray(self._write_length)
            for name in self._write_names:
                reg = m.table[name]
                off = reg.address - self._write_address
                try:
                    chunk[off : off + reg.size] = reg.encode(values[name], m.table.order)
                except ValueError as exc:
                    raise ValueError(f"bus {self.name}, servo ID {sid}: {exc}") from None
            data[sid] = bytes(chunk)
        self._wire.sync_write(self._write_address, self._write_length, data)
        self._stats.writes += 1

    def _current_limit_raw(self, i: int) -> int:
        cfg, m = self.config.servos[i], self._models[i]
        if cfg.current_limit is not None and m.current_unit:
            return round(cfg.current_limit / m.current_unit)
        reg = m.table.get("Current Limit")
        return 0 if reg is None else self.read_register(self._ids[i], "Current Limit")

    # -- torque --------------------------------------------------------------------------------
    def enable_torque(self, ids: Sequence[int] | None = None) -> None:
        """Goal := present position (raw, read now), then Torque Enable = 1: nothing moves."""
        for sid in self._ids if ids is None else ids:
            i = self._i(sid)
            m = self._models[i]
            present = self.read_register(sid, "Present Position")
            if "Goal Position" in m.table:
                goal = present
                if not self._conv[i].calibration.multi_turn and m.protocol is not Protocol.FEETECH:
                    goal = min(max(present, m.position_min_ticks), m.position_max_ticks)
                self.write_register(sid, "Goal Position", goal)
            self.write_register(sid, "Torque Enable", 1)
            self._torque_on[i] = True
            self._hw_faults[i] &= ~Fault.TORQUE_LOST

    def disable_torque(self, ids: Sequence[int] | None = None) -> None:
        """Torque Enable = 0 for each servo that answers; raises the first failure after
        trying them all."""
        first: DriverError | None = None
        for sid in self._ids if ids is None else ids:
            i = self._i(sid)
            try:
                self.write_register(sid, "Torque Enable", 0)
                self._torque_on[i] = False
            except DriverError as exc:
                first = first or exc
        if first is not None:
            raise first

    # -- recovery ------------------------------------------------------------------------------
    def reboot(self, servo_id: int) -> None:
        """Reboot one servo (Dynamixel 0x08; Feetech restart 0x08, no status packet)."""
        self._i(servo_id)
        if self.config.protocol is Protocol.FEETECH:
            self._feetech_restart(servo_id)
        else:
            self._wire.reboot(servo_id)

    def _feetech_restart(self, servo_id: int) -> None:
        tx = [0xFF, 0xFF, servo_id, 2, 0x08, 0]
        tx[5] = ~(servo_id + 2 + 0x08) & 0xFF
        self.port.is_using = False
        self.port.discard_input()
        if self.port.writePort(tx) != len(tx):
            raise PortLost("could not send restart", bus=self.name)
        self.port.is_using = False

    def recover(self, servo_id: int) -> bool:
        """Reboot a servo in hardware-error shutdown (or that lost torque / tripped its
        watchdog), re-apply its RAM settings and re-arm it at its present position."""
        i = self._i(servo_id)
        self._stats.recoveries += 1
        for _ in range(max(1, self.config.reboot_attempts)):
            try:
                self.reboot(servo_id)
            except (BusTimeout, CorruptPacket):
                continue
            if not self._wait_alive(servo_id, _REBOOT_WAIT):
                continue
            try:
                self._hw_faults[i] = Fault.NONE
                self._apply_plan(i, [])
                if (
                    self.config.watchdog_period is not None
                    and self._models[i].capabilities.bus_watchdog
                ):
                    raw = max(1, min(127, round(self.config.watchdog_period / WATCHDOG_UNIT)))
                    self.write_register(servo_id, "Bus Watchdog", 0)
                    self.write_register(servo_id, "Bus Watchdog", raw)
                if "Hardware Error Status" in self._models[i].table:
                    hw = self.read_register(servo_id, "Hardware Error Status")
                    if hw and self.config.protocol is Protocol.DYNAMIXEL_2:
                        self._hw[i] = hw
                        self._hw_faults[i] = decode_dxl_hardware_error(hw) | Fault.HARDWARE_ALERT
                        continue
                self.enable_torque([servo_id])
            except (BusTimeout, CorruptPacket, ServoRejected):
                continue
            self._active[i] = True
            self._faults[i] = Fault.NONE
            self._comm[i] = Fault.NONE
            self._hw[i] = 0
            return True
        return False

    def _wait_alive(self, servo_id: int, budget: float) -> bool:
        deadline = self._clock() + budget
        while self._clock() < deadline:
            try:
                self._wire.ping(servo_id)
                return True
            except (BusTimeout, CorruptPacket):
                continue
        return False

    # -- adapter -------------------------------------------------------------------------------
    def adapter_warnings(self) -> list[str]:
        """Warnings about the USB adapter (FTDI latency timer), each with the fix."""
        from .adapter import latency_warning

        w = latency_warning(self.config.port, self.config.sysfs_root)
        return [w] if w else []
