"""Typed transactions over the SDKs' packet handlers, validated and bounded.

The SDKs build and parse packets (framing, CRC/checksum, byte stuffing); this module owns what
they get wrong (PROTOCOL.md §7.4, §8): it keeps each servo's status error byte (their group reads
drop it), reads every status packet of a group read itself and sorts them by ID (a silent servo
no longer makes the SDK discard the others' packets), checks every reply's ID and length (short
or stray packets raise ``IndexError`` inside the SDKs or are silently accepted), never leaves the
port "busy", discards RX before every transmission, and never calls an SDK helper that reads
scservo-sdk's process-global endianness flag (data bytes are encoded by the caller).

One-off transactions (ping, register read, register write) match each reply to its request:
the status packet must come from the ID asked, carry exactly the parameters the instruction
returns (a read's length, none for a write, the model and firmware for a Dynamixel 2.0 ping),
not be the request itself echoed by the adapter, not be complete before the wire could have
carried it (``check_wire_timing``), and not be followed by more bytes (then it may be a late
answer to an earlier request, the real one behind it).  Anything else is dropped, never read as
a value.  The SDKs' ``txRxPacket`` only skips packets of another ID, so after a failed one-off
transaction — whose reply may still be on its way — the wire is *suspect*: the next read or
write first lets that late reply arrive and drops it (:meth:`Wire.suspect`).

On an adapter that echoes its TX the port strips the echo (:mod:`.ports`); an echo that differs
from the request (:class:`~.errors.EchoMismatch`) fails a one-off transaction (raised, the line
suspect) and makes a group read's servos all missing (one corrupt packet: the servos heard
something else).  A Sync Write's echo is checked by the port at the next transaction (counted in
``port.stats.echo_mismatches``: nothing answers a Sync Write, the next one rewrites it).
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import dynamixel_sdk
import scservo_sdk

from .errors import (
    BusTimeout,
    ChecksumError,
    CorruptPacket,
    EchoMismatch,
    PortLost,
    UnsupportedOperation,
)
from .models import Protocol
from .ports import DynamixelPort, FeetechPort

__all__ = [
    "Dxl1Wire",
    "Dxl2Wire",
    "FeetechWire",
    "GroupReadResult",
    "PingReply",
    "StatusReply",
    "Wire",
]

SUCCESS = 0
LATE_REPLY_SETTLE = 0.005
"""After a failed one-off transaction, the next read or write first waits at least this long
[s] (and at least one reply window) from the failure for a late reply, and drops it."""
_TX_FAIL = -1001  # dynamixel_sdk COMM_TX_FAIL
_TIMEOUT = -3001  # dynamixel_sdk COMM_RX_TIMEOUT
_CORRUPT = -3002
_FT_TIMEOUT = -6
_FT_CORRUPT = -7
BROADCAST = 0xFE


@dataclass(frozen=True)
class StatusReply:
    """One servo's status packet.

    Attributes:
        servo_id: Who answered.
        error: The status packet's error byte, as sent.
        data: The parameters (exactly the requested length).
    """

    servo_id: int
    error: int
    data: bytes


@dataclass(frozen=True)
class PingReply:
    """Answer to a ping.

    Attributes:
        servo_id: The ID that answered.
        model_number: Its model number.
        firmware: Its firmware version (Feetech: major·10 + minor … as read; 0 if unknown).
        error: The status error byte.
    """

    servo_id: int
    model_number: int
    firmware: int
    error: int
    model_bytes: bytes = b""


_NO_DATA: Sequence[int] = ()


class GroupReadResult:
    """Outcome of one group (sync) read: one slot per servo ID, reused read after read.

    A read refills the slots in place (:meth:`Wire.sync_read` with ``out=``): an answer is
    kept as the status packet the SDK returned and the index of its first parameter byte in
    it, not copied, so a read in which every servo answers allocates nothing here.  Slots are
    made for the IDs given at construction, and for any other ID the first time it answers.

    Attributes:
        missing: IDs that did not answer validly within the budget (in the order asked).
        corrupt: Packets rejected for checksum, length or framing.
        stray: Well-formed packets from IDs that were not asked (discarded).
        silent: True when the window ended with no partial bytes (clean silence).
        length: Parameter bytes each answer carries (the block read).
        count: Valid answers.
    """

    __slots__ = (
        "_error",
        "_ids",
        "_k",
        "_ok",
        "_packet",
        "_slot",
        "_start",
        "corrupt",
        "count",
        "length",
        "missing",
        "silent",
        "stray",
    )  # fmt: skip

    def __init__(
        self,
        ids: Sequence[int] = (),
        *,
        missing: Sequence[int] = (),
        corrupt: int = 0,
        silent: bool = True,
    ) -> None:
        self._slot = [-1] * 256  # ID → slot
        self._ids: list[int] = []
        self._k: tuple[int, ...] = ()  # the slots' indices (a loop over them allocates nothing)
        self._ok: list[bool] = []
        self._error: list[int] = []
        self._packet: list[Sequence[int]] = []
        self._start: list[int] = []
        for sid in ids:
            self._add(sid)
        self.missing: list[int] = list(missing)
        self.corrupt = corrupt
        self.stray = 0
        self.silent = silent
        self.length = 0
        self.count = 0

    def _add(self, servo_id: int) -> int:
        k = self._slot[servo_id] = len(self._ids)
        self._ids.append(servo_id)
        self._ok.append(False)
        self._error.append(0)
        self._packet.append(_NO_DATA)
        self._start.append(0)
        self._k = tuple(range(len(self._ids)))
        return k

    def reset(self, length: int) -> None:
        """Empty every slot for a read of ``length`` parameter bytes (allocates nothing)."""
        if self.count:
            ok = self._ok
            for k in self._k:
                ok[k] = False
        self.count = 0
        if self.missing:
            self.missing.clear()
        self.corrupt = self.stray = 0
        self.silent = True
        self.length = length

    def take(self, servo_id: int, error: int, packet: Sequence[int], start: int) -> None:
        """``servo_id`` answered validly: its status error byte, and its parameters at
        ``packet[start : start + length]``."""
        k = self._slot[servo_id]
        if k < 0:
            k = self._add(servo_id)
        if not self._ok[k]:
            self._ok[k] = True
            self.count += 1
        self._error[k] = error
        self._packet[k] = packet
        self._start[k] = start

    def take_reply(self, reply: StatusReply) -> None:
        """A one-off READ's answer (its data is the whole block)."""
        self.length = len(reply.data)
        self.take(reply.servo_id, reply.error, reply.data, 0)

    def drop(self, servo_id: int) -> None:
        """Forget ``servo_id``'s answer."""
        k = self._slot[servo_id]
        if k >= 0 and self._ok[k]:
            self._ok[k] = False
            self.count -= 1

    def has(self, servo_id: int) -> bool:
        """Whether ``servo_id`` answered validly."""
        k = self._slot[servo_id]
        return k >= 0 and self._ok[k]

    def error(self, servo_id: int) -> int:
        """``servo_id``'s status error byte (it answered)."""
        return self._error[self._slot[servo_id]]

    def packet(self, servo_id: int) -> Sequence[int]:
        """The packet holding ``servo_id``'s parameters (it answered)."""
        return self._packet[self._slot[servo_id]]

    def start(self, servo_id: int) -> int:
        """The index of ``servo_id``'s first parameter byte in :meth:`packet`."""
        return self._start[self._slot[servo_id]]

    def same(self, servo_id: int, error: int, packet: Sequence[int], start: int) -> bool:
        """Whether ``servo_id``'s answer is this one (the same error byte and parameters)."""
        k = self._slot[servo_id]
        if self._error[k] != error:
            return False
        mine, at = self._packet[k], self._start[k]
        return all(mine[at + j] == packet[start + j] for j in range(self.length))

    def data(self, servo_id: int) -> bytes:
        """``servo_id``'s parameters, copied (tools and tests; the tick decodes in place)."""
        start = self.start(servo_id)
        return bytes(self.packet(servo_id)[start : start + self.length])

    def answered(self) -> list[int]:
        """The IDs that answered validly, in slot order (allocates: tools and tests)."""
        return [sid for k, sid in enumerate(self._ids) if self._ok[k]]

    @property
    def replies(self) -> dict[int, StatusReply]:
        """The valid answers by ID, copied (allocates: tools and tests)."""
        return {sid: StatusReply(sid, self.error(sid), self.data(sid)) for sid in self.answered()}


