"""Property tests of the simulator's codecs against the SDKs' own routines (the oracle)."""

from __future__ import annotations

import dynamixel_sdk as dxl
import scservo_sdk as scs
from hypothesis import given
from hypothesis import strategies as st

from motiond.sim_backend.control_table import Encoding, ItemSpec
from motiond.sim_backend.dxl2_packet import crc16, stuff, unstuff

# Payloads rich in the header bytes, so FF FF FD runs are common.
payloads = st.lists(st.sampled_from([0xFF, 0xFD, 0x00, 0x01, 0x55]), min_size=1, max_size=40)


@given(payloads)
def test_stuffing_matches_the_sdk(body: list[int]) -> None:
    ph = dxl.PacketHandler(2.0)
    length = len(body) + 2
    packet = [0xFF, 0xFF, 0xFD, 0x00, 0x01, length & 0xFF, length >> 8, *body, 0, 0]
    sdk = ph.addStuffing(list(packet))
    ours = stuff(bytes(body))
    assert bytes(sdk[7:-2]) == ours
    assert sdk[5] | (sdk[6] << 8) == len(ours) + 2
    assert unstuff(ours) == bytes(body)
    back = ph.removeStuffing(list(sdk))
    assert back[7 : 7 + len(body)] == body


@given(st.binary(max_size=64))
def test_crc_matches_the_sdk(data: bytes) -> None:
    assert crc16(data) == dxl.PacketHandler(2.0).updateCRC(0, list(data), len(data))


@given(st.integers(-32767, 32767))
def test_sign_magnitude_matches_scservo_helpers(value: int) -> None:
    item = ItemSpec(46, 2, "Goal_Velocity", encoding=Encoding.SIGN_MAGNITUDE, sign_bit=15)
    raw = item.encode(value, big_endian=False)
    assert int.from_bytes(raw, "little") == scs.SCS_TOSCS(value, 15)
    assert item.decode(raw, big_endian=False) == scs.SCS_TOHOST(int.from_bytes(raw, "little"), 15)


@given(st.integers(-1023, 1023))
def test_load_sign_bit_10(value: int) -> None:
    item = ItemSpec(60, 2, "Present_Load", encoding=Encoding.SIGN_MAGNITUDE, sign_bit=10)
    raw = int.from_bytes(item.encode(value, big_endian=True), "big")
    assert scs.SCS_TOHOST(raw, 10) == value
