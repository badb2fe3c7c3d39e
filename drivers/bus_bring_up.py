"""Start-up: ping and verify every servo, write its configuration (EEPROM rules, Feetech Lock,
Status Return Level), lay out the read/write blocks (indirect addressing for health), arm the
Bus Watchdog, and check the adapter.

Until the configuration has written each servo's Return Delay Time its value is unknown (factory
default 500 µs), so start-up waits for every status packet with the longest one on top of the
wire time and the bus's ``timeout`` (:meth:`~.timing.TimeoutBudget.at_startup`); every ping,
read and write is matched to its request (:mod:`.wire`) and retried.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from functools import partial

from .bus import ServoIdentity, StartupReport
from .bus_core import _HEALTH_ITEMS, _REGISTER_TRIES, _STATE_ITEMS, BusContext, ReadBlock, Registers
from .bus_tick import Tick
from .errors import (
    BusTimeout,
    ConfigurationError,
    CorruptPacket,
    DriverError,
    ModelMismatch,
    ServoRejected,
)
from .found_state import FoundState, read_found_state
from .models import ModelSpec, table_variants
from .names import (
    BUS_WATCHDOG,
    GOAL_POSITION,
    GOAL_VELOCITY,
    HARDWARE_ERROR_STATUS,
    INDIRECT_ADDRESS_1,
    INDIRECT_DATA_1,
    LOCK,
    PRESENT_INPUT_VOLTAGE,
    PRESENT_TEMPERATURE,
    PROFILE_ACCELERATION,
    PROFILE_VELOCITY,
    STATUS_RETURN_LEVEL,
    TORQUE_ENABLE,
)
from .startup import (
    WATCHDOG_UNIT,
    FoundDecision,
    converter_for,
    decide_found_state,
    goal_block,
    is_eeprom,
    plan_configuration,
)
from .wire import PingReply

__all__ = ["BringUp", "Settings"]


class Settings:
    """The servos' settings, written and read back one transaction at a time: what start-up
    writes (:class:`BringUp`) and what a reboot resets and recovery or the tick put back
    (:meth:`restore_steps`).

    Reads ``ctx.config``, ``models``, ``family``, ``ids``, ``health_indirect``,
    ``indirect_addresses``; writes ``ctx.profile_raw`` (the profile registers resent with
    every goal) and the servos' registers.

    Args:
        ctx: The bus's state.
        registers: Register access.
    """

    def __init__(self, ctx: BusContext, registers: Registers) -> None:
        self.ctx = ctx
        self.registers = registers
        self.decisions: dict[int, FoundDecision] = {}
        """What start-up decided about each servo's found state, by index
        (:func:`~.startup.decide_found_state`): its plan, and every restore's, follows it."""

    def _status_return_all_steps(self, i: int) -> Iterator[None]:
        """Every instruction must be answered (writes are checked): Status Return Level
        2 (Dynamixel) / 1 (Feetech).  Written without waiting for a reply — at a lower level
        the servo would not send one — and read back (reads are answered at level ≥ 1);
        pausing after each transaction."""
        m, sid = self.ctx.models[i], self.ctx.ids[i]
        reg = m.table.get(STATUS_RETURN_LEVEL)
        if reg is None:
            return
        want = self.ctx.family.status_return_all
        if self.registers.read_register(sid, STATUS_RETURN_LEVEL) == want:
            return
        yield
        self.ctx.wire.write_no_reply(sid, reg.address, reg.encode(want, m.table.order))
        yield
        if self.registers.read_register(sid, STATUS_RETURN_LEVEL) != want:
            raise ServoRejected(
                f"Status Return Level did not become {want}; the servo's writes cannot be "
                "checked", bus=self.ctx.name, servo_id=sid,
            )  # fmt: skip

    def apply_plan(self, i: int) -> None:
        """Write servo ``i``'s configuration (:func:`~.startup.plan_configuration`): each
        register that differs, read back."""
        for _ in self.plan_steps(i):
            pass

    def plan_steps(self, i: int) -> Iterator[None]:
        """:meth:`apply_plan`, pausing after each transaction (none inside the Feetech
        EEPROM unlock: it is always locked again before a pause)."""
        cfg, m = self.ctx.config.servos[i], self.ctx.models[i]
        sid = cfg.servo_id
        yield from self._status_return_all_steps(i)
        plan = plan_configuration(cfg, m, self.ctx.config, self.decisions.get(i))
        pending = []
        for w in plan:
            if self.registers.read_register(sid, w.name) != w.value:
                pending.append(w)
            yield
        eeprom = [w for w in pending if is_eeprom(m, w.name)]
        # Feetech takes EEPROM writes with torque on while Lock is 0 (opened below)
        if (eeprom and not self.ctx.family.eeprom_lock
                and self.registers.read_register(sid, TORQUE_ENABLE) != 0):  # fmt: skip
            items = ", ".join(f"{w.name} → {w.value}" for w in eeprom)
            raise ConfigurationError(
                f"{self.ctx.label(i)} has torque on but its EEPROM must change ({items}); "
                "support the joint, turn torque off (`motiond torque-off CONFIG`), and start again",
                bus=self.ctx.name, servo_id=sid,
            )  # fmt: skip
        unlock = bool(self.ctx.family.eeprom_lock and eeprom and LOCK in m.table)
        if unlock:
            self.registers.write_register(sid, LOCK, 0)
        try:
            for w in pending:
                self.registers.write_register(sid, w.name, w.value)
                if not unlock:
                    yield
                got = self.registers.read_register(sid, w.name)
                if got != w.value:
                    raise ServoRejected(
                        f"{w.why}: wrote {w.name} = {w.value} but it reads {got}",
                        bus=self.ctx.name, servo_id=sid,
                    )  # fmt: skip
                if not unlock:
                    yield
        finally:
            if unlock:
                self.registers.write_register(sid, LOCK, 1)
        for w in plan:
            if w.name in (PROFILE_VELOCITY, PROFILE_ACCELERATION, GOAL_VELOCITY):
                self.ctx.profile_raw[i][w.name] = w.value

    def map_indirect_health(self, i: int) -> None:
        """Write servo ``i``'s Indirect Address items for the health block.  They live in RAM,
        so a reboot resets them: recovery maps them again before the servo's next health read."""
        for _ in self.indirect_health_steps(i):
            pass

    def indirect_health_steps(self, i: int) -> Iterator[None]:
        """:meth:`map_indirect_health`, pausing after each transaction (a READ of each item,
        a WRITE of each that differs)."""
        sid = self.ctx.config.servos[i].servo_id
        base = self.ctx.models[i].table[INDIRECT_ADDRESS_1].address
        for k, a in enumerate(self.ctx.indirect_addresses):
            address = base + 2 * k
            cur = self.registers.retry(partial(self.ctx.wire.read, sid, address, 2))
            yield
            if cur.data != a.to_bytes(2, "little"):
                err = self.registers.retry(
                    partial(self.ctx.wire.write, sid, address, a.to_bytes(2, "little"))
                )
                self.registers.check_error(sid, err, f"Indirect Address {k + 1} = {a}")
                yield

    def restore_steps(self, i: int) -> Iterator[None]:
        """Put back servo ``i``'s RAM settings after a reboot (its plan, the health read's
        Indirect Address map, the Bus Watchdog), pausing after each transaction: the tick
        spreads it over the reads (:meth:`~.bus_tick.Tick.read_state`), recovery runs it
        whole (:meth:`~.bus_recovery.Recovery.restore`)."""
        yield from self.plan_steps(i)
        if self.ctx.health_indirect:
            yield from self.indirect_health_steps(i)
        if (
            self.ctx.config.watchdog_period is not None
            and self.ctx.models[i].capabilities.bus_watchdog
        ):
            raw = max(1, min(127, round(self.ctx.config.watchdog_period / WATCHDOG_UNIT)))
            self.registers.write_register(self.ctx.ids[i], BUS_WATCHDOG, 0)
            yield
            self.registers.write_register(self.ctx.ids[i], BUS_WATCHDOG, raw)