class _Recorder:
    """A stand-in port for the SDK to build an instruction packet on: it keeps the bytes the
    SDK would send and the reply length it would wait for."""

    def __init__(self) -> None:
        self.is_using = False
        self.sent = b""
        self.reply_bytes = 0

    def clearPort(self) -> None:
        pass

    def writePort(self, packet: Sequence[int]) -> int:
        self.sent = bytes(packet)
        return len(self.sent)

    def setPacketTimeout(self, packet_length: int) -> None:
        self.reply_bytes = packet_length


class _Request:
    """A Sync Read instruction built once by the SDK (:meth:`Wire._request`)."""

    __slots__ = ("fast", "ids", "length", "packet", "reply_bytes")

    def __init__(self, wire: Wire, address: int, length: int, ids: Sequence[int], fast: bool):
        self.length = length
        self.fast = fast
        self.ids = list(ids)
        rec = _Recorder()
        args = (address, length, list(ids), len(ids)) + ((fast,) if wire.sdk_fast_flag else ())
        result = wire.ph.syncReadTx(rec, *args)
        if result != SUCCESS:  # the SDK refused to build it (too long a packet)
            raise UnsupportedOperation(
                f"sync read of {length} B from {len(ids)} servos: the SDK cannot build it "
                f"(result {result})",
                bus=wire.name,
            )
        self.packet = rec.sent
        self.reply_bytes = rec.reply_bytes


