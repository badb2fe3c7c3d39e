"""The tick: one group read of the state (Fast Sync Read with fallback), the slower health read,
probing of silent servos, the snapshot in SI units, and one group write of the commands.

A servo that stops answering is taken out of the group read after its first silent tick (so it
costs at most one read budget) and pinged every ``probe_period`` until it answers again; the
others' data is never lost with it.  "Silent" means individually silent: other servos of the
group answered in the same read.  When none did — a whole-tick timeout, what a host stall
looks like — nobody is taken out (every servo is stale for that tick only).  When the whole
group stays silent for :attr:`Tick.GROUP_SILENT_TICKS` reads in a row, each servo is asked on
its own (one READ of the state block each, within the tick budget): those that answer give
this tick's data and stay in, those that do not are taken out (a dead servo whose followers
wait for it, or a bus that lost power).  A healthy servo is never taken out for a silence it
shares with the whole group.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from .bus import BusState
from .bus_core import BusContext, ReadBlock, Registers
from .control_table import ByteOrder, Register, encode_raw
from .errors import (
    BusTimeout,
    ConfigurationError,
    CorruptPacket,
    ModelMismatch,
    ServoRejected,
    UnsupportedOperation,
)
from .faults import (
    Fault,
    decode_dxl_hardware_error,
)
from .names import (
    BUS_WATCHDOG,
    CURRENT_LIMIT,
    GOAL_CURRENT,
    GOAL_POSITION,
    HARDWARE_ERROR_STATUS,
    INDIRECT_ADDRESS_1,
    PRESENT_CURRENT,
    PRESENT_INPUT_VOLTAGE,
    PRESENT_LOAD,
    PRESENT_POSITION,
    PRESENT_TEMPERATURE,
    PRESENT_VELOCITY,
    TORQUE_ENABLE,
)
from .wire import GroupReadResult

if TYPE_CHECKING:
    from .bus_bring_up import Settings

__all__ = ["Tick"]

_NO_REPLY = Fault.NO_REPLY.value
_HARDWARE_ALERT = Fault.HARDWARE_ALERT.value
_FAULT_OF: dict[int, Fault] = {}
"""Fault flag sets by value, as they are met: combining ``IntFlag``s costs a microsecond each
(Python-level ``__or__``), an ``int`` lookup a tenth of that."""


def _fault_of(value: int) -> Fault:
    f = _FAULT_OF[value] = Fault(value)
    return f


class Tick:
    """The tick part of :class:`~.servo_bus.ServoBus`: the state read (and the health read,
    the probes of silent servos, the restores of rebooted ones spread over the reads) into the
    caller's buffers, and the Sync Write of the goals.

    Reads ``ctx.config``, ``models``, ``conv`` and its factors, ``state_block``,
    ``health_block``, ``health_indirect``, ``indirect_addresses``, ``fast``, ``configured``,
    ``write_names``/``write_address``/``write_length``, ``profile_raw``, ``torque_on``;
    writes ``ctx.latest`` (every reading), ``faults``/``hw_faults``/``comm``, ``active``,
    ``torque_on`` and ``rebooted``/``restoring`` (a servo found reset after a silence; a
    restore done), ``starting`` (cleared at the loop's first tick) and ``stats``.  Its own:
    the probe times, the health schedule, the count of group-silent reads.

    Args:
        ctx: The bus's state.
        registers: Register access (the alert's Hardware Error Status, the probes' pings).
        settings: The servos' settings, for the restores after a reboot.
    """

    GROUP_SILENT_TICKS = 3
    """Consecutive state reads in which no servo of the group answered before the first
    missing one is taken out of the group (one such read is a host stall, not a servo)."""

    def __init__(self, ctx: BusContext, registers: Registers, settings: Settings) -> None:
        self.ctx = ctx
        self.registers = registers
        self.settings = settings
        n = len(ctx.ids)
        self._group_silent = 0  # consecutive state reads in which no servo answered
        self._next_health = 0.0  # [s] when the health read is next due
        self._next_probe = [0.0] * n  # [s] when each silent servo is next pinged
        self._miss_mask = np.zeros(n, dtype=np.bool_)
        self._miss_count = np.zeros(n, dtype=np.int64)
        latest = ctx.latest  # its arrays are never reallocated: held here for the tick
        self._position = latest.position
        self._velocity = latest.velocity
        self._current = latest.current
        self._torque = latest.torque
        self._load = latest.load
        self._stamp = latest.stamp
        self._temperature = latest.temperature
        self._voltage = latest.voltage
        self._hw = latest.hardware_error
        self._health_stamp = latest.health_stamp
        self._fresh = latest.fresh
        self._missed = latest.missed_reads
        # preallocated for the tick (a healthy tick allocates no container of its own)
        self._slots = tuple(range(n))  # array indices: a loop over them allocates nothing
        self._group_mask = [False] * n  # ctx.active as of the group list below
        self._group: list[int] = []  # the state read's servos (rebuilt when ctx.active changes)
        self._state_reply = GroupReadResult(ctx.ids)  # the state read's answers, refilled
        self._rest_reply = GroupReadResult(ctx.ids)  # the Fast Sync Read fallback's
        self._health_reply = GroupReadResult(ctx.ids)  # the health read's
        self._late = [False] * n  # answered after the group read (own time in _when)
        self._when = [0.0] * n  # [s] the request time of such an answer
        self._param: list[int] = []  # the Sync Write's parameters: ID, data bytes, … per servo
        self._param_names: tuple[str, ...] | None = None  # ctx.write_names the layout is for
        self._param_at = (0, 0)  # ctx.write_address, write_length it is for
        self._write_layout: list[tuple[tuple[str, Register, int, bool], ...]] = []
        # each servo's Current Limit register [raw], read once (EEPROM: it cannot change while
        # the servo's torque is on) for a goal current not given; forgotten with the layout
        self._current_limit: list[int | None] = [None] * n
        self._limits: list[tuple[float, float]] = [
            (
                -math.inf if s.min_position is None else s.min_position,
                math.inf if s.max_position is None else s.max_position,
            )
            for s in ctx.config.servos
        ]  # [rad] each servo's goal clamp

    def read_once(self) -> None:
        """One state read and one health read (start-up's first reading)."""
        now = self.ctx.clock()
        self._read_state_group(now)
        self._read_health(self.ctx.clock())

    def read_state(self, out: BusState | None = None, *, health: bool | None = None) -> BusState:
        """One group read of the state into ``out`` (new buffers when None), in joint units;
        the health read too when it is due (``health`` None), now (True) or not (False)."""
        if not self.ctx.configured:
            raise ConfigurationError("call configure() before read_state()", bus=self.ctx.name)
        self.ctx.stats.ticks += 1
        if self.ctx.stats.writes:
            # A read after a write is the control loop's tick: bring-up is over, and one-off
            # transactions get their tries, no more (a tick cannot wait STARTUP_PATIENCE).
            self.ctx.starting = False
        now = self.ctx.clock()
        if False in self.ctx.active:
            self._probe_silent(now)
        self._read_state_group(now)
        np.logical_not(self._fresh, self._miss_mask)
        np.copyto(self._miss_count, self._miss_mask, casting="unsafe")  # (no cast buffer)
        np.add(self._missed, self._miss_count, self._missed)
        if self.ctx.rebooted:
            self._advance_restores()
        t = self.ctx.clock()
        if health or (health is None and t >= self._next_health):
            self._read_health(t)
        if out is None:
            out = BusState(self.ctx.ids)
        self._fill(out, self.ctx.clock())
        return out

    def _advance_restores(self) -> None:
        """A reboot resets a servo's RAM (gains, profiles, the health read's Indirect Address
        map, the Bus Watchdog): put them back once it answers, before it is re-armed — spread
        over the reads, ``config.restore_budget`` of each (at least one transaction), so the
        other servos' readings stay as fresh as every tick's.  A restore that fails (the servo
        went silent, refused a setting) starts again from the top at its next answer.  Until it
        is done the servo's health is not read, nor stamped: the loop re-arms a rebooted servo
        only on a health reading taken after its reboot."""
        start = self.ctx.clock()
        budget = self.ctx.config.restore_budget
        for i in sorted(self.ctx.rebooted):
            if not self._fresh[i]:
                continue  # still booting, or silent: its restore waits for its answer
            steps = self.ctx.restoring.get(i)
            if steps is None:
                steps = self.ctx.restoring[i] = self.settings.restore_steps(i)
            try:
                while True:
                    next(steps)
                    if self.ctx.clock() - start >= budget:
                        return
            except StopIteration:
                del self.ctx.restoring[i]
                self.ctx.rebooted.discard(i)
            except (BusTimeout, CorruptPacket, ServoRejected, ConfigurationError):
                del self.ctx.restoring[i]
            if self.ctx.clock() - start >= budget:
                return

    def _state_group(self) -> list[int]:
        """The servos of the state read: the active ones, in bus order (the list is kept and
        rebuilt only when one leaves or rejoins)."""
        if self.ctx.active != self._group_mask:
            self._rebuild_group()
        return self._group

    def _rebuild_group(self) -> None:
        # apart from _state_group: a comprehension makes its caller allocate a cell per call
        active = self.ctx.active
        self._group_mask[:] = active
        self._group = [sid for i, sid in enumerate(self.ctx.ids) if active[i]]

    def _read_state_group(self, now: float) -> None:
        ctx = self.ctx
        block = ctx.state_block
        assert block is not None
        group = self._state_group()
        self._fresh.fill(False)
        if not group:
            return
        ctx.stats.state_reads += 1
        # A reading is stamped with the time of its request (when the servo sampled it,
        # within the request's wire time), not with the end of the transaction.
        t_request = ctx.clock()
        res = self._group_read(block, group, fast=ctx.fast, out=self._state_reply)
        if ctx.fast and res.missing:
            # Fast Sync Read loses every servo after a silent one: ask the rest the slow way,
            # which also tells which one is silent.
            ctx.stats.fast_fallbacks += 1
            t_retry = ctx.clock()
            rest = self._group_read(block, list(res.missing), fast=False, out=self._rest_reply)
            for sid in rest.answered():
                res.take(sid, rest.error(sid), rest.packet(sid), rest.start(sid))
                self._answered_late(sid, t_retry)
            res.missing[:] = rest.missing
            res.silent = rest.silent
            res.corrupt += rest.corrupt
        if res.missing and not res.silent and ctx.config.tick_budget is not None:
            self._retry_corrupt(block, res, t_request + ctx.config.tick_budget)
        whole_group = res.silent and bool(res.missing) and not res.count
        self._group_silent = self._group_silent + 1 if whole_group else 0
        silent_alone: Sequence[int] = ()
        if whole_group and self._group_silent >= self.GROUP_SILENT_TICKS:
            # Nobody answered for several reads: more than a host stall.  Ask each servo on
            # its own which of them is silent (the others may only be waiting for it).
            silent_alone = self._ask_each(block, res, t_request)
            self._group_silent = 0
        elif res.missing and res.silent and not whole_group:
            # Servos answer a Sync Read in turn, so the ones after a silent servo may only
            # be waiting for it: take out the first one; the rest stay in the group.
            silent_alone = res.missing[:1]
        # Only a servo that is silent on its own is taken out: when nobody answered, the host
        # (or the adapter) stalled.
        t = ctx.clock()
        index, late, when = ctx.index, self._late, self._when
        for sid in group:
            if res.has(sid):
                i = index[sid]
                self._take_state(i, res.error(sid), res.packet(sid), res.start(sid), block,
                                 when[i] if late[i] else t_request)  # fmt: skip
                late[i] = False
        for sid in res.missing:
            i = index[sid]
            ctx.comm[i] = Fault.NO_REPLY if res.silent else Fault.CORRUPT_REPLY
            late[i] = False
            if sid in silent_alone:
                ctx.active[i] = False  # probed every probe_period until it answers
                self._next_probe[i] = t + ctx.config.probe_period

    def _answered_late(self, servo_id: int, t: float) -> None:
        """``servo_id``'s answer came from a request after the group read's, at ``t`` [s]."""
        i = self.ctx.index[servo_id]
        self._late[i] = True
        self._when[i] = t

    def _ask_each(self, block: ReadBlock, res: GroupReadResult, t_request: float) -> list[int]:
        """One READ of the state block to each servo of ``res.missing``, in order, while the
        tick budget (when set) still fits one more — its wait for the late reply of the READ
        before it that failed included; the replies go into ``res``.  Returns the servos that
        did not answer their own READ (a corrupt answer is not silence)."""
        budget = self.ctx.config.tick_budget
        deadline = math.inf if budget is None else t_request + budget
        cost = self.ctx.port.budget.reply_timeout(14, block.length + 11)
        silent: list[int] = []
        for k, sid in enumerate(list(res.missing)):
            now = self.ctx.clock()
            if k and now + self.ctx.wire.settle_wait() + cost > deadline:
                break  # the rest are asked after the next GROUP_SILENT_TICKS silent reads
            try:
                reply = self.ctx.wire.read(sid, block.address, block.length)  # drops late bytes
            except BusTimeout:
                silent.append(sid)
                continue
            except CorruptPacket:
                continue
            self.ctx.stats.retries += 1
            res.take_reply(reply)
            self._answered_late(sid, now)
            res.missing.remove(sid)
        return silent

    def _retry_corrupt(self, block: ReadBlock, res: GroupReadResult, deadline: float) -> None:
        """Ask again, one READ each, the servos whose answer was corrupt — only while the
        retry's own budget still fits before ``deadline`` (the tick budget)."""
        budget = self.ctx.port.budget
        cost = budget.reply_timeout(14, block.length + 11)
        for sid in list(res.missing):
            now = self.ctx.clock()
            if now + cost > deadline:
                break
            try:
                reply = self.ctx.wire.read(sid, block.address, block.length, drain=False)
            except (BusTimeout, CorruptPacket):
                continue
            self.ctx.stats.retries += 1
            res.take_reply(reply)
            self._answered_late(sid, now)
            res.missing.remove(sid)

    def _group_read(
        self, block: ReadBlock, ids: list[int], *, fast: bool, out: GroupReadResult
    ) -> GroupReadResult:
        res = self.ctx.wire.sync_read(block.address, block.length, ids, fast=fast, out=out)
        stats = self.ctx.stats
        if res.corrupt:
            stats.corrupt += res.corrupt
        if res.stray:
            stats.stray += res.stray
        if res.missing:
            stats.timeouts += 1
        return res

    def _take_state(
        self, i: int, error: int, packet: Sequence[int], start: int, block: ReadBlock, t: float
    ) -> None:
        """Servo ``i``'s answer to the state read (its status error byte, its parameters at
        ``packet[start:]``, requested at ``t`` [s]) decoded and converted into the latest
        readings."""
        ctx = self.ctx
        self.registers.note_error_byte(i, error)
        pos = block.value(packet, start, PRESENT_POSITION)
        vel = block.value(packet, start, PRESENT_VELOCITY)
        cur = block.value(packet, start, PRESENT_CURRENT)
        load = block.value(packet, start, PRESENT_LOAD)
        if pos is None or vel is None:
            return
        zero, rev, single_turn, q_at_zero, q_per_tick = ctx.position_factors[i]
        d = pos - zero
        if single_turn:  # folded into (−rev/2, rev/2] around the centre (units.py)
            d -= rev * math.ceil(d / rev - 0.5)
        self._position[i] = q_at_zero + q_per_tick * d
        self._velocity[i] = vel * ctx.v_per_raw[i]
        a_per_raw = ctx.a_per_raw[i]
        if cur is not None and a_per_raw is not None:
            if load and ctx.family.effort_sign_from_load:
                # STS: Present Current's magnitude, Present Load's direction (the drive duty's);
                # at zero load the current keeps its own sign, + when the servo gives none
                cur = -abs(cur) if load < 0 else abs(cur)
            self._current[i] = cur * a_per_raw
            self._torque[i] = cur * ctx.tau_per_raw[i]
        if load is not None:
            self._load[i] = load * ctx.load_per_raw[i]
        self._stamp[i] = t
        volt = block.value(packet, start, PRESENT_INPUT_VOLTAGE)
        if volt is not None:  # Feetech / 1.0: health rides in the state block
            self._voltage[i] = volt * ctx.volt_per_raw[i]
            temp = block.value(packet, start, PRESENT_TEMPERATURE)
            self._temperature[i] = float(temp) if temp is not None else math.nan
            hw = block.value(packet, start, HARDWARE_ERROR_STATUS)
            self._hw[i] = hw if hw is not None else error
            if i not in ctx.rebooted:  # a health reading once its RAM settings are back
                self._health_stamp[i] = t
        self._fresh[i] = True
        ctx.comm[i] = Fault.NONE
        if ctx.faults[i]._value_ & _HARDWARE_ALERT:
            self._resolve_alert(i)

    def _resolve_alert(self, i: int) -> None:
        """Dynamixel 2.0 alert bit: read Hardware Error Status now, so the fault is exact
        within this tick."""
        sid = self.ctx.ids[i]
        try:
            bits = self.registers.read_register(sid, HARDWARE_ERROR_STATUS)
        except (BusTimeout, CorruptPacket, ServoRejected):
            return
        self._hw[i] = bits
        self.ctx.hw_faults[i] = decode_dxl_hardware_error(bits) | Fault.HARDWARE_ALERT

    def _read_health(self, now: float) -> None:
        ctx = self.ctx
        self._next_health = now + ctx.config.health_period
        block = ctx.health_block
        if block is None:
            return
        # a servo rebooted and not yet restored has no Indirect Address map: its health block
        # would read zeros (0 V, 0 °C)
        group = self._state_group()
        if ctx.rebooted:
            group = self._restored(group)
        if not group:
            return
        ctx.stats.health_reads += 1
        res = self._group_read(block, group, fast=ctx.fast, out=self._health_reply)
        if ctx.fast and res.missing:
            rest = self._group_read(block, list(res.missing), fast=False, out=self._rest_reply)
            for sid in rest.answered():
                res.take(sid, rest.error(sid), rest.packet(sid), rest.start(sid))
        t = ctx.clock()
        for sid in group:
            if not res.has(sid):
                continue
            i = ctx.index[sid]
            conv = ctx.conv[i]
            error = res.error(sid)
            packet, start = res.packet(sid), res.start(sid)
            self.registers.note_error_byte(i, error)
            volt = block.value(packet, start, PRESENT_INPUT_VOLTAGE)
            temp = block.value(packet, start, PRESENT_TEMPERATURE)
            hw = block.value(packet, start, HARDWARE_ERROR_STATUS)
            wd = block.value(packet, start, BUS_WATCHDOG)
            self._voltage[i] = conv.voltage(volt) if volt is not None else math.nan
            self._temperature[i] = float(temp) if temp is not None else math.nan
            if hw is not None:
                self._hw[i] = hw
                # the servo's bits, read afresh; a reset found at its return stays until re-armed
                lost = ctx.hw_faults[i] & Fault.TORQUE_LOST
                ctx.hw_faults[i] = decode_dxl_hardware_error(hw) | lost
                if hw or error & 0x80:
                    ctx.hw_faults[i] |= Fault.HARDWARE_ALERT
            if wd is not None and wd == 0xFF:
                ctx.hw_faults[i] |= Fault.WATCHDOG_TRIPPED
            self._health_stamp[i] = t

    def _restored(self, group: list[int]) -> list[int]:
        """The servos of ``group`` whose RAM settings are back (not rebooted, or restored)."""
        index, rebooted = self.ctx.index, self.ctx.rebooted
        return [sid for sid in group if index[sid] not in rebooted]

    def _probe_silent(self, now: float) -> None:
        for i, sid in enumerate(self.ctx.ids):
            if self.ctx.active[i] or now < self._next_probe[i]:
                continue
            self.ctx.stats.probes += 1
            try:
                reply = self.ctx.wire.ping(sid)
                self.registers.identify(i, reply)
            except (BusTimeout, CorruptPacket, ModelMismatch):
                self._next_probe[i] = self.ctx.clock() + self.ctx.config.probe_period
                continue
            self.ctx.active[i] = True
            self.registers.note_error_byte(i, reply.error)
            try:
                self._after_silence(i, sid)
            except (BusTimeout, CorruptPacket, ServoRejected):
                self.ctx.active[i] = False  # asked again at the next probe
                self._next_probe[i] = self.ctx.clock() + self.ctx.config.probe_period

    def _after_silence(self, i: int, sid: int) -> None:
        """Servo ``i`` answers again after a silence: did it reset (its supply dipped below
        its logic's reset level)?  It did when its torque came back off although it was on
        (:attr:`Fault.TORQUE_LOST`: the loop re-arms it), or when the health read's Indirect
        Address map is gone (RAM at its defaults — while torque was off, an e-stop, the map is
        the only trace).  A servo that reset gets its RAM settings back, torque left off, as a
        rebooted one does (:meth:`_advance_restores`: over the next reads, and no health read
        of it until then — the unmapped block would read 0 V and 0 °C).

        Raises:
            BusTimeout, CorruptPacket, ServoRejected: it did not answer or take a setting.
        """
        reset = False
        if self.ctx.torque_on[i] and self.registers.read_register(sid, TORQUE_ENABLE) == 0:
            self.ctx.torque_on[i] = False
            self.ctx.hw_faults[i] |= Fault.TORQUE_LOST
            reset = True
        if self.ctx.health_indirect and not reset:
            # the servo's own table, the one its firmware was found to have at start-up
            first = self.ctx.models[i].table[INDIRECT_ADDRESS_1].address
            mapped = self.ctx.wire.read(sid, first, 2).data
            reset = mapped != self.ctx.indirect_addresses[0].to_bytes(2, "little")
        if reset:
            self.ctx.restoring.pop(i, None)  # RAM at its defaults again: from the top
            self.ctx.rebooted.add(i)

    def _fill(self, out: BusState, now: float) -> None:
        """The latest readings into ``out``, in joint units (converted once, as each reply was
        taken): one copy per block of buffers, nothing allocated once warm."""
        ctx = self.ctx
        if out.ids != ctx.ids:
            raise ValueError(
                f"bus {ctx.name}: the state buffers are for servos {out.ids}, not "
                f"{ctx.ids}; allocate them with BusState.empty(bus.ids)"
            )
        faults = ctx.latest.faults
        status, hardware, comm, active = ctx.faults, ctx.hw_faults, ctx.comm, ctx.active
        for i in self._slots:
            v = status[i]._value_ | hardware[i]._value_ | comm[i]._value_
            if not active[i]:
                v |= _NO_REPLY
            f = _FAULT_OF.get(v)
            faults[i] = f if f is not None else _fault_of(v)
        out.copy_from(ctx.latest, now)

    def write_commands(self, position: npt.ArrayLike, current: npt.ArrayLike | None = None) -> None:
        """One Sync Write of goal joint positions [rad] (and currents [A] in current-based
        modes); each servo's calibration maps them to its shaft.  The goals are encoded into
        one kept parameter list (ID and data bytes per servo, rewritten in place): nothing is
        allocated here once warm.

        Raises:
            ValueError: Wrong length or a non-finite goal (naming the joint); nothing is sent.
            UnsupportedOperation: Currents for servos whose mode takes none.
            ConfigurationError: Start-up has not run (the goal registers are not laid out).
        """
        ctx = self.ctx
        if not ctx.configured:
            raise ConfigurationError("call configure() before write_commands()", bus=ctx.name)
        q = np.asarray(position, dtype=np.float64)
        n = len(ctx.ids)
        if q.ndim != 1 or q.shape[0] != n:
            raise ValueError(f"bus {ctx.name}: position must have {n} entries (got {q.shape})")
        cur = None if current is None else np.asarray(current, dtype=np.float64)
        if cur is not None and (cur.ndim != 1 or cur.shape[0] != n):
            raise ValueError(f"bus {ctx.name}: current must have {n} entries (got {cur.shape})")
        names = ctx.write_names
        if not names:
            raise UnsupportedOperation(
                f"{ctx.config.servos[0].mode.value} mode takes no position/current goal",
                bus=ctx.name,
            )
        takes_position = GOAL_POSITION in names
        takes_current = GOAL_CURRENT in names
        if cur is not None and not takes_current and not np.all(np.isnan(cur)):
            raise UnsupportedOperation(
                f"{ctx.config.servos[0].mode.value} mode takes no goal current; apply "
                "torque feed-forward as a position offset τ/K instead",
                bus=ctx.name,
            )
        layout = self._goal_layout()
        param = self._param
        for i in self._slots:
            x = q.item(i)  # a Python float: no numpy scalar
            finite = math.isfinite(x)
            if not finite and takes_position:
                cfg = ctx.config.servos[i]
                raise ValueError(
                    f"bus {ctx.name}, servo ID {ctx.ids[i]} ({cfg.joint or ctx.models[i].name}): "
                    f"goal position must be finite (got {x})"
                )
            for name, reg, at, big in layout[i]:
                if name == GOAL_POSITION:
                    if finite:
                        lo, hi = self._limits[i]
                        x = lo if x < lo else hi if x > hi else x
                        value = ctx.conv[i].position_ticks(x)
                    else:
                        value = 0
                elif name == GOAL_CURRENT:
                    c = cur.item(i) if cur is not None else math.nan
                    if math.isfinite(c):
                        value = ctx.conv[i].current_raw(c)
                    else:
                        value = self._current_limit_raw(i)
                else:  # a profile register: as configured
                    value = ctx.profile_raw[i].get(name, 0)
                try:
                    raw = encode_raw(value, reg)
                except ValueError as exc:
                    raise ValueError(f"bus {ctx.name}, servo ID {ctx.ids[i]}: {exc}") from None
                _put(param, at, raw, reg.size, big)
        ctx.wire.sync_write_param(ctx.write_address, ctx.write_length, param)
        ctx.stats.writes += 1

    def _goal_layout(self) -> list[tuple[tuple[str, Register, int, bool], ...]]:
        """Per servo, where each goal register's bytes go in the Sync Write's parameter list
        (name, register, index, big-endian); the list and the layout are made again only when
        start-up changed the goal registers."""
        ctx = self.ctx
        if (
            ctx.write_names is not self._param_names
            or ctx.write_address != self._param_at[0]
            or ctx.write_length != self._param_at[1]
        ):
            self._lay_out_goals()
        return self._write_layout

    def _lay_out_goals(self) -> None:
        """Make the Sync Write's parameter list and :meth:`_goal_layout` for the goal
        registers start-up chose (apart from it: a comprehension makes its caller allocate)."""
        ctx = self.ctx
        length = ctx.write_length
        self._param = [0] * (len(ctx.ids) * (1 + length))
        self._write_layout = []
        for i, (sid, m) in enumerate(zip(ctx.ids, ctx.models, strict=True)):
            base = i * (1 + length)
            self._param[base] = sid
            big = m.table.order is ByteOrder.BIG
            self._write_layout.append(
                tuple(
                    (name, m.table[name], base + 1 + m.table[name].address - ctx.write_address,
                     big)
                    for name in ctx.write_names
                )
            )  # fmt: skip
        self._param_names = ctx.write_names
        self._param_at = (ctx.write_address, ctx.write_length)
        self._current_limit = [None] * len(ctx.ids)

    def _current_limit_raw(self, i: int) -> int:
        """Servo ``i``'s current limit [raw]: the configured one, else its Current Limit
        register, read from the servo the first time only (not one read per servo per tick)."""
        cfg, m = self.ctx.config.servos[i], self.ctx.models[i]
        if cfg.current_limit is not None and m.current_unit:
            return round(cfg.current_limit / m.current_unit)
        known = self._current_limit[i]
        if known is None:
            reg = m.table.get(CURRENT_LIMIT)
            known = (
                0 if reg is None else self.registers.read_register(self.ctx.ids[i], CURRENT_LIMIT)
            )
            self._current_limit[i] = known
        return known


def _put(param: list[int], at: int, raw: int, size: int, big: bool) -> None:
    """``raw`` as ``size`` bytes into ``param[at:]``, little- or big-endian."""
    if size == 1:
        param[at] = raw
    elif size == 2:
        if big:
            param[at], param[at + 1] = raw >> 8, raw & 0xFF
        else:
            param[at], param[at + 1] = raw & 0xFF, raw >> 8
    elif big:
        param[at], param[at + 1] = raw >> 24, (raw >> 16) & 0xFF
        param[at + 2], param[at + 3] = (raw >> 8) & 0xFF, raw & 0xFF
    else:
        param[at], param[at + 1] = raw & 0xFF, (raw >> 8) & 0xFF
        param[at + 2], param[at + 3] = (raw >> 16) & 0xFF, raw >> 24
