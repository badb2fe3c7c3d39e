"""The servo side of Dynamixel Protocol 2.0: what each instruction does and who answers.

Rules from the e-Manual (PROTOCOL.md §1): Ping always answers (broadcast: every servo, in ID
order); Read / Write need Status Return Level ≥ 1 / 2; broadcast answers only Ping and the
Sync/Bulk reads; a Sync/Bulk Read answers one status packet per servo in request order, each
after its own Return Delay Time; Fast Sync/Bulk Read answers one packet (ID 0xFE) whose parts
the servos append in turn, each with a cumulative CRC, no stuffing, one Return Delay Time.
"""

from __future__ import annotations

from collections.abc import Sequence

from .control_table import WriteRefusal
from .dxl2_packet import BROADCAST_ID, Instruction2, crc16, status_packet, unstuff
from .reply import Reply
from .servo import SimServo

__all__ = ["ERROR_CODES", "handle_packet2"]

RESULT_FAIL = 0x01
INSTRUCTION_ERROR = 0x02
CRC_ERROR = 0x03
DATA_RANGE = 0x04
DATA_LENGTH = 0x05
DATA_LIMIT = 0x06
ACCESS_ERROR = 0x07

ERROR_CODES = {
    WriteRefusal.ACCESS: ACCESS_ERROR,
    WriteRefusal.LENGTH: DATA_LENGTH,
    WriteRefusal.RANGE: DATA_RANGE,
    WriteRefusal.LIMIT: DATA_LIMIT,
}
CLEAR_KEY = b"\x01\x44\x58\x4c\x22"


def _err(servo: SimServo, number: int = 0) -> int:
    return number | (0x80 if servo.alert else 0)


def _u16(data: bytes, i: int) -> int:
    return data[i] | (data[i + 1] << 8)


def _status(servo: SimServo, number: int = 0, params: bytes = b"") -> Reply:
    return Reply(servo.id, status_packet(servo.id, _err(servo, number), params), servo.return_delay)


def handle_packet2(raw: bytes, servos: Sequence[SimServo], t: float) -> list[Reply]:
    """Execute one received Protocol 2.0 packet at time ``t`` [s]; return the replies in order.

    Args:
        raw: The whole packet as received (still stuffed, CRC included).
        servos: The Protocol 2.0 servos that are powered and booted.
        t: Time the last byte arrived [s].
    """
    packet_id = raw[4]
    unicast = [s for s in servos if s.id == packet_id]
    received = crc16(raw[:-2])
    if received != raw[-2] | (raw[-1] << 8):
        return [_status(s, CRC_ERROR) for s in unicast if s.status_level == 2]
    body = unstuff(raw[7:-2])
    inst, params = body[0], body[1:]
    broadcast = packet_id == BROADCAST_ID
    for s in servos if broadcast else unicast:
        s.firmware.update(t)
        s.firmware.note_packet(t)
    if inst in (
        Instruction2.SYNC_READ,
        Instruction2.FAST_SYNC_READ,
        Instruction2.BULK_READ,
        Instruction2.FAST_BULK_READ,
    ):
        return _group_read(inst, params, servos, broadcast) if broadcast else []
    if inst == Instruction2.SYNC_WRITE:
        if broadcast and len(params) >= 4:
            _sync_write(params, servos, t)
        return []
    if inst == Instruction2.BULK_WRITE:
        if broadcast:
            _bulk_write(params, servos, t)
        return []
    if inst == Instruction2.PING:
        targets = sorted(servos, key=lambda s: s.id) if broadcast else unicast
        return [_ping(s) for s in targets]
    out: list[Reply] = []
    for s in servos if broadcast else unicast:
        reply = _single(s, inst, params, broadcast, t)
        if reply is not None and not broadcast:
            out.append(reply)
    return out


def _ping(s: SimServo) -> Reply:
    model = s.table.get(s.names.model_number)
    fw = s.table.get(s.names.firmware)
    return _status(s, 0, bytes([model & 0xFF, model >> 8, fw & 0xFF]))