class Wire:
    """Transactions on one port, for one protocol.  Not thread-safe (one bus, one thread)."""

    sdk_fast_flag = False
    """The SDK's ``syncReadTx`` takes a Fast Sync Read flag (Dynamixel 2.0)."""
    _id_at, _error_at, _data_at = 2, 4, 5  # a status packet's ID, error byte, first parameter

    @staticmethod
    def _n_params(packet: list[int]) -> int:
        """How many parameter bytes a status packet carries (1.0 / Feetech framing)."""
        return min(packet[3] - 2, len(packet) - 6)

    protocol: Protocol
    _overhead = 6  # status packet bytes besides the parameters (1.0 / Feetech)

    def __init__(self, port: DynamixelPort | FeetechPort, name: str) -> None:
        self.port = port
        self.name = name
        self.ph: Any = None
        self._suspect_until = -float("inf")
        self._requests: dict[int, _Request] = {}  # kept Sync Read instructions, by address
        self._fast_requests: dict[int, _Request] = {}  # kept Fast Sync Read ones
        self._where: list[int] = [-1] * 256  # ID → its turn in the group read under way

    # -- helpers -----------------------------------------------------------------------------
    _PACKET_MAX: int  # the SDK's packet buffer [B] (TXPACKET_MAX_LEN = RXPACKET_MAX_LEN)
    _ADDRESS_MAX: int  # the highest control-table address the protocol's address field holds

    def _check_span(self, servo_id: int, address: int, n: int, overhead: int) -> None:
        """Refuse what the protocol cannot address or the SDK cannot frame (``overhead``: the
        packet's bytes besides the ``n`` data bytes)."""
        most = self._PACKET_MAX - overhead
        if not (0 <= address <= self._ADDRESS_MAX and 0 <= n <= most):
            raise UnsupportedOperation(
                f"{self.protocol.value} addresses 0..{self._ADDRESS_MAX} and carries at most "
                f"{most} B in one packet (got {address}, {n} B)",
                bus=self.name, servo_id=servo_id,
            )  # fmt: skip

    def suspect(self) -> None:
        """A reply to the transaction that just ended may still be on its way (it failed, or
        it was retried and the failed attempt's answer has not been seen): the next read or
        write first waits for it and drops it."""
        p = self.port
        window = max(p.last_timeout / 1000.0, LATE_REPLY_SETTLE)
        self._suspect_until = max(self._suspect_until, p.now() + window)

    def settle_wait(self) -> float:
        """How long a read or write begun now first waits for a failed transaction's late
        reply [s] (:meth:`suspect`; 0 when the wire is not suspect) — part of its cost."""
        return max(0.0, self._suspect_until - self.port.now())

    def _begin(self, replies: int = 1, *, drain: bool = False) -> None:
        p = self.port
        if not p.is_open:
            raise PortLost("port is not open", bus=self.name)
        p.is_using = False  # a previous lone txPacket must never leave the port busy
        p.expected_replies = replies
        try:
            if drain and p.now() < self._suspect_until:
                p.drain_until(self._suspect_until)
            p.discard_input()
        except OSError as exc:
            raise PortLost(f"serial error: {exc}", bus=self.name) from exc

    def _timeout_hint(self) -> str:
        return (
            "if it answers late (the USB adapter's latency timer, the servo's Return Delay "
            f"Time), raise the bus's `timeout` (now {self.port.budget.timeout * 1e3:g} ms)"
        )

    def _fail(self, result: int, servo_id: int | None, what: str, got: int = 0) -> None:
        p = self.port
        p.is_using = False
        timeout_s = p.last_timeout / 1000.0
        self.suspect()
        if result in (_TIMEOUT, _FT_TIMEOUT):
            raise BusTimeout(
                f"no status packet for {what} within {timeout_s * 1e3:.2f} ms; "
                + self._timeout_hint(),
                bus=self.name, servo_id=servo_id, timeout=timeout_s,
            )  # fmt: skip
        if result in (_CORRUPT, _FT_CORRUPT) and p.packet_timeout == 0:
            # The SDK zeroes the window when it expires: part of a packet had arrived.
            raise BusTimeout(
                f"the status packet for {what} was incomplete when its {timeout_s * 1e3:.2f} ms "
                "window closed (a late or cut-off reply); " + self._timeout_hint(),
                bus=self.name, servo_id=servo_id, timeout=timeout_s, incomplete=True,
            )  # fmt: skip
        if result in (_CORRUPT, _FT_CORRUPT):
            raise ChecksumError(
                f"corrupt status packet for {what} (CRC/checksum mismatch)",
                bus=self.name, servo_id=servo_id,
            )  # fmt: skip
        if result in (-1000, -1):
            raise PortLost(f"port busy during {what}", bus=self.name)
        if result in (-1001, -2, -1002, -4):
            raise PortLost(f"could not transmit {what} (result {result})", bus=self.name)
        raise CorruptPacket(
            f"{what} failed (SDK result {result})", bus=self.name, servo_id=servo_id
        )

    def _guard(self, exc: BaseException, what: str, servo_id: int | None) -> None:
        """Translate exceptions raised inside the SDK."""
        self.port.is_using = False
        self.suspect()
        if isinstance(exc, OSError):
            raise PortLost(f"serial error during {what}: {exc}", bus=self.name) from exc
        raise CorruptPacket(
            f"malformed status packet during {what} ({type(exc).__name__}: {exc})",
            bus=self.name, servo_id=servo_id,
        ) from exc  # fmt: skip

    # -- one-off transactions: a reply matched to its request --------------------------------
    @staticmethod
    def _param(packet: list[int]) -> tuple[int, int, list[int]]:
        """(ID, error byte, parameters) of a status packet."""
        raise NotImplementedError

    def _read_packet(self, servo_id: int, address: int, length: int) -> list[int]:
        raise NotImplementedError

    def _write_packet(self, servo_id: int, address: int, data: bytes) -> list[int]:
        raise NotImplementedError

    def _reject(self, what: str, servo_id: int, why: str) -> CorruptPacket:
        self.suspect()
        return CorruptPacket(f"{what}: {why}; discarded", bus=self.name, servo_id=servo_id)

    def _exchange(
        self, tx: list[int], servo_id: int, what: str, n_params: int, *, drain: bool = True
    ) -> tuple[int, list[int]]:
        """Send one instruction packet and take its status packet, checked against the request
        (see the module docstring); returns (error byte, parameters).

        Args:
            drain: after a failed one-off transaction, first wait for its late reply and drop
                it (off only inside the control tick, which has no time for it).
        """
        self._begin(drain=drain)
        try:
            rx, result, _error = self.ph.txRxPacket(self.port, tx)
        except EchoMismatch:
            self.suspect()  # the servo may answer what it heard: let it arrive, then drop it
            raise
        except (IndexError, ValueError, TypeError, OSError) as exc:
            self._guard(exc, what, servo_id)
            raise  # unreachable: _guard raises
        if result != SUCCESS:
            self._fail(result, servo_id, what)
        if rx == tx:  # (both lists: compared as they are)
            raise self._reject(
                what, servo_id,
                "the adapter echoed the request back (a half-duplex board without echo "
                "suppression): it was taken for the servo's status packet",
            )  # fmt: skip
        try:
            sid, error, params = self._param(rx)
        except IndexError as exc:
            raise self._reject(what, servo_id, f"malformed status packet ({exc})") from None
        if sid != servo_id:
            raise self._reject(what, servo_id, f"the status packet came from ID {sid}")
        if len(params) != n_params:
            raise self._reject(
                what, servo_id,
                f"the status packet carries {len(params)} parameter bytes, not {n_params} "
                "(the answer to another request)",
            )  # fmt: skip
        p = self.port
        if p.now() < p.earliest_reply(n_params + self._overhead):
            raise self._reject(
                what, servo_id,
                "a status packet arrived before the request could be answered (a late reply "
                "to an earlier request)",
            )  # fmt: skip
        try:
            trailing = p.pending_input()
        except OSError as exc:
            raise PortLost(f"serial error during {what}: {exc}", bus=self.name) from exc
        if trailing:
            raise self._reject(
                what, servo_id,
                f"{trailing} more bytes followed the status packet (the one taken may be a late "
                "reply to an earlier request, the real one behind it)",
            )  # fmt: skip
        return int(error), params

    def ping(self, servo_id: int) -> PingReply:
        raise NotImplementedError

    def read(self, servo_id: int, address: int, length: int, *, drain: bool = True) -> StatusReply:
        """Read ``length`` bytes at ``address`` from one servo; the reply is matched to the
        request (ID, length, timing, nothing after it) or raises :class:`CorruptPacket`."""
        what = f"read {length} B @ {address}"
        tx = self._read_packet(servo_id, address, length)
        error, data = self._exchange(tx, servo_id, what, length, drain=drain)
        return StatusReply(servo_id, error, bytes(data))

    def write(self, servo_id: int, address: int, data: bytes) -> int:
        """Write bytes at ``address`` and wait for the status packet (which must carry no
        parameters); returns its error byte."""
        what = f"write {len(data)} B @ {address}"
        tx = self._write_packet(servo_id, address, data)
        error, _ = self._exchange(tx, servo_id, what, 0)
        return error

    def write_no_reply(self, servo_id: int, address: int, data: bytes) -> None:
        """Write without waiting for a status packet (for Status Return Level itself)."""
        self._begin()
        try:
            result = self.ph.writeTxOnly(self.port, servo_id, address, len(data), list(data))
        except OSError as exc:
            self._guard(exc, "write", servo_id)
            raise
        self.port.is_using = False
        # A servo that does answer writes (its Status Return Level was higher than thought)
        # sends a status packet nobody waits for: let it arrive before the next read.
        self.suspect()
        if result != SUCCESS:
            self._fail(result, servo_id, f"write {len(data)} B @ {address}")

    def sync_write(self, address: int, length: int, data: Mapping[int, bytes]) -> None:
        """One Sync Write (no reply)."""
        param: list[int] = []
        for sid, chunk in data.items():
            if len(chunk) != length:
                raise ValueError(f"sync write: servo {sid} data is {len(chunk)} B, not {length}")
            param.append(sid)
            param.extend(chunk)
        self.sync_write_param(address, length, param)

    def sync_write_param(self, address: int, length: int, param: list[int]) -> None:
        """One Sync Write of ``param`` as the instruction carries it — each servo's ID followed
        by its ``length`` data bytes — so that the tick can keep one list and rewrite its data
        bytes in place (the SDK builds the packet from it: its allocations are its own)."""
        self._begin()
        try:
            result = self.ph.syncWriteTxOnly(self.port, address, length, param, len(param))
        except OSError as exc:
            self._guard(exc, "sync write", None)
            raise
        self.port.is_using = False
        if result != SUCCESS:
            self._fail(result, None, "sync write")

    def sync_read(
        self,
        address: int,
        length: int,
        ids: Sequence[int],
        *,
        fast: bool = False,
        out: GroupReadResult | None = None,
    ) -> GroupReadResult:
        """Read ``length`` bytes at ``address`` from every servo of ``ids`` (servos answer in
        this order) into ``out`` (refilled in place; a new result when None)."""
        raise NotImplementedError

    def _request(self, address: int, length: int, ids: Sequence[int], fast: bool) -> _Request:
        """The Sync Read instruction for this block and these servos, as the SDK builds it —
        built by the SDK once and kept (one per block address and kind), since it is the same
        bytes at every tick: a tick then sends it as it is instead of having the SDK build,
        checksum and (2.0) byte-stuff a new packet list."""
        cache = self._fast_requests if fast else self._requests
        req = cache.get(address)
        if req is None or req.length != length or req.ids != ids:
            req = cache[address] = _Request(self, address, length, ids, fast)
        return req

    def _send_request(self, req: _Request, ids: Sequence[int]) -> int:
        """Send a kept Sync Read instruction as the SDK's ``syncReadTx`` does (TX, then the
        reply window for ``ids``' status packets); the SDK's result code."""
        self._begin(replies=1 if req.fast else len(ids))
        p = self.port
        p.is_using = True
        p.clearPort()
        if p.writePort(req.packet) != len(req.packet):
            p.is_using = False
            return _TX_FAIL
        p.setPacketTimeout(req.reply_bytes)
        return SUCCESS

    def plan_group_read(
        self, address: int, length: int, ids: Sequence[int], one_by_one: Collection[int]
    ) -> list[int]:
        """At start-up: say how :meth:`sync_read` asks each servo.  ``one_by_one``: servos
        whose model has no Sync Read.  Returns the servos found answering a READ but not a
        Sync Read of the block (read one by one from now on).  Here: nothing to plan
        (Dynamixel 2.0 servos all have Sync Read; a 1.0 group read is one READ per servo)."""
        return []

    def reboot(self, servo_id: int) -> None:
        raise UnsupportedOperation(f"{self.protocol.value} has no reboot", bus=self.name)

    def _sdk_reboot(self, servo_id: int) -> None:
        """The SDK's reboot instruction, with its errors translated (Dynamixel 1.0 and 2.0)."""
        self._begin()
        try:
            result, _error = self.ph.reboot(self.port, servo_id)
        except (IndexError, ValueError, TypeError, OSError) as exc:
            self._guard(exc, "reboot", servo_id)
            raise
        if result != SUCCESS:
            self._fail(result, servo_id, "reboot")

    def _echo_failed(self, ids: Sequence[int], out: GroupReadResult) -> GroupReadResult:
        """A group read whose request's echo differed from it: the servos heard something
        else, so no answer is taken (each one missing, the read counted corrupt)."""
        self.suspect()
        out.missing.extend(ids)
        out.corrupt += 1
        out.silent = False
        return out

    # -- shared receive loop ----------------------------------------------------------------
    def _collect(
        self, ids: Sequence[int], length: int, rx: Callable[[], Any], out: GroupReadResult
    ) -> GroupReadResult:
        """Read status packets into ``out`` until every ID answered or the window closed.

        Servos answer in the order of ``ids``; a packet from the k-th servo that is complete
        before k+1 packets could have crossed the wire is a late answer to an earlier request.
        Two different packets from one ID in one read make that ID missing (corrupt): one is
        another servo's answer under a corrupt ID byte, or a late one, and nothing tells which;
        and the n-th packet of a read (corrupt ones counted) cannot come from a servo before
        the n-th in ``ids``, so such a packet is corrupt too.  A healthy read allocates nothing
        here: each answer is kept in ``out`` as the SDK's packet (:class:`GroupReadResult`).
        """
        where = self._where  # ID → its turn (−1: not asked), reset before returning
        for turn, sid in enumerate(ids):
            where[sid] = turn
        try:
            self._receive(ids, length, rx, out, where)
        finally:
            for sid in ids:
                where[sid] = -1
        self.port.is_using = False
        if out.count < len(ids):
            for sid in ids:
                if not out.has(sid):
                    out.missing.append(sid)
        return out

    def _receive(
        self,
        ids: Sequence[int],
        length: int,
        rx: Callable[[], Any],
        out: GroupReadResult,
        where: list[int],
    ) -> None:
        """:meth:`_collect`'s receive loop (``where``: each asked ID's turn)."""
        n = len(ids)
        wanted = n  # asked servos without a valid answer yet
        conflicted: set[int] | None = None  # IDs with two different answers (never taken)
        ahead: set[int] | None = None  # IDs taken before as many answers as their turn came
        received = 0  # answers so far from asked servos, valid or corrupt
        latest = -1  # the latest turn taken
        per_packet = length + self._overhead
        id_at, error_at, data_at = self._id_at, self._error_at, self._data_at
        tries = 4 * n + 8  # packets at most (a while: a range would be two objects a read)
        while tries:
            tries -= 1
            if not wanted:
                break
            try:
                packet, result = rx()
            except (IndexError, ValueError, TypeError) as exc:
                self.port.is_using = False
                out.corrupt += 1
                out.silent = False
                del exc
                continue
            except OSError as exc:
                self._guard(exc, "sync read", None)
                raise
            if result in (_TIMEOUT, _FT_TIMEOUT):
                break
            if result != SUCCESS:
                out.corrupt += 1
                received += 1
                out.silent = False
                if self.port.packet_timeout == 0:  # the window closed on a partial packet
                    break
                continue
            sid = packet[id_at]
            p = where[sid] if 0 <= sid < 256 else -1
            if p < 0 or self._n_params(packet) != length or (conflicted and sid in conflicted):
                out.stray += 1
                continue
            now = self.port.getCurrentTime() / 1000.0
            if now < self.port.earliest_reply(per_packet * (p + 1)):
                # Complete before its servo's turn could have crossed the wire: a late reply to
                # an earlier transaction, not a turn of this read (it counts as none).
                out.stray += 1
                continue
            err = packet[error_at]
            if p < received:
                # The n-th answer of a read comes from the n-th asked servo or a later one
                # (the ones before it each sent one already, valid or not): this is another
                # servo's answer under a corrupt ID byte that the checksum passed — unless
                # its ID's answer was taken ahead of its place (the servos before it taken
                # for silent): then that one may be a late copy, and neither is taken.
                if (
                    ahead
                    and sid in ahead
                    and out.has(sid)
                    and not out.same(sid, err, packet, data_at)
                ):
                    out.drop(sid)
                    if conflicted is None:
                        conflicted = set()
                    conflicted.add(sid)
                out.corrupt += 1
                out.silent = False
                received += 1
                continue
            received += 1
            if out.has(sid):
                if out.same(sid, err, packet, data_at):
                    out.stray += 1  # the same answer twice: no doubt about its value
                    continue
                # Two different answers from one ID in one read: one of them is another
                # servo's answer relabelled (a corrupt ID byte that an 8-bit checksum passes)
                # or a late answer; nothing says which, so neither is taken.
                out.drop(sid)
                if conflicted is None:
                    conflicted = set()
                conflicted.add(sid)
                out.corrupt += 1
                out.silent = False
                continue
            if p < latest:
                # A servo answers only after the ones before it in the list: packets taken so
                # far from servos *after* this one came out of turn, so they were late answers
                # to an earlier request.  Drop them and wait for their real answers.
                for other in ids:
                    if where[other] > p and out.has(other):
                        out.drop(other)
                        wanted += 1
                        out.stray += 1
            latest = p
            wanted -= 1
            if p >= received:  # taken ahead of its place: the servos before it silent so far
                if ahead is None:
                    ahead = set()
                ahead.add(sid)
            out.take(sid, err, packet, data_at)


