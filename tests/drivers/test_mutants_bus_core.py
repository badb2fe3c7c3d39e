"""A scan pings every ID a servo may have, and only those (ServoBus.scan; the mutation run of
seed 23 changed bus_core.py's own default, which ServoBus never uses: tests/bench/
mutation_run.py EQUIVALENT).

Oracle: the e-Manual's ID range — 0..252 are servo IDs; 253 (0xFD) is reserved (it is the
third header byte of Protocol 2.0) and 254 is the broadcast ID — counted on the simulated
line, whose parser sees each instruction packet.
"""

from __future__ import annotations

from .conftest import build_rig

PING = 0x01  # Protocol 2.0 instruction


def test_a_scan_pings_ids_0_to_252_once_each() -> None:
    rig = build_rig("XL330-M288", 2)
    seen: list[int] = []
    dispatch = rig.sim._dispatch

    def spy(packet: bytes, protocol: int, t: float) -> None:
        if packet[7] == PING:  # FF FF FD 00 ID LEN_L LEN_H INST
            seen.append(packet[4])
        dispatch(packet, protocol, t)

    rig.sim._dispatch = spy  # type: ignore[method-assign]
    found = rig.bus.scan()
    assert sorted(r.servo_id for r in found) == [1, 2]
    assert seen == list(range(253))