def _single(s: SimServo, inst: int, params: bytes, broadcast: bool, t: float) -> Reply | None:
    level = s.status_level
    if inst == Instruction2.READ:
        if broadcast or level < 1:
            return None
        if len(params) != 4:
            return _status(s, DATA_LENGTH)
        data = s.read(_u16(params, 0), _u16(params, 2))
        return _status(s, ACCESS_ERROR) if data is None else _status(s, 0, data)
    if inst in (Instruction2.WRITE, Instruction2.REG_WRITE):
        if len(params) < 3:
            code = DATA_LENGTH
        else:
            address, data = _u16(params, 0), bytes(params[2:])
            if inst == Instruction2.WRITE:
                refusal = s.write(address, data, t)
            else:
                refusal = s.reg_write(address, data)
            code = 0 if refusal is None else ERROR_CODES[refusal]
        return _status(s, code) if level == 2 else None
    if inst == Instruction2.ACTION:
        done = s.action(t)
        return _status(s, 0 if done else INSTRUCTION_ERROR) if level == 2 else None
    if inst == Instruction2.REBOOT:
        reply = _status(s) if level == 2 else None
        s.reboot(t)
        return reply
    if inst == Instruction2.FACTORY_RESET:
        option = params[0] if params else -1
        if broadcast and option == 0xFF:
            return None  # refused on broadcast since FW 42
        if option not in (0x01, 0x02, 0xFF):
            return _status(s, DATA_RANGE) if level == 2 else None
        reply = _status(s) if level == 2 else None
        s.factory_reset(option, t)
        return reply
    if inst == Instruction2.CLEAR:
        if bytes(params) != CLEAR_KEY:
            return _status(s, DATA_RANGE) if level == 2 else None
        s.firmware.publish(force=True)
        if s.table.get("Moving"):
            return _status(s, RESULT_FAIL) if level == 2 else None
        s.firmware.clear_turns()
        return _status(s) if level == 2 else None
    return _status(s, INSTRUCTION_ERROR) if level == 2 else None


def _group_read(
    inst: int, params: bytes, servos: Sequence[SimServo], broadcast: bool
) -> list[Reply]:
    by_id = {s.id: s for s in servos}
    requests: list[tuple[int, int, int]] = []
    if inst in (Instruction2.SYNC_READ, Instruction2.FAST_SYNC_READ):
        if len(params) < 5:
            return []
        address, length = _u16(params, 0), _u16(params, 2)
        requests = [(i, address, length) for i in params[4:]]
    else:
        if len(params) % 5:
            return []
        requests = [
            (params[k], _u16(params, k + 1), _u16(params, k + 3)) for k in range(0, len(params), 5)
        ]
    fast = inst in (Instruction2.FAST_SYNC_READ, Instruction2.FAST_BULK_READ)
    if fast:
        return _fast_read(requests, by_id)
    out: list[Reply] = []
    for servo_id, address, length in requests:
        s = by_id.get(servo_id)
        if s is None or s.status_level < 1:
            continue
        data = s.read(address, length)
        out.append(_status(s, ACCESS_ERROR) if data is None else _status(s, 0, data))
    return out


def _fast_read(requests: list[tuple[int, int, int]], by_id: dict[int, SimServo]) -> list[Reply]:
    """The Fast Sync/Bulk Read packet, cut into the parts each servo transmits."""
    length = 1 + sum(n + 4 for _, _, n in requests)
    header = b"\xff\xff\xfd\x00" + bytes([BROADCAST_ID, length & 0xFF, length >> 8, 0x55])
    out: list[Reply] = []
    sent = bytearray()
    crc = 0
    for index, (servo_id, address, n) in enumerate(requests):
        s = by_id.get(servo_id)
        if s is None or s.status_level < 1:
            continue
        data = s.read(address, n)
        number = ACCESS_ERROR if data is None else 0
        section = bytes([_err(s, number), servo_id]) + (data if data is not None else bytes(n))
        part = bytearray()
        if not sent:
            part += header
            crc = crc16(header)
        crc = crc16(section, crc)
        part += section + bytes([crc & 0xFF, crc >> 8])
        crc = crc16(part[-2:], crc)
        sent += part
        # Only the servo that opens the packet waits its Return Delay Time.
        gap = s.return_delay if len(sent) == len(part) else 0.0
        out.append(Reply(servo_id, bytes(part), gap, kind="fast_part" if index else "status"))
    return out


def _sync_write(params: bytes, servos: Sequence[SimServo], t: float) -> None:
    address, length = _u16(params, 0), _u16(params, 2)
    by_id = {s.id: s for s in servos}
    block = 1 + length
    for k in range(4, len(params) - block + 1, block):
        s = by_id.get(params[k])
        if s is not None:
            s.write(address, bytes(params[k + 1 : k + block]), t)


def _bulk_write(params: bytes, servos: Sequence[SimServo], t: float) -> None:
    by_id = {s.id: s for s in servos}
    k = 0
    while k + 5 <= len(params):
        servo_id, address, length = params[k], _u16(params, k + 1), _u16(params, k + 3)
        data = bytes(params[k + 5 : k + 5 + length])
        k += 5 + length
        s = by_id.get(servo_id)
        if s is not None and len(data) == length:
            s.write(address, data, t)