class Dxl2Wire(Wire):
    """Dynamixel Protocol 2.0 through ``dynamixel_sdk.Protocol2PacketHandler``."""

    protocol = Protocol.DYNAMIXEL_2
    _overhead = 11
    sdk_fast_flag = True
    _id_at, _error_at, _data_at = 4, 8, 9

    def __init__(self, port: DynamixelPort, name: str) -> None:
        super().__init__(port, name)
        self.ph = dynamixel_sdk.Protocol2PacketHandler()
        self._rx = partial(self.ph.rxPacket, self.port, False)  # made once: a tick's receive

    @staticmethod
    def _n_params(packet: list[int]) -> int:
        """How many parameter bytes a 2.0 status packet carries."""
        return min((packet[5] | packet[6] << 8) - 4, len(packet) - 11)

    def ping(self, servo_id: int) -> PingReply:
        """Ping; the reply carries model number and firmware (the SDK's ``ping`` drops it).
        A ping is matched by ID and its three parameters; it does not wait out a suspect
        line first (a late reply of the same servo only proves it is there)."""
        tx = [0] * 10
        tx[4], tx[5], tx[6], tx[7] = servo_id, 3, 0, dynamixel_sdk.INST_PING
        error, p = self._exchange(tx, servo_id, "ping", 3, drain=False)
        return PingReply(servo_id, p[0] | p[1] << 8, p[2], error)

    def reboot(self, servo_id: int) -> None:
        """Reboot (instruction 0x08): clears a hardware-error shutdown."""
        self._sdk_reboot(servo_id)

    @staticmethod
    def _param(packet: list[int]) -> tuple[int, int, list[int]]:
        n = (packet[5] | packet[6] << 8) - 4  # Length = instruction + error + params + CRC
        if n < 0:  # no error byte: what sits at [8] is the CRC
            raise IndexError(f"status Length {n + 4} < 4 has no error byte")
        return packet[4], packet[8], packet[9 : 9 + n]

    # dynamixel_sdk's Protocol 2.0 packet buffers: TXPACKET_MAX_LEN = RXPACKET_MAX_LEN = 1024 B
    # (before byte stuffing); a READ's reply is 11 + n bytes, a WRITE's packet 12 + n.
    _PACKET_MAX = 1024
    _ADDRESS_MAX = 0xFFFF  # two address bytes

    def _read_packet(self, servo_id: int, address: int, length: int) -> list[int]:
        self._check_span(servo_id, address, length, 11)  # the reply: header … ERR … CRC
        tx = [0] * 14
        tx[4], tx[5], tx[6], tx[7] = servo_id, 7, 0, dynamixel_sdk.INST_READ
        tx[8], tx[9], tx[10], tx[11] = address & 0xFF, address >> 8, length & 0xFF, length >> 8
        return tx

    def _write_packet(self, servo_id: int, address: int, data: bytes) -> list[int]:
        n = len(data)
        self._check_span(servo_id, address, n, 12)  # header, ID, LEN, INST, ADDR, …, CRC
        tx = [0] * (n + 12)
        tx[4], tx[5], tx[6] = servo_id, (n + 5) & 0xFF, (n + 5) >> 8
        tx[7] = dynamixel_sdk.INST_WRITE
        tx[8], tx[9] = address & 0xFF, address >> 8
        tx[10 : 10 + n] = data
        return tx

    def sync_read(
        self,
        address: int,
        length: int,
        ids: Sequence[int],
        *,
        fast: bool = False,
        out: GroupReadResult | None = None,
    ) -> GroupReadResult:
        """Sync Read (one status packet per servo) or Fast Sync Read (one packet for all),
        into ``out`` (refilled in place; new when None); the instruction is built by the SDK
        once per block and servo list (:meth:`~Wire._request`)."""
        if out is None:
            out = GroupReadResult(ids)
        out.reset(length)
        req = self._request(address, length, ids, fast)
        try:
            result = self._send_request(req, ids)
        except EchoMismatch:
            return self._echo_failed(ids, out)
        except OSError as exc:
            self._guard(exc, "sync read", None)
            raise
        if result != SUCCESS:
            self._fail(result, None, "sync read")
        if not fast:
            return self._collect(ids, length, self._rx, out)
        return self._fast_rx(ids, length, out)

    def _fast_rx(self, ids: Sequence[int], length: int, out: GroupReadResult) -> GroupReadResult:
        n = len(ids)
        tries = n + 4
        while tries:
            tries -= 1
            try:
                packet, result = self.ph.rxPacket(self.port, True)
            except (IndexError, ValueError, TypeError):
                out.corrupt += 1
                out.silent = False
                continue
            except OSError as exc:
                self._guard(exc, "fast sync read", None)
                raise
            if result in (_TIMEOUT, _FT_TIMEOUT):
                break
            if result != SUCCESS:
                # A truncated or corrupt combined reply is dropped whole.  (Its leading chunks
                # may pass their cumulative CRC, but it may be a late reply to an earlier
                # request: nothing in it says which, so nothing in it is trusted.)
                out.corrupt += 1
                out.silent = False
                break
            if packet[4] != BROADCAST:  # a stray unicast status packet: skip it
                out.stray += 1
                continue
            whole = 8 + n * (length + 4)
            if self.port.getCurrentTime() / 1000.0 < self.port.earliest_reply(whole):
                out.stray += 1  # a late Fast Sync Read reply to an earlier request
                continue
            self._fast_chunks(packet, ids, length, out)
            break
        self.port.is_using = False
        if out.count < n:
            for sid in ids:
                if not out.has(sid):
                    out.missing.append(sid)
        return out

    def _fast_chunks(
        self, packet: list[int], ids: Sequence[int], length: int, out: GroupReadResult
    ) -> None:
        """The servos' chunks of one Fast Sync Read status packet into ``out`` — all of them,
        or none when one names a servo not asked or asked twice (then the packet is stray)."""
        total = packet[5] | packet[6] << 8  # INST + n·(ERR+ID+data+CRC)
        step = length + 4
        if (total - 1) % step:
            out.corrupt += 1
            return
        # The first servo sets the Length for all n servos asked (e-Manual, Fast Sync Read): a
        # whole reply for another count is not this read's (a late one of an earlier read).
        if total != 1 + len(ids) * step:
            out.stray += 1
            return
        where = self._where
        for turn, sid in enumerate(ids):
            where[sid] = turn
        try:
            first = 8  # the first chunk's ERR (the packet's body runs to 7 + total)
            end = 7 + total  # chunks start below it (the body is packet[8 : 7 + total])
            at = first
            while at < end:
                sid = packet[at + 1]
                if where[sid] < 0 or out.has(sid):
                    out.stray += 1
                    for other in ids:
                        out.drop(other)
                    return
                out.take(sid, packet[at], packet, at + 2)
                at += step
        finally:
            for sid in ids:
                where[sid] = -1