class BringUp:
    """The start-up part of :class:`~.servo_bus.ServoBus`: every servo pinged and verified,
    configured (:class:`Settings`), the read and write blocks laid out, the Bus Watchdog
    armed, the adapter checked, and the first reading taken (:meth:`~.bus_tick.Tick.read_once`).

    Reads ``ctx.config``, ``family``, ``ids``; writes ``ctx.models`` (each servo's, by its
    firmware), ``conv`` (rebuilt for them), ``state_block``, ``health_block``,
    ``health_indirect``, ``indirect_addresses``, ``write_names``/``write_address``/
    ``write_length``, ``fast``, ``configured``, ``torque_on`` (read from the servos), and
    ``attempts`` and ``port.budget`` while configuring.

    Args:
        ctx: The bus's state.
        registers: Register access.
        settings: The servos' settings.
        tick: The tick (the first reading).
    """

    STARTUP_ATTEMPTS = 3
    """Tries per ping, register read and register write while configuring: one lost, late or
    unmatched status packet must not fail the rig (a failed try's late reply is waited out
    and dropped before the next one, :meth:`~.wire.Wire.suspect`)."""

    def __init__(
        self, ctx: BusContext, registers: Registers, settings: Settings, tick: Tick
    ) -> None:
        self.ctx = ctx
        self.registers = registers
        self.settings = settings
        self.tick = tick
        self._found: list[FoundState] = []  # what each servo carried, read by configure

    def configure(self) -> StartupReport:
        """Ping and verify every servo, write its configuration, arm the Bus Watchdog.

        Torque stays off.  EEPROM items are written only if they differ from the wanted value;
        if a servo's torque is on and its EEPROM must change, this refuses (turning torque off
        would drop the joint) and says what to do.  Each ping, read and write is tried up to
        :attr:`STARTUP_ATTEMPTS` times, each waiting for its reply with the start-up budget
        (wire time + the longest Return Delay Time + the bus's ``timeout``).
        """
        budget = self.ctx.port.budget
        self.ctx.port.budget = budget.at_startup()
        self.ctx.attempts = self.STARTUP_ATTEMPTS
        try:
            return self._configure()
        finally:
            self.ctx.port.budget = budget
            self.ctx.attempts = _REGISTER_TRIES

    def _check_adapter(self) -> None:
        """Refuse a bus whose ``timeout`` cannot cover its adapter's actual latency timer
        (every reply would be late): say how to fix either."""
        from .adapter import read_latency_timer, request_low_latency

        if self.ctx.config.request_low_latency:
            request_low_latency(self.ctx.config.port, self.ctx.config.sysfs_root)
        lt = read_latency_timer(self.ctx.config.port, self.ctx.config.sysfs_root)
        if lt is None or lt.latency < self.ctx.config.timeout:
            return
        raise ConfigurationError(
            f"the adapter's latency timer is {lt.latency * 1e3:g} ms, not less than the bus's "
            f"`timeout` {self.ctx.config.timeout * 1e3:g} ms: every reply would arrive late. Set "
            f"the timer to 1 ms (`echo 1 | sudo tee {lt.path}`; persist with the udev rule in "
            f"docs/drivers.md) or raise `timeout` above {(lt.latency + 0.002) * 1e3:g} ms",
            bus=self.ctx.name,
        )

    def _configure(self) -> StartupReport:
        self._check_adapter()
        problems: list[DriverError] = []
        replies: list[PingReply | None] = []
        for i, cfg in enumerate(self.ctx.config.servos):
            sid = cfg.servo_id
            try:
                reply = self.registers.retry(partial(self.ctx.wire.ping, sid))
                self.ctx.models[i] = self.registers.identify(i, reply)
                replies.append(reply)
            except (BusTimeout, CorruptPacket) as exc:
                problems.append(
                    BusTimeout(
                        f"{self.ctx.label(i)} did not answer ping at {self.ctx.config.baud} bit/s "
                        f"in {exc.attempts} tries ({_reason(exc)}); check power, cable, ID "
                        "and baud (`motiond scan`)",
                        bus=self.ctx.name,
                        servo_id=sid,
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
                                  bus=self.ctx.name, servo_id=first.servo_id)  # fmt: skip
            raise first
        self.ctx.set_converters(
            [
                converter_for(s, m)
                for s, m in zip(self.ctx.config.servos, self.ctx.models, strict=True)
            ]
        )
        warnings: list[str] = []
        modes = {s.mode for s in self.ctx.config.servos}
        if len(modes) > 1:
            raise ConfigurationError(
                f"all servos on one bus must share a command mode for one Sync Write "
                f"(found {sorted(m.value for m in modes)}); split them over two buses",
                bus=self.ctx.name,
            )
        self._decide_found_states()
        for i in range(len(self.ctx.config.servos)):
            self.settings.apply_plan(i)
        for i, answer in enumerate(replies):
            assert answer is not None  # a servo that did not answer failed start-up above
            self._verify_indirect_layout(i, answer.firmware)
        self._setup_layouts(warnings)
        warnings.extend(self._plan_group_read())
        armed = self._arm_watchdogs()
        self.ctx.fast = self._fast_supported(replies)
        self.ctx.configured = True
        self._refresh_torque_flags()
        self.tick.read_once()
        warnings.extend(self.adapter_warnings())
        decisions = self.settings.decisions
        ids = tuple(
            ServoIdentity(
                s.servo_id, m.name, r.model_number if r else 0, r.firmware if r else 0,
                m.table[INDIRECT_DATA_1].address if self.ctx.health_indirect else None,
                self._found[i], decisions[i].actions, decisions[i].limits,
            )
            for i, (s, m, r) in enumerate(
                zip(self.ctx.config.servos, self.ctx.models, replies, strict=True))
        )  # fmt: skip
        return StartupReport(ids, self.ctx.fast, armed, tuple(warnings))

    def _decide_found_states(self) -> None:
        """Read what every servo carries (:func:`~.found_state.read_found_state`) and decide
        about another tool's calibration under ``config.foreign_calibration`` — for all of them
        before any is written, so a refusal leaves every servo as it was; the converters take
        the decisions' (an adopted frame)."""
        self._found = []
        refused: list[ConfigurationError] = []
        for i, (cfg, m) in enumerate(zip(self.ctx.config.servos, self.ctx.models, strict=True)):
            sid = cfg.servo_id
            found = read_found_state(partial(self.registers.read_register, sid), m, sid)
            self._found.append(found)
            try:
                self.settings.decisions[i] = decide_found_state(cfg, m, self.ctx.config, found)
            except ConfigurationError as exc:
                refused.append(exc)
        if len(refused) > 1:  # every servo concerned, in one message
            lines = "\n  ".join(str(e) for e in refused)
            raise ConfigurationError(f"{len(refused)} servos carry another tool's calibration:"
                                     f"\n  {lines}", bus=self.ctx.name,
                                     servo_id=refused[0].servo_id)  # fmt: skip
        if refused:
            raise refused[0]
        self.ctx.set_converters([d.converter for _, d in sorted(self.settings.decisions.items())])

    def _verify_indirect_layout(self, i: int, firmware: int) -> None:
        """Ask servo ``i`` which of its model's firmware tables it has, where they differ (the
        X330s: Indirect Data 1 at 208 or at 224, docs/drivers.md "Indirect Data on the X330"),
        and make that table its model's.

        Indirect Address 1 and 2 are pointed at themselves (one WRITE): Indirect Data 1 and 2
        then hold the low bytes of their own addresses (168 and 170), a value known here, and
        each candidate Indirect Data 1 — the one the firmware is documented to have first — is
        read until one answers with it.  (The e-Manual's Indirect Address range is 64..227:
        Model Number and ID, in EEPROM, cannot be mapped.)  Nothing is sent for a model whose
        table does not depend on its firmware, nor on a bus whose health is not read through
        the Indirect Address map.

        Raises:
            ConfigurationError: No candidate answered with the known bytes (the message says
                what was read where and what to do); the health read would be junk.
            ServoRejected: The servo refused the Indirect Address write.
        """
        family = self.ctx.family
        m, sid = self.ctx.models[i], self.ctx.ids[i]
        if family.health_in_state_block or not family.indirect_health:
            return
        variants = [
            v for v in table_variants(m, firmware)
            if INDIRECT_ADDRESS_1 in v.table and INDIRECT_DATA_1 in v.table
        ]  # fmt: skip
        if len(variants) < 2:
            return
        mapped: int | None = None
        tried: list[str] = []
        for v in variants:
            first = v.table[INDIRECT_ADDRESS_1].address
            data = v.table[INDIRECT_DATA_1].address
            probe = (first, first + 2)  # Indirect Address 1 and 2, each naming itself
            want = bytes(a & 0xFF for a in probe)
            if mapped != first:
                payload = b"".join(a.to_bytes(2, "little") for a in probe)
                err = self.registers.retry(partial(self.ctx.wire.write, sid, first, payload))
                self.registers.check_error(
                    sid, err, f"Indirect Address 1, 2 = {first}, {first + 2} (the check of "
                    "the servo's Indirect Data address)",
                )  # fmt: skip
                mapped = first
            try:
                got = self.registers.retry(partial(self.ctx.wire.read, sid, data, len(want)))
            except CorruptPacket as exc:
                tried.append(f"@{data}: no usable answer ({_reason(exc)})")
                continue
            refused = family.rejection(got.error) if got.error else None
            if refused is not None:
                tried.append(f"@{data}: refused ({refused[1]})")
            elif got.data == want:
                self.ctx.models[i] = v
                return
            else:
                tried.append(f"@{data}: {got.data.hex(' ')}")
        raise ConfigurationError(
            f"{self.ctx.label(i)}, firmware {firmware}: its Indirect Data block is at none of the "
            f"addresses {m.name}'s control tables give. Indirect Address 1, 2 were pointed at "
            f"themselves, so Indirect Data 1, 2 should read {want.hex(' ')}; read "
            f"{'; '.join(tried)}. Its health (voltage, temperature, hardware error) cannot be "
            "read. Update its firmware with DYNAMIXEL Wizard 2.0 (or the SDK's firmware "
            "recovery), and report the model, firmware and these bytes (docs/drivers.md, "
            '"Indirect Data on the X330")',
            bus=self.ctx.name, servo_id=sid,
        )  # fmt: skip

    def _setup_layouts(self, warnings: list[str]) -> None:
        m0 = self.ctx.models[0]
        for m in self.ctx.models[1:]:
            for n in (*_STATE_ITEMS, GOAL_POSITION):
                a, b = m.table.get(n), m0.table.get(n)
                if (a is None) != (b is None) or (a and b and a.address != b.address):
                    raise ConfigurationError(
                        f"{m.name} and {m0.name} place {n!r} differently; one Sync Read cannot "
                        "serve both: put them on separate buses", bus=self.ctx.name,
                    )  # fmt: skip
        names = list(_STATE_ITEMS)
        if self.ctx.family.health_in_state_block:
            names += [PRESENT_INPUT_VOLTAGE, PRESENT_TEMPERATURE, HARDWARE_ERROR_STATUS]
        self.ctx.state_block = ReadBlock(m0, names)
        self.ctx.health_block = None
        self.ctx.health_indirect = False
        if not self.ctx.family.health_in_state_block:
            layouts = self._indirect_layouts()
            if self.ctx.family.indirect_health and len(layouts) == 1:
                self._setup_indirect_health()
            else:
                if self.ctx.family.indirect_health and len(layouts) > 1:
                    warnings.append(_mixed_layout_warning(self.ctx.name, layouts))
                self.ctx.health_block = ReadBlock(m0, [PRESENT_INPUT_VOLTAGE, PRESENT_TEMPERATURE])
        names_w, address, length = goal_block(m0, self.ctx.config.servos[0].mode)
        self.ctx.write_names = names_w
        if names_w:
            self.ctx.write_address, self.ctx.write_length = address, length

    def _indirect_layouts(self) -> dict[int, list[int]]:
        """Servo IDs by the address of their Indirect Data 1 (as verified); empty when some
        servo has no Indirect Address map."""
        layouts: dict[int, list[int]] = {}
        for m, sid in zip(self.ctx.models, self.ctx.ids, strict=True):
            if not m.capabilities.indirect_addressing or INDIRECT_DATA_1 not in m.table:
                return {}
            layouts.setdefault(m.table[INDIRECT_DATA_1].address, []).append(sid)
        return layouts

    def _setup_indirect_health(self) -> None:
        """Map Hardware Error Status, Bus Watchdog, voltage, temperature and Moving into the
        Indirect Data block so the health read is one small Sync Read."""
        addrs: list[int] = []
        layout: list[tuple[str, int, int]] = []
        m0 = self.ctx.models[0]
        for n in _HEALTH_ITEMS:
            reg = m0.table.get(n)
            if reg is None:
                continue
            layout.append((n, len(addrs), reg.size))
            addrs.extend(range(reg.address, reg.address + reg.size))
        self.ctx.indirect_addresses = tuple(addrs)
        for i in range(len(self.ctx.config.servos)):
            self.settings.map_indirect_health(i)
        from .control_table import ControlTable, Register

        data0 = m0.table[INDIRECT_DATA_1].address
        src = {r.name: r for r in m0.table.registers()}
        regs = [Register(n, data0 + off, size, src[n].encoding) for n, off, size in layout]
        self.ctx.health_block = ReadBlock(ModelSpec(
            name=m0.name, number=m0.number, protocol=m0.protocol,
            table=ControlTable(m0.name, regs, m0.table.order), ticks_per_rev=m0.ticks_per_rev,
            zero_ticks=m0.zero_ticks, position_min_ticks=m0.position_min_ticks,
            position_max_ticks=m0.position_max_ticks, velocity_unit=m0.velocity_unit,
            current_unit=m0.current_unit, load_unit=m0.load_unit, voltage_unit=m0.voltage_unit,
            torque_constant=m0.torque_constant, default_shutdown=m0.default_shutdown,
            capabilities=m0.capabilities,
        ), [n for n, _, _ in layout])  # fmt: skip
        self.ctx.health_indirect = True

    def _arm_watchdogs(self) -> bool:
        period = self.ctx.config.watchdog_period
        caps = [m.capabilities.bus_watchdog for m in self.ctx.models]
        if period is None or not all(caps):
            return False
        raw = max(1, min(127, round(period / WATCHDOG_UNIT)))
        for sid in self.ctx.ids:
            self.registers.write_register(sid, BUS_WATCHDOG, 0)  # clears a previous trip
            self.registers.write_register(sid, BUS_WATCHDOG, raw)
        return True

    def _plan_group_read(self) -> list[str]:
        """Servos whose model has no Sync Read are read one by one (the SCS series); one that
        answers PING and READ but not Sync Read is found here and read one by one too — a
        warning each (:meth:`~.wire.Wire.plan_group_read`)."""
        block = self.ctx.state_block
        assert block is not None  # _setup_layouts made it
        lacking = [sid for sid, m in zip(self.ctx.ids, self.ctx.models, strict=True)
                   if not m.capabilities.sync_read]  # fmt: skip
        found = self.ctx.wire.plan_group_read(block.address, block.length, self.ctx.ids, lacking)
        return [
            f"bus {self.ctx.name}, servo ID {sid}: {self.ctx.label(self.ctx.i(sid))} answers "
            "PING and READ "
            "but not Sync Read: its state is read with one READ per tick (a round trip more "
            "per servo); its model is documented with Sync Read — check the configured model "
            "and the servo's firmware"
            for sid in found
        ]

    def _fast_supported(self, replies: Sequence[PingReply | None]) -> bool:
        if not self.ctx.config.fast_sync_read or not self.ctx.family.fast_sync_read:
            return False
        return all(
            r is not None and m.capabilities.fast_sync_read(r.firmware)
            for m, r in zip(self.ctx.models, replies, strict=True)
        )

    def _refresh_torque_flags(self) -> None:
        for i, sid in enumerate(self.ctx.ids):
            try:
                self.ctx.torque_on[i] = self.registers.read_register(sid, TORQUE_ENABLE) != 0
            except (BusTimeout, CorruptPacket):
                self.ctx.torque_on[i] = False

    def adapter_warnings(self) -> list[str]:
        """Warnings about the USB adapter (FTDI latency timer), each with the fix."""
        from .adapter import latency_warning, request_low_latency

        if self.ctx.config.request_low_latency:
            request_low_latency(self.ctx.config.port, self.ctx.config.sysfs_root)
        w = latency_warning(self.ctx.config.port, self.ctx.config.sysfs_root)
        return [w] if w else []


def _mixed_layout_warning(bus: str, layouts: dict[int, list[int]]) -> str:
    """The warning for a bus whose servos keep Indirect Data 1 at different addresses."""
    where = "; ".join(f"at {a}: servo IDs {ids}" for a, ids in sorted(layouts.items()))
    return (
        f"bus {bus}: the servos keep Indirect Data 1 at different addresses ({where}: different "
        'firmware, docs/drivers.md "Indirect Data on the X330"), and one health Sync Read '
        "cannot serve both, so the health read takes voltage and temperature only (hardware "
        "errors still come with the status packets' alert bit; a Bus Watchdog trip is not "
        "read). Update the older servos' firmware with DYNAMIXEL Wizard 2.0, or put each "
        "layout on a bus of its own"
    )


def _reason(exc: DriverError) -> str:
    """An error's message without the ``bus …, servo ID …:`` prefix the caller adds again."""
    text = str(exc)
    where = ", ".join(
        w for w in (f"bus {exc.bus}" if exc.bus else "",
                    f"servo ID {exc.servo_id}" if exc.servo_id is not None else "") if w
    )  # fmt: skip
    return text[len(where) + 2 :] if where and text.startswith(where + ": ") else text
