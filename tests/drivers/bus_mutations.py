"""A byte-level fault layer on the simulator's side of the line: mutations of what servos send.

:class:`MutatingFaults` is a :class:`~motiond.sim_backend.FaultInjector` whose per-reply hook
rewrites the bytes of each status packet by a schedule (bit flips at any offset — header, ID,
length, error, data, CRC/checksum —, truncation, random bytes inserted, the packet duplicated,
garbage before it, the packet dropped), after the simulator's wire-time model placed it. It
also records, for each tick, the Present Position every servo really sent (its control table
at the moment it answered) — the oracle of what the drivers may report — and which servos a
mutation *cannot* be told from a real answer for: a mutated stream that still holds a packet
with a valid checksum (CRC-16 on Dynamixel 2.0; the 8-bit sum on 1.0 and Feetech, which two
compensating bit flips pass) and other bytes than the genuine one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Literal

from motiond.sim_backend import FaultInjector
from motiond.sim_backend.bus import SimulatedBus
from motiond.sim_backend.dxl2_packet import crc16
from motiond.sim_backend.reply import Reply

__all__ = ["MutatingFaults", "Mutation"]

Op = Literal["flip", "truncate", "insert", "duplicate", "garbage", "drop", "reid", "compensate"]


@dataclass(frozen=True)
class Mutation:
    """What happens to one status packet.

    Attributes:
        op: the kind of damage.
        offset: where (taken modulo the packet's length).
        mask: ``flip``: the bits flipped (1..255).
        junk: ``insert``/``garbage``: the bytes put on the line.
        second: ``flip``: a second (offset, mask) in the same packet (two flips can cancel in an
            8-bit checksum).

    Two forgeries an 8-bit checksum cannot see (Protocol 1.0 / Feetech framing only):
    ``reid`` gives the packet the ID ``mask`` and fixes the checksum; ``compensate`` adds 1 to
    the data byte at ``offset`` (from the first parameter) and subtracts 1 from the next.
    """

    op: Op
    offset: int = 0
    mask: int = 1
    junk: bytes = b""
    second: tuple[int, int] | None = None

    def apply(self, r: Reply) -> list[Reply]:
        data = bytearray(r.data)
        n = len(data)
        if self.op == "drop" or n == 0:
            return [] if self.op == "drop" else [r]
        k = self.offset % n
        if self.op == "flip":
            data[k] ^= self.mask
            if self.second is not None:
                data[self.second[0] % n] ^= self.second[1]
            return [replace(r, data=bytes(data))]
        if self.op == "reid":
            data[2] = self.mask
            data[-1] = (~sum(data[2:-1])) & 0xFF
            return [replace(r, data=bytes(data))]
        if self.op == "compensate":
            k = 5 + self.offset % max(1, n - 7)
            data[k] = (data[k] + 1) & 0xFF
            data[k + 1] = (data[k + 1] - 1) & 0xFF
            return [replace(r, data=bytes(data))]
        if self.op == "truncate":
            return [replace(r, data=bytes(data[:k]))]
        if self.op == "insert":
            return [replace(r, data=bytes(data[:k]) + self.junk + bytes(data[k:]))]
        if self.op == "duplicate":
            return [r, replace(r, gap=0.0)]
        # garbage: bytes on the line before the packet
        return [Reply(r.servo_id, self.junk, r.gap, kind="garbage"), replace(r, gap=0.0)]


def _valid_packets(stream: bytes, protocol: int) -> list[tuple[int, bytes]]:
    """(ID, packet bytes) of every packet in ``stream`` whose checksum is valid."""
    out: list[tuple[int, bytes]] = []
    for i in range(len(stream)):
        if protocol == 2:
            if stream[i : i + 4] != b"\xff\xff\xfd\x00" or i + 7 > len(stream):
                continue
            length = stream[i + 5] | stream[i + 6] << 8
            end = i + 7 + length
            if length < 3 or end > len(stream):
                continue
            packet = stream[i:end]
            if crc16(packet[:-2]) == (packet[-2] | packet[-1] << 8):
                out.append((packet[4], packet))
        else:
            if stream[i : i + 2] != b"\xff\xff" or i + 4 > len(stream):
                continue
            length = stream[i + 3]
            end = i + 4 + length
            if length < 2 or end > len(stream):
                continue
            packet = stream[i:end]
            if (~sum(packet[2:-1])) & 0xFF == packet[-1]:
                out.append((packet[2], packet))
    return out


@dataclass
class TickRecord:
    """One tick as the servos saw it."""

    sent: dict[int, set[int]] = field(default_factory=dict)  # ID → Present Position raw values
    undetectable: set[int] = field(default_factory=set)  # IDs a valid-looking forgery names
    mutated: int = 0


class MutatingFaults(FaultInjector):
    """Mutates status packets by :meth:`start_tick`'s schedule and records the truth.

    Args:
        protocol: 2 (Dynamixel 2.0) or 1 (Dynamixel 1.0 and Feetech framing).
    """

    def __init__(self, protocol: int) -> None:
        super().__init__()
        self.protocol = protocol
        self.schedule: list[Mutation | None] = []
        self.tick = TickRecord()
        self.ticks: list[TickRecord] = []

    def start_tick(self, schedule: Sequence[Mutation | None]) -> TickRecord:
        """Use ``schedule`` for this tick's status packets, one entry each, in order (None:
        unharmed; past its end every packet is unharmed)."""
        self.schedule = list(schedule)
        self.tick = TickRecord()
        self.ticks.append(self.tick)
        return self.tick

    def transform(self, bus: SimulatedBus, replies: list[Reply], t: float) -> list[Reply]:
        replies = super().transform(bus, replies, t)
        for s in bus.servos:  # the tables were just published for these replies
            if any(r.servo_id in (s.id, 0xFE) for r in replies):
                raw = s.table.get(s.names.present_position)
                self.tick.sent.setdefault(s.id, set()).add(raw)
        out: list[Reply] = []
        carry = 0.0  # line time of lost bytes: the servos after them still answer on time
        assigned = [(r, self.schedule.pop(0) if self.schedule else None) for r in replies]
        harmless = ("duplicate", "garbage", "reid")
        gone = {r.servo_id for r, m in assigned if m is not None and m.op not in harmless}
        for r, mutation in assigned:
            damaged = [r] if mutation is None else mutation.apply(r)
            if mutation is not None:
                self.tick.mutated += 1
                stream = b"".join(x.data for x in damaged)
                # "reid" is another servo's real answer under this ID: the drivers can tell
                # (two answers from one ID; one out of turn) — unless the named servo's own
                # answer was lost or damaged on the line: then nothing in the read may be
                # inconsistent (8-bit checksum only: on 2.0 the CRC refuses the relabelling).
                if mutation.op == "reid":
                    if self.protocol == 1 and mutation.mask in gone:
                        self.tick.undetectable.add(mutation.mask)
                else:
                    for sid, packet in _valid_packets(stream, self.protocol):
                        if packet not in r.data:
                            self.tick.undetectable.add(sid)
            if damaged and carry:
                damaged[0] = replace(damaged[0], gap=damaged[0].gap + carry)
                carry = 0.0
            lost = len(r.data) - sum(len(x.data) for x in damaged)
            if not damaged:
                carry += r.gap
            if lost > 0:
                carry += lost * bus.byte_time
            out.extend(damaged)
        return out