class _OneByteFamilyWire(Wire):
    """Dynamixel 1.0 and Feetech: ``FF FF ID LEN ERR P… CHK`` status packets."""

    @staticmethod
    def _param(packet: list[int]) -> tuple[int, int, list[int]]:
        n = packet[3] - 2  # Length = error + params + checksum
        if n < 0:  # no error byte: what sits at [4] is the checksum
            raise IndexError(f"status Length {n + 2} < 2 has no error byte")
        return packet[2], packet[4], packet[5 : 5 + n]

    def ping(self, servo_id: int) -> PingReply:
        """PING, then READ the model number (and firmware) — decoding the bytes ourselves,
        not through scservo-sdk's endianness global."""
        tx = [0] * 6
        tx[2], tx[3], tx[4] = servo_id, 2, 1
        error, _ = self._exchange(tx, servo_id, "ping", 0, drain=False)
        model, firmware, raw = self._identify(servo_id)
        return PingReply(servo_id, model, firmware, error, raw)

    # The SDKs' packet buffers (dynamixel_sdk Protocol 1.0 and scservo_sdk: TXPACKET_MAX_LEN =
    # RXPACKET_MAX_LEN = 250 B), tighter than the one-byte Length field: a READ's reply is
    # 6 + n bytes, a WRITE's packet 7 + n.
    _PACKET_MAX = 250
    _ADDRESS_MAX = 0xFF  # one address byte

    def _read_packet(self, servo_id: int, address: int, length: int) -> list[int]:
        self._check_span(servo_id, address, length, 6)  # the reply: FF FF ID LEN ERR … CHK
        tx = [0] * 8
        tx[2], tx[3], tx[4], tx[5], tx[6] = servo_id, 4, 2, address, length  # INST_READ
        return tx

    def _write_packet(self, servo_id: int, address: int, data: bytes) -> list[int]:
        n = len(data)
        self._check_span(servo_id, address, n, 7)  # FF FF ID LEN INST ADDR … CHK
        tx = [0] * (n + 7)
        tx[2], tx[3], tx[4], tx[5] = servo_id, n + 3, 3, address  # INST_WRITE
        tx[6 : 6 + n] = data
        return tx

    def _identify(self, servo_id: int) -> tuple[int, int, bytes]:
        raise NotImplementedError

    def _read_each(
        self, address: int, length: int, ids: Sequence[int], out: GroupReadResult
    ) -> None:
        """A group read as one READ per servo (no Sync Read): replies and failures into
        ``out`` (``missing`` appended in the order of ``ids``)."""
        for sid in ids:
            try:
                out.take_reply(self.read(sid, address, length, drain=False))
            except BusTimeout as exc:
                out.missing.append(sid)
                if exc.incomplete:  # it answered, too late or cut off: not a silent servo
                    out.corrupt += 1
                    out.silent = False
            except CorruptPacket:
                out.missing.append(sid)
                out.corrupt += 1
                out.silent = False


class Dxl1Wire(_OneByteFamilyWire):
    """Dynamixel Protocol 1.0 (AX, MX in 1.0) through ``Protocol1PacketHandler``.
    There is no Sync Read in 1.0: a group read is one READ per servo."""

    protocol = Protocol.DYNAMIXEL_1

    def __init__(self, port: DynamixelPort, name: str) -> None:
        super().__init__(port, name)
        self.ph = dynamixel_sdk.Protocol1PacketHandler()

    def _identify(self, servo_id: int) -> tuple[int, int, bytes]:
        r = self.read(servo_id, 0, 3)  # Model Number (2, LE) + Firmware Version
        return r.data[0] | r.data[1] << 8, r.data[2], r.data[0:2]

    def sync_read(
        self,
        address: int,
        length: int,
        ids: Sequence[int],
        *,
        fast: bool = False,
        out: GroupReadResult | None = None,
    ) -> GroupReadResult:
        """One READ per servo (Protocol 1.0 has no Sync Read), into ``out``."""
        if out is None:
            out = GroupReadResult(ids)
        out.reset(length)
        self._read_each(address, length, ids, out)
        return out

    def reboot(self, servo_id: int) -> None:
        """Reboot (0x08; MX ≥ V40/41 and X servos switched to 1.0 only — the AX-12A answers it
        with Instruction Error, so the bus never sends it on this family: it releases the
        alarm with ``clear_alarm`` instead, :mod:`.bus_recovery`)."""
        self._sdk_reboot(servo_id)


class FeetechWire(_OneByteFamilyWire):
    """Feetech SCS/STS through ``scservo_sdk``'s packet handler.  The handler is constructed
    directly (``scservo_sdk.PacketHandler(end)`` would set the module-global endianness).

    Sync Read exists "for some servos" (Feetech): the STS answers it, the SCS series does not
    (:attr:`~.models.Capabilities.sync_read`).  A group read asks the servos in
    :attr:`read_one_by_one` with one READ each, the others with one Sync Read.
    """

    protocol = Protocol.FEETECH
    SYNC_READ_TRIES = 3
    """Sync Reads of it alone a servo must miss at start-up, while answering a READ, to be read
    one by one (one lost reply is not a missing instruction)."""

    def __init__(self, port: FeetechPort, name: str) -> None:
        super().__init__(port, name)
        self.ph = scservo_sdk.protocol_packet_handler()
        self._rx = partial(self.ph.rxPacket, self.port)  # made once: a tick's receive
        self.read_one_by_one: frozenset[int] = frozenset()
        """IDs a group read asks with one READ each (:meth:`plan_group_read`)."""

    def reboot(self, servo_id: int) -> None:
        """Restart (instruction 0x08), which the servo does not answer: sent, not awaited."""
        tx = [0xFF, 0xFF, servo_id, 2, 0x08, 0]
        tx[5] = ~(servo_id + 2 + 0x08) & 0xFF
        self.port.is_using = False
        try:
            self.port.discard_input()
            sent = self.port.writePort(tx)
        except OSError as exc:  # pyserial's, from an unplugged adapter: a lost port
            self._guard(exc, "restart", servo_id)
            raise
        if sent != len(tx):
            raise PortLost("could not send restart", bus=self.name)
        self.port.is_using = False

    def _identify(self, servo_id: int) -> tuple[int, int, bytes]:
        """Model number as little-endian (STS); SCS stores it big-endian, so the raw bytes go
        along and the bus decodes them with the configured model's byte order."""
        r = self.read(servo_id, 0, 5)  # FW major, FW minor, (2), Model Number (2)
        return r.data[3] | r.data[4] << 8, r.data[0] * 100 + r.data[1], r.data[3:5]

    def plan_group_read(
        self, address: int, length: int, ids: Sequence[int], one_by_one: Collection[int]
    ) -> list[int]:
        """Read ``one_by_one`` (models without Sync Read) with one READ each.  Of the others, a
        servo missing from a Sync Read of them all is asked alone, by Sync Read, up to
        :data:`SYNC_READ_TRIES` times (a missing servo shifts the answers of those after it,
        and one reply can be lost): one that never answers it while it answers a READ is read
        one by one too, and returned."""
        self.read_one_by_one = frozenset(one_by_one)
        group = [i for i in ids if i not in self.read_one_by_one]
        if not group:
            return []
        missing = self._sync_read(address, length, group).missing
        found = []
        for sid in missing:
            tries = range(self.SYNC_READ_TRIES)
            if any(sid in self._sync_read(address, length, [sid]).replies for _ in tries):
                continue
            try:
                self.read(sid, address, length)
            except (BusTimeout, CorruptPacket):
                continue  # silent to a READ as well: not a Sync Read matter (the tick says)
            found.append(sid)
        self.read_one_by_one |= frozenset(found)
        return found

    def sync_read(
        self,
        address: int,
        length: int,
        ids: Sequence[int],
        *,
        fast: bool = False,
        out: GroupReadResult | None = None,
    ) -> GroupReadResult:
        """Read ``length`` bytes at ``address`` from every servo of ``ids`` into ``out``
        (refilled in place; new when None): one Sync Read for those that answer it, one READ
        each for :attr:`read_one_by_one`."""
        if out is None:
            out = GroupReadResult(ids)
        if not self.read_one_by_one:
            return self._sync_read(address, length, ids, out)
        return self._mixed_read(address, length, ids, out)

    def _mixed_read(
        self, address: int, length: int, ids: Sequence[int], out: GroupReadResult
    ) -> GroupReadResult:
        """:meth:`sync_read` of a group with servos read one by one (apart from it: its
        comprehensions would make every group read allocate)."""
        group = [i for i in ids if i not in self.read_one_by_one]
        if group:
            self._sync_read(address, length, group, out)
        else:
            out.reset(length)
        self._read_each(address, length, [i for i in ids if i in self.read_one_by_one], out)
        out.missing[:] = [i for i in ids if not out.has(i)]
        return out

    def _sync_read(
        self,
        address: int,
        length: int,
        ids: Sequence[int],
        out: GroupReadResult | None = None,
    ) -> GroupReadResult:
        """Feetech Sync Read (0x82): one status packet per servo, in ID order, into ``out``;
        the instruction is built by the SDK once per block and servo list
        (:meth:`~Wire._request`)."""
        if out is None:
            out = GroupReadResult(ids)
        out.reset(length)
        req = self._request(address, length, ids, False)
        try:
            result = self._send_request(req, ids)
        except EchoMismatch:
            return self._echo_failed(ids, out)
        except OSError as exc:
            self._guard(exc, "sync read", None)
            raise
        if result != SUCCESS:
            self._fail(result, None, "sync read")
        return self._collect(ids, length, self._rx, out)
